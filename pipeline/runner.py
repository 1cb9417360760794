"""The main job on one scenario: scenario → truth → analyses → artifacts → report.

Stages run in order on a :class:`RunContext`; each takes the records of the stages before it and
adds its own (data flows one way), writes its artifacts atomically and its figures into
``metrics``.  A stage that cannot run (not requested, optional dependency missing) is recorded as
skipped with the reason.  ``run.json`` is written last, so an interrupted run never looks complete
(see ``docs/run_directory.md``).
"""
from __future__ import annotations

import hashlib
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from pipeline import __version__
from pipeline.atomic import atomic_path
from pipeline.progress import Progress
from pipeline.rundir import RunDir, atomic_write_json, atomic_write_text
from pipeline.scenario import Scenario


def versions() -> dict:
    import jsbsim
    import scipy

    return {"ins-error-pipeline": __version__, "python": platform.python_version(),
            "jsbsim": jsbsim.__version__, "numpy": np.__version__, "scipy": scipy.__version__}


@dataclass
class RunContext:
    """What the stages share: inputs, the records made so far, and what goes into the files."""

    scn: Scenario
    rd: RunDir
    quiet: bool = False
    csv: bool = False
    records: dict = field(default_factory=dict)  # stage name -> its typed record
    metrics: dict = field(default_factory=dict)
    artifacts: list = field(default_factory=list)
    timings_s: dict = field(default_factory=dict)
    stages: dict = field(default_factory=dict)
    seeds: dict = field(default_factory=dict)
    performance: dict = field(default_factory=dict)  # machine-dependent rates: run.json, not metrics

    def write_json(self, name: str, obj) -> None:
        atomic_write_json(self.rd.file(name), obj)
        self._add(name)

    def write_npz(self, name: str, **arrays) -> None:
        with atomic_path(self.rd.file(name)) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        self._add(name)

    def _add(self, name: str) -> None:
        if name not in self.artifacts:
            self.artifacts.append(name)


def stage_truth(ctx: RunContext) -> None:
    """Fly the truth (in a forked child, while this process warms up for the analysis stages
    and starts the report worker: :mod:`pipeline.flight.aside`, :mod:`pipeline.warmup`)."""
    from pipeline.flight.aside import fly_aside

    scn = ctx.scn
    bar = Progress(f"truth {scn.name}", None, enabled=not ctx.quiet)
    traj = fly_aside(scn, ctx.rd.file("truth.npz"),
                     progress=lambda t, seg: bar.update(t, f"t={t:6.0f} s seg {seg + 1}/{len(scn.segments)}"),
                     close=lambda tr: bar.close(f"{tr.duration_s:.0f} s of flight"),
                     meanwhile=ctx.records.get("while_flying"))
    ctx._add("truth.npz")
    if ctx.csv:
        traj.to_csv(ctx.rd.file("truth.csv"))
        ctx._add("truth.csv")
    ctx.records["truth"] = traj
    ctx.metrics["flight"] = flight_metrics(traj, scn)


def flight_metrics(traj, scn: Scenario) -> dict:
    """Figures of the truth flight and of each of its segments."""
    from pipeline.earth import G0_MPS2

    n_z = -traj.f_ib_b[:, 2] / G0_MPS2
    bank = np.degrees(np.abs(traj.euler_rad[:, 0]))
    kind = {s.name: s.type for s in scn.segments}
    segs = []
    for name, t0, t1 in traj.segment_spans():
        m = (traj.t_s >= t0) & (traj.t_s <= t1)
        dur = max(t1 - t0, 1e-9)
        segs.append({"name": name, "type": kind.get(name, ""), "t_start_s": t0, "t_end_s": t1,
                     "max_bank_deg": float(bank[m].max()), "max_load_factor_g": float(n_z[m].max()),
                     "min_load_factor_g": float(n_z[m].min()),
                     "mean_climb_rate_mps": float((traj.alt_m[m][-1] - traj.alt_m[m][0]) / dur)})
    return {"duration_s": traj.duration_s, "samples": len(traj), "sample_rate_hz": scn.sample_rate_hz,
            "max_load_factor_g": float(n_z.max()), "min_load_factor_g": float(n_z.min()),
            "max_bank_deg": float(bank.max()), "max_v_down_mps": float(np.abs(traj.v_eb_n[:, 2]).max()),
            "max_speed_mps": float(np.linalg.norm(traj.v_eb_n, axis=1).max()), "segments": segs}


def _lazy(module: str, name: str) -> Callable[[RunContext], None]:
    """A stage implemented in another package, imported only when it runs."""
    def stage(ctx: RunContext) -> None:
        import importlib

        getattr(importlib.import_module(module), name)(ctx)

    stage.__name__ = name
    return stage


# (name, function): the order is the data flow.
STAGES: list[tuple[str, Callable[[RunContext], None]]] = [
    ("truth", stage_truth),
    ("covariance", _lazy("pipeline.model.analysis", "stage_covariance")),
    ("budget", _lazy("pipeline.model.analysis", "stage_budget")),
    ("montecarlo", _lazy("pipeline.ins.stage", "stage_montecarlo")),
    # the report's results are laid out (reports.worker) while the exports are written
    ("exports", _lazy("pipeline.io.stage", "stage_exports")),
]


#: stage -> hook run as soon as the truth is flown, starting that stage's work in the background
#: (the stage itself, at its turn, collects it)
EARLY_STARTS: dict[str, Callable[[RunContext], None]] = {
    "montecarlo": _lazy("pipeline.ins.stage", "start_montecarlo"),
}


def run_scenario(scn: Scenario, out: Path, csv: bool = False, quiet: bool = False, argv=None,
                 only: tuple[str, ...] | None = None, report: bool = True,
                 report_process: bool = True) -> str:
    """Run the stages (all, or ``only`` those named) on ``scn`` into ``out``; return the summary.

    The report is built last (it reads ``metrics.json``), before ``run.json`` marks the run
    complete.  ``report_process``: on a multi-core machine, render it in a second process while
    the stages run (:mod:`reports.worker`; same report, less wall time); campaigns, which keep
    every core busy with runs, turn it off.
    """
    from pipeline.scenario import validate_sections

    sections = validate_sections(scn)  # every user mistake surfaces before any work
    rd = RunDir(out).begin()
    ctx = RunContext(scn, rd, quiet=quiet, csv=csv or sections["outputs"].csv)
    ctx.records["sections"] = sections
    ctx.metrics.update({"scenario": scn.name, "aircraft": scn.aircraft, "flight_hash": scn.flight_hash()})
    atomic_write_text(rd.file("scenario.toml"), scn.source_text)
    ctx._add("scenario.toml")
    report = report and sections["outputs"].report and (only is None or "report" in only)
    warm = only is None or bool({"covariance", "montecarlo"} & set(only))

    def while_flying() -> None:
        """On the core JSBSim leaves free (pipeline.flight.aside): warm this process up, then
        start the report worker (one after the other, so that the flight keeps its core)."""
        if warm:
            from pipeline.warmup import warm_up

            try:
                warm_up(scn, sections)
            except Exception:  # noqa: BLE001 - an optimisation; the stages report real problems
                pass
        if report and report_process:
            ctx.records["report_worker"] = _start_report_worker(rd.path)

    ctx.records["while_flying"] = while_flying
    try:
        _run_stages(ctx, only)
        worker = ctx.records.get("report_worker")
        ctx.metrics["timings_s"] = ctx.timings_s
        ctx.write_json("metrics.json", ctx.metrics)
        manifest = {"kind": "run", "scenario": scn.name, "aircraft": scn.aircraft, "version": __version__,
                    "versions": versions(), "command": list(argv) if argv else list(sys.argv),
                    "artifacts": ctx.artifacts, "timings_s": ctx.timings_s, "stages": ctx.stages,
                    "seeds": ctx.seeds, "performance": ctx.performance, "flight_hash": scn.flight_hash(),
                    "scenario_hash": hashlib.sha256(scn.source_text.encode()).hexdigest()[:16]}
        if report:
            _build_report(ctx, manifest, worker)
    finally:
        if ctx.records.get("report_worker") is not None:
            ctx.records["report_worker"].close()
    rd.finish(manifest)
    return summary(ctx, out)


def _run_stages(ctx: RunContext, only) -> None:
    finished = []
    for name, fn in STAGES:
        if only is not None and name not in only:
            ctx.stages[name] = "skipped: not requested"
        else:
            t0 = time.perf_counter()
            if not ctx.quiet and name != "truth":  # the truth stage shows its own progress bar
                sys.stderr.write(f"{name} ...\n")
            fn(ctx)
            _check_finite(ctx.metrics, name)
            ctx.timings_s[name] = time.perf_counter() - t0
            ctx.stages.setdefault(name, "done")
            if not ctx.quiet and name != "truth":
                sys.stderr.write(f"{name} {ctx.stages[name]} in {ctx.timings_s[name]:.2f} s\n")
        finished.append(name)
        if name == "truth" and "truth" in ctx.records:
            for later, start in EARLY_STARTS.items():
                if only is None or later in only:
                    start(ctx)
        worker = ctx.records.get("report_worker")
        if worker is not None:
            worker.offer(finished, ctx.metrics)


def _start_report_worker(path: Path):
    """A started :class:`reports.worker.ReportWorker`, or None on a single core (where it cannot
    help) or if it cannot start."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if cores < 2:
        return None
    try:
        from reports.worker import ReportWorker

        return ReportWorker(path)
    except Exception:  # noqa: BLE001 - the report is then built in this process
        return None


def _check_finite(metrics: dict, stage: str) -> None:
    """Numerical guard: a NaN or Inf figure after a stage stops the run (never written as a result)."""
    from pipeline.usererror import UserError

    def walk(obj, key):
        if isinstance(obj, dict):
            for k, v in obj.items():
                walk(v, f"{key}.{k}" if key else str(k))
        elif isinstance(obj, (list, tuple)):
            for i, v in enumerate(obj):
                walk(v, f"{key}[{i}]")
        elif isinstance(obj, float) and not np.isfinite(obj):
            raise UserError(f"non-finite value at metrics.json {key} ({obj}): numerical divergence; "
                            "nothing was written as a result", stage)

    walk(metrics, "")


def _build_report(ctx: RunContext, manifest: dict, worker=None) -> None:
    """Write report.html / report.pdf: from the report worker when it has them, else built here.
    ``timings_s["report"]`` is the time the run waited for it."""
    t0 = time.perf_counter()
    bar = Progress("report", None, enabled=not ctx.quiet)
    done = worker.build(manifest) if worker is not None else None
    if done is not None:
        from reports.build import write_outputs

        write_outputs(done.html, done.figures, ctx.rd.path, pdf_bytes=done.pdf)
        ctx.performance.update({f"report_worker_{k}_s": v for k, v in done.timings_s.items()})
        ctx.performance.update({f"report_worker_{k}": v for k, v in done.counts.items()})
        ctx.stages["report"] = "done"
    else:
        try:
            from reports.build import build_run_report
        except ImportError as exc:
            ctx.stages["report"] = f"skipped: {exc.name} is not installed"
            manifest["stages"] = ctx.stages
            bar.close("skipped")
            return
        build_run_report(ctx.rd.path, manifest=manifest)
        ctx.stages["report"] = "done" if worker is None else "done (in this process: " + \
            worker.failure.splitlines()[0].rstrip(":") + ")"
    ctx.timings_s["report"] = time.perf_counter() - t0
    bar.close("report.html, report.pdf")
    for name in ("report.html", "report.pdf", "report_assets"):
        if ctx.rd.file(name).exists():
            ctx._add(name)
    manifest.update(artifacts=ctx.artifacts, timings_s=ctx.timings_s, stages=ctx.stages)


def summary(ctx: RunContext, out: Path) -> str:
    """The one-screen summary printed at the end of a run: the flight, the final horizontal σ,
    drift rate and top error sources, the checks, and where the files are."""
    m = ctx.metrics
    f = m.get("flight", {})
    lines = [f"{ctx.scn.name}: {f.get('duration_s', 0) / 60:.1f} min of {ctx.scn.aircraft} flight "
             f"(max {f.get('max_load_factor_g', 0):.1f} g, bank {f.get('max_bank_deg', 0):.0f} deg, "
             f"|V_down| {f.get('max_v_down_mps', 0):.0f} m/s)"]
    cov = m.get("covariance")
    if cov:
        imu = m.get("imu", {})
        lines.append(f"  {imu.get('grade', '?')} IMU, {cov['model']['mechanization']} {cov['model']['states']}-state: "
                     f"final horizontal σ {cov['sigma_h_m']['final']:.4g} m, CEP {cov['cep_m']['final']:.4g} m, "
                     f"radial drift {cov['drift_rate_nmi_h']:.3g} nmi/h"
                     + (f", vertical σ {cov['sigma_v_m']['final']:.4g} m" if "sigma_v_m" in cov else ""))
    contrib = m.get("budget", {}).get("metrics", {}).get("sigma_h_m", {}).get("contributions", {})
    if contrib:
        top = sorted(contrib.items(), key=lambda kv: -kv[1].get("share_final", 0))[:3]
        lines.append("  top sources of final horizontal σ: " + ", ".join(
            f"{k} {100 * v.get('share_final', 0):.0f} %" for k, v in top))
    checks = m.get("checks", [])
    if checks:
        failed = [c["name"] for c in checks if not c.get("pass")]
        lines.append(f"  checks: {len(checks) - len(failed)} of {len(checks)} passed"
                     + (f"; FAILED: {'; '.join(failed)}" if failed else ""))
    for name, state in ctx.stages.items():
        if state not in ("done", "skipped: not requested"):
            lines.append(f"  {name}: {state}")
    lines.append(f"  run directory: {out}/ ({', '.join(ctx.artifacts)})")
    return "\n".join(lines)
