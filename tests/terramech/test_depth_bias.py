"""Vision errors that follow the depth: the thin-strip bias (one amplitude, a known shape) and a
camera bias that is constant at one depth but differs between depths.

Truth: generated streams of library soils (the stream study's schedules), their noise-free
geometry given the bias as a known function of the true sinkage. Both kinds tilt the
sinkage-load curve that a run-constant bias only shifts, which moves n and k_eq along their
ridge (the closed-loop study's clayey soils: n 0.1-0.2 high, k_eq 2-3x, intervals missing)."""

import math
from dataclasses import replace

import numpy as np
import pytest

import terramech as tm
from terramech.estimate import MeasurementNoise
from terramech.offline import estimate_stream
from terramech.stream import StreamNoise, simulate_stream

SOILS = ("shibly2005_dry_sand", "hit_lss1_ding2015", "dlr_mars_simulant", "shibly2005_sandy_loam",
         "wong2008_clayey_soil_thailand_38", "mars_simulant_zhou2023")


def _truth(seed, soil, load_factor=1.0, forces=True):
    from sim.stream_study import stream_from_dict, stream_schedules

    spec = stream_from_dict({"seed": seed, "soil": soil, "forces": forces, "bound": False, "outlier_frac": 0.0,
                             "load_factor": load_factor}, check_sinkage=False)
    s, wheel = tm.load_soil(spec["soil"]), tm.load_wheel(spec["wheel"])
    load, slip = stream_schedules(spec, s, wheel)
    quiet = StreamNoise(sinkage_m=0.0, angle_rad=0.0, force_frac=0.0, slip=0.0, outlier_frac=0.0)
    _, truth = simulate_stream(s, wheel, load_n=load, slip=slip, rate_hz=spec["rate_hz"],
                               rebound_ratio=spec["rebound_ratio"], noise=quiet, seed=seed)
    return spec, wheel, truth


def _samples(truth, spec, line_shift_m, rng, bias_field=None):
    """Samples of ``truth`` with the stream study's white noise plus a shift of the soil line by
    ``line_shift_m`` (n,) (deeper: z up, both angles up by shift / (R sin h))."""
    from sim.stream_study import noisy_samples

    base, _ = noisy_samples(truth, spec, rng)
    radius = float(truth.wheel.radius_m)
    out = []
    for i, s in enumerate(base):
        half = 0.5 * (truth.theta1_rad[i] + truth.theta2_rad[i])
        da = line_shift_m[i] / (radius * max(math.sin(half), 0.05))
        extra = {} if bias_field is None else {"sinkage_bias_m": float(bias_field[i])}
        out.append(replace(s, sinkage_m=s.sinkage_m + line_shift_m[i], theta1_rad=s.theta1_rad + da,
                           theta2_rad=s.theta2_rad + da, **extra))
    return out


def _covered(est, truth, names=("k_eq", "n")):
    true = {"k_eq": float(truth.pressure_modulus), "n": float(truth.soil.n0)}
    return all(est.interval(k)[0] <= true[k] <= est.interval(k)[1] for k in names)


# ----------------------------------------------------------------------- thin strip

THIN_SEEDS = range(6)


@pytest.fixture(scope="module")
def thin_strip_runs():
    """Shallow streams (a fifth of the baseline load: 2-6 mm) whose line is found too deep by
    0.6 mm exp(-(z - z_min) / 1 mm), about the closed loop's thin strip in camera px; the
    estimator told its shape (``sinkage_bias_m``) or not."""
    out = {"told": [], "not told": [], "sigma_ratio": []}
    noise = MeasurementNoise(geometry_bias_share=0.0)
    for seed in THIN_SEEDS:
        soil = SOILS[seed % len(SOILS)]
        spec, wheel, truth = _truth(seed, soil, load_factor=0.2)
        z = truth.sinkage_m
        shift = 0.6e-3 * np.exp(-(z - z.min()) / 1e-3)
        told = estimate_stream(_samples(truth, spec, shift, np.random.default_rng(seed), shift), wheel,
                               noise=noise).estimate
        blind = estimate_stream(_samples(truth, spec, shift, np.random.default_rng(seed)), wheel,
                                noise=noise).estimate
        out["told"].append(_covered(told, truth))
        out["not told"].append(_covered(blind, truth))
        i = told._index("n")
        out["sigma_ratio"].append(math.sqrt(told.est_covariance[i, i] / blind.est_covariance[i, i]))
    return out


def test_thin_strip_bias_told_covers_k_eq_and_n(thin_strip_runs):
    """Told the bias's shape, the 2-sigma intervals of k_eq and n hold the truth on at least
    5 of 6 streams; not told, on at most 3 (the bias is several sigma of the white-noise fit)."""
    assert sum(thin_strip_runs["told"]) >= 5, thin_strip_runs
    assert sum(thin_strip_runs["not told"]) <= 3, thin_strip_runs
    assert min(thin_strip_runs["sigma_ratio"]) > 1.0, thin_strip_runs


def test_zero_thin_strip_bias_is_the_untold_estimate():
    """A stream whose samples carry sinkage_bias_m = 0 (a smooth-edged camera) is estimated bit
    for bit as one without the field."""
    spec, wheel, truth = _truth(1, "hit_lss1_ding2015")
    zero = np.zeros(truth.sinkage_m.size)
    noise = MeasurementNoise(geometry_bias_share=0.0)
    a = estimate_stream(_samples(truth, spec, zero, np.random.default_rng(3), zero), wheel, noise=noise).estimate
    b = estimate_stream(_samples(truth, spec, zero, np.random.default_rng(3)), wheel, noise=noise).estimate
    assert np.array_equal(a.est_values, b.est_values)
    assert np.array_equal(a.est_covariance, b.est_covariance)


def test_negative_or_infinite_bias_is_a_bad_std_reject():
    spec, wheel, truth = _truth(0, "hit_lss1_ding2015")
    zero = np.zeros(truth.sinkage_m.size)
    samples = _samples(truth, spec, zero, np.random.default_rng(0))
    samples[:40] = [replace(s, sinkage_bias_m=-1e-4) for s in samples[:20]] + \
                   [replace(s, sinkage_bias_m=math.inf) for s in samples[20:40]]
    est = estimate_stream(samples, wheel).estimate
    assert est.rejected.get("bad_std", 0) == 40


# ------------------------------------------------------------ bias that follows the depth

DEPTH_SEEDS = range(8)


def _depth_field(z, length_m, rng, features=64):
    """A unit-variance random function of the depth with correlation length ``length_m``
    (squared-exponential kernel, random Fourier features: Rahimi & Recht 2007)."""
    w = rng.standard_normal(features) / length_m
    b = rng.uniform(0.0, 2.0 * math.pi, features)
    return math.sqrt(2.0 / features) * np.cos(np.outer(z, w) + b).sum(axis=1)


def _depth_runs():
    """Streams whose line error is a random function of the depth (correlation length 0.4 mm)
    carrying half the geometry error's mean square, plus white noise for the rest: at one load
    the frames share their error, across loads they do not."""
    from sim.stream_study import NOMINAL_NOISE

    out = []
    for seed in DEPTH_SEEDS:
        soil = SOILS[seed % len(SOILS)]
        spec, wheel, truth = _truth(seed, soil, forces=seed % 2 == 0)
        rng = np.random.default_rng([seed, 0xDE])
        shift = math.sqrt(0.5) * NOMINAL_NOISE["sinkage_m"] * _depth_field(truth.sinkage_m, 0.4e-3, rng)
        est = estimate_stream(_samples(truth, spec, shift, rng), wheel,
                              noise=MeasurementNoise(geometry_bias_share=0.5)).estimate
        out.append(_covered(est, truth))
    return out


@pytest.fixture(scope="module")
def depth_runs():
    """Coverage with the share considered per depth bin, and with one bin for every depth (one
    run-constant bias, as before the bins)."""
    binned = _depth_runs()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("terramech.window_estimator.BIAS_DEPTH_BIN_M", 10.0)
        constant = _depth_runs()
    return binned, constant


def test_depth_varying_bias_is_covered_per_depth_bin(depth_runs):
    """The run-constant share considered per depth bin: the 2-sigma intervals of k_eq and n
    hold the truth on at least 7 of 8 such streams; considered as one constant bias, on fewer
    (measured: 8 of 8 against 6 of 8; 12 of 12 against 9 of 12 on seeds 0-11)."""
    binned, constant = depth_runs
    assert sum(binned) >= 7, depth_runs
    assert sum(constant) < sum(binned), depth_runs


def test_the_bias_reaches_the_estimator_through_the_filter_and_the_chain_join():
    """The filter's records pass ``sinkage_bias_m`` on, and the onboard chain's join copies it
    from the vision's Measurement, so every path into the estimator carries it."""
    from planner.onboard import LimbSample
    from terramech.filter import FilteredStream
    from terramech.measurements import _ROW, prepare_sample
    from wheelsink.types import Measurement

    spec, wheel, truth = _truth(0, "hit_lss1_ding2015")
    samples = _samples(truth, spec, np.zeros(truth.sinkage_m.size), np.random.default_rng(0),
                       np.full(truth.sinkage_m.size, 2e-4))
    stream = FilteredStream()
    records = [stream.push(s) for s in samples[:5]]
    assert [r.sinkage_bias_m for r in records] == [2e-4] * 5
    row, _ = prepare_sample(records[-1], MeasurementNoise(), float(wheel.radius_m))
    assert row[_ROW.index("bias_sinkage")] == 2e-4

    from planner import load_rover
    from planner.onboard import probe_chain

    chain = probe_chain(wheel, load_rover("probe_rover"), prior_name="default", geometry_bias_share=0.3)
    m = Measurement(status="ok", sinkage_m=0.01, entry_angle_rad=0.5, departure_angle_rad=0.1, sinkage_bias_m=3e-5)
    joined = chain.join(LimbSample(time_s=0.0, load_n=40.0, slip=0.2, drawbar_pull_n=5.0, torque_nm=1.0, x_m=0.0), m)
    assert joined.sinkage_bias_m == 3e-5
    chain.close(solve_pending=False)
