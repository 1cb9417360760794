"""``inspipe import LOG -o traj.npz [--rate HZ] [--csv]``: a recorded flight as a truth record.

LOG is one of our own exports (``.tlog``, ``.mcap``), a trajectory ``.csv`` / ``.npz``, or a
third-party MAVLink ``.tlog`` (ArduPilot / PX4: GLOBAL_POSITION_INT and ATTITUDE at >= 1 Hz), whose
motion is fitted (see ``pipeline/io/README.md`` for the accuracy this costs)."""
from __future__ import annotations

import json
from pathlib import Path

from pipeline.usererror import UserError


def register(sub) -> None:
    p = sub.add_parser("import", help="read a recorded flight (tlog/MCAP/CSV) into a truth .npz")
    p.add_argument("log", help="flight log: .tlog, .mcap, .csv or .npz")
    p.add_argument("-o", "--output", required=True, help="output trajectory (.npz, or .csv)")
    p.add_argument("--rate", type=float, default=50.0,
                   help="output rate of a fitted third-party log, Hz (default 50)")
    p.add_argument("--max-gap", type=float, default=10.0,
                   help="longest gap a third-party log may have, bridged by the fit, s (default 10)")
    p.add_argument("--segment", type=int, default=0,
                   help="of a log with vehicle reboots, the segment to import (1-based; default: the longest)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pipeline.io.fit import FitOptions
    from pipeline.io.importers import import_log

    if args.rate <= 0:
        raise UserError(f"--rate must be > 0 Hz, got {args.rate:g}", "import")
    out = Path(args.output)
    if out.suffix.lower() not in (".npz", ".csv"):
        raise UserError("output must end in .npz or .csv", str(out))
    if args.max_gap <= 0 or args.segment < 0:
        raise UserError("--max-gap must be > 0 s and --segment >= 0", "import")
    res = import_log(args.log, FitOptions(rate_hz=args.rate, max_gap_s=args.max_gap, segment=args.segment))
    import sys

    for w in (res.report or {}).get("warnings", []):
        sys.stderr.write(f"inspipe import: warning: {w}\n")
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".csv":
        res.trajectory.to_csv(out)
    else:
        res.trajectory.save(out)
    print(f"{out}: {len(res.trajectory)} samples, {res.trajectory.duration_s:.1f} s ({res.kind})")
    if res.report:
        print(json.dumps(res.report, indent=1, sort_keys=True))
    return 0
