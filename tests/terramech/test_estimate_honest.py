"""terramech.estimate off the default scenario: slip-sinkage, learned noise, mismatch, theta2 latent.

Issue 13: streams the estimator was not developed on (a slip-sinkage soil, other noise levels and
noise models, a wrong model, a log without departure angles) must give intervals that cover the
generated truth, or say that they cannot. Truth comes from :func:`terramech.stream.simulate_stream`
(the returned :class:`~terramech.stream.StreamTruth`); priors are the truth moved by a seeded draw
of the prior spread, with n1 centred on 0 as in the generic priors.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest

import terramech as tm
from terramech.estimate import (
    DEFAULT_PRIOR_STD,
    PARAMETER_NAMES,
    SoilPrior,
    WindowEstimator,
    _to_estimation,
    _true_values,
)
from terramech.stream import load_schedule, simulate_stream, slip_schedule

N_SAMPLES = 200
CHUNK = 10
N1 = PARAMETER_NAMES.index("n1")


def prior_for(truth, seed: int) -> SoilPrior:
    """Truth moved by a seeded prior draw; n1 centred on 0 (no slip-sinkage assumed)."""
    rng = np.random.default_rng(1000 + seed)
    mean = _to_estimation(_true_values(truth)) + rng.normal(0.0, DEFAULT_PRIOR_STD)
    mean[N1] = 0.0
    return SoilPrior(mean=mean, name=f"truth + prior draw {seed}, n1 = 0")


def fit(samples, truth, seed: int, **kwargs):
    est = WindowEstimator(truth.wheel, kwargs.pop("prior", None) or prior_for(truth, seed), **kwargs)
    for start in range(0, len(samples), CHUNK):
        result = est.update(samples[start:start + CHUNK])
    return result


def z_scores(result, truth) -> np.ndarray:
    return (result.est_values - _to_estimation(_true_values(truth))) / np.sqrt(np.diag(result.est_covariance))


@lru_cache(maxsize=None)
def mars_stream(seed: int, slip_high: float = 0.6, constant_slip: float | None = None):
    soil, wheel = tm.load_soil("mars_simulant_zhou2023"), tm.load_wheel("probe_wheel")
    slip = np.full(N_SAMPLES, constant_slip) if constant_slip is not None else \
        slip_schedule(N_SAMPLES, low=0.05, high=slip_high)
    return simulate_stream(soil, wheel, load_n=load_schedule(N_SAMPLES, 60.0), slip=slip, seed=seed)


# --------------------------------------------------------------------------- slip-sinkage n1

@pytest.mark.parametrize("seed", [0, 1])
def test_slip_sinkage_n1_is_estimated_with_its_interval(seed):
    """Mars simulant (n1 = 0.5), slip 0.05-0.6: n1 found and covered; k_eq and n within
    tolerance-ish (before n1 was estimated: k_eq -87 %, n -0.31, both 'identified')."""
    samples, truth = mars_stream(seed)
    result = fit(samples, truth, seed)
    assert result.success
    z = z_scores(result, truth)
    lo, hi = result.interval("n1")
    assert lo <= float(truth.soil.n1) <= hi, (lo, hi)
    assert abs(result.value("n1") - 0.5) <= 0.05
    assert "n1" not in result.poorly_identified
    assert abs(result.value("k_eq") / truth.pressure_modulus - 1.0) <= 0.10
    assert abs(result.value("n") - float(truth.soil.n0)) <= 0.05
    assert np.all(np.abs(z[:4]) <= 2.5), z


def test_constant_slip_leaves_n1_on_its_prior_and_says_so():
    """With the slip held constant only n0 + n1 s is seen: n1 not identified, std ratio ~ 1, and
    n0's interval stays honest (n0 and n1 share a weak direction)."""
    samples, truth = mars_stream(0, constant_slip=0.3)
    result = fit(samples, truth, 0)
    assert result.success
    assert "n1" in result.poorly_identified
    assert result.std_ratio[N1] > 0.8
    z = z_scores(result, truth)
    # k_eq and n, which share the pressure law with n1, stay honest (seed 0: z 0.6, 1.2; before
    # the slip's regression calibration n1 took information from the slip noise, z n -6, n1 -6.6)
    assert np.all(np.abs(z[:2]) <= 2.5), z
    assert any("n1" in d for d in result.weak_directions), result.weak_directions
