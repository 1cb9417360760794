"""Maneuver segments: each turns the aircraft state into controller targets and ends on a condition.

A segment sets three channels of targets for :class:`pipeline.flight.controller.Controller`:

* lateral:  ``("bank", phi_rad)``, ``("heading", psi_rad)`` or ``("roll", (angle_rad, p_rps))``
  (an aileron roll through ``angle_rad`` at up to ``p_rps``);
* vertical: ``("alt", h_m)``, ``("gamma", gamma_rad)`` or ``("nz", n_g)``;
* speed:    target calibrated airspeed in m/s (``None`` = hold throttle).

End conditions are those of the scenario file: duration, altitude reached, heading change
reached, pitch reached, roll angle accumulated, speed reached.  A turn (and each half of an
S-turn) rolls out ahead of its heading change, by the heading the aircraft still turns while
rolling out at the controller's roll-rate and roll-acceleration limits (a pilot's lead), and
ends wings level: the next segment starts from level flight, not from the turn's bank.  A
push-over, its pitch reached, holds that flight path until the load factor is back above half
of ``cos γ``, so a negative or zero-g push ends inside the maneuver that commanded it.  A segment that does not reach its
end condition within ``max_duration_s`` raises :class:`~pipeline.UserError`.
"""
from __future__ import annotations

import math

from pipeline.earth import G0_MPS2, KT_MPS
from pipeline.scenario import Segment
from pipeline.usererror import UserError

D2R = math.pi / 180.0


class FlightState:
    """The controller's view of the aircraft at one step (SI), updated in place every step."""

    __slots__ = ("t", "h", "phi", "theta", "psi", "p", "q", "r", "nz", "ny", "vc", "gamma", "vg", "agl", "wow",
                 "dist")

    def __init__(self):
        for s in self.__slots__:
            setattr(self, s, 0.0)


def level_off_alt_m(s: "FlightState", capture_g: float) -> float:
    """The altitude reached when levelling off now from the present climb rate at a constant
    vertical acceleration ``capture_g · g0`` (the altitude a segment that holds altitude holds)."""
    hdot = (s.vg if s.vg > 1.0 else 1.0) * math.tan(s.gamma)
    return s.h + hdot * abs(hdot) / (2.0 * capture_g * G0_MPS2)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class SegmentRunner:
    """Runs one segment: ``start(state)`` once, then ``step(state)`` each step until it returns
    True (end condition reached)."""

    def __init__(self, seg: Segment, where: str, p_max: float = 1.0, roll_accel_max: float = 1.0,
                 capture_g: float = 0.1):
        self.seg = seg
        self.where = where
        self.p_max, self.roll_accel_max = p_max, roll_accel_max  # the controller's bank-change limits
        self.capture_g = capture_g  # and its altitude-capture acceleration
        self.lat = ("heading", 0.0)
        self.vert = ("alt", 0.0)
        self.speed = None

    # ----------------------------------------------------------------- start
    def start(self, s: FlightState, speed_target_mps: float | None) -> None:
        g, kind = self.seg.params, self.seg.type
        self.t0 = s.t
        self.psi_prev = s.psi
        self.turned = 0.0
        self.rolled = 0.0
        self.rolling_out = False
        self.h0 = s.h
        self.speed = speed_target_mps
        self.lat = ("heading", s.psi)
        self.vert = ("alt", level_off_alt_m(s, self.capture_g))
        if kind == "level":
            if not math.isnan(g["heading_deg"]):
                self.lat = ("heading", _wrap(g["heading_deg"] * D2R))
        elif kind in ("climb", "descent"):
            sign = 1.0 if kind == "climb" else -1.0
            if sign * (g["target_alt_m"] - s.h) <= 0.0:
                raise UserError(f"target_alt_m {g['target_alt_m']:g} m is not {'above' if sign > 0 else 'below'} "
                                f"the altitude at the segment start ({s.h:.0f} m)", self.where)
            self.vert = ("gamma", sign * g["fpa_deg"] * D2R)
        elif kind == "turn":
            self.lat = ("bank", g["bank_deg"] * D2R)
            if g["fpa_deg"] != 0.0:
                self.vert = ("gamma", g["fpa_deg"] * D2R)
        elif kind == "s_turn":
            self.reversal = 0
            self.lat = ("bank", g["bank_deg"] * D2R)
        elif kind == "pullup" or kind == "pushover":
            self.lat = ("bank", 0.0)
            self.vert = ("nz", g["load_factor"])
        elif kind == "roll":
            rate = g["roll_rate_deg_s"] * D2R
            self.lat = ("roll", (math.copysign(2.0 * math.pi * g["rolls"], rate), rate))
            self.vert = ("nz", None)  # n = cos(phi): keeps the lift vertical component small
        elif kind == "speed":
            self.speed = g["target_speed_kt"] * KT_MPS

    # ----------------------------------------------------------------- step
    def step(self, s: FlightState) -> bool:
        g, kind = self.seg.params, self.seg.type
        dpsi = _wrap(s.psi - self.psi_prev)
        self.psi_prev = s.psi
        self.turned += dpsi
        elapsed = s.t - self.t0
        if kind == "level":
            done = elapsed >= g["duration_s"] - 1e-9  # t is step * dt: allow for its rounding
        elif kind == "climb":  # the level-off begins ahead of the target altitude
            done = level_off_alt_m(s, self.capture_g) >= g["target_alt_m"]
        elif kind == "descent":
            done = level_off_alt_m(s, self.capture_g) <= g["target_alt_m"]
        elif kind == "turn":
            done = self._turn_done(s, dpsi, g["heading_change_deg"] * D2R)
        elif kind == "s_turn":
            done = False
            last = self.reversal + 1 >= g["reversals"]
            if last:
                done = self._turn_done(s, dpsi, g["heading_change_deg"] * D2R)
            elif abs(self.turned) >= g["heading_change_deg"] * D2R - self._lead(s, dpsi):
                self.reversal += 1
                self.turned = 0.0
                sign = -1.0 if self.reversal % 2 else 1.0
                self.lat = ("bank", sign * g["bank_deg"] * D2R)
        elif kind == "pullup":
            done = s.theta >= g["pitch_deg"] * D2R
        elif kind == "pushover":  # pitch reached: hold that flight path until the push is relaxed
            if self.vert[0] == "nz" and s.theta <= g["pitch_deg"] * D2R:
                self.vert = ("gamma", s.gamma)
            done = self.vert[0] == "gamma" and s.nz >= 0.5 * math.cos(s.gamma)
        elif kind == "roll":
            self.rolled += s.p * self._dt
            left = 2.0 * math.pi * g["rolls"] - abs(self.rolled)
            done = left <= 1.0 * D2R and abs(s.p) < 5.0 * D2R or left < -5.0 * D2R
        elif kind == "speed":
            done = abs(s.vc - self.speed) < 1.0
        else:  # pragma: no cover - the scenario schema admits no other type
            raise AssertionError(kind)
        if not done and elapsed > g["max_duration_s"]:
            raise UserError(f"end condition of this {kind} segment not reached within max_duration_s = "
                            f"{g['max_duration_s']:g} s (t = {s.t:.1f} s, altitude {s.h:.0f} m, "
                            f"speed {s.vc / KT_MPS:.0f} kt, bank {s.phi / D2R:.0f} deg, pitch {s.theta / D2R:.0f} deg)",
                            self.where)
        return done

    def _lead(self, s: FlightState, dpsi: float) -> float:
        """Heading still turned while rolling out from the present bank: the turn rate times half
        the roll-out time of the controller's rate/acceleration-limited bank profile."""
        a, p = self.roll_accel_max, self.p_max
        phi = abs(s.phi)
        t_out = phi / p + p / a if phi > p * p / a else 2.0 * math.sqrt(phi / a)
        return abs(dpsi) / self._dt * 0.5 * t_out

    def _turn_done(self, s: FlightState, dpsi: float, change_rad: float) -> bool:
        """Bank until the heading change less the roll-out lead is reached, then roll out; done
        once wings level."""
        if not self.rolling_out and abs(self.turned) >= change_rad - self._lead(s, dpsi):
            self.rolling_out = True
            self.lat = ("bank", 0.0)
        return self.rolling_out and abs(s.phi) < 1.0 * D2R and abs(s.p) < 2.0 * D2R

    _dt = 0.0  # set by the flight loop (roll angle integration)
    # the flight loop's interface shared with pipeline.flight.ground.GroundRunner: airborne
    # maneuvers leave the commands to the controller, the brakes off and the flaps as they are
    direct = None
    steer = 0.0
    brake = 0.0
    flaps = None
    direct_throttle = None
    near_ground = False
