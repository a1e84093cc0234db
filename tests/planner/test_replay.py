"""Replay of recorded sessions through the onboard chain (planner.replay) and its results.mcap.

Sessions are generated with known truth: the limb readings of a terramech stream on a library
soil (terramech.simulate_stream) and frames rendered at that stream's contact angles
(wheelsink.synth), written with rosbags' own writers as ROS 1, ROS 2 sqlite3, ROS 2 MCAP and bare
MCAP bags. The replay is checked against the same samples stepped directly through an
OnboardChain built here, and results.mcap is read back with rosbags and with the mcap package's
own reader and ROS 2 decoder (independent of rosbags' parser).
"""
import argparse
import csv
import json
import math
import os
import signal

import numpy as np
import pytest

pytest.importorskip("rosbags")

from planner import ros_messages as rm  # noqa: E402
from planner.onboard import decision_summary  # noqa: E402
from planner.replay import (  # noqa: E402
    ReplayError,
    load_replay_config,
    replay_config_from_dict,
    replay_session,
    setup_from_dict,
    slip_from_speeds,
)
from planner.session_bag import _plain, frames_for_geometry, write_session_bag  # noqa: E402
from wheelsink.cli import replay as replay_cli  # noqa: E402
from wheelsink.config import ConfigError  # noqa: E402

N_FRAMES = 40
T0_S = 100.0  # stamps: T0_S + k / RATE_HZ
RATE_HZ = 10.0
SPEED_M_S = 0.03
SOIL = "hit_lss1_ding2015"


def _replay_section(**changes):
    section = {"camera_topic": "/probe/camera/image_raw",
               "wrench": {"topic": "/probe/ft", "frame_id": "ft_sensor", "load": "-force.z", "drawbar_pull": "force.x",
                          "torque": "-torque.y"},
               "wheel_speed": {"topic": "/probe/joint_states", "joint": "wheel", "sign": -1},
               "carriage": {"topic": "/probe/odom", "axis": "x"},
               "chain": {"prior": "generic", "window": 100, "solve_every": 5, "assess_every": 5},
               "map": {"resolution_m": 0.02}}
    section.update(changes)
    return section


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """Frames, limb samples, the config dict and the stream's truth of one generated session."""
    from terramech import load_soil, load_wheel
    from terramech.stream import StreamNoise, simulate_stream
    from wheelsink import synth
    from wheelsink.evaluate import config_for_camera

    wheel = load_wheel("probe_wheel")
    # load and slip rise (the wheel sinks ever deeper: no frame rides on its own rut, all are taken)
    samples, truth = simulate_stream(load_soil(SOIL), wheel, load_n=np.linspace(30.0, 50.0, N_FRAMES),
                                     slip=np.linspace(0.05, 0.35, N_FRAMES), noise=StreamNoise(outlier_frac=0.0),
                                     seed=3)
    images, _ = frames_for_geometry(truth.theta1_rad, truth.theta2_rad, None, view_size_px=(430, 430),
                                    center_px=(205.0, 190.0), radius_px=189.0)
    vision = config_for_camera(synth.identity_camera((430, 430)), radius_px=(180.0, 198.0), parallel=False)
    radius = float(wheel.radius_m)
    times = [T0_S + k / RATE_HZ for k in range(N_FRAMES)]
    limb = [{"time_s": t, "load_n": s.load_n, "drawbar_pull_n": s.drawbar_pull_n, "torque_nm": s.torque_nm,
             "carriage_speed_m_s": SPEED_M_S, "wheel_speed_rad_s": SPEED_M_S / ((1.0 - s.slip) * radius),
             "x_m": SPEED_M_S * k / RATE_HZ, "slip": s.slip} for k, (t, s) in enumerate(zip(times, samples))]
    data = {**_plain(vision.raw), "replay": _replay_section()}
    folder = tmp_path_factory.mktemp("session")
    return {"frames": list(zip(times, images)), "limb": limb, "config": data, "vision": vision, "wheel": wheel,
            "folder": folder, "truth": truth}


def _bag(session, form, name=None, **kwargs):
    cfg = replay_config_from_dict(session["config"]["replay"])
    name = name or {"ros1": "run.bag", "mcap-file": "run.mcap"}.get(form, f"run_{form}")
    path = session["folder"] / name
    if not path.exists():
        write_session_bag(path, form, session["frames"], session["limb"], cfg, **kwargs)
    return path


def _direct(session):
    """The same samples stepped straight through an OnboardChain built here (the reference)."""
    from planner import ForceSetpoint, PassabilityModel, SetpointConfig, load_rover
    from planner.onboard import LimbSample, OnboardChain
    from terramech.estimate import MeasurementNoise, SoilPrior
    from wheelsink.detector import Detector

    wheel = session["wheel"]
    rover = load_rover("probe_rover")
    r = float(wheel.radius_m)
    chain = OnboardChain(wheel, prior=SoilPrior.generic("sand"),
                         noise=MeasurementNoise(fuse_sinkage=False, geometry_bias_share=0.3), window=100,
                         solve_every=5, model=PassabilityModel(rover),
                         setpoint=ForceSetpoint.for_rover(rover, r, float(wheel.width_m),
                                                          SetpointConfig(probe_sinkage_limit_m=0.55 * r)),
                         detector=Detector(session["vision"]), assess_every=5)
    steps = []
    for (t, frame), s in zip(session["frames"], session["limb"]):
        limb = LimbSample(time_s=t, load_n=s["load_n"], slip=s["slip"], drawbar_pull_n=s["drawbar_pull_n"],
                          torque_nm=s["torque_nm"], x_m=s["x_m"])
        steps.append(chain.step(limb, frame=frame))
    return steps


@pytest.fixture(scope="module")
def direct(session):
    return _direct(session)


def _read(path):
    """topic -> [(log time ns, message)] of a results.mcap, read with rosbags."""
    from rosbags.highlevel import AnyReader

    out = {}
    with AnyReader([path]) as reader:
        for conn, t_ns, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t_ns, reader.deserialize(raw, conn.msgtype)))
    return out


@pytest.fixture(scope="module")
def replayed(session, tmp_path_factory):
    """The bare-MCAP session replayed (with its report)."""
    out = tmp_path_factory.mktemp("replay_mcap")
    summary = replay_session(_bag(session, "mcap-file"), session["config"], out, progress=False)
    return summary, out, _read(out / "results.mcap")


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_the_replay_gives_the_estimates_of_the_same_samples_stepped_directly(session, direct, replayed):
    summary, out, msgs = replayed
    assert summary.frames == N_FRAMES and summary.limb_joined == N_FRAMES and not summary.interrupted
    solved = [(k, s) for k, s in enumerate(direct) if s.solved and s.estimate is not None]
    assert len(solved) >= 4
    est = [m for _, m in msgs["/wheelsink/estimate"]]
    assert [m.frame for m in est] == [k for k, _ in solved]
    for m, (_, s) in zip(est, solved):
        e = s.estimate
        assert list(m.names) == list(e.names)
        np.testing.assert_allclose(m.values, e.values, rtol=1e-6)
        np.testing.assert_allclose(m.est_covariance, np.asarray(e.est_covariance).ravel(), rtol=1e-5, atol=1e-12)
        np.testing.assert_allclose(m.covariance.reshape(len(e.names), -1), e.covariance, rtol=1e-5,
                                   atol=1e-9 * np.abs(e.covariance).max())
        assert list(m.identifiable) == [bool(v) for v in e.identifiable] and m.samples_used == e.samples_used
    # the per-frame P(go), verdicts and setpoints are the chain's
    rows = _rows(out / "frames.csv")
    p_direct = np.array([s.p_go for s in direct])
    p_rows = np.array([float(r["p_go"]) if r["p_go"] else np.nan for r in rows])
    np.testing.assert_allclose(p_rows, p_direct, rtol=1e-5, atol=1e-6)
    assert np.isfinite(p_direct).sum() >= 10  # the assessment ran
    assert [r["verdict"] for r in rows] == [s.assessment.verdict.name if s.assessment else "UNKNOWN" for s in direct]
    sp = np.array([m.wrench.force.z for _, m in msgs["/wheelsink/setpoint"]])
    np.testing.assert_allclose(-sp, [s.command.force_n for s in direct], rtol=1e-9)  # load = -force.z
    # the joined limb readings are the generated ones (axes and signs of the config undone)
    for r, s in zip(rows, session["limb"]):
        assert float(r["load_n"]) == pytest.approx(s["load_n"], rel=1e-5)
        assert float(r["torque_nm"]) == pytest.approx(s["torque_nm"], rel=1e-5)
        assert float(r["slip"]) == pytest.approx(s["slip"], abs=1e-6)
    # the measurements against the stream's true angles (the frames were rendered at them)
    th1 = np.array([float(r["meas_theta1_rad"]) for r in rows])
    assert np.max(np.abs(th1 - session["truth"].theta1_rad)) < math.radians(1.5)
    data = json.loads((out / "summary.json").read_text())
    assert data["run"]["frames"] == N_FRAMES and data["final"]["verdict"] == rows[-1]["verdict"]
    assert (out / "report.html").stat().st_size > 10_000 and not any("true_" in c for c in rows[0])
    # the sequential decision: per frame and per segment, the chain's (issue 17)
    assert [r["decided"] == "True" for r in rows] == [s.decided for s in direct]
    assert [r["change_suspect"] == "True" for r in rows] == [s.change_suspect for s in direct]
    events = [s.decision for s in direct if s.decision is not None]
    assert data["decisions"] == decision_summary(events)
    # and results.mcap carries each as a Decision message at its frame
    dec = [m for _, m in msgs.get("/wheelsink/decision", [])]
    assert [(m.kind, m.segment, m.verdict, m.frame) for m in dec] == \
        [(e.kind, e.segment, e.verdict, k) for k, s in enumerate(direct) for e in [s.decision] if e is not None]
    np.testing.assert_allclose([m.p_go for m in dec], [e.p_go for e in events], rtol=1e-12)
    assert len(dec) >= 1, "the session decides its soil"
    if events:
        assert "Decided at x, per segment" in (out / "report.html").read_text()


@pytest.mark.parametrize("form", ["ros1", "sqlite3", "mcap"])
def test_every_bag_form_replays_to_the_same_results(session, replayed, tmp_path, form):
    # the first 25 frames (the first assessments come at 20 samples): the same chain on the same samples
    n = 25
    summary = replay_session(_bag(session, form), session["config"], tmp_path, progress=False, report=False,
                             max_frames=n)
    assert summary.frames == n and summary.limb_joined == n and summary.frames_planned == n
    ref, got = replayed[2], _read(tmp_path / "results.mcap")
    for name in ("measurement", "filtered", "limb", "setpoint"):
        assert len(got[f"/wheelsink/{name}"]) == n
    early = [m for _, m in ref["/wheelsink/estimate"] if m.frame < n]
    assert [m.frame for _, m in got["/wheelsink/estimate"]] == [m.frame for m in early] and len(early) >= 4
    for a, (_, b) in zip(early, got["/wheelsink/estimate"]):
        np.testing.assert_allclose(b.values, a.values, rtol=1e-9)
    early = [m.p_go for _, m in ref["/wheelsink/passability"] if m.frame < n]
    assert len(early) >= 2
    np.testing.assert_allclose([m.p_go for _, m in got["/wheelsink/passability"]], early, rtol=1e-9)


def test_results_messages_decode_with_their_fields_and_covariances(session, direct, replayed):
    _, out, msgs = replayed
    assert len(msgs["/wheelsink/measurement"]) == len(msgs["/wheelsink/filtered"]) == N_FRAMES
    for (t_ns, m), s, (t, _) in zip(msgs["/wheelsink/measurement"], direct, session["frames"]):
        assert t_ns == round(t * 1e9) and m.header.stamp.sec == math.floor(t)
        mm = s.measurement
        assert m.status == mm.status and m.sinkage_m == pytest.approx(mm.sinkage_m, rel=1e-12)
        np.testing.assert_allclose(m.covariance.reshape(3, 3), np.diag(np.square(
            [mm.sinkage_std_m, mm.entry_angle_std_rad, mm.departure_angle_std_rad])), rtol=1e-12)
    for (_, m), s in zip(msgs["/wheelsink/filtered"], direct):
        np.testing.assert_allclose(m.covariance.reshape(3, 3), np.asarray(s.record.P)[:3, :3], rtol=1e-6, atol=1e-15)
        assert m.theta1_rad == pytest.approx(s.record.theta1_rad, rel=1e-6) and m.accepted == s.accepted
    p = [m for _, m in msgs["/wheelsink/passability"]]
    assert {m.verdict_name for m in p} <= {"GO", "NO_GO", "UNKNOWN"}
    assert all(m.verdict == {"NO_GO": 0, "UNKNOWN": 1, "GO": 2}[m.verdict_name] for m in p)
    (_, limb), = msgs["/wheelsink/limb"][:1]
    assert limb.join_status == "ok" and limb.wheel_speed_rad_s == pytest.approx(session["limb"][0]["wheel_speed_rad_s"])
    assert msgs["/wheelsink/setpoint"][0][1].header.frame_id == "ft_sensor"
    assert len(msgs["/wheelsink/map"]) == len(msgs["/wheelsink/grid_map"]) == 1


def _occupancy_of(p_go: float, no_go: float = 0.05) -> int:
    """The stated mapping from P(go) (ros_messages docstring), written out per cell."""
    if not math.isfinite(p_go):
        return -1
    if p_go <= no_go:
        return 100
    cost = int(np.rint(252.0 * (1.0 - p_go)))
    return 0 if cost == 0 else 1 + (97 * (cost - 1)) // 251


def test_occupancy_follows_the_stated_mapping_and_grid_map_the_same_cells(replayed):
    _, _, msgs = replayed
    grid = msgs["/wheelsink/map"][0][1]
    gm = msgs["/wheelsink/grid_map"][0][1]
    info, res = grid.info, grid.info.resolution
    occ = np.asarray(grid.data).reshape(info.height, info.width)
    assert list(gm.layers) == ["p_go", "cost", "margin"]
    assert [d.label for d in gm.data[0].layout.dim] == ["column_index", "row_index"]
    size_x, size_y = gm.data[0].layout.dim[1].size, gm.data[0].layout.dim[0].size
    assert (size_x, size_y) == (info.width, info.height) and gm.info.resolution == pytest.approx(res)
    layer = {name: np.asarray(d.data, dtype=float) for name, d in zip(gm.layers, gm.data)}
    seen = set()
    for j in range(size_y):
        for i in range(size_x):
            # grid_map: index (i, j) lies at the centre minus its offset from the (+x, +y) corner
            x = gm.info.pose.position.x + 0.5 * gm.info.length_x - (i + 0.5) * res
            y = gm.info.pose.position.y + 0.5 * gm.info.length_y - (j + 0.5) * res
            ix = math.floor((x - info.origin.position.x) / res)
            iy = math.floor((y - info.origin.position.y) / res)
            p = layer["p_go"][j * size_x + i]
            assert occ[iy, ix] == _occupancy_of(p)
            cost = layer["cost"][j * size_x + i]
            assert (math.isnan(cost) and occ[iy, ix] == -1) or rm.occupancy_from_cost(int(cost)) == occ[iy, ix]
            assert math.isnan(layer["margin"][j * size_x + i]) == math.isnan(p)
            seen.add(int(occ[iy, ix]))
    assert -1 in seen and len(seen) >= 2  # probed cells and unknown ones


def test_the_nav2_cost_translation_table():
    # nav2_costmap_2d: 0 free, 1-252 -> 1-98, 253 inscribed 99, 254 lethal 100, 255 unknown -1
    got = rm.occupancy_from_cost(np.arange(256))
    assert got[0] == 0 and got[1] == 1 and got[127] == 49 and got[252] == 98
    assert (got[253], got[254], got[255]) == (99, 100, -1)
    assert np.all(np.diff(got[1:253].astype(int)) >= 0) and got.dtype == np.int8


def test_results_mcap_opens_with_the_mcap_reader_and_its_ros2_decoder(replayed):
    mcap_reader = pytest.importorskip("mcap.reader")
    decoder = pytest.importorskip("mcap_ros2.decoder")
    _, out, msgs = replayed
    with open(out / "results.mcap", "rb") as fh:
        reader = mcap_reader.make_reader(fh, decoder_factories=[decoder.DecoderFactory()])
        summary = reader.get_summary()
        channels = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        assert channels["/wheelsink/estimate"].name == "wheelsink_msgs/msg/SoilEstimate"
        assert channels["/wheelsink/grid_map"].encoding == "ros2msg"
        counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
        assert counts == {t: len(v) for t, v in msgs.items()}
        fh.seek(0)
        decoded = {}
        for _, channel, _, msg in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append(msg)
    for a, (_, b) in zip(decoded["/wheelsink/estimate"], msgs["/wheelsink/estimate"]):
        np.testing.assert_array_equal(np.asarray(a.covariance), b.covariance)
        assert list(a.names) == list(b.names) and a.solver_status == b.solver_status
    g = decoded["/wheelsink/grid_map"][0]
    assert list(g.layers) == ["p_go", "cost", "margin"] and g.info.length_x > 0
    assert list(decoded["/wheelsink/map"][0].data) == list(msgs["/wheelsink/map"][0][1].data)


def test_a_folder_of_frames_with_its_force_log_replays_like_the_bag(session, replayed, tmp_path):
    import cv2

    frames = tmp_path / "frames"
    frames.mkdir()
    for k, (_, f) in enumerate(session["frames"]):
        cv2.imwrite(str(frames / f"frame_{k:04d}.png"), f)
    log = tmp_path / "forces.csv"
    with open(log, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", "time_s", "load_n", "slip", "drawbar_pull_n", "torque_nm", "x_m"])
        for k, s in enumerate(session["limb"]):
            w.writerow([k, repr(s["time_s"]), repr(s["load_n"]), repr(s["slip"]), repr(s["drawbar_pull_n"]),
                        repr(s["torque_nm"]), repr(s["x_m"])])
    summary = replay_session(frames, session["config"], tmp_path / "out", forces=log, progress=False, report=False)
    assert summary.frames == N_FRAMES and summary.limb_joined == N_FRAMES
    got = _read(tmp_path / "out" / "results.mcap")["/wheelsink/estimate"]
    ref = replayed[2]["/wheelsink/estimate"]
    assert len(got) == len(ref)
    for (_, a), (_, b) in zip(ref, got):
        np.testing.assert_allclose(b.values, a.values, rtol=1e-6)
    # a log keyed by time alone: each frame (time frame / rate_hz) takes the row nearest in time
    by_time = tmp_path / "by_time.csv"
    with open(by_time, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", "load_n", "slip"])
        for k, s in enumerate(session["limb"][:10]):
            w.writerow([repr(k / RATE_HZ + (0.02 if k % 2 else -0.02)), repr(s["load_n"]), repr(s["slip"])])
    replay_session(frames, session["config"], tmp_path / "t", forces=by_time, progress=False, report=False,
                   max_frames=12)
    rows = _rows(tmp_path / "t" / "frames.csv")
    assert [float(r["load_n"]) for r in rows[:10]] == pytest.approx([s["load_n"] for s in session["limb"][:10]],
                                                                  rel=1e-5)  # the CSV has 6 digits
    assert rows[10]["limb_status"].startswith("no force log row for time 1.000 s") and rows[10]["load_n"] == ""
    # a folder without its force log is bad input
    with pytest.raises(ReplayError, match="force log"):
        replay_session(frames, session["config"], tmp_path / "none", progress=False)


def test_a_frame_without_a_limb_sample_in_time_and_a_bad_image_are_status_rows(session, tmp_path):
    cfg = replay_config_from_dict(session["config"]["replay"])
    frames = session["frames"][:8]
    limb = [s for k, s in enumerate(session["limb"][:8]) if k != 3]  # no wrench, joints, odometry at frame 3
    bag = write_session_bag(tmp_path / "gap.mcap", "mcap-file", frames, limb, cfg)
    summary = replay_session(bag, session["config"], tmp_path / "out", progress=False, report=False)
    rows = _rows(tmp_path / "out" / "frames.csv")
    assert summary.frames == 8 and summary.limb_joined == 7
    assert rows[3]["limb_status"] == "no wrench, wheel speed, carriage sample within 50 ms"
    assert rows[3]["accepted"] == "False" and rows[3]["load_n"] == "" and rows[4]["limb_status"] == "ok"
    # garbage in one compressed image: a bad_frame row, the stream goes on
    bad = list(frames)
    bad[2] = (bad[2][0], np.zeros((4, 4, 3), np.uint8))
    bag2 = write_session_bag(tmp_path / "bad.mcap", "mcap-file", bad, session["limb"][:8], cfg, image="png")
    replay_session(bag2, session["config"], tmp_path / "out2", progress=False, report=False)
    rows = _rows(tmp_path / "out2" / "frames.csv")
    assert len(rows) == 8 and rows[2]["status"] == "bad_frame" and rows[3]["status"] == "ok"


@pytest.mark.parametrize("change,says", [
    ({"wrench": {"load": "force.w"}}, "replay.wrench.load"),
    ({"wheel_speed": {"sign": 2}}, "replay.wheel_speed.sign"),
    ({"chain": {"window": 0}}, "replay.chain.window"),
    ({"carriage": {"axiz": "x"}}, "replay.carriage.axiz"),
    ({"join_tolerance_s": -1}, "replay.join_tolerance_s"),
])
def test_a_bad_replay_key_is_one_line_naming_it(change, says):
    with pytest.raises(ConfigError, match=says.replace(".", r"\.")) as err:
        replay_config_from_dict(change, "cfg.yaml")
    assert "\n" not in str(err.value) and str(err.value).startswith("cfg.yaml")


def test_a_configured_topic_the_bag_lacks_is_bad_input_naming_the_key(session, tmp_path):
    data = {**session["config"], "replay": _replay_section(wrench={"topic": "/nope"})}
    with pytest.raises(ReplayError, match=r"replay\.wrench\.topic"):
        replay_session(_bag(session, "mcap-file"), data, tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()  # nothing written before the input is checked


def test_slip_from_speeds_is_the_projects_definition_on_both_branches():
    from terramech.equations import wong_slip

    r = 0.08
    assert slip_from_speeds(0.03, 0.03 / (0.75 * r), r) == pytest.approx(0.25)  # driving: 1 - v / (omega R)
    assert slip_from_speeds(0.04, 0.03 / r, r) == pytest.approx(0.03 / 0.04 - 1.0)  # skid: omega R / v - 1
    assert slip_from_speeds(0.03, 0.03 / r, r) == 0.0
    s = slip_from_speeds(np.array([0.03, 0.05, 0.01]), np.array([0.5, 0.5, 0.5]), r)
    np.testing.assert_allclose(1.0 - wong_slip(s, np), np.array([0.03, 0.05, 0.01]) / (0.5 * r))  # v / (omega R)
    assert all(math.isnan(slip_from_speeds(v, w, r)) for v, w in ((0.0, 0.0), (-0.01, 1.0), (0.01, -1.0),
                                                                   (np.nan, 1.0)))
    assert slip_from_speeds(0.0, 1.0, r) == 1.0 and slip_from_speeds(0.03, 0.0, r) == -1.0


def _cli(argv):
    parser = argparse.ArgumentParser(prog="wheelsink")
    sub = parser.add_subparsers(dest="command", required=True)
    assert replay_cli.add_parser(sub).prog.endswith(replay_cli.NAME)
    return replay_cli.run(parser.parse_args(argv))


def test_the_command_writes_the_outputs_and_refuses_an_out_that_is_an_input(session, tmp_path, capsys):
    cfg = tmp_path / "cfg.yaml"
    import yaml

    cfg.write_text(yaml.safe_dump(session["config"]))
    assert load_replay_config(cfg).replay.wrench_topic == "/probe/ft"
    bag = _bag(session, "mcap-file")
    out = tmp_path / "out"
    assert _cli(["replay", str(bag), "--config", str(cfg), "--out", str(out), "--no-progress", "--no-report",
                 "--max-frames", "12"]) == 0
    assert len(_rows(out / "frames.csv")) == 12 and (out / "results.mcap").is_file()
    capsys.readouterr()
    assert _cli(["replay", str(bag), "--config", str(cfg), "--out", str(cfg.parent / "cfg.yaml")]) == 2
    assert _cli(["replay", str(tmp_path / "missing.bag"), "--config", str(cfg), "--out", str(tmp_path / "o2")]) == 2
    cfg_bad = tmp_path / "bad.yaml"
    cfg_bad.write_bytes(b"wheel: {radius_m: 0.08}\nreplay: {rate_hz: \xff}\n")
    assert _cli(["replay", str(bag), "--config", str(cfg_bad), "--out", str(tmp_path / "o3")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("wheelsink: error: ") for line in err)
    assert "is an input" in err[0] and "missing.bag" in err[1] and "UTF-8" in err[2]


@pytest.mark.parametrize("how", ["sigint", "sigterm"])
def test_an_interrupted_replay_keeps_valid_partial_outputs_and_says_where(session, tmp_path, capsys, monkeypatch,
                                                                         how):
    from planner.onboard import OnboardChain

    step, count = OnboardChain.step, {"n": 0}

    def interrupting(self, *args, **kwargs):
        count["n"] += 1
        if count["n"] == 11:
            if how == "sigterm":
                os.kill(os.getpid(), signal.SIGTERM)  # the command's handler turns it into an interrupt
            else:
                raise KeyboardInterrupt
        return step(self, *args, **kwargs)

    monkeypatch.setattr(OnboardChain, "step", interrupting)
    import yaml

    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(yaml.safe_dump(session["config"]))
    out = tmp_path / "out"
    assert _cli(["replay", str(_bag(session, "mcap-file")), "--config", str(cfg), "--out", str(out),
                 "--no-progress", "--no-report"]) == 130
    err = capsys.readouterr().err
    assert f"interrupted after 10 of {N_FRAMES} frames" in err
    assert len(_rows(out / "frames.csv")) == 10
    assert json.loads((out / "summary.json").read_text())["run"]["interrupted"] is True
    assert len(_read(out / "results.mcap")["/wheelsink/measurement"]) == 10
    assert signal.getsignal(signal.SIGTERM) is not replay_cli._terminated


def test_the_replay_module_chain_imports_no_pybullet():
    import subprocess
    import sys

    # the modules replay_session loads as it runs (its imports are inside the functions)
    code = ("import sys, planner.replay, wheelsink.cli.replay, planner.ros_messages, planner.session_bag, "
            "planner.onboard, planner.map, planner.setpoint, planner.passability, wheelsink.bags, wheelsink.detector, "
            "wheelsink.pipeline, terramech.estimate, terramech.priors, terramech.segments, planner.report, tqdm, "
            "rosbags.highlevel, rosbags.rosbag2; planner.ros_messages.typestore(); "
            "print('pybullet' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_setup_from_dict_rejects_a_non_mapping():
    with pytest.raises(ConfigError, match="expected a mapping"):
        setup_from_dict(["not", "a", "mapping"], "cfg.yaml")


def test_a_bag_of_a_closed_loop_run_replays_to_the_runs_estimates_and_verdicts(tmp_path, monkeypatch):
    """sim.run_loop on a 4 s scenario (about 8 s), its rendered frames and limb samples (taken
    where the loop hands them to the chain) written to a bag, replayed: the run's estimates,
    P(go), verdicts and setpoints."""
    pytest.importorskip("pybullet")
    import yaml

    from planner.onboard import OnboardChain
    from sim.loop import run_loop
    from sim.scenario import default_scenario_path

    data = yaml.safe_load(default_scenario_path().read_text())
    data["drive"]["duration_s"] = 4.0
    scenario = tmp_path / "short.yaml"
    scenario.write_text(yaml.safe_dump(data))
    seen = []
    step = OnboardChain.step

    def recording(self, limb, *, frame=None, measurement=None):
        out = step(self, limb, frame=frame, measurement=measurement)
        seen.append((limb, frame.copy(), out, self.detector.config))
        return out

    monkeypatch.setattr(OnboardChain, "step", recording)
    run = run_loop(scenario, n_overlays=0)
    monkeypatch.undo()
    assert len(seen) == 40 and seen[0][0].time_s > 0
    speed = data["drive"]["carriage_speed_m_s"]
    radius = 0.08
    limb = [{"time_s": s.time_s, "load_n": s.load_n, "drawbar_pull_n": s.drawbar_pull_n, "torque_nm": s.torque_nm,
             "x_m": s.x_m, "carriage_speed_m_s": speed, "wheel_speed_rad_s": speed / ((1.0 - s.slip) * radius)}
            for s, *_ in seen]
    replay = _replay_section(chain={"prior": data["drive"]["prior"], "window": 100, "solve_every": 5,
                                    "assess_every": 5, "setpoint": {
                                        "excitation": data["drive"]["excitation"],
                                        "step_fraction": data["drive"]["load_step_fraction"],
                                        "initial_force_n": data["drive"]["normal_load_n"]}})
    config = {**_plain(seen[0][3].raw), "replay": replay}
    bag = write_session_bag(tmp_path / "run", "sqlite3", [(s.time_s, f) for s, f, *_ in seen], limb,
                            replay_config_from_dict(replay), image="raw")
    summary = replay_session(bag, config, tmp_path / "out", progress=False, report=False)
    msgs = _read(tmp_path / "out" / "results.mcap")
    steps = [out for _, _, out, _ in seen]
    solved = [s.estimate for s in steps if s.solved and s.estimate is not None]
    assert len(solved) == len(run.estimates["time_s"]) == len(msgs["/wheelsink/estimate"]) >= 5
    for (_, m), e in zip(msgs["/wheelsink/estimate"], solved):
        # solver tolerance in the posterior's own units: the stamps (ns) and the slip (from v and
        # omega) reach the chain rounded in the last bits, which moves flat directions by ~1e-5
        std = np.sqrt(np.diag(np.asarray(e.est_covariance)))
        assert np.max(np.abs(m.est_values - e.est_values) / std) < 1e-3
        np.testing.assert_allclose(m.est_covariance, np.asarray(e.est_covariance).ravel(), rtol=1e-3,
                                   atol=1e-6 * np.abs(e.est_covariance).max())
    rows = _rows(tmp_path / "out" / "frames.csv")
    np.testing.assert_allclose([float(r["p_go"]) if r["p_go"] else np.nan for r in rows], run.frames["p_go"],
                               rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose([float(r["setpoint_n"]) for r in rows], run.frames["setpoint_n"], rtol=1e-4)
    assert [r["verdict"] for r in rows] == [s.assessment.verdict.name if s.assessment else "UNKNOWN" for s in steps]
    # the run ends on its first patch in one soil segment: the run's verdict there is the replay's last
    assert summary.segments == len(run.segments) == 1
    assert run.summary["patches"][0]["verdict_estimate"] == summary.verdict == "GO"


def test_carriage_and_wheel_joints_of_one_joint_state_topic(session, tmp_path):
    """Carriage speed and position from a prismatic joint of the wheel's JointState topic, the
    wheel joint counting backwards (sign -1) and the load on +torque.x: the readings come back."""
    section = _replay_section(carriage={"topic": "/probe/joint_states", "joint": "carriage", "sign": -1},
                              wrench={"topic": "/probe/ft", "load": "torque.x", "drawbar_pull": None, "torque": None})
    cfg = replay_config_from_dict(section)
    bag = write_session_bag(tmp_path / "joints", "mcap", session["frames"][:6], session["limb"][:6], cfg)
    replay_session(bag, {**session["config"], "replay": section}, tmp_path / "out", progress=False, report=False)
    rows = _rows(tmp_path / "out" / "frames.csv")
    for r, s in zip(rows, session["limb"][:6]):
        assert r["limb_status"] == "ok" and float(r["x_m"] or 0.0) == pytest.approx(s["x_m"], abs=1e-9)
        assert float(r["carriage_speed_m_s"]) == pytest.approx(SPEED_M_S)
        assert float(r["slip"]) == pytest.approx(s["slip"], abs=1e-6)
        assert float(r["load_n"]) == pytest.approx(s["load_n"], rel=1e-5) and r["drawbar_pull_n"] == ""
