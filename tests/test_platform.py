"""Gimballed platform replica: closure, platform-axis sensor errors, and agreement with the
strapdown replica where the two must coincide (level, north-pointing body at rest)."""
from __future__ import annotations

import glob
import math
import os

import numpy as np
import pytest

from pipeline.flight.stationary import stationary
from pipeline.flight.trajectory import load
from pipeline.ins import imu as im
from pipeline.ins import kinematic, montecarlo, realize, replica

CANNED = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "..", "aircraft_scenarios", "canned", "*.npz")))


def _closure_bound_m(traj) -> float:
    """Same reasoning as for the strapdown (tests/test_strapdown.py): the position quadrature
    differences telescope to ≲ dt² max|a_eb_n|; the platform's torquing is the exact rotation
    between the computed NED frames, so it adds only their position-error rotation."""
    return traj.dt_s**2 * float(np.max(np.linalg.norm(traj.a_eb_n, axis=1))) + 1e-4


@pytest.fixture(scope="module")
def kin():
    return kinematic.maneuvering(1800.0, 100.0)


@pytest.mark.parametrize("vertical", ["free", "baro", "external"])
def test_platform_closure_30min(kin, vertical):
    m = montecarlo.closure(kin, "platform", vertical, baro_tau_s=100.0).to_metrics()
    assert m["horizontal_max_m"] < _closure_bound_m(kin), m
    assert m["vertical_max_m"] < _closure_bound_m(kin), m
    assert m["horizontal_m_per_h"] < 1.0
    assert m["velocity_max_mps"] < 1e-6 and m["tilt_max_rad"] < 1e-9


@pytest.mark.parametrize("path", CANNED, ids=lambda p: os.path.basename(p))
def test_platform_closure_canned(path):
    tr = load(path)
    m = montecarlo.closure(tr, "platform", "free").to_metrics()
    assert m["horizontal_max_m"] < _closure_bound_m(tr), m
    assert m["vertical_max_m"] < _closure_bound_m(tr), m


@pytest.mark.parametrize("heading_deg", [0.0, 90.0])
def test_platform_sensor_errors_stay_in_platform_axes(heading_deg):
    """The platform's sensors are in (nominally) NED axes whatever the vehicle heading:
    an x accelerometer bias b gives δv_N ≈ b t; an x gyro error e (measured minus true, so the
    servo turns the platform by −e) gives ψ_N ≈ −e t."""
    tr = stationary(math.radians(45.0), 0.1, 100.0, 20.0, 10.0, heading_rad=math.radians(heading_deg))
    imu = im.synthesize(tr)
    b, e = 1e-3, 1e-6
    out = replica.run(imu, "platform", realize.deterministic(imu, accel_bias_mps2=(b, 0, 0)), out_every=10)
    np.testing.assert_allclose(out.err[0, -1, 0], b * 20.0, rtol=2e-3)
    out = replica.run(imu, "platform", realize.deterministic(imu, gyro_bias_rps=(e, 0, 0)), out_every=10)
    np.testing.assert_allclose(out.err[0, -1, 5], -e * 20.0, rtol=1e-3)


def test_platform_equals_strapdown_when_body_is_level_and_north_pointing():
    """At rest with body = NED the two mechanizations see the same sensor errors in the same
    axes, so to first order in the errors (the linear model) they are identical; their
    independently integrated errors (platform torquing vs strapdown attitude update) may differ
    only by second-order terms — sensor errors fixed in the tilted platform vs in the body:
    relative size ≈ max|ψ| (1.3e-3 rad here), taken with a factor 2."""
    tr = stationary(math.radians(45.0), 0.1, 100.0, 1800.0, 10.0)
    imu = im.synthesize(tr)
    x0 = np.zeros(9)
    x0[5:8] = (3e-4, -2e-4, 1e-3)
    inp = realize.deterministic(imu, accel_bias_mps2=(2e-4, -1e-4, 0), gyro_bias_rps=(1e-7, 2e-7, -1e-7), x0=x0)
    a = replica.run(imu, "platform", inp, vertical="external", out_every=10)
    b = replica.run(imu, "strapdown", inp, vertical="external", out_every=10)
    peak = np.max(np.abs(a.err[0]), axis=0)
    psi_max = float(np.max(np.linalg.norm(a.err[0, :, 5:8], axis=1)))
    diff = np.max(np.abs(a.err[0] - b.err[0]), axis=0)
    np.testing.assert_array_less(diff, 2 * psi_max * peak + 1e-15)
    assert np.all(diff[:8] > 0)  # two different integrations, not one code path


def test_platform_initial_tilt_reproduced(kin):
    imu = im.synthesize(kin.slice(0, 1001))
    x0 = np.array([0.1, -0.2, 0.05, 1e-6, -2e-6, 3e-4, -2e-4, 1e-3, 4.0])
    out = replica.run(imu, "platform", realize.deterministic(imu, x0=x0), out_every=100)
    np.testing.assert_allclose(out.err[0, 0], x0, rtol=1e-9, atol=1e-13)
