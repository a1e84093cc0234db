"""The detector's plausibility check (status ``implausible``) against generated ground truth.

A cold search on a shallow soil can take an edge of the wheel-face texture (a concentric ring,
the sticker outline) for the soil boundary: the lines are as straight as a boundary and the
colour model, refreshed from the region below the found line, then agrees with itself. The
check classifies that region against the soil strip below the wheel, which the found line does
not influence; these tests hold it to the generator's truth.
"""
import math
from dataclasses import replace

import numpy as np
import pytest

from terramech.filter import FilteredStream
from terramech.stream import ProbeSample
from wheelsink import Detector, geometry, synth
from wheelsink.evaluate import config_for_camera
from wheelsink.types import STATUSES

R_M = 0.08  # the generator's wheel radius


def _shallow_scene(seed: int, sinkage_px: float):
    """A clean frame at a shallow sinkage (sinkage_px of soil on a 385 px rim)."""
    rng = np.random.default_rng(21)
    scene = synth.random_scene(rng, sinkage_frac=(0.01, 0.01), tilt_deg=(0, 0), photometric=False,
                               roughness=False)
    return replace(scene, sinkage_px=sinkage_px, seed=seed)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("sinkage_px", [6.0, 10.0])
def test_face_edge_on_a_shallow_soil_is_never_ok(seed, sinkage_px):
    # with the sim rig's search depth (0.62 R) the strongest boundary the cold search finds on
    # these frames is the sticker outline near 0.89 R (an 8.8 mm "sinkage" on 1.2-2.1 mm of
    # soil); before the check it came out ok
    frame, truth = synth.render(_shallow_scene(seed, sinkage_px))
    det = Detector(config_for_camera(synth.identity_camera(), max_sinkage_frac=0.62, parallel=False))
    m = det.measure(frame)
    if m.ok:
        assert abs(m.sinkage_m - truth.sinkage_m) <= 0.3e-3, (m.sinkage_m, truth.sinkage_m)
    else:
        assert m.status in STATUSES and m.reason and math.isnan(m.sinkage_m)
    if m.status == "implausible":
        assert "wheel face" in m.reason
        # the refused line is a face edge, millimetres deeper than the true boundary
        z_line = geometry.sinkage_from_fit(m.center_px, m.radius_px, m.line, R_M)
        assert z_line > truth.sinkage_m + 2e-3


def test_the_check_is_what_refuses_the_face_edge():
    # the same frames give at least one implausible status: the check, not luck, holds them
    statuses = []
    for seed in range(4):
        frame, _ = synth.render(_shallow_scene(seed, 6.0))
        det = Detector(config_for_camera(synth.identity_camera(), max_sinkage_frac=0.62, parallel=False))
        statuses.append(det.measure(frame).status)
    assert statuses.count("implausible") >= 3, statuses


@pytest.mark.parametrize("sinkage_frac", [0.03, 0.1, 0.2, 0.3, 0.45, 0.55])
@pytest.mark.parametrize("max_sinkage_frac", [0.62, 0.75])
def test_true_boundaries_stay_ok(sinkage_frac, max_sinkage_frac):
    # a genuine boundary leaves soil below it: never refused, and as accurate as before
    # (test_detector.test_clean_frame_exact's tolerance on the clean generator)
    rng = np.random.default_rng(int(100 * sinkage_frac))
    scene = synth.random_scene(rng, sinkage_frac=(sinkage_frac, sinkage_frac), tilt_deg=(-6, 6),
                               photometric=False, roughness=False)
    frame, truth = synth.render(scene)
    det = Detector(config_for_camera(synth.identity_camera(), max_sinkage_frac=max_sinkage_frac, parallel=False))
    m = det.measure(frame)
    assert m.ok, (m.status, m.reason)
    assert m.sinkage_m == pytest.approx(truth.sinkage_m, abs=max(3e-5, 0.01 * truth.sinkage_m))


def test_rough_and_lit_boundaries_stay_ok():
    # photometric changes and rough soil at 5-45 % of R: the check refuses none of them
    rng = np.random.default_rng(77)
    refused = []
    for _ in range(12):
        scene = synth.random_scene(rng, sinkage_frac=(0.05, 0.45))
        frame, truth = synth.render(scene)
        m = Detector(config_for_camera(synth.identity_camera(), parallel=False)).measure(frame)
        if m.status == "implausible":
            refused.append(round(truth.sinkage_m * 1e3, 2))
    assert not refused, refused


def test_implausible_is_a_dropped_frame_for_the_filter():
    # terramech's filter uses only ok frames; an implausible frame with numbers left in it
    # (a consumer must not read them) is predict-only
    def sample(t, status):
        return ProbeSample(time_s=t, sinkage_m=0.052, theta1_rad=1.2, theta2_rad=0.3, load_n=40.0, slip=0.2,
                           sinkage_std_m=0.3e-3, theta1_std_rad=0.01, theta2_std_rad=0.01, status=status)

    stream = FilteredStream()
    out = stream.push(sample(0.0, "implausible"))
    assert out.reason == "dropped_frame" and math.isnan(out.sinkage_m)
    assert not stream.filter.initialised
    assert "implausible" in STATUSES and STATUSES[0] == "ok"
