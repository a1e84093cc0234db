"""The window estimator's arrival cost against a second method: the one-batch estimate.

For static soil parameters the right posterior of a stream is the batch one (every sample in one
solve). A window that retires samples into its arrival cost must give the same mean and the
same covariance: an arrival cost linearised at another point than the window claims information
along the curved ridges it does not have (the first-estimate-Jacobian scheme this replaced gave
ln k_eq 1-sigma 0.08 against the batch's 0.24 on a dry-sand stream, the truth 4.7 sigma off).

The noise is held at its nominal level here: a learned noise scale is estimated from the window's
own residuals, so a 60-sample window and a 200-sample batch learn different scales, which is not
what this test is about. Measured: shifts 0.00-0.03 batch sigma, 1-sigma ratios 0.99-1.01; the
first-estimate-Jacobian arrival cost it replaced: shifts up to 1.07 sigma (ln k_eq, dry sand),
ratios 0.91-1.16.
"""
import numpy as np
import pytest

from terramech import load_soil, load_wheel
from terramech.estimate import MeasurementNoise, WindowEstimator
from terramech.stream import load_schedule, simulate_stream, slip_schedule

CASES = [("wong2008_dry_sand_lll", 20.0, 1), ("shibly2005_dry_sand", 60.0, 2), ("wong2008_lete_sand", 150.0, 3)]
N_SAMPLES = 180


def _fit(samples, wheel, window, solve_every):
    est = WindowEstimator(wheel, window=window, solve_every=solve_every, noise=MeasurementNoise(learn_scale=False))
    for s in samples:
        est.push(s)
    return est.estimate(), est


@pytest.mark.slow
@pytest.mark.parametrize("soil_name,load_n,seed", CASES)
def test_windowed_estimate_matches_the_batch(soil_name, load_n, seed):
    wheel = load_wheel("probe_wheel")
    samples, _ = simulate_stream(load_soil(soil_name), wheel, load_n=load_schedule(N_SAMPLES, load_n),
                                 slip=slip_schedule(N_SAMPLES), seed=seed)
    batch, _ = _fit(samples, wheel, window=N_SAMPLES, solve_every=N_SAMPLES)
    windowed, est = _fit(samples, wheel, window=60, solve_every=20)
    assert batch.success and windowed.success
    assert len(est._retired) >= N_SAMPLES // 2  # the arrival cost holds the retired (used) samples
    sd_b = np.sqrt(np.diag(batch.est_covariance))
    sd_w = np.sqrt(np.diag(windowed.est_covariance))
    for name in ("k_eq", "n", "c", "phi", "n1"):
        i = batch.names.index(name)
        shift = abs(windowed.est_values[i] - batch.est_values[i]) / sd_b[i]
        assert shift < 0.15, (name, shift)
        assert 0.93 < sd_w[i] / sd_b[i] < 1.07, (name, sd_w[i], sd_b[i])
