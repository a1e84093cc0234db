"""Quadrature: the node count is chosen here, and checked against adaptive quad and casadi."""
import casadi
import numpy as np
import pytest

import terramech as tm
from terramech import symbolic
from terramech.equations import DEFAULT_NODES
from terramech.reference import reference_forces

SOILS = [tm.load_soil(name) for name in tm.list_soils()]
CANDIDATES = (8, 10, 12, 14, 16, 20, 24, 32)
#: Convergence target: 10x below the 1e-6 agreement the cross-check below demands.
TOLERANCE = 1e-7


def _relative_error(fast, ref):
    """Max error of (W, DP, T); DP is scaled by W because it crosses zero near the free-rolling slip."""
    fast, ref = np.asarray(fast), np.asarray(ref)
    scale = np.array([ref[0], ref[0], ref[2]])
    return float(np.max(np.abs(fast - ref) / scale))


def _grid_cases(wheel):
    """Corners and middle of the domain, for every soil: small and large theta1, zero and high slip."""
    cases = []
    for soil in SOILS:
        for theta1, slip, theta2 in ((0.05, 0.0, 0.0), (0.4, 0.05, 0.1), (0.9, 0.3, 0.0),
                                     (1.3, 0.6, 0.4), (np.pi / 2, 0.95, np.pi / 2)):
            cases.append((soil, theta1, slip, theta2))
    return cases


def test_default_node_count_is_the_smallest_that_converges(probe_wheel):
    wheel = probe_wheel
    cases = _grid_cases(wheel)
    refs = [reference_forces(t1, s, t2, soil, wheel.radius_m, wheel.width_m) for soil, t1, s, t2 in cases]
    worst = {}
    for nodes in CANDIDATES:
        errors = []
        for (soil, t1, s, t2), ref in zip(cases, refs):
            f = tm.wheel_forces(theta1_rad=t1, slip=s, theta2_rad=t2, soil=soil, wheel=wheel, nodes=nodes)
            errors.append(_relative_error([f.load_n, f.drawbar_pull_n, f.torque_nm], ref))
        worst[nodes] = max(errors)
    chosen = min(n for n in CANDIDATES if worst[n] <= TOLERANCE)
    assert chosen == DEFAULT_NODES, worst
    # The error must keep falling past the choice: a plateau would mean the reference limits us.
    assert worst[32] < worst[DEFAULT_NODES] / 10, worst


def test_agrees_with_adaptive_quad_at_random_points(probe_wheel):
    rng = np.random.default_rng(20240603)
    wheels = [probe_wheel, tm.load_wheel("azimi2013_wheel")]
    for _ in range(60):
        soil = SOILS[rng.integers(len(SOILS))]
        wheel = wheels[rng.integers(len(wheels))]
        theta1 = rng.uniform(0.02, np.pi / 2)
        slip = rng.uniform(0.0, 0.99)
        theta2 = rng.uniform(0.0, theta1)  # rebound ratio <= 1; theta2 > theta1 is tested in test_validation
        ref = reference_forces(theta1, slip, theta2, soil, wheel.radius_m, wheel.width_m)
        f = tm.wheel_forces(theta1_rad=theta1, slip=slip, theta2_rad=theta2, soil=soil, wheel=wheel)
        err = _relative_error([f.load_n, f.drawbar_pull_n, f.torque_nm], ref)
        assert err <= 1e-6, (soil.name, theta1, slip, theta2, err)


@pytest.mark.parametrize("form", ["bekker", "reece"])
def test_casadi_matches_numpy_to_1e12(form, probe_wheel):
    fn = symbolic.forces_function(form)
    soils = [s for s in SOILS if s.form == form]
    rng = np.random.default_rng(7)
    for soil in soils:
        theta1, slip = rng.uniform(0.05, 1.5), rng.uniform(0.0, 0.9)
        theta2 = rng.uniform(0.0, theta1)
        sym_soil = symbolic.SymbolicSoil(form=form, **{k: getattr(soil, k) for k in
                                                        ("kc", "kphi", "k1", "k2", "n0", "n1", "c", "phi_rad",
                                                         "K", "c1", "c2")})
        out = fn(theta1, slip, theta2, *sym_soil.parameters(), probe_wheel.radius_m, probe_wheel.width_m)
        f = tm.wheel_forces(theta1_rad=theta1, slip=slip, theta2_rad=theta2, soil=soil, wheel=probe_wheel)
        np.testing.assert_allclose([float(v) for v in out], [f.load_n, f.drawbar_pull_n, f.torque_nm],
                                   rtol=1e-12, atol=1e-12 * abs(float(f.load_n)))


def test_casadi_expression_is_differentiable_in_theta1(probe_wheel):
    """The estimator needs gradients: dW/dtheta1 from casadi equals a central difference of numpy."""
    soil = tm.load_soil("mars_simulant_zhou2023")
    theta1 = casadi.SX.sym("theta1")
    load, _, _ = symbolic.wheel_forces_casadi(theta1_rad=theta1, slip=0.2, soil=soil, wheel=probe_wheel)
    grad = casadi.Function("g", [theta1], [casadi.gradient(load, theta1)])
    x, h = 0.6, 1e-6
    fd = (tm.wheel_forces(theta1_rad=x + h, slip=0.2, soil=soil, wheel=probe_wheel).load_n
          - tm.wheel_forces(theta1_rad=x - h, slip=0.2, soil=soil, wheel=probe_wheel).load_n) / (2 * h)
    assert float(grad(x)) == pytest.approx(fd, rel=1e-6)
