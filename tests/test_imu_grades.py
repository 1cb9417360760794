"""IMU grade presets, unit conversions, scenario overrides and bad input (exit 2)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline import config, scenario
from pipeline.errors import imu_grades
from pipeline.errors.sources import GaussMarkov, RandomConstant
from pipeline.model import config as model_config
from pipeline.usererror import UserError

GRADES = ("navigation", "tactical", "industrial_mems", "consumer_mems")


def test_presets_exist_and_are_ordered_by_grade():
    assert set(GRADES) <= set(imu_grades.preset_names())
    imus = [imu_grades.imu_errors(g) for g in GRADES]
    for getter in (lambda i: i.gyro.bias.sigma[0], lambda i: i.accel.bias.sigma[0],
                   lambda i: i.gyro.noise.density[0], lambda i: i.accel.noise.density[0],
                   lambda i: i.gyro.bias_instability.sigma[0]):
        vals = [getter(i) for i in imus]
        # better grade, smaller errors (adjacent grades may overlap by a few %: e.g. the VRW of a
        # tactical quartz triad and of the ADIS16488A are both ~0.03 m/s/√h)
        assert all(b >= 0.95 * a for a, b in zip(vals, vals[1:])), vals
        assert vals[-1] > 10 * vals[0]
    for g in GRADES:  # every preset cites its sources
        assert imu_grades.preset_table(g)["sources"]


def test_unit_conversions():
    imu = imu_grades.imu_errors("navigation", {"gyro_bias_deg_h": 1.0, "gyro_arw_deg_rth": 1.0,
                                               "accel_bias_ug": 1.0, "accel_vrw_mps_rth": 60.0,
                                               "gyro_scale_factor_ppm": 1.0})
    assert imu.gyro.bias.sigma[0] == pytest.approx(math.radians(1.0) / 3600.0, rel=1e-15)
    assert imu.gyro.noise.density[0] == pytest.approx(math.radians(1.0) / 60.0, rel=1e-15)  # rad/√s
    assert imu.accel.bias.sigma[0] == pytest.approx(9.80665e-6, rel=1e-15)
    assert imu.accel.noise.density[0] == pytest.approx(1.0, rel=1e-15)  # m/s/√s
    assert imu.gyro.scale_factor.sigma[0] == pytest.approx(1e-6)
    # two spellings of one quantity give the same SI value
    a = imu_grades.imu_errors("tactical", {"accel_vrw_ug_rhz": 100.0}).accel.noise.density[0]
    b = imu_grades.imu_errors("tactical", {"accel_vrw_mps_rth": 100 * 9.80665e-6 * 60}).accel.noise.density[0]
    assert a == pytest.approx(b, rel=1e-12)
    c = imu_grades.imu_errors("tactical", {"gyro_arw_deg_h_rhz": 60.0}).gyro.noise.density[0]
    assert c == pytest.approx(imu_grades.imu_errors("tactical", {"gyro_arw_deg_rth": 1.0}).gyro.noise.density[0])


def test_overrides_replace_the_preset_per_axis_and_do_not_leak():
    imu = imu_grades.imu_errors("tactical", {"gyro_bias_deg_h": [1.0, 2.0, 3.0], "accel_bias_mg": 2.0})
    assert np.allclose(np.degrees(imu.gyro.bias.sigma) * 3600, [1, 2, 3])
    assert imu.accel.bias.sigma == pytest.approx((2e-3 * 9.80665,) * 3)
    fresh = imu_grades.imu_errors("tactical")  # the preset is unchanged afterwards
    assert np.degrees(fresh.gyro.bias.sigma[0]) * 3600 == pytest.approx(1.0)
    assert fresh.accel.bias.sigma[0] == pytest.approx(1000 * 9.80665e-6)


def test_scenario_section_full():
    src = imu_grades.parse_imu_section({
        "grade": "industrial_mems",
        "initial": {"position_sigma_m": [1, 2, 3], "velocity_sigma_mps": 0.1, "tilt_sigma_deg": [0.1, 0.1, 1.0]},
        "gravity": {"deflection_sigma_arcsec": [4.0, 6.0], "anomaly_sigma_mgal": 30.0, "correlation_distance_km": 25},
        "baro": {"bias_sigma_m": 10.0, "bias_tau_s": 300.0, "noise_m_rhz": 0.5},
    })
    assert src.initial.position_sigma_m == (1.0, 2.0, 3.0)
    assert src.initial.tilt_sigma_rad[2] == pytest.approx(math.radians(1.0))
    assert src.gravity.xi.sigma == pytest.approx(4.0 * math.pi / 180 / 3600)
    assert src.gravity.zeta.sigma == pytest.approx(6.0 * math.pi / 180 / 3600)
    assert src.gravity.anomaly.sigma == pytest.approx(30e-5)
    assert src.gravity.anomaly.correlation_distance_m == pytest.approx(25e3)
    assert isinstance(src.baro.bias, GaussMarkov) and src.baro.bias.tau_s[0] == 300.0
    assert isinstance(imu_grades.parse_imu_section({"baro": {"bias_sigma_m": 5}}).baro.bias, RandomConstant)


def test_sections_resolved_once_from_a_scenario_file():
    text = """
aircraft = "stationary"
[initial]
lat_deg = 45
lon_deg = 0
alt_m = 0
[[segment]]
type = "hold"
duration_s = 60
[imu]
grade = "consumer_mems"
gyro_arw_deg_rth = 0.5
[analysis]
states = 8
mechanization = "platform"
"""
    scn = scenario.parse_text(text, "t.toml")
    cfg = config.resolve(scn)
    assert cfg.sources.imu.grade == "consumer_mems"
    assert cfg.analysis.model.states == 8
    assert cfg.ins.mechanization == "platform" and cfg.ins.vertical == "external"  # follow [analysis]


@pytest.mark.parametrize("table, match", [
    ({"grade": "navigaton"}, "did you mean 'navigation'"),
    ({"grade": 3}, "preset name"),
    ({"gyro_bias_deg_h": -1.0}, ">= 0"),
    ({"gyro_bias_instability_tau_s": -5.0}, ">= 0"),
    ({"gyro_bias_instability_tau_s": 0.0}, "> 0"),
    ({"accel_bias_ug": 10, "accel_bias_mg": 0.01}, "inconsistent units"),
    ({"gyro_arw_deg_rth": 0.1, "gyro_arw_deg_h_rhz": 6}, "inconsistent units"),
    ({"gyro_bias_deg_hr": 1.0}, "did you mean 'gyro_bias_deg_h'"),
    ({"gyro_bias_deg_h": [1, 2]}, "3 per-axis"),
    ({"gyro_bias_deg_h": "1"}, "expected a number"),
    ({"gyro_bias_deg_h": float("nan")}, "finite"),
    ({"initial": {"tilt_sigma_deg": 1, "tilt_sigma_mrad": 1}}, "inconsistent units"),
    ({"gravity": {"correlation_distance_km": 0}}, "> 0"),
    ({"gravity": {"anomaly_sigma_mgal": -3}}, ">= 0"),
    ({"initial": 5}, "expected a table"),
])
def test_bad_imu_section(table, match):
    with pytest.raises(UserError, match=match) as e:
        imu_grades.parse_imu_section(table, "scn.toml: imu")
    assert "scn.toml: imu" in str(e.value)


@pytest.mark.parametrize("table, match", [
    ({"states": 7}, "8, 9"), ({"mechanization": "gimbal"}, "platform"), ({"step_s": 0}, "> 0"),
    ({"states": 8, "baro_tau_s": 30.0}, "states = 9"), ({"baro_tau_s": -1.0}, ">= 0"), ({"stepsize": 1}, "step_s"),
])
def test_bad_analysis_section(table, match):
    with pytest.raises(UserError, match=match):
        model_config.parse_analysis_section(table, "scn.toml: analysis")


def test_bad_section_exits_2_via_cli(cli, tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('aircraft = "stationary"\n[initial]\nlat_deg = 45\nlon_deg = 0\nalt_m = 0\n'
                 '[[segment]]\ntype = "hold"\nduration_s = 10\n[imu]\ngrade = "strategic"\n')
    r = cli("validate", str(p))
    if "invalid choice" in r.stderr and "validate" in r.stderr:
        pytest.skip("no 'inspipe validate' command in this tree")
    assert r.returncode == 2, r.stdout + r.stderr
    assert "unknown IMU grade" in r.stderr and "Traceback" not in r.stderr
