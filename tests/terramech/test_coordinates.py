"""The estimation coordinates (terramech.coordinates): the map, its inverse and Jacobian, the asinh
cohesion coordinate's two regimes, the legacy c-in-Pa conversion, and its use by the estimate.

Truth: closed forms (asinh's series and asymptote), central differences, Monte Carlo draws, and
casadi's own evaluation of the symbolic map.
"""
import math

import casadi
import numpy as np
import pytest

from terramech import coordinates as tc
from terramech.estimate import SoilEstimate, SoilPrior

LIBRARY_C_PA = (0.0, 170.0, 1040.0, 9650.0, 68950.0)


def _values(c_pa):
    return np.array([1.5e6, 0.8, c_pa, math.radians(30.0), 0.02, 0.4, 0.3, 0.1])


@pytest.mark.parametrize("c_pa", LIBRARY_C_PA)
def test_the_map_round_trips_and_its_jacobian_is_the_derivative(c_pa):
    v = _values(c_pa)
    theta = tc.to_estimation(v)
    np.testing.assert_allclose(tc.from_estimation(theta), v, rtol=1e-12, atol=1e-9)
    h = 1e-6
    numeric = np.array([(tc.from_estimation(theta + h * e) - tc.from_estimation(theta - h * e))[i] / (2 * h)
                        for i, e in enumerate(np.eye(8))])
    np.testing.assert_allclose(tc.jacobian(theta), numeric, rtol=1e-6)


def test_the_cohesion_coordinate_is_linear_near_zero_and_logarithmic_above_c_ref():
    # asinh x = x - x^3 / 6 + ...: at c = 2 Pa (x = 0.01) u = c / c_ref to 2e-5 relative
    assert tc.c_to_coordinate(2.0) == pytest.approx(2.0 / tc.C_REF_PA, rel=2e-5)
    # asinh x = ln(2 x) + 1 / (4 x^2) + ...: at 69 kPa (x = 345) within 3e-6 of ln(2 c / c_ref)
    assert abs(tc.c_to_coordinate(68950.0) - math.log(2 * 68950.0 / tc.C_REF_PA)) < 3e-6
    # the box: c from 0 to 100 kPa, every library c inside
    assert tc.LOWER[tc.C_INDEX] == 0.0 and tc.c_from_coordinate(tc.UPPER[tc.C_INDEX]) == pytest.approx(1e5)
    assert all(tc.LOWER[tc.C_INDEX] <= tc.c_to_coordinate(c) <= tc.UPPER[tc.C_INDEX] for c in LIBRARY_C_PA)


def test_the_symbolic_map_equals_the_numeric_one():
    u = casadi.SX.sym("u")
    f = casadi.Function("c", [u], [tc.c_from_coordinate(u, casadi)])
    g = casadi.Function("u", [u], [tc.c_to_coordinate(u, casadi)])
    for c_pa in LIBRARY_C_PA:
        x = float(tc.c_to_coordinate(c_pa))
        assert float(f(x)) == pytest.approx(c_pa, rel=1e-12, abs=1e-9)
        assert float(g(c_pa)) == pytest.approx(x, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("c_pa, std_pa", [(800.0, 40.0), (5000.0, 200.0), (0.0, 10.0)])
def test_a_legacy_gaussian_is_carried_to_first_order(c_pa, std_pa):
    # a narrow Gaussian in c (Pa) drawn and mapped through asinh: its moments against the conversion
    rng = np.random.default_rng(7)
    mean = _values(c_pa)
    mean[[0, 4]] = np.log(mean[[0, 4]])
    cov = np.diag([0.01, 1e-4, std_pa**2, 1e-4, 0.01, 1e-4, 1e-4, 1e-4])
    cov[1, 2] = cov[2, 1] = 0.5 * 0.01 * std_pa
    m, C, s = tc.convert_legacy_c(mean, cov=cov, std=np.sqrt(np.diag(cov)))
    draws = rng.multivariate_normal(mean, cov, size=200_000)
    u = np.arcsinh(draws[:, 2] / tc.C_REF_PA)
    assert m[2] == pytest.approx(math.asinh(c_pa / tc.C_REF_PA), abs=1e-12)
    assert math.sqrt(C[2, 2]) == pytest.approx(np.std(u), rel=0.02) == pytest.approx(s[2], rel=0.02)
    assert C[1, 2] == pytest.approx(np.cov(draws[:, 1], u)[0, 1], rel=0.05)
    np.testing.assert_array_equal(np.delete(np.delete(C, 2, 0), 2, 1), np.delete(np.delete(cov, 2, 0), 2, 1))


def test_an_estimates_c_interval_is_the_coordinate_interval_mapped_back():
    prior = SoilPrior.generic("sand")
    theta = tc.to_estimation(_values(3000.0))
    cov = np.diag((0.5 * prior.std) ** 2)
    jac = tc.jacobian(theta)
    est = SoilEstimate(names=tc.PARAMETER_NAMES, values=tc.from_estimation(theta), covariance=cov * np.outer(jac, jac),
                       identifiable=np.ones(8, bool), prior_std=prior.std, residual_rms=1.0, samples_used=10,
                       rejected={}, solver_status="test", success=True, est_values=theta, est_covariance=cov,
                       std_ratio=np.full(8, 0.5))
    lo, hi = est.interval("c")
    u, s = theta[2], 0.5 * prior.std[2]
    assert (lo, hi) == pytest.approx((tc.C_REF_PA * math.sinh(u - 2 * s), tc.C_REF_PA * math.sinh(u + 2 * s)))
    assert hi - 3000.0 > 3000.0 - lo  # skewed as a log scale is above c_ref
    assert est.as_dict()["estimation"]["coordinates"][2] == "asinh_c"
    assert est.as_dict()["estimation"]["c_ref_pa"] == tc.C_REF_PA
    # near c = 0 the lower end is the box's c = 0
    theta0 = tc.to_estimation(_values(50.0))
    est0 = SoilEstimate(**{**est.__dict__, "est_values": theta0, "values": tc.from_estimation(theta0)})
    assert est0.interval("c")[0] == 0.0
