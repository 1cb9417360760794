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
from pipeline.model.covariance import Augmented, StepModel, augment, discretize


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


def run(sm: StepModel, truth: ErrorSources, filt: ErrorSources, measured: np.ndarray, counts: np.ndarray,
        pos_sigma_m, vel_sigma_mps: float, budget: bool = True, P0: np.ndarray | None = None) -> LinCovResult:
    """LinCov along ``sm``: ``measured (S+1,)`` boundaries with a GNSS update (``counts`` epochs
    averaged into each).  ``P0``: the initial augmented covariance of both (same models only;
    default: the sources' own)."""
    n, S = sm.config.states, sm.n_steps
    dt = np.diff(sm.t_s)
    at = augment(sm, truth)
    Phi_t, Qd_t = discretize(at.F, at.Qc, dt, sm.config)
    if filt is truth:  # the same model: the same discretization
        af, Phi_f, Qd_f = at, Phi_t, Qd_t
    else:
        af = augment(sm, filt)
        Phi_f, Qd_f = discretize(af.F, af.Qc, dt, sm.config)
    mt, mf = len(at.labels), len(af.labels)
    N = np.zeros((mt, mf))
    for j, lab in enumerate(af.labels):
        if lab in at.labels:
            N[at.labels.index(lab), j] = 1.0
    vel = vel_sigma_mps > 0
    # budget parts: the initial errors, each process source, the measurement noise
    parts_P0, parts_Qd = {}, {}
    if budget:
        for name, comp in truth.components().items():
            P0c, Qcc = embed(augment(sm, comp), at.labels)
            parts_P0[name] = P0c
            parts_Qd[name] = discretize(at.F, Qcc, dt, sm.config)[1] if np.any(Qcc) else None
    names = list(parts_P0) + (["gnss.noise"] if budget else [])
    C = len(names)
    Pc = np.zeros((C, mt, mt))
    for i, name in enumerate(names[:len(parts_P0)]):
        Pc[i] = parts_P0[name]
    Pt, Pf = (at.P0.copy(), af.P0.copy()) if P0 is None else (np.array(P0, float), np.array(P0, float))
    It, If = np.eye(mt), np.eye(mf)
    out_t = np.empty((S + 1, n, n))
    pri_t = np.empty((S + 1, n, n))
    out_f = np.empty((S + 1, n, n))
    out_c = np.empty((C, S + 1, n, n)) if budget else None
    pri_c = np.empty((C, S + 1, n, n)) if budget else None

    metres = _metres(sm)
    gains, S_f, S_t, R_all = [], [], [], []

    def update(k, Pt, Pf, Pc):
        Ht = measurement_matrix(sm, k, mt, vel, metres)
        Hf = measurement_matrix(sm, k, mf, vel, metres)
        R = noise_matrix(pos_sigma_m, vel_sigma_mps, n, int(counts[k]))
        Sf = Hf @ Pf @ Hf.T + R
        K = Pf @ Hf.T @ np.linalg.inv(Sf)
        gains.append(K)
        S_f.append(Sf)
        S_t.append(Ht @ Pt @ Ht.T + R)
        R_all.append(R)
        A = It - N @ K @ Ht
        NK = N @ K
        Pt = A @ Pt @ A.T + NK @ R @ NK.T
        B = If - K @ Hf
        Pf = B @ Pf @ B.T + K @ R @ K.T
        if budget:
            Pc = A @ Pc @ A.T
            Pc[-1] += NK @ R @ NK.T
        return Pt, Pf, Pc

    pri_t[0] = Pt[:n, :n]
    if budget:
        pri_c[:, 0] = Pc[:, :n, :n]
    if measured[0]:
        Pt, Pf, Pc = update(0, Pt, Pf, Pc)
    out_t[0], out_f[0] = Pt[:n, :n], Pf[:n, :n]
    if budget:
        out_c[:, 0] = Pc[:, :n, :n]
    for k in range(S):
        Pt = Phi_t[k] @ Pt @ Phi_t[k].T + Qd_t[k]
        Pf = Phi_f[k] @ Pf @ Phi_f[k].T + Qd_f[k]
        if budget:
            Pc = Phi_t[k] @ Pc @ Phi_t[k].T
            for i, name in enumerate(names[:len(parts_P0)]):
                if parts_Qd[name] is not None:
                    Pc[i] += parts_Qd[name][k]
        pri_t[k + 1] = Pt[:n, :n]
        if budget:
            pri_c[:, k + 1] = Pc[:, :n, :n]
        if measured[k + 1]:
            Pt, Pf, Pc = update(k + 1, Pt, Pf, Pc)
        out_t[k + 1], out_f[k + 1] = Pt[:n, :n], Pf[:n, :n]
        if budget:
            out_c[:, k + 1] = Pc[:, :n, :n]
    sc = metres
    P_NE_t = out_t[:, 3:5, 3:5] * sc[:, None, 0:2] * sc[:, 0:2, None]
    P_NE_tp = pri_t[:, 3:5, 3:5] * sc[:, None, 0:2] * sc[:, 0:2, None]
    P_NE_f = out_f[:, 3:5, 3:5] * sc[:, None, 0:2] * sc[:, 0:2, None]
    sv = np.sqrt(np.maximum(out_t[:, 8, 8], 0.0)) if n == 9 else np.full(S + 1, np.nan)
    parts = {name: out_c[i] for i, name in enumerate(names)} if budget else {}
    parts_p = {name: pri_c[i] for i, name in enumerate(names)} if budget else {}
    p = measurement_matrix(sm, 0, mf, vel, metres).shape[0]
    stack = (lambda a: np.array(a) if a else np.zeros((0, mf, p)))
    decay = np.exp(np.einsum("sii->si", af.F)[:, n:] * dt[:, None])
    return LinCovResult(sm.t_s, out_t, pri_t, out_f, P_NE_t, P_NE_f, sv, measured, parts, at.labels, af.labels,
                        P_NE_tp, parts_p, metres, stack(gains), np.array(S_f).reshape(-1, p, p),
                        np.array(S_t).reshape(-1, p, p), np.array(R_all).reshape(-1, p, p), decay)
