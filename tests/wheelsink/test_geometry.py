"""Sinkage and contact-angle geometry against closed forms and the seed paper's worked example."""
import math

import numpy as np
import pytest

from wheelsink.geometry import contact_angles, line_circle_intersections, signed_line_distance, sinkage_from_fit


def test_paper_worked_example():
    # seed paper section 4.1 / Table 2: centre (409, 381), r0 = 378 px, y = -0.13 x + 739, R = 80 mm
    lp = signed_line_distance((409, 381), (-0.13, 739))
    assert lp == pytest.approx(302.28, abs=0.01)  # checks.md: 302.3 px
    z = sinkage_from_fit((409, 381), 378, (-0.13, 739), 80.0)
    assert z == pytest.approx(16.02, abs=0.005)  # the paper prints 16.08
    # Table 2's "l_p = 76" column is r0 - l_p, the sinkage in pixels
    assert 378 - lp == pytest.approx(75.7, abs=0.1)


def test_paper_example_angles_from_intersections():
    # checks.md: the line-circle intersections give about 29.5 and 44.3 deg; the paper's
    # 33.2 / 46.9 came from the ends of the detected boundary. Table 2 lists the smaller angle
    # as the entry angle, which with this line puts the front on the left of the view.
    th1, th2, pe, pd = contact_angles((409, 381), 378, (-0.13, 739), "left")
    assert math.degrees(th1) == pytest.approx(29.49, abs=0.05)
    assert math.degrees(th2) == pytest.approx(44.31, abs=0.05)
    assert pe[0] < 409 < pd[0]
    th1r, th2r, _, _ = contact_angles((409, 381), 378, (-0.13, 739), "right")
    assert (th1r, th2r) == pytest.approx((th2, th1))


def test_horizontal_line_closed_form():
    r, d = 300.0, 45.0
    cx, cy = 400.0, 350.0
    line = (0.0, cy + r - d)
    z = sinkage_from_fit((cx, cy), r, line, 0.08)
    assert z == pytest.approx(0.08 * d / r, rel=1e-12)
    th1, th2, _, _ = contact_angles((cx, cy), r, line)
    assert th1 == pytest.approx(math.acos((r - d) / r), rel=1e-12)
    assert th2 == pytest.approx(th1, rel=1e-12)


def test_tilted_line_angles_shift_by_tilt():
    # a line at tilt alpha through depth l_p: theta = acos(l_p / r) +- alpha
    r, lp, alpha = 350.0, 300.0, math.radians(10)
    cx, cy = 0.0, 0.0
    a = math.tan(-alpha)  # rises towards +x in image coordinates (y down)
    b = cy - a * cx + lp * math.sqrt(1 + a * a)
    th1, th2, _, _ = contact_angles((cx, cy), r, (a, b), "right")
    assert th1 == pytest.approx(math.acos(lp / r) + alpha, abs=1e-12)
    assert th2 == pytest.approx(math.acos(lp / r) - alpha, abs=1e-12)


def test_steep_line_gives_negative_departure_angle():
    # shallow contact and a steep boundary: both intersections lie ahead of the lowest point
    r, lp, alpha = 350.0, 345.0, math.radians(15)
    a = math.tan(-alpha)
    b = lp * math.sqrt(1 + a * a)
    th1, th2, _, _ = contact_angles((0.0, 0.0), r, (a, b), "right")
    assert th2 < 0 < th1
    assert th1 + th2 == pytest.approx(2 * math.acos(lp / r), abs=1e-12)


def test_intersections_lie_on_line_and_circle():
    rng = np.random.default_rng(3)
    for _ in range(50):
        c = rng.uniform(100, 500, 2)
        r = rng.uniform(50, 400)
        a = rng.uniform(-0.5, 0.5)
        b = c[1] - a * c[0] + rng.uniform(-0.9, 0.9) * r
        pts = line_circle_intersections(c, r, (a, b))
        assert pts is not None
        np.testing.assert_allclose(np.hypot(*(pts - c).T), r, rtol=1e-9)
        np.testing.assert_allclose(pts[:, 1], a * pts[:, 0] + b, atol=1e-9)


def test_line_below_wheel_is_not_contact():
    z = sinkage_from_fit((0, 0), 100, (0.0, 120.0), 0.08)
    assert z < 0
    assert contact_angles((0, 0), 100, (0.0, 120.0)) is None


def test_line_above_centre_gives_more_than_radius():
    # the sign of l_p is kept: a line above the centre is sinkage beyond R, not a mirror image
    assert sinkage_from_fit((0, 0), 100, (0.0, -20.0), 0.08) == pytest.approx(0.08 * 1.2)


def test_bad_radius_is_an_error():
    with pytest.raises(ValueError, match="radius_px"):
        sinkage_from_fit((0, 0), -5, (0, 1), 0.08)
