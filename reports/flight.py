"""Flight series for the report's plots: the load factor ``n = −f_z / g0`` (body z specific
force, g0 = 9.80665 m/s²; 1 in level flight), as the truth stage defines it
(:func:`pipeline.flight.stage.flight_metrics`)."""
from __future__ import annotations

import numpy as np

from pipeline.earth import G0_MPS2


def load_factor_g(traj) -> np.ndarray:
    """``(N,)`` load factor along body z, in g."""
    return -traj.f_ib_b[:, 2] / G0_MPS2
