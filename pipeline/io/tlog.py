"""MAVLink 2 telemetry log (``.tlog``) writer: truth and INS as two (or more) vehicles.

Layout (ardupilotmega dialect, MAVLink 2, compid 1 everywhere):

* **sysid 1 = truth.**  ``HEARTBEAT`` (MAV_TYPE_FIXED_WING) and ``SYSTEM_TIME`` at 1 Hz;
  ``STATUSTEXT`` "inspipe truth" at the start and "segment: NAME" at each segment start;
  ``GLOBAL_POSITION_INT``, ``ATTITUDE``, ``LOCAL_POSITION_NED`` and ``SIM_STATE`` at the export
  rate.
* **sysid 2, 3, ... = the INS solutions** of :attr:`ExportBundle.solutions`, in order.  Each has
  HEARTBEAT, SYSTEM_TIME, ``STATUSTEXT`` "inspipe ins NAME", ``GLOBAL_POSITION_INT``,
  ``ATTITUDE``, ``LOCAL_POSITION_NED`` and ``SIM_STATE`` carrying the *truth* (as ArduPilot SITL
  does, so MAVExplorer can plot estimate against truth within one vehicle).  The primary INS
  (sysid 2) also carries ``HIGHRES_IMU`` (the simulated sensor outputs, averaged over each export
  interval), ``ESTIMATOR_STATUS`` (position σ) and ``NAMED_VALUE_FLOAT`` for every error state
  (name ``e_<key>``) and σ (``s_<key>``), cut to MAVLink's 10 characters.  A solution with its
  own σ (the GNSS-aided one, ``inspipe ins aided``) carries ``ESTIMATOR_STATUS`` with it.  A bundle without
  solutions but with IMU / errors / σ still gets a sysid 2 for them.

Field conventions: timestamps of the tlog records are Unix µs (``epoch + t``); ``time_boot_ms``
/ ``time_usec`` fields count from ``t = 0``.  ``GLOBAL_POSITION_INT.alt`` is the height above the
WGS84 ellipsoid (there is no geoid model in the pipeline), ``relative_alt`` the height above the
first truth sample.  ``LOCAL_POSITION_NED`` is the exact tangent-plane position about the first
truth sample and the exact (float) NED velocity.  ``ATTITUDE`` rates are gyro rates
``omega_ib_b`` (truth: the true ones; INS: the simulated gyro output, zero without IMU).

**Speeds beyond int16 cm/s.**  ``GLOBAL_POSITION_INT.vx/vy/vz`` are int16 cm/s and cannot hold
more than 327.67 m/s.  Such components are *clamped* to ±32767 (never wrapped), each clamped span
starts with a ``STATUSTEXT`` warning ("GPI vel clamped ..."), the number of clamped samples is in
:attr:`TlogSummary.clamped_samples`, and the exact velocity is always in
``LOCAL_POSITION_NED.vx/vy/vz`` and ``SIM_STATE.vn/ve/vd`` (float32).  Our importer reads the
float fields, so clamping costs it nothing.

Frames are packed column-wise by :mod:`pipeline.io.mavlink2` (no per-message Python loop).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from pipeline.atomic import write_bytes_atomic
from pipeline.io.bundle import ExportBundle, select_indices, solution_sigma_ned, window_means
from pipeline.io.frames import dcm_to_quat, local_ned
from pipeline.io.mavlink2 import Block, assemble_tlog, make_block

TRUTH_SYSID = 1
FIRST_INS_SYSID = 2
COMPID = 1
BANNER = "inspipe"  # first STATUSTEXT of every system: "inspipe truth" / "inspipe ins NAME"
INT16_MAX = 32767
NAME_LEN = 10  # NAMED_VALUE_FLOAT.name
TEXT_LEN = 50  # STATUSTEXT.text
CLAMP_TEXT = "GPI vel clamped >327.67m/s; see LOCAL_POSITION_NED"
assert len(CLAMP_TEXT) <= TEXT_LEN
_EST_FLAGS = 1 | 2 | 4 | 16 | 32  # attitude, vel horiz/vert, pos horiz/vert absolute


@dataclass(frozen=True)
class TlogSummary:
    """What :func:`write_tlog` wrote: ``counts[(sysid, message name)]``, ``clamped_samples``
    (GLOBAL_POSITION_INT samples with a velocity component clamped), ``rate_hz`` used."""

    path: str
    n_messages: int
    n_bytes: int
    rate_hz: float | None
    clamped_samples: int
    counts: dict = field(default_factory=dict)
    nvf_names: dict = field(default_factory=dict)  # NAMED_VALUE_FLOAT name -> bundle key

    def to_metrics(self) -> dict:
        """JSON-able summary for ``metrics.json``."""
        return {"path": self.path, "messages": self.n_messages, "bytes": self.n_bytes,
                "rate_hz": self.rate_hz, "gpi_velocity_clamped_samples": self.clamped_samples,
                "counts": {f"{s}:{n}": c for (s, n), c in sorted(self.counts.items())}}


def nvf_names(bundle: ExportBundle) -> dict[str, str]:
    """``NAMED_VALUE_FLOAT`` name (<= 10 chars) -> ``"errors:KEY"`` / ``"sigma:KEY"``.

    Raises ``ValueError`` when two keys collide after cutting to 10 characters (the orchestrator
    must then choose shorter names)."""
    out: dict[str, str] = {}
    for prefix, group, ts in (("e_", "errors", bundle.errors), ("s_", "sigma", bundle.sigma)):
        for key in (ts.values if ts is not None else {}):
            name = (prefix + key)[:NAME_LEN]
            if name in out:
                raise ValueError(f"NAMED_VALUE_FLOAT name {name!r} of {group}:{key} collides with "
                                 f"{out[name]}; use keys of at most {NAME_LEN - 2} characters")
            out[name] = f"{group}:{key}"
    return out


def _ms(t_s) -> np.ndarray:
    return np.round(np.asarray(t_s) * 1e3).astype(np.int64)


def _us(t_s) -> np.ndarray:
    return np.round(np.asarray(t_s) * 1e6).astype(np.int64)


def _text_block(sysid: int, t_us, texts, severity) -> Block:
    enc = np.array([s.encode("ascii", "replace")[:TEXT_LEN] for s in texts], dtype=f"S{TEXT_LEN}")
    return make_block(mavlink.MAVLink_statustext_message, sysid, COMPID, t_us,
                      severity=severity, text=enc)


def _housekeeping(sysid: int, t_s, epoch_us: int, banner: str) -> list[Block]:
    """HEARTBEAT + SYSTEM_TIME at 1 Hz and the banner STATUSTEXT at the first sample."""
    t1 = t_s[select_indices(t_s, 1.0)]
    tu = epoch_us + _us(t1)
    hb = make_block(mavlink.MAVLink_heartbeat_message, sysid, COMPID, tu,
                    type=mavlink.MAV_TYPE_FIXED_WING, autopilot=mavlink.MAV_AUTOPILOT_GENERIC,
                    base_mode=mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
                    system_status=mavlink.MAV_STATE_ACTIVE, mavlink_version=3)
    st = make_block(mavlink.MAVLink_system_time_message, sysid, COMPID, tu,
                    time_unix_usec=tu, time_boot_ms=_ms(t1))
    return [hb, st, _text_block(sysid, tu[:1], [banner], mavlink.MAV_SEVERITY_INFO)]


def _state_blocks(sysid: int, t_s, lat, lon, alt, v, euler, rates, origin, epoch_us,
                  alt0: float) -> tuple[list[Block], int]:
    """GLOBAL_POSITION_INT, ATTITUDE, LOCAL_POSITION_NED (+ clamp warnings) for one system."""
    tu = epoch_us + _us(t_s)
    ms = _ms(t_s)
    v_cms = np.round(v * 100.0)
    clamped = np.abs(v_cms) > INT16_MAX
    v_cms = np.clip(v_cms, -INT16_MAX, INT16_MAX).astype(np.int16)
    hdg = (np.round(np.degrees(euler[:, 2]) * 100.0).astype(np.int64) % 36000).astype(np.uint16)
    blocks = [
        make_block(mavlink.MAVLink_global_position_int_message, sysid, COMPID, tu,
                   time_boot_ms=ms, lat=np.round(np.degrees(lat) * 1e7).astype(np.int32),
                   lon=np.round(np.degrees(lon) * 1e7).astype(np.int32),
                   alt=np.round(alt * 1e3).astype(np.int32),
                   relative_alt=np.round((alt - alt0) * 1e3).astype(np.int32),
                   vx=v_cms[:, 0], vy=v_cms[:, 1], vz=v_cms[:, 2], hdg=hdg),
        make_block(mavlink.MAVLink_attitude_message, sysid, COMPID, tu, time_boot_ms=ms,
                   roll=euler[:, 0], pitch=euler[:, 1], yaw=euler[:, 2],
                   rollspeed=rates[:, 0], pitchspeed=rates[:, 1], yawspeed=rates[:, 2]),
    ]
    p = local_ned(lat, lon, alt, origin)
    blocks.append(make_block(mavlink.MAVLink_local_position_ned_message, sysid, COMPID, tu,
                             time_boot_ms=ms, x=p[:, 0], y=p[:, 1], z=p[:, 2],
                             vx=v[:, 0], vy=v[:, 1], vz=v[:, 2]))
    any_c = clamped.any(axis=1)
    starts = np.flatnonzero(any_c & ~np.concatenate([[False], any_c[:-1]]))
    if len(starts):
        blocks.append(_text_block(sysid, tu[starts], [CLAMP_TEXT] * len(starts),
                                  mavlink.MAV_SEVERITY_WARNING))
    return blocks, int(any_c.sum())


def _sim_state_block(sysid: int, bundle: ExportBundle, idx) -> Block:
    tr = bundle.truth
    q = dcm_to_quat(tr.C_b_n[idx])
    e, f, w, v = tr.euler_rad[idx], tr.f_ib_b[idx], tr.omega_ib_b[idx], tr.v_eb_n[idx]
    lat_deg, lon_deg = np.degrees(tr.lat_rad[idx]), np.degrees(tr.lon_rad[idx])
    return make_block(
        mavlink.MAVLink_sim_state_message, sysid, COMPID, bundle.epoch_us + _us(tr.t_s[idx]),
        q1=q[:, 0], q2=q[:, 1], q3=q[:, 2], q4=q[:, 3], roll=e[:, 0], pitch=e[:, 1], yaw=e[:, 2],
        xacc=f[:, 0], yacc=f[:, 1], zacc=f[:, 2], xgyro=w[:, 0], ygyro=w[:, 1], zgyro=w[:, 2],
        lat=lat_deg, lon=lon_deg, alt=tr.alt_m[idx], vn=v[:, 0], ve=v[:, 1], vd=v[:, 2],
        lat_int=np.round(lat_deg * 1e7).astype(np.int32),
        lon_int=np.round(lon_deg * 1e7).astype(np.int32))


def _segment_blocks(bundle: ExportBundle) -> list[Block]:
    tr = bundle.truth
    if not tr.segment_names:
        return []
    starts = np.flatnonzero(np.diff(tr.segment, prepend=np.int16(-1)) != 0)
    texts = [f"segment: {tr.segment_names[int(tr.segment[i])]}" for i in starts]
    return [_text_block(TRUTH_SYSID, bundle.epoch_us + _us(tr.t_s[starts]), texts,
                        mavlink.MAV_SEVERITY_INFO)]


def _estimator_block(sysid: int, t, s, epoch_us: int) -> Block:
    """ESTIMATOR_STATUS with the horizontal and vertical position σ ``s (n, 3)`` N, E, D (m)."""
    return make_block(mavlink.MAVLink_estimator_status_message, sysid, COMPID, epoch_us + _us(t), time_usec=_us(t),
                      flags=_EST_FLAGS, pos_horiz_accuracy=np.hypot(s[:, 0], s[:, 1]), pos_vert_accuracy=s[:, 2])


def _primary_extras(bundle: ExportBundle, rate_hz, names: dict[str, str]) -> list[Block]:
    """HIGHRES_IMU, ESTIMATOR_STATUS and NAMED_VALUE_FLOAT of the primary INS system."""
    sysid, out = FIRST_INS_SYSID, []
    if bundle.imu is not None and len(bundle.imu.t_s):
        idx = select_indices(bundle.imu.t_s, rate_hz)
        w = window_means(bundle.imu.omega_ib_b, idx)
        f = window_means(bundle.imu.f_ib_b, idx)
        t = bundle.imu.t_s[idx]
        out.append(make_block(mavlink.MAVLink_highres_imu_message, sysid, COMPID,
                              bundle.epoch_us + _us(t), time_usec=_us(t),
                              xacc=f[:, 0], yacc=f[:, 1], zacc=f[:, 2],
                              xgyro=w[:, 0], ygyro=w[:, 1], zgyro=w[:, 2], fields_updated=0x3F))
    if bundle.sigma is not None and len(bundle.sigma.t_s):
        idx = select_indices(bundle.sigma.t_s, rate_hz)
        t = bundle.sigma.t_s[idx]
        s = bundle.position_sigma_ned(t)
        if s is not None:
            out.append(_estimator_block(sysid, t, s, bundle.epoch_us))
    for name, ref in names.items():
        group, key = ref.split(":", 1)
        ts = getattr(bundle, group)
        idx = select_indices(ts.t_s, rate_hz)
        t = ts.t_s[idx]
        out.append(make_block(mavlink.MAVLink_named_value_float_message, sysid, COMPID,
                              bundle.epoch_us + _us(t), time_boot_ms=_ms(t),
                              name=np.bytes_(name), value=ts.values[key][idx]))
    return out


def tlog_blocks(bundle: ExportBundle, rate_hz: float | None = 10.0) -> tuple[list[Block], int]:
    """All message blocks of the export and the number of clamped GPI samples."""
    tr = bundle.truth
    origin = (float(tr.lat_rad[0]), float(tr.lon_rad[0]), float(tr.alt_m[0]))
    alt0 = float(tr.alt_m[0])
    idx = select_indices(tr.t_s, rate_hz)
    blocks = _housekeeping(TRUTH_SYSID, tr.t_s, bundle.epoch_us, f"{BANNER} truth")
    blocks += _segment_blocks(bundle)
    sb, clamped = _state_blocks(TRUTH_SYSID, tr.t_s[idx], tr.lat_rad[idx], tr.lon_rad[idx],
                                tr.alt_m[idx], tr.v_eb_n[idx], tr.euler_rad[idx],
                                tr.omega_ib_b[idx], origin, bundle.epoch_us, alt0)
    blocks += sb + [_sim_state_block(TRUTH_SYSID, bundle, idx)]
    names = nvf_names(bundle)
    systems = list(bundle.solutions.items())
    if not systems and (bundle.imu is not None or names or bundle.sigma is not None):
        systems = [("(none)", None)]
    for k, (name, sol) in enumerate(systems):
        sysid = FIRST_INS_SYSID + k
        if sysid > 250:
            raise ValueError("too many INS solutions for distinct MAVLink system ids")
        blocks += _housekeeping(sysid, tr.t_s, bundle.epoch_us, f"{BANNER} ins {name}")
        if sol is not None:
            j = select_indices(sol.t_s, rate_hz)
            t = np.asarray(sol.t_s)[j]
            if k == 0 and bundle.imu is not None:
                rates = np.column_stack([np.interp(t, bundle.imu.t_s, bundle.imu.omega_ib_b[:, i])
                                         for i in range(3)])
            else:
                rates = np.zeros((len(j), 3))
            sb, c = _state_blocks(sysid, t, np.asarray(sol.lat_rad)[j], np.asarray(sol.lon_rad)[j],
                                  np.asarray(sol.alt_m)[j], np.asarray(sol.v_eb_n)[j],
                                  np.asarray(sol.euler_rad)[j], rates, origin, bundle.epoch_us,
                                  alt0)
            blocks += sb
            clamped += c
            if k > 0 and getattr(sol, "sigma_pos_ned_m", None) is not None:
                blocks.append(_estimator_block(sysid, t, solution_sigma_ned(bundle, sol, t), bundle.epoch_us))
        blocks.append(_sim_state_block(sysid, bundle, idx))
        if k == 0:
            blocks += _primary_extras(bundle, rate_hz, names)
    return blocks, clamped


def write_tlog(bundle: ExportBundle, path: str | os.PathLike, rate_hz: float | None = 10.0) -> TlogSummary:
    """Write the bundle as a MAVLink 2 ``.tlog`` at ``path`` (atomically).

    ``rate_hz``: export rate of the state messages (``None`` = every stored sample); HEARTBEAT and
    SYSTEM_TIME are always 1 Hz.  Returns a :class:`TlogSummary`.
    """
    blocks, clamped = tlog_blocks(bundle, rate_hz)
    data = assemble_tlog(blocks)
    write_bytes_atomic(path, data)
    counts: dict = {}
    for b in blocks:
        key = (b.sysid, b.msg_cls.msgname)
        counts[key] = counts.get(key, 0) + len(b.t_us)
    return TlogSummary(str(Path(path)), sum(counts.values()), len(data), rate_hz, clamped, counts,
                       nvf_names(bundle))
