"""Passability model: verdict agreement with the truth, calibration, width carry-over, bad input."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

import terramech as tm
from planner import PlannerError
from planner.passability import PassabilityModel, SoilBelief, Verdict, WidthTransfer, verdict_codes, _soil_from_coords, _performance

from planner_helpers import PROBE_WIDTH_M, honest_cov, true_coords

SLOPES = np.radians(np.arange(0.0, 21.0, 1.0))


def _agreement(model, probe_width_m, *, c_frac, draws=4, seed=0):
    """Verdict from estimates (drawn around the truth) against the truth, over soils x slopes."""
    rng = np.random.default_rng(seed)
    agree = total = wrong_way = 0
    for name in tm.list_soils():
        soil = tm.load_soil(name)
        truth = model.predict(soil, SLOPES)  # the library soil itself (its own width law)
        true_code = np.where(truth.go, Verdict.GO, Verdict.NO_GO)
        cov = honest_cov(float(soil.c), c_frac=c_frac)
        means = rng.multivariate_normal(true_coords(soil, probe_width_m), cov, size=draws, method="cholesky")
        beliefs = [SoilBelief(mean=m, cov=cov, width_m=probe_width_m, n1=float(soil.n1)) for m in means]
        codes = verdict_codes(model.p_go_table(beliefs, SLOPES))
        decided = np.abs(truth.margin) > 0.1
        agree += int((codes == true_code)[:, decided].sum())
        total += int(decided.sum()) * draws
        wrong_way += int(((codes != true_code) & (codes != Verdict.UNKNOWN))[:, decided].sum())
    return agree / total, wrong_way, total


def test_verdict_agreement_equal_widths(model, rover):
    """Propagation: estimate at the rover width, estimator-like covariance -> >= 99 % agreement."""
    share, wrong_way, total = _agreement(model, rover.wheel_width_m, c_frac=0.08)
    assert total > 1500
    assert wrong_way == 0
    assert share >= 0.99, share


@pytest.mark.slow
def test_verdict_agreement_probe_width(model):
    """Probe width 53 mm -> rover 160 mm: the width exponent costs decisions (UNKNOWN), never a wrong way."""
    share, wrong_way, _ = _agreement(model, PROBE_WIDTH_M, c_frac=0.15)
    assert wrong_way == 0
    assert share >= 0.95, share


def test_calibration_reliability(model, rover):
    """Reliability diagram on a seeded Monte Carlo set: |observed - predicted| <= 0.1 per populated bin."""
    rng = np.random.default_rng(7)
    names = tm.list_soils()
    slopes = np.radians(np.arange(0.0, 20.1, 2.0))
    n_trials = 600
    ln_ratio = model.ln_width_ratio(PROBE_WIDTH_M)
    p_all, go_all = [], []
    spread = np.array([0.15, 0.05, 0.0, math.radians(1.0), 0.1, 0.03, 0.03])
    truths, beliefs = [], []
    for i in range(n_trials):
        soil = tm.load_soil(names[i % len(names)])
        x = true_coords(soil) + rng.normal(0.0, spread)
        x[2] = float(soil.c) * math.exp(rng.normal(0.0, 0.2))
        e = rng.normal(model.width_transfer.exponent_mean, model.width_transfer.exponent_std)
        truths.append(np.append(x, e))
        cov = honest_cov(float(x[2]), c_frac=0.15, scale=2.0)
        beliefs.append(SoilBelief(mean=rng.multivariate_normal(x, cov, method="cholesky"), cov=cov, width_m=PROBE_WIDTH_M))
    truth_soil = _soil_from_coords(np.array(truths)[:, None, :], 0.0, ln_ratio)
    go = _performance(truth_soil, rover, slopes, model.nodes).go  # (n_trials, n_slopes)
    p = model.p_go_table(beliefs, slopes)
    p_all, go_all = p.ravel(), go.ravel()
    # Five bins of 0.2: about 100 cases per inner bin (cases of one trial share a truth).
    edges = np.linspace(0.0, 1.0, 6)
    idx = np.clip(np.digitize(p_all, edges) - 1, 0, 4)
    errors, table = [], []
    for b in range(5):
        sel = idx == b
        table.append((int(sel.sum()), round(float(p_all[sel].mean()), 3) if sel.any() else None,
                      round(float(go_all[sel].mean()), 3) if sel.any() else None))
        if sel.sum() >= 50:
            errors.append(abs(go_all[sel].mean() - p_all[sel].mean()))
    print("reliability bins (count, predicted, observed):", table)
    mid = ((p_all > 0.1) & (p_all < 0.9)).sum()
    assert mid >= 100, mid  # the set has uncertain cases, not only easy ones
    assert len(errors) >= 4
    assert max(errors) <= 0.1, errors
    brier = np.mean((p_all - go_all) ** 2)
    assert brier < np.mean((go_all.mean() - go_all) ** 2)


def test_unscented_matches_sampling(rover, belief_of):
    b = belief_of("wong2008_north_gower_clayey_loam")
    slopes = np.radians([4.0, 8.0, 10.0, 12.0])
    p_ut = PassabilityModel(rover).p_go_table([b], slopes)[0]
    p_mc = PassabilityModel(rover, method="sampling", n_samples=2000, seed=3).p_go_table([b], slopes)[0]
    np.testing.assert_allclose(p_ut, p_mc, atol=0.05)


def test_equal_widths_drop_width_term(rover, belief_of):
    """With probe width = rover width the width exponent has no effect, whatever its prior."""
    b = belief_of("wong2008_rubicon_sandy_loam", width_m=rover.wheel_width_m)
    slopes = np.radians([0.0, 3.0, 6.0])
    a = PassabilityModel(rover, width_transfer=WidthTransfer(0.0, 0.01)).p_go_table([b], slopes)
    c = PassabilityModel(rover, width_transfer=WidthTransfer(-0.5, 0.5)).p_go_table([b], slopes)
    np.testing.assert_array_equal(a, c)
    assert PassabilityModel(rover).ln_width_ratio(rover.wheel_width_m) == 0.0
    # ... and at the probe width it does matter.
    bp = belief_of("wong2008_rubicon_sandy_loam")
    a = PassabilityModel(rover, width_transfer=WidthTransfer(0.0, 0.01)).p_go_table([bp], slopes)
    c = PassabilityModel(rover, width_transfer=WidthTransfer(-0.5, 0.5)).p_go_table([bp], slopes)
    assert np.max(np.abs(a - c)) > 0.05


def test_prediction_against_solve_load(model, rover):
    """Independent check: at the reported slip the terramech drawbar pull equals the requirement."""
    soil = tm.load_soil("wong2008_north_gower_clayey_loam")
    pred = model.predict(soil, math.radians(5.0))
    s = float(pred.slip_required)
    assert 0.0 < s < rover.slip_limit
    r = tm.solve_load(load_n=rover.wheel_load_n * math.cos(math.radians(5.0)), slip=s, soil=soil,
                      wheel=rover.wheel())
    need = rover.wheel_load_n * (math.sin(math.radians(5.0)) + rover.drawbar_pull_margin_frac)
    assert float(r.drawbar_pull_n) == pytest.approx(need, rel=0.02)
    assert float(pred.sinkage_m) == pytest.approx(float(r.sinkage_m), rel=0.01)
    assert float(pred.torque_nm) == pytest.approx(float(r.torque_nm), rel=0.01)


def test_assessment_reasons_and_margins(model, belief_of):
    a = model.assess(belief_of("wong2008_north_gower_clayey_loam"), math.radians(2.0))
    assert a.verdict == Verdict.GO and a.p_go >= 0.95
    assert a.binding in ("slip", "sinkage", "torque")
    assert set(a.margins) == {"slip", "sinkage", "torque"}
    assert any("slip needed" in r for r in a.reasons) and any("probe width" in r for r in a.reasons)
    assert sum(a.variance_shares.values()) == pytest.approx(1.0)
    a = model.assess(belief_of("wong2008_snow_us"), 0.0)
    assert a.verdict == Verdict.NO_GO and a.binding == "capacity"


def test_non_positive_definite_covariance_is_named(model):
    est = SimpleNamespace(est_values=np.zeros(7) + [14.0, 1.0, 500.0, 0.5, -4.0, 0.3, 0.3],
                          est_covariance=np.diag([0.01, 0.01, 100.0, 1e-4, 0.01, -1e-4, 1e-4]), width_m=0.0533)
    with pytest.raises(PlannerError, match="est_covariance is not positive definite"):
        model.assess(est)
    est.est_covariance = np.full((7, 7), np.nan)
    with pytest.raises(PlannerError, match="est_covariance"):
        model.assess(est)
    with pytest.raises(PlannerError, match="est_values"):
        model.assess(SimpleNamespace(est_values=[1.0], est_covariance=np.eye(7), width_m=0.05))


@pytest.mark.parametrize("slope", [math.nan, -0.1, 2.0])
def test_bad_slope_is_named(model, belief_of, slope):
    with pytest.raises(PlannerError, match="slope_rad"):
        model.assess(belief_of("wong2008_lete_sand"), slope)
