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
    assert set(man["timings_s"]) == {"truth", "covariance", "montecarlo", "scorecard"}
    assert all(v > 0 for v in man["timings_s"].values())
    assert not (out / "budget.npz").exists() and not (out / "flight.tlog").exists()


def test_without_the_pdf_compiler_the_run_writes_the_html_report_and_says_why(scn, tmp_path, cli, monkeypatch):
    """A machine where the PDF engine does not load (simulated: a ``typst`` module that fails
    to import ahead of the real one): exit 0, report.html written, no report.pdf, one warning
    line naming the package, run.json saying why."""
    fake = tmp_path / "fake_site"
    fake.mkdir()
    (fake / "typst.py").write_text('raise ImportError("simulated: typst wheel missing on this machine")\n')
    monkeypatch.setenv("PYTHONPATH", str(fake))  # conftest.run_cli puts the repo ahead of it
    out = tmp_path / "run"
    r = cli("run", str(scn), "-o", str(out), "-q")
    assert r.returncode == 0, r.stderr
    warn = [ln for ln in r.stderr.splitlines() if "warning" in ln]
    assert len(warn) == 1 and "typst" in warn[0] and "Traceback" not in r.stderr, r.stderr
    assert (out / "report.html").is_file() and not (out / "report.pdf").exists()
    man = json.loads((out / "run.json").read_text())
    assert man["stages"]["report"].startswith("done (HTML only:") and "typst" in man["stages"]["report"]
    assert "report.pdf" not in man["artifacts"]


def test_rerun_replaces_a_run_and_refuses_a_foreign_directory(scn, tmp_path, cli):
    out = tmp_path / "run"
    assert cli("run", str(scn), "-o", str(out), "-q", "--set", "outputs.tlog=true").returncode == 0
    assert (out / "flight.tlog").is_file()
    # again, without the tlog: nothing of the earlier run survives beside the new one
    assert cli("run", str(scn), "-o", str(out), "-q").returncode == 0
    assert not (out / "flight.tlog").exists()
    assert set(json.loads((out / "run.json").read_text())["artifacts"]) >= {"metrics.json", "truth.npz"}
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("my notes")
    r = cli("run", str(scn), "-o", str(foreign), "-q")
    assert r.returncode == 2 and "not a run directory" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]
