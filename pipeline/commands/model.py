"""``inspipe model``: print the error model's F and input matrices at one flight condition.

For people designing a Kalman filter (the use the seed paper's conclusion names)::

    inspipe model --lat-deg 45 --alt-m 3000 --v-ned 200 0 0 --a-ned 0 0 0 --states 9 --json

JSON output: ``{"states": [...names], "units": [...], "F": [[...] rows], "G_accel": rows,
"G_gyro": rows, "G_grav": rows, ("G_baro": rows), "inputs": {name: columns and units},
"conventions": {...}, "condition": {...}}``.
"""
from __future__ import annotations

import json
import math
import sys

import numpy as np

from pipeline import earth
from pipeline.model.earth_cs import EARTH_MODELS
from pipeline.states import STATE_DOC, STATE_UNITS
from pipeline.model.error_model import (MECHANIZATIONS, Kinematics,
                                        ModelConfig, linearize)
from pipeline.usererror import UserError

CONVENTIONS = {
    "error": "computed minus true",
    "frames": "NED navigation frame n; platform frame p; body frame b (x fwd, y right, z down)",
    "tilt": "psi = small rotation from the true NED frame to the platform frame: x_p = (I - [psi x]) x_n "
            "(the seed paper's 'platform vs true geographic frame' angle, i.e. the phi-angle form)",
    "specific_force": "f = a - gravitation (accelerometer reading); the seed paper's eq. 3 uses the opposite sign",
    "sensor_errors": "measured minus true; sensor axes = platform (NED) axes for 'platform', body axes for 'strapdown'",
    "gravity_disturbance": "true gravity = model gravity + (-g xi, -g zeta, +dg) in NED; xi, zeta deflections (rad), "
                           "dg anomaly (m/s^2)",
    "model": "x_dot = F x + G_accel e_a + G_gyro e_g + G_grav (xi, zeta, dg) [+ G_baro dh_baro]",
}
INPUTS = {
    "G_accel": {"columns": ["e_a_1", "e_a_2", "e_a_3"], "unit": "m/s^2",
                "doc": "accelerometer error, measured minus true, sensor axes"},
    "G_gyro": {"columns": ["e_g_1", "e_g_2", "e_g_3"], "unit": "rad/s",
               "doc": "gyro error, measured minus true, sensor axes"},
    "G_grav": {"columns": ["xi", "zeta", "dg"], "unit": "rad, rad, m/s^2",
               "doc": "gravity disturbance: north and east deflections of the vertical, anomaly"},
    "G_baro": {"columns": ["dh_baro"], "unit": "m", "doc": "baro altitude error (baro-damped loop)"},
}


def register(sub) -> None:
    p = sub.add_parser("model", help="print the error model's F and input matrices at one condition",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--lat-deg", type=float, required=True, help="geodetic latitude, deg")
    p.add_argument("--alt-m", type=float, default=0.0, help="height above the WGS84 ellipsoid, m")
    p.add_argument("--v-ned", type=float, nargs=3, default=[0.0, 0.0, 0.0], metavar=("VN", "VE", "VD"),
                   help="ground velocity north, east, down, m/s")
    p.add_argument("--a-ned", type=float, nargs=3, default=[0.0, 0.0, 0.0], metavar=("AN", "AE", "AD"),
                   help="NED acceleration (time derivative of the ground velocity), m/s^2")
    p.add_argument("--attitude-deg", type=float, nargs=3, default=[0.0, 0.0, 0.0],
                   metavar=("ROLL", "PITCH", "YAW"), help="body attitude for --mechanization strapdown, deg")
    p.add_argument("--states", type=int, choices=(8, 9), default=8, help="8 (paper) or 9 (+ height error)")
    p.add_argument("--mechanization", choices=MECHANIZATIONS, default="strapdown",
                   help="default strapdown, as [analysis] mechanization of a scenario")
    p.add_argument("--earth-model", choices=EARTH_MODELS, default="wgs84")
    p.add_argument("--baro-tau-s", type=float, default=0.0, help="baro-loop time constant (9 states), s")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=main)


def model_json(lat_deg, alt_m, v_ned, a_ned, attitude_deg=(0, 0, 0), states=8, mechanization="strapdown",
               earth_model="wgs84", baro_tau_s=0.0) -> dict:
    """The JSON document printed by ``inspipe model --json``."""
    vals = [lat_deg, alt_m, *v_ned, *a_ned, *attitude_deg, baro_tau_s]
    if not all(math.isfinite(float(v)) for v in vals):
        raise UserError("expected finite numbers", "inspipe model")
    if not abs(lat_deg) < 89.9:
        raise UserError(f"expected |lat| < 89.9 deg (NED is undefined at the pole), got {lat_deg}", "--lat-deg")
    if not -1000.0 <= alt_m <= 1e5:
        raise UserError(f"expected -1000 <= alt <= 100000 m, got {alt_m}", "--alt-m")
    cfg = ModelConfig(states, mechanization, earth_model, baro_tau_s)
    C = earth.euler_to_dcm(*np.radians(attitude_deg))
    lm = linearize(Kinematics.point(math.radians(lat_deg), alt_m, v_ned, a_ned, C), cfg)
    doc = {
        "states": list(cfg.state_names),
        "units": list(STATE_UNITS[:states]),
        "state_doc": dict(zip(cfg.state_names, STATE_DOC)),
        "F": lm.F[0].tolist(),
        "G_accel": lm.G_accel[0].tolist(),
        "G_gyro": lm.G_gyro[0].tolist(),
        "G_grav": lm.G_grav[0].tolist(),
        "inputs": {k: v for k, v in INPUTS.items() if k != "G_baro" or cfg.baro_gains is not None},
        "conventions": CONVENTIONS,
        "condition": {"lat_deg": lat_deg, "alt_m": alt_m, "v_ned_mps": list(v_ned), "a_ned_mps2": list(a_ned),
                      "attitude_deg": list(attitude_deg), "mechanization": mechanization,
                      "earth_model": earth_model, "baro_tau_s": baro_tau_s,
                      "specific_force_n_mps2": lm.f_n[0].tolist()},
    }
    if cfg.baro_gains is not None:
        doc["G_baro"] = lm.G_baro[0].tolist()
    return doc


def main(args) -> int:
    doc = model_json(args.lat_deg, args.alt_m, args.v_ned, args.a_ned, args.attitude_deg, args.states,
                     args.mechanization, args.earth_model, args.baro_tau_s)
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=1) + "\n")
        return 0
    names = doc["states"]
    w = 11
    out = [f"error model at {doc['condition']} (rows: d/dt of state; columns: state)", ""]
    out.append(" " * 9 + "".join(f"{n:>{w}}" for n in names))
    for n, u, row in zip(names, doc["units"], doc["F"]):
        out.append(f"{n:>9}" + "".join(f"{x:>{w}.3e}" for x in row) + f"   [{u}/s]")
    for key in ("G_accel", "G_gyro", "G_grav", "G_baro"):
        if key in doc:
            info = doc["inputs"][key]
            out += ["", f"{key}: {info['doc']} ({info['unit']})",
                    " " * 9 + "".join(f"{c:>{w}}" for c in info["columns"])]
            for n, row in zip(names, doc[key]):
                out.append(f"{n:>9}" + "".join(f"{x:>{w}.3e}" for x in row))
    out += ["", "conventions:"] + [f"  {k}: {v}" for k, v in CONVENTIONS.items()]
    sys.stdout.write("\n".join(out) + "\n")
    return 0
