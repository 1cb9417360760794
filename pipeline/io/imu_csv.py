"""The consistent IMU of a truth as CSV, for people who feed their own INS.

``imu.csv`` columns: ``t_start_s, t_end_s, dtheta_x_rad, dtheta_y_rad, dtheta_z_rad, dv_x_mps,
dv_y_mps, dv_z_mps`` — one row per IMU interval: the increments a real IMU outputs,
``Δθ = ∫ ω_ib_b dt`` and ``Δv = ∫ f_ib_b dt`` over ``[t_start, t_end]``, body axes (x forward,
y right, z down), full float64 precision.  They are made (:func:`pipeline.ins.imu.synthesize`)
so that a standard two-sample coning/sculling strapdown on WGS84 with the truth's gravity
reproduces the truth: use these, not ``truth.csv``'s instantaneous ``omega_ib_b``/``f_ib_b``
(sampled values, which a strapdown integrates with an error that grows over the flight).
Interval-mean rates are ``Δθ / (t_end − t_start)``, ``Δv / (t_end − t_start)``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.atomic import atomic_path

COLUMNS = ("t_start_s", "t_end_s", "dtheta_x_rad", "dtheta_y_rad", "dtheta_z_rad",
           "dv_x_mps", "dv_y_mps", "dv_z_mps")


def write_imu_csv(imu, path: str | Path) -> Path:
    """Write ``imu`` (:class:`pipeline.ins.imu.ImuIncrements`) as ``imu.csv`` (atomically)."""
    path = Path(path)
    t = np.asarray(imu.t_s, float)
    cols = np.column_stack([t[:-1], t[1:], imu.dtheta_b, imu.dv_b])
    with atomic_path(path) as tmp:
        np.savetxt(tmp, cols, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.17g")
    return path


def read_imu_csv(path: str | Path) -> dict:
    """The columns of an ``imu.csv`` (``{name: (M,) array}``)."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(COLUMNS)}
