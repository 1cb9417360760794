"""Warm a process up for the analysis stages while the truth flies elsewhere.

A cold process pays about a second before its first covariance step: importing numba, scipy and
the stage modules, initialising numba's CPU target and loading every compiled kernel from its
cache.  :func:`warm_up` pays it ahead of time by running the stages' own code on a few seconds of
stationary truth at the scenario's rates, with the scenario's error sources and configurations
(so the very kernel specialisations the run needs are loaded), writing no file.  The runner calls
it while a forked child flies the real truth (:mod:`pipeline.flight.aside`).  It changes no
result: kernels are pure and the warm-up shares no state with the run.
"""
from __future__ import annotations

import dataclasses
import math

WARM_S = 6.0  # seconds of stationary truth: a few propagation steps and replica outputs


def warm_up(scn, sections: dict) -> None:
    from pipeline.errors.imu_grades import parse_imu_section
    from pipeline.flight.stationary import stationary
    from pipeline.ins import imu as im
    from pipeline.ins import montecarlo as M
    from pipeline.ins.stage import resolve_config
    from pipeline.model import covariance as cv
    from pipeline.model.error_model import Kinematics

    import pipeline.io.export  # noqa: F401  (the exports' modules)
    import pipeline.io.mcap_export  # noqa: F401
    import pipeline.io.tlog  # noqa: F401,E402

    ic = scn.initial
    traj = stationary(math.radians(ic["lat_deg"]), math.radians(ic["lon_deg"]), ic["alt_m"], WARM_S,
                      scn.sample_rate_hz, heading_rad=math.radians(ic.get("heading_deg", 0.0)))
    sources = parse_imu_section(scn.section("imu"), f"{scn.path}: imu")
    ana = sections["analysis"]
    sm = cv.step_model(Kinematics.from_trajectory(traj), traj.t_s, ana.model, min(ana.step_s, 1.0),
                       ana.max_angle_rad)
    res = cv.propagate(sm, sources, ana.step_s)
    _ = res.cep_m
    ins = resolve_config(sections["ins"], scn.section("ins"), ana)
    imu = im.synthesize(traj, ins.imu_rate_hz, where=ins.where)
    small = dataclasses.replace(ins, runs=2, workers=1)
    for mech in ins.mechanizations:
        M.closure(imu, mech, ins.vertical, output_interval_s=ins.output_interval_s)
        mc = M.monte_carlo(imu, sources, small, mech)
        M.consistency(mc, res.t_s, res.sigma, ins.confidence)
        M.linear_vs_nonlinear(imu, mech, ins)
