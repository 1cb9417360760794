"""Shared fixtures: truths of the bundled scenarios, flown once per test session."""
from __future__ import annotations

import functools
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@functools.lru_cache(maxsize=None)
def flown(name: str):
    """Truth of a bundled scenario (cached for the session)."""
    from pipeline.flight.truth import make_truth
    from pipeline.scenario_files import resolve_scenario

    return make_truth(resolve_scenario(name))


@pytest.fixture(scope="session")
def fly_bundled():
    return flown


def run_cli(*args: str, cwd: str | os.PathLike | None = None, timeout: float = 600):
    """Run ``inspipe`` in a subprocess, as a user would; returns CompletedProcess (text)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "pipeline", *args], cwd=cwd, env=env, text=True,
                          capture_output=True, timeout=timeout)


@pytest.fixture
def cli():
    return run_cli


def make_config(imu: dict | None = None, ins: dict | None = None, analysis: dict | None = None,
                rate_hz: float = 50.0, duration_s: float = 60.0, path: str = "test.toml", aiding: dict | None = None):
    """A resolved :class:`pipeline.config.RunConfig` with these sections, through the same path
    as a scenario file (TOML text → scenario → resolve); the flight part is a stationary hold at
    ``rate_hz`` (stages under test get their truth from the test)."""
    import tomli_w

    from pipeline import config, scenario

    data = {"aircraft": "stationary", "initial": {"lat_deg": 45.0, "lon_deg": 7.0, "alt_m": 100.0},
            "simulation": {"rate_hz": rate_hz},
            "segment": [{"type": "hold", "duration_s": duration_s}]}
    for name, table in (("imu", imu), ("ins", ins), ("analysis", analysis), ("aiding", aiding)):
        if table is not None:
            data[name] = table
    return config.resolve(scenario.parse_text(tomli_w.dumps(data), path))
