"""The scenario ``[ins]`` section: nonlinear replicas and Monte Carlo settings.

::

    [ins]
    mechanization = "strapdown"  # "platform" (gimballed, the paper's), "strapdown", or "both"
                                 # (default: [analysis] mechanization)
    imu_rate_hz = 0.0          # IMU increment rate, Hz; must divide the truth rate (0 = truth rate)
    vertical = "free"          # "free" (free inertial), "baro" (baro-aided loop),
                               # "external" (altitude from outside: the paper's 8-state model)
                               # (default: the vertical channel of [analysis]: 8 states → external,
                               #  9 → free, 9 with baro_tau_s > 0 → baro)
    baro_tau_s = 100.0         # baro loop time constant, s (vertical = "baro"; default: [analysis]
                               # baro_tau_s when > 0, else 100)
    baro_order = 2             # 2 (the linear model's loop) or 3 (three poles at -1/tau)
    runs = 200                 # Monte Carlo runs (>= 2: a sample σ needs two)
    seed = 1                   # master seed; run r uses SeedSequence(seed, spawn_key=(r,))
    output_interval_s = 1.0    # error-state output interval, s (a multiple of the IMU interval)
    workers = 0                # threads running replicas in parallel, 0 = one per core
    on_divergence = "error"    # "error": stop with a message naming the run and seed;
                               # "exclude": report diverged runs and leave them out of the statistics
    confidence = 0.99          # family-wise confidence of the consistency checks

:data:`INS_FIELDS` is the one declaration of these keys; :func:`parse_ins_section` resolves the
keys that follow ``[analysis]`` (so the replicas and the covariance describe the same system
unless the file says otherwise) and is called by :func:`pipeline.config.resolve`.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

from pipeline.model.config import AnalysisConfig, parse_analysis_section
from pipeline.model.error_model import ModelConfig
from pipeline.schema import Derived, Field, check_table

DEFAULT_BARO_TAU_S = 100.0

INS_FIELDS = {
    "mechanization": Field(str, Derived("[analysis] mechanization"), choices=("platform", "strapdown", "both"),
                           doc="replica mechanization(s)"),
    "imu_rate_hz": Field(float, 0.0, 0.0, 10000.0,
                         doc="IMU rate, Hz; divides the truth sample rate (0 = the truth sample rate)"),
    "vertical": Field(str, Derived("from [analysis]: 8 states → external, 9 → free, 9 with baro_tau_s → baro"),
                      choices=("free", "baro", "external"),
                      doc="vertical channel: free inertial, baro-aided, altitude from outside (8-state)"),
    "baro_tau_s": Field(float, Derived(f"[analysis] baro_tau_s when > 0, else {DEFAULT_BARO_TAU_S:g}"), 1.0, 1e5,
                        doc="baro loop time constant, s (vertical = baro only)"),
    "baro_order": Field(int, 2, choices=(2, 3), doc="baro loop order"),
    "runs": Field(int, 200, 2, 100000, doc="Monte Carlo runs (a sample σ needs two)"),
    "seed": Field(int, 1, 0, 2**63 - 1, doc="master seed of the Monte Carlo"),
    "output_interval_s": Field(float, 1.0, 0.0, 3600.0, min_exclusive=True,
                               doc="error-state output interval, s"),
    "workers": Field(int, 0, 0, 256, doc="parallel replica threads (0 = one per core)"),
    "on_divergence": Field(str, "error", choices=("error", "exclude"), doc="what a diverged run does"),
    "confidence": Field(float, 0.99, 0.5, 0.999999, doc="family-wise confidence of the checks"),
}


@dataclass(frozen=True)
class InsConfig:
    """Parsed and resolved ``[ins]`` section (SI); every field has its value (no defaults here:
    they are declared once, in :data:`INS_FIELDS`).  ``baro_tau_s`` is None unless
    ``vertical == "baro"``; ``workers`` is the thread count actually used."""

    mechanization: str
    imu_rate_hz: float
    vertical: str
    baro_tau_s: float | None
    baro_order: int
    runs: int
    seed: int
    output_interval_s: float
    workers: int
    on_divergence: str
    confidence: float
    where: str = "ins"

    @property
    def mechanizations(self) -> tuple[str, ...]:
        return ("platform", "strapdown") if self.mechanization == "both" else (self.mechanization,)

    def model_config(self, mechanization: str) -> ModelConfig:
        """The linear model that describes this replica (same vertical channel)."""
        if self.vertical == "external":
            return ModelConfig(8, mechanization)
        if self.vertical == "free":
            return ModelConfig(9, mechanization)
        return ModelConfig(9, mechanization, baro_tau_s=self.baro_tau_s)

    def to_metrics(self) -> dict:
        return {k: getattr(self, k) for k in ("mechanization", "imu_rate_hz", "vertical", "baro_tau_s",
                                              "baro_order", "runs", "seed", "output_interval_s",
                                              "on_divergence", "confidence")}


def vertical_of(model: ModelConfig) -> str:
    """The replicas' vertical channel that a linear model describes: 8 states → external, 9 → free,
    9 with a baro loop → baro (the inverse of :meth:`InsConfig.model_config`)."""
    return "external" if model.states == 8 else "baro" if model.baro_tau_s > 0 else "free"


def cores() -> int:
    """CPU cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def parse_ins_section(table: dict, where: str = "ins", analysis: AnalysisConfig | None = None) -> InsConfig:
    """``[ins]`` checked against :data:`INS_FIELDS`, with what it leaves unsaid taken from the
    ``[analysis]`` model (``analysis``; default: the ``[analysis]`` defaults)."""
    d = check_table(table, INS_FIELDS, where)
    model = (analysis or parse_analysis_section({})).model
    if d["mechanization"] is None:
        d["mechanization"] = model.mechanization
    if d["vertical"] is None:
        d["vertical"] = vertical_of(model)
    if d["vertical"] != "baro":
        d["baro_tau_s"] = None
    elif d["baro_tau_s"] is None:
        d["baro_tau_s"] = model.baro_tau_s if model.baro_tau_s > 0 else DEFAULT_BARO_TAU_S
    d["workers"] = d["workers"] or cores()
    return InsConfig(**d, where=where)
