"""Strapdown replica: compiled Earth/rotation kernels against pipeline.earth, closure of the
error-free replica on synthetic and JSBSim flights, vertical channel modes, sign conventions."""
from __future__ import annotations

import glob
import math
import os

import numpy as np
import pytest

from pipeline import earth
from pipeline.flight.stationary import stationary
from pipeline.flight.trajectory import load
from pipeline.ins import imu as im
from pipeline.ins import jitmath as jm
from pipeline.ins import kinematic, montecarlo, realize, replica

CANNED = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "..", "aircraft_scenarios", "canned", "*.npz")))
RNG = np.random.default_rng(20261213)


def test_scalar_gravity_radii_force_term_match_earth_module():
    lat = RNG.uniform(-1.4, 1.4, 50)
    h = RNG.uniform(-300, 20000, 50)
    v = RNG.normal(0, 150, (50, 3))
    g = earth.gravity_n(lat, np.full(50, 0.3), h)
    R_N, R_E = earth.radii(lat)
    w_in = earth.omega_ie_n(lat) + earth.omega_en_n(lat, h, v)
    b_ref = g - np.cross(2 * earth.omega_ie_n(lat) + earth.omega_en_n(lat, h, v), v)
    b, w = np.empty(3), np.empty(3)
    for i in range(50):
        s, c = math.sin(lat[i]), math.cos(lat[i])
        gN, gD = jm.gravity_ned_sc(s, c, h[i])
        np.testing.assert_allclose([gN, 0.0, gD], g[i], rtol=1e-13, atol=1e-13)  # 1e-14 of g
        np.testing.assert_allclose(jm.radii_sc(s), (R_N[i], R_E[i]), rtol=1e-15)
        jm.force_term_sc(s, c, h[i], *v[i], b, w)
        np.testing.assert_allclose(b, b_ref[i], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(w, w_in[i], rtol=1e-12, atol=1e-20)
        C = np.empty((3, 3))
        jm.C_e_n_sc(s, c, math.sin(0.3), math.cos(0.3), C)
        np.testing.assert_allclose(C, earth.C_e_n(lat[i], 0.3), atol=1e-16)


@pytest.mark.parametrize("scale", [1e-9, 1e-4, 0.03, 0.19, 0.5, 2.0, 3.1])
def test_rotation_vector_exp_log_round_trip(scale):
    """exp via series (|p| < 0.2) or Rodrigues, log via series (|p| < 0.05) or atan2: each
    against the other and against the Rodrigues formula in numpy."""
    p = RNG.normal(size=3)
    p *= scale / np.linalg.norm(p)
    C = np.empty((3, 3))
    jm.rotvec_to_dcm(p[0], p[1], p[2], C)
    K = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
    t = np.linalg.norm(p)
    ref = np.eye(3) + math.sin(t) / t * K + (1 - math.cos(t)) / t**2 * K @ K
    np.testing.assert_allclose(C, ref, atol=2e-16)
    np.testing.assert_allclose(C @ C.T, np.eye(3), atol=1e-15)
    q = np.empty(3)
    jm.dcm_to_rotvec(C, q)
    np.testing.assert_allclose(q, p, rtol=1e-12, atol=1e-17)


@pytest.fixture(scope="module")
def kin30():
    return kinematic.maneuvering(1800.0, 100.0)


@pytest.fixture(scope="module")
def kin30_imu(kin30):
    return im.synthesize(kin30)


def _closure_bound_m(traj) -> float:
    """The replica's position rule (trapezoid/midpoint on the sampled velocity) and the truth's
    own position integration (ODE solver; JSBSim's AB3) differ by quadrature errors whose sum
    telescopes: |Σ| ≲ dt² max|a_eb_n| (no growth with flight length).  Velocity and attitude
    are reproduced to round-off by construction of the increments."""
    return traj.dt_s**2 * float(np.max(np.linalg.norm(traj.a_eb_n, axis=1))) + 1e-4


@pytest.mark.parametrize("vertical", ["free", "baro", "external"])
def test_closure_on_30min_maneuvering_flight(kin30, kin30_imu, vertical):
    c = montecarlo.closure(kin30_imu, "strapdown", vertical, baro_tau_s=100.0)
    m = c.to_metrics()
    bound = _closure_bound_m(kin30)
    assert m["horizontal_max_m"] < bound, m
    assert m["vertical_max_m"] < bound, m
    assert m["horizontal_m_per_h"] < 1.0  # the target, with a wide margin
    assert m["velocity_max_mps"] < 1e-6 and m["tilt_max_rad"] < 1e-9
    if vertical == "external":
        assert m["vertical_max_m"] == 0.0


@pytest.mark.parametrize("path", CANNED, ids=lambda p: os.path.basename(p))
def test_closure_on_canned_jsbsim_flights(path):
    tr = load(path)
    for vertical in ("free", "external"):
        m = montecarlo.closure(tr, "strapdown", vertical, baro_tau_s=100.0).to_metrics()
        assert m["horizontal_max_m"] < _closure_bound_m(tr), m
        assert m["vertical_max_m"] < _closure_bound_m(tr), m


def test_closure_with_decimated_imu(kin30):
    """25 Hz increments on the 100 Hz truth: the truth is reproduced at every IMU epoch."""
    imu = im.synthesize(kin30.slice(0, 30001), 25.0)
    m = montecarlo.closure(imu, "strapdown", "free").to_metrics()
    assert m["horizontal_max_m"] < imu.dt_s**2 * float(np.max(np.linalg.norm(kin30.a_eb_n, axis=1))) + 1e-4


@pytest.fixture(scope="module")
def rest():
    return stationary(math.radians(45.0), 0.1, 100.0, 1800.0, 10.0)


def test_free_inertial_vertical_channel_diverges_with_gravity_gradient(rest):
    """A 1 m initial height error at rest grows as cosh(t/τ), τ = 1/sqrt(|∂g/∂h|) ≈ 570 s."""
    imu = im.synthesize(rest)
    x0 = np.zeros(9)
    x0[8] = 1.0
    out = replica.run(imu, "strapdown", realize.deterministic(imu, x0=x0), vertical="free", out_every=10)
    tau = 1.0 / math.sqrt(abs(float(earth.gravity_gradient_down(rest.lat_rad[0], 100.0))))
    expected = np.cosh((out.t_s - out.t_s[0]) / tau)
    np.testing.assert_allclose(out.err[0, :, 8], expected, rtol=5e-3)


def test_baro_loop_settles_on_the_baro_bias(rest):
    """Constant baro error b.  Third-order loop (integral term): δh → b.  Second-order loop (the
    linear model's): the gravity gradient acts on the true height error, so the steady state is
    k2 (δh − b) = |∂g/∂h| δh, i.e. δh = b k2 / (k2 − |∂g/∂h|).  The free channel would diverge."""
    imu = im.synthesize(rest)
    inp = realize.deterministic(imu)
    P = inp.P.copy()
    P[:, im.P_BARO] = 7.0
    inp = replica.ErrorInputs(P, inp.Q, inp.proc0, inp.x0, inp.dg_phi, inp.dg_q)
    grad = abs(float(earth.gravity_gradient_down(rest.lat_rad[0], 100.0)))
    for order in (2, 3):
        k1, k2, _ = replica.baro_gains(60.0, order)
        expected = 7.0 if order == 3 else 7.0 * k2 / (k2 - grad)
        out = replica.run(imu, "strapdown", inp, vertical="baro", baro_tau_s=60.0, baro_order=order,
                          out_every=10)
        assert abs(out.err[0, -1, 8] - expected) < 1e-3 * 7.0, (order, out.err[0, -1, 8], expected)
        # steady climb-rate balance: δḣ = −δv_D − k1 (δh − b) = 0
        assert abs(out.err[0, -1, 2] + k1 * (expected - 7.0)) < 1e-5


@pytest.mark.parametrize("heading_deg", [0.0, 90.0])
def test_sensor_error_signs_at_rest(rest, heading_deg):
    """Measured-minus-true sensor errors (pipeline.errors.sources): a body-x accelerometer bias
    b gives δv ≈ b t along the body x axis; a body-x gyro bias e tilts the computed frame by
    ψ ≈ −e t about it (the linear model's ψ̇ = … − C_b_n e_g)."""
    tr = stationary(math.radians(45.0), 0.1, 100.0, 20.0, 10.0, heading_rad=math.radians(heading_deg))
    imu = im.synthesize(tr)
    ax = 0 if heading_deg == 0.0 else 1  # NED axis of body x
    b, e = 1e-3, 1e-6
    out = replica.run(imu, "strapdown", realize.deterministic(imu, accel_bias_mps2=(b, 0, 0)), out_every=10)
    np.testing.assert_allclose(out.err[0, -1, ax], b * 20.0, rtol=2e-3)
    out = replica.run(imu, "strapdown", realize.deterministic(imu, gyro_bias_rps=(e, 0, 0)), out_every=10)
    np.testing.assert_allclose(out.err[0, -1, 5 + ax], -e * 20.0, rtol=1e-3)


def test_initial_tilt_is_reproduced_at_epoch_zero(kin30_imu):
    x0 = np.array([0.1, -0.2, 0.05, 1e-6, -2e-6, 3e-4, -2e-4, 1e-3, 4.0])
    out = replica.run(kin30_imu, "strapdown", realize.deterministic(kin30_imu, x0=x0), out_every=1000)
    np.testing.assert_allclose(out.err[0, 0], x0, rtol=1e-9, atol=1e-13)
