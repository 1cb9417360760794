"""ArduPilot DataFlash logs (``.bin``) as a recorded flight, read with pymavlink's ``DFReader``.

Position from ``GPS`` (3-D fixes only, ``Status >= 3``; velocity NED from ground speed ``Spd``,
course ``GCrs`` and ``VZ``, down positive), attitude from ``ATT`` (degrees).  Clocks: new
firmware stamps every message with ``TimeUS`` (µs since boot); old firmware with ``TimeMS`` —
but its ``GPS.TimeMS`` is the GPS time of week, and the boot time is ``GPS.T`` — both handled.
``ATT`` carries no rates: the attitude spline uses the ``IMU`` gyro when present, else the angles
alone.  The fit is the tlog's (:func:`pipeline.io.fit.fit_samples`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.io.fit import FitOptions, FitResult, fit_samples, recorded_imu_arrays, unique_sorted
from pipeline.usererror import UserError

TYPES = ("GPS", "ATT", "IMU")


def read(path: Path) -> dict:
    """``{type: {field: array}}`` of the wanted message types (in file order)."""
    from pymavlink import DFReader

    try:
        log = DFReader.DFReader_binary(str(path), zero_time_base=True)
    except Exception as exc:  # noqa: BLE001 - DFReader raises many kinds on a damaged file
        raise UserError(f"not a readable DataFlash log ({type(exc).__name__}: {exc})", str(path)) from None
    rows: dict = {t: [] for t in TYPES}
    while True:
        try:
            m = log.recv_match(type=list(TYPES))
        except Exception as exc:  # noqa: BLE001 - a corrupt record late in the file: keep what was read
            rows.setdefault("_error", []).append(f"{type(exc).__name__}: {exc}")
            break
        if m is None:
            break
        rows[m.get_type()].append(m.to_dict())
    out = {}
    for t, lst in rows.items():
        if t == "_error" or not lst:
            continue
        out[t] = {k: np.asarray([r.get(k, np.nan) for r in lst], float) for k in lst[0] if k != "mavpackettype"}
    if "_error" in rows:
        out["_error"] = rows["_error"]
    return out


def _boot_s(d: dict, kind: str) -> np.ndarray:
    if "TimeUS" in d:
        return d["TimeUS"] * 1e-6
    if kind == "GPS" and "T" in d:  # old firmware: GPS.TimeMS is the GPS time of week
        return d["T"] * 1e-3
    return d["TimeMS"] * 1e-3


def fit_dataflash(path: str | Path, options: FitOptions = FitOptions()) -> FitResult:
    path = Path(path)
    where = str(path)
    msgs = read(path)
    warnings, quality = [], {"reading": {}}
    if "_error" in msgs:
        quality["reading"]["stopped_at"] = msgs["_error"][0]
        warnings.append(f"reading stopped early: {msgs['_error'][0]}")
    if "GPS" not in msgs:
        raise UserError("no GPS messages: no position to build a truth from", where)
    if "ATT" not in msgs:
        raise UserError("no ATT messages: no attitude to build a truth from", where)
    g, a = msgs["GPS"], msgs["ATT"]
    ok = g["Status"] >= 3
    if not ok.any():
        raise UserError("GPS never reports a 3-D fix (Status >= 3): no valid position", where)
    if (~ok).any():
        warnings.append(f"cut {int((~ok).sum())} GPS samples without a 3-D fix")
    tg = _boot_s(g, "GPS")[ok]
    crs = np.radians(g["GCrs"][ok])
    vel = np.column_stack([g["Spd"][ok] * np.cos(crs), g["Spd"][ok] * np.sin(crs), g["VZ"][ok]])
    tg, lat, lon, alt, vel = unique_sorted(tg, g["Lat"][ok], g["Lng"][ok], g["Alt"][ok], vel)
    ta = _boot_s(a, "ATT")
    eul = np.radians(np.column_stack([a["Roll"], a["Pitch"], a["Yaw"]]))
    rates = None
    if "IMU" in msgs:
        ti = _boot_s(msgs["IMU"], "IMU")
        oi = np.argsort(ti, kind="stable")
        rates = np.column_stack([np.interp(ta, ti[oi], msgs["IMU"][k][oi]) for k in ("GyrX", "GyrY", "GyrZ")])
        imu_info = {"source": "IMU", "samples": int(len(ti)), "rate_hz": float(1.0 / np.median(np.diff(ti[oi]))),
                    "units": "GyrX..Z rad/s, AccX..Z m/s^2", "axes": "FRD body"}
    if rates is None:
        ta, eul = unique_sorted(ta, eul)
    else:
        ta, eul, rates = unique_sorted(ta, eul, rates)
    traj, report, t0 = fit_samples(tg, lat, lon, alt, vel, ta, eul, rates, options, where, quality, warnings,
                                   {"kind": "imported_dataflash"})
    imu = None
    if "IMU" in msgs:
        d = msgs["IMU"]
        imu = recorded_imu_arrays(_boot_s(d, "IMU"), np.column_stack([d[k] for k in ("GyrX", "GyrY", "GyrZ")]),
                                  np.column_stack([d[k] for k in ("AccX", "AccY", "AccZ")]), t0, traj.duration_s, "IMU")
        report["recorded_imu"] = {**imu_info, "samples": int(len(imu["t_s"]))}
    return FitResult(traj, report, imu)
