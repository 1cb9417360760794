"""Stage ``aided``: LinCov of the GNSS-aided INS along the truth, and the outage statistics.

``run(cfg, {"truth", "covariance"}) -> AidedRecord``: ``metrics.json["aided"]`` (the filter,
the closed-loop σ, one entry per outage in ``aided.outages``, the closed-loop error budget at
the end of the worst outage) and ``aided.npz``.  Uses the covariance stage's step model, so the
aided and free-inertial analyses share the steps and the error model.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.aided import lincov as lc
from pipeline.model.covariance import radial_quantile
from pipeline.record import Record
from pipeline.usererror import UserError

RNP_M = {"rnp_0_3": 0.3 * 1852.0, "rnp_1": 1852.0, "rnp_2": 2.0 * 1852.0}


def outage_windows(cfg, traj) -> list[dict]:
    """``[{start_s, duration_s, segment}]`` of every outage, on the flight's clock (s from its
    start), explicit windows first resolved, then the periodic ones; UserError for a window that
    starts outside the flight."""
    a = cfg.aiding
    t0, dur = float(traj.t_s[0]), float(traj.t_s[-1] - traj.t_s[0])
    starts = {name: ts - t0 for name, ts, _ in traj.segment_spans()}
    out = []
    for i, o in enumerate(a.outages):
        s = o.start_s if o.start_s is not None else starts[o.segment]
        if s >= dur:
            raise UserError(f"outage {i} starts at {s:g} s, after the flight ends ({dur:.0f} s)", f"{a.where}.outage[{i}]")
        out.append({"start_s": float(s), "duration_s": float(min(o.duration_s, dur - s)), "segment": o.segment or None})
    if a.outage_s > 0:
        s = a.first_outage_s or a.period_s
        while s < dur:
            out.append({"start_s": float(s), "duration_s": float(min(a.outage_s, dur - s)), "segment": None})
            s += a.period_s
    out.sort(key=lambda w: w["start_s"])
    for w in out:  # the segment each outage starts in
        if w["segment"] is None:
            k = int(np.searchsorted(traj.t_s - t0, w["start_s"], side="right") - 1)
            w["segment"] = traj.segment_names[traj.segment[max(k, 0)]]
    return out


def schedule(t_rel: np.ndarray, rate_hz: float, windows: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """``(measured, counts)`` per step boundary: the GNSS epochs ``j / rate`` outside the outage
    windows falling in ``(t_{k−1}, t_k]`` (boundary 0: the epoch at 0)."""
    ep = np.arange(0.0, t_rel[-1] + 1e-9, 1.0 / rate_hz)
    off = np.zeros(len(ep), bool)
    for w in windows:
        off |= (ep >= w["start_s"]) & (ep < w["start_s"] + w["duration_s"])
    ep = ep[~off]
    k = np.searchsorted(t_rel, ep - 1e-9, side="left")
    counts = np.bincount(np.clip(k, 0, len(t_rel) - 1), minlength=len(t_rel))
    return counts > 0, counts


def filter_sources(cfg):
    """The filter's error model: the ``[imu]`` sources, or with ``filter_grade`` that preset
    with the same initial errors, gravity and baro tables."""
    if not cfg.aiding.filter_grade:
        return cfg.sources
    from pipeline.errors.imu_grades import parse_imu_section

    table = {k: v for k, v in cfg.scenario.section("imu").items() if k in ("initial", "gravity", "baro")}
    return parse_imu_section({"grade": cfg.aiding.filter_grade, **table}, f"{cfg.aiding.where}.filter_grade")


@dataclass(frozen=True, eq=False)
class AidedRecord(Record):
    result: lc.LinCovResult
    windows: list
    outages: list
    budget: dict
    config: dict

    def metrics(self) -> dict:
        r = self.result
        sh_t, sh_f = r.sigma_h_true_m, r.sigma_h_filter_m
        maxima = [o["sigma_horizontal_max_m"] for o in self.outages]
        return {"aided": {
            "config": self.config, "updates": int(r.measured.sum()),
            "filter_model_same_as_truth": self.config["filter_grade"] in ("", None),
            "sigma_horizontal_m": {"final": float(sh_t[-1]), "peak": float(sh_t.max()),
                                   "filter_final": float(sh_f[-1]), "filter_peak": float(sh_f.max())},
            "outages": self.outages,
            "outage_max_sigma_horizontal_rms_m": float(np.sqrt(np.mean(np.square(maxima)))) if maxima else None,
            "budget_worst_outage_end": self.budget}}

    def arrays(self) -> dict:
        r = self.result
        return {"aided.npz": {"t_s": r.t_s - r.t_s[0], "sigma_h_true_m": r.sigma_h_true_m,
                              "sigma_h_filter_m": r.sigma_h_filter_m, "sigma_v_true_m": r.sigma_v_true_m,
                              "r95_true_m": radial_quantile(r.P_NE_true_m2, 0.95), "measured": r.measured,
                              "outage_start_s": np.array([w["start_s"] for w in self.windows], float),
                              "outage_duration_s": np.array([w["duration_s"] for w in self.windows], float)}}


def run(cfg, inputs, out=None, progress=None) -> AidedRecord:
    a = cfg.aiding
    traj = inputs["truth"].nav  # the navigated part: from the end of an alignment, as the covariance
    sm = inputs["covariance"].step_model
    t_rel = sm.t_s - sm.t_s[0]
    windows = outage_windows(cfg, traj)
    measured, counts = schedule(t_rel, a.gnss_rate_hz, windows)
    res = lc.run(sm, cfg.sources, filter_sources(cfg), measured, counts, a.gnss_pos_sigma_m, a.gnss_vel_sigma_mps)
    outages = [outage_metrics(res, traj, t_rel, w) for w in windows]
    budget = {}
    if outages:
        worst = max(range(len(outages)), key=lambda i: outages[i]["sigma_horizontal_end_m"])
        budget = closed_loop_budget(res, outages[worst]["end_index"])
        budget["outage"] = worst
    for o in outages:
        o.pop("end_index")
    conf = {"gnss_pos_sigma_m": list(a.gnss_pos_sigma_m), "gnss_vel_sigma_mps": a.gnss_vel_sigma_mps,
            "gnss_rate_hz": a.gnss_rate_hz, "outage_s": a.outage_s, "period_s": a.period_s,
            "filter_grade": a.filter_grade or None}
    return AidedRecord(res, windows, outages, budget, conf)


def outage_metrics(res: lc.LinCovResult, traj, t_rel: np.ndarray, w: dict) -> dict:
    """One outage: σ of the true horizontal / vertical error at its start and end (LinCov), its
    maximum, distance flown, error as % of it, and the time from the start until the 95 %
    horizontal radius passes each RNP containment (None: not within the outage)."""
    s, e = w["start_s"], w["start_s"] + w["duration_s"]
    i0 = int(np.searchsorted(t_rel, s, side="right") - 1)
    later = np.flatnonzero(res.measured[i0 + 1:])  # the first update after the start: GNSS is back
    i1 = int(i0 + 1 + later[0]) if len(later) else len(t_rel) - 1
    # through the outage the errors before each boundary's update (none happen inside it)
    P_NE = res.P_NE_true_prior_m2[i0:i1 + 1].copy()
    P_NE[0] = res.P_NE_true_m2[i0]
    sh = np.sqrt(np.maximum(P_NE[:, 0, 0] + P_NE[:, 1, 1], 0.0))
    r95 = radial_quantile(P_NE, 0.95)
    tt = traj.t_s - traj.t_s[0]
    m = (tt >= s) & (tt <= e)
    speed = np.linalg.norm(traj.v_eb_n[m, :2], axis=1)
    dist = float(np.trapezoid(speed, tt[m])) if m.sum() > 1 else 0.0
    times = {}
    for name, lim in RNP_M.items():
        over = np.flatnonzero(r95 > lim)
        times[f"time_to_{name}_s"] = float(t_rel[i0 + over[0]] - s) if len(over) else None
    sv = np.sqrt(np.maximum(res.P_true_prior[:, 8, 8], 0.0)) if res.P_true.shape[1] == 9 else res.sigma_v_true_m
    return {"start_s": s, "duration_s": w["duration_s"], "segment": w["segment"],
            "sigma_horizontal_start_m": float(sh[0]), "sigma_horizontal_end_m": float(sh[-1]),
            "sigma_horizontal_max_m": float(sh.max()), "r95_horizontal_end_m": float(r95[-1]),
            "sigma_vertical_start_m": float(sv[i0]) if np.isfinite(sv[i0]) else None,
            "sigma_vertical_end_m": float(sv[i1]) if np.isfinite(sv[i1]) else None,
            "distance_flown_m": dist, "error_percent_of_distance": 100.0 * float(sh[-1]) / dist if dist > 0 else None,
            **times, "end_index": i1}


def closed_loop_budget(res: lc.LinCovResult, k: int) -> dict:
    """The true horizontal position variance at boundary ``k`` split into its parts (initial
    errors, each process source, GNSS noise), before any update there: shares of the total, and
    the residual of the sum."""
    scale = res.metres[k, :2]  # metres per rad of δL, δλ there
    var_tot = float(np.trace(res.P_NE_true_prior_m2[k]))
    parts = {}
    for name, P in res.parts_prior.items():
        v = float(P[k, 3, 3] * scale[0] ** 2 + P[k, 4, 4] * scale[1] ** 2)
        parts[name] = {"variance_m2": v, "share": v / var_tot if var_tot > 0 else 0.0}
    resid = (sum(p["variance_m2"] for p in parts.values()) - var_tot) / var_tot if var_tot > 0 else 0.0
    return {"t_s": float(res.t_s[k] - res.t_s[0]), "sigma_horizontal_m": float(np.sqrt(var_tot)),
            "parts": parts, "sum_residual": float(resid)}
