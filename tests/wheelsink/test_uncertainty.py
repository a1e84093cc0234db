"""The per-frame uncertainty model against its closed form."""
import math

import pytest

from wheelsink.uncertainty import ANGLE_FLOOR_RAD, FLOOR_PX, LINE_CORRELATION_COLUMNS, SLOPE_GAIN, measurement_std


def _std(**kw):
    args = dict(radius_px=380.0, line_residual_px=0.8, boundary_points=144, rim_residual_px=0.1,
                rim_points=170.0, entry_angle_rad=math.radians(35.0), departure_angle_rad=math.radians(20.0),
                wheel_radius_m=0.08)
    args.update(kw)
    return measurement_std(**args)


def test_closed_form():
    s_z, s_1, s_2 = _std()
    s_line = 0.8 / math.sqrt(144 / LINE_CORRELATION_COLUMNS)
    s_px = math.sqrt(s_line ** 2 + 2 * (0.1 / math.sqrt(170)) ** 2 + FLOOR_PX ** 2)
    assert s_z == pytest.approx(s_px * 0.08 / 380.0, rel=1e-12)
    chord = 380.0 * (math.sin(math.radians(35)) + math.sin(math.radians(20)))
    s_slope = SLOPE_GAIN * s_line / (chord / math.sqrt(12))
    expect_1 = math.sqrt((s_px / (380 * math.sin(math.radians(35)))) ** 2 + s_slope ** 2 + ANGLE_FLOOR_RAD ** 2)
    assert s_1 == pytest.approx(expect_1, rel=1e-12)
    assert s_2 > s_1  # the shallower contact point moves more per pixel of line offset


def test_worse_quality_means_larger_sigma():
    base = _std()
    assert all(a > b for a, b in zip(_std(line_residual_px=2.0), base))
    assert all(a > b for a, b in zip(_std(boundary_points=30), base))
    assert _std(rim_residual_px=0.8)[0] > base[0]
    # the floor holds for a perfect fit
    assert _std(line_residual_px=0.0, rim_residual_px=0.0)[0] == pytest.approx(FLOOR_PX * 0.08 / 380.0)
