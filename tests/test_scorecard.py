"""The standards scorecard: radial quantiles of the 2-D Gaussian against their closed forms and
sampling, the order-statistic interval's coverage, and the stage on a canned flight (covariance
against its own Monte Carlo)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.model.covariance import M_PER_NMI, radial_quantile
from pipeline.model.standards import LINES, quantile_interval


@pytest.mark.parametrize("p", [0.5, 0.9, 0.95, 0.99])
def test_radial_quantile_closed_forms(p):
    """Circular (σ_N = σ_E = σ): R_p = σ √(−2 ln(1 − p)) exactly (Rayleigh); line (σ_E → 0):
    R_p = z σ with z the two-sided normal quantile."""
    from scipy.special import ndtri

    s = 7.0
    circ = radial_quantile(np.diag([s * s, s * s]), p)
    assert circ == pytest.approx(s * math.sqrt(-2 * math.log1p(-p)), rel=1e-8)
    line = radial_quantile(np.diag([s * s, 1e-20]), p)
    assert line == pytest.approx(s * ndtri(0.5 + 0.5 * p), rel=1e-6)


def test_radial_quantile_of_a_correlated_ellipse_against_sampling():
    """A correlated 3:1 ellipse: the fraction of 400 000 Gaussian samples inside R_p is p within
    4 binomial standard deviations."""
    rng = np.random.default_rng(20261218)
    P = np.array([[9.0, 2.4], [2.4, 1.5]])
    x = rng.multivariate_normal([0, 0], P, size=400_000)
    r = np.hypot(x[:, 0], x[:, 1])
    for p in (0.5, 0.95):
        R = radial_quantile(P, p)
        frac = np.mean(r <= R)
        assert abs(frac - p) <= 4 * math.sqrt(p * (1 - p) / len(r)), (p, frac)


def test_quantile_interval_covers_the_true_quantile_as_stated():
    """Order-statistic interval at 1 − 2α = 0.9 for the median and the 95th percentile of
    N = 200 standard normals' |x|: over 2000 trials it misses the true quantile in at most 10 %
    plus 4 binomial standard deviations (it is conservative: discrete ranks)."""
    from scipy.special import ndtri

    rng = np.random.default_rng(7)
    alpha = 0.05
    for p in (0.5, 0.95):
        true_q = float(ndtri(0.5 + 0.5 * p))
        miss = 0
        for _ in range(2000):
            iv = quantile_interval(np.abs(rng.standard_normal(200)), p, alpha)
            lo, hi = iv["interval_m"]
            miss += not (lo <= true_q <= hi)
        assert miss / 2000 <= 2 * alpha + 4 * math.sqrt(2 * alpha * (1 - 2 * alpha) / 2000), (p, miss)


def test_quantile_interval_is_open_above_when_too_few_runs():
    iv = quantile_interval(np.arange(1.0, 21.0), 0.95, 0.001)
    assert iv["interval_m"][1] is None and iv["interval_m"][0] > 0


def test_scorecard_stage_on_a_canned_flight():
    """Rates are the radii over the flight hours; the covariance's CEP and R95 lie inside the
    intervals of the Monte Carlo of the same model (the stage's own checks)."""
    from pipeline import config
    from pipeline.flight.canned import canned_scenario, load_canned
    from pipeline.flight.stage import record_of
    from pipeline.spine import run_stage

    scn = canned_scenario("c172p_short")
    cfg = config.resolve(scenario_with_runs(scn, 100))
    truth = record_of(load_canned("c172p_short"), scn)
    cov = run_stage("covariance", cfg, {"truth": truth})
    mc = run_stage("montecarlo", cfg, {"truth": truth, "covariance": cov})
    rec = run_stage("scorecard", cfg, {"covariance": cov, "montecarlo": mc})
    sc = rec.metrics()["scorecard"]
    hours = sc["flight_hours"]
    assert hours == pytest.approx(truth.traj.duration_s / 3600.0, rel=1e-9)
    for name, p, line, _ in LINES:
        d = sc[name]
        assert d["rate_nmi_h"] == pytest.approx(d["radius_final_m"] / M_PER_NMI / hours, rel=1e-12)
        assert d["line_nmi_h"] == line and d["within_line"] == (d["rate_nmi_h"] <= line)
        assert d["montecarlo"]["strapdown"]["consistent"], d
    assert sc["cep_rate"]["rate_nmi_h"] == pytest.approx(cov.metrics()["covariance"]["drift_rate_nmi_h"], rel=1e-6)
    assert all(c["pass"] for c in rec.checks()) and len(rec.checks()) == 2


def scenario_with_runs(scn, runs):
    from pipeline import scenario

    return scenario.apply_overrides(scn, {"ins.runs": runs})
