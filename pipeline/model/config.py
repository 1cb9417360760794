"""The scenario ``[analysis]`` section: which error model and how the covariance is propagated.

::

    [analysis]
    states = 9                 # 8 (the paper's model) or 9 (with the vertical channel δh)
    mechanization = "strapdown"  # or "platform" (gimballed, sensor errors in platform axes)
    earth_model = "wgs84"      # or "spherical" (the paper's single radius)
    baro_tau_s = 0.0           # > 0: baro-damped vertical loop (states = 9), s
    step_s = 1.0               # longest covariance propagation step, s
    max_angle_rad = 0.1        # strapdown: steps shrink so the body turns < this within a step
    budget = true              # also propagate every error source on its own

:data:`ANALYSIS_FIELDS` is the one declaration of these keys (type, default, range, doc);
:func:`parse_analysis_section` is called by :func:`pipeline.config.resolve`.
"""
from __future__ import annotations

from dataclasses import dataclass

from pipeline.model.earth_cs import EARTH_MODELS
from pipeline.model.error_model import MECHANIZATIONS, ModelConfig
from pipeline.schema import Field, check_table
from pipeline.usererror import UserError

ANALYSIS_FIELDS = {
    "states": Field(int, 9, choices=(8, 9), doc="error-model state count: 8 (paper) or 9 (+ height)"),
    "mechanization": Field(str, "strapdown", choices=MECHANIZATIONS, doc="INS mechanization"),
    "earth_model": Field(str, "wgs84", choices=EARTH_MODELS, doc="radii and gravity of the model"),
    "baro_tau_s": Field(float, 0.0, 0.0, 1e5, doc="baro-loop time constant, s (0 = free inertial)"),
    "step_s": Field(float, 1.0, 0.0, 60.0, min_exclusive=True, doc="longest propagation step, s"),
    "max_angle_rad": Field(float, 0.1, 0.0, 1.0, doc="adaptive-step rotation bound, rad (0 = fixed)"),
    "budget": Field(bool, True, doc="also propagate each error source alone (error budget)"),
}


@dataclass(frozen=True)
class AnalysisConfig:
    """Parsed ``[analysis]``: the model and the propagation settings (no defaults here: they are
    declared once, in :data:`ANALYSIS_FIELDS`)."""

    model: ModelConfig
    step_s: float
    max_angle_rad: float
    budget: bool


def parse_analysis_section(table: dict, where: str = "analysis") -> AnalysisConfig:
    d = check_table(table, ANALYSIS_FIELDS, where)
    if d["baro_tau_s"] > 0 and d["states"] != 9:
        raise UserError("a baro-damped vertical loop needs states = 9", f"{where}.baro_tau_s")
    model = ModelConfig(d["states"], d["mechanization"], d["earth_model"], d["baro_tau_s"])
    return AnalysisConfig(model, d["step_s"], d["max_angle_rad"], d["budget"])
