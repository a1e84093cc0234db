"""The integral model approaches Bekker's closed-form static sinkage for shallow sinkage.

Conditions: zero slip, theta2 = 0, no shear (c = 0, phi -> 0) and theta_m -> 0 (c1 = c2 = 0, so
the normal stress is the plate law along the whole front, as in Bekker's derivation).

Tolerance and why: Bekker replaces the rim by a parabola and the contact chord by sqrt(D z), both
first order in z/D, so the relative sinkage difference must shrink like z/D; we allow |error| <=
z/D. His integral of (1 - t^2)^n is also replaced by the first binomial term (3 - n)/3, which is
exact only for n = 0 and n = 1. For other n the limit is off by the known factor
[(3 - n) / (3 B(n))]^(2 / (2n + 1)), B(n) = sqrt(pi) Gamma(n + 1) / (2 Gamma(n + 3/2)), which
the test applies; for the n = 1 soil it is exactly 1.
"""
import numpy as np
import pytest
from scipy.special import gamma

import terramech as tm

SOIL_NAMES = tm.list_soils()


def _shear_free(soil):
    moduli = {"kc": soil.kc, "kphi": soil.kphi} if soil.form == "bekker" else {"k1": soil.k1, "k2": soil.k2}
    build = tm.Soil.bekker if soil.form == "bekker" else tm.Soil.reece
    return build(**moduli, n=soil.n0, c=0.0, phi_deg=1e-9, K=soil.K, c1=0.0, c2=0.0)


def _binomial_factor(n):
    b_n = np.sqrt(np.pi) * gamma(n + 1.0) / (2.0 * gamma(n + 1.5))
    return ((3.0 - n) / (3.0 * b_n)) ** (2.0 / (2.0 * n + 1.0))


@pytest.mark.parametrize("name", SOIL_NAMES)
def test_shallow_sinkage_limit(name, probe_wheel):
    soil = _shear_free(tm.load_soil(name))
    diameter = 2.0 * probe_wheel.radius_m
    n = soil.n0
    errors = []
    for depth_ratio in (1e-2, 1e-3, 1e-4):
        z = depth_ratio * diameter
        # Load that Bekker's formula maps to z (its inverse), then the model's sinkage for it.
        b_k = probe_wheel.width_m * soil.pressure_modulus(probe_wheel.width_m)
        load = (3.0 - n) * b_k * np.sqrt(diameter) * z ** (n + 0.5) / 3.0
        z0 = tm.bekker_static_sinkage(load, soil, probe_wheel)
        assert z0 == pytest.approx(z, rel=1e-12)
        r = tm.solve_load(load_n=load, slip=0.0, soil=soil, wheel=probe_wheel)
        error = r.sinkage_m / (z0 * _binomial_factor(n)) - 1.0
        assert abs(error) <= depth_ratio, (depth_ratio, error)
        errors.append(abs(error))
    # First order: ten times shallower, about ten times closer.
    assert errors[2] < errors[1] / 5 < errors[0] / 25


def test_n_equal_one_needs_no_correction(probe_wheel):
    soil = _shear_free(tm.load_soil("lunar_nominal_ding2015"))
    assert soil.n0 == 1.0
    load = 0.01
    z0 = tm.bekker_static_sinkage(load, soil, probe_wheel)
    r = tm.solve_load(load_n=load, slip=0.0, soil=soil, wheel=probe_wheel)
    assert z0 / (2 * probe_wheel.radius_m) < 1e-3
    assert r.sinkage_m == pytest.approx(z0, rel=z0 / (2 * probe_wheel.radius_m))


def test_closed_form_vectorises_over_loads(probe_wheel):
    soil = tm.load_soil("wong2008_dry_sand_lll")
    loads = np.array([1.0, 10.0, 100.0])
    z = tm.bekker_static_sinkage(loads, soil, probe_wheel)
    assert z.shape == (3,)
    n = soil.n0
    # z0 scales as W^(2 / (2n + 1)).
    assert z[1] / z[0] == pytest.approx(10.0 ** (2.0 / (2.0 * n + 1.0)), rel=1e-12)
