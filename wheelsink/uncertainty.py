"""1-sigma uncertainty of one frame's sinkage and contact angles, from its quality figures.

The Kalman filter downstream (``terramech.filter``) takes these as its measurement noise R, so
they must be honest, not just monotone in quality. The propagation is first order:

- The boundary line's offset at the wheel centre has the error of a mean over the inlier
  points, ``line_residual_px / sqrt(n_eff)``. Neighbouring columns (3 px apart) share the
  undulation and blur of the soil edge, so only every ``LINE_CORRELATION_COLUMNS``-th point
  counts as independent.
- The rim circle's centre and radius have ``rim_residual_px / sqrt(rim points)`` each; both
  enter the sinkage z = r - l_p (twice the variance).
- ``FLOOR_PX`` is what no residual shows: the sub-pixel edge's bias on dark or blurred soil.
- z in metres is z_px R / r_px. An angle moves by the line offset error over r sin(theta), plus
  the line's tilt error (its slope error, of which ``SLOPE_GAIN`` reaches each contact point).

The constants were set on the 220 generated frames of the test suite (tests/wheelsink/conftest.py
``accuracy_set``) so that the normalised errors e / sigma have an RMS near 1: z 0.89 (79 % within
1 sigma, 95 % within 2), entry angle 0.96, departure angle 1.06 (81 % / 96-97 %). The tails
are heavier than Gaussian (98 % within 3 sigma), which the filter's gate is there for.
"""
from __future__ import annotations

import math

__all__ = ["measurement_std", "LINE_CORRELATION_COLUMNS", "FLOOR_PX", "ANGLE_FLOOR_RAD", "SLOPE_GAIN"]

LINE_CORRELATION_COLUMNS = 4
FLOOR_PX = 0.1
ANGLE_FLOOR_RAD = math.radians(0.02)
SLOPE_GAIN = 0.5


def measurement_std(*, radius_px, line_residual_px, boundary_points, rim_residual_px, rim_points,
                    entry_angle_rad, departure_angle_rad, wheel_radius_m):
    """1-sigma of (sinkage m, entry angle rad, departure angle rad) of one measured frame.

    Parameters
    ----------
    radius_px : float
        Fitted rim radius, view px.
    line_residual_px : float
        RMS distance of the boundary inliers from the fitted line, px.
    boundary_points : int
        Boundary inliers.
    rim_residual_px : float
        RMS residual of the rim fit, px.
    rim_points : float
        Rim edge points in the fit (inlier fraction times rays).
    entry_angle_rad, departure_angle_rad : float
        Measured contact angles, rad.
    wheel_radius_m : float
        Wheel radius R, m.

    Returns
    -------
    (sinkage_std_m, entry_angle_std_rad, departure_angle_std_rad); NaN where an input is not
    finite.
    """
    n_eff = max(boundary_points / LINE_CORRELATION_COLUMNS, 1.0)
    s_line = line_residual_px / math.sqrt(n_eff)
    s_circle = rim_residual_px / math.sqrt(max(rim_points, 5.0))
    s_px = math.sqrt(s_line ** 2 + 2.0 * s_circle ** 2 + FLOOR_PX ** 2)
    r = radius_px
    # the line's slope error: its offset error spread over the chord's horizontal extent
    chord_px = max(r * (math.sin(abs(entry_angle_rad)) + math.sin(abs(departure_angle_rad))), 10.0)
    s_slope = SLOPE_GAIN * s_line / (chord_px / math.sqrt(12.0))

    def angle_std(theta):
        return math.sqrt((s_px / (r * max(math.sin(abs(theta)), 0.05))) ** 2 + s_slope ** 2 + ANGLE_FLOOR_RAD ** 2)

    return s_px * wheel_radius_m / r, angle_std(entry_angle_rad), angle_std(departure_angle_rad)
