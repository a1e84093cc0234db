"""terramech.filter: the contact-geometry Kalman filter against independent truth.

Truth is either a constant-velocity trajectory simulated with the filter's own Q and R (for the
consistency checks, where NEES / NIS have known chi-square distributions) or the terramech
model's stream (terramech.stream.simulate_stream), whose noise-free values come with it.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.common import Q_continuous_white_noise
from scipy.stats import chi2

import terramech as tm
from terramech.filter import REJECT_REASONS, FilteredSample, FilteredStream, GeometryFilter, time_update
from terramech.stream import ProbeSample, StreamNoise, load_schedule, simulate_stream, slip_schedule

STD = np.array([0.3e-3, math.radians(0.5), math.radians(0.5)])  # m, rad, rad
START = np.array([0.02, 0.5, 0.2])  # z (m), theta1, theta2 (rad)
PSD = GeometryFilter().q
RATE0 = GeometryFilter().rate_std_init


def _cv_truth(n: int, rng, *, dt_range=(0.05, 0.15)) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and states (n, 6) of the filter's own model: CV with white-noise acceleration.

    The process noise is drawn per channel from filterpy's Q_continuous_white_noise (not the
    filter's own Q), at irregular frame intervals; the initial rates from the filter's prior.
    """
    times = np.cumsum(rng.uniform(*dt_range, n))
    states = np.empty((n, 6))
    pos, vel = START.copy(), rng.normal(0.0, RATE0)
    states[0] = np.r_[pos, vel]
    for k in range(1, n):
        dt = times[k] - times[k - 1]
        for c in range(3):
            q = Q_continuous_white_noise(dim=2, dt=dt, spectral_density=PSD[c])
            w = rng.multivariate_normal(np.zeros(2), q)
            pos[c], vel[c] = pos[c] + dt * vel[c] + w[0], vel[c] + w[1]
        states[k] = np.r_[pos, vel]
    return times, states


def _samples(times, geometry, *, reported_std=STD, load_n=40.0, slip=0.2) -> list[ProbeSample]:
    return [ProbeSample(time_s=float(t), sinkage_m=float(g[0]), theta1_rad=float(g[1]), theta2_rad=float(g[2]),
                        load_n=load_n, slip=slip, sinkage_std_m=float(reported_std[0]),
                        theta1_std_rad=float(reported_std[1]), theta2_std_rad=float(reported_std[2]))
            for t, g in zip(times, geometry)]


def _cv_stream(n: int, seed: int, *, reported_std=STD):
    rng = np.random.default_rng(seed)
    times, states = _cv_truth(n, rng)
    measured = states[:, :3] + rng.normal(0.0, STD, (n, 3))
    return _samples(times, measured, reported_std=reported_std), states, measured


# -- consistency: NEES and NIS --------------------------------------------------------------

RUNS, STEPS = 60, 80


def _monte_carlo(reported_std) -> tuple[np.ndarray, np.ndarray]:
    """NEES (runs, steps) and NIS (runs, steps - 1) of the default filter on CV streams."""
    nees = np.empty((RUNS, STEPS))
    nis = np.empty((RUNS, STEPS - 1))
    for run in range(RUNS):
        samples, states, _ = _cv_stream(STEPS, 1000 + run, reported_std=reported_std)
        out = FilteredStream().run(samples)
        for k, o in enumerate(out):
            e = states[k] - o.x
            nees[run, k] = e @ np.linalg.solve(o.P, e)
        nis[run] = [o.nis for o in out[1:]]
    return nees, nis


def _consistent(values: np.ndarray, dof: int) -> tuple[bool, float, float]:
    """Two-sided 95 % test of the run-averaged statistic at each step (Bar-Shalom).

    Passes when the time mean of the run averages is inside the interval and at least 90 % of
    the steps are (95 % expected; steps of one run are correlated, so not much tighter).
    """
    runs = values.shape[0]
    low, high = chi2.ppf([0.025, 0.975], runs * dof) / runs
    per_step = np.nanmean(values, axis=0)
    inside = np.mean((per_step > low) & (per_step < high))
    mean = float(np.mean(per_step))
    return bool(low < mean < high and inside >= 0.9), mean, float(inside)


@pytest.fixture(scope="module")
def tuned():
    return _monte_carlo(STD)


def test_nees_consistent_on_cv_truth(tuned):
    nees, _ = tuned
    ok, mean, inside = _consistent(nees, 6)
    assert ok, (mean, inside)


def test_nis_consistent_on_cv_truth(tuned):
    _, nis = tuned
    assert np.all(np.isfinite(nis))
    ok, mean, inside = _consistent(nis, 3)
    assert ok, (mean, inside)


def test_mistuned_filter_fails_the_same_check():
    # The samples claim a noise 10x smaller in variance than the truth has.
    nees, nis = _monte_carlo(STD / math.sqrt(10.0))
    assert not _consistent(nees, 6)[0]
    assert not _consistent(np.where(np.isnan(nis), 0.0, nis), 3)[0]


def test_equations_match_a_plain_kalman_filter():
    """Gate off: same x and P as textbook KF equations with filterpy's own Q, step by step."""
    samples, _, measured = _cv_stream(60, 7)
    out = FilteredStream(gate_probability=None).run(samples)
    order = [0, 3, 1, 4, 2, 5]  # filterpy's per-channel [pos, vel] blocks -> our state order
    x = np.r_[measured[0], np.zeros(3)]
    P = np.diag(np.r_[STD**2, RATE0**2])
    H = np.hstack([np.eye(3), np.zeros((3, 3))])
    R = np.diag(STD**2)
    for k in range(1, len(samples)):
        dt = samples[k].time_s - samples[k - 1].time_s
        F = np.eye(6)
        F[:3, 3:] = dt * np.eye(3)
        blocks = np.zeros((6, 6))
        for c in range(3):
            blocks[2 * c:2 * c + 2, 2 * c:2 * c + 2] = Q_continuous_white_noise(2, dt, PSD[c])
        Q = blocks[np.ix_(np.argsort(order), np.argsort(order))]
        x, P = F @ x, F @ P @ F.T + Q
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (measured[k] - H @ x)
        P = (np.eye(6) - K @ H) @ P
        np.testing.assert_allclose(out[k].x, x, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(out[k].P, P, rtol=1e-7, atol=1e-18)


# -- gate ------------------------------------------------------------------------------------


def test_gate_rejects_gross_outliers_and_keeps_good_samples():
    gated_outliers = outliers = false_gates = good = 0
    for seed in range(3):
        rng = np.random.default_rng(50 + seed)
        times, states = _cv_truth(1000, rng)
        measured = states[:, :3] + rng.normal(0.0, STD, (1000, 3))
        bad = rng.random(1000) < 0.10
        bad[0] = False  # the first frame starts the track
        # Gross errors of 8 to 16 mm in z (a wrong boundary) with angle errors of 3 to 6 deg.
        scale = np.array([8e-3, math.radians(3.0), math.radians(3.0)])
        sign = rng.choice([-1.0, 1.0], (bad.sum(), 3))
        measured[bad] += sign * scale * (1.0 + rng.random((bad.sum(), 3)))
        stream = FilteredStream()
        out = stream.run(_samples(times, measured))
        gated = np.array([o.reason == "gated_outlier" for o in out])
        gated_outliers += np.sum(gated & bad)
        outliers += bad.sum()
        false_gates += np.sum(gated & ~bad)
        good += np.sum(~bad)
        assert stream.counts["gated_outlier"] == gated.sum()
        assert stream.counts["updated"] == np.sum([o.updated for o in out])
    assert gated_outliers >= 0.9 * outliers, (gated_outliers, outliers)
    assert false_gates < 0.01 * good, (false_gates, good)


def _step_stream(recovery: bool):
    """A CV stream whose geometry jumps by 10 mm (and the angles with it) at frame 40, load constant."""
    rng = np.random.default_rng(11)
    n = 80
    times = 0.1 * np.arange(n)
    truth = np.tile(START, (n, 1))
    truth[40:] += [10e-3, 0.1, 0.04]
    measured = truth + rng.normal(0.0, STD, (n, 3))
    stream = FilteredStream(load_step_frac=None, reinit_count=3 if recovery else None)
    return stream, stream.run(_samples(times, measured)), truth


def test_gate_recovers_from_a_real_jump_by_reinitialising():
    stream, out, truth = _step_stream(recovery=True)
    assert [o.reason for o in out[40:43]] == ["gated_outlier", "gated_outlier", ""]
    assert stream.filter.reinitialisations == 1
    err = np.array([o.sinkage_m for o in out]) - truth[:, 0]
    sd = np.array([o.sinkage_std_m for o in out])
    assert np.all(np.abs(err[42:]) < 3 * sd[42:] + 1e-12)
    assert all(o.updated for o in out[42:])


def test_without_recovery_the_same_jump_locks_the_gate():
    # Shows the recovery test can fail: the same stream, re-initialisation off.
    _, out, truth = _step_stream(recovery=False)
    assert [o.reason for o in out[40:44]] == ["gated_outlier"] * 4
    assert abs(out[43].sinkage_m - truth[43, 0]) > 5e-3


def _reversal_stream(candidate_rate_std=None):
    """Geometry rising at 0.9 deg/frame for 40 frames, then falling ever faster (2 to 7 deg per
    frame: the limb shedding load at its sinkage guard, as in the simulated DLR patch), the load
    ramp itself below the load-step threshold in every frame."""
    rng = np.random.default_rng(13)
    n = 60
    times = 0.1 * np.arange(n)
    rate = np.where(np.arange(n) < 40, math.radians(0.9), -math.radians(2.0) - math.radians(0.25) * (np.arange(n) - 40))
    th1 = 0.6 + np.concatenate([[0.0], np.cumsum(rate[:-1])])
    truth = np.column_stack([0.08 * (1 - np.cos(th1)), th1, 0.45 * th1])
    measured = truth + rng.normal(0.0, STD, (n, 3))
    kwargs = {} if candidate_rate_std is None else {"candidate_rate_std": candidate_rate_std}
    stream = FilteredStream(load_step_frac=None, **kwargs)
    return stream.run(_samples(times, measured)), truth


def test_gate_follows_a_rate_reversal_onto_a_fast_ramp():
    out, truth = _reversal_stream()
    err = np.degrees(np.abs(np.array([o.theta1_rad for o in out]) - truth[:, 1]))
    assert err[10:40].max() < 1.0  # (the track starts with zero rates: a few frames to pick up the rise)
    # re-acquired within a few frames of the reversal; the constant-velocity model lags the
    # accelerating fall by up to a couple of degrees (it is gated again and re-acquired)
    assert err[45:].max() < 3.0 and np.median(err[45:]) < 1.0
    # with the main track's narrow rate prior the candidate restarts on every frame of the ramp and
    # the track coasts on the old rising rate: the wide candidate rates are what does it
    out, truth = _reversal_stream(candidate_rate_std=GeometryFilter().rate_std_init)
    err = np.degrees(np.abs(np.array([o.theta1_rad for o in out]) - truth[:, 1]))
    assert err[50:].max() > 10.0


def test_load_step_opens_the_gate_at_once():
    rng = np.random.default_rng(12)
    n = 80
    times = 0.1 * np.arange(n)
    truth = np.tile(START, (n, 1))
    truth[40:] *= [1.3, 1.14, 1.14]  # 30 % more load: ~30 % more sinkage, angles ~ sqrt(z)
    measured = truth + rng.normal(0.0, STD, (n, 3))
    samples = _samples(times[:40], measured[:40]) + _samples(times[40:], measured[40:], load_n=52.0)
    stream = FilteredStream()
    out = stream.run(samples)
    assert stream.filter.load_steps == 1
    assert all(o.updated for o in out)
    # Without the load hint the same step is first gated (then recovered by re-initialisation).
    blind = FilteredStream(load_step_frac=None).run(samples)
    assert blind[40].reason == "gated_outlier"
    assert abs(out[40].sinkage_m - truth[40, 0]) < 3 * out[40].sinkage_std_m


# -- the terramech streams: never diverges ---------------------------------------------------

SOILS = ["shibly2005_dry_sand", "wong2008_lete_sand", "lunar_nominal_ding2015", "shibly2005_clayey_soil"]


@pytest.mark.parametrize("soil_name", SOILS)
def test_never_diverges_with_outliers_and_dropouts(soil_name, probe_wheel):
    soil = tm.load_soil(soil_name)
    load, slip = load_schedule(300, 40.0), slip_schedule(300)
    solution = tm.solve_load(load_n=load, slip=slip, soil=soil, wheel=probe_wheel, theta2_rad=None,
                             rebound_height_ratio=0.2)
    assert np.all(solution.status == "ok")
    noise = StreamNoise(outlier_frac=0.10, dropout_runs=3, dropout_length=20)
    for seed in (0, 1):
        samples, truth = simulate_stream(soil, probe_wheel, load_n=load, slip=slip, noise=noise, seed=seed)
        stream = FilteredStream()
        out = stream.run(samples)
        assert len(out) == len(samples)
        est = np.array([[o.sinkage_m, o.theta1_rad, o.theta2_rad] for o in out])
        sd = np.array([[o.sinkage_std_m, o.theta1_std_rad, o.theta2_std_rad] for o in out])
        true = np.stack([truth.sinkage_m, truth.theta1_rad, truth.theta2_rad], axis=1)
        first = next(k for k, o in enumerate(out) if o.updated)  # a drop-out may open the stream
        assert np.all(np.isfinite(est[first:])) and np.all(np.isfinite(sd[first:]))
        within = np.abs(est[first:] - true[first:]) < 3.0 * sd[first:]
        assert np.all(within.mean(axis=0) >= 0.95), within.mean(axis=0)
        assert abs(est[-1, 0] - true[-1, 0]) < 1e-3 and abs(est[-1, 0] - true[-1, 0]) < 3 * sd[-1, 0]
        for o in out[first:]:
            assert np.all(np.isfinite(o.x)) and np.all(np.isfinite(o.P))
            assert np.array_equal(o.P, o.P.T)
            assert np.linalg.eigvalsh(o.P).min() > 0.0
            assert math.sqrt(o.P[0, 0]) < probe_wheel.radius_m / 2  # bounded: 40 mm over 2 s blind
        # Load steps followed: 10 frames after each step that is seen, within 1 mm and 3 sigma.
        for k in range(50, 300, 50):
            if not truth.dropped[k:k + 10].any():
                assert abs(est[k + 9, 0] - true[k + 9, 0]) < min(1e-3, 3 * sd[k + 9, 0]), k
        assert stream.counts["dropped_frame"] == truth.dropped.sum()
        gated = np.array([o.reason == "gated_outlier" for o in out])
        outlier = truth.outlier & ~truth.dropped
        assert gated[outlier].mean() >= 0.85


# -- drop-outs --------------------------------------------------------------------------------


def test_predict_only_over_a_dropout_grows_then_shrinks_the_covariance():
    samples, states, _ = _cv_stream(80, 21)
    gap = range(30, 50)
    samples = [ProbeSample(time_s=s.time_s, sinkage_m=math.nan, theta1_rad=math.nan, theta2_rad=math.nan,
                           load_n=s.load_n, slip=s.slip, status="no_boundary") if k in gap else s
               for k, s in enumerate(samples)]
    stream = FilteredStream()
    out = stream.run(samples)
    assert stream.counts["dropped_frame"] == 20
    for channel in ("sinkage_std_m", "theta1_std_rad", "theta2_std_rad"):
        sd = np.array([getattr(o, channel) for o in out])
        assert np.all(np.diff(sd[29:50]) > 0.0), channel  # grows through the gap
        assert sd[50] < sd[49] and sd[55] < sd[50]  # shrinks once frames return
    assert all(not o.updated and o.reason == "dropped_frame" and math.isnan(o.raw_sinkage_m) for o in out[30:50])
    # The prediction over the gap still covers the truth.
    e = states[49] - out[49].x
    assert e @ np.linalg.solve(out[49].P, e) < chi2.ppf(0.999, 6)


# -- bad input ------------------------------------------------------------------------------


def _warm_stream() -> tuple[FilteredStream, list[ProbeSample]]:
    samples, _, _ = _cv_stream(40, 32)  # a seed whose z stays in contact (above 0)
    stream = FilteredStream()
    stream.run(samples[:20])
    return stream, samples


def _with(sample: ProbeSample, **changes) -> ProbeSample:
    fields = {name: getattr(sample, name) for name in ProbeSample.__dataclass_fields__}
    fields.update(changes)
    return ProbeSample(**fields)


@pytest.mark.parametrize("changes, reason, field_nan", [
    ({"load_n": math.nan}, "nan_input", "load_n"),
    ({"load_n": math.inf}, "nan_input", "load_n"),
    ({"slip": math.nan}, "nan_input", "slip"),
    ({"load_n": -5.0}, "negative_load", "load_n"),
    ({"slip": 1.2}, "slip_out_of_range", "slip"),
    ({"slip": -1.2}, "slip_out_of_range", "slip"),
    ({"drawbar_pull_n": -math.inf}, "nan_input", "drawbar_pull_n"),
    ({"sinkage_m": math.inf}, "nan_input", None),
    ({"theta1_std_rad": 0.0}, "bad_std", None),
    ({"sinkage_std_m": -1e-3}, "bad_std", None),
    ({"status": "no_boundary"}, "dropped_frame", None),
    ({"sinkage_m": math.nan, "theta1_rad": math.nan}, "dropped_frame", None),  # theta2 alone: partial update
])
def test_bad_sample_is_predicted_over_and_counted(changes, reason, field_nan):
    stream, samples = _warm_stream()
    reference = FilteredStream()
    reference.run(samples[:20])
    reference.filter.predict(samples[20].time_s)
    if reason == "dropped_frame":
        reference.filter.hold_in_contact()  # inside the bounds: changes nothing
    bad = _with(samples[20], **changes)
    out = stream.push(bad)
    assert out.reason == reason and not out.updated and reason in REJECT_REASONS
    assert stream.counts[reason] == 1
    np.testing.assert_array_equal(stream.filter.x, reference.filter.x)
    np.testing.assert_array_equal(stream.filter.P, reference.filter.P)
    np.testing.assert_array_equal(out.x, reference.filter.x)
    if field_nan is not None:
        assert math.isnan(getattr(out, field_nan))
    for name in ("load_n", "slip", "drawbar_pull_n", "torque_nm"):
        if name != field_nan and name not in changes:
            assert getattr(out, name) == getattr(bad, name) or math.isnan(getattr(bad, name))
    assert stream.push(samples[21]).updated  # the stream goes on


@pytest.mark.parametrize("make_bad, reason", [
    (lambda s: _with(s, time_s=s.time_s - 1.0), "time_not_increasing"),
    (lambda s: _with(s, time_s=math.nan), "nan_input"),
    (lambda s: _with(s, time_s=math.inf), "nan_input"),
    (lambda s: "not a sample", "bad_type"),
    (lambda s: None, "bad_type"),
    (lambda s: _with(s, load_n="40"), "bad_type"),
    (lambda s: _with(s, status=None), "bad_type"),
    (lambda s: _with(s, slip=True), "bad_type"),
])
def test_sample_without_usable_time_leaves_the_state_untouched(make_bad, reason):
    stream, samples = _warm_stream()
    x, P, t = stream.filter.x.copy(), stream.filter.P.copy(), stream.filter.time_s
    out = stream.push(make_bad(samples[19]))
    assert out.reason == reason and not out.updated
    assert math.isnan(out.sinkage_m) and np.all(np.isnan(out.x))  # no estimate for an unusable time
    assert np.array_equal(stream.filter.x, x) and np.array_equal(stream.filter.P, P)
    assert stream.filter.time_s == t and stream.counts[reason] == 1
    assert stream.push(samples[20]).updated


def test_absurd_magnitudes_never_reach_the_state():
    stream, samples = _warm_stream()
    assert stream.push(_with(samples[20], sinkage_std_m=1e200)).reason == "bad_std"  # R would overflow
    assert stream.push(_with(samples[21], theta2_std_rad=1e-200)).reason == "bad_std"  # R would underflow
    assert stream.push(_with(samples[22], sinkage_m=1e300)).reason == "geometry_out_of_range"
    # A gap beyond max_gap_s drops the track; the frame after it starts a new one.
    out = stream.push(_with(samples[23], time_s=1e300))
    assert stream.filter.track_losses == 1 and out.updated and out.sinkage_m == samples[23].sinkage_m
    after = stream.push(_with(samples[24], time_s=1e300 * (1 + 1e-15)))
    assert after.updated and np.all(np.isfinite(after.P))
    for o in stream.samples:
        assert np.all(np.isfinite(o.x)) and np.all(np.isfinite(o.P))
    assert np.all(np.isfinite(stream.filter.x)) and np.all(np.isfinite(stream.filter.P))


def test_a_long_gap_restarts_the_track():
    samples, _, _ = _cv_stream(30, 81)
    late = [_with(s, time_s=s.time_s + (20.0 if k >= 15 else 0.0)) for k, s in enumerate(samples)]
    late[15] = _with(late[15], status="no_boundary")  # the first frame after the gap is blind
    stream = FilteredStream(max_gap_s=10.0)
    out = stream.run(late)
    assert stream.filter.track_losses == 1
    assert math.isnan(out[15].sinkage_m) and out[15].reason == "dropped_frame"  # no estimate to give
    assert out[16].updated and out[16].sinkage_m == late[16].sinkage_m  # restarted from the frame


def test_no_estimate_before_the_first_usable_frame_and_empty_input():
    stream = FilteredStream()
    assert stream.run([]) == [] and not stream.counts
    samples, _, _ = _cv_stream(5, 41)
    first = _with(samples[0], status="not_in_contact")
    out = stream.push(first)
    assert out.reason == "dropped_frame" and math.isnan(out.sinkage_m) and out.load_n == first.load_n
    assert not stream.filter.initialised and np.all(np.isfinite(stream.filter.P))
    assert stream.push(samples[1]).updated and stream.filter.initialised


def test_records_keep_the_probe_sample_field_names():
    shared = set(ProbeSample.__dataclass_fields__)
    assert shared <= set(FilteredSample.__dataclass_fields__)
    samples, _, measured = _cv_stream(10, 51)
    out = FilteredStream().run(samples)
    assert out[3].raw_sinkage_m == measured[3, 0] and out[3].raw_theta1_std_rad == STD[1]
    assert out[3].sinkage_m == out[3].x[0] and out[3].sinkage_std_m == math.sqrt(out[3].P[0, 0])
    with pytest.raises(ValueError):
        out[3].x[0] = 1.0  # read-only copies


def test_lazy_iteration_over_a_source():
    samples, _, _ = _cv_stream(30, 61)
    lazy = list(FilteredStream(samples))
    eager = FilteredStream().run(samples)
    assert len(lazy) == 30 and all(np.array_equal(a.x, b.x) for a, b in zip(lazy, eager))


def test_nan_std_takes_the_defaults():
    samples, _, _ = _cv_stream(20, 71)
    unknown = [_with(s, sinkage_std_m=math.nan, theta1_std_rad=math.nan, theta2_std_rad=math.nan) for s in samples]
    a = FilteredStream().run(samples)
    b = FilteredStream(sinkage_std_m=STD[0], theta1_std_rad=STD[1], theta2_std_rad=STD[2]).run(unknown)
    assert all(np.array_equal(p.P, q.P) for p, q in zip(a, b))


def test_constructor_rejects_bad_settings():
    for kwargs in ({"accel_psd": -1.0}, {"gate_probability": 1.0}, {"reinit_count": 0},
                   {"load_step_frac": math.nan}, {"sinkage_std_m": 0.0}):
        with pytest.raises(tm.TerramechError):
            GeometryFilter(**kwargs)
    with pytest.raises(tm.TerramechError):
        FilteredStream(geometry_filter=GeometryFilter(), reinit_count=2)
    with pytest.raises(tm.TerramechError):
        GeometryFilter().predict(1.0)  # the low-level API raises; the stream never does


# -- determinism and the benchmark hook ------------------------------------------------------


def test_same_input_gives_bitwise_identical_output(probe_wheel):
    soil = tm.load_soil("shibly2005_dry_sand")
    noise = StreamNoise(outlier_frac=0.10, dropout_runs=2, dropout_length=20)
    samples, _ = simulate_stream(soil, probe_wheel, load_n=load_schedule(150, 40.0), slip=slip_schedule(150),
                                 noise=noise, seed=5)
    a, b = FilteredStream().run(samples), FilteredStream().run(samples)
    for p, q in zip(a, b):
        assert p.x.tobytes() == q.x.tobytes() and p.P.tobytes() == q.P.tobytes()
        assert (p.reason, p.updated) == (q.reason, q.updated)
        assert np.array_equal([p.nis], [q.nis], equal_nan=True)


def test_time_update_reports_microseconds():
    result = time_update(n=200)
    assert result["n"] == 200
    assert all(result[key] > 0.0 for key in ("predict_update_us", "predict_us", "push_us"))


def test_partial_geometry_updates_the_measured_channels_only():
    """A rig without departure angles (theta2 NaN) still tracks z and theta1: the same filter on
    the same stream with theta2 present gives z and theta1 estimates that agree to well under
    their 1-sigma (theta2 is the weakest-coupled channel: the state's channels are independent
    here, so the agreement is exact up to the uninformative variance's residual weight)."""
    from dataclasses import replace

    from terramech import FilteredStream, load_soil, load_wheel, simulate_stream
    from terramech.stream import load_schedule, slip_schedule

    samples, _ = simulate_stream(load_soil("shibly2005_dry_sand"), load_wheel("probe_wheel"),
                                 load_n=load_schedule(120, 60.0), slip=slip_schedule(120), seed=3)
    full = FilteredStream().run(samples)
    partial = FilteredStream().run([replace(s, theta2_rad=float("nan")) for s in samples])
    assert sum(r.updated for r in partial) == sum(r.updated for r in full)
    for a, b in zip(full, partial):
        if a.updated and b.updated and np.isfinite(a.sinkage_m):
            assert abs(a.sinkage_m - b.sinkage_m) < 0.05 * a.sinkage_std_m
            assert abs(a.theta1_rad - b.theta1_rad) < 0.05 * a.theta1_std_rad
            assert math.isnan(b.raw_theta2_rad)
    assert not any(r.reason == "dropped_frame" for r in partial if r.status == "ok" and np.isfinite(r.raw_theta1_rad))


def test_a_run_of_dropped_frames_longer_than_max_gap_restarts_the_track():
    """Dropped frames at the frame rate are predict-only steps, each far shorter than max_gap_s:
    the track still restarts once it has taken no sample for max_gap_s (16 s of lost frames in
    a closed loop once carried theta1 to 2.8 rad on its last rate)."""
    samples, _, _ = _cv_stream(40, 82)
    dt = samples[1].time_s - samples[0].time_s
    lost = [_with(samples[5], time_s=samples[5].time_s + dt * k, status="no_boundary") for k in range(1, 160)]
    stream = FilteredStream(max_gap_s=10.0)
    stream.run(samples[:6])
    out = stream.run(lost)
    taken = samples[5].time_s
    for o in out:
        if o.time_s - taken <= 10.0:
            assert np.isfinite(o.sinkage_m) and o.reason == "dropped_frame"
        else:
            assert math.isnan(o.sinkage_m)  # dropped: no estimate until a usable frame
    assert stream.filter.track_losses == 1


def test_frames_the_camera_lost_stay_inside_the_contact_geometry():
    """A rate the frames stop confirming is not carried past what a wheel allows: theta1 in
    [0, pi/2], z >= 0, |theta2| <= pi/2, the rate of a clipped channel zeroed."""
    samples, _, _ = _cv_stream(6, 83)
    stream = FilteredStream(max_gap_s=10.0)
    stream.run(samples)
    kf = stream.filter.kf
    kf.x = np.array([0.02, 0.5, 0.1, -0.01, 0.3, -0.3])  # sinking out, entry angle opening, rear closing
    for k in range(1, 80):
        out = stream.push(_with(samples[-1], time_s=samples[-1].time_s + 0.1 * k, status="no_boundary"))
        assert out.sinkage_m >= 0.0 and 0.0 <= out.theta1_rad <= 0.5 * math.pi and abs(out.theta2_rad) <= 0.5 * math.pi
    x = stream.filter.kf.x
    assert x[0] == 0.0 and x[1] == 0.5 * math.pi and x[2] == -0.5 * math.pi and np.all(x[3:] == 0.0)
