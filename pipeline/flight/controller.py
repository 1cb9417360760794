"""Our cascaded flight controller on JSBSim's ``fcs/*-cmd-norm`` commands.

Most bundled aircraft have no autopilot, so we fly them ourselves:

* bank angle → shaped bank reference → roll-rate command → aileron (feed-forward ``kff_p`` of
  the aileron a steady roll rate needs, plus PI on the roll-rate error: the integrator only trims,
  so it does not wind up during a roll-in and carry the bank past its target);
* altitude → flight-path angle → load factor → rate-limited load-factor reference → elevator
  (PI on load factor, pitch damping).  An altitude is captured as an autopilot does: the
  commanded climb rate is ``sign(Δh) min(√(2 a Δh), Δh / tau_h)`` (``a = capture_g · g0``: a
  constant-g level-off, then an exponential final approach), and a segment that holds altitude
  holds the one the aircraft reaches when levelling off from its present climb rate at that
  acceleration (:func:`pipeline.flight.maneuvers.level_off_alt_m`), so it starts without a jump in flight-path command;
* airspeed → throttle (PI);
* lateral specific force → rudder (PI: coordinated flight).

Transitions are flown as a pilot or an autopilot flies them, not as steps:

* **bank** follows a reference ``(φ_ref, p_ref)`` that moves toward the commanded bank with the
  roll rate bounded by ``p_max`` and the roll acceleration by ``roll_accel_max`` (so the lateral
  acceleration ``g tan φ`` has bounded rate and bounded jerk), decelerating in time to stop on
  the commanded bank: ``p_des = sign(e) min(p_max, √(2 a |e|), (a / p_max) |e|)``,
  ``|ṗ_ref| ≤ a``.  The roll-rate
  loop tracks ``p_ref + k_phi (φ_ref − φ)`` — feed-forward plus a correction, hence no overshoot
  from a saturated proportional bank loop;
* a ``roll`` (aileron roll) is the same profile on the roll angle accumulated since its start,
  to the segment's total angle at the segment's roll rate;
* **load factor**: the command is limited to ``[n_path_min, n_path_max]`` in the altitude /
  flight-path modes (a turn or a level-off never pushes below ``n_path_min`` ≥ 0 g), to
  ``[n_min, n_max]`` always, and its reference moves at most ``n_rate_max`` g/s.

Gains and limits per aircraft live in ``aircraft.toml`` beside this module.  Plain Python
arithmetic per step (scalar numpy calls in this loop cost several times more).
"""
from __future__ import annotations

import math
import tomllib
from importlib import resources

from pipeline.earth import G0_MPS2, KT_MPS
from pipeline.flight.maneuvers import FlightState


#: heading hold: the bank commanded per heading error is v/(g τ), so the heading error decays with
#: this time constant at any speed (a fixed gain is sluggish fast and oscillates slow)
TAU_HEADING_S = 4.0


def load_gains() -> dict:
    with resources.files("pipeline.flight").joinpath("aircraft.toml").open("rb") as fh:
        return tomllib.load(fh)


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


_GAIN_KEYS = ("k_phi", "p_max", "roll_accel_max", "kff_p", "kp_p", "ki_p", "aileron_sign", "tau_h", "capture_g", "gamma_max",
              "tau_gamma", "n_path_min", "n_path_max", "n_min", "n_max", "n_rate_max", "kp_n", "ki_n", "kq",
              "elevator_sign", "kp_v", "ki_v", "k_ny", "ki_ny", "rudder_sign")


def shape(x_ref: float, p_ref: float, target: float, p_lim: float, a_lim: float, dt: float) -> tuple[float, float]:
    """One step of the rate- and acceleration-limited reference toward ``target``:
    ``(x_ref, p_ref)`` after ``dt`` (rate ``|p| ≤ p_lim``, ``|ṗ| ≤ a_lim``, stopping on target)."""
    e = target - x_ref
    # the largest rate from which the reference can still stop on the target (the step's own
    # travel allowed for, so the discrete profile does not overshoot), and near the target a
    # linear approach with the time constant p_lim / a_lim (the square-root law alone has an
    # infinite gain at e = 0 and makes a moving target, e.g. heading hold, chatter)
    stop = math.sqrt(2.0 * a_lim * abs(e) + (0.5 * a_lim * dt) ** 2) - 0.5 * a_lim * dt
    p_des = min(p_lim, stop, a_lim / p_lim * abs(e))
    if e < 0.0:
        p_des = -p_des
    dp = _clip(p_des - p_ref, -a_lim * dt, a_lim * dt)
    p_ref += dp
    x_new = x_ref + p_ref * dt
    if (target - x_new) * e <= 0.0:  # reached (or would pass) the target this step
        return target, 0.0
    return x_new, p_ref


class Controller:
    """PI loops with anti-windup and shaped references; ``update`` returns
    ``(aileron, elevator, rudder, throttle)``.

    The gains are unpacked into one tuple once: this runs every control step.  The references
    (bank ``phi_ref``/``p_ref``, load factor ``n_ref``) persist across segments, so a new
    segment starts from where the aircraft is.
    """

    def __init__(self, gains: dict, dt: float, trim: dict):
        self.g = tuple(float(gains[k]) for k in _GAIN_KEYS)
        self.dt = dt
        self.i_p = self.i_n = self.i_v = self.i_ny = 0.0
        self.trim = (trim["aileron"], trim["elevator"], trim["rudder"], trim["throttle"])
        self.phi_ref = self.p_ref = None  # set from the aircraft at the first step
        self.n_ref = None
        self.lat_mode = None
        self.rolled = 0.0

    def track(self, ail: float, ele: float, rud: float, thr: float) -> None:
        """Bumpless transfer: set the integrators so that the loops continue from these commands
        (set directly until now, e.g. on the ground), and restart the references from the
        aircraft's state at the next update."""
        g = dict(zip(_GAIN_KEYS, self.g))
        ki_p, a_sign, ki_n, e_sign = g["ki_p"], g["aileron_sign"], g["ki_n"], g["elevator_sign"]
        ki_v, ki_ny, r_sign = g["ki_v"], g["ki_ny"], g["rudder_sign"]
        ail0, ele0, rud0, thr0 = self.trim
        self.i_p = a_sign * (ail - ail0) / ki_p if ki_p else 0.0
        self.i_n = e_sign * (ele - ele0) / ki_n if ki_n else 0.0
        self.i_v = (thr - thr0) / ki_v if ki_v else 0.0
        self.i_ny = r_sign * (rud - rud0) / ki_ny if ki_ny else 0.0
        self.phi_ref = self.p_ref = self.n_ref = None
        self.lat_mode = None

    def update(self, s: FlightState, lat: tuple, vert: tuple, speed_mps: float | None):
        (k_phi, p_max, a_max, kff_p, kp_p, ki_p, a_sign, tau_h, capture_g, gamma_max, tau_gamma, n_path_min, n_path_max,
         n_min, n_max, n_rate, kp_n, ki_n, kq, e_sign, kp_v, ki_v, k_ny, ki_ny, r_sign) = self.g
        ail0, ele0, rud0, thr0 = self.trim
        dt = self.dt
        # ---- lateral: shaped bank (or roll angle) reference -> roll rate -> aileron
        mode, value = lat
        if mode != self.lat_mode:  # a new kind of lateral target: the reference starts from the aircraft
            if mode == "roll" or self.lat_mode == "roll" or self.lat_mode is None:
                self.phi_ref, self.p_ref = (0.0 if mode == "roll" else s.phi), s.p
                self.rolled = 0.0
            self.lat_mode = mode
        if mode == "roll":  # value = (total roll angle, roll rate): an aileron roll
            self.rolled += s.p * dt
            target, p_lim, x = value[0], abs(value[1]), self.rolled
        else:
            if mode == "heading":  # bank for a heading-error time constant TAU_HEADING_S
                err = (value - s.psi + math.pi) % (2.0 * math.pi) - math.pi
                vg = s.vg if s.vg > 30.0 else 30.0
                target = _clip(vg / (G0_MPS2 * TAU_HEADING_S) * err, -0.45, 0.45)
            else:
                target = value
            p_lim, x = p_max, s.phi
        self.phi_ref, self.p_ref = shape(self.phi_ref, self.p_ref, target, p_lim, a_max, dt)
        p_cmd = _clip(self.p_ref + k_phi * (self.phi_ref - x), -1.2 * p_lim, 1.2 * p_lim)
        e_p = p_cmd - s.p
        ail = ail0 + a_sign * (kff_p * p_cmd + kp_p * e_p + ki_p * self.i_p)
        if -1.0 < ail < 1.0:
            self.i_p += e_p * dt
        else:
            ail = 1.0 if ail > 0.0 else -1.0

        # ---- vertical: altitude -> flight path -> load factor -> elevator
        mode, value = vert
        cphi = math.cos(s.phi)
        if mode == "nz":
            n_cmd = cphi if value is None else value
        else:
            vg = s.vg if s.vg > 30.0 else 30.0
            if mode == "alt":  # altitude capture: constant-g, then exponential with tau_h
                dh = value - s.h
                hdot = min(math.sqrt(2.0 * capture_g * G0_MPS2 * abs(dh)), abs(dh) / tau_h)
                gamma_cmd = _clip(math.atan(math.copysign(hdot, dh) / vg), -gamma_max, gamma_max)
            else:
                gamma_cmd = value
            # load factor that holds the flight path in a banked turn, plus a correction
            acphi = cphi if cphi > 0.3 else (-cphi if cphi < -0.3 else 0.3)
            n_cmd = math.cos(s.gamma) / acphi + vg / G0_MPS2 * (gamma_cmd - s.gamma) / tau_gamma
            n_cmd = _clip(n_cmd, n_path_min, n_path_max)
        n_cmd = _clip(n_cmd, n_min, n_max)
        if self.n_ref is None:
            self.n_ref = s.nz
        self.n_ref += _clip(n_cmd - self.n_ref, -n_rate * dt, n_rate * dt)
        e_n = self.n_ref - s.nz
        ele = ele0 + e_sign * (kp_n * e_n + ki_n * self.i_n - kq * s.q)
        if -1.0 < ele < 1.0:
            self.i_n += e_n * dt
        else:
            ele = 1.0 if ele > 0.0 else -1.0

        # ---- speed -> throttle
        if speed_mps is None:
            thr = thr0 + ki_v * self.i_v
        else:
            e_v = speed_mps - s.vc
            thr = thr0 + kp_v * e_v + ki_v * self.i_v
            if 0.0 < thr < 1.0:
                self.i_v += e_v * dt
        thr = _clip(thr, 0.0, 1.0)

        # ---- coordination: lateral specific force -> rudder
        e_y = -s.ny
        rud = rud0 + r_sign * (k_ny * e_y + ki_ny * self.i_ny)
        if -1.0 < rud < 1.0:
            self.i_ny += e_y * dt
        else:
            rud = 1.0 if rud > 0.0 else -1.0
        return ail, ele, rud, thr


def speed_floor_mps(gains: dict) -> float:
    return gains["speed_min_kt"] * KT_MPS
