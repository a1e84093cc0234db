"""The soil-change detector's suspect level (terramech.segments.SoilChangeDetector): the stated
chi-square quantiles, its false-alarm bound on generated white innovations, and how rarely it
fires on a generated seamless stream."""
import math

import numpy as np
import pytest
from scipy.stats import chi2

from sim.seam_decision import seam_stream
from terramech import load_wheel
from terramech.segments import SUSPECT_FRAMES, SegmentedEstimator, SoilChangeDetector, _window_glr

WHEEL = load_wheel("probe_wheel")


def test_suspect_levels_are_the_stated_quantiles_between_warning_and_alarm():
    det = SoilChangeDetector(WHEEL)
    for m in (1, 2, 3):
        assert det.suspect_levels[m] == pytest.approx(chi2.isf(1.0 / SUSPECT_FRAMES / det.window, m))
        assert det.warn_levels[m] < det.suspect_levels[m] < det.thresholds[m]
    off = SoilChangeDetector(WHEEL, suspect_frames=None)
    assert np.all(np.isinf(off.suspect_levels)) and not off.suspect and off.suspect_ratio == 0.0
    for bad in (10.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="suspect_frames"):
            SoilChangeDetector(WHEEL, suspect_frames=bad)


def test_suspect_rate_on_white_innovations_is_within_its_bound():
    # one soil, white N(0, R) innovations, no estimate error: the union bound promises at most
    # 1 / suspect_frames of the frames at or above the level
    det = SoilChangeDetector(WHEEL, suspect_frames=100.0)
    rng = np.random.default_rng(8)
    R = np.diag([4.0, 1.0, 0.25])
    P = np.zeros((8, 8))

    def share_above(frames_total, shift):
        window, above = [], 0
        for _ in range(frames_total):
            r = rng.multivariate_normal(np.zeros(3), R) + shift
            window = (window + [(r, R, rng.normal(size=(3, 8)), np.ones(3, bool))])[-det.window:]
            g, m, _ = _window_glr(window, P, det._clip2, det.thresholds)
            above += g >= det.suspect_levels[m]
        return above / frames_total

    assert share_above(3000, 0.0) <= 0.02  # bound 0.01, 30 expected at most; Poisson 60+ has p < 1e-6
    # and it is not vacuous: a sustained 1.5-sigma load miss is above it on most frames
    assert share_above(300, np.array([3.0, 0.0, 0.0])) > 0.8


def test_the_suspect_level_is_rare_on_a_seamless_stream():
    # a generated one-soil stream (the chain's tests' generator), estimator as in the closed loop
    stream = seam_stream(("dlr_mars_simulant",), (150,), seed=3)
    seg = SegmentedEstimator(WHEEL, window=100, solve_every=10)
    steps = [seg.push(s) for s in stream.samples]
    tested = [s for s in steps if s.estimate is not None and s.estimate.samples_used >= seg.change.min_samples]
    assert len(tested) > 100 and not any(s.new_segment for s in steps)
    assert sum(s.change_suspect for s in tested) <= 0.02 * len(tested)
    # and the ratio is read: well below 1 on most frames
    assert np.median([s.change_ratio for s in tested]) < 0.5
