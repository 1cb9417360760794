"""Stage ``scorecard``: the run's radial error rates against the usual lines, from the
covariance, checked by the Monte Carlo.

* **CEP rate** (nmi/h): the circular error probable of the final horizontal error over the
  flight time — against the 0.8 nmi/h CEP of a navigation-grade ("1 nmi/h class") INS
  (SNU-84 / Standard Navigation Unit).
* **R95 rate** (nmi/h): the radius holding 95 % of the final horizontal error over the flight
  time — against FAA AC 25-4's 2 nmi/h (95 %) for inertial navigation (flights up to 10 h).

Both radii come from the covariance's horizontal position covariance at the end of the flight
(:func:`pipeline.model.covariance.radial_quantile`, the exact radius of the 2-D Gaussian).  The
Monte Carlo checks them where its replica is the covariance's own model: the sample quantile of
the runs' final radial errors, with its distribution-free (order-statistic) interval at the
run's family-wise confidence, must contain the covariance's value.

``run(cfg, {"covariance", "montecarlo"?}) -> ScorecardRecord``: ``metrics.json["scorecard"]``
and its checks.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline import earth
from pipeline.model.covariance import M_PER_NMI, radial_quantile
from pipeline.record import Record

#: (name, probability, line in nmi/h, what the line is)
LINES = (
    ("cep_rate", 0.5, 0.8, "navigation-grade INS, 0.8 nmi/h CEP (SNU-84)"),
    ("r95_rate", 0.95, 2.0, "FAA AC 25-4, 2 nmi/h at 95 % radial"),
)


@dataclass(frozen=True, eq=False)
class ScorecardRecord(Record):
    hours: float
    covariance: dict      # name -> radius (m) at the end, from the covariance
    montecarlo: dict      # mechanization -> name -> {"radius_m", "interval_m", "runs"}
    confidence: float

    def rate(self, radius_m: float) -> float:
        return radius_m / M_PER_NMI / self.hours if self.hours > 0 else 0.0

    def metrics(self) -> dict:
        out = {"flight_hours": self.hours, "confidence": self.confidence}
        for name, p, line, what in LINES:
            r = self.covariance[name]
            d = {"probability": p, "radius_final_m": r, "rate_nmi_h": self.rate(r), "line_nmi_h": line,
                 "line": what, "within_line": bool(self.rate(r) <= line), "montecarlo": {}}
            for mech, per in self.montecarlo.items():
                m = per[name]
                lo, hi = m["interval_m"]
                d["montecarlo"][mech] = {"t_s": m["t_s"], "radius_m": m["radius_m"],
                                         "covariance_radius_m": m["covariance_m"],
                                         "interval_m": [lo, hi], "runs": m["runs"], "consistent": _inside(m)}
            out[name] = d
        return {"scorecard": out}

    def checks(self) -> list:
        rows = []
        for name, p, _, _ in LINES:
            for mech, per in self.montecarlo.items():
                m = per[name]
                lo, hi = m["interval_m"]
                # a stable name (no numbers that move with the run): the interval is in the row
                rows.append({"name": f"scorecard {mech}: covariance {'CEP' if p == 0.5 else 'R95'} at the end within "
                                     f"the Monte Carlo's {100 * self.confidence:g} % order-statistic interval"
                                     + ("" if hi is not None else " (open above: too few runs)"),
                             "unit": "m", "value": m["covariance_m"], "bound": hi if hi is not None else lo,
                             "bound_low": lo, "pass": _inside(m)})
        return rows


def _inside(m: dict) -> bool:
    lo, hi = m["interval_m"]
    return bool(lo <= m["covariance_m"] and (hi is None or m["covariance_m"] <= hi))


def run(cfg, inputs, out=None, progress=None) -> ScorecardRecord:
    res = inputs["covariance"].result
    hours = float(res.t_s[-1] - res.t_s[0]) / 3600.0
    P_end = res.P_NE_m2[-1]
    cov = {name: float(radial_quantile(P_end, p)) for name, p, _, _ in LINES}
    mc = {}
    rec = inputs.get("montecarlo")
    conf = cfg.ins.confidence
    if rec is not None:
        alpha = (1.0 - conf) / (2 * len(LINES) * max(1, len(rec.runs)))  # Bonferroni over checks
        for mech, runs in rec.runs.items():
            if not rec.cov_is_run.get(mech):
                continue  # its replica is not the covariance's model: no like-for-like check
            r = final_radial_errors_m(runs.err, rec.truth, runs.t_s)
            k = int(np.argmin(np.abs(res.t_s - runs.t_s[-1])))  # the covariance epoch of the runs' last one
            mc[mech] = {}
            for name, p, _, _ in LINES:
                q = quantile_interval(r, p, alpha)
                mc[mech][name] = {**q, "t_s": float(runs.t_s[-1] - runs.t_s[0]),
                                  "covariance_m": float(radial_quantile(res.P_NE_m2[k], p))}
    return ScorecardRecord(hours, cov, mc, conf)


def final_radial_errors_m(err: np.ndarray, truth, t_s: np.ndarray) -> np.ndarray:
    """Horizontal radial error (m) of each run at the last output epoch, from its ``dL``,
    ``dlambda`` (rad) and the truth's radii there; diverged runs (NaN) left out."""
    k = int(np.argmin(np.abs(truth.t_s - t_s[-1])))
    lat, alt = truth.lat_rad[k], truth.alt_m[k]
    R_N, R_E = earth.radii(lat)
    north = err[:, -1, 3] * (R_N + alt)
    east = err[:, -1, 4] * (R_E + alt) * np.cos(lat)
    r = np.hypot(north, east)
    return r[np.isfinite(r)]


def quantile_interval(x: np.ndarray, p: float, alpha: float) -> dict:
    """The sample ``p``-quantile of ``x`` and its distribution-free two-sided interval at level
    ``1 − 2 alpha``: the order statistics ``x_(l) ≤ q_p ≤ x_(u)`` with ranks from the binomial
    (N, p) quantiles (Conover, Practical Nonparametric Statistics, §3.2)."""
    from scipy.special import bdtr

    xs = np.sort(np.asarray(x, float))
    n = len(xs)
    # largest l with P(B <= l - 1) <= alpha, smallest u with P(B <= u - 1) >= 1 - alpha (B ~ Bin(n, p))
    cdf = bdtr(np.arange(n + 1), n, p)  # cdf[k] = P(B <= k)
    lo_rank = int(np.searchsorted(cdf, alpha, side="right"))  # P(B <= lo_rank - 1) <= alpha
    hi_rank = int(np.searchsorted(cdf, 1.0 - alpha, side="left")) + 1
    lo = float(xs[lo_rank - 1]) if lo_rank >= 1 else 0.0
    hi = float(xs[hi_rank - 1]) if hi_rank <= n else None  # None: no order statistic is high enough
    return {"radius_m": float(np.quantile(xs, p)), "interval_m": (lo, hi), "runs": int(n)}
