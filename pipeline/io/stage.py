"""Stage ``exports``: MAVLink tlog and MCAP of the run (``[outputs]`` tlog / mcap / rate).

``run(cfg, {"truth", "covariance"?, "montecarlo"?, "aided"?}, out) -> ExportsRecord``.  The bundle is built
from the same arrays the run directory holds (:func:`~pipeline.io.export.bundle_from_files`), as
``inspipe export RUN_DIR`` builds it from the files, so both write the same exports.  Writes
``flight.tlog``, ``flight.mcap``, ``foxglove_layout.json``; owns ``sigma.npz`` (the covariance σ
the exports carry) and ``metrics.json["exports"]``.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from pipeline.record import Record


@dataclass(frozen=True, eq=False)
class ExportsRecord(Record):
    figures: dict
    sigma: dict | None
    written: tuple[str, ...] = ()

    def metrics(self) -> dict:
        return {"exports": self.figures}

    def arrays(self) -> dict:
        return {"sigma.npz": self.sigma} if self.sigma is not None else {}


def run(cfg, inputs, out: Path, progress=None) -> ExportsRecord:
    from pipeline.io.adapters import sigma_from_covariance
    from pipeline.io.export import LAYOUT_NAME, MCAP_NAME, TLOG_NAME, bundle_from_files, write_exports
    from pipeline.provenance import versions

    e = cfg.outputs.exports
    files = dict(inputs["montecarlo"].arrays()) if "montecarlo" in inputs else {}
    if "aided" in inputs:  # the GNSS-aided solution, its own system / topics
        files.update({k: v for k, v in inputs["aided"].arrays().items() if k == "aided_solution.npz"})
    sigma = None
    if "covariance" in inputs:
        sig = sigma_from_covariance(inputs["covariance"].result)
        sigma = files["sigma.npz"] = {"t_s": sig.t_s, **sig.values}
    seeds = inputs["montecarlo"].seeds() if "montecarlo" in inputs else {}
    if "aided" in inputs:
        seeds = {**seeds, **inputs["aided"].seeds()}
    scn = cfg.scenario
    metadata = {"versions": versions(), "seeds": seeds, "scenario": scn.name, "aircraft": scn.aircraft,
                "flight_hash": scn.flight_hash()}
    bundle = bundle_from_files(inputs["truth"].traj, files, scn.source_text, metadata)
    m = write_exports(bundle, out, tlog=e.tlog, mcap=e.mcap, rate_hz=e.rate_hz)
    m.pop("layout", None)
    for v in m.values():  # file names, not absolute paths: metrics do not depend on where a run lives
        if isinstance(v, dict) and "path" in v:
            v["path"] = os.path.basename(v["path"])
    written = tuple(n for n, on in ((TLOG_NAME, e.tlog), (MCAP_NAME, e.mcap), (LAYOUT_NAME, e.mcap)) if on)
    return ExportsRecord(m, sigma, written)
