"""IMU simulation: ideal increments from a truth record, and the in-loop sensor corruption.

Ideal increments
----------------
:func:`synthesize` produces gyro and accelerometer *increments* (``Δθ_b`` rad, ``Δv_b`` m/s over
each IMU interval) by **exactly inverting the replicas' own discrete update** between consecutive
truth samples (the approach of pyins' trajectory-to-IMU generator): given the truth at ``k`` and
``k+1`` it solves the strapdown step of :mod:`pipeline.ins.strapdown` for the increments, with the
same Earth-rate, transport-rate, gravity and Coriolis terms evaluated the same way
(:mod:`pipeline.ins.navstep`).  An error-free replica then reproduces the truth to round-off,
whatever integrator produced the truth (JSBSim's AB2/AB3/Euler mix or an analytic trajectory).

For the gimballed platform it also gives ``Δv_n``: the specific-force velocity increment resolved
in the true NED frame, which is what accelerometers on a perfectly levelled, north-pointing
platform measure.

Attitude step inverted: ``C_b_e(k+1) = C_i_e(dt) C_b_e(k) exp([φ×])`` with the coning-corrected
rotation vector ``φ = Δθ_k + Δθ_(k−1) × Δθ_k / 12``; velocity step:
``Δv_n = (I − ½[ζ×]) C_b_n(k) (Δv + ½ Δθ × Δv + ⅙ Δθ × (Δθ × Δv) + (Δθ_(k−1) × Δv + Δv_(k−1) × Δθ) / 12)``
with ``ζ = ω_in_n dt`` (rotation of NED during the interval) and the two-sample sculling term.

Sensor corruption
-----------------
:func:`sensor_errors`, :func:`gravity_disturbance`, :func:`baro_error` (numba) produce one run's
realized errors for one interval inside the replica loops: random-constant bias and scale factor,
first-order Gauss-Markov and random-walk bias (states advanced in place), white noise (angle /
velocity random walk), per sensor axis; the gravity disturbance along the path; baro errors.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from pipeline.flight.trajectory import Trajectory
from pipeline.ins.jitmath import (JIT, JIT_INLINE, C_e_n_sc, dcm_to_rotvec, earth_rotation_dcm, force_term_sc,
                                  matTmul3, solve3)
from pipeline.usererror import UserError


@dataclass(frozen=True, eq=False)
class ImuIncrements:
    """Ideal IMU output over ``M`` intervals between ``M+1`` epochs.

    ``t_s (M+1,)`` epoch times, s; ``dtheta_b (M,3)`` rad and ``dv_b (M,3)`` m/s: body-frame
    gyro / accelerometer increments over ``[t_k, t_k+1]``; ``dv_n (M,3)`` m/s: the specific-force
    increment resolved in true NED (platform accelerometers); ``truth``: the truth record
    sub-sampled at the epochs (``M+1`` samples); ``rate_hz``: IMU rate; ``decimation``: truth
    samples per IMU interval.
    """

    t_s: np.ndarray
    dtheta_b: np.ndarray
    dv_b: np.ndarray
    dv_n: np.ndarray
    truth: Trajectory
    rate_hz: float
    decimation: int

    @property
    def dt_s(self) -> float:
        return 1.0 / self.rate_hz

    def __len__(self) -> int:
        return len(self.dtheta_b)


def divisor(truth_hz: float, rate_hz: float) -> int | None:
    """Truth samples per IMU interval when ``rate_hz`` (> 0) divides ``truth_hz``, else None."""
    ratio = truth_hz / rate_hz
    d = int(round(ratio))
    return d if d >= 1 and abs(ratio - d) <= 1e-6 * ratio else None


def imu_decimation(traj: Trajectory, rate_hz: float, where: str = "ins.imu_rate_hz") -> int:
    """Truth samples per IMU interval; :class:`UserError` unless ``rate_hz`` divides the truth
    rate (0 means the truth rate)."""
    if len(traj) < 3:
        raise UserError(f"the truth record has {len(traj)} samples; at least 3 are needed", where)
    truth_hz = 1.0 / traj.dt_s
    if rate_hz == 0:
        return 1
    if not rate_hz > 0:
        raise UserError(f"expected a positive IMU rate, got {rate_hz!r} Hz", where)
    d = divisor(truth_hz, rate_hz)
    if d is None:
        raise UserError(f"expected an IMU rate that divides the truth rate {truth_hz:g} Hz "
                        f"(e.g. {truth_hz:g}, {truth_hz / 2:g}, {truth_hz / 4:g} Hz); got {rate_hz:g} Hz", where)
    if (len(traj) - 1) // d < 2:
        raise UserError(f"IMU rate {rate_hz:g} Hz leaves fewer than 2 intervals in the flight", where)
    return d


@njit(**JIT)
def _invert(lat, lon, h, v, C_b_n, dt, Cie, dtheta, dv, dvn_out):
    M = len(lat) - 1
    b = np.empty(3)
    bp = np.empty(3)
    bm = np.empty(3)
    w = np.empty(3)
    Cen0 = np.empty((3, 3))
    Cen1 = np.empty((3, 3))
    Cbe0 = np.empty((3, 3))
    Cbe1 = np.empty((3, 3))
    T = np.empty((3, 3))
    R = np.empty((3, 3))
    Mx = np.empty((3, 3))
    u = np.empty(3)
    r = np.empty(3)
    phi = np.empty(3)
    a = np.zeros(3)  # previous dtheta
    c = np.zeros(3)  # previous dv
    C_e_n_sc(np.sin(lat[0]), np.cos(lat[0]), np.sin(lon[0]), np.cos(lon[0]), Cen1)
    matTmul3(Cen1, C_b_n[0], Cbe1)
    for k in range(M):
        for i in range(3):
            for j in range(3):
                Cen0[i, j] = Cen1[i, j]
                Cbe0[i, j] = Cbe1[i, j]
        sL, cL = np.sin(lat[k]), np.cos(lat[k])
        force_term_sc(sL, cL, h[k], v[k, 0], v[k, 1], v[k, 2], b, w)
        if k == 0:
            for i in range(3):
                bm[i] = b[i]
        else:
            for i in range(3):
                bm[i] = 1.5 * b[i] - 0.5 * bp[i]
        for i in range(3):
            bp[i] = b[i]
        # velocity: dvn = v1 - v0 - bm dt  ->  (I - [zeta x]/2) u = dvn
        for i in range(3):
            r[i] = (v[k + 1, i] - v[k, i]) - bm[i] * dt
        dvn_out[k, 0] = r[0]
        dvn_out[k, 1] = r[1]
        dvn_out[k, 2] = r[2]
        z0, z1, z2 = 0.5 * w[0] * dt, 0.5 * w[1] * dt, 0.5 * w[2] * dt
        Mx[0, 0] = 1.0
        Mx[0, 1] = z2
        Mx[0, 2] = -z1
        Mx[1, 0] = -z2
        Mx[1, 1] = 1.0
        Mx[1, 2] = z0
        Mx[2, 0] = z1
        Mx[2, 1] = -z0
        Mx[2, 2] = 1.0
        solve3(Mx, r, u)
        # attitude: exp([phi x]) = C_b_e0^T C_i_e(dt)^T C_b_e1
        C_e_n_sc(np.sin(lat[k + 1]), np.cos(lat[k + 1]), np.sin(lon[k + 1]), np.cos(lon[k + 1]), Cen1)
        matTmul3(Cen1, C_b_n[k + 1], Cbe1)
        matTmul3(Cie, Cbe1, T)
        matTmul3(Cbe0, T, R)
        dcm_to_rotvec(R, phi)
        # coning: (I + [a x]/12) dtheta = phi
        Mx[0, 0] = 1.0
        Mx[0, 1] = -a[2] / 12.0
        Mx[0, 2] = a[1] / 12.0
        Mx[1, 0] = a[2] / 12.0
        Mx[1, 1] = 1.0
        Mx[1, 2] = -a[0] / 12.0
        Mx[2, 0] = -a[1] / 12.0
        Mx[2, 1] = a[0] / 12.0
        Mx[2, 2] = 1.0
        solve3(Mx, phi, r)
        t0, t1, t2 = r[0], r[1], r[2]
        dtheta[k, 0], dtheta[k, 1], dtheta[k, 2] = t0, t1, t2
        # sculling: (I + [t x]/2 + [t x]^2/6 + [a x]/12) dv = C_b_n0^T u - (c x t)/12
        Cbn = C_b_n[k]
        for i in range(3):
            r[i] = Cbn[0, i] * u[0] + Cbn[1, i] * u[1] + Cbn[2, i] * u[2]
        r[0] -= (c[1] * t2 - c[2] * t1) / 12.0
        r[1] -= (c[2] * t0 - c[0] * t2) / 12.0
        r[2] -= (c[0] * t1 - c[1] * t0) / 12.0
        s0 = 0.5 * t0 + a[0] / 12.0
        s1 = 0.5 * t1 + a[1] / 12.0
        s2 = 0.5 * t2 + a[2] / 12.0
        # + [t x]^2 / 6 = (t t^T - |t|^2 I) / 6
        q = (t0 * t0 + t1 * t1 + t2 * t2) / 6.0
        Mx[0, 0] = 1.0 - q + t0 * t0 / 6.0
        Mx[0, 1] = -s2 + t0 * t1 / 6.0
        Mx[0, 2] = s1 + t0 * t2 / 6.0
        Mx[1, 0] = s2 + t1 * t0 / 6.0
        Mx[1, 1] = 1.0 - q + t1 * t1 / 6.0
        Mx[1, 2] = -s0 + t1 * t2 / 6.0
        Mx[2, 0] = -s1 + t2 * t0 / 6.0
        Mx[2, 1] = s0 + t2 * t1 / 6.0
        Mx[2, 2] = 1.0 - q + t2 * t2 / 6.0
        solve3(Mx, r, u)
        dv[k, 0], dv[k, 1], dv[k, 2] = u[0], u[1], u[2]
        a[0], a[1], a[2] = t0, t1, t2
        c[0], c[1], c[2] = u[0], u[1], u[2]


def synthesize(traj: Trajectory, rate_hz: float = 0.0, where: str = "ins.imu_rate_hz") -> ImuIncrements:
    """Ideal increments at ``rate_hz`` (must divide the truth rate; 0 = truth rate) that make the
    replicas reproduce ``traj`` exactly (to round-off).  ``where`` names the setting in errors."""
    d = imu_decimation(traj, rate_hz, where)
    m = (len(traj) - 1) // d
    sub = traj.slice(0, m * d + 1, d)
    dt = sub.dt_s
    M = len(sub) - 1
    dtheta = np.empty((M, 3))
    dv = np.empty((M, 3))
    dvn = np.empty((M, 3))
    _invert(np.ascontiguousarray(sub.lat_rad), np.ascontiguousarray(sub.lon_rad),
            np.ascontiguousarray(sub.alt_m), np.ascontiguousarray(sub.v_eb_n),
            np.ascontiguousarray(sub.C_b_n), dt, earth_rotation_dcm(dt), dtheta, dv, dvn)
    return ImuIncrements(sub.t_s.copy(), dtheta, dv, dvn, sub, 1.0 / dt, d)


# ------------------------------------------------------------------ in-loop corruption (numba)
# Conventions of pipeline.errors.sources: a sensor error is measured minus true,
# measured = (1 + s) true + e, with e = bias + Gauss-Markov + random walk (+ white noise).
# Per-run realized constants P, indices:
P_GBIAS, P_GSF, P_ABIAS, P_ASF, P_BARO = 0, 3, 6, 9, 12
NP = 13
# Process parameters Q (the same for every run), indices:
Q_GPHI, Q_GQ, Q_GRW, Q_GWHITE = 0, 3, 6, 9
Q_APHI, Q_AQ, Q_ARW, Q_AWHITE = 12, 15, 18, 21
Q_BPHI, Q_BQ, Q_BWHITE = 24, 25, 26
NQ = 27
# Standard-normal columns per step (drawn from each run's Generator):
W_GGM, W_GRW, W_GWHITE, W_AGM, W_ARW, W_AWHITE, W_DG, W_BGM, W_BWHITE = 0, 3, 6, 9, 12, 15, 18, 21, 22
NW = 23
# Error-process states inside a replica's state vector (after the navigation part):
E_GGM, E_GRW, E_AGM, E_ARW, E_DG, E_BGM = 18, 21, 24, 27, 30, 33
E_END = 34


@njit(**JIT_INLINE)
def sensor_errors(s, P, Q, w, dt, eg, ea):
    """This interval's additive gyro and accelerometer increment errors (rad, m/s; sensor axes)
    into ``eg, ea``: ``(bias + x_GM + x_RW) dt + σ_white,k w``, where the Gauss-Markov and random
    walk states at the start of the interval are then advanced in place (exact samplers of
    :mod:`pipeline.errors.sources`: ``x ← φ x + q w`` and ``x ← x + q w``)."""
    for i in range(3):
        eg[i] = (P[P_GBIAS + i] + s[E_GGM + i] + s[E_GRW + i]) * dt + Q[Q_GWHITE + i] * w[W_GWHITE + i]
        ea[i] = (P[P_ABIAS + i] + s[E_AGM + i] + s[E_ARW + i]) * dt + Q[Q_AWHITE + i] * w[W_AWHITE + i]
        s[E_GGM + i] = Q[Q_GPHI + i] * s[E_GGM + i] + Q[Q_GQ + i] * w[W_GGM + i]
        s[E_AGM + i] = Q[Q_APHI + i] * s[E_AGM + i] + Q[Q_AQ + i] * w[W_AGM + i]
        s[E_GRW + i] += Q[Q_GRW + i] * w[W_GRW + i]
        s[E_ARW + i] += Q[Q_ARW + i] * w[W_ARW + i]


@njit(**JIT_INLINE)
def gravity_disturbance(s, k, w, dg_phi, dg_q, gD, out):
    """True minus model gravity ``δg_n = (−g_D ξ, −g_D ζ, Δg)`` (m/s², NED) over interval ``k``
    into ``out``; the states ξ, ζ (rad), Δg (m/s²) are then advanced: ``x ← φ_k x + q_k w``
    (spatial Gauss-Markov converted with the distance flown in the interval)."""
    out[0] = -gD[k] * s[E_DG]
    out[1] = -gD[k] * s[E_DG + 1]
    out[2] = s[E_DG + 2]
    for i in range(3):
        s[E_DG + i] = dg_phi[k, i] * s[E_DG + i] + dg_q[k, i] * w[W_DG + i]


@njit(**JIT_INLINE)
def baro_error(s, P, Q, w):
    """Baro altitude error of this sample (m): bias + Gauss-Markov + white; GM advanced."""
    e = P[P_BARO] + s[E_BGM] + Q[Q_BWHITE] * w[W_BWHITE]
    s[E_BGM] = Q[Q_BPHI] * s[E_BGM] + Q[Q_BQ] * w[W_BGM]
    return e


def ideal_rates_check(imu: ImuIncrements) -> tuple[np.ndarray, np.ndarray]:
    """``(Δθ/dt − ω_ib_b, Δv/dt − f_ib_b)`` against the truth samples at the interval starts,
    ``(M,3)`` each — a diagnostic for the synthesized increments (see the tests for the bound)."""
    dt = imu.dt_s
    tr = imu.truth
    return imu.dtheta_b / dt - tr.omega_ib_b[:-1], imu.dv_b / dt - tr.f_ib_b[:-1]


__all__ = ["ImuIncrements", "synthesize", "imu_decimation", "sensor_errors", "gravity_disturbance", "baro_error"]
