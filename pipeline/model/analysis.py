"""One call for the run orchestration: covariance analysis + error budget of a trajectory.

``analyze(traj, sources, config) -> AnalysisResult`` with ``to_metrics()`` (JSON-able, for
``metrics.json``) and ``arrays()`` (for plotting; ``np.savez``-ready).

Runner stages (``pipeline.runner.STAGES``): ``("covariance", stage_covariance)`` then
``("budget", stage_budget)``; they read ``ctx.records["truth"]`` and the scenario's ``[imu]`` and
``[analysis]`` sections and write ``covariance.npz`` and ``metrics["imu"|"covariance"|"budget"]``
as ``docs/run_directory.md`` specifies.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.errors.sources import ErrorSources
from pipeline.model.budget import METRICS, ErrorBudget, budget
from pipeline.model.config import AnalysisConfig
from pipeline.model.covariance import CovarianceResult, propagate, step_model
from pipeline.model.error_model import Kinematics


@dataclass(frozen=True)
class AnalysisResult:
    covariance: CovarianceResult
    budget: ErrorBudget | None
    config: AnalysisConfig

    def to_metrics(self) -> dict:
        out = {"covariance": self.covariance.to_metrics()}
        out["covariance"]["model"]["max_angle_rad"] = self.config.max_angle_rad
        out["covariance"]["steps"] = int(len(self.covariance.t_s) - 1)
        if self.budget is not None:
            out["budget"] = self.budget.to_metrics()
        return out

    def arrays(self) -> dict:
        arr = {f"cov_{k}": v for k, v in self.covariance.arrays().items()}
        if self.budget is not None:
            names = list(self.budget.parts)
            arr["budget_sources"] = np.array(names, dtype=str)
            for metric in self.budget.metrics:
                arr[f"budget_{metric}"] = np.stack([self.budget.history(metric, n) for n in names]) \
                    if names else np.zeros((0, len(self.covariance.t_s)))
        return arr


def analyze(traj, sources: ErrorSources, config: AnalysisConfig = AnalysisConfig()) -> AnalysisResult:
    """Covariance analysis (and, if ``config.budget``, the error budget) along ``traj``."""
    model = config.model
    sm = step_model(Kinematics.from_trajectory(traj), traj.t_s, model, config.step_s, config.max_angle_rad)
    if config.budget:
        b = budget(sm, sources)
        return AnalysisResult(b.total, b, config)
    return AnalysisResult(propagate(sm, sources, config.step_s), None, config)


# ----------------------------------------------------------------------------- run stages
def sources_metrics(sources: ErrorSources, mechanization: str) -> dict:
    """``metrics.json["imu"]``: grade, mechanization and every process (SI, per axis)."""
    from dataclasses import fields as dc_fields

    units = {"accel": "m/s^2", "gyro": "rad/s"}
    rows = []
    for name, comp in sources.components().items():
        group, term = name.split(".", 1)
        if group in ("accel", "gyro"):
            proc = getattr(getattr(comp.imu, group), term)
            unit = {"scale_factor": "1", "noise": f"{units[group]}*s^0.5",
                    "bias_random_walk": f"{units[group]}/s^0.5"}.get(term, units[group])
        elif group == "initial":
            proc = comp.initial
            unit = {"position": "m", "velocity": "m/s", "tilt": "rad"}[term]
        elif group == "gravity":
            proc = getattr(comp.gravity, term)
            unit = "m/s^2" if term == "anomaly" else "rad"
        else:
            proc = getattr(comp.baro, term)
            unit = "m" if term == "bias" else "m*s^0.5"
        d = {f.name: getattr(proc, f.name) for f in dc_fields(proc)}
        sigma = d.get("sigma", d.get("density", d.get("position_sigma_m", d.get("velocity_sigma_mps",
                                                                                 d.get("tilt_sigma_rad")))))
        rows.append({"name": name, "kind": type(proc).__name__, "sigma": sigma, "unit": unit,
                     "tau_s": d.get("tau_s"), "correlation_distance_m": d.get("correlation_distance_m")})
    return {"grade": sources.imu.grade, "mechanization": mechanization, "sources": rows}


def _parsed_sections(scn):
    from pipeline.errors.imu_grades import parse_imu_section
    from pipeline.model.config import parse_analysis_section

    sources = parse_imu_section(scn.section("imu"), f"{scn.path}: imu")
    cfg = parse_analysis_section(scn.section("analysis"), f"{scn.path}: analysis")
    return sources, cfg


def _covariance_arrays(res: CovarianceResult) -> dict:
    """The run-directory contract of ``covariance.npz`` (docs/run_directory.md) plus extras."""
    return {"t_s": res.t_s - res.t_s[0], "state_names": np.array(res.state_names, dtype=str),
            "sigma": res.sigma, "horiz_sigma_m": res.sigma_h_m, "vert_sigma_m": res.sigma_v_m,
            "cep_m": res.cep_m, "sigma_pos_ned_m": res.sigma_pos_ned_m,
            "aug_labels": np.array(res.aug_labels, dtype=str), "sigma_aug": res.sigma_aug}


def stage_covariance(ctx) -> None:
    """Runner stage: covariance analysis of the truth (``ctx.records["truth"]``) with the
    scenario's ``[imu]`` sources and ``[analysis]`` model; writes ``covariance.npz`` and
    ``metrics["imu"]``, ``metrics["covariance"]``."""
    import time

    traj = ctx.records["truth"]
    sources, cfg = _parsed_sections(ctx.scn)
    t0 = time.perf_counter()
    sm = step_model(Kinematics.from_trajectory(traj), traj.t_s, cfg.model, cfg.step_s, cfg.max_angle_rad)
    res = propagate(sm, sources, cfg.step_s)
    _ = res.cep_m
    dt = time.perf_counter() - t0
    ctx.performance.update(covariance_steps_per_s=sm.n_steps / dt, covariance_samples_per_s=(len(traj) - 1) / dt)
    ctx.records["covariance"] = res
    ctx.records["covariance_step_model"] = sm
    ctx.records["error_sources"] = sources
    ctx.records["analysis_config"] = cfg
    m = res.to_metrics()
    m["model"]["max_angle_rad"] = cfg.max_angle_rad
    m["steps"] = int(sm.n_steps)
    ctx.metrics["imu"] = sources_metrics(sources, cfg.model.mechanization)
    ctx.metrics["covariance"] = m
    ctx.write_npz("covariance.npz", **_covariance_arrays(res))


def stage_budget(ctx) -> None:
    """Runner stage (after :func:`stage_covariance`): the error budget on the same step model;
    writes ``metrics["budget"]`` and adds ``budget_names``, ``budget_horiz_sigma_m`` (and the other
    budget metrics' histories) to ``covariance.npz``."""
    cfg = ctx.records["analysis_config"]
    if not cfg.budget:
        ctx.stages["budget"] = "skipped: analysis.budget = false"
        return
    sm = ctx.records["covariance_step_model"]
    sources = ctx.records["error_sources"]
    total = ctx.records["covariance"]
    parts = {name: propagate(sm, comp, cfg.step_s) for name, comp in sources.components().items()}
    metrics = tuple(k for k in METRICS if cfg.model.states == 9 or k != "sigma_v_m")
    b = ErrorBudget(total, parts, metrics)
    ctx.records["budget"] = b
    ctx.metrics["budget"] = b.to_metrics()
    arr = _covariance_arrays(total)
    names = list(parts)
    arr["budget_names"] = np.array(names, dtype=str)
    for metric in metrics:
        key = "budget_horiz_sigma_m" if metric == "sigma_h_m" else f"budget_{metric}"
        arr[key] = (np.stack([b.history(metric, n) for n in names]) if names
                    else np.zeros((0, len(total.t_s))))
    ctx.write_npz("covariance.npz", **arr)
