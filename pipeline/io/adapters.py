"""Filling an :class:`~pipeline.io.bundle.ExportBundle` from the other stages' records.

Duck-typed on the records' documented attributes, so the exporters do not import the stages:

* :func:`solution_from_replica` — one run of a replica (``ReplicaOutput``: ``t_s (K,)``,
  ``nav (R,K,9)`` = computed lat, lon, h, v_NED, tilt ψ) → an INS solution with Euler angles of
  the computed attitude ``Ĉ_b_n = C_n^p C_b_n``, ``C_n^p = exp(−[ψ×])`` (``docs/error_model.md``
  and ``pipeline.ins.replica``: ψ is the small rotation from the true ``n`` to ``p``);
* :func:`errors_from_replica` — that run's error states (``err (R,K,9)``, names + units);
* :func:`sigma_from_covariance` — a ``CovarianceResult``'s σ (position N/E/D for the
  covariance, velocity, tilt, CEP);
* :func:`imu_from_increments` — ``ImuIncrements`` (``t_s (M+1,)``, ``dtheta_b``, ``dv_b``).
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from pipeline import earth
from pipeline.io.bundle import ImuSamples, TimeSeries
from pipeline.states import ERROR_KEYS

#: Error-state keys (unit in the name) for the replica's 9 states, in their order.
REPLICA_ERROR_KEYS = ERROR_KEYS


def rotation_exp(psi) -> np.ndarray:
    """``exp([ψ×])`` for rotation vectors ``ψ (N,3)`` (Rodrigues), ``(N,3,3)``."""
    psi = np.asarray(psi, dtype=float).reshape(-1, 3)
    ang = np.linalg.norm(psi, axis=1)
    small = ang < 1e-8
    safe = np.where(small, 1.0, ang)
    a = np.where(small, 1.0 - ang ** 2 / 6.0, np.sin(ang) / safe)
    b = np.where(small, 0.5 - ang ** 2 / 24.0, (1.0 - np.cos(ang)) / safe ** 2)
    K = np.zeros((len(psi), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -psi[:, 2], psi[:, 1], -psi[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = psi[:, 2], -psi[:, 1], psi[:, 0]
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * (K @ K)


def _truth_at(truth, t_s) -> np.ndarray:
    """Indices of the truth samples at times ``t_s`` (they must be stored samples)."""
    idx = np.searchsorted(truth.t_s, np.asarray(t_s) - 1e-9)
    idx = np.clip(idx, 0, len(truth.t_s) - 1)
    if np.abs(truth.t_s[idx] - t_s).max(initial=0.0) > 1e-6:
        raise ValueError("replica epochs are not truth sample times")
    return idx


def computed_euler(psi, truth, idx) -> np.ndarray:
    """Euler angles of the computed attitude ``Ĉ_b_n = exp(−[ψ×]) C_b_n`` at truth samples ``idx``."""
    return np.column_stack(earth.dcm_to_euler(rotation_exp(-np.asarray(psi)) @ truth.C_b_n[idx]))


def solution_from_replica(output, truth, run: int = 0) -> SimpleNamespace:
    """INS solution of run ``run`` of a ``ReplicaOutput`` (attributes as :class:`SolutionLike`)."""
    nav = np.asarray(output.nav)[run]
    t = np.asarray(output.t_s)
    idx = _truth_at(truth, t)
    return SimpleNamespace(t_s=t, lat_rad=nav[:, 0], lon_rad=nav[:, 1], alt_m=nav[:, 2],
                           v_eb_n=nav[:, 3:6], euler_rad=computed_euler(nav[:, 6:9], truth, idx))


def solution_from_errors(err, t_s, truth) -> SimpleNamespace:
    """INS solution = truth + one run's error states ``err (K, 9)`` (replica state order) at the
    truth sample times ``t_s (K,)``; height stays the truth's where ``dh`` is NaN (8-state)."""
    err = np.asarray(err)
    idx = _truth_at(truth, t_s)
    return SimpleNamespace(t_s=t_s, lat_rad=truth.lat_rad[idx] + err[:, 3], lon_rad=truth.lon_rad[idx] + err[:, 4],
                           alt_m=truth.alt_m[idx] + np.nan_to_num(err[:, 8]), v_eb_n=truth.v_eb_n[idx] + err[:, 0:3],
                           euler_rad=computed_euler(err[:, 5:8], truth, idx))


def errors_from_replica(output, run: int = 0) -> TimeSeries:
    """Error states of run ``run`` (keys :data:`REPLICA_ERROR_KEYS`)."""
    err = np.asarray(output.err)[run]
    return TimeSeries(np.asarray(output.t_s), {k: err[:, i] for i, k in enumerate(REPLICA_ERROR_KEYS)})


def sigma_from_covariance(cov) -> TimeSeries:
    """σ of a ``CovarianceResult``: ``pos_n_m, pos_e_m, pos_d_m`` (down 0 where the model has no
    vertical channel), ``vel_{n,e,d}_mps``, ``tilt_{n,e,d}_rad``, ``cep_m``."""
    pos = np.nan_to_num(np.asarray(cov.sigma_pos_ned_m, dtype=float), nan=0.0)
    vel = np.asarray(cov.sigma_vel_mps, dtype=float)
    tilt = np.asarray(cov.sigma_tilt_rad, dtype=float)
    vals = {}
    for i, ax in enumerate("ned"):
        vals[f"pos_{ax}_m"] = pos[:, i]
    for i, ax in enumerate("ned"):
        vals[f"vel_{ax}_mps"] = vel[:, i]
    for i, ax in enumerate("ned"):
        vals[f"tilt_{ax}_rad"] = tilt[:, i]
    vals["cep_m"] = np.asarray(cov.cep_m, dtype=float)
    return TimeSeries(np.asarray(cov.t_s, dtype=float), vals)


def imu_from_increments(inc) -> ImuSamples:
    """Mean rates over each interval of an ``ImuIncrements``, stamped at the interval's end."""
    t = np.asarray(inc.t_s, dtype=float)
    return ImuSamples.from_increments(t[1:], inc.dtheta_b, inc.dv_b, dt_s=float(inc.dt_s))
