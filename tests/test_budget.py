"""Error budget: the per-source contributions RSS to the total (1e-9 relative)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors.imu_grades import parse_imu_section
from pipeline.errors.sources import (BaroErrors, ErrorSources, GaussMarkov, RandomConstant,
                                     WhiteNoise)
from pipeline.flight.trajectory import load
from pipeline.model import budget as bud
from pipeline.model import covariance as cov
from pipeline.model.error_model import Kinematics, ModelConfig
from pipeline.model.synthetic import maneuvering_flight

REPO = Path(__file__).resolve().parents[1]
CANNED = REPO / "aircraft_scenarios" / "canned" / "c172p_short.npz"


@pytest.fixture(scope="module")
def flight():
    return load(CANNED) if CANNED.exists() else maneuvering_flight(300.0, 20.0)


@pytest.fixture(scope="module")
def sources():
    s = parse_imu_section({"grade": "tactical",
                           "initial": {"position_sigma_m": [3, 4, 5], "velocity_sigma_mps": 0.05,
                                       "tilt_sigma_mrad": [0.5, 0.5, 2.0]},
                           "gravity": {}, "gyro_rrw_deg_h_rth": 0.1, "accel_bias_rw_ug_rth": 20.0})
    return ErrorSources(imu=s.imu, initial=s.initial, gravity=s.gravity,
                        baro=BaroErrors(bias=GaussMarkov((8.0, 0, 0), (600.0, 1, 1)), noise=WhiteNoise((0.7, 0, 0))))


@pytest.fixture(scope="module", params=[ModelConfig(9, "strapdown", baro_tau_s=30.0), ModelConfig(8, "platform")],
                ids=["9-strapdown-baro", "8-platform"])
def result(request, flight, sources):
    cfg = request.param
    src = sources if cfg.baro_gains else ErrorSources(imu=sources.imu, initial=sources.initial,
                                                     gravity=sources.gravity)
    sm = cov.step_model(Kinematics.from_trajectory(flight), flight.t_s, cfg)
    return bud.budget(sm, src), src


def test_contributions_rss_to_the_total(result):
    b, src = result
    assert set(b.parts) == set(src.components())
    assert len(b.parts) >= 14  # every kind of process is in the budget
    assert b.rss_residual() < 1e-9
    # stronger: the covariance matrices themselves add up at every time
    total = b.total.P_nav
    summed = sum(p.P_nav for p in b.parts.values())
    scale = np.sqrt(np.einsum("tii->ti", total))
    rel = np.abs(summed - total) / (scale[:, :, None] * scale[:, None, :] + 1e-300)
    assert rel.max() < 1e-9


def test_rss_check_can_fail(result):
    """Dropping one source breaks the sum: the check is not vacuous."""
    b, _ = result
    big = max(b.parts, key=lambda n: b.history("sigma_h_m", n)[-1])
    parts = {k: v for k, v in b.parts.items() if k != big}
    assert bud.ErrorBudget(b.total, parts, b.metrics).rss_residual() > 1e-3


def test_budget_table_and_metrics(result):
    b, _ = result
    m = b.to_metrics()
    json.dumps(m, allow_nan=False)
    for metric, d in m["metrics"].items():
        tot = d["total"]
        c = np.array([v["final"] for v in d["contributions"].values()])
        assert np.sum(c**2) == pytest.approx(tot["final"] ** 2, rel=1e-9)
        assert sum(v["share_final"] for v in d["contributions"].values()) == pytest.approx(1.0, rel=1e-9)
        at = np.array([v["at_peak"] for v in d["contributions"].values()])
        assert np.sum(at**2) == pytest.approx(tot["peak"] ** 2, rel=1e-9)
        own = np.array([v["own_peak"] for v in d["contributions"].values()])
        assert np.all(own >= at * (1 - 1e-12))
    assert ("sigma_v_m" in m["metrics"]) == (b.total.config.states == 9)
    md = b.markdown()
    assert md.count("\n") == len(b.parts) + 2


def test_zero_sources_are_left_out():
    s = ErrorSources()
    assert s.components() == {}
    s2 = parse_imu_section({"grade": "navigation", "gyro_scale_factor_ppm": 0, "accel_scale_factor_ppm": 0})
    assert not any("scale_factor" in k for k in s2.components())
    assert isinstance(s2.imu.gyro.bias, RandomConstant)


STATIONARY = """
aircraft = "stationary"
[initial]
lat_deg = 45
lon_deg = 0
alt_m = 0
[[segment]]
type = "hold"
duration_s = 60
[imu]
grade = "tactical"
[imu.initial]
tilt_sigma_mrad = [0.5, 0.5, 2.0]
[imu.gravity]
[analysis]
states = 9
"""


def test_covariance_and_budget_stages_declare_the_run_directory_contract(tmp_path, flight):
    """The stages inspipe run runs, on a flight of our choosing: their records' metrics and arrays
    are what the runner writes (docs/run_directory.md); the budget RSSes to the total."""
    from pipeline import config, scenario
    from pipeline.flight.stage import record_of
    from pipeline.spine import run_stage

    cfg = config.resolve(scenario.parse_text(STATIONARY, str(tmp_path / "s.toml")))
    truth = record_of(flight)
    covr = run_stage("covariance", cfg, {"truth": truth})
    budr = run_stage("budget", cfg, {"truth": truth, "covariance": covr})
    m = json.loads(json.dumps({**covr.metrics(), **budr.metrics()}, allow_nan=False))
    assert m["imu"]["grade"] == "tactical" and m["imu"]["mechanization"] == "strapdown"
    assert {s["name"] for s in m["imu"]["sources"]} == set(budr.budget.parts)
    assert m["budget"]["rss_residual"] < 1e-9
    z = covr.arrays()["covariance.npz"]
    for key in ("t_s", "state_names", "sigma", "sigma_h_m", "sigma_v_m", "cep_m"):
        assert key in z, key
    bz = budr.arrays()["budget.npz"]
    assert bz["sigma_h_m"].shape == (len(bz["sources"]), len(z["t_s"]))
    assert np.allclose(np.sum(bz["sigma_h_m"] ** 2, axis=0), z["sigma_h_m"] ** 2, rtol=1e-9)
    assert np.array_equal(bz["t_s"], z["t_s"])


def test_budget_off_skips_the_stage_and_leaves_the_covariance_unchanged(tmp_path, flight):
    from pipeline import config, scenario
    from pipeline.flight.stage import record_of
    from pipeline.runner import plan
    from pipeline.spine import run_stage

    on = config.resolve(scenario.parse_text(STATIONARY, str(tmp_path / "s.toml")))
    off = config.resolve(scenario.apply_overrides(on.scenario, {"analysis.budget": False}))
    assert dict((s.name, r) for s, r in plan(off))["budget"] == "analysis.budget = false"
    assert dict((s.name, r) for s, r in plan(on))["budget"] is None
    truth = record_of(flight)
    a = run_stage("covariance", on, {"truth": truth}).result
    b = run_stage("covariance", off, {"truth": truth}).result
    assert np.array_equal(a.sigma, b.sigma)
