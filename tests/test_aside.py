"""The truth flown in a forked child (pipeline/flight/aside.py): the same record as a flight in
this process, the warm-up run here meanwhile, and an orphaned child leaves no truth behind."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from pipeline.flight import aside
from pipeline.flight.canned import canned_scenario
from pipeline.flight.trajectory import _ARRAYS
from pipeline.flight.truth import make_truth

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")


def test_forked_flight_is_the_in_process_flight_bit_for_bit(tmp_path):
    scn = canned_scenario("c172p_short")
    ran_in = []
    traj = aside.fly_aside(scn, tmp_path / "truth.npz", meanwhile=lambda: ran_in.append(os.getpid()))
    here = make_truth(scn)
    assert ran_in == [os.getpid()]  # the warm-up ran in this process
    for k in _ARRAYS:
        assert np.array_equal(getattr(traj, k), getattr(here, k)), k
    assert traj.segment_names == here.segment_names and traj.meta == here.meta


def test_a_failing_warm_up_does_not_fail_the_flight(tmp_path):
    def boom():
        raise RuntimeError("warm-up broke")

    traj = aside.fly_aside(canned_scenario("c172p_short"), tmp_path / "truth.npz", meanwhile=boom)
    assert len(traj) > 1000


def test_orphaned_child_stops_and_writes_nothing(tmp_path):
    """The parent is SIGKILLed while the child flies: the child notices at its next progress
    call and exits without writing truth.npz, and no process of the run remains."""
    script = textwrap.dedent(f"""
        import os, signal
        from pathlib import Path
        from pipeline.flight import aside
        from pipeline.flight.canned import canned_scenario
        scn = canned_scenario("b737_short")
        def die():
            open({str(tmp_path / "child.pid")!r}, "w").write("started")
            os.kill(os.getpid(), signal.SIGKILL)
        aside.fly_aside(scn, Path({str(tmp_path / "truth.npz")!r}), meanwhile=die)
    """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert res.returncode == -9, res.stderr
    assert (tmp_path / "child.pid").exists()
    time.sleep(3.0)  # longer than the whole b737 flight takes to fly here
    assert not (tmp_path / "truth.npz").exists()
    assert not list(tmp_path.glob(".*truth.npz*"))  # nor a temporary of it
