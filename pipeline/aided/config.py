"""The scenario ``[aiding]`` section: GNSS-aided navigation and its outages (absent: free inertial).

::

    [aiding]
    gnss_pos_sigma_m = [2.5, 2.5, 5.0]   # GNSS position noise 1σ, north/east/down (a number: all three)
    gnss_vel_sigma_mps = 0.0             # GNSS velocity noise 1σ (0: no velocity measurement)
    gnss_rate_hz = 1.0                   # measurement rate
    outage_s = 0.0                       # periodic outages: this long ...
    period_s = 0.0                       # ... every period_s (the GNSS/INS literature's protocol)
    first_outage_s = 0.0                 # start of the first periodic outage (0: one period in)
    filter_grade = ""                    # the filter's own IMU model (a preset; "": the [imu] truth's)
    runs = 100                           # filter Monte Carlo runs (default: [ins] runs; 0: LinCov only)
    baro_sigma_m = 0.0                   # barometric altitude measured by the filter: noise 1σ (0: none)
    baro_rate_hz = 1.0                   # ... its rate (GNSS outages do not stop it)
    baro_bias_sigma_m = 0.0              # ... its bias, first-order Gauss-Markov: σ (0: none) ...
    baro_bias_tau_s = 3600.0             # ... and correlation time
    heading_sigma_deg = 0.0              # magnetic heading measured by the filter: noise 1σ (0: none)
    heading_rate_hz = 1.0                # ... its rate (GNSS outages do not stop it)

    [[aiding.outage]]                    # explicit windows, by time or by segment
    start_s = 300.0                      # or: segment = "pullup" (starts when that segment starts)
    duration_s = 60.0

:data:`AIDING_FIELDS` and :data:`OUTAGE_FIELDS` declare the keys; :func:`parse_aiding_section`
is called by :func:`pipeline.config.resolve` (the segment names are checked there, the outage
times against the flight once it is flown).
"""
from __future__ import annotations

from dataclasses import dataclass

from pipeline.schema import Derived, Field, check_table
from pipeline.usererror import UserError

AIDING_FIELDS = {
    "gnss_pos_sigma_m": Field(list, [2.5, 2.5, 5.0], doc="GNSS position noise 1σ north/east/down, m (or a number)"),
    "gnss_vel_sigma_mps": Field(float, 0.0, 0.0, 100.0, doc="GNSS velocity noise 1σ, m/s (0 = not measured)"),
    "gnss_rate_hz": Field(float, 1.0, 0.0, 100.0, min_exclusive=True, doc="GNSS measurement rate, Hz"),
    "outage_s": Field(float, 0.0, 0.0, 1e6, doc="periodic outages: duration, s (0 = none)"),
    "period_s": Field(float, 0.0, 0.0, 1e6, doc="periodic outages: period, s"),
    "first_outage_s": Field(float, 0.0, 0.0, 1e7, doc="start of the first periodic outage, s (0 = one period in)"),
    "filter_grade": Field(str, "", doc="the filter's IMU model: a grade preset ('' = the [imu] truth's own)"),
    "outage": Field(list, [], doc="explicit outage windows [[aiding.outage]] (start_s or segment, duration_s)"),
    "baro_sigma_m": Field(float, 0.0, 0.0, 1000.0, doc="barometric altitude in the filter: noise 1σ, m (0 = none)"),
    "baro_rate_hz": Field(float, 1.0, 0.0, 100.0, min_exclusive=True, doc="barometric altitude rate, Hz"),
    "baro_bias_sigma_m": Field(float, 0.0, 0.0, 1e4, doc="baro bias (Gauss-Markov) 1σ, m (0 = no bias state)"),
    "baro_bias_tau_s": Field(float, 3600.0, 0.0, 1e7, min_exclusive=True, doc="baro bias correlation time, s"),
    "heading_sigma_deg": Field(float, 0.0, 0.0, 90.0, doc="magnetic heading in the filter: noise 1σ, deg (0 = none)"),
    "heading_rate_hz": Field(float, 1.0, 0.0, 100.0, min_exclusive=True, doc="magnetic heading rate, Hz"),
    "runs": Field(int, Derived("[ins] runs"), 0, 100000,
                  doc="Monte Carlo runs of the aided replicas (0 = LinCov only; otherwise at least 2)"),
}
OUTAGE_FIELDS = {
    "start_s": Field(float, -1.0, 0.0, 1e7, doc="outage start, s from the flight's start"),
    "segment": Field(str, "", doc="or: the outage starts when this segment starts"),
    "duration_s": Field(float, 60.0, 0.0, 1e6, min_exclusive=True, doc="outage duration, s"),
}


@dataclass(frozen=True)
class Outage:
    start_s: float | None  # None: at the start of ``segment``
    segment: str
    duration_s: float


@dataclass(frozen=True)
class AidingConfig:
    gnss_pos_sigma_m: tuple[float, float, float]
    gnss_vel_sigma_mps: float
    gnss_rate_hz: float
    outages: tuple[Outage, ...]
    outage_s: float
    period_s: float
    first_outage_s: float
    filter_grade: str
    runs: int | None  # None until resolved against [ins] (pipeline.config.resolve)
    baro_sigma_m: float = 0.0
    baro_rate_hz: float = 1.0
    baro_bias_sigma_m: float = 0.0
    baro_bias_tau_s: float = 3600.0
    heading_sigma_deg: float = 0.0
    heading_rate_hz: float = 1.0
    where: str = "aiding"


def parse_aiding_section(table: dict, where: str, segment_names: tuple[str, ...] = ()) -> AidingConfig | None:
    """``None`` without an ``[aiding]`` table; else the checked configuration (one UserError line
    per mistake, naming the key)."""
    if not table:
        return None
    table = dict(table)
    one = table.get("gnss_pos_sigma_m")
    if isinstance(one, (int, float)) and not isinstance(one, bool):  # one number: all three axes
        table["gnss_pos_sigma_m"] = [float(one)] * 3
    d = check_table(table, AIDING_FIELDS, where)
    pos = d["gnss_pos_sigma_m"]
    if not (isinstance(pos, list) and len(pos) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                           for x in pos)):
        raise UserError("expected a number or [north, east, down] in m", f"{where}.gnss_pos_sigma_m")
    if any(not (x > 0) for x in pos):
        raise UserError(f"expected positive σ (m), got {pos}", f"{where}.gnss_pos_sigma_m")
    if (d["outage_s"] > 0) != (d["period_s"] > 0):
        raise UserError("periodic outages need both outage_s and period_s", f"{where}.period_s")
    if d["outage_s"] > 0 and d["outage_s"] >= d["period_s"]:
        raise UserError(f"expected outage_s < period_s ({d['outage_s']:g} >= {d['period_s']:g}): GNSS would never return",
                        f"{where}.outage_s")
    outages = []
    if not isinstance(d["outage"], list) or not all(isinstance(o, dict) for o in d["outage"]):
        raise UserError("expected an array of tables [[aiding.outage]]", f"{where}.outage")
    for i, o in enumerate(d["outage"]):
        w = f"{where}.outage[{i}]"
        od = check_table(o, OUTAGE_FIELDS, w)
        has_t, has_seg = "start_s" in o, bool(od["segment"])
        if has_t == has_seg:
            raise UserError("give either start_s or segment", w)
        if has_seg and od["segment"] not in segment_names:
            import difflib

            hint = difflib.get_close_matches(od["segment"], list(segment_names), n=1)
            raise UserError(f"unknown segment '{od['segment']}'" + (f" (did you mean '{hint[0]}'?)" if hint else "")
                            + f"; segments: {', '.join(segment_names) or 'none'}", f"{w}.segment")
        outages.append(Outage(od["start_s"] if has_t else None, od["segment"], od["duration_s"]))
    timed = sorted((o for o in outages if o.start_s is not None), key=lambda o: o.start_s)
    for a, b in zip(timed, timed[1:]):
        if b.start_s < a.start_s + a.duration_s:
            raise UserError(f"outage windows overlap ({a.start_s:g}+{a.duration_s:g} s and {b.start_s:g} s)", f"{where}.outage")
    if d["baro_bias_sigma_m"] > 0 and not d["baro_sigma_m"] > 0:
        raise UserError("a baro bias needs the baro measurement (baro_sigma_m > 0)", f"{where}.baro_bias_sigma_m")
    if d["runs"] == 1:
        raise UserError("expected 0 (no Monte Carlo) or at least 2 runs (a sample σ needs two)", f"{where}.runs")
    if d["filter_grade"]:
        from pipeline.errors.imu_grades import preset_names

        if d["filter_grade"] not in preset_names():
            raise UserError(f"unknown grade '{d['filter_grade']}'; presets: {', '.join(preset_names())}",
                            f"{where}.filter_grade")
    return AidingConfig(tuple(float(x) for x in pos), d["gnss_vel_sigma_mps"], d["gnss_rate_hz"], tuple(outages),
                        d["outage_s"], d["period_s"], d["first_outage_s"], d["filter_grade"], d["runs"], d["baro_sigma_m"],
                        d["baro_rate_hz"], d["baro_bias_sigma_m"], d["baro_bias_tau_s"], d["heading_sigma_deg"],
                        d["heading_rate_hz"], where)
