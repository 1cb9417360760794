"""MCAP export (+ Foxglove layout) read back by the Python ``mcap`` reader and by the npm
``@mcap/core`` reader; the bundled f16 flight's exports accepted by every reader; ``inspipe
export`` on a run directory."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "readers"))
import export_readers as harness  # noqa: E402

from pipeline.flight.trajectory import load  # noqa: E402
from pipeline.io.bundle import ExportBundle, ImuSamples, TimeSeries, select_indices  # noqa: E402
from pipeline.io.export import LAYOUT_NAME, MCAP_NAME, TLOG_NAME, write_exports  # noqa: E402
from pipeline.io.mcap_export import METADATA_NAME, write_mcap  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
F16 = REPO / "aircraft_scenarios" / "canned" / "f16_short.npz"
RATE_HZ = 10.0


def f16_bundle() -> ExportBundle:
    tr = load(F16)
    t = tr.t_s
    sol = tr.slice(0, len(tr))  # an INS = truth + a drift (a Trajectory is a valid solution)
    from pipeline.flight.trajectory import replace
    sol = replace(sol, lat_rad=tr.lat_rad + 1e-9 * t, alt_m=tr.alt_m + 0.01 * t)
    ts = t[::50]
    sigma = TimeSeries(ts, {"pos_n_m": 1 + 0.01 * ts, "pos_e_m": 2 + 0.01 * ts, "pos_d_m": 3 + ts * 0})
    errors = TimeSeries(t, {"pos_n_m": 1e-9 * t * 6.37e6, "alt_m": 0.01 * t})
    imu = ImuSamples(t, tr.omega_ib_b, tr.f_ib_b)
    return ExportBundle(tr, {"strapdown": sol}, errors, sigma, imu, "name = 'f16'\n",
                        {"seed": 1234, "versions": {"inspipe": "test"}})


@pytest.fixture(scope="module")
def f16(tmp_path_factory):
    b = f16_bundle()
    out = tmp_path_factory.mktemp("f16")
    return b, out, write_exports(b, out, rate_hz=RATE_HZ)


def _python_read(path):
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        r = make_reader(fh)
        summary = r.get_summary()
        msgs = {}
        for schema, channel, message in r.iter_messages():
            msgs.setdefault(channel.topic, []).append((schema.name, message.log_time,
                                                       json.loads(message.data)))
        fh.seek(0)
        meta = {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}
    return summary, msgs, meta


def test_python_mcap_reader_round_trip(f16):
    b, out, m = f16
    summary, msgs, meta = _python_read(out / MCAP_NAME)
    assert {t: len(v) for t, v in msgs.items()} == m["mcap"]["counts"]
    assert summary.statistics.message_count == m["mcap"]["messages"]
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert {s.name for s in summary.schemas.values()} >= {
        "foxglove.LocationFix", "foxglove.PoseInFrame", "foxglove.FrameTransform", "foxglove.Log"}
    assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
    tr = b.truth
    idx = select_indices(tr.t_s, RATE_HZ)
    fix = msgs["/truth/fix"]
    t_ns = np.array([lt for _, lt, _ in fix])
    np.testing.assert_array_equal(t_ns, b.epoch_us * 1000 + np.round(tr.t_s[idx] * 1e9).astype(np.int64))
    np.testing.assert_array_equal([d["latitude"] for _, _, d in fix], np.degrees(tr.lat_rad[idx]))
    stamps = np.array([d["timestamp"]["sec"] * 10**9 + d["timestamp"]["nsec"] for _, _, d in fix])
    np.testing.assert_array_equal(stamps, t_ns)
    # INS fix: ENU covariance = diag(σE², σN², σU²) from the σ series
    ins = msgs["/ins/strapdown/fix"]
    cov = np.array([d["position_covariance"] for _, _, d in ins])
    s = b.position_sigma_ned(tr.t_s[idx])
    np.testing.assert_allclose(cov[:, [0, 4, 8]], np.column_stack([s[:, 1], s[:, 0], s[:, 2]]) ** 2)
    assert {d["position_covariance_type"] for _, _, d in ins} == {2}
    # segments: one foxglove.Log per segment start, in order
    logs = [d["message"] for _, _, d in msgs["/log"]]
    assert len(logs) == len(tr.segment_spans())
    assert all(name in line for line, (name, _, _) in zip(logs, tr.segment_spans()))
    # quaternions are unit and x,y,z,w
    q = np.array([[d["pose"]["orientation"][k] for k in "xyzw"] for _, _, d in msgs["/truth/pose"]])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    # metadata: scenario, seeds, versions
    md = meta[METADATA_NAME]
    assert md["scenario_toml"] == b.scenario_text
    assert json.loads(md["metadata_json"])["seed"] == 1234
    assert json.loads(md["segment_names_json"]) == list(tr.segment_names)


def test_mcap_core_reader_round_trip(f16):
    b, out, m = f16
    res = harness.mcap_core(out / MCAP_NAME, topics=("/truth/state", "/error/sigma"))
    counts = {t: c["count"] for t, c in res["channels"].items()}
    assert counts == m["mcap"]["counts"]
    assert int(res["statistics"]["message_count"]) == m["mcap"]["messages"] == res["stream"]["messages"]
    assert res["stream"]["done"] and res["time_ordered"]
    assert res["compression"] == ["zstd"]
    assert res["channels"]["/truth/fix"]["schema"] == "foxglove.LocationFix"
    assert res["channels"]["/truth/fix"]["message_encoding"] == "json"
    tr = b.truth
    idx = select_indices(tr.t_s, RATE_HZ)
    st = res["messages"]["/truth/state"]
    np.testing.assert_array_equal([int(x["log_time_ns"]) for x in st],
                                  b.epoch_us * 1000 + np.round(tr.t_s[idx] * 1e9).astype(np.int64))
    # doubles survive JSON exactly
    np.testing.assert_array_equal([x["data"]["f_ib_b_z_mps2"] for x in st], tr.f_ib_b[idx, 2])
    sig = res["messages"]["/error/sigma"]
    j = select_indices(b.sigma.t_s, RATE_HZ)
    np.testing.assert_array_equal([x["data"]["pos_n_m"] for x in sig], b.sigma.values["pos_n_m"][j])
    assert res["metadata"][METADATA_NAME]["scenario_toml"] == b.scenario_text


def test_f16_tlog_accepted_by_both_mavlink_readers(f16):
    b, out, m = f16
    dump = harness.mavlogdump(out / TLOG_NAME)
    assert len(dump) == m["tlog"]["messages"]
    assert not [d for d in dump if d["meta"]["type"] == "BAD_DATA"]
    node = harness.node_mavlink(out / TLOG_NAME)
    assert node["valid"] == m["tlog"]["messages"]
    assert node["invalid"] == node["crc_errors"] == node["unknown"] == 0


def test_layout_names_the_topics_written(f16):
    b, out, m = f16
    layout = json.loads((out / LAYOUT_NAME).read_text())
    topics = set(m["mcap"]["counts"])
    paths = [p["value"] for cfg in layout["configById"].values() for p in cfg.get("paths", [])]
    assert paths and all(p.split(".")[0] in topics for p in paths)
    for k in b.errors.values:
        assert f"/error/state.{k}" in paths
    assert layout["configById"]["map!truth"]["followTopic"] in topics

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(layout["layout"])) == sorted(layout["configById"])


#: the built-in panel types Lichtblick registers (packages/suite-base/src/panels/index.ts, the
#: ``type`` of each entry; Foxglove Studio, which Lichtblick forked, uses the same names):
#: a layout's ``Type!id`` must use one of them, case-sensitively, or the app shows "Unknown panel".
REGISTERED_PANEL_TYPES = {"3D", "DiagnosticStatusPanel", "DiagnosticSummary", "Image", "Indicator", "Gauge",
                          "Teleop", "map", "Plot", "PieChart", "Publish", "CallService", "RawMessages", "RosOut",
                          "StateTransitions", "Table", "TopicGraph", "SourceInfo", "GlobalVariableSliderPanel",
                          "NodePlayground", "Tab", "PlaybackPerformance"}


def test_layout_panel_types_are_the_ones_the_apps_register(f16):
    _, out, _ = f16
    layout = json.loads((out / LAYOUT_NAME).read_text())
    types = {pid.split("!", 1)[0] for pid in layout["configById"]}
    assert types <= REGISTERED_PANEL_TYPES, types - REGISTERED_PANEL_TYPES
    assert "map" in types  # the map panel is lower case (was "Map": unknown panel type)


def test_export_command_on_a_run_dir(tmp_path, cli):
    b = f16_bundle()
    rd = tmp_path / "run"
    rd.mkdir()
    b.truth.slice(0, 1500).save(rd / "truth.npz")
    (rd / "scenario.toml").write_text(b.scenario_text)
    sol = b.solutions["strapdown"]
    np.savez(rd / "ins_strapdown.npz", **{k: getattr(sol, k)[:1500] for k in
                                          ("t_s", "lat_rad", "lon_rad", "alt_m", "v_eb_n", "euler_rad")})
    np.savez(rd / "sigma.npz", t_s=b.sigma.t_s[:30], **{k: v[:30] for k, v in b.sigma.values.items()})
    r = cli("export", str(rd), "--mcap", "--rate", "5")
    assert r.returncode == 0, r.stderr
    assert (rd / MCAP_NAME).exists() and (rd / LAYOUT_NAME).exists() and not (rd / TLOG_NAME).exists()
    _, msgs, _ = _python_read(rd / MCAP_NAME)
    assert len(msgs["/ins/strapdown/fix"]) == int(b.truth.t_s[1499] * 5) + 1
    r = cli("export", str(rd), "--tlog")
    assert r.returncode == 0 and (rd / TLOG_NAME).exists()
    r = cli("export", str(tmp_path / "nowhere"))
    assert r.returncode == 2 and "no such run directory" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_truncated_mcap_import_is_a_user_error(tmp_path, cli):
    b = f16_bundle()
    path = tmp_path / "t.mcap"
    write_mcap(ExportBundle(b.truth.slice(0, 2000)), path, rate_hz=None)
    data = path.read_bytes()
    for name, blob in (("trunc.mcap", data[: len(data) // 2]), ("junk.mcap", b"not an mcap file" * 10),
                       ("flip.mcap", data[:200] + bytes(200) + data[400:])):
        (tmp_path / name).write_bytes(blob)
        r = cli("import", str(tmp_path / name), "-o", str(tmp_path / "out.npz"))
        assert r.returncode == 2, (name, r.stderr)
        assert name in r.stderr and len(r.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "out.npz").exists()


def test_columns_writer_matches_the_mcap_package_writer(tmp_path):
    """Second method: the ``mcap`` package's own Writer, fed the same messages, yields the same
    messages, schemas, channels, statistics and metadata when read back."""
    b = f16_bundle()
    small = ExportBundle(b.truth.slice(0, 3000), {"strapdown": b.solutions["strapdown"].slice(0, 3000)},
                         sigma=b.sigma, imu=b.imu, scenario_text="s", metadata={"seed": 1})
    files = {e: tmp_path / f"{e}.mcap" for e in ("columns", "mcap")}
    for engine, path in files.items():
        write_mcap(small, path, rate_hz=None, engine=engine)
    got = {e: _python_read(p) for e, p in files.items()}
    (s1, m1, md1), (s2, m2, md2) = got["columns"], got["mcap"]
    assert m1 == m2 and md1 == md2
    assert s1.statistics.message_count == s2.statistics.message_count
    assert s1.statistics.channel_message_counts == s2.statistics.channel_message_counts
    assert {(c.topic, c.message_encoding) for c in s1.channels.values()} == \
        {(c.topic, c.message_encoding) for c in s2.channels.values()}
    assert {(s.name, s.data) for s in s1.schemas.values()} == {(s.name, s.data) for s in s2.schemas.values()}
    assert len(s1.chunk_indexes) == len(s2.chunk_indexes) > 1


def test_go_mcap_reader_round_trip(f16):
    b, out, m = f16
    res = harness.go_mcap(out / MCAP_NAME, topic="/truth/fix")
    assert res["messages"] == res["statistics_messages"] == m["mcap"]["messages"]
    assert {t: c["count"] for t, c in res["topics"].items()} == m["mcap"]["counts"]
    assert res["compression"] == ["zstd"] and res["time_ordered"]
    assert res["topics"]["/tf"]["schema"] == "foxglove.FrameTransform"
    tr = b.truth
    idx = select_indices(tr.t_s, RATE_HZ)
    fix = res["decoded"]
    np.testing.assert_array_equal([int(x["log_time_ns"]) for x in fix],
                                  b.epoch_us * 1000 + np.round(tr.t_s[idx] * 1e9).astype(np.int64))
    np.testing.assert_array_equal([x["data"]["longitude"] for x in fix], np.degrees(tr.lon_rad[idx]))
    assert res["metadata"][METADATA_NAME]["scenario_toml"] == b.scenario_text


def test_bundled_f16_scenario_run_exports_are_accepted_by_every_reader(tmp_path, cli):
    """``inspipe fly f16_high_g`` then ``inspipe export``: zero errors in all four readers."""
    rd = tmp_path / "f16"
    r = cli("fly", "f16_high_g", "-o", str(rd), "-q")
    assert r.returncode == 0, r.stderr
    r = cli("export", str(rd))
    assert r.returncode == 0, r.stderr
    n_tlog = int(r.stdout.split(TLOG_NAME + ": ")[1].split()[0])
    n_mcap = int(r.stdout.split(MCAP_NAME + ": ")[1].split()[0])
    dump = harness.mavlogdump(rd / TLOG_NAME)
    assert len(dump) == n_tlog and not [d for d in dump if d["meta"]["type"] == "BAD_DATA"]
    node = harness.node_mavlink(rd / TLOG_NAME)
    assert node["valid"] == node["walk_frames"] == n_tlog
    assert node["invalid"] == node["crc_errors"] == node["unknown"] == 0
    core = harness.mcap_core(rd / MCAP_NAME)
    assert int(core["statistics"]["message_count"]) == core["stream"]["messages"] == n_mcap
    assert core["stream"]["done"]
    go = harness.go_mcap(rd / MCAP_NAME)
    assert go["messages"] == n_mcap
    _, msgs, meta = _python_read(rd / MCAP_NAME)
    assert sum(map(len, msgs.values())) == n_mcap
    assert "f16" in meta[METADATA_NAME]["scenario_toml"]


def test_bundle_from_the_replica_covariance_and_imu_records(tmp_path):
    """The other stages' real records fill a bundle through pipeline.io.adapters."""
    from pipeline.ins import imu as imu_mod
    from pipeline.ins import replica
    from pipeline.io.adapters import (REPLICA_ERROR_KEYS, errors_from_replica, imu_from_increments,
                                      solution_from_replica)

    tr = load(F16).slice(0, 1500)
    inc = imu_mod.synthesize(tr, 50.0)
    out = replica.run(inc, "strapdown", out_every=5)
    sol = solution_from_replica(out, tr)
    idx = np.searchsorted(tr.t_s, out.t_s - 1e-9)
    d_att = np.angle(np.exp(1j * (sol.euler_rad - tr.euler_rad[idx])))
    closure = np.abs(out.err[0, :, 5:8]).max()  # error-free replica: tilt at rounding level
    assert np.abs(d_att).max() <= 3 * closure + 1e-9
    # sign: psi is the rotation from true n to the platform: a tilt psi_D about down makes the
    # computed heading read true heading - psi_D
    tilted = replica.ReplicaOutput(out.t_s, out.nav.copy(), out.err, out.alive, out.mechanization,
                                   out.vertical, out.diverged_at)
    tilted.nav[0, :, 8] = 1e-3
    yaw = solution_from_replica(tilted, tr).euler_rad[:, 2]
    np.testing.assert_allclose(np.angle(np.exp(1j * (yaw - tr.euler_rad[idx, 2]))), -1e-3, atol=1e-6)
    errors = errors_from_replica(out)
    assert tuple(errors.values) == REPLICA_ERROR_KEYS
    imu = imu_from_increments(inc)
    np.testing.assert_allclose(imu.omega_ib_b * inc.dt_s, inc.dtheta_b, rtol=1e-12)
    b = ExportBundle(tr, {"strapdown": sol}, errors, None, imu)
    m = write_exports(b, tmp_path, rate_hz=RATE_HZ)
    assert m["tlog"]["counts"]["2:NAMED_VALUE_FLOAT"] == len(REPLICA_ERROR_KEYS) * len(
        select_indices(out.t_s, RATE_HZ))
    assert m["mcap"]["counts"]["/error/state"] == len(select_indices(out.t_s, RATE_HZ))


def test_sigma_from_a_covariance_analysis_feeds_the_location_covariance(tmp_path):
    from pipeline.errors.imu_grades import parse_imu_section
    from pipeline.io.adapters import sigma_from_covariance
    from pipeline.model import covariance

    tr = load(F16).slice(0, 3000)
    cov = covariance.run(tr, parse_imu_section({"grade": "tactical"}), step_s=1.0)
    sigma = sigma_from_covariance(cov)
    assert {"pos_n_m", "pos_e_m", "pos_d_m", "cep_m"} <= set(sigma.values)
    path = tmp_path / "c.mcap"
    write_mcap(ExportBundle(tr, {"ins": tr}, sigma=sigma), path, rate_hz=1.0)
    _, msgs, _ = _python_read(path)
    fix = msgs["/ins/ins/fix"]
    t = np.array([d["timestamp"]["sec"] + d["timestamp"]["nsec"] * 1e-9 for _, _, d in fix])
    t -= t[0]
    cov_e = np.array([d["position_covariance"][0] for _, _, d in fix])
    np.testing.assert_allclose(cov_e, np.interp(t, cov.t_s, cov.sigma_pos_ned_m[:, 1]) ** 2,
                               rtol=1e-9, atol=1e-12)
    assert cov_e[-1] > cov_e[1] > 0  # the INS drifts
