"""Noise models of the stream generator (terramech.stream.StreamNoise / simulate_stream).

Truth: the generator returns the noise-free W, DP, T and slip, so measured - truth is the noise
itself. Its empirical 1-sigma must equal the configured one, computed here from the closed forms
(proportional: f F; load: f W on W and DP, f W R on T; f = force_frac * scale), within the
sampling error of a standard deviation, 1 / sqrt(2 n) relative. Outlier shares are binomial.
"""
import math

import numpy as np
import pytest

import terramech as tm
from terramech.stream import ProbeSample, StreamNoise, load_schedule, simulate_stream, slip_schedule

N = 1500
SIGMA_TOL = 4.0 / math.sqrt(2 * N)  # 4 standard errors of a sample std, relative


@pytest.fixture(scope="module")
def soil():
    return tm.load_soil("wong2008_dry_sand_lll")


def _stream(soil, wheel, noise, seed=0, **kw):
    return simulate_stream(soil, wheel, load_n=load_schedule(N, 40.0), slip=slip_schedule(N, low=0.15, high=0.5),
                           noise=noise, seed=seed, **kw)


def _field(samples, name):
    return np.array([getattr(s, name) for s in samples])


@pytest.mark.parametrize("model", ["proportional", "load"])
@pytest.mark.parametrize("scale", [0.3, 1.0, 5.0])
def test_limb_noise_has_the_configured_sigma(soil, probe_wheel, model, scale):
    noise = StreamNoise(force_model=model, scale=scale, outlier_frac=0.0)
    samples, truth = _stream(soil, probe_wheel, noise, seed=int(10 * scale))
    f = 0.02 * scale
    W, DP, T = truth.load_n, truth.drawbar_pull_n, truth.torque_nm
    if model == "proportional":
        expected = {"load_n": f * W, "drawbar_pull_n": f * np.abs(DP), "torque_nm": f * np.abs(T)}
    else:
        expected = {"load_n": f * W, "drawbar_pull_n": f * W, "torque_nm": f * W * probe_wheel.radius_m}
    for name, sigma in expected.items():
        err = _field(samples, name) - getattr(truth, name)
        keep = sigma > 0
        ratio = float(np.std(err[keep] / sigma[keep]))
        assert abs(ratio - 1.0) < SIGMA_TOL, (name, ratio)
        assert abs(float(np.mean(err[keep] / sigma[keep]))) < 4.0 / math.sqrt(N)
    # the truth carries the same sigmas (what write_limb_std writes)
    np.testing.assert_allclose(truth.load_std_n, expected["load_n"], rtol=1e-12)
    np.testing.assert_allclose(truth.drawbar_pull_std_n, expected["drawbar_pull_n"], rtol=1e-12)
    np.testing.assert_allclose(truth.torque_std_nm, expected["torque_nm"], rtol=1e-12)
    slip_err = _field(samples, "slip") - truth.slip
    assert abs(np.std(slip_err) / (0.005 * scale) - 1.0) < SIGMA_TOL


def test_the_two_models_differ_where_the_pull_is_small(soil, probe_wheel):
    # Under the load model the DP noise does not shrink with DP: at the stream's smallest pulls
    # it is many times the proportional model's (a check that the models are not the same).
    _, truth = _stream(soil, probe_wheel, StreamNoise(outlier_frac=0.0))
    small = np.abs(truth.drawbar_pull_n) < 0.2 * truth.load_n
    assert small.any()
    prop = StreamNoise().limb_sigmas(truth.load_n, truth.drawbar_pull_n, truth.torque_nm, probe_wheel.radius_m)
    load = StreamNoise(force_model="load").limb_sigmas(truth.load_n, truth.drawbar_pull_n, truth.torque_nm,
                                                       probe_wheel.radius_m)
    assert np.all(load[1][small] > 5.0 * prop[1][small])
    np.testing.assert_array_equal(load[0], prop[0])  # W's sigma is f W in both


@pytest.mark.parametrize("frac", [0.0, 0.05, 0.10])
def test_outlier_shares_match(soil, probe_wheel, frac):
    noise = StreamNoise(outlier_frac=frac, force_outlier_frac=frac, force_model="load")
    samples, truth = _stream(soil, probe_wheel, noise, seed=7)
    tol = 4.0 * math.sqrt(max(frac * (1 - frac), 1e-12) / N)
    assert abs(truth.outlier.mean() - frac) <= tol
    assert abs(truth.force_outlier.mean() - frac) <= tol
    # the flagged limb samples carry the gross error (8 to 16 sigma), the others do not
    z = (_field(samples, "load_n") - truth.load_n) / truth.load_std_n
    zt = (_field(samples, "torque_nm") - truth.torque_nm) / truth.torque_std_nm
    assert np.all(np.abs(z[~truth.force_outlier]) < 5.0) and np.all(np.abs(zt[~truth.force_outlier]) < 5.0)
    assert np.all(np.abs(zt[truth.force_outlier]) > 4.0)
    # geometry outliers: the sinkage error is gross exactly on the flagged frames
    dz = np.abs(_field(samples, "sinkage_m") - truth.sinkage_m)
    assert np.all(dz[~truth.outlier] < 5 * noise.sinkage_m)
    assert np.all(dz[truth.outlier] > 5 * noise.sinkage_m) or not truth.outlier.any()


def test_streams_are_deterministic_per_seed(soil, probe_wheel):
    noise = StreamNoise(force_model="load", scale=2.0, force_outlier_frac=0.05, write_limb_std=True,
                        dropout_runs=2)
    a, _ = _stream(soil, probe_wheel, noise, seed=5)
    b, _ = _stream(soil, probe_wheel, noise, seed=5)
    c, _ = _stream(soil, probe_wheel, noise, seed=6)
    fields = [f for f in ProbeSample.__dataclass_fields__ if f != "status"]
    for f in fields:
        np.testing.assert_array_equal(_field(a, f), _field(b, f))
    assert not np.array_equal(_field(a, "load_n"), _field(c, "load_n"))


def test_std_columns_dp_t_and_theta2_options(soil, probe_wheel):
    plain, truth = _stream(soil, probe_wheel, StreamNoise(force_model="load"))
    for name in ("load_std_n", "drawbar_pull_std_n", "torque_std_nm", "slip_std"):
        assert np.all(np.isnan(_field(plain, name)))
    written, truth = _stream(soil, probe_wheel, StreamNoise(force_model="load", write_limb_std=True))
    np.testing.assert_array_equal(_field(written, "load_std_n"), truth.load_std_n)
    np.testing.assert_array_equal(_field(written, "torque_std_nm"), truth.torque_std_nm)
    np.testing.assert_array_equal(_field(written, "slip_std"), np.full(N, 0.005))
    # the same draws: writing the sigmas changes nothing else
    np.testing.assert_array_equal(_field(written, "load_n"), _field(plain, "load_n"))

    no_t, _ = _stream(soil, probe_wheel, StreamNoise(write_limb_std=True), with_torque=False)
    assert np.all(np.isfinite(_field(no_t, "drawbar_pull_n"))) and np.all(np.isnan(_field(no_t, "torque_nm")))
    assert np.all(np.isnan(_field(no_t, "torque_std_nm")))
    bare, _ = _stream(soil, probe_wheel, StreamNoise(), with_drawbar_pull=False)
    assert np.all(np.isnan(_field(bare, "drawbar_pull_n"))) and np.all(np.isnan(_field(bare, "torque_nm")))
    no_th2, _ = _stream(soil, probe_wheel, StreamNoise(), with_theta2=False)
    assert np.all(np.isnan(_field(no_th2, "theta2_rad"))) and np.all(np.isnan(_field(no_th2, "theta2_std_rad")))
    np.testing.assert_array_equal(_field(no_th2, "theta1_rad"), _field(bare, "theta1_rad"))


def test_positional_construction_keeps_its_meaning():
    s = ProbeSample(1.0, 0.01, 0.4, 0.1, 50.0, 0.2, 3.0, 1.5, 3e-4, 0.01, 0.01, "ok", 0.5)
    assert s.x_m == 0.5 and s.status == "ok" and math.isnan(s.load_std_n) and math.isnan(s.slip_std)


@pytest.mark.parametrize("kwargs", [{"force_model": "relative"}, {"scale": 0.0}, {"outlier_frac": 1.5},
                                    {"force_outlier_frac": -0.1}, {"force_frac": float("nan")}])
def test_bad_noise_is_a_one_line_error(kwargs):
    key = next(iter(kwargs))
    with pytest.raises(tm.TerramechError, match=f"StreamNoise.{key}"):
        StreamNoise(**kwargs)
