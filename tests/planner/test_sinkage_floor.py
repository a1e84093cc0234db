"""The setpoint's sinkage floor (planner.SetpointConfig.sinkage_floor_m) on soils that answer the
load by a known power law z = z_ref (F / F_ref)^(1 / m): where the floor must settle, what it must
leave alone, and the limits it must keep."""
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import PlannerError
from planner.passability import PARAMETER_NAMES
from planner.setpoint import ForceSetpoint, SetpointConfig

FLOOR_M = 0.0048
LIMIT_M = 0.044
BASELINE_N = 45.0


def _unresolved(n):
    """An estimate the until_resolved excitation steps on, with the sinkage exponent n."""
    return SimpleNamespace(identifiable=np.ones(len(PARAMETER_NAMES), bool), std_ratio=np.ones(len(PARAMETER_NAMES)),
                           names=PARAMETER_NAMES, resolved=lambda name: False,
                           value=lambda name: n if name == "n" else math.nan)


def _load_for(z_m, z_at_baseline_m, m):
    """The load that gives z_m on the power-law soil that sinks z_at_baseline_m at the baseline."""
    return BASELINE_N * (z_m / z_at_baseline_m) ** m


def _loop(cfg, z_at_baseline_m, m, seconds, estimate=None, dt=0.1, soil_change=None):
    """Run the setpoint on the soil; the measured load is the command (an ideal force loop).
    ``soil_change`` = (t_s, z_at_baseline_m): from t_s the soil turns into that one over 1.5 s (the
    wheel rolling onto it, about a contact length at 3 cm/s). Returns [(t, force, z, mode)]."""
    sp = ForceSetpoint(BASELINE_N, cfg, initial_force_n=BASELINE_N)
    out, f, z_b = [], BASELINE_N, z_at_baseline_m
    for k in range(int(round(seconds / dt))):
        t = k * dt
        if soil_change is not None:
            share = min(max((t - soil_change[0]) / 1.5, 0.0), 1.0)
            z_b = z_at_baseline_m + share * (soil_change[1] - z_at_baseline_m)
        z = z_b * (f / BASELINE_N) ** (1.0 / m)
        cmd = sp.update(t, probe_sinkage_m=z, estimate=estimate, load_n=f)
        out.append((t, cmd.force_n, z, cmd.mode))
        f = cmd.force_n
    return out


@pytest.mark.parametrize("m", [0.6, 1.0, 1.5])  # n + 1/2 for n = 0.1 .. 1
def test_floor_settles_the_sinkage_at_the_floor_on_a_firm_soil(m):
    """A clayey soil that sinks 2.5 mm at the baseline: the load rises to the closed-form load that
    gives the floor, F = F_b (z_floor / z_b)^m, and holds there, whatever the soil's exponent
    against the floor's default step exponent (n + 1/2 = 1 without an estimate)."""
    cfg = SetpointConfig(probe_sinkage_limit_m=LIMIT_M, sinkage_floor_m=FLOOR_M)
    z_b = 0.0032
    want = _load_for(FLOOR_M, z_b, m)
    assert want < cfg.floor_max_factor * BASELINE_N
    run = _loop(cfg, z_b, m, seconds=20.0)
    t, f, z, mode = run[-1]
    assert f == pytest.approx(want, rel=0.02)
    assert z == pytest.approx(FLOOR_M, rel=0.02)
    assert mode == "sinkage_floor"
    assert max(r[1] for r in run) <= want * 1.05  # no overshoot worth the name


def test_floor_is_capped_at_its_factor_of_the_baseline():
    """A soil so firm that the floor would need 4x the baseline: the load stops at 2x."""
    cfg = SetpointConfig(probe_sinkage_limit_m=LIMIT_M, sinkage_floor_m=FLOOR_M)
    z_b = FLOOR_M / 4.0
    run = _loop(cfg, z_b, 1.0, seconds=20.0)
    assert max(r[1] for r in run) <= cfg.floor_max_factor * BASELINE_N + 1e-9
    assert run[-1][1] == pytest.approx(cfg.floor_max_factor * BASELINE_N, rel=0.01)


def test_floor_leaves_a_deep_soil_alone():
    """A soil that sinks past the floor at the baseline: every command is the one without a floor."""
    with_floor = SetpointConfig(probe_sinkage_limit_m=LIMIT_M, sinkage_floor_m=FLOOR_M, excitation="until_resolved")
    without = SetpointConfig(probe_sinkage_limit_m=LIMIT_M, excitation="until_resolved")
    a = _loop(with_floor, 0.012, 1.2, seconds=15.0, estimate=_unresolved(0.7))
    b = _loop(without, 0.012, 1.2, seconds=15.0, estimate=_unresolved(0.7))
    assert [r[1] for r in a] == [r[1] for r in b]
    assert {r[3] for r in a} == {"excite_up", "excite_down"}


def test_excitation_steps_above_the_floor():
    """Load steps on the firm soil: the down step sits at the floor's load (the sinkage at the
    floor), the up step 30 % above it, so the steps keep their ratio and the camera its strip.
    (The floor's step reads the estimate's n; with a wrong one the up steps pull it low.)"""
    cfg = SetpointConfig(probe_sinkage_limit_m=LIMIT_M, sinkage_floor_m=FLOOR_M, excitation="until_resolved")
    z_b, m = 0.0025, 1.0
    want = _load_for(FLOOR_M, z_b, m)
    run = _loop(cfg, z_b, m, seconds=30.0, estimate=_unresolved(m - 0.5))
    late = [r for r in run if r[0] >= 12.0]
    forces = np.array([r[1] for r in late])
    zs = np.array([r[2] for r in late])
    assert forces.min() == pytest.approx(want, rel=0.05)
    assert forces.max() == pytest.approx(1.3 * forces.min(), rel=0.05)
    assert zs.min() >= 0.95 * FLOOR_M
    assert {r[3] for r in late} == {"excite_up", "excite_down"}


def test_floor_lets_go_after_a_seam_onto_soft_soil():
    """Floor-raised load on a firm soil, then a soil that would sink past the limit under it: the
    floor lets go and the guard cuts as it sinks: the sinkage stays under the limit, and the load
    returns to the baseline, which the new soil carries under the guard's start."""
    cfg = SetpointConfig(probe_sinkage_limit_m=LIMIT_M, sinkage_floor_m=FLOOR_M)
    m = 1.0
    run = _loop(cfg, 0.002, m, seconds=25.0, soil_change=(12.0, 0.025))  # 2x baseline there would sink 50 mm
    before = [r for r in run if r[0] < 12.0]
    after = [r for r in run if r[0] >= 12.0]
    assert before[-1][1] > 1.5 * BASELINE_N  # the floor had raised the load
    assert max(r[2] for r in after) < LIMIT_M
    assert after[-1][1] == pytest.approx(BASELINE_N, rel=1e-3) and after[-1][3] == "baseline"
    assert after[-1][2] < cfg.guard_start_frac * LIMIT_M


@settings(max_examples=100, deadline=None)
@given(steps=st.lists(st.tuples(st.floats(0.0, 0.3), st.one_of(st.floats(-0.01, 0.06), st.just(math.nan)),
                                st.one_of(st.floats(0.0, 200.0), st.just(math.nan))), min_size=1, max_size=80))
def test_floor_keeps_the_limits(steps):
    """Random sinkage and load readings: the command stays in the force band, under the floor's
    cap or the baseline whichever is higher, within the rate limits, and never rises without a
    sinkage reading."""
    cfg = SetpointConfig(probe_sinkage_limit_m=LIMIT_M, sinkage_floor_m=FLOOR_M)
    sp = ForceSetpoint(BASELINE_N, cfg)
    t, prev = 0.0, sp.force_n
    for dt, z, load in steps:
        t += dt
        cmd = sp.update(t, probe_sinkage_m=z, load_n=load)
        assert cfg.force_min_n <= cmd.force_n <= cfg.floor_max_factor * BASELINE_N + 1e-9
        assert cmd.force_n - prev <= cfg.rate_up_n_per_s * dt + 1e-9
        assert prev - cmd.force_n <= cfg.rate_down_n_per_s * dt + 1e-9
        if not math.isfinite(z):
            assert cmd.force_n <= prev + 1e-12
        prev = cmd.force_n


@pytest.mark.parametrize("kw, key", [
    ({"sinkage_floor_m": -0.001}, "sinkage_floor_m"),
    ({"sinkage_floor_m": 0.03}, "sinkage_floor_m"),  # at the guard's start (0.7 x 0.03 = 0.021)
    ({"sinkage_floor_m": 0.004, "floor_max_factor": 0.5}, "floor_max_factor"),
    ({"sinkage_floor_m": 0.004, "floor_tau_s": 0.0}, "floor_tau_s"),
])
def test_floor_config_errors_name_the_key(kw, key):
    with pytest.raises(PlannerError, match=key):
        SetpointConfig(**kw)
