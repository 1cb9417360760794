"""Report build time for a 30-min flight, next to the stage times of the same run.

``pipeline.runner.run_scenario`` on ``benchmarks.flights.f16_flight(30)`` (every stage the runner
has; their times from ``run.json["timings_s"]``), then ``reports.build.build_run_report`` on that
run directory (best of ``--repeat``, after one warm-up build that pays the imports and font cache),
with the report's own split (figures, HTML, PDF) and its CPU time.

    python benchmarks/bench_report.py [--minutes 30] [--repeat 2] [--keep DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("JSBSIM_DEBUG", "0")

from benchmarks.flights import f16_flight  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--keep", default=None, help="keep the run directory here")
    args = ap.parse_args(argv)
    from pipeline.runner import run_scenario
    from reports.build import build_run_report

    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_report_"))
    run_dir = root / "f16_30min"
    run_scenario(f16_flight(args.minutes), run_dir, quiet=True, argv=["benchmarks/bench_report.py"])
    man = json.loads((run_dir / "run.json").read_text())
    stages = {k: v for k, v in man["timings_s"].items() if k != "report"}
    build_run_report(run_dir, pdf=False)  # warm-up
    best, split, cpu = float("inf"), {}, float("inf")
    for _ in range(args.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        _, _, rep = build_run_report(run_dir, return_report=True)
        dt = time.perf_counter() - t0
        cpu = min(cpu, time.process_time() - c0)
        if dt < best:
            best, split = dt, rep.timings_s
    m = json.loads((run_dir / "metrics.json").read_text())
    f = m.get("flight", {})
    print(f"flight: f16, {f.get('duration_s', 0) / 60:.1f} min, {f.get('samples')} samples, "
          f"{len(f.get('segments', []))} segments; stages {', '.join(f'{k}={v}' for k, v in man['stages'].items())}")
    for k, v in stages.items():
        print(f"{'stage ' + k + ' (s)':<40}{v:8.2f}")
    total = sum(stages.values())
    print(f"{'stages total (s)':<40}{total:8.2f}")
    print(f"{'report (s)':<40}{best:8.2f}   ({best / stages['truth']:.2f}x truth stage, {best / total:.2f}x all stages; "
          f"{len(rep.figures)} figures)  " + " ".join(f"{k}={v:.2f}" for k, v in split.items()))
    print(f"{'report CPU (s)':<40}{cpu:8.2f}")
    if not args.keep:
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
