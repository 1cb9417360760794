"""``inspipe validate SCENARIO``: check a scenario file without flying it."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("validate", help="check a scenario file without flying it")
    p.add_argument("scenario", nargs="+", help="scenario .toml file(s)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pipeline import config
    from pipeline.scenario_files import resolve_scenario

    for arg in args.scenario:
        scn = resolve_scenario(arg)
        config.resolve(scn)
        what = (f"recorded flight {scn.truth['log']}" if scn.is_recorded
                else f"{scn.aircraft}, {len(scn.segments)} segments")
        print(f"{scn.path}: ok ({what})")
    return 0

