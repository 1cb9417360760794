"""Bundled scenario files: found through the installed package, from any working directory."""
from __future__ import annotations

from importlib import resources
from pathlib import Path

from pipeline import scenario
from pipeline.usererror import UserError


def bundled_dir() -> Path:
    return Path(str(resources.files("aircraft_scenarios")))


def bundled_names() -> list[str]:
    return sorted(p.stem for p in bundled_dir().glob("*.toml"))


def resolve_scenario(arg: str) -> scenario.Scenario:
    """Load ``arg`` as a path; if there is no such file, as the name of a bundled scenario."""
    p = Path(arg)
    if p.exists():
        return scenario.load(p)
    candidate = bundled_dir() / (arg if arg.endswith(".toml") else arg + ".toml")
    if candidate.is_file():
        return scenario.load(candidate)
    import difflib

    names = bundled_names()
    hint = difflib.get_close_matches(Path(arg).stem, names, n=1, cutoff=0.6)
    extra = f" (did you mean '{hint[0]}'?)" if hint else ""
    raise UserError(f"no such scenario file, and no bundled scenario of that name{extra}; bundled: "
                    f"{', '.join(names)}", arg)
