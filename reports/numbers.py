"""Numbers as a report shows them: the formatted text and where it came from.

:class:`Num` pairs a value with its source (``metrics.json: covariance.sigma_h_m.final`` or
``truth.npz: …``); templates print ``num.text`` with ``num.source`` as a tooltip, and the build
keeps every Num it rendered (``Report.numbers``) so that tests can trace each figure.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from reports.fmt import flatten, fmt, get, is_number, key_join

_SUFFIX_UNITS = (
    ("_nmi_h", "nmi/h"), ("_deg_h", "deg/h"), ("_mps2", "m/s²"), ("_mps", "m/s"), ("_mrad", "mrad"),
    ("_urad", "µrad"), ("_rad", "rad"), ("_deg", "deg"), ("_hz", "Hz"), ("_kt", "kt"), ("_ft", "ft"),
    ("_g", "g"), ("_m", "m"), ("_s", "s"), ("_ppm", "ppm"),
)


@dataclass(frozen=True)
class Num:
    value: Any
    source: str

    @property
    def text(self) -> str:
        return fmt(self.value)

    @property
    def is_bool(self) -> bool:
        return isinstance(self.value, bool)

    def __str__(self) -> str:
        return self.text


class Ledger:
    """Makes :class:`Num` records and remembers them in order."""

    def __init__(self):
        self.items: list[Num] = []

    def metric(self, metrics: dict, key: str) -> Num | None:
        """The value at dotted ``key`` of metrics.json, or None if absent."""
        v = get(metrics, key)
        if v is None:
            return None
        return self.add(v, f"metrics.json: {key}")

    def add(self, value: Any, source: str) -> Num:
        n = Num(value, source)
        self.items.append(n)
        return n


def unit_of(key: str) -> str:
    """Unit implied by the last name part carrying a unit suffix (``sigma_h_m.final`` → m)."""
    for part in reversed(re.split(r"[.\[\]]+", key)):
        for suf, unit in _SUFFIX_UNITS:
            if part.endswith(suf):
                return unit
    return ""


def kv_rows(ledger: Ledger, tree: Any, prefix: str) -> list[dict]:
    """Rows ``{key, value: Num|str, unit}`` of every leaf of a metrics sub-tree (numbers via the
    ledger; strings as they are)."""
    rows = []
    for k, v in flatten(tree):
        full = (f"{prefix}{k}" if k.startswith("[") else f"{prefix}.{k}") if k else prefix
        if is_number(v) or isinstance(v, bool):
            val = ledger.add(v, f"metrics.json: {full}")
        else:
            val = fmt(v)
        rows.append({"key": k or prefix, "value": val, "unit": unit_of(full)})
    return rows


STAT_KEYS = ("final", "peak", "t_peak_s")


def _scalar(v) -> bool:
    return is_number(v) or isinstance(v, (bool, str)) or v is None


def structured(ledger: Ledger, tree: dict, prefix: str) -> dict:
    """A metrics sub-tree as tables a reviewer can read:

    * ``stats``: every dict with a ``final`` entry → one row ``{key, final, peak, t_peak_s,
      unit}``;
    * ``matrices``: dicts of per-item dicts sharing their keys (``sigma_ratio: {dv_N: {min,
      max}}``) and dicts of ≥ 4 numbers (``sigma_final: {state: σ}``) → tables with one row per
      item; sibling tables with the same items are merged column-wise;
    * ``kv``: every other leaf (a list of numbers is one row).

    A ``units`` dict names the units of its siblings' items.
    """
    stats, kv, matrices = [], [], []

    def walk(node: dict, path: str, units: dict, preset: list | None = None):
        units = {**units, **{k: v for k, v in (node.get("units") or {}).items() if isinstance(v, str)}}
        level = list(preset or [])
        for k, v in node.items():
            full = key_join(path, k)
            key = full[len(prefix):].lstrip(".")
            if k == "units" and isinstance(v, dict):
                continue
            if isinstance(v, dict) and "final" in v and all(_scalar(x) for x in v.values()):
                row = {"key": key, "unit": units.get(k) or unit_of(full)}
                for s in STAT_KEYS:
                    row[s] = ledger.add(v[s], f"metrics.json: {full}.{s}") if is_number(v.get(s)) else None
                stats.append(row)
            elif _matrix(ledger, v, key, full, units, level):
                pass
            elif isinstance(v, dict):
                walk(v, full, units)
            elif isinstance(v, list) and v and all(is_number(x) for x in v):
                kv.append({"key": key, "value": [_num(ledger, x, key_join(full, i)) for i, x in enumerate(v)],
                           "unit": unit_of(full)})
            elif isinstance(v, list):
                for i, x in enumerate(v):
                    if isinstance(x, dict):
                        walk(x, key_join(full, i), units)
                    else:
                        kv.append({"key": key_join(key, i), "value": _num(ledger, x, key_join(full, i))
                                   if is_number(x) or isinstance(x, bool) else fmt(x), "unit": ""})
            elif is_number(v) or isinstance(v, bool):
                kv.append({"key": key, "value": ledger.add(v, f"metrics.json: {full}"),
                           "unit": units.get(k) or unit_of(full)})
            else:
                kv.append({"key": key, "value": fmt(v), "unit": ""})
        merged: list[dict] = []
        for m in level:  # merge sibling tables over the same items
            tgt = next((x for x in merged if x["items"] == m["items"]), None)
            if tgt is None:
                merged.append({**m, "cells": dict(m["cells"])})
            else:
                tgt["title"] += f", {m['title']}"
                tgt["cols"] = tgt["cols"] + m["cols"]
                tgt["cells"] = {it: tgt["cells"][it] + m["cells"][it] for it in tgt["items"]}
                if "units" in m and "units" not in tgt:
                    tgt["units"] = m["units"]
        for m in merged:
            if len(m["cols"]) > 5 and len(m["items"]) <= 4 and not m.get("units"):  # wide: transpose
                m = {"title": m["title"], "items": m["cols"], "cols": m["items"],
                     "cells": {c: [m["cells"][it][j] for it in m["items"]] for j, c in enumerate(m["cols"])}}
            has_units = any((m.get("units") or {}).values())
            matrices.append({"title": m["title"], "cols": m["cols"] + (["unit"] if has_units else []),
                             "rows": [{"key": it, "cells": m["cells"][it],
                                       "unit": (m.get("units") or {}).get(it, "")} for it in m["items"]],
                             "has_units": has_units})

    top: list = []
    if _matrix(ledger, tree, prefix, prefix, {}, top, top=True):  # the whole tree is one table
        walk({}, prefix, {}, preset=top)
    else:
        walk(tree, prefix, {})
    return {"stats": stats, "matrices": matrices, "kv": kv}


def _matrix(ledger: Ledger, v, key: str, full: str, units: dict, level: list, top: bool = False) -> bool:
    """If ``v`` is table-shaped, append its table to ``level`` and return True: a dict of ≥ 2
    per-item dicts of scalars with the same keys (one row per item), or a dict of ≥ 4 numbers
    (one column)."""
    if not isinstance(v, dict):
        return False
    short = key.rsplit(".", 1)[-1] if key else key
    if (len(v) >= 2 and all(isinstance(x, dict) and x for x in v.values())
            and all(all(_scalar(y) for y in x.values()) for x in v.values())
            and len({tuple(x) for x in v.values()}) == 1):
        cols = list(next(iter(v.values())))
        level.append({"title": key, "items": list(v),
                      "cols": [c if top else f"{short} {c}" for c in cols],
                      "cells": {it: [_num(ledger, v[it][c], key_join(key_join(full, it), c)) for c in cols]
                                for it in v}})
        return True
    if len(v) >= 4 and all(is_number(x) for x in v.values()):
        u = unit_of(full)
        level.append({"title": key, "items": list(v), "cols": [f"{short} ({u})" if u else short],
                      "cells": {it: [_num(ledger, v[it], key_join(full, it))] for it in v},
                      "units": {it: units.get(it, "") for it in v}})
        return True
    return False


def _num(ledger: Ledger, v, full: str):
    if is_number(v) or isinstance(v, bool):
        return ledger.add(v, f"metrics.json: {full}")
    return fmt(v)
