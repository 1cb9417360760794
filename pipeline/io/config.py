"""Export options of a scenario's ``[outputs]`` section.

The ``[outputs]`` table (:mod:`pipeline.outputs`) merges :data:`EXPORT_FIELDS` into its
fields and calls :func:`export_config` on the checked values::

    [outputs]
    tlog = true              # write flight.tlog (MAVLink 2)
    mcap = true              # write flight.mcap + foxglove_layout.json
    export_rate_hz = 10.0    # 0 = every stored sample
"""
from __future__ import annotations

from dataclasses import dataclass

from pipeline.schema import Field, check_table

EXPORT_FIELDS = {
    "tlog": Field(bool, True, doc="write flight.tlog (MAVLink 2 telemetry log)"),
    "mcap": Field(bool, True, doc="write flight.mcap and foxglove_layout.json (Foxglove)"),
    "export_rate_hz": Field(float, 10.0, 0.0, 1000.0,
                            doc="export rate of tlog/MCAP state messages, Hz (0 = every sample)"),
}


@dataclass(frozen=True)
class ExportConfig:
    """Which exports a run writes, at what rate (``rate_hz`` ``None`` = every sample)."""

    tlog: bool
    mcap: bool
    rate_hz: float | None


def export_config(values: dict) -> ExportConfig:
    """From checked ``[outputs]`` values."""
    d = values
    return ExportConfig(bool(d["tlog"]), bool(d["mcap"]), float(d["export_rate_hz"]) or None)


def parse_export_options(table: dict, where: str = "outputs") -> ExportConfig:
    """Check a table holding only the export keys (for callers without other output keys)."""
    return export_config(check_table(table, EXPORT_FIELDS, where))
