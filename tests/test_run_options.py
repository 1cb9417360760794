"""Options that validate are options that are used, and what cannot run is refused before any
work: ``inspipe run`` as a user calls it (a subprocess), on a short stationary scenario."""
from __future__ import annotations

import json

import pytest

SCENARIO = """
name = "opts"
aircraft = "stationary"
[initial]
lat_deg = 45.0
lon_deg = 7.0
alt_m = 100.0
[simulation]
rate_hz = 10.0
[[segment]]
type = "hold"
duration_s = 120.0
[ins]
runs = 8
[outputs]
tlog = false
mcap = false
"""


@pytest.fixture
def scn(tmp_path):
    p = tmp_path / "opts.toml"
    p.write_text(SCENARIO, encoding="utf-8")
    return p


def test_pdf_false_writes_the_html_report_only(scn, tmp_path, cli):
    out = tmp_path / "run"
    r = cli("run", str(scn), "-o", str(out), "-q", "--set", "outputs.pdf=false")
    assert r.returncode == 0, r.stderr
    assert (out / "report.html").is_file() and not (out / "report.pdf").exists()
    man = json.loads((out / "run.json").read_text())
    assert "report.pdf" not in man["artifacts"] and man["stages"]["report"] == "done"
    # the same directory with the PDF on: now it is there (the report is the same function)
    r = cli("report", str(out))
    assert r.returncode == 0 and (out / "report.pdf").is_file()


def test_report_false_writes_no_report(scn, tmp_path, cli):
    out = tmp_path / "run"
    r = cli("run", str(scn), "-o", str(out), "-q", "--set", "outputs.report=false")
    assert r.returncode == 0, r.stderr
    assert not (out / "report.html").exists() and not (out / "report.pdf").exists()
    assert json.loads((out / "run.json").read_text())["stages"]["report"] == "skipped: outputs.report = false"


@pytest.mark.parametrize("setting,key", [("ins.runs=1", "ins.runs"), ("ins.imu_rate_hz=3", "ins.imu_rate_hz"),
                                         ("ins.output_interval_s=0.01", "ins.output_interval_s"),
                                         ("imu.gyro_bias_deg_h²=1", "gyro_bias_deg_h²")])
def test_what_cannot_run_is_refused_before_the_flight(scn, tmp_path, cli, setting, key):
    out = tmp_path / "run"
    r = cli("run", str(scn), "-o", str(out), "-q", "--set", setting)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr and key in lines[0] and "opts.toml" in lines[0], lines
    assert not (out / "truth.npz").exists() and not out.exists()


def test_stage_timings_and_skips_are_recorded(scn, tmp_path, cli):
    """timings_s says what each stage that ran cost; a stage turned off says why."""
    out = tmp_path / "run"
    r = cli("run", str(scn), "-o", str(out), "-q", "--set", "analysis.budget=false", "--set", "outputs.report=false")
    assert r.returncode == 0, r.stderr
    man = json.loads((out / "run.json").read_text())
    assert man["stages"]["budget"] == "skipped: analysis.budget = false"
    assert man["stages"]["exports"] == "skipped: outputs.tlog = false and outputs.mcap = false"
    assert set(man["timings_s"]) == {"truth", "covariance", "montecarlo"}
    assert all(v > 0 for v in man["timings_s"].values())
    assert not (out / "budget.npz").exists() and not (out / "flight.tlog").exists()
