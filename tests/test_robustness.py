"""A run killed with SIGKILL at random points leaves nothing that looks complete; rerunning gives
the result of an uninterrupted run.  Numerical failures are reported, never written as results."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from pipeline import rundir
from tests.conftest import REPO

SCENARIO = ["c172p_short", "--set", "ins.runs=20", "--set", "outputs.pdf=false"]


def _cmd(out):
    from pipeline.flight.canned import canned_dir

    return [sys.executable, "-m", "pipeline", "run", str(canned_dir() / "c172p_short.toml"), *SCENARIO[1:],
            "-o", str(out), "-q"]


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _physics(run_dir) -> dict:
    m = json.loads((run_dir / "metrics.json").read_text())
    m.pop("timings_s", None)
    return m


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "run"
    subprocess.run(_cmd(out), env=_env(), check=True, capture_output=True, timeout=600)  # compiles, caches
    t0 = time.perf_counter()  # the wall time of a warm run: the kills below land inside one
    subprocess.run(_cmd(out), env=_env(), check=True, capture_output=True, timeout=600)
    return out, time.perf_counter() - t0


def test_sigkill_at_random_points_then_rerun(tmp_path, reference):
    ref_dir, wall = reference
    rng = np.random.default_rng(20261213)  # the kill times are reproducible
    out = tmp_path / "run"
    for delay in np.sort(rng.uniform(0.3, 0.95, size=4)) * wall:
        proc = subprocess.Popen(_cmd(out), env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
        proc.wait()
        if proc.returncode == -signal.SIGKILL:
            if rundir.is_complete(out):  # killed while the finished run was exiting: then it is whole
                listed = json.loads((out / "run.json").read_text())["artifacts"]
                assert all((out / a).exists() for a in listed), f"killed at {delay:.1f} s: run.json lists missing files"
            for p in out.iterdir():  # every artifact with its own name is whole (atomic rename)
                if p.suffix == ".npz" and not p.name.startswith("."):
                    with np.load(p) as z:
                        assert z.files
                if p.suffix == ".json" and not p.name.startswith("."):
                    json.loads(p.read_text())
    subprocess.run(_cmd(out), env=_env(), check=True, capture_output=True, timeout=600)
    assert rundir.is_complete(out)
    assert not list(out.glob(".*.tmp*"))
    assert _physics(out) == _physics(ref_dir)
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in ref_dir.iterdir())


def test_sigkill_of_a_run_leaves_no_process_behind(tmp_path, reference):
    """A run starts no helper process: SIGKILL of the run (mid-flight, mid-analysis) leaves its
    process group empty at once — nothing re-parented keeps computing or writing."""
    _, wall = reference
    for frac in (0.2, 0.6):
        proc = subprocess.Popen(_cmd(tmp_path / f"k{frac}"), env=_env(), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)
        time.sleep(frac * wall)
        alive = proc.poll() is None
        proc.send_signal(signal.SIGKILL) if alive else None
        proc.wait()
        time.sleep(0.2)
        with pytest.raises(ProcessLookupError):
            os.killpg(proc.pid, 0)  # no process of the run's group is left


class _Broken:
    """A stage record whose figures turn NaN (for the guard below)."""

    written = ()

    def metrics(self):
        return {"covariance": {"sigma_h_m": {"final": float("nan")}}}

    def arrays(self):
        return {}


def broken_stage(cfg, inputs, out=None, progress=None):
    return _Broken()


def test_nonfinite_result_is_refused(tmp_path, monkeypatch):
    """A stage whose figures turn NaN/Inf is stopped with the stage and the key, and the run is
    not marked complete."""
    from pipeline import runner
    from pipeline.flight.canned import canned_scenario
    from pipeline.spine import STAGES, Stage
    from pipeline.usererror import UserError

    monkeypatch.setattr(runner, "STAGES", (STAGES[0], Stage("covariance", "tests.test_robustness:broken_stage",
                                                            needs=("truth",))))
    with pytest.raises(UserError, match=r"covariance: non-finite value at metrics.json covariance.sigma_h_m.final"):
        runner.run_scenario(canned_scenario("c172p_short"), tmp_path / "r", quiet=True, report=False)
    assert not rundir.is_complete(tmp_path / "r")


def test_thousands_of_segments(tmp_path):
    """A c172p flight of 1500 short segments flies (every segment labelled in the record);
    10001 segments are refused with the limit named."""
    from pipeline import scenario
    from pipeline.flight.truth import make_truth
    from pipeline.usererror import UserError

    head = ('aircraft = "c172p"\n[initial]\nlat_deg = 45.0\nlon_deg = 7.0\nalt_m = 1000.0\nspeed_kt = 100.0\n'
            '[simulation]\nsample_rate_hz = 50.0\n')
    seg = '[[segment]]\ntype = "level"\nduration_s = 0.2\n'
    traj = make_truth(scenario.parse_text(head + seg * 1500, "many.toml"))
    assert len(traj.segment_names) == 1500 and len(np.unique(traj.segment)) == 1500
    assert abs(traj.duration_s - 300.0) < 1.0
    with pytest.raises(UserError, match="expected at most 10000 segments"):
        scenario.parse_text(head + seg * 10001, "toomany.toml")
