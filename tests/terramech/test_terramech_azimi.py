"""The Azimi et al. 2013 rigid-wheel case (checks.md): published theta1, z, DP, T within 0.1 %."""
import numpy as np
import pytest

import terramech as tm
from terramech.reference import reference_forces, reference_solve_load

# slip: theta1 (deg), z (mm), DP (N), T (N m), from checks.md
TABLE = {
    0.1: (45.196, 44.30, 8.063, 9.529),
    0.2: (45.306, 44.50, 14.773, 10.637),
    0.3: (45.529, 44.92, 18.312, 11.312),
    0.5: (46.230, 46.23, 20.502, 12.020),
}
LOAD_N = 165.0


def _check(got, slip):
    expected = np.array(TABLE[slip])
    np.testing.assert_allclose(got, expected, rtol=1e-3, atol=0.0, err_msg=f"slip {slip}")


def test_library_set_reproduces_table_vectorised(azimi):
    soil, wheel = azimi
    slips = np.array(sorted(TABLE))
    r = tm.solve_load(load_n=LOAD_N, slip=slips, soil=soil, wheel=wheel, theta2_rad=0.0)
    assert np.all(r.status == tm.LoadStatus.OK)
    for i, slip in enumerate(slips):
        _check([np.degrees(r.theta1_rad[i]), r.sinkage_m[i] * 1e3, r.drawbar_pull_n[i], r.torque_nm[i]], slip)


@pytest.mark.parametrize("slip", sorted(TABLE))
def test_hand_built_soil_reproduces_table(slip):
    soil = tm.Soil.reece(k1=0.0, k2=4.1e5, n=0.8, c=234.0, phi_deg=30.0, K=0.013, c1=0.18, c2=0.32)
    r = tm.solve_load(load_n=LOAD_N, slip=slip, soil=soil, wheel=tm.Wheel(radius_m=0.15, width_m=0.10))
    _check([np.degrees(r.theta1_rad), r.sinkage_m * 1e3, r.drawbar_pull_n, r.torque_nm], slip)


def test_scipy_reference_reproduces_table(azimi):
    """The reference used by the cross-check and the benchmark is tied to the published numbers too."""
    soil, wheel = azimi
    for slip in (0.1, 0.5):
        theta1 = reference_solve_load(LOAD_N, slip, 0.0, soil, wheel.radius_m, wheel.width_m)
        _, pull, torque = reference_forces(theta1, slip, 0.0, soil, wheel.radius_m, wheel.width_m)
        sinkage_mm = wheel.radius_m * (1.0 - np.cos(theta1)) * 1e3
        _check([np.degrees(theta1), sinkage_mm, pull, torque], slip)
