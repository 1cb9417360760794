"""Property-based fuzzing of scenario files: every generated file is either accepted or refused
with a UserError (exit code 2 at the CLI) — never another exception, never a traceback."""
from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline import scenario
from pipeline.cli import main
import tomli_w

from pipeline import config
from pipeline.usererror import UserError

_SCALARS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.integers(min_value=-10**12, max_value=10**12),
    st.booleans(),
    st.text(max_size=12),
    st.lists(st.integers(-5, 5), max_size=3),
)


def _value_for(field):
    """A plausible value for a schema field, or (sometimes) a wrong one."""
    if field.choices:
        good = st.sampled_from(field.choices)
    elif field.kind is float:
        lo = -1e6 if field.min is None else field.min - abs(field.min) * 0.2 - 1.0
        hi = 1e6 if field.max is None else field.max * 1.2 + 1.0
        good = st.floats(min_value=lo, max_value=hi, allow_nan=False)
    elif field.kind is int:
        good = st.integers(min_value=-10, max_value=2**31 + 5)
    elif field.kind is bool:
        good = st.booleans()
    else:
        good = st.text(max_size=10)
    return st.one_of(good, good, good, _SCALARS)


def _table(fields, drop_required=True):
    keys = list(fields)

    @st.composite
    def build(draw):
        out = {}
        for k in keys:
            f = fields[k]
            if draw(st.integers(0, 9)) == 0 and (drop_required or not f.required):
                continue  # missing (sometimes a required one)
            if not f.required and draw(st.booleans()):
                continue
            out[k] = draw(_value_for(f))
        if draw(st.integers(0, 14)) == 0:
            out[draw(st.sampled_from(["bogus", "lat", "durationS", "bank"]))] = 1.0
        return out

    return build()


def _valid_value(field, key):
    if field.choices:
        return st.sampled_from(field.choices)
    if field.kind is bool:
        return st.booleans()
    if field.kind is str:
        return st.text(alphabet="abcdefgh _-", max_size=8)
    lo = field.min if field.min is not None else -1e3
    hi = field.max if field.max is not None else 1e3
    if field.kind is int:
        return st.integers(int(math.ceil(lo)), int(hi))
    return st.floats(lo, hi, exclude_min=field.min_exclusive, allow_nan=False)


@st.composite
def valid_scenario_docs(draw):
    """Documents the schema accepts (most of the time: cross-field rules may still refuse)."""
    stationary = draw(st.booleans())
    doc = {"aircraft": "stationary" if stationary else draw(st.sampled_from(["c172p", "737", "A320", "f16"]))}
    ini = {"lat_deg": draw(st.floats(-89.9 if stationary else -85, 89.9 if stationary else 85)),
           "lon_deg": draw(st.floats(-180, 360)), "alt_m": draw(st.floats(-400, 12000)),
           "heading_deg": draw(st.floats(-360, 360))}
    if not stationary:
        ini["speed_kt"] = draw(st.floats(40, 600))
    doc["initial"] = ini
    rate = draw(st.sampled_from([20.0, 50.0, 100.0, 120.0, 200.0]))
    doc["simulation"] = {"rate_hz": rate, "sample_rate_hz": rate / draw(st.sampled_from([1, 2, 4]))}
    kinds = ["hold"] if stationary else [k for k in scenario.SEGMENT_FIELDS if k != "hold"]
    segs = []
    for _ in range(draw(st.integers(1, 5))):
        kind = draw(st.sampled_from(kinds))
        seg = {"type": kind}
        for k, f in scenario.SEGMENT_FIELDS[kind].items():
            if k == "type" or (not f.required and draw(st.booleans())):
                continue
            seg[k] = draw(_valid_value(f, k))
        segs.append(seg)
    doc["segment"] = segs
    return doc


@st.composite
def mutated_docs(draw):
    doc = draw(valid_scenario_docs())
    for _ in range(draw(st.integers(0, 2))):
        what = draw(st.integers(0, 5))
        table = draw(st.sampled_from(["initial", "simulation", "segment"]))
        target = doc[table][0] if table == "segment" else doc[table]
        if not isinstance(target, dict) or not target:
            continue
        key = draw(st.sampled_from(sorted(target)))
        if what == 0:
            del target[key]
        elif what == 1:
            target[key] = draw(_SCALARS)
        elif what == 2:  # any key a user can type, quoted by the writer when it has to be
            target[draw(st.one_of(st.just("bogus_" + key), st.text(min_size=1, max_size=12)))] = 1
        elif what == 3:
            doc[draw(st.sampled_from(["imu", "ins", "extra", "initial"]))] = draw(_SCALARS)
        elif what == 5:
            sec = draw(st.sampled_from(["imu", "ins", "analysis", "outputs"]))
            doc[sec] = draw(st.dictionaries(
                st.sampled_from(["grade", "states", "mechanization", "runs", "seed", "rate_hz", "tlog",
                                 "report", "step_s", "vertical", "bogus"]), _SCALARS, max_size=3))
        elif what == 4 and isinstance(target.get(key), float):
            target[key] = target[key] * draw(st.sampled_from([-1.0, 10.0, 1e6, 0.0]))
    return doc


def _check(text: str):
    try:
        scn = scenario.parse_text(text, "fuzz.toml")
        config.resolve(scn)
    except UserError as exc:
        msg = str(exc)
        assert msg.startswith("fuzz.toml") and "\n" not in msg.strip()
        return None
    assert scn.segments and math.isfinite(scn.initial["lat_deg"])
    return scn


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_docs())
def test_generated_scenarios_accepted_or_user_error(doc):
    try:
        text = tomli_w.dumps(doc)
    except (TypeError, ValueError):
        return  # not representable as TOML by construction
    scn = _check(text)
    if scn is not None and _cheap_to_fly(scn):
        _fly_or_user_error(scn)


def _cheap_to_fly(scn) -> bool:
    if scn.is_stationary:
        return sum(s["duration_s"] for s in scn.segments) * scn.sample_rate_hz <= 2e5
    return all(s.type == "level" and s["duration_s"] <= 3.0 for s in scn.segments)


def _fly_or_user_error(scn):
    from pipeline.flight.truth import make_truth

    try:
        traj = make_truth(scn)
    except UserError as exc:
        assert str(exc).startswith("fuzz.toml")
        return
    assert len(traj) >= 1 and traj.t_s[-1] >= 0


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=300), st.integers(0, 5))
def test_corrupted_bytes_accepted_or_user_error(tmp_path_factory, data, where):
    base = (b'aircraft = "stationary"\n[initial]\nlat_deg = 45.0\nlon_deg = 0.0\nalt_m = 0.0\n'
            b'[[segment]]\ntype = "hold"\nduration_s = 10.0\n')
    cut = len(base) * where // 5
    blob = base[:cut] + data + base[cut:]
    f = tmp_path_factory.mktemp("fz") / "fuzz.toml"
    f.write_bytes(blob)
    code = main(["validate", str(f)])
    assert code in (0, 2)


_BASE = ('aircraft = "stationary"\n[initial]\nlat_deg = 45.0\nlon_deg = 0.0\nalt_m = 0.0\n'
         '[[segment]]\ntype = "hold"\nduration_s = 10.0\n')


@settings(max_examples=300, deadline=None)
@given(st.lists(st.text(min_size=1, max_size=10), min_size=1, max_size=3),
       st.one_of(st.text(max_size=10), st.integers(-10, 10).map(str), st.sampled_from(["1", "true", "[1, 2]", "1e9"])))
def test_set_overrides_of_any_key_accepted_or_user_error(tmp_path_factory, parts, value):
    """``--set KEY=VALUE`` as a user types it (any Unicode in the key, dotted into tables): the
    production path (``scenario_from_args`` → resolve) accepts it or refuses with one UserError
    line naming the file — never another exception."""
    import argparse

    from pipeline.commands.fly import scenario_from_args

    f = tmp_path_factory.mktemp("set") / "s.toml"
    f.write_text(_BASE, encoding="utf-8")
    key = ".".join(p.replace("=", "") or "x" for p in parts)
    try:
        config.resolve(scenario_from_args(argparse.Namespace(scenario=str(f), set=[f"{key}={value}"])))
    except UserError as exc:
        msg = str(exc)
        assert "\n" not in msg.strip() and ("s.toml" in msg or msg.startswith("--set")), msg


def test_set_with_a_unicode_key_is_one_line_exit_2(tmp_path, capsys):
    """The case that used to end in a traceback: the key is written back quoted, then refused."""
    f = tmp_path / "s.toml"
    f.write_text(_BASE, encoding="utf-8")
    code = main(["run", str(f), "-o", str(tmp_path / "out"), "--set", "imu.gyro_bias_deg_h²=1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "gyro_bias_deg_h²" in err[0] and "imu" in err[0], err
    assert not (tmp_path / "out").exists()
