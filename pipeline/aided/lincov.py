"""Closed-loop linear covariance analysis (LinCov) of a GNSS-aided INS.

An error-state Kalman filter on the project's own error model (the covariance stage's step model
and augmentation, :mod:`pipeline.model.covariance`) estimates the navigation and sensor errors
from GNSS position (and velocity) and feeds its estimate back (closed loop).  Two models:

* the **truth** model — the scenario's ``[imu]`` sources, augmented states ``x (m_t)``;
* the **filter** model — its own tuning (``[aiding] filter_grade``, default the same), states
  ``x̂ (m_f)``; ``N (m_t × m_f)`` maps a filter correction onto the truth states it corrects
  (navigation states one to one, sensor states with the same label).

Between measurements ``P ← Φ P Φᵀ + Q_d`` for both.  At a measurement ``z = H_t x + v``
(``v ~ N(0, R_t)``) the filter's gain ``K = P_f H_fᵀ (H_f P_f H_fᵀ + R_f)⁻¹`` is applied and the
correction fed back, ``x ← (I − N K H_t) x − N K v``, so the covariance of the *true* error is

    P_t ← A P_t Aᵀ + N K R_t Kᵀ Nᵀ,   A = I − N K H_t,

and the filter's own ``P_f ← (I − K H_f) P_f (I − K H_f)ᵀ + K R_f Kᵀ`` (Joseph).  When the two
models are the same, ``N = I`` and the two coincide (tested).  Given the gains, ``P_t`` is
linear in the initial covariance, the process noise and the measurement noise: propagating each
part alone with the same gains gives the closed-loop error budget, whose parts sum to the total.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.errors.sources import ErrorSources
from pipeline.model import earth_cs
import numba

from pipeline.model import covariance as cv
from pipeline.model.covariance import Augmented, StepModel, augment


@dataclass(frozen=True, eq=False)
class LinCovResult:
    """At the step boundaries ``t_s (S+1,)``: the true error's navigation covariance ``P_true
    (S+1, n, n)`` and the filter's ``P_filter``; ``measured (S+1,)`` whether an update happened
    at that boundary; ``parts``: ``{name: (S+1, n, n)}`` the budget (true error), summing to
    ``P_true``; ``P_NE_true_m2 (S+1, 2, 2)`` horizontal position covariance in metres."""

    t_s: np.ndarray
    P_true: np.ndarray
    P_true_prior: np.ndarray  # before the update at each boundary (= P_true where none)
    P_filter: np.ndarray
    P_NE_true_m2: np.ndarray
    P_NE_filter_m2: np.ndarray
    sigma_v_true_m: np.ndarray
    measured: np.ndarray
    parts: dict
    labels_truth: tuple
    labels_filter: tuple
    P_NE_true_prior_m2: np.ndarray = None
    parts_prior: dict = None
    metres: np.ndarray = None  # (S+1, 3) metres per unit of δL, δλ, δh (_metres)
    gains: np.ndarray = None  # (E, m_f, p) the filter's gain at each update (boundaries np.flatnonzero(measured))
    innov_cov_filter: np.ndarray = None  # (E, p, p) H P_f⁻ Hᵀ + R: what the filter expects of its innovations
    innov_cov_true: np.ndarray = None  # (E, p, p) H_t P_t⁻ H_tᵀ + R: what they are
    noise_cov: np.ndarray = None  # (E, p, p) R of each update (epochs averaged: R / count)
    filter_decay: np.ndarray = None  # (S, m_f − n) each filter sensor state's transition over each step

    @property
    def sigma_h_true_m(self) -> np.ndarray:
        return np.sqrt(np.maximum(self.P_NE_true_m2[:, 0, 0] + self.P_NE_true_m2[:, 1, 1], 0.0))

    @property
    def sigma_h_filter_m(self) -> np.ndarray:
        return np.sqrt(np.maximum(self.P_NE_filter_m2[:, 0, 0] + self.P_NE_filter_m2[:, 1, 1], 0.0))


def _metres(sm: StepModel):
    """Per boundary ``(S+1, 3)``: metres per unit of δL, δλ and δh (down: −1)."""
    lat, alt = sm.lat_rad, sm.alt_m
    R_N, R_E, _, _ = earth_cs.radii(lat, sm.config.earth_model)
    return np.column_stack([R_N + alt, (R_E + alt) * np.cos(lat), -np.ones_like(lat)])


def measurement_matrix(sm: StepModel, k: int, m: int, vel: bool, metres: np.ndarray | None = None) -> np.ndarray:
    """``H (p, m)`` of GNSS position north/east(/down) in metres (and NED velocity) at boundary k
    (``metres``: :func:`_metres` of ``sm``, computed once by the caller)."""
    n = sm.config.states
    sc = (metres if metres is not None else _metres(sm))[k]
    rows = []
    for i, col in enumerate((3, 4)):
        r = np.zeros(m)
        r[col] = sc[i]
        rows.append(r)
    if n == 9:
        r = np.zeros(m)
        r[8] = -1.0
        rows.append(r)
    if vel:
        for j in range(3 if n == 9 else 2):
            r = np.zeros(m)
            r[j] = 1.0
            rows.append(r)
    return np.array(rows)


def noise_matrix(pos_sigma_m, vel_sigma_mps: float, n: int, count: int) -> np.ndarray:
    """``R`` matching :func:`measurement_matrix`; ``count`` GNSS epochs averaged into one update."""
    d = list(np.square(pos_sigma_m[: (3 if n == 9 else 2)]))
    if vel_sigma_mps > 0:
        d += [vel_sigma_mps ** 2] * (3 if n == 9 else 2)
    return np.diag(d) / max(count, 1)


def embed(aug_part: Augmented, labels: tuple) -> tuple[np.ndarray, np.ndarray]:
    """``(P0, Qc)`` of one source's augmentation in the full truth state vector (by label)."""
    idx = [labels.index(lab) for lab in aug_part.labels]
    m = len(labels)
    S = aug_part.Qc.shape[0]
    P0 = np.zeros((m, m))
    Qc = np.zeros((S, m, m))
    ii = np.ix_(idx, idx)
    P0[ii] = aug_part.P0
    Qc[(slice(None),) + ii] = aug_part.Qc
    return P0, Qc


@numba.njit(cache=True)
def _discrete(A, B, d, Qn, q, dtk, b, Phi, Qd, Phis):
    """Φ, Q_d of one step (:mod:`pipeline.model.covariance` structured series with scaling and
    squaring); ``Phis[i]`` the sub-step transitions of the squarings (for more noise parts);
    returns ``(Phi, Qd, squarings, h, K)``."""
    s, K = cv.substeps(b)
    h = dtk / 2.0**s
    cv.structured_phi(A, B, d, h, K, Phi)
    cv.structured_qd(A, B, d, Qn, q, h, K, Qd)
    for i in range(s):
        Phis[i] = Phi
        Qd = Phi @ Qd @ Phi.T + Qd
        Phi = Phi @ Phi
    return Phi, Qd, s, h, K


@numba.njit(cache=True)
def _update(P, Kg, hcol, hval, S):
    """``P − X − Xᵀ + K S Kᵀ`` with ``X = K H P`` (``H`` one nonzero per row: ``hcol, hval``):
    ``(I − K H) P (I − K H)ᵀ + K R Kᵀ`` when ``S = H P Hᵀ + R`` (Joseph form, expanded)."""
    m = P.shape[0]
    p = hcol.shape[0]
    HP = np.empty((p, m))
    for i in range(p):
        for j in range(m):
            HP[i, j] = hval[i] * P[hcol[i], j]
    X = Kg @ HP
    out = P - X - X.T + Kg @ S @ Kg.T
    return 0.5 * (out + out.T)


@numba.njit(cache=True)
def _hph(P, hcol, hval):
    p = hcol.shape[0]
    out = np.empty((p, p))
    for i in range(p):
        for j in range(p):
            out[i, j] = hval[i] * hval[j] * P[hcol[i], hcol[j]]
    return out


@numba.njit(cache=True)
def _kernel(At, Bt, dt_, Qnt, qt, bt, Af, Bf, df, Qnf, qf, bf, same, dts, P0t, P0f, measured, hcol, hval_k,
            rdiag, tmap, n, Qn_parts, q_parts, has_q, P0_parts, budget):
    S = dts.shape[0]
    mt = n + dt_.shape[1]
    mf = n + df.shape[1]
    p = hcol.shape[0]
    E = 0
    for k in range(S + 1):
        if measured[k]:
            E += 1
    out_t = np.empty((S + 1, n, n))
    pri_t = np.empty((S + 1, n, n))
    out_f = np.empty((S + 1, n, n))
    gains = np.empty((E, mf, p))
    Sf_all = np.empty((E, p, p))
    St_all = np.empty((E, p, p))
    C = P0_parts.shape[0]
    Pc = np.zeros((C + 1, mt, mt))
    for c in range(C):
        Pc[c] = P0_parts[c]
    out_c = np.empty((C + 1, S + 1, n, n)) if budget else np.empty((0, 0, n, n))
    pri_c = np.empty((C + 1, S + 1, n, n)) if budget else np.empty((0, 0, n, n))
    Pt = P0t.copy()
    Pf = P0f.copy()
    Phi = np.empty((mt, mt))
    Qd = np.empty((mt, mt))
    Phis = np.empty((40, mt, mt))
    Phif = np.empty((mf, mf))
    Qdf = np.empty((mf, mf))
    Phisf = np.empty((40, mf, mf))
    Qc = np.empty((mt, mt))
    hval = np.empty(p)
    j = 0
    for k in range(S + 1):
        if k > 0:
            Phi_, Qd_, s, h, K = _discrete(At[k - 1], Bt[k - 1], dt_[k - 1], Qnt[k - 1], qt[k - 1], dts[k - 1],
                                           bt[k - 1], Phi, Qd, Phis)
            Pt = Phi_ @ Pt @ Phi_.T + Qd_
            Pt = 0.5 * (Pt + Pt.T)
            if same:
                Pf = Pt.copy()
            else:
                Phif_, Qdf_, _, _, _ = _discrete(Af[k - 1], Bf[k - 1], df[k - 1], Qnf[k - 1], qf[k - 1], dts[k - 1],
                                                 bf[k - 1], Phif, Qdf, Phisf)
                Pf = Phif_ @ Pf @ Phif_.T + Qdf_
                Pf = 0.5 * (Pf + Pf.T)
            if budget:
                for c in range(C + 1):
                    Pc[c] = Phi_ @ Pc[c] @ Phi_.T
                    if c < C and has_q[c]:
                        cv.structured_qd(At[k - 1], Bt[k - 1], dt_[k - 1], Qn_parts[c, k - 1], q_parts[c, k - 1],
                                         h, K, Qc)
                        Qx = Qc.copy()
                        for i in range(s):
                            Qx = Phis[i] @ Qx @ Phis[i].T + Qx
                        Pc[c] += Qx
        pri_t[k] = Pt[:n, :n]
        if budget:
            for c in range(C + 1):
                pri_c[c, k] = Pc[c, :n, :n]
        if measured[k]:
            for i in range(p):
                hval[i] = hval_k[k, i]
            R = np.diag(rdiag[k])
            Sf = _hph(Pf, hcol, hval) + R
            St = _hph(Pt, hcol, hval) + R
            PHt = np.empty((mf, p))
            for a in range(mf):
                for b in range(p):
                    PHt[a, b] = Pf[a, hcol[b]] * hval[b]
            Kf = PHt @ np.linalg.inv(Sf)
            NK = np.zeros((mt, p))
            for a in range(mf):
                if tmap[a] >= 0:
                    NK[tmap[a]] = Kf[a]
            gains[j] = Kf
            Sf_all[j] = Sf
            St_all[j] = St
            Pt = _update(Pt, NK, hcol, hval, St)
            Pf = Pt.copy() if same else _update(Pf, Kf, hcol, hval, Sf)
            if budget:
                for c in range(C + 1):
                    Sc = _hph(Pc[c], hcol, hval)
                    if c == C:
                        Sc = Sc + R
                    Pc[c] = _update(Pc[c], NK, hcol, hval, Sc)
            j += 1
        out_t[k] = Pt[:n, :n]
        out_f[k] = Pf[:n, :n]
        if budget:
            for c in range(C + 1):
                out_c[c, k] = Pc[c, :n, :n]
    return out_t, pri_t, out_f, gains, Sf_all, St_all, out_c, pri_c


def measurement_rows(n: int, vel: bool) -> np.ndarray:
    """The state column each GNSS row measures: position north, east (, down), then velocity."""
    cols = [3, 4] + ([8] if n == 9 else [])
    if vel:
        cols += [0, 1, 2][: (3 if n == 9 else 2)]
    return np.array(cols, np.int64)


def run(sm: StepModel, truth: ErrorSources, filt: ErrorSources, measured: np.ndarray, counts: np.ndarray,
        pos_sigma_m, vel_sigma_mps: float, budget: bool = True, P0: np.ndarray | None = None) -> LinCovResult:
    """LinCov along ``sm``: ``measured (S+1,)`` boundaries with a GNSS update (``counts`` epochs
    averaged into each).  ``P0``: the initial augmented covariance of both (same models only;
    default: the sources' own).  One compiled pass over the steps (structured discretization,
    propagation, updates and, with ``budget``, every part of the budget with the same gains)."""
    n, S = sm.config.states, sm.n_steps
    dt = np.diff(sm.t_s)
    at = augment(sm, truth)
    st = cv.structured(at, dt, sm.config)
    same = filt is truth
    af, sf = (at, st) if same else (augment(sm, filt), None)
    if sf is None:
        sf = cv.structured(af, dt, sm.config)
    mt, mf = len(at.labels), len(af.labels)
    tmap = np.array([at.labels.index(lab) if lab in at.labels else -1 for lab in af.labels], np.int64)
    vel = vel_sigma_mps > 0
    metres = _metres(sm)
    hcol = measurement_rows(n, vel)
    p = len(hcol)
    hval = np.ones((S + 1, p))
    hval[:, 0], hval[:, 1] = metres[:, 0], metres[:, 1]
    if n == 9:
        hval[:, 2] = -1.0
    rd = np.diag(noise_matrix(pos_sigma_m, vel_sigma_mps, n, 1))
    rdiag = rd[None, :] / np.maximum(np.asarray(counts, float), 1.0)[:, None]
    names = []
    C = 0
    Qn_p = np.zeros((0, S, n, n))
    q_p = np.zeros((0, S, mt - n))
    P0_p = np.zeros((0, mt, mt))
    has_q = np.zeros(0, np.bool_)
    if budget:
        comps = truth.components()
        names = list(comps) + ["gnss.noise"]
        C = len(comps)
        Qn_p = np.zeros((C, S, n, n))
        q_p = np.zeros((C, S, mt - n))
        P0_p = np.zeros((C, mt, mt))
        has_q = np.zeros(C, np.bool_)
        for i, comp in enumerate(comps.values()):
            P0c, Qcc = embed(augment(sm, comp), at.labels)
            P0_p[i] = P0c
            if np.any(Qcc):
                has_q[i] = True
                Qn_p[i] = Qcc[:, :n, :n]
                q_p[i] = np.einsum("sii->si", Qcc)[:, n:]
    Pt0, Pf0 = (at.P0, af.P0) if P0 is None else (np.array(P0, float), np.array(P0, float))
    out_t, pri_t, out_f, gains, Sf, St, out_c, pri_c = _kernel(
        st.A, st.B, st.d, st.Qn, st.q, st.bound, sf.A, sf.B, sf.d, sf.Qn, sf.q, sf.bound, same, dt,
        np.ascontiguousarray(Pt0), np.ascontiguousarray(Pf0), np.asarray(measured, np.bool_), hcol, hval, rdiag,
        tmap, n, Qn_p, q_p, has_q, P0_p, budget)
    sc = metres
    P_NE_t = out_t[:, 3:5, 3:5] * sc[:, None, 0:2] * sc[:, 0:2, None]
    P_NE_tp = pri_t[:, 3:5, 3:5] * sc[:, None, 0:2] * sc[:, 0:2, None]
    P_NE_f = out_f[:, 3:5, 3:5] * sc[:, None, 0:2] * sc[:, 0:2, None]
    sv = np.sqrt(np.maximum(out_t[:, 8, 8], 0.0)) if n == 9 else np.full(S + 1, np.nan)
    parts = {name: out_c[i] for i, name in enumerate(names)} if budget else {}
    parts_p = {name: pri_c[i] for i, name in enumerate(names)} if budget else {}
    ub = np.flatnonzero(measured)
    R_all = np.zeros((len(ub), p, p))
    R_all[:, np.arange(p), np.arange(p)] = rdiag[ub]
    decay = np.exp(-sf.d * dt[:, None])
    return LinCovResult(sm.t_s, out_t, pri_t, out_f, P_NE_t, P_NE_f, sv, measured, parts, at.labels, af.labels,
                        P_NE_tp, parts_p, metres, gains, Sf, St, R_all, decay)
