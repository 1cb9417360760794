"""Gate-to-gate segments: align, taxi, takeoff, approach, landing, on JSBSim's ground reactions.

Each runner has the interface of :class:`pipeline.flight.maneuvers.SegmentRunner` (``start``,
``step`` → done, the airborne controller's targets ``lat``/``vert``/``speed``) plus:

* ``direct``: ``None`` when the airborne controller flies, else ``(aileron, elevator, rudder,
  throttle)`` set directly (on the ground: steering, taxi speed, rotation);
* ``steer`` (nose wheel, + = right), ``brake`` (0..1, both main-gear brakes) and ``flaps`` (``fcs/flap-cmd-norm``), every step;
* ``near_ground = True``: the flight's terrain and stall checks do not apply.

Ground control laws (gains per aircraft in ``aircraft.toml``, ``[<aircraft>]`` keys ``k_steer``,
``k_steer_r``, ``kp_taxi``, ``ki_taxi``, ``k_brake``, ``k_theta``, ``kq_rot``):
steering (nose wheel and rudder together) ``δ = k_steer ψ_err − k_steer_r r``; ground speed by
throttle (PI) and brakes (``k_brake`` per m/s above target); rotation by elevator on the pitch
error ``k_theta (θ_rot − θ) − kq_rot q``.  Flight phases use the airborne controller: the
takeoff's initial climb on a flight path, the approach on the glide path, the flare on the sink
rate ``ḣ = −(sink_rate + (ḣ_0 − sink_rate) h / h_0)``, linear in the height above the gear from the
glide's sink rate ``ḣ_0`` at the flare height ``h_0`` to ``sink_rate`` :data:`FLARE_MARGIN_M`
above touchdown.
"""
from __future__ import annotations

import math

from pipeline.earth import KT_MPS
from pipeline.flight.maneuvers import D2R, FlightState, _wrap
from pipeline.scenario import Segment
from pipeline.usererror import UserError


FLARE_MARGIN_M = 2.5
#: a touchdown faster than this (m/s of sink) ends the flight with an error: a structural
#: hard-landing limit of transport and light aircraft is about 3 m/s (10 ft/s)
HARD_LANDING_MPS = 3.0


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class GroundRunner:
    """One gate-to-gate segment (see the module docstring)."""

    near_ground = True

    def __init__(self, seg: Segment, where: str, gains: dict):
        self.seg, self.where, self.gains = seg, where, gains
        self.lat, self.vert, self.speed = ("heading", 0.0), ("alt", 0.0), None
        self.direct = None
        self.steer = 0.0
        self.brake = 0.0
        self.flaps = 0.0
        self.phase = ""
        self.i_v = 0.0

    # ------------------------------------------------------------------ helpers
    def _steer(self, s: FlightState, psi_cmd: float) -> float:
        """The rudder command steering to ``psi_cmd``; the nose wheel (``steer``, + = right) is set
        with it (JSBSim's rudder-cmd-norm > 0 yaws left, steer-cmd-norm > 0 right)."""
        g = self.gains
        u = _clip(g["k_steer"] * _wrap(psi_cmd - s.psi) - g["k_steer_r"] * s.r, -1.0, 1.0)  # + = yaw right
        self.steer = u
        return -g["rudder_sign"] * -u

    def _taxi_speed(self, s: FlightState, v_cmd: float, dt: float) -> tuple[float, float]:
        """``(throttle, brake)`` holding ground speed ``v_cmd``."""
        g = self.gains
        e = v_cmd - s.vg
        thr = g["kp_taxi"] * e + g["ki_taxi"] * self.i_v
        if 0.0 < thr < 1.0 or (thr <= 0.0 and e > 0.0) or (thr >= 1.0 and e < 0.0):
            self.i_v += e * dt
        brake = _clip(-g["k_brake"] * e, 0.0, 1.0) if e < -0.3 else 0.0
        return _clip(thr, 0.0, 1.0), brake

    # ------------------------------------------------------------------ start
    def start(self, s: FlightState, speed_target_mps: float | None) -> None:
        g, kind = self.seg.params, self.seg.type
        self.t0, self.x0 = s.t, s.dist
        self.psi_cmd = _wrap(g["heading_deg"] * D2R) if not math.isnan(g.get("heading_deg", math.nan)) else s.psi
        self.speed = speed_target_mps
        if kind in ("align", "taxi", "takeoff") and not s.wow:
            raise UserError(f"a {kind} segment needs the aircraft on the ground, but it is airborne "
                            f"({s.agl:.0f} m above the terrain)", self.where)
        if kind in ("approach", "landing") and s.wow:
            raise UserError(f"an {kind} segment needs the aircraft in the air, but it is on the ground", self.where)
        if kind == "align":
            self.phase = "rest"
        elif kind == "taxi":
            self.phase = "roll"
        elif kind == "takeoff":
            self.phase = "roll"
            self.flaps = g["flaps"]
        elif kind == "approach":
            self.phase = "glide"
            self.flaps = g["flaps"]
            self.lat, self.vert, self.speed = ("heading", self.psi_cmd), ("gamma", -g["glide_deg"] * D2R), g["speed_kt"] * KT_MPS
        elif kind == "landing":
            self.phase = "flare"
            self.flaps = None  # as the approach set them
            self.lat, self.speed = ("heading", self.psi_cmd), None

    # ------------------------------------------------------------------ step
    def step(self, s: FlightState) -> bool:
        g, kind, gn = self.seg.params, self.seg.type, self.gains
        dt = self._dt
        elapsed = s.t - self.t0
        done = False
        if kind == "align":
            self.direct, self.brake = (0.0, 0.0, 0.0, 0.0), 1.0
            done = elapsed >= g["duration_s"] - 1e-9
        elif kind == "taxi":
            left = g["distance_m"] - (s.dist - self.x0)
            a_stop = 0.5  # m/s^2: a gentle stop
            v_cmd = min(g["speed_kt"] * KT_MPS, math.sqrt(2.0 * a_stop * max(left, 0.0)))
            thr, brake = self._taxi_speed(s, v_cmd, dt)
            if left <= 0.0:
                thr, brake = 0.0, 1.0
            self.direct, self.brake = (0.0, 0.0, self._steer(s, self.psi_cmd), thr), brake
            done = left <= 0.5 and s.vg < 0.05
        elif kind == "takeoff":
            done = self._takeoff(s, g, gn)
        elif kind == "approach":
            done = s.agl <= g["flare_agl_m"]
        elif kind == "landing":
            done = self._landing(s, g, gn, dt)
        if not done and elapsed > g["max_duration_s"]:
            raise UserError(f"end condition of this {kind} segment not reached within max_duration_s = "
                            f"{g['max_duration_s']:g} s (t = {s.t:.1f} s, phase {self.phase}, height above the "
                            f"terrain {s.agl:.0f} m, speed {s.vc / KT_MPS:.0f} kt)", self.where)
        return done

    def _takeoff(self, s: FlightState, g: dict, gn: dict) -> bool:
        e_sign = gn["elevator_sign"]
        if self.phase == "roll":
            self.brake = 0.0
            self.direct = (0.0, 0.0, self._steer(s, self.psi_cmd), 1.0)
            if s.vc >= g["rotate_speed_kt"] * KT_MPS:
                self.phase = "rotate"
        if self.phase == "rotate":
            nose_up = gn["k_theta"] * (g["pitch_deg"] * D2R - s.theta) - gn["kq_rot"] * s.q
            wings_level = _clip(gn["aileron_sign"] * (-1.0 * s.phi - 0.3 * s.p), -1.0, 1.0)
            self.direct = (wings_level, _clip(e_sign * nose_up, -1.0, 1.0), self._steer(s, self.psi_cmd), 1.0)
            if not s.wow:  # lift-off: the airborne controller flies the initial climb
                self.phase = "climb"
                self.direct = None
                self.lat, self.vert = ("heading", self.psi_cmd), ("gamma", g["climb_fpa_deg"] * D2R)
                self.speed = g["climb_speed_kt"] * KT_MPS
        if self.phase == "climb" and s.agl >= g["end_agl_m"]:
            self.flaps = 0.0
            return True
        return False

    def _landing(self, s: FlightState, g: dict, gn: dict, dt: float) -> bool:
        if self.phase == "flare":
            if not hasattr(self, "h_flare"):  # the flare starts from the glide's sink rate and height
                self.h_flare = max(s.agl - self.agl_gear, 2.0 * FLARE_MARGIN_M)
                self.sink0 = max(-s.vg * math.tan(s.gamma), g["sink_rate_mps"])
            # the touchdown sink rate is commanded from FLARE_MARGIN_M above the gear: the
            # flight-path loop's lag (tau_gamma) still has that height to catch up
            frac = _clip((s.agl - self.agl_gear - FLARE_MARGIN_M) / (self.h_flare - FLARE_MARGIN_M), 0.0, 1.0)
            hdot = -(g["sink_rate_mps"] + (self.sink0 - g["sink_rate_mps"]) * frac)
            vg = s.vg if s.vg > 10.0 else 10.0
            self.vert = ("gamma", math.atan(hdot / vg))
            self.direct_throttle = 0.0
            if s.wow:
                sink = -s.vg * math.tan(s.gamma)
                if sink > HARD_LANDING_MPS:
                    raise UserError(f"hard landing: touchdown at {sink:.1f} m/s sink rate (t = {s.t:.1f} s, "
                                    f"{s.vc / KT_MPS:.0f} kt, pitch {s.theta / D2R:.1f} deg), above {HARD_LANDING_MPS:g} m/s; "
                                    "expected a flyable approach (speed, flaps, glide_deg, flare_agl_m)", self.where)
                self.phase = "rollout"
                self.t_td = s.t
        if self.phase == "rollout":
            brake = _clip((s.t - self.t_td - 2.0) * 0.5, 0.0, 1.0)  # brakes in over 2 s once the nose is down
            self.direct = (0.0, 0.0, self._steer(s, self.psi_cmd), 0.0)
            self.brake = brake
            return s.vg < 0.05 and s.t - self.t_td > 3.0
        return False

    agl_gear = 0.0  # height above the terrain at rest on the gear (set by the flight loop)
    direct_throttle = None  # throttle held by the airborne controller's phases (None: its own)
    _dt = 0.0
