"""Flight-quality figures of each segment: how a pilot would judge the truth flight.

Per segment (``metrics.json["flight"]["segments"][i]["quality"]``), from the truth record alone
(calm air assumed for sideslip; the air-relative velocity is not recorded):

* ``bank_cmd_deg``: the commanded |bank| of a turn or S-turn, 0 for wings-level segments
  (level, climb, descent, speed, approach), ``None`` for maneuvers without a bank command
  (pull-up, push-over, roll) and on the ground (align, taxi, takeoff, landing);
* ``bank_overshoot_deg``: max |φ| over the segment minus ``bank_cmd_deg`` (turns and S-turns);
* ``sideslip_max_deg``: max |β|, ``β = asin(v_y / |v|)`` of the ground velocity in body axes;
* ``settle_s``, ``steady_s``, ``exit_s``: the **steady part** is the longest run of samples in
  which the aircraft holds what the segment commands: |φ − φ_ss| ≤ :data:`BANK_TOL_DEG`,
  |γ − γ_ss| ≤ :data:`FPA_TOL_DEG` (``φ_ss`` the commanded bank, ``γ_ss`` the commanded
  flight-path angle, 0 when holding altitude; γ from the ground velocity) and, wings level,
  |n − cos γ_ss| ≤ :data:`LOAD_TOL_G` (the usual settling band: entered and kept);
  ``settle_s`` is the time from the segment's start to that run (the **settling part**: the
  transition out of the previous segment), ``steady_s`` its length, ``exit_s`` the time after it
  (a turn's roll-out).  ``None`` for segments without a steady state (pull-up, push-over, roll,
  S-turn, the ground segments) or without one reached;
* ``settling_load_factor_{min,max}_g`` and ``steady_load_factor_{min,max}_g``: the load factor
  ``n = −f_z/g0`` over each part; ``steady_bank_{min,max}_deg``: |φ| over the steady part.

A turn's band leaves its load factor free (``1/cos φ`` only when coordinated and level): its
steady load-factor range is reported, not imposed.
"""
from __future__ import annotations

import numpy as np

from pipeline.earth import G0_MPS2

BANK_TOL_DEG = 2.0
FPA_TOL_DEG = 0.5
LOAD_TOL_G = 0.05

#: segment types with a steady state (their commanded bank and flight-path angle, deg)
_WINGS_LEVEL = ("level", "climb", "descent", "speed", "approach")
_BANKED = ("turn", "s_turn")


def steady_target(kind: str, params: dict) -> tuple[float, float] | None:
    """``(φ_ss, γ_ss)`` in deg of a segment with a steady state, else ``None``."""
    if kind in ("level", "speed"):
        return 0.0, 0.0
    if kind == "climb":
        return 0.0, params["fpa_deg"]
    if kind == "descent":
        return 0.0, -params["fpa_deg"]
    if kind == "approach":
        return 0.0, -params["glide_deg"]
    if kind == "turn":
        return params["bank_deg"], params["fpa_deg"]
    return None


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """``(start, stop)`` of the longest run of True in ``mask`` (``(0, 0)`` if none)."""
    if not mask.any():
        return 0, 0
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k])


def segment_quality(t_s, phi_deg, gamma_deg, n_g, beta_deg, kind: str, params: dict | None) -> dict:
    """Quality figures of one segment from its samples (arrays of equal length)."""
    params = params or {}
    q = {"bank_cmd_deg": None, "bank_overshoot_deg": None, "sideslip_max_deg": float(np.abs(beta_deg).max()),
         "settle_s": None, "steady_s": None, "exit_s": None}
    if kind in _BANKED:
        q["bank_cmd_deg"] = abs(params["bank_deg"])
        q["bank_overshoot_deg"] = float(np.abs(phi_deg).max()) - q["bank_cmd_deg"]
    elif kind in _WINGS_LEVEL:
        q["bank_cmd_deg"] = 0.0
    target = steady_target(kind, params) if params else None
    settle = slice(0, len(t_s))
    steady = slice(0, 0)
    if target is not None:
        band = (np.abs(phi_deg - target[0]) <= BANK_TOL_DEG) & (np.abs(gamma_deg - target[1]) <= FPA_TOL_DEG)
        if kind in _WINGS_LEVEL:
            band &= np.abs(n_g - np.cos(np.radians(target[1]))) <= LOAD_TOL_G
        i0, i1 = _longest_run(band)
        if i1 > i0:
            q["settle_s"] = float(t_s[i0] - t_s[0])
            q["steady_s"] = float(t_s[i1 - 1] - t_s[i0])
            q["exit_s"] = float(t_s[-1] - t_s[i1 - 1])
            settle, steady = slice(0, i0 + 1), slice(i0, i1)
    for part, sl in (("settling", settle), ("steady", steady)):
        has = sl.stop > sl.start
        q[f"{part}_load_factor_min_g"] = float(n_g[sl].min()) if has else None
        q[f"{part}_load_factor_max_g"] = float(n_g[sl].max()) if has else None
    has = steady.stop > steady.start
    q["steady_bank_min_deg"] = float(np.abs(phi_deg[steady]).min()) if has else None
    q["steady_bank_max_deg"] = float(np.abs(phi_deg[steady]).max()) if has else None
    return q


def flight_angles(traj) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(φ_deg, γ_deg, β_deg, n_g)`` of every sample of ``traj`` (γ, β from the ground velocity)."""
    v = traj.v_eb_n
    gamma = np.degrees(np.arctan2(-v[:, 2], np.hypot(v[:, 0], v[:, 1])))
    v_b = np.einsum("nji,nj->ni", traj.C_b_n, v)
    speed = np.linalg.norm(v_b, axis=1)
    beta = np.degrees(np.arcsin(np.clip(v_b[:, 1] / np.maximum(speed, 1e-9), -1.0, 1.0)))
    beta[speed < 1.0] = 0.0  # at rest (on the ground) sideslip is undefined
    return np.degrees(traj.euler_rad[:, 0]), gamma, beta, -traj.f_ib_b[:, 2] / G0_MPS2


