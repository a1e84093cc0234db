"""Information-optimal excitation: limits under random streams (hypothesis), the design against the
fixed +-50 % steps on a generated stream, and its information against the window estimator's."""
import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import terramech as tm
from planner import PlannerError
from planner.bench import _gaussian_estimate, excitation_stream
from planner.excitation import ExcitationDesign, design_for
from planner.passability import PARAMETER_NAMES as NAMES
from planner.passability import Verdict
from planner.rover import load_rover
from planner.setpoint import EXCITATION_MODES, ForceSetpoint, SetpointConfig
from terramech.estimate import DEFAULT_PRIOR_STD, _to_estimation, _true_values
from terramech.stream import simulate_stream

WHEEL = tm.load_wheel("probe_wheel")
SOILS = ("hit_lss1_ding2015", "shibly2005_dry_sand", "dlr_mars_simulant", "wong2008_rubicon_sandy_loam")
_DESIGN = design_for(WHEEL, load_rover("reference_rover"))


def _truth(name):
    _, truth = simulate_stream(tm.load_soil(name), WHEEL, load_n=np.full(2, 40.0), slip=np.full(2, 0.2), seed=0)
    return _to_estimation(_true_values(truth))


TRUTHS = {name: _truth(name) for name in SOILS}

config_st = st.builds(
    lambda lo, span, up, down, dwell, frac, smin, sspan, srate, ctrl, exc: SetpointConfig(
        force_min_n=lo, force_max_n=lo + span, rate_up_n_per_s=up, rate_down_n_per_s=down, dwell_s=dwell,
        step_fraction=frac, slip_min=smin, slip_max=smin + sspan, slip_baseline=smin + 0.5 * sspan,
        slip_rate_per_s=srate, slip_control=ctrl, excitation=exc, probe_sinkage_limit_m=0.044),
    st.floats(1.0, 20.0), st.floats(10.0, 150.0), st.floats(1.0, 80.0), st.floats(1.0, 120.0),
    st.floats(0.2, 4.0), st.floats(0.0, 0.8), st.floats(0.0, 0.4), st.floats(0.05, 0.5), st.floats(0.01, 0.5),
    st.sampled_from(("schedule", "limb")), st.sampled_from(EXCITATION_MODES))
assessment_st = st.one_of(st.none(), st.builds(
    lambda p, mu, sd: SimpleNamespace(verdict=Verdict.UNKNOWN, p_go=p, variance_shares={n: 1 / 8 for n in NAMES},
                                      margin_mean=dict(zip(("traction", "sinkage", "torque"), mu)),
                                      margin_std=dict(zip(("traction", "sinkage", "torque"), sd))),
    st.floats(0.06, 0.94), st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
    st.lists(st.floats(0.01, 0.5), min_size=3, max_size=3)))
estimate_st = st.one_of(st.none(), st.builds(
    lambda soil, shift, shrink: _gaussian_estimate(TRUTHS[soil] + 0.3 * DEFAULT_PRIOR_STD * np.asarray(shift),
                                                   np.diag((DEFAULT_PRIOR_STD * shrink) ** 2), WHEEL.width_m),
    st.sampled_from(SOILS), st.lists(st.floats(-1.0, 1.0), min_size=8, max_size=8),
    st.floats(0.02, 1.0)))
step_st = st.tuples(
    st.floats(-0.05, 0.6),  # dt (negative: the clock going backwards)
    st.one_of(st.floats(-0.01, 0.06), st.just(math.nan)),  # probe sinkage, m
    st.one_of(st.floats(0.0, 0.9), st.just(math.nan)))  # measured slip


@settings(max_examples=60, deadline=None)
@given(cfg=config_st, baseline=st.floats(5.0, 150.0), est=estimate_st, assessment=assessment_st,
       steps=st.lists(step_st, min_size=1, max_size=40))
def test_command_stays_within_limits(cfg, baseline, est, assessment, steps):
    sp = ForceSetpoint(baseline, cfg, initial_force_n=baseline, design=_DESIGN)
    z0 = cfg.guard_start_frac * cfg.probe_sinkage_limit_m
    t, prev, prev_slip, clock = 0.0, sp.force_n, sp.slip, None
    for dt, z, slip in steps:
        t_new = t + dt
        cmd = sp.update(t_new, probe_sinkage_m=z, estimate=est, assessment=assessment, load_n=prev, slip=slip)
        elapsed = 0.0 if clock is None else max(t_new - clock, 0.0)
        clock = t_new if clock is None else max(clock, t_new)
        assert cfg.force_min_n <= cmd.force_n <= cfg.force_max_n
        assert cmd.force_n - prev <= cfg.rate_up_n_per_s * elapsed + 1e-9
        assert prev - cmd.force_n <= cfg.rate_down_n_per_s * elapsed + 1e-9
        if not math.isfinite(z) or z > z0:  # no sinkage reading, or past the guard's start: no increase
            assert cmd.force_n <= prev + 1e-12
        if cfg.slip_control == "schedule":
            assert math.isnan(cmd.slip)
        else:
            assert cfg.slip_min <= cmd.slip <= cfg.slip_max
            assert abs(cmd.slip - prev_slip) <= cfg.slip_rate_per_s * elapsed + 1e-12
        prev, prev_slip = cmd.force_n, cmd.slip
        t = max(t, t_new)


def test_config_errors_name_the_key():
    for kw, key in ((dict(slip_control="wheel"), "slip_control"), (dict(slip_min=0.5, slip_max=0.4), "slip_max"),
                    (dict(slip_max=0.97), "slip_max"), (dict(slip_rate_per_s=0.0), "slip_rate_per_s"),
                    (dict(slip_baseline=0.6), "slip_baseline"), (dict(excitation="greedy"), "excitation")):
        with pytest.raises(PlannerError, match=rf"SetpointConfig\.{key}"):
            SetpointConfig(**kw)
    with pytest.raises(PlannerError, match="needs a design"):
        ForceSetpoint(45.0, SetpointConfig(excitation="optimal"))


def test_fixed_steps_with_a_limb_slip_visit_the_four_corners():
    cfg = SetpointConfig(excitation="until_resolved", slip_control="limb", dwell_s=5.0, slip_rate_per_s=1.0)
    est = _gaussian_estimate(TRUTHS["hit_lss1_ding2015"], np.diag(DEFAULT_PRIOR_STD**2), WHEEL.width_m)
    sp = ForceSetpoint(45.0, cfg, initial_force_n=45.0)
    seen = set()
    for k in range(200):
        cmd = sp.update(0.1 * k, probe_sinkage_m=0.01, estimate=est, load_n=sp.force_n)
        if k % 50 == 49:  # the end of each dwell: load and slip have settled
            seen.add((round(cmd.force_n / 45.0, 2), round(cmd.slip, 2)))
    assert seen == {(1.3, 0.05), (0.7, 0.05), (1.3, 0.5), (0.7, 0.5)}


@pytest.fixture(scope="module")
def streams():
    return {(exc, ctrl): excitation_stream(exc, slip_control=ctrl)
            for exc, ctrl in (("until_resolved", "schedule"), ("optimal_until_resolved", "schedule"),
                              ("until_resolved", "limb"), ("optimal", "limb"), ("optimal_until_resolved", "limb"))}


def _posterior(design, x, prior, loads, slips):
    """(P0^-1 + sum_k M(load_k, slip_k))^-1 from the design's Jacobians."""
    M, _ = design.information(x, loads, slips)
    return np.linalg.inv(np.linalg.inv(prior) + np.nan_to_num(M).sum(axis=0))


@pytest.mark.parametrize("slip_control", ["schedule", "limb"])
def test_optimal_beats_fixed_steps_when_characterising(streams, slip_control):
    # the tolerance-weighted variances of k_eq, n, c, phi after the same number of samples
    fixed, opt = streams[("until_resolved", slip_control)], streams[("optimal_until_resolved", slip_control)]
    design, x, prior = fixed["design"], fixed["truth"], fixed["prior"]
    q = design.parameter_weights(fixed["estimate"])
    crit = {name: float(q @ np.diag(_posterior(design, x, prior, r["load_n"], r["slip"])))
            for name, r in (("fixed", fixed), ("optimal", opt))}
    assert len(fixed["load_n"]) == len(opt["load_n"])
    assert crit["optimal"] < 0.9 * crit["fixed"], crit


def test_optimal_beats_fixed_steps_on_the_margin(streams):
    fixed = streams[("until_resolved", "schedule")]
    design, x, prior = fixed["design"], fixed["truth"], fixed["prior"]
    # the verdict's margin, the limb setting the slip: c-optimal on the binding margin
    fixed, opt = streams[("until_resolved", "limb")], streams[("optimal", "limb")]
    g, _ = design.margin_gradient(fixed["estimate"])
    var = {name: float(g @ _posterior(design, x, prior, r["load_n"], r["slip"]) @ g)
           for name, r in (("fixed", fixed), ("optimal", opt))}
    assert var["optimal"] < 0.7 * var["fixed"], var


def test_design_information_matches_the_window_estimator(streams):
    """Independent check: the window estimator's Gauss-Newton posterior at the truth (casadi's
    derivatives, its own latent elimination) on a noise-free stream of the optimal sequence,
    against the design's (P0^-1 + sum M)^-1 (its covariance inflation by the mismatch test, which
    a noise-free stream trips, divided out)."""
    from terramech.bench import bound_sd
    from terramech.estimate import MeasurementNoise, SoilPrior, WindowEstimator
    from terramech.stream import StreamNoise

    r = streams[("optimal_until_resolved", "schedule")]
    quiet = StreamNoise(sinkage_m=1e-12, angle_rad=1e-12, force_frac=1e-12, slip=1e-12, outlier_frac=0.0)
    samples, truth = simulate_stream(tm.load_soil("hit_lss1_ding2015"), WHEEL, load_n=r["load_n"], slip=r["slip"],
                                     seed=0, noise=quiet)
    nominal = StreamNoise()
    samples = [dataclasses.replace(s, sinkage_std_m=nominal.sinkage_m, theta1_std_rad=nominal.angle_rad,
                                   theta2_std_rad=nominal.angle_rad) for s in samples]
    est = WindowEstimator(truth.wheel, SoilPrior(mean=r["truth"], name="truth"), window=len(samples),
                          noise=MeasurementNoise(learn_scale=False, serial_correlation=False))
    sd_est = bound_sd(est.update(samples))[0][:4]
    sd_design = np.sqrt(np.diag(_posterior(r["design"], r["truth"], r["prior"], r["load_n"], r["slip"])))[:4]
    assert sd_design == pytest.approx(sd_est, rel=0.05)


def test_design_respects_the_sinkage_limit():
    x = TRUTHS["dlr_mars_simulant"]
    est = _gaussian_estimate(x, np.diag(DEFAULT_PRIOR_STD**2), WHEEL.width_m)
    loads = np.linspace(10.0, 120.0, 12)
    _, z = _DESIGN.information(x, loads, 0.2)
    limit = float(np.nanmedian(z))
    choice = _DESIGN.choose(est, loads, 0.2, 30.0, criterion="parameters", sinkage_max_m=limit)
    assert np.all(np.isinf(choice.values[z > limit]))
    assert _DESIGN.entry_angle(x, choice.load_n, 0.2) <= math.acos(1.0 - limit / WHEEL.radius_m) + 1e-9
    with pytest.raises(PlannerError, match="no candidate"):
        _DESIGN.choose(est, loads, 0.2, 30.0, criterion="parameters", sinkage_max_m=1e-6)
    with pytest.raises(PlannerError, match="criterion"):
        _DESIGN.choose(est, loads, 0.2, 30.0, criterion="d-optimal")
    with pytest.raises(PlannerError, match="passability model"):
        ExcitationDesign(WHEEL).choose(est, loads, 0.2, 30.0, criterion="margin")


def test_the_onboard_chain_runs_the_optimal_policy():
    """probe_chain(excitation="optimal") on a generated stream: the setpoint designs at its
    decision points (the reason names the criterion) and its commands stay in the band."""
    from planner.onboard import probe_chain
    from terramech.stream import load_schedule, slip_schedule

    chain = probe_chain(WHEEL, load_rover("reference_rover"), prior_name="generic", geometry_bias_share=0.0,
                        excitation="optimal_until_resolved", step_fraction=0.5)
    samples, _ = simulate_stream(tm.load_soil("hit_lss1_ding2015"), WHEEL, load_n=load_schedule(60, 45.3),
                                 slip=slip_schedule(60), seed=3)
    cfg = chain.setpoint.config
    reasons = set()
    for s in samples:
        cmd = chain.step(s).command
        assert cfg.force_min_n <= cmd.force_n <= cfg.force_max_n
        reasons.add(cmd.reason.split(":")[0])
    assert any(r.startswith("parameters-optimal load") for r in reasons), reasons
    assert chain.setpoint.last_design is not None and chain.setpoint.last_design.solve_ms > 0.0


def test_a_flat_margin_falls_back_to_the_parameters_criterion():
    class FlatMargin(ExcitationDesign):
        def margin_gradient(self, estimate, assessment=None):
            return np.zeros(len(NAMES)), "traction"

    est = _gaussian_estimate(TRUTHS["hit_lss1_ding2015"], np.diag(DEFAULT_PRIOR_STD**2), WHEEL.width_m)
    sp = ForceSetpoint(45.0, SetpointConfig(excitation="optimal"), initial_force_n=45.0, design=FlatMargin(WHEEL))
    cmd = sp.update(0.0, probe_sinkage_m=0.01, estimate=est, load_n=45.0)
    assert cmd.reason.startswith("parameters-optimal load") and sp.last_design.criterion == "parameters"
    sp = ForceSetpoint(45.0, SetpointConfig(excitation="optimal"), initial_force_n=45.0, design=_DESIGN)
    assert sp.update(0.0, probe_sinkage_m=0.01, estimate=est, load_n=45.0).reason.startswith("margin-optimal")
