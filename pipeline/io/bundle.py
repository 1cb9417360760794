"""The export input record: what a finished run hands to the tlog / MCAP writers.

The orchestrator fills one :class:`ExportBundle`; the writers only read it.  Every array is SI,
time on axis 0, and every stream carries its own time base ``t_s`` (seconds since the start of the
flight, the same clock as ``truth.t_s``), so a covariance analysis at 1 Hz and a replica at 100 Hz
can be exported together.  Decimation to the export rate is done by the writers
(:func:`select_indices`), never by interpolation: an exported sample is an exact stored sample.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Protocol

import numpy as np

from pipeline.flight.trajectory import Trajectory

#: Default start of the flight on the wall clock (2026-01-01T00:00:00Z), used for the tlog
#: timestamps and MCAP log times when neither the bundle nor ``truth.meta["epoch_unix_s"]`` gives
#: one.  A fixed default keeps exports byte-for-byte reproducible.
DEFAULT_EPOCH_UNIX_S = 1767225600

#: Keys of :attr:`ExportBundle.sigma` that give the 1-σ position error along north, east, down (m);
#: they fill the covariance of ``foxglove.LocationFix`` and ``ESTIMATOR_STATUS``.
SIGMA_POS_KEYS = ("pos_n_m", "pos_e_m", "pos_d_m")


class SolutionLike(Protocol):
    """An INS solution: anything with these attributes (a :class:`Trajectory` qualifies).

    ``t_s (M,)`` s; ``lat_rad, lon_rad, alt_m (M,)``; ``v_eb_n (M,3)`` m/s NED;
    ``euler_rad (M,3)`` roll, pitch, yaw (3-2-1, rad).  Optionally its own 1-σ
    ``sigma_pos_ned_m``, ``sigma_vel_ned_mps``, ``sigma_tilt_rad (M,3)`` (an aided solution's
    filter σ; without them the bundle's :attr:`ExportBundle.sigma` is the solution's σ).
    """

    t_s: np.ndarray
    lat_rad: np.ndarray
    lon_rad: np.ndarray
    alt_m: np.ndarray
    v_eb_n: np.ndarray
    euler_rad: np.ndarray


@dataclass(frozen=True, eq=False)
class TimeSeries:
    """Named scalar series on one time base: ``t_s (M,)`` s and ``values[name] (M,)`` SI, the unit
    in the name (``pos_n_m``, ``psi_e_rad``).  Used for error states and their σ."""

    t_s: np.ndarray
    values: Mapping[str, np.ndarray]

    def __post_init__(self):
        t = np.asarray(self.t_s, dtype=float)
        object.__setattr__(self, "t_s", t)
        vals = {}
        for name, v in self.values.items():
            v = np.asarray(v, dtype=float)
            if v.shape != t.shape:
                raise ValueError(f"TimeSeries[{name!r}] has shape {v.shape}, expected {t.shape}")
            vals[str(name)] = v
        object.__setattr__(self, "values", vals)


@dataclass(frozen=True, eq=False)
class ImuSamples:
    """Simulated sensor outputs: ``t_s (M,)`` s at the end of each sample interval,
    ``omega_ib_b (M,3)`` rad/s (gyros) and ``f_ib_b (M,3)`` m/s² (accelerometers), each the mean
    over the interval ending at ``t_s``.  Build from increments with :meth:`from_increments`."""

    t_s: np.ndarray
    omega_ib_b: np.ndarray
    f_ib_b: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.t_s, dtype=float)
        object.__setattr__(self, "t_s", t)
        for name in ("omega_ib_b", "f_ib_b"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (len(t), 3):
                raise ValueError(f"ImuSamples.{name} has shape {a.shape}, expected {(len(t), 3)}")
            object.__setattr__(self, name, a)

    @classmethod
    def from_increments(cls, t_s, dtheta_b_rad, dv_b_mps, dt_s: float | None = None) -> "ImuSamples":
        """From angle increments ``(M,3)`` rad and velocity increments ``(M,3)`` m/s over the
        intervals ending at ``t_s``; ``dt_s`` (default: the median spacing of ``t_s``)."""
        t = np.asarray(t_s, dtype=float)
        dt = float(np.median(np.diff(t))) if dt_s is None else float(dt_s)
        return cls(t, np.asarray(dtheta_b_rad, float) / dt, np.asarray(dv_b_mps, float) / dt)


@dataclass(frozen=True, eq=False)
class ExportBundle:
    """Everything the exporters need.

    ``truth``: the flight (:class:`Trajectory`).  ``solutions``: INS solutions by name (ordered;
    the first is the primary INS, tlog sysid 2, the next sysid 3, ...).  ``errors`` / ``sigma``:
    error states and their 1-σ (:class:`TimeSeries`; σ keys :data:`SIGMA_POS_KEYS` feed the
    position covariance).  ``imu``: the simulated sensor outputs.  ``scenario_text``: the scenario
    file as given; ``metadata``: seeds, versions, hashes (JSON-able values) for the MCAP metadata
    record.  ``epoch_unix_s``: wall-clock time of ``t_s = 0`` (default
    ``truth.meta["epoch_unix_s"]`` or :data:`DEFAULT_EPOCH_UNIX_S`).
    """

    truth: Trajectory
    solutions: Mapping[str, SolutionLike] = field(default_factory=dict)
    errors: TimeSeries | None = None
    sigma: TimeSeries | None = None
    imu: ImuSamples | None = None
    scenario_text: str = ""
    metadata: Mapping[str, Any] = field(default_factory=dict)
    epoch_unix_s: float | None = None

    def __post_init__(self):
        if len(self.truth) < 1:
            raise ValueError("ExportBundle.truth is empty")
        if self.truth.t_s[0] < 0:
            raise ValueError("ExportBundle.truth.t_s must start at t >= 0 (time since start)")
        object.__setattr__(self, "solutions", dict(self.solutions))
        for name, sol in self.solutions.items():
            n = len(sol.t_s)
            for attr, shape in (("lat_rad", (n,)), ("lon_rad", (n,)), ("alt_m", (n,)),
                                ("v_eb_n", (n, 3)), ("euler_rad", (n, 3))):
                if np.shape(getattr(sol, attr)) != shape:
                    raise ValueError(f"solution {name!r}.{attr} has shape "
                                     f"{np.shape(getattr(sol, attr))}, expected {shape}")
        if self.epoch_unix_s is None:
            object.__setattr__(self, "epoch_unix_s",
                               float(self.truth.meta.get("epoch_unix_s", DEFAULT_EPOCH_UNIX_S)))

    @property
    def epoch_us(self) -> int:
        """``epoch_unix_s`` in integer microseconds."""
        return int(round(self.epoch_unix_s * 1e6))

    def position_sigma_ned(self, t_s: np.ndarray) -> np.ndarray | None:
        """1-σ position error N, E, D (m) at times ``t_s`` (linear interpolation of
        :attr:`sigma`), shape ``(len(t_s), 3)``; ``None`` when the σ keys are absent."""
        if self.sigma is None or not all(k in self.sigma.values for k in SIGMA_POS_KEYS):
            return None
        return np.column_stack([np.interp(t_s, self.sigma.t_s, self.sigma.values[k])
                                for k in SIGMA_POS_KEYS])


def solution_sigma_ned(bundle: "ExportBundle", sol, t_s: np.ndarray) -> np.ndarray | None:
    """1-σ position N, E, D (m) of solution ``sol`` at ``t_s``: its own σ when it has one, else
    the bundle's (:meth:`ExportBundle.position_sigma_ned`)."""
    own = getattr(sol, "sigma_pos_ned_m", None)
    if own is None:
        return bundle.position_sigma_ned(t_s)
    own = np.asarray(own, float)
    return np.column_stack([np.interp(t_s, np.asarray(sol.t_s, float), own[:, i]) for i in range(3)])


def select_indices(t_s: np.ndarray, rate_hz: float | None) -> np.ndarray:
    """Indices of the samples kept when exporting at ``rate_hz``: the first sample at or after
    each tick ``k / rate_hz`` of the absolute time grid (so streams on different time bases stay
    aligned).  ``rate_hz`` ``None`` or ``0`` keeps every sample.  Returns ``(K,)`` int64."""
    t_s = np.asarray(t_s, dtype=float)
    if not rate_hz or len(t_s) == 0:
        return np.arange(len(t_s))
    # a tolerance of 1 µs keeps samples stored at exact multiples from flickering across ticks
    tick = np.floor(t_s * float(rate_hz) + 1e-6 * float(rate_hz)).astype(np.int64)
    return np.flatnonzero(np.diff(tick, prepend=tick[0] - 1) != 0)


def window_means(values: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Mean of ``values (M, ...)`` over the windows ``(idx[j-1], idx[j]]`` (the first window is
    ``[0, idx[0]]``): the average an IMU reports for the interval ending at each kept sample."""
    starts = np.concatenate([[0], idx[:-1] + 1]).astype(np.int64)
    sums = np.add.reduceat(values, starts, axis=0)
    counts = (idx - starts + 1).reshape((-1,) + (1,) * (values.ndim - 1))
    # reduceat sums to the next start; the last window must stop at idx[-1], not at the end
    last_tail = values[idx[-1] + 1:].sum(axis=0)
    sums[-1] = sums[-1] - last_tail
    return sums / counts
