"""The consistent IMU export (``imu.csv``): a strapdown written here, independently of the
replicas (numpy, textbook two-sample coning/sculling on WGS84 with the truth's gravity, from the
convention the CSV documents), integrates it back onto the truth; the instantaneous rates of
``truth.csv`` integrated the same way drift far more."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline import earth
from pipeline.io.imu_csv import COLUMNS, read_imu_csv


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _exp(phi):
    a = np.linalg.norm(phi)
    K = _skew(phi)
    if a < 1e-12:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + np.sin(a) / a * K + (1 - np.cos(a)) / a ** 2 * K @ K


def strapdown(t0, lat, lon, h, v, C_b_n, dth, dvb, dts):
    """Standard NED strapdown (Savage, Strapdown Analytics ch. 7, two-sample forms): attitude by
    the coning-corrected rotation vector against an Earth-fixed frame with the exact Earth
    rotation; velocity by the rotation- and sculling-compensated increment resolved at the
    interval start and half-corrected for the NED turn, plus gravity and Coriolis at the
    predicted mid-interval state; position by the trapezoid.  Returns (lat, lon, h) per epoch."""
    Om = earth.OMEGA_IE_RPS
    out = [(lat, lon, h)]
    C_b_e = earth.C_e_n(lat, lon).T @ C_b_n
    dth_p = np.zeros(3)
    dv_p = np.zeros(3)
    for k in range(len(dts)):
        dt, a, dv = dts[k], dth[k], dvb[k]
        phi = a + np.cross(dth_p, a) / 12.0
        dv_b = dv + 0.5 * np.cross(a, dv) + np.cross(a, np.cross(a, dv)) / 6.0 \
            + (np.cross(dth_p, dv) + np.cross(dv_p, a)) / 12.0
        R_N, R_E = earth.radii(lat)
        w_ie = np.array([Om * np.cos(lat), 0.0, -Om * np.sin(lat)])
        w_en = np.array([v[1] / (R_E + h), -v[0] / (R_N + h), -v[1] * np.tan(lat) / (R_E + h)])
        zeta = (w_ie + w_en) * dt
        dv_n = (np.eye(3) - 0.5 * _skew(zeta)) @ (C_b_n @ dv_b)
        # mid-interval state (predictor, with gravity and Coriolis at the start) for gravity and Coriolis
        g0 = earth.gravity_n(np.array([lat]), np.array([lon]), np.array([h]))[0]
        v_m = v + 0.5 * (dv_n + (g0 - np.cross(2 * w_ie + w_en, v)) * dt)
        h_m = h - 0.25 * dt * (v[2] + v_m[2])
        lat_m = lat + 0.5 * dt * v_m[0] / (R_N + h_m)
        lon_m = lon + 0.5 * dt * v_m[1] / ((R_E + h_m) * np.cos(lat_m))
        R_Nm, R_Em = earth.radii(lat_m)
        w_iem = np.array([Om * np.cos(lat_m), 0.0, -Om * np.sin(lat_m)])
        w_enm = np.array([v_m[1] / (R_Em + h_m), -v_m[0] / (R_Nm + h_m), -v_m[1] * np.tan(lat_m) / (R_Em + h_m)])
        g = earth.gravity_n(np.array([lat_m]), np.array([lon_m]), np.array([h_m]))[0]
        v1 = v + dv_n + (g - np.cross(2 * w_iem + w_enm, v_m)) * dt
        h1 = h - 0.5 * dt * (v[2] + v1[2])
        hm = 0.5 * (h + h1)
        lat1 = lat + dt * 0.5 * (v[0] + v1[0]) / (earth.radii(lat_m)[0] + hm)
        lon1 = lon + dt * 0.5 * (v[1] + v1[1]) / ((earth.radii(0.5 * (lat + lat1))[1] + hm) * np.cos(0.5 * (lat + lat1)))
        # attitude against Earth-fixed axes: body turn by phi, Earth turn by Omega dt
        Ez = np.array([[np.cos(Om * dt), np.sin(Om * dt), 0], [-np.sin(Om * dt), np.cos(Om * dt), 0], [0, 0, 1]])
        C_b_e = Ez @ C_b_e @ _exp(phi)
        lat, lon, h, v = lat1, lon1, h1, v1
        C_b_n = earth.C_e_n(lat, lon) @ C_b_e
        dth_p, dv_p = a, dv
        out.append((lat, lon, h))
    return np.array(out)


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """``inspipe fly --csv`` of the canned c172p flight: truth.csv and imu.csv."""
    from tests.conftest import run_cli
    from pipeline.flight.canned import canned_dir

    d = tmp_path_factory.mktemp("fly")
    r = run_cli("fly", str(canned_dir() / "c172p_short.toml"), "-o", str(d), "--csv", "-q")
    assert r.returncode == 0, r.stderr
    return d


def _horizontal_m(lat, lon, lat_t, lon_t):
    R_N, R_E = earth.radii(lat_t)
    return np.hypot((lat - lat_t) * R_N, (lon - lon_t) * R_E * np.cos(lat_t))


def test_imu_csv_columns_and_increments(flown):
    imu = read_imu_csv(flown / "imu.csv")
    assert (flown / "imu.csv").read_text().splitlines()[0] == ",".join(COLUMNS)
    truth = np.genfromtxt(flown / "truth.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert len(imu["t_start_s"]) == len(truth) - 1
    np.testing.assert_array_equal(imu["t_end_s"][:-1], imu["t_start_s"][1:])
    # increments are integrals of the rates: close to the trapezoid of the sampled truth rates
    dt = imu["t_end_s"] - imu["t_start_s"]
    trap = 0.5 * (truth["omega_ib_b_x_rps"][:-1] + truth["omega_ib_b_x_rps"][1:]) * dt
    # (truth.csv holds JSBSim's instantaneous rates; the increments are those of the recorded motion:
    # they agree to a few per cent of the signal, RMS)
    assert np.sqrt(np.mean((imu["dtheta_x_rad"] - trap) ** 2)) < 0.05 * np.sqrt(np.mean(trap ** 2))


def test_an_independent_strapdown_closes_on_the_truth_with_the_exported_imu(flown):
    truth = np.genfromtxt(flown / "truth.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
    imu = read_imu_csv(flown / "imu.csv")
    dth = np.column_stack([imu[f"dtheta_{a}_rad"] for a in "xyz"])
    dvb = np.column_stack([imu[f"dv_{a}_mps"] for a in "xyz"])
    dts = imu["t_end_s"] - imu["t_start_s"]
    C0 = earth.euler_to_dcm(truth["roll_rad"][0], truth["pitch_rad"][0], truth["yaw_rad"][0])
    v0 = np.array([truth["v_n_mps"][0], truth["v_e_mps"][0], truth["v_d_mps"][0]])
    pos = strapdown(0.0, truth["lat_rad"][0], truth["lon_rad"][0], truth["alt_m"][0], v0, np.asarray(C0),
                    dth, dvb, dts)
    err = _horizontal_m(pos[:, 0], pos[:, 1], truth["lat_rad"], truth["lon_rad"])
    hours = (truth["t_s"][-1] - truth["t_s"][0]) / 3600.0
    rate = err.max() / hours
    # the same strapdown fed truth.csv's instantaneous rates (rate x dt): far larger drift
    w = np.column_stack([truth[f"omega_ib_b_{a}_rps"] for a in "xyz"])[:-1] * dts[:, None]
    f = np.column_stack([truth[f"f_ib_b_{a}_mps2"] for a in "xyz"])[:-1] * dts[:, None]
    pos_i = strapdown(0.0, truth["lat_rad"][0], truth["lon_rad"][0], truth["alt_m"][0], v0, np.asarray(C0), w, f, dts)
    rate_i = _horizontal_m(pos_i[:, 0], pos_i[:, 1], truth["lat_rad"], truth["lon_rad"]).max() / hours
    print(f"independent strapdown: exported IMU {rate:.3g} m/h, instantaneous rates {rate_i:.3g} m/h")
    assert rate <= 1.0, rate
    assert rate_i > 10 * rate
