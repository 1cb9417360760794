"""Monte Carlo of the GNSS-aided INS: the nonlinear replicas corrected by the error-state filter.

Each run is a nonlinear replica (:mod:`pipeline.ins.strapdown` or :mod:`pipeline.ins.platform`)
with its own realized sensor errors (:func:`pipeline.ins.realize.realize`, the same seed recipe
as the free-inertial Monte Carlo, so run ``r`` has the same IMU in both), flown step by step over
the covariance stage's steps.  At every GNSS update (the LinCov schedule) the run's
measurement is simulated, the filter's gain applied and the estimate fed back (closed loop):

* measurement (position, and velocity if measured): ``z = H x + v`` with ``x`` the run's actual
  error (computed minus true, at the update's IMU epoch), ``v ~ N(0, R)`` drawn from the run's
  own measurement generator ``SeedSequence(seed, spawn_key=(run, 2))`` (the third child of the
  run's sequence; its first two drive the sensor errors);
* estimate ``x̂ = K z`` (``K``: the filter's gain of that update, :class:`LinCovResult.gains`);
* feedback, navigation states: velocity and position minus ``x̂``, attitude rotated by the
  estimated tilt (strapdown ``C_b_n ← exp([ψ̂×]) C_b_n``, platform ``C_p_e ← C_p_e exp(−[ψ̂×])``);
  sensor states: the estimate is added to the run's compensation ``ĉ`` (biases and scale
  factors subtracted from the IMU output, the gravity-disturbance estimate from the computer's
  gravity, the baro bias from the baro altitude), which between updates follows the filter
  model's own dynamics (``ĉ ← e^{−Δt/τ} ĉ`` for a Gauss-Markov state; applied at mid-step).

The gain and the filter covariance are those of the LinCov recursion along the reference
trajectory, the same for every run: the filter is linearized about the truth, which is the EKF
to first order (the closed loop keeps each run within metres and milliradians of it).  What the
runs add is everything the linear analysis leaves out: the nonlinear navigation equations, the
realized (not covariance-propagated) sensor errors, the discrete feedback of each estimate.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from pipeline.concurrency import thread_map
from pipeline.ins import navstep as ns
from pipeline.ins import platform as pf
from pipeline.ins import realize as rz
from pipeline.ins import replica
from pipeline.ins import strapdown as sd
from pipeline.ins.config import vertical_of
from pipeline.ins.imu import NP, P_ABIAS, P_ASF, P_BARO, P_GBIAS, P_GSF, ImuIncrements
from pipeline.ins.jitmath import JIT, C_e_n_sc, rotvec_to_dcm

# kinds of the filter's sensor states (how an estimate is fed back)
K_GYRO, K_ACCEL, K_GYRO_SF, K_ACCEL_SF, K_GRAVITY, K_BARO, K_BARO_AIDING = range(7)
MEASUREMENT_CHILD = 2  # SeedSequence(seed, spawn_key=(run, 2)): the run's GNSS noise


def feedback_kinds(labels: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``(kind, axis)`` per filter sensor state label (``"gyro.bias.x"``, ``"gravity.xi"``, …)."""
    kind, axis = [], []
    for lab in labels:
        parts = lab.split(".")
        if parts[0] in ("gyro", "accel"):
            sf = parts[1] == "scale_factor"
            kind.append({("gyro", False): K_GYRO, ("accel", False): K_ACCEL, ("gyro", True): K_GYRO_SF,
                         ("accel", True): K_ACCEL_SF}[(parts[0], sf)])
            axis.append("xyz".index(parts[2]))
        elif parts[0] == "gravity":
            kind.append(K_GRAVITY)
            axis.append(("xi", "zeta", "anomaly").index(parts[1]))
        elif lab == "aiding.baro_bias":  # the baro altimeter measured by the filter: its compensation
            kind.append(K_BARO_AIDING)  # corrects the measurement
            axis.append(0)
        elif parts[0] == "baro":
            kind.append(K_BARO)
            axis.append(0)
        else:
            raise ValueError(f"no feedback for filter state {lab!r}")
    return np.array(kind, np.int64), np.array(axis, np.int64)


@njit(**JIT)
def _error_row(mech, s, refk, lat, lon, h, v, out, C):
    """Error states (dv(3), dL, dλ, ψ(3), dh) of state ``s`` against the truth at one epoch."""
    if mech == 0:
        sd.write_output(s, refk, out, C)
    else:
        pf.write_output(s, refk, out, C)
    la, lo, hh = out[0], out[1], out[2]
    p0, p1, p2 = out[6], out[7], out[8]
    out[0] = out[3] - v[0]
    out[1] = out[4] - v[1]
    out[2] = out[5] - v[2]
    out[3] = la - lat
    out[4] = lo - lon
    out[5], out[6], out[7] = p0, p1, p2
    out[8] = hh - h


@njit(**JIT)
def _yaw_error(row, Ct, C):
    """Computed minus true yaw (rad, wrapped to ±π) for the tilt ``row[5:8]`` at true attitude
    ``Ct``: the computed attitude is ``exp(−[ψ×]) C_b_n`` (``C``: a 3x3 work array)."""
    rotvec_to_dcm(-row[5], -row[6], -row[7], C)
    c00 = C[0, 0] * Ct[0, 0] + C[0, 1] * Ct[1, 0] + C[0, 2] * Ct[2, 0]
    c10 = C[1, 0] * Ct[0, 0] + C[1, 1] * Ct[1, 0] + C[1, 2] * Ct[2, 0]
    d = math.atan2(c10, c00) - math.atan2(Ct[1, 0], Ct[0, 0])
    return (d + math.pi) % (2.0 * math.pi) - math.pi


@njit(**JIT)
def _feedback(mech, s, xh, n):
    """Correct the navigation state ``s`` by the estimate ``xh[:n]`` (velocity, position, tilt)."""
    s[ns.VN] -= xh[0]
    s[ns.VE] -= xh[1]
    s[ns.VD] -= xh[2]
    h = s[ns.H] - xh[8] if n == 9 else s[ns.H]
    ns.set_position(s, s[ns.LAT] - xh[3], s[ns.LON] - xh[4], h)
    E = np.empty((3, 3))
    if mech == 0:  # C_b_n <- exp([psi x]) C_b_n, C_b_e = C_e_n^T C_b_n
        rotvec_to_dcm(xh[5], xh[6], xh[7], E)
        B = np.empty((3, 3))
        for i in range(3):
            for j in range(3):
                B[i, j] = E[i, 0] * s[sd.CBN + j] + E[i, 1] * s[sd.CBN + 3 + j] + E[i, 2] * s[sd.CBN + 6 + j]
        Cen = np.empty((3, 3))
        C_e_n_sc(s[ns.SL], s[ns.CL], s[ns.SLON], s[ns.CLON], Cen)
        for i in range(3):
            for j in range(3):
                s[sd.CBN + 3 * i + j] = B[i, j]
                s[sd.CBE + 3 * i + j] = Cen[0, i] * B[0, j] + Cen[1, i] * B[1, j] + Cen[2, i] * B[2, j]
    else:  # C_p_e <- C_p_e exp(-[psi x])
        rotvec_to_dcm(-xh[5], -xh[6], -xh[7], E)
        B = np.empty((3, 3))
        for i in range(3):
            for j in range(3):
                B[i, j] = s[pf.CPE + 3 * i] * E[0, j] + s[pf.CPE + 3 * i + 1] * E[1, j] + s[pf.CPE + 3 * i + 2] * E[2, j]
        for i in range(3):
            for j in range(3):
                s[pf.CPE + 3 * i + j] = B[i, j]


@njit(**JIT)
def filter_run(mech, kb, upd, K, hcol, hval, rows_on, offs, baro_row, heading_row, Cbn_t, decay, kind, axis, n,
               dt, Cie, incr0, incr1, ref, h_ref, vmode, k1, k2, k3, s, P0r, Q, rng, active,
               dg_phi, dg_q, gD, out_every, OUT, lat_t, lon_t, h_t, v_t, Z, PRI, POST):
    """One closed-loop run over the boundaries ``kb (C+1,)`` (IMU epochs); ``upd (C+1,)`` the
    update index at each boundary (−1: none); ``K (E, m_f, p)`` the gains, ``hcol (p, 2)``,
    ``hval (E, p, 3)`` the rows (their navigation entries are used: a sensor bias of the aiding
    itself is in ``offs``), ``rows_on (E, p)`` the rows measured, ``offs (E, p)`` this run's
    measurement errors (noise, and minus the baro bias on ``baro_row``); on ``heading_row`` the
    exact difference of the computed and true yaw (``Cbn_t (M+1,3,3)`` the true attitude,
    computed ``exp(−[ψ×]) C_b_n``) instead of the row's linearization; ``decay (C, m_f − n)``
    the filter model's transition of each sensor state per step; ``kind, axis`` their feedback
    (:func:`feedback_kinds`).  Fills ``Z (E, p)`` innovations, ``PRI, POST (E, 9)`` the errors
    before and after each update, ``OUT`` as the replica kernels do.  Returns −1 or the epoch
    of divergence."""
    ms = kind.shape[0]
    comp = np.zeros(ms)
    Pr = P0r.copy()
    gc = np.zeros(3)
    row = np.empty(9)
    C = np.empty((3, 3))
    p = hcol.shape[0]
    z = np.empty(p)
    xh = np.empty(n + ms)
    M = gD.shape[0]
    nb = kb.shape[0]
    for c in range(nb):
        if c > 0:
            k0 = kb[c - 1]
            m = kb[c] - k0
            for i in range(NP):
                Pr[i] = P0r[i]
            gc[0] = 0.0
            gc[1] = 0.0
            gc[2] = 0.0
            g = gD[min(k0, M - 1)]
            for i in range(ms):
                v = comp[i] * math.sqrt(decay[c - 1, i])  # the compensation at mid-step
                kd, a = kind[i], axis[i]
                if kd == 0:
                    Pr[P_GBIAS + a] -= v
                elif kd == 1:
                    Pr[P_ABIAS + a] -= v
                elif kd == 2:
                    Pr[P_GSF + a] -= v
                elif kd == 3:
                    Pr[P_ASF + a] -= v
                elif kd == 4:  # δg_n = (-g ξ, -g ζ, Δg)
                    gc[a] += -g * v if a < 2 else v
                else:
                    Pr[P_BARO] -= v
            if m > 0:
                if mech == 0:
                    res = sd.run_one(k0, m, dt, Cie, incr0, incr1, ref, h_ref, vmode, k1, k2, k3, s, Pr, Q, rng,
                                     active, dg_phi, dg_q, gD, gc, out_every, OUT)
                else:
                    res = pf.run_one(k0, m, dt, Cie, incr0, ref, h_ref, vmode, k1, k2, k3, s, Pr, Q, rng,
                                     active, dg_phi, dg_q, gD, gc, out_every, OUT)
                if res >= 0:
                    return res
            for i in range(ms):
                comp[i] *= decay[c - 1, i]
        j = upd[c]
        if j < 0:
            continue
        k = kb[c]
        _error_row(mech, s, ref[k], lat_t[k], lon_t[k], h_t[k], v_t[k], row, C)
        for i in range(9):
            PRI[j, i] = row[i]
        for i in range(p):
            z[i] = 0.0
            if rows_on[j, i]:
                if i == heading_row:
                    z[i] = _yaw_error(row, Cbn_t[k], C) + offs[j, i]
                    continue
                for t in range(hcol.shape[1]):
                    if hcol[i, t] < n and hval[j, i, t] != 0.0:
                        z[i] += hval[j, i, t] * row[hcol[i, t]]
                z[i] += offs[j, i]
        if baro_row >= 0 and rows_on[j, baro_row]:
            for i in range(ms):
                if kind[i] == K_BARO_AIDING:  # the filter's baro-bias estimate corrects the baro altitude
                    z[baro_row] += comp[i]
        for i in range(p):
            Z[j, i] = z[i]
        for a in range(n + ms):
            acc = 0.0
            for b in range(p):
                acc += K[j, a, b] * z[b]
            xh[a] = acc
        _feedback(mech, s, xh, n)
        for i in range(ms):
            comp[i] += xh[n + i]
        _error_row(mech, s, ref[k], lat_t[k], lon_t[k], h_t[k], v_t[k], row, C)
        for i in range(9):
            POST[j, i] = row[i]
    return -1


@dataclass(frozen=True, eq=False)
class FilterMonteCarlo:
    """``runs`` closed-loop runs: ``t_s (K,)`` output epochs and ``err (R, K, 9)`` the error
    states there (before any update at that epoch; NaN rows for diverged runs); at the updates
    (boundaries ``update_boundary (E,)``, times ``update_t_s``): ``prior, post (R, E, 9)`` and the
    innovations ``innov (R, E, p)``; ``alive (R,)``; ``seed``; ``run_steps``, ``elapsed_s``."""

    mechanization: str
    vertical: str
    t_s: np.ndarray
    err: np.ndarray
    update_boundary: np.ndarray
    update_t_s: np.ndarray
    prior: np.ndarray
    post: np.ndarray
    innov: np.ndarray
    alive: np.ndarray
    diverged_at: np.ndarray
    seed: int
    out_every: int
    run_steps: int
    elapsed_s: float

    @property
    def used(self) -> int:
        return int(self.alive.sum())


def measurement_errors(seed: int, runs: int, res, baro=None) -> np.ndarray:
    """``(runs, E, p)`` measurement errors at the updates: ``σ w`` on every row (``σ`` of each
    update, epochs averaged), and on the baro row minus the altimeter's bias, a Gauss-Markov
    sampled exactly at the updates that measure it.  Run ``r`` draws from
    ``SeedSequence(seed, spawn_key=(r, MEASUREMENT_CHILD))``: first the ``(E, p)`` noise normals,
    then the bias' initial normal and one per later baro update."""
    sig = np.sqrt(np.einsum("eii->ei", res.noise_cov))
    E, p = sig.shape
    out = np.empty((runs, E, p))
    on_b = np.flatnonzero(res.active[:, res.baro_row]) if res.baro_row >= 0 else np.zeros(0, int)
    biased = baro is not None and baro.bias_sigma_m > 0 and len(on_b)
    if biased:
        tb = res.t_s[np.flatnonzero(res.measured)][on_b]
        phi = np.exp(-np.diff(tb) / baro.bias_tau_s)
    wb = np.empty((runs, len(on_b)))
    for r in range(runs):  # each run's stream, in its documented order
        g = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(r, MEASUREMENT_CHILD))))
        out[r] = sig * g.standard_normal((E, p))
        if biased:
            wb[r] = g.standard_normal(len(on_b))
    if biased:  # the bias' Gauss-Markov recursion over the baro updates, all runs at once
        b = np.empty_like(wb)
        b[:, 0] = baro.bias_sigma_m * wb[:, 0]
        q = baro.bias_sigma_m * np.sqrt(1.0 - phi ** 2)
        for i in range(1, len(on_b)):
            b[:, i] = phi[i - 1] * b[:, i - 1] + q[i - 1] * wb[:, i]
        out[:, on_b, res.baro_row] -= b
    return out


def run(imu: ImuIncrements, sm, res, sources, runs: int, seed: int, output_interval_s: float = 1.0,
        workers: int = 1, where: str = "aiding", baro=None) -> FilterMonteCarlo:
    """``runs`` closed-loop runs along ``sm`` (the LinCov's step model) with the gains of ``res``
    (:class:`pipeline.aided.lincov.LinCovResult`), the truth error model ``sources`` and the
    baro altimeter ``baro`` (:class:`pipeline.aided.lincov.Baro`) if the filter measures one."""
    n = sm.config.states
    mech = sm.config.mechanization
    vertical = vertical_of(sm.config)
    tau = sm.config.baro_tau_s if vertical == "baro" else None
    oe = max(1, int(round(output_interval_s / imu.dt_s)))
    inputs = rz.realize(sources, imu, runs, seed, where, model=sm.config)  # an alignment's tilts as LinCov's P0
    pr = replica.prepare(imu, mech, inputs, vertical, tau, 2, oe)
    M = pr.M
    d = imu.decimation
    kb = np.minimum(np.rint(np.asarray(sm.index) / d).astype(np.int64), M)
    kb = np.maximum.accumulate(kb)
    ub = np.flatnonzero(res.measured)
    upd = np.full(len(kb), -1, np.int64)
    upd[ub] = np.arange(len(ub))
    K = np.ascontiguousarray(res.gains)
    E, _, p = K.shape
    offs = measurement_errors(seed, runs, res, baro)
    hval = np.ascontiguousarray(res.h_values)
    rows_on = np.ascontiguousarray(res.active)
    kind, axis = feedback_kinds(res.labels_filter[n:])
    decay = np.ascontiguousarray(res.filter_decay)
    tr = imu.truth
    lat_t, lon_t, h_t = (np.ascontiguousarray(a) for a in (tr.lat_rad, tr.lon_rad, tr.alt_m))
    v_t = np.ascontiguousarray(tr.v_eb_n)
    Cbn_t = np.ascontiguousarray(tr.C_b_n)
    Z = np.full((runs, E, p), np.nan)
    PRI = np.full((runs, E, 9), np.nan)
    POST = np.full((runs, E, 9), np.nan)
    diverged = np.full(runs, -1, np.int64)
    m_code = 0 if mech == "strapdown" else 1
    incr1 = pr.incr[1] if m_code == 0 else pr.incr[0]
    k1, k2, k3 = pr.gains

    def one(r):
        diverged[r] = filter_run(m_code, kb, upd, K, res.h_columns, hval, rows_on, offs[r], res.baro_row,
                                 res.heading_row, Cbn_t, decay, kind, axis, n,
                                 pr.dt, pr.Cie, pr.incr[0], incr1, pr.ref, pr.h_ref, pr.vmode, k1, k2, k3, pr.S[r],
                                 pr.P[r], pr.Q, pr.rng(r), pr.active, pr.dg_phi, pr.dg_q, pr.gD, oe, pr.OUT[r],
                                 lat_t, lon_t, h_t, v_t, Z[r], PRI[r], POST[r])

    t0 = time.perf_counter()
    thread_map(one, range(runs), workers)
    elapsed = time.perf_counter() - t0
    alive = diverged < 0
    Kout = pr.OUT.shape[1]
    err = replica.error_states(pr.OUT, tr, oe)
    err[~alive] = np.nan
    if n == 8:
        err[..., 8] = np.nan
    t_rel = imu.t_s - imu.t_s[0]
    return FilterMonteCarlo(mech, vertical, t_rel[::oe][:Kout], err, ub, (sm.t_s - sm.t_s[0])[ub], PRI, POST, Z,
                            alive, diverged, seed, oe, runs * M, elapsed)
