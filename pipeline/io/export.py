"""Exports of a run: the bundle from a run directory, and the three export files.

Run-directory contract read by :func:`bundle_from_run_dir` (``inspipe export RUN_DIR``):

==========================  ============================================================
file                        content
==========================  ============================================================
``truth.npz``               the truth (:meth:`Trajectory.save`), required
``scenario.toml``           the scenario text (optional; MCAP metadata)
``run.json``                the run manifest (optional; its ``versions``, seeds, hashes
                            go to the MCAP metadata)
``ins_NAME.npz``            an INS solution: arrays ``t_s, lat_rad, lon_rad, alt_m,
                            v_eb_n, euler_rad`` (a saved Trajectory qualifies); sorted by
                            name, ``ins_0_*`` style prefixes give the order
``errors.npz``/``sigma.npz``  ``t_s`` and one ``(M,)`` array per named series (SI)
``imu.npz``                 ``t_s, omega_ib_b, f_ib_b``
``aided_solution.npz``      the GNSS-aided solution (as ``ins_NAME.npz``, plus its filter
                            σ ``sigma_pos_ned_m, sigma_vel_ned_mps, sigma_tilt_rad``):
                            the solution ``aided``, after the ``ins_*`` ones
==========================  ============================================================

:func:`write_exports` writes ``flight.tlog``, ``flight.mcap`` and ``foxglove_layout.json``.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from pipeline.flight import trajectory as trajectory_mod
from pipeline.io.bundle import ExportBundle, ImuSamples, TimeSeries
from pipeline.io.layout import write_layout
from pipeline.io.mcap_export import write_mcap
from pipeline.io.tlog import write_tlog
from pipeline.usererror import UserError

TLOG_NAME = "flight.tlog"
MCAP_NAME = "flight.mcap"
LAYOUT_NAME = "foxglove_layout.json"
_SOL_FIELDS = ("t_s", "lat_rad", "lon_rad", "alt_m", "v_eb_n", "euler_rad")
_SIGMA_FIELDS = ("sigma_pos_ned_m", "sigma_vel_ned_mps", "sigma_tilt_rad")
AIDED_FILE, AIDED_NAME = "aided_solution.npz", "aided"


def _npz(path: Path, required: tuple[str, ...]) -> dict:
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as exc:
        raise UserError(f"unreadable .npz ({exc.__class__.__name__}: {exc})", str(path)) from None
    missing = [k for k in required if k not in d]
    if missing:
        raise UserError(f"missing arrays {', '.join(missing)}", str(path))
    return d


def bundle_from_run_dir(run_dir: str | os.PathLike) -> ExportBundle:
    """An :class:`ExportBundle` from the files of a finished run (see the module table)."""
    rd = Path(run_dir)
    if not rd.is_dir():
        raise UserError("no such run directory", str(rd))
    if not (rd / "truth.npz").exists():
        raise UserError("not a run directory: truth.npz is missing", str(rd))
    truth = trajectory_mod.load(rd / "truth.npz")
    scenario = (rd / "scenario.toml").read_text(encoding="utf-8") if (rd / "scenario.toml").exists() else ""
    metadata: dict = {}
    if (rd / "run.json").exists():
        try:
            manifest = json.loads((rd / "run.json").read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise UserError(f"run.json is not JSON ({exc})", str(rd / "run.json")) from None
        metadata = {k: manifest[k] for k in ("versions", "flight_hash", "scenario", "aircraft",
                                             "seeds", "seed", "version") if k in manifest}
    files = {p.name: _npz(p, _SOL_FIELDS) for p in sorted(rd.glob("ins_*.npz"))}
    for name, required in (("errors.npz", ("t_s",)), ("sigma.npz", ("t_s",)),
                           ("imu.npz", ("t_s", "omega_ib_b", "f_ib_b")), (AIDED_FILE, _SOL_FIELDS + _SIGMA_FIELDS)):
        if (rd / name).exists():
            files[name] = _npz(rd / name, required)
    return bundle_from_files(truth, files, scenario, metadata, where=str(rd))


def bundle_from_files(truth, files: dict, scenario: str = "", metadata: dict | None = None,
                      where: str = "exports") -> ExportBundle:
    """An :class:`ExportBundle` from the run directory's arrays (``files``: file name → arrays,
    the module table's ``ins_NAME.npz``, ``errors.npz``, ``sigma.npz``, ``imu.npz``), whether
    read back from disk (:func:`bundle_from_run_dir`) or handed over by the stages."""
    solutions = {}
    for fname in sorted(f for f in files if f.startswith("ins_") and f.endswith(".npz")):
        d = files[fname]
        solutions[fname[len("ins_"):-len(".npz")]] = SimpleNamespace(**{k: d[k] for k in _SOL_FIELDS})
    if AIDED_FILE in files:
        d = files[AIDED_FILE]
        solutions[AIDED_NAME] = SimpleNamespace(**{k: d[k] for k in _SOL_FIELDS + _SIGMA_FIELDS})
    series = {}
    for name in ("errors", "sigma"):
        if f"{name}.npz" in files:
            d = dict(files[f"{name}.npz"])
            series[name] = TimeSeries(d.pop("t_s"), d)
    imu = None
    if "imu.npz" in files:
        d = files["imu.npz"]
        imu = ImuSamples(d["t_s"], d["omega_ib_b"], d["f_ib_b"])
    try:
        return ExportBundle(truth, solutions, series.get("errors"), series.get("sigma"), imu,
                            scenario, dict(metadata or {}))
    except ValueError as exc:
        raise UserError(str(exc), where) from None


def write_exports(bundle: ExportBundle, out_dir: str | os.PathLike, tlog: bool = True,
                  mcap: bool = True, rate_hz: float | None = 10.0) -> dict:
    """Write the chosen exports into ``out_dir``; returns ``to_metrics()`` of each (JSON-able)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics = {}
    if tlog:
        metrics["tlog"] = write_tlog(bundle, out / TLOG_NAME, rate_hz).to_metrics()
    if mcap:
        metrics["mcap"] = write_mcap(bundle, out / MCAP_NAME, rate_hz).to_metrics()
        write_layout(bundle, out / LAYOUT_NAME)
        metrics["layout"] = str(out / LAYOUT_NAME)
    return metrics
