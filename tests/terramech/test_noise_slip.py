"""The slip reading's noise, learned as a variance component beside the force noise.

Truth: :func:`terramech.stream.simulate_stream` adds a known slip noise (k times the nominal
0.005) to the slip reading, the forces keeping their nominal 2 % noise, so the learned slip
scale (``SoilEstimate.noise_scale["slip"]``: sqrt of the slip component c_s on the
effective-variance term c_s g_s g_s' sigma_s^2, :class:`terramech.estimate.MeasurementNoise`)
can be set against the generated k, and the gate and the intervals against a clean stream's.
"""
from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

import terramech as tm
from terramech.estimate import MeasurementNoise, SoilPrior, WindowEstimator
from terramech.stream import StreamNoise, load_schedule, simulate_stream, slip_schedule

N_SAMPLES = 200
NOMINAL_SLIP = StreamNoise().slip


@cache
def _fit(soil_name: str, slip_factor: float, seed: int, learn: bool = True):
    soil, wheel = tm.load_soil(soil_name), tm.load_wheel("probe_wheel")
    noise = StreamNoise(slip=NOMINAL_SLIP * slip_factor, outlier_frac=0.0)
    samples, truth = simulate_stream(soil, wheel, load_n=load_schedule(N_SAMPLES, 40.0),
                                     slip=slip_schedule(N_SAMPLES, low=0.05, high=0.5), noise=noise, seed=seed)
    est = WindowEstimator(wheel, SoilPrior.from_soil(soil, wheel.width_m), noise=MeasurementNoise(learn_scale=learn))
    for start in range(0, N_SAMPLES, 50):
        result = est.update(samples[start:start + 50])
    return result, truth


@pytest.mark.parametrize("soil_name, factor", [("shibly2005_dry_sand", 3.0), ("shibly2005_dry_sand", 5.0),
                                               ("mars_simulant_zhou2023", 5.0)])
def test_a_large_slip_noise_is_learned_and_not_gated(soil_name, factor):
    """Slip noise at 3x and 5x nominal, forces nominal: the learned slip scale within 1.5x of the
    truth (its component's 1-sigma is about a quarter of it here), at most 2 % of the samples
    gated, and the force scale of W stays near nominal (within 1.5x: the latent entry angle takes
    most of the load residual, so its scale is read from few residual dof)."""
    result, _ = _fit(soil_name, factor, 0)
    scales = result.noise_scale
    assert factor / 1.5 <= scales["slip"] <= factor * 1.5, scales
    assert result.rejected.get("gated_outlier", 0) <= 0.02 * N_SAMPLES, result.rejected
    assert 1.0 / 1.5 <= scales["W"] <= 1.5, scales


def test_a_nominal_slip_noise_is_not_over_learned_and_the_estimate_covers():
    """Slip and forces at the nominal noise: the slip scale not above 1.5x (at 1x the slip is
    the smaller part of the residuals and its component is loosely read: on this stream
    c_s = 1.06 +- 0.40 from the fit's Fisher information, scale 1.03; over 12 generated streams
    at 1x the median scale was 0.92, 10 of 12 within 1.5x), no sample gated beyond 2 %, and the
    2-sigma intervals of k_eq, n, c and phi cover the truth."""
    result, truth = _fit("shibly2005_dry_sand", 1.0, 1)
    assert result.noise_scale["slip"] <= 1.5, result.noise_scale
    assert result.rejected.get("gated_outlier", 0) <= 0.02 * N_SAMPLES, result.rejected
    soil = truth.soil
    for name, value in (("k_eq", truth.pressure_modulus), ("n", soil.n0), ("c", soil.c), ("phi", soil.phi_rad)):
        lo, hi = result.interval(name)
        assert lo <= value <= hi, (name, lo, value, hi)


def test_learning_the_slip_noise_stops_the_gate_taking_it_for_outliers():
    """The same stream with the slip noise at 5x nominal, learned against held at the nominal
    noise (``learn_scale=False``): held, the slip's excess reads as force outliers and more
    than 2 % of the samples are gated (6 of 200); learned, at most 2 %."""
    learned, _ = _fit("shibly2005_dry_sand", 5.0, 0)
    held, _ = _fit("shibly2005_dry_sand", 5.0, 0, learn=False)
    assert held.rejected.get("gated_outlier", 0) > 0.02 * N_SAMPLES, held.rejected
    assert learned.rejected.get("gated_outlier", 0) <= 0.02 * N_SAMPLES, learned.rejected
    assert "slip" not in held.noise_scale


def _retired_slip_reading(est: WindowEstimator, factor: float) -> float:
    """The slip component read from the arrival cost's samples alone (the other components held
    at the learned ones) after re-whitening them at ``factor`` times the held c_s."""
    vc, serial, cs = est._arrival_noise
    est._relinearise(est._x_lin, noise=(vc, serial, cs * factor))
    sums, dof = est._noise_retired, est._noise_retired_dof
    f = 1.0 - 8.0 / dof
    normal, rhs = sums[:36].reshape(6, 6), sums[36:42] / f - sums[42:48]
    others = np.array([vc[0, 0], vc[1, 0], vc[1, 1], vc[2, 0], vc[2, 1]])
    return float((rhs[5] - normal[5, :5] @ others) / normal[5, 5])


def test_the_arrival_costs_slip_reading_follows_its_whitening_by_less_than_half():
    """Re-whitening the retired samples at 0.5x and 2x the slip component moves the c_s their
    readings give the same way and by less than half as much (in log): the learning is a
    contraction, so c_s settles in a pass or two and stays steady from push to push. Read
    without projecting the retired latents onto the new whitening (their latents sit at the
    old whitening's optimum), the reading moved the opposite way and by more (1.60 at 0.5x,
    0.42 at 2x on this stream): c_s swung 0.5 -> 0.07 -> 0.6 within a push on a dry-sand
    stream, 5-6 solves a push."""
    from terramech.estimate import _benchmark_stream

    samples, _, wheel, prior = _benchmark_stream(100, 0)
    est = WindowEstimator(wheel, prior, window=50)
    est.update(samples)
    assert len(est._retired) >= 40
    state = est._arrival_state()
    readings = []
    for factor in (0.5, 2.0):
        est._set_arrival_state(state)
        readings.append(_retired_slip_reading(est, factor))
    low, high = readings
    assert 0.0 < low <= high, readings
    assert math.log(high / low) < 0.5 * math.log(4.0), readings


def test_warm_pushes_settle_in_about_one_solve():
    """40 pushes into a full 100-sample window on a benchmark stream (seed 1: the slip and DP
    components learned near their floors): on average at most 1.3 solves a push, as with the
    noise not learned from the slip (main: 1.07). A near-floor component doubling from pass to
    pass (0.003 -> 0.006, its standard error 0.1-0.4) counted as an unsettled noise and a
    re-whitened arrival cost until the noise moves were measured in their standard errors
    (2.25 solves a push; 4.6 with the arrival cost's readings unprojected)."""
    from terramech.estimate import _benchmark_stream

    samples, _, wheel, prior = _benchmark_stream(140, 1)
    est = WindowEstimator(wheel, prior, window=100)
    est.update(samples[:100])
    passes = []
    for sample in samples[100:]:
        est.push(sample)
        passes.append(est.last_stats["passes"])
    assert np.mean(passes) <= 1.3, passes
