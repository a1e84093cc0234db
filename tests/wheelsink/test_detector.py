"""The WTB-WCP detector against generated ground truth."""
import math
from dataclasses import replace

import numpy as np
import pytest

from wheelsink import Detector, synth
from wheelsink.detector import check_frame
from wheelsink.evaluate import config_for_camera, evaluate_method, summarise


@pytest.mark.slow
def test_accuracy_on_generated_frames(accuracy_set):
    errors = evaluate_method("wtb-wcp", accuracy_set)
    s = summarise("wtb-wcp", errors)
    print(s.row())
    assert s.frames >= 200
    # the accuracy targets (README, Benchmarks; the seed paper: <= 3.84 % sinkage error, 3.62 px centre error)
    assert s.mean_abs_sinkage_err_mm <= 0.3
    assert s.mean_center_err_px <= 0.5
    assert s.mean_angle_err_deg <= 0.5
    assert s.false_ok == 0  # never ok out of contact or out of view
    deep = [e for e in errors if e.truth_contact and e.truth_sinkage_m >= 0.008]
    within = [e for e in deep if e.status == "ok" and abs(e.sinkage_err_m) <= 0.01 * e.truth_sinkage_m]
    # the target (README, Benchmarks): <= 1 % on every frame with z >= 8 mm
    assert len(within) == len(deep)
    # contact frames it declines to measure: only shallow ones (z < 1 mm is 0-5 px of soil)
    shallow_ok = [e for e in errors if e.truth_contact and e.truth_sinkage_m >= 0.001]
    assert sum(e.status == "ok" for e in shallow_ok) >= 0.95 * len(shallow_ok)


def test_clean_frame_exact(clean_scene):
    frame, truth = synth.render(clean_scene)
    m = Detector(config_for_camera(synth.identity_camera())).measure(frame)
    assert m.ok, m.reason
    assert m.sinkage_m == pytest.approx(truth.sinkage_m, abs=3e-5)
    assert math.hypot(m.center_px[0] - truth.center_px[0], m.center_px[1] - truth.center_px[1]) < 0.1
    assert m.entry_angle_rad == pytest.approx(truth.entry_angle_rad, abs=math.radians(0.2))
    assert m.departure_angle_rad == pytest.approx(truth.departure_angle_rad, abs=math.radians(0.2))


def test_loose_window_does_not_lock_on_inner_ring(clean_scene):
    # rim band inner edge at 0.94 r = 355 px and the sticker outline at 0.92 r both lie in
    # the paper's loose 350-400 px window
    scene = replace(clean_scene, radius_px=378.0, rim_width_frac=0.06, sticker_frac=0.93)
    frame, truth = synth.render(scene)
    m = Detector(config_for_camera(synth.identity_camera(), radius_px=(340, 410))).measure(frame)
    assert m.ok
    assert m.radius_px == pytest.approx(378.0, abs=0.2)


def test_tracking_is_as_accurate_as_cold_search(rolling, demo_camera):
    frames, truths = rolling
    cfg = config_for_camera(demo_camera)
    track, cold = Detector(cfg), Detector(cfg)
    tracked, err_t, err_c = [], [], []
    for f, t in zip(frames, truths):
        m = track.measure(f)
        cold.reset()
        c = cold.measure(f)
        assert m.ok and c.ok
        tracked.append(m.tracking)
        err_t.append(abs(m.sinkage_m - t.sinkage_m))
        err_c.append(abs(c.sinkage_m - t.sinkage_m))
    assert sum(tracked) >= len(frames) - 2  # the first frame, and at most one fallback
    assert max(err_t) <= 2e-4 and np.mean(err_t) <= 1e-4
    assert np.mean(err_t) <= np.mean(err_c) + 3e-5


def test_tracking_recovers_after_a_jump(rolling, demo_camera):
    # a frame far from the last fit must not be measured from the stale state
    frames, truths = rolling
    det = Detector(config_for_camera(demo_camera))
    first = det.measure(frames[0])
    last = det.measure(frames[-1])
    assert first.ok and last.ok and not last.tracking
    assert last.sinkage_m == pytest.approx(truths[-1].sinkage_m, abs=2e-4)


def test_parallel_and_serial_give_identical_results(rolling, demo_camera):
    a = Detector(config_for_camera(demo_camera, parallel=True))
    b = Detector(config_for_camera(demo_camera, parallel=False))
    for f in rolling[0][:6]:
        ma, mb = a.measure(f), b.measure(f)
        assert (ma.status, ma.sinkage_m, ma.center_px, ma.line) == (mb.status, mb.sinkage_m, mb.center_px, mb.line)


def test_out_of_contact_and_out_of_view_are_never_ok():
    rng = np.random.default_rng(5)
    det = Detector(config_for_camera(synth.identity_camera()))
    n = 0
    for _ in range(12):
        scene = synth.random_scene(rng, out_of_contact_prob=0.5, out_of_view_prob=0.5)
        frame, truth = synth.render(scene)
        if truth.in_view and truth.in_contact:
            continue
        det.reset()
        m = det.measure(frame)
        n += 1
        assert m.status != "ok"
        assert m.status in ("not_in_contact", "no_wheel", "no_boundary")
        assert m.reason
        assert math.isnan(m.sinkage_m)
    assert n >= 6


@pytest.mark.parametrize("frame, reason", [
    (np.zeros((480, 640, 3), np.uint8), "all black"),
    (np.full((480, 640, 3), 255, np.uint8), "saturated"),
    (np.full((480, 640, 3), 128, np.uint8), "no contrast"),
    (np.zeros((480, 640, 2), np.uint8), "expected (H, W, 3)"),
    (np.zeros((480, 640, 4), np.uint8), "expected (H, W, 3)"),
    (np.zeros((480, 640, 3), np.float32), "expected uint8"),
    (None, "not an image array"),
])
def test_bad_frames_are_status_rows(frame, reason):
    det = Detector(config_for_camera(synth.identity_camera()))
    m = det.measure(frame)
    assert m.status == "bad_frame"
    assert reason in m.reason
    assert reason in check_frame(frame)


def test_stream_survives_a_bad_frame(rolling, demo_camera):
    det = Detector(config_for_camera(demo_camera))
    frames = rolling[0]
    out = [det.measure(f) for f in (frames[0], np.zeros((960, 1280, 3), np.uint8), frames[1])]
    assert [m.status for m in out] == ["ok", "bad_frame", "ok"]


def test_same_frame_same_result(rolling, demo_camera):
    a = Detector(config_for_camera(demo_camera)).measure(rolling[0][3])
    b = Detector(config_for_camera(demo_camera)).measure(rolling[0][3])
    assert (a.sinkage_m, a.center_px, a.line) == (b.sinkage_m, b.center_px, b.line)


def test_homography_that_misses_the_frame_is_a_clear_status(rolling):
    frames, _ = rolling
    far = synth.CameraModel(H_cam_to_view=np.array([[1.0, 0, -5000.0], [0, 1.0, 0], [0, 0, 1.0]]),
                            frame_size_px=(1280, 960), view_size_px=(860, 860))
    m = Detector(config_for_camera(far)).measure(frames[0])
    assert m.status == "bad_frame" and "outside this 1280x960 camera frame" in m.reason


@pytest.mark.slow
def test_reported_uncertainty_is_calibrated(accuracy_set):
    # the filter uses these as R: normalised errors must have an RMS near 1 on frames with truth
    u = {"z": [], "t1": [], "t2": []}
    for frame, truth, camera in accuracy_set:
        if not (truth.in_view and truth.in_contact):
            continue
        m = Detector(config_for_camera(camera, parallel=False)).measure(frame)
        if not m.ok:
            continue
        assert m.sinkage_std_m > 0 and m.entry_angle_std_rad > 0 and m.departure_angle_std_rad > 0
        u["z"].append((m.sinkage_m - truth.sinkage_m) / m.sinkage_std_m)
        u["t1"].append((m.entry_angle_rad - truth.entry_angle_rad) / m.entry_angle_std_rad)
        u["t2"].append((m.departure_angle_rad - truth.departure_angle_rad) / m.departure_angle_std_rad)
    for key, values in u.items():
        v = np.asarray(values)
        assert len(v) >= 150
        # 0.74 / 0.82 / 0.67: the bow term fitted on the degraded set (lens distortion) covers the
        # rough-soil frames here conservatively (wheelsink.uncertainty, "Trouble"); 0.71 / 0.82 / 0.70 before
        assert 0.65 <= np.sqrt(np.mean(v ** 2)) <= 1.3, key
        assert np.mean(np.abs(v) < 2) >= 0.9, key
