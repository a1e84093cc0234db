"""Review fixes: mismatched argument shapes are named, and no NaN leaves the public functions."""
import numpy as np
import pytest

import terramech as tm

SOIL = tm.load_soil("wong2008_dry_sand_lll")
WHEEL = tm.load_wheel("probe_wheel")


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: tm.wheel_forces(theta1_rad=np.full(3, 0.3), slip=np.zeros(4), soil=SOIL, wheel=WHEEL),
         r"theta1_rad \(3,\), slip \(4,\)"),
        (lambda: tm.solve_load(load_n=np.ones(3), slip=np.zeros(4), soil=SOIL, wheel=WHEEL),
         r"load_n \(3,\), slip \(4,\)"),
        (lambda: tm.stress_profile(theta_rad=np.zeros(3), theta1_rad=np.full(4, 0.3), slip=0.1, soil=SOIL,
                                   wheel=WHEEL),
         r"theta_rad \(3,\), theta1_rad \(4,\)"),
    ],
)
def test_shapes_that_do_not_broadcast_name_the_arguments(call, match):
    with pytest.raises(tm.TerramechError, match=match):
        call()


def test_forces_beyond_double_precision_are_an_error_not_a_nan():
    """kphi near the largest double on a 10 m wheel overflows the stresses; before the review this
    returned NaN forces from wheel_forces and status 'ok' with a NaN load from solve_load."""
    soil = tm.Soil.bekker(kc=0.0, kphi=1e308, n=2.9, c=1e3, phi_deg=30.0, K=0.02, c1=0.4, c2=0.3)
    wheel = tm.Wheel(radius_m=10.0, width_m=1.0)
    with np.errstate(all="ignore"):
        with pytest.raises(tm.TerramechError, match="not finite"):
            tm.wheel_forces(theta1_rad=0.3, slip=0.2, soil=soil, wheel=wheel)
        with pytest.raises(tm.TerramechError, match="not finite"):
            tm.solve_load(load_n=10.0, slip=0.2, soil=soil, wheel=wheel)
