"""The whole main job against JSBSim alone, stage by stage, measured in the same process run.

For each flight length (default 10, 30 and 60 min of the f16 maneuvering sequence) it runs
``pipeline.runner.run_scenario`` and prints every stage's wall time as a ratio to JSBSim alone on
the same flight, the Monte Carlo run-steps/s and covariance steps/s when those stages report
them, and the peak memory of a child process per flight length.

Stages run one after the other (README, "How one `inspipe run` uses the machine"), so each
``stage_*_s`` is what that stage cost in wall time; ``total_s`` is the wall time of the job and
``cpu_s`` its CPU time (all threads and child processes) against JSBSim alone's CPU time.  Output format is stable
(``key value`` lines) so results can be compared across commits; record them in RESULTS.md.

    python benchmarks/bench_pipeline.py [--minutes 10 30 60] [--runs 100]
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("JSBSIM_DEBUG", "0")


def _cpu_s() -> float:
    """CPU time (user + system) of this process, its threads and its finished child processes."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _one(minutes: float, runs: int, queue) -> None:
    from benchmarks.bench_truth import jsbsim_alone
    from benchmarks.flights import f16_flight
    from pipeline import scenario
    from pipeline.runner import run_scenario

    scn = f16_flight(minutes)
    scn = scenario.apply_overrides(scn, {"ins.runs": runs})
    with tempfile.TemporaryDirectory() as tmp:
        c0 = _cpu_s()
        t0 = time.perf_counter()
        run_scenario(scn, Path(tmp) / "run", quiet=True)
        total = time.perf_counter() - t0
        cpu = _cpu_s() - c0
        metrics = json.loads((Path(tmp) / "run" / "metrics.json").read_text())
        manifest = json.loads((Path(tmp) / "run" / "run.json").read_text())
    steps = int(round(metrics["flight"]["duration_s"] * scn.rate_hz))
    c0 = time.process_time()
    alone = jsbsim_alone(scn, steps)
    alone_cpu = time.process_time() - c0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    child_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    queue.put({"minutes": metrics["flight"]["duration_s"] / 60, "steps": steps, "jsbsim_alone_s": alone,
               "total_s": total, "cpu_s": cpu, "jsbsim_alone_cpu_s": alone_cpu, "timings_s": manifest.get("timings_s", {}), "peak_mb": peak_mb,
               "child_mb": child_mb,
               "rates": manifest.get("performance", {})})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, nargs="+", default=[10.0, 30.0, 60.0])
    ap.add_argument("--runs", type=int, default=100, help="Monte Carlo runs")
    args = ap.parse_args(argv)
    ctx = mp.get_context("spawn")  # a fresh process per length: honest peak memory
    for minutes in args.minutes:
        q = ctx.Queue()
        p = ctx.Process(target=_one, args=(minutes, args.runs, q))
        p.start()
        r = q.get()
        p.join()
        a = r["jsbsim_alone_s"]
        print(f"== f16 {r['minutes']:.1f} min, {r['steps']} JSBSim steps, {args.runs} MC runs")
        print(f"jsbsim_alone_s {a:.3f}")
        for stage, t in r["timings_s"].items():
            print(f"stage_{stage}_s {t:.3f}  ratio {t / a:.2f}x")
        print(f"total_s {r['total_s']:.3f}  ratio {r['total_s'] / a:.2f}x  (target <= 5x)")
        ac = r["jsbsim_alone_cpu_s"]
        print(f"cpu_s {r['cpu_s']:.3f}  ratio {r['cpu_s'] / ac:.2f}x  (CPU of the whole job, all processes and "
              f"threads, over JSBSim alone's CPU {ac:.3f} s; target <= 5x)")
        for k, v in r["rates"].items():
            print(f"{k} {v:.4g}")
        print(f"peak_rss_mb {max(r['peak_mb'], r['child_mb']):.0f}  (target <= 2048)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
