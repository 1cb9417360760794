"""Runner stage: MAVLink tlog and MCAP exports of the run (``[outputs]`` tlog / mcap / rate).

The bundle is read back from the run directory's files (:func:`bundle_from_run_dir`), exactly
as ``inspipe export RUN_DIR`` does later, so both paths write the same files.
"""
from __future__ import annotations

import dataclasses
import os


def stage_exports(ctx) -> None:
    from pipeline.io.adapters import sigma_from_covariance
    from pipeline.io.export import LAYOUT_NAME, MCAP_NAME, TLOG_NAME, bundle_from_run_dir, write_exports

    cfg = ctx.records["sections"]["outputs"].exports
    if not (cfg.tlog or cfg.mcap):
        ctx.stages["exports"] = "skipped: [outputs] tlog = false and mcap = false"
        return
    cov = ctx.records.get("covariance")
    if cov is not None:
        sig = sigma_from_covariance(cov)
        ctx.write_npz("sigma.npz", t_s=sig.t_s, **sig.values)
    bundle = bundle_from_run_dir(ctx.rd.path)
    from pipeline.runner import versions

    bundle = dataclasses.replace(bundle, metadata={**bundle.metadata, "versions": versions(), "seeds": ctx.seeds,
                                                   "scenario": ctx.scn.name, "flight_hash": ctx.scn.flight_hash()})
    m = write_exports(bundle, ctx.rd.path, tlog=cfg.tlog, mcap=cfg.mcap, rate_hz=cfg.rate_hz)
    m.pop("layout", None)
    for v in m.values():  # file names, not absolute paths: metrics do not depend on where a run lives
        if isinstance(v, dict) and "path" in v:
            v["path"] = os.path.basename(v["path"])
    ctx.metrics["exports"] = m
    for name, on in ((TLOG_NAME, cfg.tlog), (MCAP_NAME, cfg.mcap), (LAYOUT_NAME, cfg.mcap)):
        if on:
            ctx._add(name)
