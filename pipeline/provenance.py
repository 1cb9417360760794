"""Versions of what computed a run (for ``run.json`` and the exports' metadata)."""
from __future__ import annotations

import platform

import numpy as np

from pipeline import __version__


def versions() -> dict:
    import jsbsim
    import scipy

    return {"ins-error-pipeline": __version__, "python": platform.python_version(),
            "jsbsim": jsbsim.__version__, "numpy": np.__version__, "scipy": scipy.__version__}
