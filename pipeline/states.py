"""The error states, named once: the linear model, the covariance, the replicas, the run
directory's arrays, ``metrics.json`` and the report all use these names, in this order.

Each is "computed minus true" (tilts: the small rotation from the true NED frame ``n`` to the
computed/platform frame ``p``, ``C_n_p ≈ I − [ψ×]``; see ``docs/conventions.md``).  The 8-state
model (the paper's) is the first eight; the 9th, ``dh``, is the vertical channel.
"""
from __future__ import annotations

STATE_NAMES = ("dv_N", "dv_E", "dv_D", "dL", "dlambda", "psi_N", "psi_E", "psi_D", "dh")
STATE_UNITS = ("m/s", "m/s", "m/s", "rad", "rad", "rad", "rad", "rad", "m")
STATE_DOC = (
    "north velocity error, computed minus true",
    "east velocity error, computed minus true",
    "down velocity error, computed minus true",
    "geodetic latitude error, computed minus true",
    "longitude error, computed minus true",
    "tilt about north: small rotation from the true NED frame to the platform frame",
    "tilt about east: small rotation from the true NED frame to the platform frame",
    "azimuth misalignment about down: small rotation from the true NED frame to the platform frame",
    "height error, computed minus true (9-state model only)",
)
#: unit suffix of each state in file keys (``errors.npz``: ``dv_N_mps``, ``dL_rad``, ``dh_m``)
UNIT_SUFFIX = {"m/s": "mps", "rad": "rad", "m": "m"}
ERROR_KEYS = tuple(f"{n}_{UNIT_SUFFIX[u]}" for n, u in zip(STATE_NAMES, STATE_UNITS))


def names(n: int) -> tuple[str, ...]:
    """The first ``n`` (8 or 9) state names."""
    return STATE_NAMES[:n]
