"""Runner stage: nonlinear replicas on the truth — closure, Monte Carlo, covariance consistency.

Reads ``ctx.records["truth"]``, the parsed ``[imu]``, ``[analysis]`` and ``[ins]`` sections, and the
covariance stage's record; writes ``montecarlo.npz`` (docs/run_directory.md), one replica solution
per mechanization (``ins_<mechanization>.npz``, Monte Carlo run 0), its error states
(``errors.npz``) and the IMU (``imu.npz``) for the exports, and ``metrics["closure"]``,
``metrics["montecarlo"]`` and ``metrics["checks"]``.

Unless the ``[ins]`` section says otherwise, the replicas follow the ``[analysis]`` model: the
same mechanization, and the vertical channel of the model's state count (8 states → altitude
from outside, 9 → free inertial, 9 with ``baro_tau_s`` → baro-aided with that loop), so that the
Monte Carlo σ and the covariance σ in the report describe the same system.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from pipeline.ins import imu as im
from pipeline.ins import montecarlo as M
from pipeline.ins.config import InsConfig

CLOSURE_BOUND_M_PER_H = 1.0  # issue target: an ideal-IMU replica drifts < 1 m per hour
LINEAR_BOUND = 0.02  # issue target: nonlinear and linear agree within 2 % of the peak error


def resolve_config(ins: InsConfig, raw_ins: dict, analysis) -> InsConfig:
    """``[ins]`` with what it leaves unsaid taken from the ``[analysis]`` model."""
    model = analysis.model
    changes = {}
    if "mechanization" not in raw_ins:
        changes["mechanization"] = model.mechanization
    if "vertical" not in raw_ins:
        changes["vertical"] = ("external" if model.states == 8 else "baro" if model.baro_tau_s > 0 else "free")
        if model.baro_tau_s > 0 and "baro_tau_s" not in raw_ins:
            changes["baro_tau_s"] = model.baro_tau_s
    return dataclasses.replace(ins, **changes)


def _covariance_for(ctx, cfg: InsConfig, mech: str, imu):
    """(t_s, sigma) of the linear model matching the replica: the run's covariance when it is
    that model (and no baro errors are dropped), otherwise a propagation of its own."""
    from pipeline.model import covariance as cv

    want = cfg.model_config(mech)
    have = ctx.records.get("covariance")
    sources = ctx.records["error_sources"]
    used = M._used_sources(sources, cfg)
    if have is not None and have.config == want and used is sources:
        return have.t_s, have.sigma
    res = cv.run(imu.truth, used, want)
    return res.t_s, res.sigma


def _write_replica_files(ctx, cfg: InsConfig, imu, mcs: dict) -> None:
    """The files the exports read: of each mechanization, the solution of Monte Carlo run 0 (the
    first run that did not diverge, ``ins_<mechanization>.npz``; its error states for the first
    mechanization, ``errors.npz``), and the IMU (``imu.npz``)."""
    from pipeline.io.adapters import REPLICA_ERROR_KEYS, solution_from_errors

    traj = ctx.records["truth"]
    for mech in cfg.mechanizations:
        mc = mcs[mech]
        good = np.flatnonzero(np.all(np.isfinite(mc.err.reshape(mc.runs, -1)), axis=1))
        run = int(good[0])
        ctx.write_npz(f"ins_{mech}.npz", **vars(solution_from_errors(mc.err[run], mc.t_s, traj)))
        if mech == cfg.mechanizations[0]:
            ctx.write_npz("errors.npz", t_s=mc.t_s, **{k: mc.err[run, :, i] for i, k in enumerate(REPLICA_ERROR_KEYS)})
    ctx.write_npz("imu.npz", t_s=imu.t_s[1:], omega_ib_b=imu.dtheta_b / imu.dt_s, f_ib_b=imu.dv_b / imu.dt_s)


def start_montecarlo(ctx) -> None:
    """Runner hook, as soon as the truth is flown: start the replica runs in the background (they
    need only the truth and the scenario; their numba kernels run without the GIL), so that they
    use the cores the covariance analysis leaves idle: the Monte Carlo, the closure run and the
    single-source runs of the linear-vs-nonlinear check of each mechanization.
    :func:`stage_montecarlo` collects them; the results are those of a foreground run."""
    from concurrent.futures import ThreadPoolExecutor

    from pipeline.errors.imu_grades import parse_imu_section

    sections = ctx.records["sections"]
    cfg = resolve_config(sections["ins"], ctx.scn.section("ins"), sections["analysis"])
    sources = ctx.records.get("error_sources") or parse_imu_section(ctx.scn.section("imu"), f"{ctx.scn.path}: imu")
    imu = im.synthesize(ctx.records["truth"], cfg.imu_rate_hz, where=cfg.where)
    pool = ThreadPoolExecutor(1, thread_name_prefix="inspipe-montecarlo")  # one after the other
    mechs = cfg.mechanizations
    batch = {mech: pool.submit(M.monte_carlo, imu, sources, cfg, mech).result for mech in mechs}
    closure = {mech: pool.submit(M.closure, imu, mech, cfg.vertical, output_interval_s=cfg.output_interval_s).result
               for mech in mechs}
    single = {mech: pool.submit(M.single_source_replicas, imu, mech, cfg).result for mech in mechs}
    pool.shutdown(wait=False)
    ctx.records["montecarlo_started"] = (cfg, imu, batch, closure, single)


def stage_montecarlo(ctx) -> None:
    from reports.contract import montecarlo_arrays

    if "montecarlo_started" not in ctx.records:  # the runner did not start it early: now
        start_montecarlo(ctx)
    cfg, imu, batch, closure_runs, single = ctx.records.pop("montecarlo_started")
    closure, mc_metrics, checks = {}, {"runs": cfg.runs, "seed": cfg.seed}, []
    mc_metrics["config"] = {k: getattr(cfg, k) for k in ("mechanization", "imu_rate_hz", "vertical", "baro_tau_s",
                                                         "baro_order", "runs", "seed", "output_interval_s",
                                                         "on_divergence", "confidence")}
    run_steps, elapsed = 0, 0.0
    for mech in cfg.mechanizations:
        closure[mech] = closure_runs[mech]().to_metrics()
        checks.append({"name": f"closure {mech}: horizontal drift, ideal IMU", "unit": "m/h",
                       "value": closure[mech]["horizontal_m_per_h"], "bound": CLOSURE_BOUND_M_PER_H,
                       "pass": closure[mech]["horizontal_m_per_h"] <= CLOSURE_BOUND_M_PER_H})
        mc = batch[mech]()
        cov_t, cov_sigma = _covariance_for(ctx, cfg, mech, imu)
        cons = M.consistency(mc, cov_t, cov_sigma, cfg.confidence)
        ctx.records[f"montecarlo_{mech}"] = mc
        run_steps += mc.run_steps
        elapsed += mc.elapsed_s
        d = {"runs": mc.runs, "runs_used": mc.used, "diverged": list(mc.diverged), "imu_rate_hz": mc.imu_rate_hz,
             "final_mean": dict(zip(M.STATES, map(float, mc.mean[-1]))),
             "final_std": dict(zip(M.STATES, map(float, mc.std[-1]))), "consistency": cons.to_metrics()}
        mc_metrics[mech] = d
        lo, hi = cons.bounds
        conf = f"{100 * cfg.confidence:g} % family-wise, N = {mc.used}"
        checks += [
            {"name": f"Monte Carlo {mech}: largest sample σ / covariance σ (≤ chi-square bound, {conf})",
             "unit": "-", "value": float(cons.ratio.max()), "bound": hi, "pass": bool(cons.ratio.max() <= hi)},
            {"name": f"Monte Carlo {mech}: smallest sample σ / covariance σ (≥ chi-square bound, {conf})",
             "unit": "-", "value": float(cons.ratio.min()), "bound": lo, "pass": bool(cons.ratio.min() >= lo)},
            {"name": f"Monte Carlo {mech}: largest |sample mean| (≤ bound)", "unit": "σ/√N",
             "value": float(np.abs(cons.mean_z).max()), "bound": cons.z_max, "pass": bool(cons.mean_ok.all())},
        ]
        lvn = M.linear_vs_nonlinear(imu, mech, cfg, ctx.records.get("covariance_step_model"), single[mech]())
        ctx.metrics.setdefault("linear_vs_nonlinear", {})[mech] = lvn
        worst = max(lvn.values(), key=lambda d: d["worst_rel_of_peak"])
        checks.append({"name": f"linear vs nonlinear {mech}: worst state of the single-source cases "
                               f"({worst['worst_state']}), |difference| / peak", "unit": "-",
                       "value": worst["worst_rel_of_peak"], "bound": LINEAR_BOUND,
                       "pass": worst["worst_rel_of_peak"] <= LINEAR_BOUND})
        if mech == cfg.mechanizations[0]:
            ctx.write_npz("montecarlo.npz", **montecarlo_arrays(mc, cov_t, cov_sigma))
    _write_replica_files(ctx, cfg, imu, {mech: batch[mech]() for mech in cfg.mechanizations})
    ctx.seeds["montecarlo"] = cfg.seed
    ctx.metrics["closure"] = closure
    ctx.metrics["montecarlo"] = mc_metrics
    ctx.metrics.setdefault("checks", []).extend(checks)
    ctx.performance["montecarlo_run_steps_per_s"] = run_steps / elapsed if elapsed else 0.0
    ctx.performance["montecarlo_replicas_s"] = elapsed  # wall time of the replica runs (background)
