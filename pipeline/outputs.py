"""The scenario ``[outputs]`` section: which artifacts a run writes.

::

    [outputs]
    tlog = true              # flight.tlog (MAVLink 2)
    mcap = true              # flight.mcap + foxglove_layout.json
    export_rate_hz = 10.0    # tlog/MCAP state-message rate, Hz (0 = every stored sample)
    report = true            # report.html
    pdf = true               # report.pdf (only with report = true)
    csv = false              # truth.csv

The export keys come from :data:`pipeline.io.config.EXPORT_FIELDS`; :func:`parse_outputs_section`
is called by :func:`pipeline.config.resolve`.
"""
from __future__ import annotations

from dataclasses import dataclass

from pipeline.io.config import EXPORT_FIELDS, ExportConfig, export_config
from pipeline.schema import Field, check_table

OUTPUT_FIELDS = {
    **EXPORT_FIELDS,
    "report": Field(bool, True, doc="write report.html"),
    "pdf": Field(bool, True, doc="also write report.pdf (with report = true)"),
    "csv": Field(bool, False, doc="also write truth.csv"),
}


@dataclass(frozen=True)
class OutputsConfig:
    exports: ExportConfig
    report: bool
    pdf: bool
    csv: bool


def parse_outputs_section(table: dict, where: str = "outputs") -> OutputsConfig:
    d = check_table(table, OUTPUT_FIELDS, where)
    return OutputsConfig(export_config(d), d["report"], d["pdf"] and d["report"], d["csv"])
