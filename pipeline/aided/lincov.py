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
    active: np.ndarray = None  # (E, p) the rows measured at each update (GNSS, baro)
    h_values: np.ndarray = None  # (E, p, 2) the rows' coefficients at each update (Measurements.matrices)
    h_columns: np.ndarray = None  # (p, 2) the truth states they multiply
    baro_row: int = -1  # the baro row (−1: none)
    gnss_measured: np.ndarray = None  # (S+1,) boundaries with a GNSS update (``measured``: any update)
    heading_row: int = -1  # the magnetic-heading row (−1: none)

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
    """Dense ``H (p, m)`` of GNSS position north/east(/down) in metres (and NED velocity) at
    boundary ``k``: the rows of :class:`Measurements` (``metres``: :func:`_metres` of ``sm``)."""
    sc = (metres if metres is not None else _metres(sm))[k:k + 1]
    hcol, hval = Measurements(sm.config.states, (1.0, 1.0, 1.0), 1.0 if vel else 0.0).matrices(sc, -1)
    H = np.zeros((len(hcol), m))
    for i in range(len(hcol)):
        np.add.at(H[i], hcol[i], hval[0, i])
    return H


def noise_matrix(pos_sigma_m, vel_sigma_mps: float, n: int, count: int) -> np.ndarray:
    """``R`` matching :func:`measurement_matrix`; ``count`` GNSS epochs averaged into one update."""
    return np.diag(np.square(Measurements(n, tuple(pos_sigma_m), vel_sigma_mps).sigma())) / max(count, 1)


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
def _hp(P, hcol, hval, ar):
    """``H P`` of the active rows ``ar`` (each row: ``W`` (column, value) entries, value 0 unused)."""
    q = ar.shape[0]
    m = P.shape[0]
    out = np.zeros((q, m))
    for i in range(q):
        r = ar[i]
        for t in range(hcol.shape[1]):
            v = hval[r, t]
            if v != 0.0:
                c = hcol[r, t]
                for j in range(m):
                    out[i, j] += v * P[c, j]
    return out


@numba.njit(cache=True)
def _hph(P, hcol, hval, ar):
    HP = _hp(P, hcol, hval, ar)
    q = ar.shape[0]
    out = np.zeros((q, q))
    for i in range(q):
        for k in range(q):
            r = ar[k]
            for t in range(hcol.shape[1]):
                v = hval[r, t]
                if v != 0.0:
                    out[i, k] += v * HP[i, hcol[r, t]]
    return out


@numba.njit(cache=True)
def _update(P, Kg, hcol, hval, ar, S):
    """``P − X − Xᵀ + K S Kᵀ`` with ``X = K H P``: ``(I − K H) P (I − K H)ᵀ + K R Kᵀ`` when
    ``S = H P Hᵀ + R`` (Joseph form, expanded; rows ``ar`` of ``H``)."""
    X = Kg @ _hp(P, hcol, hval, ar)
    out = P - X - X.T + Kg @ S @ Kg.T
    return 0.5 * (out + out.T)


@numba.njit(cache=True)
def _kernel(At, Bt, dt_, Qnt, qt, bt, Af, Bf, df, Qnf, qf, bf, same, dts, P0t, P0f, active, hcol, hcol_f, hval_k,
            rdiag, group, n_groups, tmap, n, Qn_parts, q_parts, has_q, P0_parts, budget):
    S = dts.shape[0]
    mt = n + dt_.shape[1]
    mf = n + df.shape[1]
    p = hcol.shape[0]
    E = 0
    for k in range(S + 1):
        for i in range(p):
            if active[k, i]:
                E += 1
                break
    out_t = np.empty((S + 1, n, n))
    pri_t = np.empty((S + 1, n, n))
    out_f = np.empty((S + 1, n, n))
    gains = np.zeros((E, mf, p))
    Sf_all = np.zeros((E, p, p))
    St_all = np.zeros((E, p, p))
    C = P0_parts.shape[0]
    NP_ = C + n_groups
    Pc = np.zeros((NP_, mt, mt))
    for c in range(C):
        Pc[c] = P0_parts[c]
    out_c = np.empty((NP_, S + 1, n, n)) if budget else np.empty((0, 0, n, n))
    pri_c = np.empty((NP_, S + 1, n, n)) if budget else np.empty((0, 0, n, n))
    Pt = P0t.copy()
    Pf = P0f.copy()
    Phi = np.empty((mt, mt))
    Qd = np.empty((mt, mt))
    Phis = np.empty((40, mt, mt))
    Phif = np.empty((mf, mf))
    Qdf = np.empty((mf, mf))
    Phisf = np.empty((40, mf, mf))
    Qc = np.empty((mt, mt))
    W = hcol.shape[1]
    hval = np.empty((p, W))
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
                for c in range(NP_):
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
            for c in range(NP_):
                pri_c[c, k] = Pc[c, :n, :n]
        q = 0
        for i in range(p):
            if active[k, i]:
                q += 1
        if q > 0:
            ar = np.empty(q, np.int64)
            q = 0
            for i in range(p):
                if active[k, i]:
                    ar[q] = i
                    q += 1
            for i in range(p):
                for t in range(W):
                    hval[i, t] = hval_k[k, i, t]
            R = np.zeros((q, q))
            for i in range(q):
                R[i, i] = rdiag[k, ar[i]]
            Sf = _hph(Pf, hcol_f, hval, ar) + R
            St = _hph(Pt, hcol, hval, ar) + R
            HPf = _hp(Pf, hcol_f, hval, ar)
            Kf = HPf.T @ np.linalg.inv(Sf)
            NK = np.zeros((mt, q))
            for a in range(mf):
                if tmap[a] >= 0:
                    NK[tmap[a]] = Kf[a]
            for i in range(q):
                for a in range(mf):
                    gains[j, a, ar[i]] = Kf[a, i]
            for i in range(p):
                Sf_all[j, i, i] = 1.0
                St_all[j, i, i] = 1.0
            for i in range(q):
                for l in range(q):
                    Sf_all[j, ar[i], ar[l]] = Sf[i, l]
                    St_all[j, ar[i], ar[l]] = St[i, l]
            Pt = _update(Pt, NK, hcol, hval, ar, St)
            Pf = Pt.copy() if same else _update(Pf, Kf, hcol_f, hval, ar, Sf)
            if budget:
                for c in range(NP_):
                    Sc = _hph(Pc[c], hcol, hval, ar)
                    if c >= C:
                        for i in range(q):
                            if group[ar[i]] == c - C:
                                Sc[i, i] += R[i, i]
                    Pc[c] = _update(Pc[c], NK, hcol, hval, ar, Sc)
            j += 1
        out_t[k] = Pt[:n, :n]
        out_f[k] = Pf[:n, :n]
        if budget:
            for c in range(NP_):
                out_c[c, k] = Pc[c, :n, :n]
    return out_t, pri_t, out_f, gains, Sf_all, St_all, out_c, pri_c


@dataclass(frozen=True)
class Measurements:
    """The filter's measurement rows, each at most three (state, coefficient) entries: GNSS
    position north, east (m; coefficients ``R_N + h``, ``(R_E + h) cos L``), down (9 states;
    ``−1`` on δh), GNSS velocity (m/s), barometric altitude (m; ``z = h − h_baro = δh − b − v``,
    ``b`` the baro bias state ``aiding.baro_bias`` when it has one), magnetic heading (rad;
    ``z = yaw − yaw_mag``, :func:`heading_coefficients`).  ``group``: 0 GNSS, then baro, then heading (those present)."""

    n: int
    pos_sigma_m: tuple
    vel_sigma_mps: float = 0.0
    baro_sigma_m: float = 0.0
    baro_bias: bool = False
    heading_sigma_rad: float = 0.0

    @property
    def heading(self) -> bool:
        return bool(self.heading_sigma_rad > 0)

    @property
    def vel(self) -> bool:
        return bool(self.vel_sigma_mps > 0)

    @property
    def baro(self) -> bool:
        return bool(self.baro_sigma_m > 0)

    def columns(self) -> list[int]:
        cols = [3, 4] + ([8] if self.n == 9 else [])
        if self.vel:
            cols += [0, 1, 2][: (3 if self.n == 9 else 2)]
        if self.baro:
            cols.append(8)
        if self.heading:
            cols.append(7)
        return cols

    @property
    def p(self) -> int:
        return len(self.columns())

    @property
    def baro_row(self) -> int:
        return self.p - 1 - self.heading if self.baro else -1

    @property
    def heading_row(self) -> int:
        return self.p - 1 if self.heading else -1

    def group(self) -> np.ndarray:
        g = np.zeros(self.p, np.int64)
        if self.baro:
            g[self.baro_row] = 1
        if self.heading:
            g[self.heading_row] = 1 + self.baro
        return g

    def sigma(self) -> np.ndarray:
        d = list(self.pos_sigma_m[: (3 if self.n == 9 else 2)])
        if self.vel:
            d += [self.vel_sigma_mps] * (3 if self.n == 9 else 2)
        if self.baro:
            d.append(self.baro_sigma_m)
        if self.heading:
            d.append(self.heading_sigma_rad)
        return np.array(d, float)

    def matrices(self, metres: np.ndarray, bias_index: int, C_b_n: np.ndarray | None = None):
        """``(hcol (p, 3), hval (S+1, p, 3))`` for boundaries with ``metres`` (:func:`_metres`)
        and the true attitude ``C_b_n (S+1, 3, 3)`` (heading rows)."""
        cols = self.columns()
        p = len(cols)
        hcol = np.zeros((p, 3), np.int64)
        hcol[:, 0] = cols
        hval = np.zeros((len(metres), p, 3))
        hval[:, :, 0] = 1.0
        hval[:, 0, 0], hval[:, 1, 0] = metres[:, 0], metres[:, 1]
        if self.n == 9:
            hval[:, 2, 0] = -1.0
        if self.baro and self.baro_bias:
            hcol[self.baro_row, 1] = bias_index
            hval[:, self.baro_row, 1] = -1.0
        if self.heading:
            r = self.heading_row
            hcol[r] = (7, 5, 6)
            hval[:, r] = heading_coefficients(C_b_n)[:, [2, 0, 1]]
        return hcol, hval


def heading_coefficients(C_b_n: np.ndarray) -> np.ndarray:
    """``(K, 3)``: the change of the computed yaw ``atan2(C₁₀, C₀₀)`` per tilt ``ψ_N, ψ_E, ψ_D``
    at true attitudes ``C_b_n (K, 3, 3)``: with ``C_c = (I − [ψ×]) C`` (the replicas' tilt),
    ``δyaw = −ψ_D + C₂₀ (C₀₀ ψ_N + C₁₀ ψ_E) / (C₀₀² + C₁₀²)``."""
    c00, c10, c20 = C_b_n[:, 0, 0], C_b_n[:, 1, 0], C_b_n[:, 2, 0]
    h2 = c00 ** 2 + c10 ** 2
    return np.column_stack([c20 * c00 / h2, c20 * c10 / h2, -np.ones_like(c00)])


def with_baro_bias(aug: Augmented, sigma_m: float, tau_s: float) -> Augmented:
    """``aug`` with one more state, the baro altimeter's bias ``aiding.baro_bias`` (first-order
    Gauss-Markov: ``σ``, ``τ``), which drives no navigation state (it enters the measurement)."""
    S, m, _ = aug.F.shape
    F = np.zeros((S, m + 1, m + 1))
    F[:, :m, :m] = aug.F
    F[:, m, m] = -1.0 / tau_s
    Qc = np.zeros((S, m + 1, m + 1))
    Qc[:, :m, :m] = aug.Qc
    Qc[:, m, m] = 2.0 * sigma_m ** 2 / tau_s
    P0 = np.zeros((m + 1, m + 1))
    P0[:m, :m] = aug.P0
    P0[m, m] = sigma_m ** 2
    return Augmented(F, Qc, P0, aug.labels + (BARO_BIAS,))


BARO_BIAS = "aiding.baro_bias"


@dataclass(frozen=True)
class Heading:
    """Magnetic heading in the filter: white noise ``sigma_rad`` per sample (after calibration
    and declination), ``measured, counts (S+1,)`` its schedule, ``C_b_n (S+1, 3, 3)`` the true
    attitude at the boundaries (the rows' coefficients)."""

    sigma_rad: float
    measured: np.ndarray
    counts: np.ndarray
    C_b_n: np.ndarray


@dataclass(frozen=True)
class Baro:
    """Barometric altitude in the filter: noise ``sigma_m`` per sample, bias Gauss-Markov
    ``bias_sigma_m`` / ``bias_tau_s`` (σ 0: no bias state); ``measured, counts (S+1,)`` its
    schedule (epochs averaged into each boundary's update)."""

    sigma_m: float
    bias_sigma_m: float
    bias_tau_s: float
    measured: np.ndarray
    counts: np.ndarray


def run(sm: StepModel, truth: ErrorSources, filt: ErrorSources, measured: np.ndarray, counts: np.ndarray,
        pos_sigma_m, vel_sigma_mps: float, budget: bool = True, P0: np.ndarray | None = None,
        baro: Baro | None = None, heading: Heading | None = None) -> LinCovResult:
    """LinCov along ``sm``: ``measured (S+1,)`` boundaries with a GNSS update (``counts`` epochs
    averaged into each); ``baro`` optional barometric-altitude updates on their own schedule.
    ``P0``: the initial augmented covariance of both (same models only; default: the sources'
    own).  One compiled pass over the steps (structured discretization, propagation, updates and,
    with ``budget``, every part of the budget with the same gains)."""
    n, S = sm.config.states, sm.n_steps
    dt = np.diff(sm.t_s)
    at = augment(sm, truth)
    same = filt is truth
    af = at if same else augment(sm, filt)
    has_bias = baro is not None and baro.bias_sigma_m > 0
    if has_bias:
        at = with_baro_bias(at, baro.bias_sigma_m, baro.bias_tau_s)
        af = at if same else with_baro_bias(af, baro.bias_sigma_m, baro.bias_tau_s)
    st = cv.structured(at, dt, sm.config)
    sf = st if same else cv.structured(af, dt, sm.config)
    mt, mf = len(at.labels), len(af.labels)
    tmap = np.array([at.labels.index(lab) if lab in at.labels else -1 for lab in af.labels], np.int64)
    meas = Measurements(n, tuple(pos_sigma_m), vel_sigma_mps, baro.sigma_m if baro is not None else 0.0, has_bias,
                        heading.sigma_rad if heading is not None else 0.0)
    metres = _metres(sm)
    hcol, hval = meas.matrices(metres, mt - 1, heading.C_b_n if heading is not None else None)
    finv = {int(t): a for a, t in enumerate(tmap) if t >= 0}  # truth state -> filter state (same label)
    hcol_f = np.vectorize(lambda c: finv.get(int(c), 0), otypes=[np.int64])(hcol)  # unused entries: 0 (value 0)
    p = meas.p
    group = meas.group()
    active = np.zeros((S + 1, p), np.bool_)
    active[:, group == 0] = np.asarray(measured, bool)[:, None]
    cnt = np.ones((S + 1, p))
    cnt[:, group == 0] = np.maximum(np.asarray(counts, float), 1.0)[:, None]
    if baro is not None:
        active[:, meas.baro_row] = np.asarray(baro.measured, bool)
        cnt[:, meas.baro_row] = np.maximum(np.asarray(baro.counts, float), 1.0)
    if heading is not None:
        active[:, meas.heading_row] = np.asarray(heading.measured, bool)
        cnt[:, meas.heading_row] = np.maximum(np.asarray(heading.counts, float), 1.0)
    rdiag = np.square(meas.sigma())[None, :] / cnt
    names = []
    C = 0
    Qn_p = np.zeros((0, S, n, n))
    q_p = np.zeros((0, S, mt - n))
    P0_p = np.zeros((0, mt, mt))
    has_q = np.zeros(0, np.bool_)
    n_groups = 1 + meas.baro + meas.heading
    if budget:
        comps = truth.components()
        names = (list(comps) + (["baro.bias"] if has_bias else []) + ["gnss.noise"] + ["baro.noise"] * meas.baro
                 + ["heading.noise"] * meas.heading)
        C = len(comps) + has_bias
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
        if has_bias:
            P0_p[C - 1, mt - 1, mt - 1] = at.P0[mt - 1, mt - 1]
            q_p[C - 1, :, mt - 1 - n] = at.Qc[:, mt - 1, mt - 1]
            has_q[C - 1] = True
    Pt0, Pf0 = (at.P0, af.P0) if P0 is None else (np.array(P0, float), np.array(P0, float))
    out_t, pri_t, out_f, gains, Sf, St, out_c, pri_c = _kernel(
        st.A, st.B, st.d, st.Qn, st.q, st.bound, sf.A, sf.B, sf.d, sf.Qn, sf.q, sf.bound, same, dt,
        np.ascontiguousarray(Pt0), np.ascontiguousarray(Pf0), active, hcol, hcol_f, hval, rdiag, group, n_groups,
        tmap, n, Qn_p, q_p, has_q, P0_p, budget)
    sc = metres
    P_NE_t = out_t[:, 3:5, 3:5] * sc[:, None, 0:2] * sc[:, 0:2, None]
    P_NE_tp = pri_t[:, 3:5, 3:5] * sc[:, None, 0:2] * sc[:, 0:2, None]
    P_NE_f = out_f[:, 3:5, 3:5] * sc[:, None, 0:2] * sc[:, 0:2, None]
    sv = np.sqrt(np.maximum(out_t[:, 8, 8], 0.0)) if n == 9 else np.full(S + 1, np.nan)
    parts = {name: out_c[i] for i, name in enumerate(names)} if budget else {}
    parts_p = {name: pri_c[i] for i, name in enumerate(names)} if budget else {}
    upd = active.any(axis=1)
    ub = np.flatnonzero(upd)
    R_all = np.zeros((len(ub), p, p))
    R_all[:, np.arange(p), np.arange(p)] = np.where(active[ub], rdiag[ub], 0.0)
    decay = np.exp(-sf.d * dt[:, None])
    return LinCovResult(sm.t_s, out_t, pri_t, out_f, P_NE_t, P_NE_f, sv, upd, parts, at.labels, af.labels,
                        P_NE_tp, parts_p, metres, gains, Sf, St, R_all, decay, active[ub], hval[ub], hcol,
                        meas.baro_row, np.asarray(measured, bool), meas.heading_row)
