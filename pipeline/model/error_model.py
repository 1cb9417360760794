"""The seed paper's local-level INS error model, re-derived: ``ẋ = F(t) x + G(t) u``.

States (computed minus true; ``docs/error_model.md`` has the derivation and the errata table):

====  =========  =====  ==========================================================
 idx  name       unit   meaning
====  =========  =====  ==========================================================
 0    dv_N       m/s    north ground-velocity error
 1    dv_E       m/s    east ground-velocity error
 2    dv_D       m/s    down ground-velocity error
 3    dL         rad    geodetic latitude error
 4    dlambda    rad    longitude error
 5    psi_N      rad    tilt about north: rotation from true NED ``n`` to platform ``p``
 6    psi_E      rad    tilt about east
 7    psi_D      rad    azimuth (heading) misalignment about down
 8    dh         m      height error (9-state model only)
====  =========  =====  ==========================================================

ψ is the paper's "platform vs *true* geographic frame" angle (the φ-angle of the literature):
``x_p = (I − [ψ×]) x_n``.  Inputs: accelerometer error ``e_a`` and gyro error ``e_g`` in sensor
axes (measured minus true; platform axes for ``platform``, body axes for ``strapdown``), the
gravity disturbance ``(ξ, ζ, Δg)`` and, with a baro loop, the baro altitude error.

The linear model is, block by block (``w = 2ω_ie + ω_en``, ``ω_in = ω_ie + ω_en``)::

    δv̇ = −[w×] δv + [v×] (∂w/∂v δv + ∂w/∂L δL + ∂w/∂h δh) + ∂g/∂(L, λ, h) + [f_n×] ψ
          + C e_a + (g_D ξ, g_D ζ, −Δg)
    δL̇ = δv_N/(R_N+h) − v_N R_N'/(R_N+h)² δL − v_N/(R_N+h)² δh
    δλ̇ = δv_E/((R_E+h) cos L) + v_E (tan L/((R_E+h) cos L) − R_E'/((R_E+h)² cos L)) δL
          − v_E/((R_E+h)² cos L) δh
    ψ̇  = −[ω_in×] ψ + ∂ω_in/∂v δv + ∂ω_in/∂L δL + ∂ω_in/∂h δh − C e_g
    δḣ = −δv_D   (− k1 (δh − δh_baro);  δv̇_D += k2 (δh − δh_baro) with a baro loop)

with ``f_n = a_eb_n + w × v − g_n`` (our sign; the paper's eq. 3 is its negative), ``C = I``
(platform) or ``C_b_n`` (strapdown).  Gravity partials come from the JSBSim J2 gravity by complex
step (exact); ``spherical`` uses the paper's single radius and ``g0 (R0/(R0+h))²``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline import earth
from pipeline.model import earth_cs
from pipeline.states import STATE_NAMES
from pipeline.usererror import UserError

MECHANIZATIONS = ("platform", "strapdown")
STATE_COUNTS = (8, 9)
IV, IL, ILAM, IPSI, IH = slice(0, 3), 3, 4, slice(5, 8), 8

# nominal vertical-channel gradient 2 g0/R0 used to place the baro-loop poles
_TWO_G_OVER_R = 2.0 * earth.G0_MPS2 / earth_cs.R0_SPHERE_M


@dataclass(frozen=True)
class ModelConfig:
    """Which model: ``states`` 8 or 9; ``mechanization`` platform or strapdown; ``earth_model``
    wgs84 (``R_N + h``, ``R_E + h``, J2 gravity; default) or spherical (the paper's single R);
    ``baro_tau_s`` > 0 closes a second-order baro loop on the 9-state vertical channel with
    natural period-constant τ and damping 1/√2: ``k1 = √2/τ``, ``k2 = 1/τ² + 2 g0/R0``
    (so that the closed loop has ``s² + k1 s + 1/τ²`` at the nominal gradient)."""

    states: int = 8
    mechanization: str = "platform"
    earth_model: str = "wgs84"
    baro_tau_s: float = 0.0

    def __post_init__(self):
        if self.states not in STATE_COUNTS:
            raise UserError(f"expected a state count of 8 or 9, got {self.states!r}", "model.states")
        if self.mechanization not in MECHANIZATIONS:
            raise UserError(f"expected mechanization one of {', '.join(MECHANIZATIONS)}, "
                            f"got {self.mechanization!r}", "model.mechanization")
        if self.earth_model not in earth_cs.EARTH_MODELS:
            raise UserError(f"expected earth_model one of {', '.join(earth_cs.EARTH_MODELS)}, "
                            f"got {self.earth_model!r}", "model.earth_model")
        if not (np.isfinite(self.baro_tau_s) and self.baro_tau_s >= 0):
            raise UserError(f"expected baro_tau_s >= 0 s, got {self.baro_tau_s!r}", "model.baro_tau_s")
        if self.baro_tau_s > 0 and self.states != 9:
            raise UserError("a baro-damped vertical channel needs states = 9", "model.baro_tau_s")

    @property
    def n(self) -> int:
        return self.states

    @property
    def state_names(self) -> tuple[str, ...]:
        return STATE_NAMES[: self.states]

    @property
    def baro_gains(self) -> tuple[float, float] | None:
        """``(k1 [1/s], k2 [1/s²])`` or ``None`` (free-inertial / no vertical channel)."""
        if self.baro_tau_s <= 0:
            return None
        t = self.baro_tau_s
        return np.sqrt(2.0) / t, 1.0 / t**2 + _TWO_G_OVER_R


@dataclass(frozen=True)
class Kinematics:
    """Truth needed by the model, ``N`` samples: ``lat_rad, lon_rad, alt_m (N,)``,
    ``v_eb_n, a_eb_n (N, 3)``, ``C_b_n (N, 3, 3)``, ``omega_ib_b (N, 3)`` (gyro truth, for gyro
    scale-factor errors)."""

    lat_rad: np.ndarray
    lon_rad: np.ndarray
    alt_m: np.ndarray
    v_eb_n: np.ndarray
    a_eb_n: np.ndarray
    C_b_n: np.ndarray
    omega_ib_b: np.ndarray

    @classmethod
    def from_trajectory(cls, traj) -> "Kinematics":
        return cls(traj.lat_rad, traj.lon_rad, traj.alt_m, traj.v_eb_n, traj.a_eb_n, traj.C_b_n,
                   traj.omega_ib_b)

    @classmethod
    def point(cls, lat_rad, alt_m, v_eb_n=(0, 0, 0), a_eb_n=(0, 0, 0), C_b_n=None, lon_rad=0.0,
              omega_ib_b=(0, 0, 0)) -> "Kinematics":
        C = np.eye(3) if C_b_n is None else np.asarray(C_b_n, float)
        return cls(np.atleast_1d(float(lat_rad)), np.atleast_1d(float(lon_rad)),
                   np.atleast_1d(float(alt_m)), np.asarray(v_eb_n, float).reshape(1, 3),
                   np.asarray(a_eb_n, float).reshape(1, 3), C.reshape(1, 3, 3),
                   np.asarray(omega_ib_b, float).reshape(1, 3))

    def __len__(self):
        return len(self.lat_rad)

    def slice(self, sl) -> "Kinematics":
        return Kinematics(*(getattr(self, k)[sl] for k in
                            ("lat_rad", "lon_rad", "alt_m", "v_eb_n", "a_eb_n", "C_b_n", "omega_ib_b")))


@dataclass(frozen=True)
class LinearModel:
    """``F (N, n, n)`` and input matrices along the samples of a :class:`Kinematics`.

    ``G_accel (N, n, 3)``: per m/s² of accelerometer error (sensor axes); ``G_gyro (N, n, 3)``:
    per rad/s of gyro error; ``G_grav (N, n, 3)``: per rad of ξ, ζ and per m/s² of Δg;
    ``G_baro (N, n, 1)``: per m of baro error (zero without a baro loop).  Also ``f_n (N, 3)``
    (specific force, our sign), ``f_sensor (N, 3)`` (it in sensor axes), ``omega_sensor (N, 3)``
    (the rate the gyros sense: ω_in for platform, ω_ib_b for strapdown), ``g_n (N, 3)``.
    """

    config: ModelConfig
    F: np.ndarray
    G_accel: np.ndarray
    G_gyro: np.ndarray
    G_grav: np.ndarray
    G_baro: np.ndarray
    f_n: np.ndarray
    f_sensor: np.ndarray
    omega_sensor: np.ndarray
    g_n: np.ndarray

    @property
    def state_names(self):
        return self.config.state_names


def _skew(w):
    """``[w×]`` for ``(N, 3)`` → ``(N, 3, 3)``."""
    z = np.zeros(w.shape[:-1])
    return np.stack([np.stack([z, -w[..., 2], w[..., 1]], -1),
                     np.stack([w[..., 2], z, -w[..., 0]], -1),
                     np.stack([-w[..., 1], w[..., 0], z], -1)], -2)


def linearize(kin: Kinematics, config: ModelConfig = ModelConfig()) -> LinearModel:
    """Evaluate ``F`` and the input matrices at every sample of ``kin`` (vectorized)."""
    n = config.states
    em = config.earth_model
    lat = np.asarray(kin.lat_rad, float)
    lon = np.asarray(kin.lon_rad, float)
    h = np.asarray(kin.alt_m, float)
    v = np.asarray(kin.v_eb_n, float)
    a = np.asarray(kin.a_eb_n, float)
    N = len(lat)
    vn, ve = v[:, 0], v[:, 1]
    sL, cL, tL = np.sin(lat), np.cos(lat), np.tan(lat)
    Om = earth.OMEGA_IE_RPS

    R_N, R_E, dR_N, dR_E = earth_cs.radii(lat, em)
    RN, RE = R_N + h, R_E + h
    w_ie = earth_cs.omega_ie_n(lat)
    w_en = np.stack([ve / RE, -vn / RN, -ve * tL / RE], -1)
    w_in = w_ie + w_en
    w_cor = 2.0 * w_ie + w_en
    g_n = earth_cs.gravity_n(lat, lon, h, em)
    dg_dL, dg_dl, dg_dh = earth_cs.gravity_partials(lat, lon, h, em)
    f_n = a + np.cross(w_cor, v) - g_n

    zero = np.zeros(N)
    # ∂ω_en/∂v (N,3,3), ∂ω_en/∂L (N,3), ∂ω_en/∂h (N,3)
    den_dv = np.zeros((N, 3, 3))
    den_dv[:, 0, 1] = 1.0 / RE
    den_dv[:, 1, 0] = -1.0 / RN
    den_dv[:, 2, 1] = -tL / RE
    den_dL = np.stack([-ve * dR_E / RE**2, vn * dR_N / RN**2,
                       -ve * (1.0 / (cL**2 * RE) - tL * dR_E / RE**2)], -1)
    den_dh = np.stack([-ve / RE**2, vn / RN**2, ve * tL / RE**2], -1)
    die_dL = np.stack([-Om * sL, zero, -Om * cL], -1)

    Vx = _skew(v)
    F = np.zeros((N, n, n))
    # velocity rows
    F[:, IV, IV] = -_skew(w_cor) + Vx @ den_dv
    F[:, IV, IL] = np.einsum("nij,nj->ni", Vx, 2.0 * die_dL + den_dL) + dg_dL
    F[:, IV, ILAM] = dg_dl
    F[:, IV, IPSI] = _skew(f_n)
    # position rows
    F[:, IL, 0] = 1.0 / RN
    F[:, IL, IL] = -vn * dR_N / RN**2
    F[:, ILAM, 1] = 1.0 / (RE * cL)
    F[:, ILAM, IL] = ve * (tL / (RE * cL) - dR_E / (RE**2 * cL))
    # tilt rows
    F[:, IPSI, IV] = den_dv
    F[:, IPSI, IL] = die_dL + den_dL
    F[:, IPSI, IPSI] = -_skew(w_in)
    if n == 9:
        F[:, IV, IH] = np.einsum("nij,nj->ni", Vx, den_dh) + dg_dh
        F[:, IL, IH] = -vn / RN**2
        F[:, ILAM, IH] = -ve / (RE**2 * cL)
        F[:, IPSI, IH] = den_dh
        F[:, IH, 2] = -1.0

    G_accel = np.zeros((N, n, 3))
    G_gyro = np.zeros((N, n, 3))
    if config.mechanization == "platform":
        C = np.broadcast_to(np.eye(3), (N, 3, 3))
        f_sensor = f_n
        omega_sensor = w_in
    else:
        C = np.asarray(kin.C_b_n, float)
        f_sensor = np.einsum("nji,nj->ni", C, f_n)
        omega_sensor = np.asarray(kin.omega_ib_b, float)
    G_accel[:, IV, :] = C
    G_gyro[:, IPSI, :] = -C
    G_grav = np.zeros((N, n, 3))
    G_grav[:, 0, 0] = g_n[:, 2]
    G_grav[:, 1, 1] = g_n[:, 2]
    G_grav[:, 2, 2] = -1.0
    G_baro = np.zeros((N, n, 1))
    gains = config.baro_gains
    if gains is not None:
        k1, k2 = gains
        F[:, IH, IH] -= k1
        F[:, 2, IH] += k2
        G_baro[:, IH, 0] = k1
        G_baro[:, 2, 0] = -k2
    F += 0.0  # no negative zeros in printed matrices
    return LinearModel(config, F, G_accel, G_gyro, G_grav, G_baro, f_n, f_sensor, omega_sensor, g_n)
