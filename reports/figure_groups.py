"""The run report's figures, in groups that are pure functions of the run's data.

Each group names the pipeline stages whose files it reads (``NEEDS``), so that the report worker
(:mod:`reports.worker`) can render it as soon as those stages have finished, while the pipeline
goes on; :func:`reports.build.render_run` renders any group it was not handed.  The sections
(:mod:`reports.sections`) lay the figures out; they never make them.

A group reads only files that no later stage rewrites and the metrics of its own stages, so a
group rendered early is byte-for-byte the group rendered at the end (tested).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from reports.fmt import first, fmt, get

#: metrics keys of the radial drift rate printed on the horizontal-error figure (newest first)
DRIFT_KEYS = ("covariance.drift_rate_nmi_h", "covariance.radial_drift_rate_nmi_h")


def flight(run) -> list:
    if run.traj is None or len(run.traj) < 2:
        return []
    from reports.plots_flight import flight_figures

    return flight_figures(run.traj)


def errors(run) -> list:
    cov, mc = run.cov, run.mc
    if cov is None and mc is None:
        return []
    from reports import plots_errors as pe

    figs = [pe.state_sigmas(cov, mc, run.traj)]
    if cov is not None and ("horiz_sigma_m" in cov or "cep_m" in cov):
        _, v = first(run.metrics, *DRIFT_KEYS)
        drift = f"radial drift rate {fmt(v)} nmi/h" if v is not None else None
        figs.append(pe.horizontal_vertical(cov, drift))
    return figs


def budget(run) -> list:
    from reports import plots_errors as pe

    cov, b = run.cov, run.metrics.get("budget")
    if cov is not None and "budget_names" in cov and "budget_horiz_sigma_m" in cov:
        names = [str(s) for s in cov["budget_names"].tolist()]
        vals = np.asarray(cov["budget_horiz_sigma_m"], float)
        return [pe.budget_chart(names, vals[:, -1], "m", (cov["t_s"], vals))]
    if isinstance(b, dict) and isinstance(get(b, "metrics.sigma_h_m.contributions"), dict):
        c = get(b, "metrics.sigma_h_m.contributions")
        names = list(c)
        return [pe.budget_chart(names, np.array([float(c[n].get("final", 0.0)) for n in names]), "m")]
    return []


def checks(run) -> list:
    mc = run.mc
    if mc is None or "cov_sigma" not in mc or not np.isfinite(mc["cov_sigma"]).any():
        return []
    from reports import plots_errors as pe
    from reports.sections import mc_bounds

    return [pe.mc_consistency(mc, mc_bounds(run.metrics))]


#: group -> function of a RunData returning its figures (report order)
GROUPS: dict[str, Callable] = {"flight": flight, "errors": errors, "budget": budget, "checks": checks}
#: group -> the pipeline stages (``pipeline.runner.STAGES``) whose outputs it reads
NEEDS: dict[str, frozenset] = {"flight": frozenset({"truth"}),
                               "errors": frozenset({"truth", "covariance", "montecarlo"}),
                               "budget": frozenset({"covariance", "budget"}),
                               "checks": frozenset({"montecarlo"})}


def render(run, groups=None) -> dict[str, list]:
    """``{group: [Fig, ...]}`` of ``groups`` (default: all)."""
    return {g: GROUPS[g](run) for g in (GROUPS if groups is None else groups)}
