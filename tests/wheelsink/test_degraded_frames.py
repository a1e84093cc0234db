"""The detector on degraded frames: plausibility refusals, the quality figures, and a
sigma that grows with the frame's trouble, against the generator's truth."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from wheelsink import Detector, synth
from wheelsink.detector import MAX_CLIPPED_SHARE, _edge_width
from wheelsink.evaluate import (
    WRONG_ANGLE_RAD,
    WRONG_Z_M,
    config_for_camera,
    evaluate_degraded,
    is_wrong,
    summarise_degraded,
)
from wheelsink.types import STATUSES, FrameQuality
from wheelsink.uncertainty import SHARP_WIDTH_PX, measurement_std, trouble_px
from wheelsink.wcp import motion_blur_px


def _scene(seed, sinkage_frac=0.2, **kw):
    rng = np.random.default_rng(seed)
    sc = synth.random_scene(rng, sinkage_frac=(sinkage_frac, sinkage_frac), tilt_deg=(-5, 5), jpeg_prob=0.0)
    return replace(sc, **kw)


def _measure(frame, **cfg):
    return Detector(config_for_camera(synth.identity_camera(), parallel=False, **cfg)).measure(frame)


def _not_wrong(d, m):
    """(dz m, dtheta1 rad) of an ok measurement against its scene's truth, asserted within
    max(3 sigma, 0.3 mm) and max(3 sigma, 1 deg) (issue 16's "wrong")."""
    dz = m.sinkage_m - d.truth.sinkage_m
    dth1 = math.atan2(math.sin(m.entry_angle_rad - d.truth.entry_angle_rad),
                      math.cos(m.entry_angle_rad - d.truth.entry_angle_rad))
    assert abs(dz) <= max(3 * m.sinkage_std_m, WRONG_Z_M), (d.kind, dz, m.sinkage_std_m)
    assert abs(dth1) <= max(3 * m.entry_angle_std_rad, WRONG_ANGLE_RAD)
    return dz, dth1


@pytest.fixture(scope="module")
def degraded_set():
    """Seed 1, 4 scenes x 12 kinds: the seed the limits and gains were set on (a regression
    guard; the held-out seeds' figures are in the bench table)."""
    data = synth.make_degraded_dataset(4, 1)
    return data, evaluate_degraded(data, config_kwargs=dict(parallel=False))


def test_no_confident_wrong_row_and_most_still_measured(degraded_set):
    _, recs = degraded_set
    summary = {s.kind: s for s in summarise_degraded(recs)}
    wrong = [(r.kind, r.sinkage_err_m, r.sinkage_std_m) for r in recs if is_wrong(r)]
    assert not wrong
    assert summary["all degraded"].measured_share >= 0.6
    assert summary["clean"].ok == summary["clean"].frames
    for r in recs:
        assert r.status in STATUSES
        assert r.status == "ok" or r.reason


def test_the_gross_errors_are_refused(degraded_set):
    # before: an over-exposed frame ok at 36.7 mm too deep, a grey one at 36.1 mm; every ok row
    # now lies within a millimetre
    _, recs = degraded_set
    for r in recs:
        if r.status == "ok":
            assert abs(r.sinkage_err_m) < 1e-3, (r.kind, r.sinkage_err_m)
    # (grey frames are measured with the mono cue since wheelsink.mono; the contrast refusal has its own test)
    refused = [r for r in recs if r.kind == "overexposed" and r.status == "bad_frame"]
    assert any("clipped" in r.reason for r in refused)


def test_sigma_grows_with_blur():
    # defocus moves the edges by a pixel or more (a bias the residuals do not show): sigma must
    # follow, and the errors stay within 3 of it
    frame, truth = synth.render(_scene(3, 0.2))
    clean = _measure(frame)
    blurred = _measure(synth.degrade(frame, "defocus"))
    assert clean.ok and blurred.ok
    assert blurred.quality.boundary_width_px > clean.quality.boundary_width_px + 3
    assert blurred.quality.rim_width_px > SHARP_WIDTH_PX
    assert blurred.sinkage_std_m > 2 * clean.sinkage_std_m
    assert abs(blurred.sinkage_m - truth.sinkage_m) <= 3 * blurred.sinkage_std_m


def test_overexposed_frame_with_both_sides_clipped_is_a_bad_frame():
    # gain x3 clips the face and the soil at the boundary: the colour edge found there is where
    # the clipping ends, not where the soil begins
    frame, truth = synth.render(_scene(11, 0.3, soil_bgr=(150.0, 170.0, 185.0), sticker_grey=240.0, rim_grey=170.0,
                                       face_grey=130.0, gain=1.0, offset=0.0))
    m = _measure(synth.degrade(frame, "overexposed"))
    if m.ok:
        assert abs(m.sinkage_m - truth.sinkage_m) <= max(3 * m.sinkage_std_m, WRONG_Z_M)
    else:
        assert m.status in ("bad_frame", "no_wheel", "no_boundary", "implausible") and m.reason
    if m.quality is not None and min(m.quality.clipped_face, m.quality.clipped_soil) > MAX_CLIPPED_SHARE:
        assert m.status == "bad_frame" and "clipped" in m.reason


def test_refusals_by_quality_and_geometry():
    det = Detector(config_for_camera(synth.identity_camera(), parallel=False, max_sinkage_frac=0.5))
    frame, _ = synth.render(_scene(5, 0.2))
    m = det.measure(frame)
    assert m.ok and m.quality is not None
    circle = replace(synth_circle(m))
    good = m.quality
    assert det._refusal(m.sinkage_m, m.entry_angle_rad, circle, good, tracking=True) is None
    st, why = det._refusal(m.sinkage_m, m.entry_angle_rad, circle, replace(good, clipped_face=0.9, clipped_soil=0.8),
                           tracking=True)
    assert st == "bad_frame" and "clipped" in why
    st, why = det._refusal(m.sinkage_m, m.entry_angle_rad, circle, replace(good, clipped_rim=0.95), tracking=True)
    assert st == "bad_frame" and "rim band" in why
    st, why = det._refusal(m.sinkage_m, m.entry_angle_rad, circle, replace(good, boundary_contrast=3.5,
                                                                            boundary_noise=3.9), tracking=True)
    assert st == "bad_frame" and "contrast" in why
    st, why = det._refusal(0.045, m.entry_angle_rad, circle, good, tracking=True)  # 0.56 R > 0.5 R
    assert st == "implausible" and "max_sinkage_frac" in why
    st, why = det._refusal(m.sinkage_m, math.radians(95), circle, good, tracking=True)
    assert st == "implausible" and "90 deg" in why
    # a shallow frame without a soil band in view: contrast unknown, nothing refuted
    assert det._refusal(m.sinkage_m, m.entry_angle_rad, circle, FrameQuality(), tracking=True) is None


def synth_circle(m):
    from wheelsink.types import CircleFit

    return CircleFit(center_px=m.center_px, radius_px=m.radius_px, residual_px=m.rim_residual_px)


def test_a_jump_from_the_previous_frame_is_refused_then_reacquired():
    # the camera is fixed to the limb: a cold search that finds the wheel 30 px from the last
    # measured frame's circle is refused, three times in a row, then taken as the new position
    sc = _scene(8, 0.2)
    det = Detector(config_for_camera(synth.identity_camera(), parallel=False), camera_on_limb=True)
    f0, _ = synth.render(sc)
    assert det.measure(f0).ok
    moved = replace(sc, center_px=(sc.center_px[0] + 30.0, sc.center_px[1]))
    f1, t1 = synth.render(moved)
    out = [det.measure(f1) for _ in range(3)]
    assert [m.status for m in out[:2]] == ["implausible", "implausible"]
    assert "previous frame" in out[0].reason
    assert out[2].ok and out[2].sinkage_m == pytest.approx(t1.sinkage_m, abs=2e-4)
    det.reset()  # a reset forgets the previous circle
    assert det.measure(f0).ok
    # a folder of unrelated frames (the default): no comparison with the frame before
    free = Detector(config_for_camera(synth.identity_camera(), parallel=False))
    assert free.measure(f0).ok and free.measure(f1).ok


def test_an_inner_ring_taken_for_the_rim_is_refused(monkeypatch):
    # motion blur along the travel smears the rim's sides; without the blur-matched rays the cold
    # search fitted the sticker edge (0.92 r) and came out 4-6 mm shallow, ok. The sharp rim above
    # the fit refutes it (the check stays for whatever else makes an inner ring win)
    monkeypatch.setattr(Detector, "_motion_blur", lambda self, gray, center: 0.0)
    data = synth.make_degraded_dataset(8, 2, kinds=("motion_blur",))
    refused = 0
    for d in data:
        m = Detector(config_for_camera(d.camera, parallel=False)).measure(d.frame)
        if m.ok:
            assert abs(m.sinkage_m - d.truth.sinkage_m) <= max(3 * m.sinkage_std_m, WRONG_Z_M)
        refused += "inner ring" in m.reason
    assert refused >= 2


@pytest.fixture(scope="module")
def blur_scenes():
    """Seed 2's 8 degraded-set scenes (identity and oblique cameras, z 3-45 % of R), clean."""
    return synth.make_degraded_dataset(8, 2, kinds=("clean",))


@pytest.mark.parametrize("length_px, least_measured", [(5.0, 8), (10.0, 8), (15.0, 7)])
def test_motion_blur_along_the_travel_is_measured(blur_scenes, length_px, least_measured):
    # a box blur along the travel of 5-15 camera px: measured against the generator's truth, each
    # ok row within max(3 sigma, 0.3 mm) in z and max(3 sigma, 1 deg) in theta1, and the blur
    # read from the frame (identity camera: view px = camera px)
    measured = 0
    for d in blur_scenes:
        direction = synth.camera_travel_direction(d.camera, d.truth.center_px)
        frame = synth.degrade(d.frame, "motion_blur", length_px / synth.MOTION_BLUR_PX, direction=direction)
        m = Detector(config_for_camera(d.camera, parallel=False)).measure(frame)
        if not m.ok:
            continue
        measured += 1
        assert abs(m.sinkage_m - d.truth.sinkage_m) <= max(3 * m.sinkage_std_m, WRONG_Z_M)
        dth1 = math.atan2(math.sin(m.entry_angle_rad - d.truth.entry_angle_rad),
                          math.cos(m.entry_angle_rad - d.truth.entry_angle_rad))
        assert abs(dth1) <= max(3 * m.entry_angle_std_rad, WRONG_ANGLE_RAD)
        if d.camera.is_identity and length_px >= 10:
            # less the sharp frame's own 3-4 px across the travel, in quadrature: 9.5 for 10
            assert m.quality.motion_blur_px == pytest.approx(length_px, abs=1.0)
    assert measured >= least_measured


def test_motion_blur_length_of_a_box_blurred_scene():
    # independent truth: random steps blurred by a box of known length along x (and not along y)
    rng = np.random.default_rng(4)
    edges = np.cumsum(rng.uniform(6, 40, 60))
    x = np.arange(0, edges[-1])
    levels = rng.uniform(40, 200, edges.size + 1)
    line = levels[np.searchsorted(edges, x)]
    lines = np.stack([np.roll(line, 37 * k) for k in range(8)]) + rng.normal(0, 2.0, (8, x.size))
    assert motion_blur_px(lines) == 0.0  # sharp steps and noise: no blur
    for length in (5, 9, 16):
        box = np.ones(length) / length
        blurred = np.stack([np.convolve(r, box, mode="same") for r in lines])
        assert motion_blur_px(blurred) == pytest.approx(length, abs=0.6)


@pytest.mark.parametrize("length", [1.0, 4.0, 9.0])
def test_edge_width_of_a_box_ramp(length):
    # a step blurred by a box of length L: a linear ramp L long, read as L
    x = np.arange(-10, 10.01, 0.5)
    rng = np.random.default_rng(0)
    shifts = rng.uniform(-1.5, 1.5, 12)  # rough soil: each column's edge a little off
    t = np.clip(0.5 - (x[:, None] - shifts[None, :]) / length, 0, 1)
    # re-sampling the 0.5 px samples at each column's crossing rounds the ramp's kinks: +0.2 px
    # at L = 1, nothing beyond two samples
    assert _edge_width(t, 0.5, 20) == pytest.approx(length, abs=0.25)
    t[-6:, :4] = np.nan  # past the rim
    assert _edge_width(t, 0.5, 20) == pytest.approx(length, abs=0.25)


def test_trouble_term():
    assert trouble_px() == 0.0
    assert trouble_px(SHARP_WIDTH_PX, SHARP_WIDTH_PX, 0.5) == 0.0  # a sharp, straight frame
    assert trouble_px(float("nan"), None, float("nan")) == 0.0
    a, b = trouble_px(8.0, 3.0), trouble_px(10.0, 3.0)
    assert 0 < a < b
    assert trouble_px(None, None, 3.0) > trouble_px(None, None, 2.0) > 0
    # a bow within the line's own scatter is rough soil's: less trouble than the same bow on a smooth edge
    assert trouble_px(None, None, 3.0, line_residual_px=2.0) < trouble_px(None, None, 3.0, line_residual_px=0.2)
    base = dict(radius_px=380.0, line_residual_px=0.5, boundary_points=100, rim_residual_px=0.1, rim_points=150,
                entry_angle_rad=0.6, departure_angle_rad=0.4, wheel_radius_m=0.08)
    s0 = measurement_std(**base)
    s1 = measurement_std(**base, boundary_width_px=9.0, rim_width_px=8.0, boundary_sag_px=3.0)
    assert all(b > a for a, b in zip(s0, s1))
    # the trouble adds in quadrature to the offset error, px -> m by R / r
    t = trouble_px(9.0, 8.0, 3.0, line_residual_px=0.5) * 0.08 / 380.0
    assert s1[0] == pytest.approx(math.hypot(s0[0], t), rel=1e-9)


def test_motion_and_jpeg_trouble_terms():
    from wheelsink.uncertainty import BLOCKINESS_FREE, JPEG_GAIN, MOTION_GAIN

    # with the rays matched to a motion blur, its length replaces the rim width it widened
    assert trouble_px(None, 9.0, None, motion_blur_px=15.0) == pytest.approx(MOTION_GAIN * 15.0)
    assert trouble_px(None, 9.0, None, motion_blur_px=0.0) == pytest.approx(trouble_px(None, 9.0, None))
    # blocking up to BLOCKINESS_FREE adds nothing; beyond it JPEG_GAIN times the edge's scatter,
    # saturating, whatever the camera pixel
    assert trouble_px(blockiness=BLOCKINESS_FREE, line_residual_px=3.0) == 0.0
    coded = trouble_px(blockiness=BLOCKINESS_FREE + 0.5, line_residual_px=3.0, view_px_per_camera_px=1.2)
    assert coded == pytest.approx(JPEG_GAIN * 3.0 * 0.5)
    assert trouble_px(blockiness=BLOCKINESS_FREE + 1.0, line_residual_px=3.0) == trouble_px(
        blockiness=BLOCKINESS_FREE + 7.0, line_residual_px=3.0)
    # a smooth coded edge: little trouble, a scattered one: more
    assert trouble_px(blockiness=5.0, line_residual_px=0.4) < trouble_px(blockiness=5.0, line_residual_px=4.0)


def test_sigma_is_honest_on_coded_and_defocused_frames():
    # independent truth: the generator's sinkage and entry angle of seed 0's 8 scenes (a tuning
    # seed) at JPEG quality 12 and under a 5 px disc defocus. Before the JPEG term followed the
    # edge's scatter and the blur gain was refitted on these kinds, RMS e / sigma 0.62 / 0.57:
    # sigma 3-10x the error on the smooth coded edges, 2x on the defocused ones
    data = synth.make_degraded_dataset(8, 0, kinds=("jpeg", "defocus"))
    nz, n1 = [], []
    for d in data:
        m = Detector(config_for_camera(d.camera, parallel=False)).measure(d.frame)
        if not m.ok:
            continue
        dz, dth1 = _not_wrong(d, m)
        nz.append(dz / m.sinkage_std_m)
        n1.append(dth1 / m.entry_angle_std_rad)
    assert len(nz) >= 14
    for v in (nz, n1):
        assert 0.8 <= float(np.sqrt(np.mean(np.square(v)))) <= 1.25


def test_blockiness_reads_the_jpeg_grid():
    # independent truth: the same frame encoded at quality 12 (8 px blocks from the frame's
    # origin) against never encoded
    frame, truth = synth.render(_scene(4, 0.25))
    det = Detector(config_for_camera(synth.identity_camera(), parallel=False))
    at = (truth.center_px[0], truth.center_px[1] + 0.75 * truth.radius_px)
    assert det._blockiness(frame, at) < 1.2
    assert det._blockiness(synth.degrade(frame, "jpeg"), at) > 2.0
    m = det.measure(synth.degrade(frame, "jpeg"))
    assert m.ok and m.quality.blockiness > 2.0
    assert m.sinkage_std_m > det.measure(frame).sinkage_std_m


@pytest.fixture(scope="module")
def lens_set():
    """Seed 0's 8 scenes (a tuning seed) clean and through the lens the homography does not know."""
    data = synth.make_degraded_dataset(8, 0, kinds=("clean", "lens_distortion"))
    out = []
    for d in data:
        m = Detector(config_for_camera(d.camera, parallel=False)).measure(d.frame)
        out.append((d, m))
    return out


def test_an_unmodelled_lens_distortion_is_read_from_the_frame(lens_set):
    # independent truth: the generator's k1 (synth.LENS_K1) and the scene's true sinkage. The
    # rim and boundary together give k1, and undoing it predicts the sinkage error
    from wheelsink.uncertainty import LENS_SIGNIFICANCE

    flagged = 0
    for d, m in lens_set:
        if not m.ok:
            continue
        q = m.quality
        significant = abs(q.lens_k1) > LENS_SIGNIFICANCE * q.lens_k1_std
        if d.kind == "clean":
            assert not significant, (q.lens_k1, q.lens_k1_std)
            continue
        if not significant:
            continue
        flagged += 1
        assert q.lens_k1 == pytest.approx(synth.LENS_K1, abs=0.05)
        dz = m.sinkage_m - d.truth.sinkage_m
        predicted = -q.lens_shift_px * 0.08 / m.radius_px
        assert predicted == pytest.approx(dz, rel=0.35, abs=0.05e-3)
    assert flagged >= 6


def test_no_lens_distorted_row_is_confidently_wrong(lens_set):
    # before the lens term: scene 5 (oblique camera, 7.9 mm) ok at 0.32 mm shallow with sigma
    # 0.045 mm (7 sigma), its bow 0.2 px
    for d, m in lens_set:
        if not m.ok:
            continue
        _not_wrong(d, m)


def test_lens_term():
    from wheelsink.uncertainty import lens_trouble

    # an insignificant k1 leaves the bow as read and adds nothing
    assert lens_trouble(2.0, 0.02, 0.01, 3.0, 1.5) == (2.0, 0.0)
    # a significant one adds its shift and takes its own bow out of the bow term
    assert lens_trouble(2.0, -0.12, 0.02, 3.0, 1.5) == (pytest.approx(0.5), 3.0)
    assert trouble_px(None, None, 2.0, lens_k1=-0.12, lens_k1_std=0.02, lens_shift_px=-3.0,
                      lens_sag_px=2.0) == pytest.approx(3.0)
    assert trouble_px(None, None, 2.0, lens_k1=float("nan")) == trouble_px(None, None, 2.0)
