"""Sinkage and contact angles from a wheel circle and a boundary line (seed paper section 2.1).

All inputs are in wheel-plane view pixels: x right, y down. The soil lies below the boundary
line y = a x + b.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["signed_line_distance", "sinkage_from_fit", "line_circle_intersections", "contact_angles", "parabola_sag"]


def signed_line_distance(center_px, line_ab) -> float:
    """Perpendicular distance from the wheel centre to the boundary line, in pixels.

    Seed paper eq. (16), l_p = |a x0 - y0 + b| / sqrt(a^2 + 1), with the sign kept: positive
    when the line passes below the centre (y down), negative when above it. The paper's listing
    (Algorithm 1, lines 15-17) swaps a and b and divides by sqrt(a^2 + b^2); this is eq. (16).
    """
    x0, y0 = float(center_px[0]), float(center_px[1])
    a, b = float(line_ab[0]), float(line_ab[1])
    return (a * x0 - y0 + b) / math.sqrt(a * a + 1.0)  # eq. (16), l_p with sign


def sinkage_from_fit(center_px, radius_px, line_ab, wheel_radius):
    """Wheel sinkage z from the fitted circle and boundary line.

    Seed paper eq. (16): z = (r0 - l_p) / r0 * R.

    Parameters
    ----------
    center_px : (float, float)
        Wheel centre (x0, y0) in view pixels.
    radius_px : float
        Wheel radius r0 in view pixels (> 0).
    line_ab : (float, float)
        Boundary y = a x + b in view pixels.
    wheel_radius : float
        Physical wheel radius R, in any unit.

    Returns
    -------
    float
        Sinkage in the unit of ``wheel_radius``. Zero or negative means the line does not cut
        the circle (the wheel is not in contact); callers report that as a status, not as a
        negative sinkage. A line above the centre gives z > R.

    Examples
    --------
    The seed paper's worked example (section 4.1): centre (409, 381), r0 = 378 px, boundary
    y = -0.13 x + 739, R = 80 mm.

    >>> round(sinkage_from_fit((409, 381), 378, (-0.13, 739), 80.0), 2)
    16.02
    """
    if not radius_px > 0:
        raise ValueError(f"radius_px must be positive, got {radius_px!r}")
    lp = signed_line_distance(center_px, line_ab)
    return (radius_px - lp) / radius_px * wheel_radius  # eq. (16)


def line_circle_intersections(center_px, radius_px, line_ab):
    """The two points where y = a x + b meets the circle, sorted by x; None if they do not meet."""
    cx, cy = float(center_px[0]), float(center_px[1])
    a, b = float(line_ab[0]), float(line_ab[1])
    # (x - cx)^2 + (a x + b - cy)^2 = r^2, a quadratic in x
    e = b - cy
    qa = 1.0 + a * a
    qb = 2.0 * (a * e - cx)
    qc = cx * cx + e * e - float(radius_px) ** 2
    disc = qb * qb - 4.0 * qa * qc
    if disc <= 0:
        return None
    root = math.sqrt(disc)
    x1 = (-qb - root) / (2 * qa)
    x2 = (-qb + root) / (2 * qa)
    return np.array([[x1, a * x1 + b], [x2, a * x2 + b]])


def contact_angles(center_px, radius_px, line_ab, travel_direction="right"):
    """Entry and departure angles from the boundary-circle intersections (eqs. 1-2).

    Angles are measured from the downward vertical through the centre: theta1 towards the
    front (the travel direction in the view), theta2 towards the rear. theta2 is negative when
    the rear contact point lies ahead of the lowest point (steep boundary), so the contact arc
    is always [-theta2, theta1].

    Returns
    -------
    (theta1_rad, theta2_rad, entry_point_px, departure_point_px), or None when the line
    does not cut the circle.
    """
    pts = line_circle_intersections(center_px, radius_px, line_ab)
    if pts is None:
        return None
    s = 1.0 if travel_direction == "right" else -1.0
    entry, departure = (pts[1], pts[0]) if s > 0 else (pts[0], pts[1])
    cx, cy = float(center_px[0]), float(center_px[1])
    # atan2(horizontal offset towards the side, downward offset): eqs. (1)-(2) without the
    # quadrant ambiguity of arctan(y/x)
    theta1 = math.atan2(s * (entry[0] - cx), entry[1] - cy)
    theta2 = math.atan2(-s * (departure[0] - cx), departure[1] - cy)
    return theta1, theta2, tuple(entry), tuple(departure)


def parabola_sag(x, residual) -> float:
    """Sag at the span's middle of the parabola fitted to ``residual`` over ``x`` (the constant and
    linear parts belong to the line they are residuals from), px; NaN where ``x`` has no span.

    The x^2 coefficient by least squares: cov(residual, u) / var(u), u the part of x^2 orthogonal
    to 1 and x, times the half span squared.
    """
    x = np.asarray(x, dtype=np.float64)
    x = x - x.mean()
    half = 0.5 * float(np.ptp(x))
    if half <= 0:
        return float("nan")
    x2 = x * x
    u = x2 - x2.mean() - x * (float(x @ x2) / max(float(x @ x), 1e-12))
    return float((u @ residual) / max(float(u @ u), 1e-12) * half * half)
