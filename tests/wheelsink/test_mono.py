"""The mono boundary cue (wheelsink.mono): features against closed forms, the cue's choice and
config key, grey frames measured against generated truth, the colour path unchanged."""
from dataclasses import replace

import cv2
import numpy as np
import pytest

from wheelsink import mono, synth
from wheelsink.config import ConfigError, config_from_dict, load_config
from wheelsink.detector import Detector
from wheelsink.evaluate import config_for_camera


def _t(tem):
    return mono.TEXTURE_SCALE * np.log(tem + mono.NOISE_FLOOR) + mono.TEXTURE_OFFSET


def test_features_closed_forms():
    # correlation of a horizontal ramp A x with E5 is A sum_k E5[k] (k - 2) = 8 A, with S5 zero,
    # and L5 sums to one: TEM_E = 8 |A|, TEM_S = 0, away from the borders
    x = np.arange(64, dtype=np.float32)
    A = 1.5
    f = mono.texture_features(np.tile(20 + A * x, (40, 1)))[10:30, 10:50]
    assert np.allclose(f[..., 0], (20 + A * x)[10:50], atol=1e-4)
    assert np.allclose(f[..., 1], _t(8 * A), atol=1e-3)
    assert np.allclose(f[..., 2], _t(0.0), atol=1e-3)
    # a horizontal step (the soil line along the image rows) is no texture to either mask
    step = np.where(np.arange(40)[:, None] < 20, 200.0, 60.0) * np.ones((1, 64))
    g = mono.texture_features(step)
    assert np.allclose(g[..., 1:], _t(0.0), atol=1e-3)
    # the same step along the columns is: the masks see it wherever their window holds it
    h = mono.texture_features(step.T)
    assert h[:, 18:22, 1].min() > _t(0.0) + 50


def test_patch_features_match_the_tile():
    # the scattered-sample path (per-pixel patches) against the dense tile, at integer pixels
    rng = np.random.default_rng(3)
    grey = np.clip(rng.normal(120, 25, (80, 90)), 0, 255).astype(np.uint8)
    cue = mono.BoundaryCue("mono")
    cue.begin(grey)
    u = rng.integers(10, 80, 50).astype(np.float32)
    v = rng.integers(10, 70, 50).astype(np.float32)
    tile = mono.texture_features(grey)
    assert np.allclose(cue._patch_features(u, v), tile[v.astype(int), u.astype(int)], atol=2e-3)


def test_is_mono():
    rng = np.random.default_rng(0)
    colour = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    grey = cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY)
    assert mono.is_mono(grey) and mono.is_mono(cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR))
    assert not mono.is_mono(colour)
    # a grey frame through JPEG keeps its channels within a grey level or two
    _, buf = cv2.imencode(".jpg", cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR), [cv2.IMWRITE_JPEG_QUALITY, 60])
    assert mono.is_mono(cv2.imdecode(buf, cv2.IMREAD_COLOR))


def test_config_key():
    assert load_config().detection.boundary_cue == "auto"
    base = {"wheel": {"radius_m": 0.08}, "camera": {"homography": {"matrix": np.eye(3).tolist(),
                                                                    "view_size_px": [860, 860]}},
            "detection": {"radius_px": [350, 400]}}
    for v in mono.CUES:
        d = dict(base, detection={"radius_px": [350, 400], "boundary_cue": v})
        assert config_from_dict(d).detection.boundary_cue == v
    with pytest.raises(ConfigError) as e:
        config_from_dict(dict(base, detection={"radius_px": [350, 400], "boundary_cue": "grey"}))
    msg = str(e.value)
    assert "detection.boundary_cue" in msg and "\n" not in msg and "colour" in msg
    with pytest.raises(ValueError, match="boundary_cue"):
        mono.BoundaryCue("grey")


@pytest.fixture(scope="module")
def colour_frames(demo_camera, rolling):
    return synth.make_dataset(4, 7, camera="mixed"), demo_camera, rolling[0][:6], rolling[1][:6]


def _measure_all(cue, colour_frames):
    cold, cam, stream, _ = colour_frames
    out = [Detector(config_for_camera(c, parallel=False, boundary_cue=cue)).measure(f) for f, _, c in cold]
    det = Detector(config_for_camera(cam, parallel=False, boundary_cue=cue))
    return out + [det.measure(f) for f in stream]


def test_colour_frames_take_the_colour_path_bit_for_bit(colour_frames):
    """On colour frames ``auto`` is the colour cue exactly (cold and tracked), and right."""
    auto, colour = _measure_all("auto", colour_frames), _measure_all("colour", colour_frames)
    fields = ("status", "tracking", "sinkage_m", "entry_angle_rad", "departure_angle_rad", "sinkage_std_m",
              "entry_angle_std_rad", "quality")
    for a, c in zip(auto, colour):
        assert all(getattr(a, k) == getattr(c, k) for k in fields), (a, c)
    truths = [t for _, t, _ in colour_frames[0]] + list(colour_frames[3])
    assert [m.tracking for m in auto[4:]] == [False] + [True] * 5
    for m, t in zip(auto, truths):
        assert m.status == "ok" and abs(m.sinkage_m - t.sinkage_m) <= max(0.01 * t.sinkage_m, 3 * m.sinkage_std_m)


@pytest.fixture(scope="module")
def grey_scenes():
    """Four in-contact scenes, 6-36 % of R, identity and oblique cameras, with photometric
    effects; and each one again with face and sticker painted at the soil's luma."""
    rng = np.random.default_rng(5)
    out = []
    for _ in range(4):
        sc = synth.random_scene(rng, sinkage_frac=(0.06, 0.36), jpeg_prob=0.0)
        cam = synth._scene_camera("mixed", rng, (860, 860))
        luma = synth._luma_bgr(sc.soil_bgr)
        out.append((sc, replace(sc, face_grey=luma, sticker_grey=luma), cam))
    return out


def _measure(frame, cam, cue="auto"):
    return Detector(config_for_camera(cam, parallel=False, boundary_cue=cue)).measure(frame)


def test_grey_frames_measured(grey_scenes):
    # about nine grey frames in ten are measured; every one measured is right within its sigma
    n_ok = 0
    for sc, _, cam in grey_scenes:
        frame, truth = synth.render(sc, cam)
        grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)  # (H, W): as cv2.IMREAD_GRAYSCALE reads
        m2 = _measure(grey, cam)
        m3 = _measure(cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR), cam)
        # one channel or three equal ones: the same frame
        assert (m3.status, m3.sinkage_m) == (m2.status, m2.sinkage_m) or np.isnan(m2.sinkage_m)
        if not m2.ok:
            continue
        n_ok += 1
        assert abs(m2.sinkage_m - truth.sinkage_m) <= max(3 * m2.sinkage_std_m, 0.3e-3)
    assert n_ok >= 3


def test_soil_and_paint_of_one_intensity(grey_scenes):
    # the face as bright as the soil: texture tells them apart where one grey level cannot
    good = {"auto": 0, "colour": 0}
    for _, sc, cam in grey_scenes:
        frame, truth = synth.render(sc, cam)
        grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        for cue in good:
            m = _measure(grey, cam, cue)
            if m.ok and abs(m.sinkage_m - truth.sinkage_m) <= max(3 * m.sinkage_std_m, 0.3e-3):
                good[cue] += 1
            if cue == "auto" and m.ok:
                assert abs(m.sinkage_m - truth.sinkage_m) <= max(3 * m.sinkage_std_m, 0.3e-3)
    # about six such frames in ten are measured (the colour model on grey: fewer, and wrong more)
    assert good["auto"] >= 2 and good["auto"] > good["colour"]


def test_grey_stream_tracks(demo_camera, rolling):
    # a limb camera's grey stream (conftest ``rolling``: z 10-35 % of R): cold once, then tracked
    frames, truths = rolling[0][:12], rolling[1][:12]
    det = Detector(config_for_camera(demo_camera, parallel=False))
    ms = [det.measure(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY)) for f in frames]
    assert all(m.ok for m in ms), [m.reason for m in ms if not m.ok]
    assert sum(m.tracking for m in ms) >= 10
    for m, t in zip(ms, truths):
        assert abs(m.sinkage_m - t.sinkage_m) <= max(3 * m.sinkage_std_m, 0.3e-3)


def test_bad_single_channel_frames():
    det = Detector(load_config())
    m = det.measure(np.zeros((960, 1280), np.float32))
    assert m.status == "bad_frame" and "dtype" in m.reason
    m = det.measure(np.zeros((960, 1280), np.uint8))
    assert m.status == "bad_frame" and "black" in m.reason


def test_soil_meeting_the_face_band_of_its_grey():
    """At z 5-6 mm the soil meets the face band between the sticker outline and the rim band;
    painted at the soil's luma, a grey frame reads that band as soil, and the column scan ran on
    to the outline, a concentric edge (1.1-1.3 mm too deep at 5-6 sigma on two of these six
    frames). Boundary points on the face's own edges are left out: every frame measured is
    right within its sigma, the others are refused."""
    rng = np.random.default_rng(5)
    n_ok = 0
    for _ in range(6):
        sc = synth.random_scene(rng, sinkage_frac=(0.1, 0.1), jpeg_prob=0.0, out_of_contact_prob=0.0,
                                out_of_view_prob=0.0)
        cam = synth._scene_camera("mixed", rng, (860, 860))
        band = 0.5 * (sc.sticker_frac + 1 - sc.rim_width_frac)  # the face band's middle, fraction of r
        sc = replace(sc, face_grey=synth._luma_bgr(sc.soil_bgr), sinkage_px=sc.radius_px * (1 - band))
        frame, truth = synth.render(sc, cam)
        m = _measure(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY), cam)
        if m.ok:
            n_ok += 1
            assert abs(m.sinkage_m - truth.sinkage_m) <= max(3 * m.sinkage_std_m, 0.3e-3), (m, truth.sinkage_m)
        else:
            assert m.status in ("implausible", "no_boundary"), m
    assert n_ok >= 3
