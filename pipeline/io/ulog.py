"""PX4 ULog (``.ulg``) as a recorded flight, read with ``pyulog``.

Position and velocity from the estimator (``vehicle_global_position`` with the NED velocity of
``vehicle_local_position``), or, when the log has too little of it, from the receiver
(``vehicle_gps_position`` / ``sensor_gps``, 3-D fixes only); attitude from ``vehicle_attitude``
(quaternion, body → NED) with the body rates of ``vehicle_angular_velocity`` (or the
``sensor_combined`` gyro).  All on the autopilot's clock (µs since boot).  The fit is the tlog's
(:func:`pipeline.io.fit.fit_samples`).  When the log carries the simulator's truth
(``vehicle_global_position_groundtruth``, ``vehicle_attitude_groundtruth``) the fitted truth is
compared with it (``report["groundtruth"]``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline import earth
from pipeline.io.fit import FitOptions, FitResult, fit_samples, recorded_imu_arrays, unique_sorted
from pipeline.usererror import UserError

MIN_SAMPLES = 10


def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """3-2-1 Euler angles ``(N,3)`` (roll, pitch, yaw) of Hamilton quaternions ``(N,4)``
    ``[w, x, y, z]`` rotating body to NED (PX4's ``vehicle_attitude.q``)."""
    w, x, y, z = np.asarray(q, float).T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.column_stack([roll, pitch, yaw])


def _topic(ulog, name):
    ds = [d for d in ulog.data_list if d.name == name]
    return min(ds, key=lambda d: d.multi_id).data if ds else None


def _col(d, *names):
    for n in names:
        if n in d:
            return np.asarray(d[n], float)
    return None


def read(path: Path):
    try:
        from pyulog import ULog
    except ImportError:
        raise UserError("reading a PX4 ULog needs the Python package 'pyulog': pip install pyulog", str(path)) from None
    try:
        return ULog(str(path))
    except Exception as exc:  # noqa: BLE001 - pyulog raises many kinds on a damaged file
        raise UserError(f"not a readable PX4 ULog ({type(exc).__name__}: {exc})", str(path)) from None


def fit_ulog(path: str | Path, options: FitOptions = FitOptions()) -> FitResult:
    path = Path(path)
    where = str(path)
    ulog = read(path)
    warnings, quality = [], {"reading": {"dropouts": len(getattr(ulog, "dropouts", []) or [])}}
    if quality["reading"]["dropouts"]:
        warnings.append(f"{quality['reading']['dropouts']} logging dropouts reported by the log")
    gp, lp = _topic(ulog, "vehicle_global_position"), _topic(ulog, "vehicle_local_position")
    gps = _topic(ulog, "vehicle_gps_position") or _topic(ulog, "sensor_gps")
    if gp is not None and lp is not None and len(gp["timestamp"]) >= MIN_SAMPLES:
        tg = gp["timestamp"] * 1e-6
        tl = lp["timestamp"] * 1e-6
        vel = np.column_stack([np.interp(tg, tl, lp[k]) for k in ("vx", "vy", "vz")])
        lat, lon, alt = gp["lat"].astype(float), gp["lon"].astype(float), gp["alt"].astype(float)
        quality["position_source"] = "vehicle_global_position + vehicle_local_position velocity"
    elif gps is not None and len(gps["timestamp"]) >= MIN_SAMPLES:
        ok = gps["fix_type"] >= 3
        if not ok.any():
            raise UserError("vehicle_gps_position never reports a 3-D fix (fix_type >= 3): no valid position", where)
        if (~ok).any():
            warnings.append(f"cut {int((~ok).sum())} GPS samples without a 3-D fix")
        lat = _col(gps, "latitude_deg") if "latitude_deg" in gps else gps["lat"] * 1e-7
        lon = _col(gps, "longitude_deg") if "longitude_deg" in gps else gps["lon"] * 1e-7
        alt = _col(gps, "altitude_msl_m") if "altitude_msl_m" in gps else gps["alt"] * 1e-3
        tg = gps["timestamp"] * 1e-6
        vel = np.column_stack([gps["vel_n_m_s"], gps["vel_e_m_s"], gps["vel_d_m_s"]]).astype(float)
        tg, lat, lon, alt, vel = tg[ok], lat[ok], lon[ok], alt[ok], vel[ok]
        quality["position_source"] = "vehicle_gps_position"
    else:
        raise UserError("no position: neither vehicle_global_position (with vehicle_local_position) nor "
                        f"vehicle_gps_position with at least {MIN_SAMPLES} samples", where)
    att = _topic(ulog, "vehicle_attitude")
    if att is None or len(att["timestamp"]) < MIN_SAMPLES:
        raise UserError("no attitude: vehicle_attitude is missing or has too few samples", where)
    ta = att["timestamp"] * 1e-6
    eul = quat_to_euler(np.column_stack([att[f"q[{i}]"] for i in range(4)]))
    rates = None
    av = _topic(ulog, "vehicle_angular_velocity")
    sc = _topic(ulog, "sensor_combined")
    if av is not None and len(av["timestamp"]) >= MIN_SAMPLES:
        tr = av["timestamp"] * 1e-6
        rates = np.column_stack([np.interp(ta, tr, av[f"xyz[{i}]"]) for i in range(3)])
    elif sc is not None:
        tr = sc["timestamp"] * 1e-6
        rates = np.column_stack([np.interp(ta, tr, sc[f"gyro_rad[{i}]"]) for i in range(3)])
    tg, lat, lon, alt, vel = unique_sorted(tg, lat, lon, alt, vel)
    traj, report, t0 = fit_samples(tg, lat, lon, alt, vel, ta, eul, rates, options, where, quality, warnings,
                                   {"kind": "imported_ulog"})
    imu = None
    if sc is not None:
        imu = recorded_imu_arrays(sc["timestamp"] * 1e-6, np.column_stack([sc[f"gyro_rad[{i}]"] for i in range(3)]),
                                  np.column_stack([sc[f"accelerometer_m_s2[{i}]"] for i in range(3)]), t0,
                                  traj.duration_s, "sensor_combined")
        report["recorded_imu"] = {"source": "sensor_combined", "samples": int(len(imu["t_s"])),
                                  "rate_hz": float(1e6 / np.median(np.diff(sc["timestamp"]))),
                                  "units": "gyro_rad rad/s, accelerometer_m_s2 m/s^2", "axes": "FRD body"}
    gt = compare_groundtruth(ulog, traj, t0)
    if gt:
        report["groundtruth"] = gt
    return FitResult(traj, report, imu)


def compare_groundtruth(ulog, traj, t0: float) -> dict:
    """RMS differences of the fitted truth from the simulator's ground truth topics (``{}`` when
    the log has none)."""
    g = _topic(ulog, "vehicle_global_position_groundtruth")
    if g is None or len(g["timestamp"]) < 4:
        return {}
    tb = g["timestamp"] * 1e-6 - t0
    inside = (tb >= traj.t_s[0]) & (tb <= traj.t_s[-1])
    if inside.sum() < 4:
        return {}
    tb = tb[inside]
    lat_g, lon_g = np.radians(g["lat"][inside]), np.radians(g["lon"][inside])
    R_N, R_E = earth.radii(lat_g)
    d_n = (np.interp(tb, traj.t_s, traj.lat_rad) - lat_g) * R_N
    d_e = (np.interp(tb, traj.t_s, traj.lon_rad) - lon_g) * R_E * np.cos(lat_g)
    d_h = np.interp(tb, traj.t_s, traj.alt_m) - g["alt"][inside]
    # the simulator's altitude datum may differ from the receiver's (seen: 488 m, the home
    # altitude): the offset and the RMS about it are reported apart
    out = {"samples": int(inside.sum()),
           "horizontal_position_rms_m": float(np.sqrt(np.mean(d_n ** 2 + d_e ** 2))),
           "vertical_offset_m": float(np.mean(d_h)),
           "vertical_rms_about_offset_m": float(np.std(d_h))}
    a = _topic(ulog, "vehicle_attitude_groundtruth")
    if a is not None and len(a["timestamp"]) >= 4:
        ta = a["timestamp"] * 1e-6 - t0
        ins = (ta >= traj.t_s[0]) & (ta <= traj.t_s[-1])
        e_g = quat_to_euler(np.column_stack([a[f"q[{i}]"] for i in range(4)]))[ins]
        e_f = np.column_stack([np.interp(ta[ins], traj.t_s, np.unwrap(traj.euler_rad[:, i])) for i in range(3)])
        d = np.angle(np.exp(1j * (e_f - e_g)))
        out["roll_pitch_rms_deg"] = float(np.degrees(np.sqrt(np.mean(d[:, :2] ** 2))))
        out["yaw_rms_deg"] = float(np.degrees(np.sqrt(np.mean(d[:, 2] ** 2))))
    return out
