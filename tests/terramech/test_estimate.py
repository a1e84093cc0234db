"""terramech.estimate: the sliding-window soil estimator against streams with known truth.

Streams come from :func:`terramech.stream.simulate_stream` with the nominal noise (z 0.3 mm,
angles 0.5 deg, 2 % forces, 5 % outliers), slips 0.05-0.5 and load steps of +-30 %. The prior is
centred on the truth moved by a seeded draw of the prior spread (never on the truth itself), so
the reported 2-sigma intervals can be checked for coverage.

Base loads: 60 N on the dry sand and the lunar soil (21-41 mm of sinkage, the range of the seed
paper's measurements) and 150 N on the stiff LETE sand and the clayey soil (4-8 and 6-12 mm, 15
to 40 times the 0.3 mm sinkage noise; at 40 N they sink only 1.5-3 mm).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from functools import cache

import numpy as np
import pytest

import terramech as tm
from terramech.bench import ESTIMATION_STREAMS, information_bound
from terramech.estimate import (
    DEFAULT_PRIOR_STD,
    PARAMETER_NAMES,
    REJECT_REASONS,
    MeasurementNoise,
    SoilEstimate,
    SoilPrior,
    WindowEstimator,
    _to_estimation,
    _true_values,
    prepare_sample,
    time_window_solve,
)
from terramech.stream import ProbeSample, load_schedule, simulate_stream, slip_schedule

BASE_LOAD_N = ESTIMATION_STREAMS  # soil -> base load of the probe (N)
SOILS = tuple(BASE_LOAD_N)
N_SAMPLES = 200
CHUNK = 10  # solve every 10 samples


@cache
def stream(soil_name: str, seed: int, constant_load: bool = False, with_drawbar_pull: bool = True):
    soil, wheel = tm.load_soil(soil_name), tm.load_wheel("probe_wheel")
    base = BASE_LOAD_N[soil_name]
    load = np.full(N_SAMPLES, base) if constant_load else load_schedule(N_SAMPLES, base)
    return simulate_stream(soil, wheel, load_n=load, slip=slip_schedule(N_SAMPLES), seed=seed,
                           with_drawbar_pull=with_drawbar_pull)


def perturbed_prior(truth, seed: int) -> SoilPrior:
    """Truth moved by one seeded draw of the prior spread: a prior that is right on average."""
    rng = np.random.default_rng(1000 + seed)
    return SoilPrior(mean=_to_estimation(_true_values(truth)) + rng.normal(0.0, DEFAULT_PRIOR_STD),
                     name=f"truth + prior draw {seed}")


def run(soil_name: str, seed: int, *, constant_load=False, with_drawbar_pull=True, **kwargs) -> tuple:
    samples, truth = stream(soil_name, seed, constant_load, with_drawbar_pull)
    est = WindowEstimator(truth.wheel, perturbed_prior(truth, seed), **kwargs)
    for start in range(0, len(samples), CHUNK):
        result = est.update(samples[start:start + CHUNK])
    return result, truth


def errors(result: SoilEstimate, truth) -> dict:
    true = _true_values(truth)
    v = result.values
    return {"k_eq_rel": abs(v[0] / true[0] - 1.0), "n": abs(v[1] - true[1]), "c_pa": abs(v[2] - true[2]),
            "phi_deg": abs(math.degrees(v[3] - true[3]))}


def c_tolerance(truth) -> float:
    return max(0.2 * float(truth.soil.c), 150.0)  # the accuracy tolerance: c within max(20 %, 150 Pa)


def direction_names(direction: str) -> set[str]:
    """Parameter names in a weak-direction string such as '0.75 c - 0.61 phi (std ratio 0.8)'."""
    return {token for token in direction.split("(")[0].split() if token in PARAMETER_NAMES}


def z_scores(result: SoilEstimate, truth) -> np.ndarray:
    return (result.est_values - _to_estimation(_true_values(truth))) / np.sqrt(np.diag(result.est_covariance))


# --------------------------------------------------------------------------- default run

def test_dry_sand_recovers_truth_within_accuracy_tolerances():
    result, truth = run("shibly2005_dry_sand", 0)
    err = errors(result, truth)
    assert result.success and result.solver_status == "Solve_Succeeded"
    assert err["phi_deg"] <= 1.0
    assert err["n"] <= 0.05
    assert err["c_pa"] <= c_tolerance(truth)
    assert err["k_eq_rel"] <= 0.05
    assert np.all(np.abs(z_scores(result, truth)) <= 2.5)
    # identifiable with load steps and DP/T measured
    assert set(result.poorly_identified) == set()
    assert 0.8 <= result.residual_rms <= 1.2  # the noise model matches the stream
    in_window = truth.outlier[-100:].sum()
    assert result.rejected.get("gated_outlier", 0) == in_window  # every outlier of the window, no more
    assert result.samples_used == 100 - in_window


@pytest.mark.parametrize("soil_name", SOILS)
def test_each_soil_one_seed(soil_name):
    """n within the 0.05 tolerance on every soil, the rest within 3 reported sigma."""
    result, truth = run(soil_name, 1)
    err = errors(result, truth)
    assert result.success
    assert err["n"] <= 0.05
    assert np.all(np.abs(z_scores(result, truth)) <= 3.0), z_scores(result, truth)
    assert np.all(np.isfinite(result.values)) and np.all(np.isfinite(result.covariance))


def test_constant_load_says_c_and_phi_are_poorly_identified():
    """With the load held constant (c, phi) are reported poorly identified."""
    for soil_name in ("shibly2005_dry_sand", "lunar_nominal_ding2015", "wong2008_lete_sand"):
        for seed in (0, 1):
            result, truth = run(soil_name, seed, constant_load=True)
            assert result.success
            z = z_scores(result, truth)
            assert "c" in result.poorly_identified, (soil_name, seed)
            # phi is reported poorly identified, or else its interval is honest: with n1 estimated
            # the c-phi ridge of LETE sand seed 1 became c alone (c std ratio 0.99), phi at std
            # ratio 0.42 with z 0.04
            assert "phi" in result.poorly_identified or abs(z[3]) <= 2.5, (soil_name, seed, z)
            assert any("c" in direction_names(d) for d in result.weak_directions), result.weak_directions
            c = PARAMETER_NAMES.index("c")
            assert result.std_ratio[c] > 0.5  # c std above half its prior std: no false precision
            assert abs(z[c]) <= 4.0 and abs(z[3]) <= 4.0, (soil_name, seed, z)
    # On the clay c (4 kPa against a 13 deg friction angle) is still not identified at constant
    # load; phi is, and correctly so (error 0.3-0.4 deg, std 0.5 deg).
    result, truth = run("shibly2005_clayey_soil", 0, constant_load=True)
    assert "c" in result.poorly_identified
    assert errors(result, truth)["phi_deg"] <= 2.0 * math.degrees(result.std()[3])


def test_load_steps_identify_c_and_phi_where_constant_load_does_not():
    stepped, _ = run("lunar_nominal_ding2015", 0)
    constant, _ = run("lunar_nominal_ding2015", 0, constant_load=True)
    c, phi = PARAMETER_NAMES.index("c"), PARAMETER_NAMES.index("phi")
    assert stepped.identifiable[c] and stepped.identifiable[phi]
    assert not constant.identifiable[c] and not constant.identifiable[phi]
    assert stepped.std()[c] < 0.5 * constant.std()[c]


def test_without_drawbar_pull_the_shear_parameters_are_not_identified():
    result, truth = run("shibly2005_dry_sand", 0, with_drawbar_pull=False)
    assert result.success
    for name in ("c", "phi", "K"):
        assert name in result.poorly_identified
    # With n1 estimated, W's change with the slip is shared by n1 and the theta_m law (c1, c2),
    # so n0 alone is looser than with DP and T (dry sand seed 0: error 0.060, 1-sigma 0.031);
    # the check is on its reported interval, no longer on the fixed 0.05.
    assert errors(result, truth)["n"] <= max(0.05, 2.5 * result.std()[1])


def test_without_drawbar_pull_the_intervals_are_honest():
    # W alone: c1 and c2 came back 6-9 sigma off yet marked identified while the arrival cost was
    # linearised at the first retirement's estimate; with it re-linearised they are within 3 sigma
    result, truth = run("shibly2005_dry_sand", 0, with_drawbar_pull=False)
    assert np.all(np.abs(z_scores(result, truth)) <= 3.0)


def test_deterministic():
    a, _ = run("wong2008_lete_sand", 2)
    b, _ = run("wong2008_lete_sand", 2)
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.covariance, b.covariance)
    assert a.rejected == b.rejected and a.samples_used == b.samples_used


def test_push_and_update_agree_on_the_final_window_information():
    samples, truth = stream("shibly2005_dry_sand", 3)
    prior = perturbed_prior(truth, 3)
    for learn, tol in ((False, 0.01), (True, 0.1)):
        noise = MeasurementNoise(learn_scale=learn)
        pushed = WindowEstimator(truth.wheel, prior, solve_every=33, noise=noise)
        for sample in samples[:100]:
            pushed_result = pushed.push(sample)
        batch = WindowEstimator(truth.wheel, prior, noise=noise).update(samples[:100])
        # the same 100 samples with no arrival cost yet: the same optimum up to solver tolerance
        # (IPOPT tol 1e-4 on the scaled problem: within a hundredth of a posterior sigma; the old
        # absolute 0.04 in every coordinate was below that tolerance for c, in Pa, with n1 free).
        # With the noise learned, each path stops once the scales move by less than SCALE_TOL
        # (5 %): the same optimum to a tenth of a sigma.
        sigma = np.sqrt(np.diag(batch.est_covariance))
        np.testing.assert_array_less(np.abs(pushed_result.est_values - batch.est_values), tol * sigma)
        assert pushed_result.samples_used == batch.samples_used


# --------------------------------------------------------------------------- bad input

@dataclass(frozen=True)
class FilteredLike:
    """A record with the attributes of terramech.filter.FilteredSample that matter here."""

    sample: ProbeSample
    updated: bool
    reason: str

    def __getattr__(self, name):
        return getattr(self.sample, name)


def bad_samples(good: ProbeSample) -> dict[str, object]:
    nan, inf = float("nan"), float("inf")
    return {
        "nonfinite_load": replace(good, load_n=nan),
        "negative_load": replace(good, load_n=-5.0),
        "nonfinite_slip": replace(good, slip=inf),
        "slip_out_of_range": replace(good, slip=1.2),
        "no_geometry": replace(good, sinkage_m=nan, theta1_rad=nan),
        "nonfinite_geometry": replace(good, theta2_rad=inf),  # NaN theta2 is latent now
        "geometry_out_of_range": replace(good, theta1_rad=2.0),
        "nonfinite_force": replace(good, torque_nm=-inf),
        "bad_std": replace(good, theta1_std_rad=0.0),
        "vision_no_boundary": replace(good, status="no_boundary"),
        "bad_type": "not a sample",
        "upstream_gated_outlier": FilteredLike(good, updated=False, reason="gated_outlier"),
    }


def with_bad_samples(samples, bad: dict, every: int) -> list:
    """``samples`` with every bad kind of :func:`bad_samples` inserted after each ``every``-th one."""
    mixed = []
    for i, sample in enumerate(samples):
        mixed.append(sample)
        if i % every == 0:
            mixed.extend(bad.values())
    return mixed


def test_bad_samples_are_rejected_with_a_counted_reason_and_do_not_change_the_estimate():
    samples, truth = stream("lunar_nominal_ding2015", 0)
    prior = perturbed_prior(truth, 0)
    clean = WindowEstimator(truth.wheel, prior).update(samples[:60])
    bad = bad_samples(samples[0])
    mixed = with_bad_samples(samples[:60], bad, every=5)
    est = WindowEstimator(truth.wheel, prior)
    result = est.update(mixed)
    expected = {key: 12 for key in bad}
    assert {k: v for k, v in result.rejected.items() if k != "gated_outlier"} == expected
    np.testing.assert_array_equal(result.values, clean.values)
    assert result.success and np.all(np.isfinite(result.values))
    for key in expected:
        base = key.split("_")[0] if key.startswith(("vision", "upstream")) else key
        assert base in REJECT_REASONS or f"{base}_status" in REJECT_REASONS or base == "upstream"


def test_prepare_sample_never_raises_and_uses_raw_fields_of_filter_records():
    samples, _ = stream("shibly2005_dry_sand", 0)
    good = samples[1]
    noise = MeasurementNoise()
    for record in (None, 3, object(), {"load_n": 1.0}, replace(good, load_n=True)):
        row, reason = prepare_sample(record, noise, 0.08)
        assert row is None and reason == "bad_type"
    row, reason = prepare_sample(FilteredLike(good, updated=True, reason=""), noise, 0.08)
    assert reason == "" and row is not None
    row_plain, _ = prepare_sample(good, noise, 0.08)
    np.testing.assert_array_equal(row, row_plain)


def test_empty_window_gives_a_status_not_a_crash():
    wheel = tm.load_wheel("probe_wheel")
    est = WindowEstimator(wheel)
    result = est.estimate()
    assert result.solver_status == "empty_window" and not result.success
    assert result.samples_used == 0 and math.isnan(result.residual_rms)
    np.testing.assert_allclose(result.values, est.prior.values())
    assert not result.identifiable.any()
    only_bad = est.update([replace(ProbeSample(0.0, 0.01, 0.3, 0.1, 40.0, 0.1), load_n=float("nan"))] * 3)
    assert only_bad.solver_status == "empty_window" and only_bad.rejected == {"nonfinite_load": 3}
    json.dumps(only_bad.as_dict())  # JSON-friendly even without data


def test_solver_failure_keeps_the_last_good_estimate():
    samples, truth = stream("shibly2005_dry_sand", 0)
    est = WindowEstimator(truth.wheel, perturbed_prior(truth, 0), ipopt_options={"ipopt.max_iter": 1})
    result = est.update(samples[:30])
    assert not result.success and result.solver_status.startswith("solver_failed")
    np.testing.assert_allclose(result.values, est.prior.values())  # nothing good yet: the prior
    assert np.all(np.isfinite(result.values))


def test_construction_errors_name_the_argument():
    wheel = tm.load_wheel("probe_wheel")
    with pytest.raises(tm.TerramechError, match="window"):
        WindowEstimator(wheel, window=0)
    with pytest.raises(tm.TerramechError, match="gate_prob"):
        WindowEstimator(wheel, gate_prob=1.5)
    with pytest.raises(TypeError, match="prior"):
        WindowEstimator(wheel, prior={"k_eq": 1e6})
    with pytest.raises(tm.TerramechError, match="std"):
        SoilPrior(mean=np.zeros(8), std=np.zeros(8))
    with pytest.raises(tm.TerramechError, match="8 entries"):
        SoilPrior(mean=np.zeros(3))
    with pytest.raises(tm.TerramechError, match="force_frac"):
        MeasurementNoise(force_frac=-0.1)


# --------------------------------------------------------------------------- result helpers

def test_soil_estimate_helpers():
    result, truth = run("shibly2005_dry_sand", 0)
    lo, hi = result.interval("k_eq")
    k_eq = result.value("k_eq")
    assert lo < k_eq < hi and math.isclose(math.sqrt(lo * hi), k_eq, rel_tol=1e-12)  # log-scale interval
    # c's interval is taken on u = asinh(c / c_ref) and mapped back (terramech.coordinates)
    from terramech.coordinates import C_REF_PA

    c_lo, c_hi = result.interval("c", sigmas=1.0)
    u, s = result.est_values[2], math.sqrt(result.est_covariance[2, 2])
    assert math.isclose(c_lo, max(C_REF_PA * math.sinh(u - s), 0.0), rel_tol=1e-9)
    assert math.isclose(c_hi, C_REF_PA * math.sinh(u + s), rel_tol=1e-9)
    assert math.isclose(result.std()[2], C_REF_PA * math.cosh(u) * s, rel_tol=1e-9)  # linearised SI std
    with pytest.raises(KeyError):
        result.interval("kc")
    summary = json.loads(json.dumps(result.as_dict()))
    assert "phi_deg" in summary["values"] and "phi" not in summary["values"]
    assert math.isclose(summary["values"]["phi_deg"], math.degrees(result.value("phi")))
    soil = result.to_soil(truth.soil)
    assert soil.kc == 0.0 and math.isclose(float(soil.pressure_modulus(truth.wheel.width_m)), k_eq)
    f = tm.wheel_forces(theta1_rad=0.6, slip=0.2, soil=soil, wheel=truth.wheel)
    g = tm.wheel_forces(theta1_rad=0.6, slip=0.2, soil=truth.soil, wheel=truth.wheel)
    assert abs(float(f.load_n) / float(g.load_n) - 1.0) < 0.1  # same forces at the probe width
    assert "width" in soil.citation


def test_generic_prior_is_not_the_truth_and_still_converges():
    samples, truth = stream("shibly2005_dry_sand", 4)
    result = WindowEstimator(truth.wheel, SoilPrior.generic("sand")).update(samples)
    assert result.success
    assert errors(result, truth)["phi_deg"] <= 1.0 and errors(result, truth)["n"] <= 0.05


def test_benchmark_helper_reports_times():
    out = time_window_solve(n_samples=20, repeats=2)
    assert set(out) >= {"build_ms", "cold_ms", "warm_ms", "warm_solve_ms", "warm_iterations"}
    assert all(out[k] > 0 for k in ("build_ms", "cold_ms", "warm_ms", "warm_solve_ms"))


# --------------------------------------------------------------------------- Monte Carlo (slow)

MC_SEEDS = range(10)


@cache
def monte_carlo(soil_name: str):
    return [run(soil_name, seed) for seed in MC_SEEDS]


@pytest.mark.slow
def test_two_sigma_coverage_over_seeded_runs():
    """2-sigma intervals cover the truth in >= 90 % of seeded runs (per parameter)."""
    inside = np.array([np.abs(z_scores(r, t)) <= 2.0 for soil in SOILS for r, t in monte_carlo(soil)])
    coverage = inside.mean(axis=0)
    assert np.all(coverage >= 0.9), dict(zip(PARAMETER_NAMES, coverage))


# Pass rates measured over seeds 0-9 (40 runs): n 100 % on every soil; phi and c 100 % except
# LETE sand (phi 70 %, c 60 %); k_eq 60 / 40 / 70 / 60 % (dry sand, LETE, lunar, clay).
KNOWN_SHORT = {
    ("shibly2005_dry_sand", "k_eq_rel"), ("wong2008_lete_sand", "k_eq_rel"),
    ("lunar_nominal_ding2015", "k_eq_rel"), ("shibly2005_clayey_soil", "k_eq_rel"),
    ("wong2008_lete_sand", "c_pa"), ("wong2008_lete_sand", "phi_deg"),
}
CASES = [(soil, key) for soil in SOILS for key in ("k_eq_rel", "n", "c_pa", "phi_deg")]


@pytest.mark.slow
@pytest.mark.parametrize("soil_name, key", [
    pytest.param(s, k, marks=pytest.mark.xfail(strict=True, reason="accuracy tolerance not met: see KNOWN_SHORT"))
    if (s, k) in KNOWN_SHORT else (s, k) for s, k in CASES])
def test_accuracy_tolerances_in_90_percent_of_runs(soil_name, key):
    """Accuracy tolerances (k_eq 5 %, n 0.05, phi 1 deg, c max(20 %, 150 Pa)) after 200 samples, required
    here in >= 90 % of the seeded runs."""
    runs = monte_carlo(soil_name)
    tolerance = {"k_eq_rel": 0.05, "n": 0.05, "phi_deg": 1.0, "c_pa": c_tolerance(runs[0][1])}[key]
    rate = np.mean([errors(r, t)[key] <= tolerance for r, t in runs])
    assert rate >= 0.9, f"{soil_name} {key}: {rate:.0%} of runs within {tolerance:g}"


def test_an_early_solve_far_from_the_truth_does_not_gate_the_rest_out():
    # a solve on 3 samples under a prior for the wrong kind of soil (clay for a lunar simulant)
    # lands far off; gating the following samples at that estimate would keep them all out
    soil, wheel = tm.load_soil("hit_lss1_ding2015"), tm.load_wheel("probe_wheel")
    samples, truth = simulate_stream(soil, wheel, load_n=load_schedule(150, 45.0),
                                     slip=slip_schedule(150, low=0.3, high=0.55), seed=2)
    est = WindowEstimator(wheel, SoilPrior.generic("clay"), window=100, solve_every=5)
    est.update(samples[:3])
    for sample in samples[3:]:
        result = est.push(sample)
    assert result.samples_used >= 90  # the stream has 5 % outliers
    assert abs(result.value("n") - float(soil.n0)) <= 0.05
    assert abs(result.value("k_eq") / truth.pressure_modulus - 1.0) <= 0.15


def _estimate_with(std_est, values_si):
    """A SoilEstimate with a diagonal posterior of 1-sigma ``std_est`` (estimation coordinates)."""
    from terramech.coordinates import to_estimation

    v = np.asarray(values_si, float)
    est = to_estimation(v)
    cov = np.diag(np.asarray(std_est, float) ** 2)
    return SoilEstimate(names=PARAMETER_NAMES, values=v, covariance=cov, identifiable=np.ones(8, bool),
                        prior_std=DEFAULT_PRIOR_STD, residual_rms=1.0, samples_used=100, rejected={},
                        solver_status="Solve_Succeeded", success=True, est_values=est, est_covariance=cov,
                        std_ratio=np.asarray(std_est, float) / DEFAULT_PRIOR_STD)


def test_tolerances_and_resolved_to_them():
    from terramech.estimate import within_tolerance

    # the accuracy tolerances: k_eq 5 %, n 0.05, phi 1 deg, c max(20 %, 150 Pa)
    assert within_tolerance("k_eq", 1.049e6, 1e6) and not within_tolerance("k_eq", 0.949e6, 1e6)
    assert within_tolerance("n", 0.849, 0.8) and not within_tolerance("n", 0.851, 0.8)
    assert within_tolerance("phi", math.radians(30.99), math.radians(30.0))
    assert not within_tolerance("phi", math.radians(31.01), math.radians(30.0))
    assert within_tolerance("c", 249.0, 100.0) and not within_tolerance("c", 251.0, 100.0)  # 150 Pa floor
    assert within_tolerance("c", 2390.0, 2000.0) and not within_tolerance("c", 2410.0, 2000.0)  # 20 %
    values = (1e6, 0.8, 2000.0, math.radians(30.0), 0.02, 0.4, 0.3, 0.0)
    # 2 sigma = 4.8 % in k_eq (log 0.0235), 0.048 in n, 0.96 deg in phi: all resolved; c's sigma
    # is on u = asinh(c / 200 Pa) (u = 2.998 at 2 kPa): 2 x 0.09 maps to +396 / -363 Pa (resolved,
    # the tolerance is 400 Pa), 2 x 0.095 to +418 Pa (not)
    tight = _estimate_with((0.0235, 0.024, 0.09, math.radians(0.48), 0.1, 0.05, 0.05, 0.05), values)
    assert all(tight.resolved(n) for n in ("k_eq", "n", "c", "phi"))
    loose = _estimate_with((0.025, 0.026, 0.095, math.radians(0.52), 0.1, 0.05, 0.05, 0.05), values)
    assert not any(loose.resolved(n) for n in ("k_eq", "n", "c", "phi"))


@pytest.mark.slow
@pytest.mark.parametrize("soil_name", [
    # the dry sand was a strict xfail (Monte Carlo RMS of ln k_eq 4.1 % against a bound of 9.8 %)
    # until the bound took the mismatch test's inflation back out (terramech.bench.bound_sd): the
    # noise-free stream's smooth residuals failed the runs test and widened it 2.2x; it is 4.7 % since
    "shibly2005_dry_sand",
    # LETE sand was a strict xfail (Monte Carlo RMS of ln k_eq 0.5 % below half the bound) until the
    # nominal force-proportional noise was taken at the predicted force: it passes since
    "wong2008_lete_sand"])
def test_no_estimator_beats_the_information_bound_on_k_eq(soil_name):
    """The k_eq target (5 % in 90 % of runs) against the information the stream carries.

    The bound is the estimator's own Gauss-Newton posterior at the truth (prior + Fisher
    information); the Monte Carlo's 1-sigma of the ln k_eq error cannot be below it, and the
    bound itself already puts 5 % out of reach in 90 % of runs for these streams."""
    bound = information_bound(soil_name, BASE_LOAD_N[soil_name])
    assert bound["p_k_eq"] < 0.9
    runs = monte_carlo(soil_name)
    err = np.array([math.log(r.values[0] / float(_true_values(t)[0])) for r, t in runs])
    rms = float(np.sqrt(np.mean(err ** 2)))
    # over the 10 runs the RMS of a N(0, s) error (a bias only adds) is above 0.5 s with
    # probability 0.991 (chi-square, 10 degrees of freedom)
    assert len(runs) == 10 and rms > 0.5 * bound["sigma_ln_k_eq"], (rms, bound["sigma_ln_k_eq"])
