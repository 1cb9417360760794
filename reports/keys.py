"""Where the report finds numbers in ``metrics.json`` when more than one section needs them."""
from __future__ import annotations

from reports.fmt import flatten, is_number

#: metrics keys of the radial drift rate printed on the horizontal-error figure (newest first)
DRIFT_KEYS = ("covariance.drift_rate_nmi_h", "covariance.radial_drift_rate_nmi_h")


def mc_bounds(m: dict):
    """The σ-ratio bounds of the Monte Carlo check: the first ``...ratio_bounds`` / ``...bounds``
    pair (or ``bound_lo``/``bound_hi``) anywhere under ``montecarlo``."""
    tree = m.get("montecarlo")
    if not isinstance(tree, dict):
        return None
    leaves = dict(flatten(tree))
    for key in leaves:
        base = key.rsplit("[", 1)[0]
        if key.endswith("[0]") and base.split(".")[-1] in ("ratio_bounds", "bounds") and f"{base}[1]" in leaves:
            lo, hi = leaves[key], leaves[f"{base}[1]"]
            if is_number(lo) and is_number(hi):
                return float(lo), float(hi)
    lo = next((v for k, v in leaves.items() if k.split(".")[-1] in ("bound_lo", "ratio_bound_lo")), None)
    hi = next((v for k, v in leaves.items() if k.split(".")[-1] in ("bound_hi", "ratio_bound_hi")), None)
    if is_number(lo) and is_number(hi):
        return float(lo), float(hi)
    return None
