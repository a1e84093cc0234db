"""The learned noise's two components and the channel's effective noise.

Truth: :func:`terramech.stream.simulate_stream` generates streams whose force noise is
proportional to each force or to the load at a known scale, so the learned effective 1-sigma of
each channel can be set against the generated one. The suspect rule of the planner
(:func:`planner.passability.suspect_reasons`) must pass a correctly learned load-proportional
noise and still flag a window whose noise is 20x the nominal (a misfit the noise learning
absorbs).
"""
from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

import terramech as tm
from planner.passability import SUSPECT_NOISE_SCALE, effective_noise_scales, suspect_reasons
from terramech.estimate import SoilPrior, WindowEstimator, effective_noise_scale
from terramech.stream import StreamNoise, load_schedule, simulate_stream, slip_schedule

SOIL = "shibly2005_dry_sand"
N_SAMPLES = 200
#: the learned effective 1-sigma within this factor of the generated one (200 samples, 8
#: parameters and two latent angles a sample: a variance read from about 100 residual dof per
#: channel has a 1-sigma of about 15 %, and the Huber winsorising and the prior add a little)
SCALE_TOL = 1.35


@cache
def _fit(model: str, scale: float, seed: int):
    soil, wheel = tm.load_soil(SOIL), tm.load_wheel("probe_wheel")
    noise = StreamNoise(force_model=model, scale=scale, outlier_frac=0.0)
    samples, truth = simulate_stream(soil, wheel, load_n=load_schedule(N_SAMPLES, 40.0),
                                     slip=slip_schedule(N_SAMPLES, low=0.05, high=0.5), noise=noise, seed=seed)
    est = WindowEstimator(wheel, SoilPrior.from_soil(soil, wheel.width_m))
    for start in range(0, N_SAMPLES, 50):
        result = est.update(samples[start:start + 50])
    return result, truth


@pytest.mark.parametrize("seed", [0, 1])
def test_load_proportional_noise_is_learned_on_its_component_and_not_suspect(seed):
    """sigma_DP = f W, sigma_T = f W R at 2.5x nominal: the load components carry it, the
    effective scale is the truth's, and the belief is not suspect. Before the nominal component
    was evaluated at the predicted force (the measured DP near zero is mostly noise here), the
    force-proportional component came out at 10-38x nominal and the belief was suspect."""
    result, _ = _fit("load", 2.5, seed)
    scales = result.noise_scale
    for channel in ("DP", "T"):
        assert 2.5 / SCALE_TOL <= scales[f"{channel}_effective"] <= 2.5 * SCALE_TOL, scales
        assert 2.5 / SCALE_TOL <= scales[f"{channel}_load"] <= 2.5 * SCALE_TOL, scales
    assert 2.5 / SCALE_TOL <= scales["W"] <= 2.5 * SCALE_TOL, scales
    assert suspect_reasons(result) == ()


@pytest.mark.parametrize("seed", [0, 1])
def test_force_proportional_noise_is_learned_on_its_component_and_not_suspect(seed):
    """sigma_F = f |F| at 2.5x nominal: the force-proportional components carry it (within 1.5x:
    the drawbar pull's 5 % noise is small beside the angle noise the latent angles carry, so it
    is read from few residual dof), the load components stay below 0.3x the truth's scale (what
    is there is the slip noise, 2.5x nominal in the stream and not learned, which looks
    load-shaped at low slip), the effective scale does not over-read, and the belief is not
    suspect."""
    result, _ = _fit("proportional", 2.5, seed)
    scales = result.noise_scale
    for channel in ("W", "DP", "T"):
        assert 2.5 / 1.5 <= scales[channel] <= 2.5 * 1.5, scales
    for channel in ("DP", "T"):
        assert scales[f"{channel}_load"] <= 0.3 * 2.5, scales
        assert scales[f"{channel}_effective"] <= 2.5 * 1.5, scales
    assert suspect_reasons(result) == ()


def test_a_twenty_times_noise_is_still_suspect():
    """Load-proportional noise at 20x nominal: beyond what the estimator is built for (0.3-5x);
    the effective scale says so and the belief is suspect."""
    result, _ = _fit("load", 20.0, 0)
    assert result.noise_scale["DP_effective"] > SUSPECT_NOISE_SCALE, result.noise_scale
    (reason,) = suspect_reasons(result)
    assert "DP" in reason


def test_a_soil_change_inside_the_window_is_still_suspect():
    """A change from HIT-LSS1 to the DLR simulant inside the window, the estimator stepped in
    chunks of 10 as the onboard chain is: the model does not fit the window, the learned noise
    absorbs the misfit (W, one shape, about 20x) and the belief is suspect."""
    wheel = tm.load_wheel("probe_wheel")
    parts = []
    for k, name in enumerate(("hit_lss1_ding2015", "dlr_mars_simulant")):
        samples, _ = simulate_stream(tm.load_soil(name), wheel, load_n=load_schedule(60, 40.0),
                                     slip=slip_schedule(60, low=0.05, high=0.4), noise=StreamNoise(outlier_frac=0.0),
                                     seed=20 + k)
        parts.extend(samples)
    est = WindowEstimator(wheel, SoilPrior.generic("sand"))
    for start in range(0, len(parts), 10):
        result = est.update(parts[start:start + 10])
        if start == 50:  # the first soil alone: not suspect
            assert suspect_reasons(result) == (), result.noise_scale
    assert result.success
    (reason,) = suspect_reasons(result)
    assert "W" in reason


def test_effective_scale_closed_forms():
    """sqrt(a) for a force-proportional noise, sqrt(b) for a load-proportional one, whatever the
    ratio of the two nominal shapes; for a mix, weighted towards the component that carries the
    variance."""
    rng = np.random.default_rng(3)
    n = 50
    basis = np.zeros((n, 3, 2))
    basis[:, :, 0] = (0.02 * rng.uniform(0.5, 5.0, (n, 3))) ** 2  # (frac F)^2
    basis[:, 1:, 1] = (0.02 * rng.uniform(20.0, 60.0, (n, 1))) ** 2  # (frac W)^2
    force = effective_noise_scale(np.array([[4.0, 0.0], [9.0, 0.0], [0.25, 0.0]]), basis)
    np.testing.assert_allclose(force[0], 2.0, rtol=1e-12)
    load = effective_noise_scale(np.array([[1.0, 0.0], [0.0, 6.25], [0.0, 0.04]]), basis)
    np.testing.assert_allclose(load, [1.0, 2.5, 0.2], rtol=1e-12)
    # a 20x force-proportional excess that carries the variance still reads near 20x
    assert effective_noise_scale(np.array([[1.0, 0.0], [400.0, 1e-4], [1.0, 0.0]]), basis)[1] > 19.0
    # the fourth session's split on a load-noise stream (wong_reece1967_compact_sand at 2.3x
    # load noise, DP / W 0.05-0.1): a force component at 18x beside a 1.8x load component; the
    # channel's noise is load-shaped at about 2.3x
    dp = basis.copy()
    load_n = rng.uniform(20.0, 60.0, n)
    dp[:, 1, 0] = (0.02 * load_n * rng.uniform(0.05, 0.1, n)) ** 2
    dp[:, 1, 1] = (0.02 * load_n) ** 2
    ridge = effective_noise_scale(np.array([[1.0, 0.0], [339.0, 3.4], [1.0, 0.0]]), dp)[1]
    assert 2.0 <= ridge <= 3.5, ridge
    basis[:, 2, :] = 0.0  # T not measured
    assert math.isnan(effective_noise_scale(np.ones((3, 2)), basis)[2])


def test_the_suspect_rule_reads_the_effective_scale():
    """A force-proportional component at 22x beside an effective 2x (the fourth session's
    load-noise streams) is not suspect; an effective 25x is; a mapping without effective
    entries (an older estimate.json) is read entry by entry as before."""
    split = {"W": 1.4, "DP": 22.0, "DP_load": 1.5, "DP_effective": 2.0, "T": 4.0, "T_load": 1.2,
             "T_effective": 1.3}
    assert effective_noise_scales(split) == {"W": 1.4, "DP": 2.0, "T": 1.3}
    assert suspect_reasons(type("E", (), {"noise_scale": split})()) == ()
    (reason,) = suspect_reasons(type("E", (), {"noise_scale": {**split, "DP_effective": 25.0}})())
    assert "DP 25x" in reason
    old = {"W": 1.0, "DP": 22.0, "DP_load": 1.5}
    assert effective_noise_scales(old) == old
    assert suspect_reasons(type("E", (), {"noise_scale": old})())
