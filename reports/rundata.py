"""What a run directory holds, read once for a report: manifest, metrics, scenario, arrays.

A directory that is not a complete run raises :class:`pipeline.UserError` (via
:func:`pipeline.rundir.read_manifest`).  Pieces that are missing or unreadable are recorded in
:attr:`RunData.absent` with the reason, and the report still builds without them.
"""
from __future__ import annotations

import hashlib
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.rundir import read_manifest
from pipeline.usererror import UserError

# (file, stage name in run.json["stages"], what the report loses without it)
PIECES = (
    ("truth.npz", "truth", "flight plots and the maneuver table"),
    ("covariance.npz", "covariance", "covariance σ histories, horizontal σ / CEP and vertical channel plots"),
    ("montecarlo.npz", "montecarlo", "Monte Carlo sample σ and sample runs"),
    ("budget.npz", "budget", "error budget σ histories"),
)
METRIC_SECTIONS = (
    ("covariance", "covariance summary (final/peak σ, CEP, drift rate)"),
    ("budget", "error budget table and bar chart"),
    ("closure", "closure check with an ideal IMU"),
    ("linear_vs_nonlinear", "linear-vs-nonlinear agreement"),
    ("montecarlo", "Monte Carlo consistency figures"),
    ("checks", "model checks with pass/fail"),
)


@dataclass(frozen=True)
class Absent:
    """One missing piece: ``what`` (file or metrics key), ``why`` (stage status or reason),
    ``loses`` (what the report cannot show)."""

    what: str
    why: str
    loses: str


@dataclass(frozen=True, eq=False)
class RunData:
    """Contents of one run directory.  ``traj``: truth Trajectory or None; ``cov``/``mc``: dicts
    of the npz arrays (``docs/run_directory.md``) or None; ``scenario``: parsed Scenario or None;
    ``scenario_raw``: the TOML as a dict."""

    path: Path
    manifest: dict
    metrics: dict
    metrics_sha256: str
    scenario_text: str
    scenario: object | None
    scenario_raw: dict
    traj: object | None
    cov: dict | None
    mc: dict | None
    budget: dict | None = None
    aided: dict | None = None  # aided.npz of a run with [aiding] (no absence noted without it)
    absent: tuple[Absent, ...] = field(default_factory=tuple)

    @property
    def name(self) -> str:
        return str(self.metrics.get("scenario") or self.manifest.get("scenario") or self.path.name)


def _stage_reason(manifest: dict, stage: str, default: str) -> str:
    st = (manifest.get("stages") or {}).get(stage)
    if st and st != "done":
        return str(st)
    return default


def _load_npz(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _check_arrays(d: dict, required: tuple[str, ...], where: str) -> None:
    miss = [k for k in required if k not in d]
    if miss:
        raise ValueError(f"missing arrays {miss}")
    m = len(d["t_s"])
    for k, v in d.items():
        if k in ("sigma", "mean", "std", "cov_sigma") and np.shape(v) != (m, len(d["state_names"])):
            raise ValueError(f"{k} has shape {np.shape(v)}, expected ({m}, {len(d['state_names'])})")


def _read_metrics(mpath: Path, absent: list) -> tuple[dict, str]:
    """metrics.json and its sha256 ({} and "" when missing or unreadable, recorded in ``absent``)."""
    try:
        raw = mpath.read_bytes()
        metrics = json.loads(raw)
        if not isinstance(metrics, dict):
            raise ValueError("not a JSON object")
        return metrics, hashlib.sha256(raw).hexdigest()
    except FileNotFoundError:
        absent.append(Absent("metrics.json", "file not in the run directory", "every figure of the run"))
    except (ValueError, UnicodeDecodeError) as exc:
        absent.append(Absent("metrics.json", f"unreadable ({exc})", "every figure of the run"))
    return {}, ""


def load_run(run_dir: str | Path, manifest: dict | None = None) -> RunData:
    """Read ``run_dir``.  ``manifest``: the run's manifest when the runner builds the report
    before writing ``run.json``; otherwise ``run.json`` must exist (UserError if not a run)."""
    path = Path(run_dir)
    if manifest is None:
        manifest = read_manifest(path)
    elif not path.is_dir():
        raise UserError("not a directory (expected a run directory)", str(path))
    if manifest.get("kind", "run") != "run":
        raise UserError(f"run.json says kind={manifest.get('kind')!r}, expected 'run'", str(path / "run.json"))
    absent: list[Absent] = []

    metrics, msha = _read_metrics(path / "metrics.json", absent)

    text, scn, scn_raw = "", None, {}
    try:
        text = (path / "scenario.toml").read_text(encoding="utf-8")
        scn_raw = tomllib.loads(text)
        try:
            from pipeline import scenario as scenario_mod

            scn = scenario_mod.parse_text(text, str(path / "scenario.toml"))
        except UserError as exc:
            absent.append(Absent("scenario.toml (validation)", str(exc), "commanded maneuver parameters"))
    except FileNotFoundError:
        absent.append(Absent("scenario.toml", "file not in the run directory", "initial conditions and commanded maneuvers"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        absent.append(Absent("scenario.toml", f"unreadable ({exc})", "initial conditions and commanded maneuvers"))

    traj = cov = mc = budget = None
    for fname, stage, loses in PIECES:
        f = path / fname
        if not f.is_file():
            absent.append(Absent(fname, _stage_reason(manifest, stage, "file not in the run directory"), loses))
            continue
        try:
            if fname == "truth.npz":
                from pipeline.flight import trajectory

                traj = trajectory.load(f)
            elif fname == "covariance.npz":
                cov = _load_npz(f)
                _check_arrays(cov, ("t_s", "state_names", "sigma"), fname)
            elif fname == "budget.npz":
                budget = _load_npz(f)
                if "sources" not in budget or "t_s" not in budget:
                    raise ValueError("missing arrays sources, t_s")
            else:
                mc = _load_npz(f)
                _check_arrays(mc, ("t_s", "state_names", "std"), fname)
        except (UserError, ValueError, OSError, KeyError) as exc:
            absent.append(Absent(fname, f"unreadable ({exc})", loses))
            if fname == "covariance.npz":
                cov = None
            elif fname == "montecarlo.npz":
                mc = None
            else:
                budget = None

    aided = None
    if (path / "aided.npz").is_file():
        try:
            aided = _load_npz(path / "aided.npz")
        except (ValueError, OSError) as exc:
            absent.append(Absent("aided.npz", f"unreadable ({exc})", "the aided-navigation figure"))
    for key, loses in METRIC_SECTIONS:
        if metrics and key not in metrics:
            absent.append(Absent(f"metrics.json: {key}", _stage_reason(manifest, key, "not in metrics.json"), loses))
    return RunData(path=path, manifest=manifest, metrics=metrics, metrics_sha256=msha,
                   scenario_text=text, scenario=scn, scenario_raw=scn_raw, traj=traj, cov=cov, mc=mc, budget=budget, aided=aided,
                   absent=tuple(absent))
