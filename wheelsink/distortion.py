"""An unmodelled radial lens distortion, read from the frame itself.

The homography maps a pinhole camera's frame to the wheel plane. A lens whose radial distortion
the calibration does not know (Brown 1966, ``r_d = r (1 + k1 r^2)`` about the frame centre, r
normalised by the half-diagonal; ``synth.degrade`` "lens_distortion", k1 = -0.12) bends what the
geometry assumes: the rim is no longer a circle in the view, the soil edge no longer a line, and
the sinkage read from the two is off by 0.1-1.3 mm on the degraded sets, also where the bow alone
(under 1.2 px) says nothing.

Both shapes are known, so the frame says how much distortion it holds: each rim and boundary
point, undistorted by a small k1, moves by ``k1 a_i`` in the view (``a_i`` from the mapping and
the point's place in the camera frame), and one linear least-squares fit over the circle's
centre and radius, the line's slope and offset and k1 gives the k1 the points ask for, its
1-sigma, and what it would do to the sinkage: the change of (r - l) / r, times the fitted
radius, between the fit with and without k1 (the distortion also shrinks the rim). On the
degraded sets of seeds 0 and 1, 14 of the 15 measured lens-distorted frames show k1 -0.105 to
-0.144 beyond 3 sigma (the one left: -0.076 +- 0.027, a wheel near the frame's centre, where the
distortion mostly scales the wheel) and the shift predicts the sinkage error to 0-30 % (0.12-0.79
mm); 4 of 168 clean frames of seed 1 reach 3 sigma (identity cameras, k1 +0.12 to +0.16: the rim's
own low harmonics), :data:`RIM_CORRELATION_RAYS` sets the rim's weight so (a rim edge shares its
blur, texture and lighting over neighbouring rays).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import parabola_sag

__all__ = ["DistortionFit", "radial_distortion_fit", "RIM_CORRELATION_RAYS", "BOUNDARY_CORRELATION_COLUMNS",
           "MIN_RESIDUAL_PX"]

#: rim points (one per ray) and boundary points (one per column) per independent one: the rim's
#: set so that k1 / sigma on the clean frames of the tuning sets (183 frames of seeds 0 and 1) has
#: a median of 0.61 and an RMS of 0.97 (0.92 and 1.41 counting every ray), the boundary's as in
#: ``uncertainty.LINE_CORRELATION_COLUMNS``
RIM_CORRELATION_RAYS = 3.0
BOUNDARY_CORRELATION_COLUMNS = 4.0
#: px: the smallest residual a fit's weight takes (a noiseless rendered edge still sits on pixels)
MIN_RESIDUAL_PX = 0.05
_NAN = float("nan")


@dataclass(frozen=True)
class DistortionFit:
    """The radial distortion a frame's rim and boundary show (NaN where they cannot say)."""

    k1: float = _NAN  #: Brown k1 about the frame centre, radius normalised by the half-diagonal
    k1_std: float = _NAN  #: its 1-sigma
    #: the change of the sinkage, in view px at the fitted radius (R (r - l) / r times r / R), were k1 undone
    shift_px: float = _NAN
    sag_px: float = _NAN  #: the boundary's bow k1 accounts for, view px (as ``FrameQuality.boundary_sag_px``)


def _view_shift_per_k1(mapping, frame_size_px, points) -> np.ndarray:
    """(N, 2) view displacement of each view point per unit k1 of undistortion (first order:
    a camera point p, normalised about the frame centre, moves by -k1 p |p|^2)."""
    w, h = frame_size_px
    c0 = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    norm = math.hypot(*c0)
    u, v = mapping.view_to_camera(points[:, 0].astype(np.float64), points[:, 1].astype(np.float64))
    p = (np.stack([u, v], axis=1) - c0) / norm
    du = -p * np.sum(p * p, axis=1, keepdims=True) * norm
    mag = np.maximum(np.hypot(du[:, 0], du[:, 1]), 1e-12)
    # the mapping's local Jacobian along du, by a half-pixel step
    step = 0.5 / mag
    x0, y0 = mapping.camera_to_view(u, v)
    x1, y1 = mapping.camera_to_view(u + step * du[:, 0], v + step * du[:, 1])
    return np.stack([x1 - x0, y1 - y0], axis=1) / step[:, None]


def radial_distortion_fit(mapping, frame_size_px, center_px, radius_px, rim_points_px, rim_residual_px,
                          line_ab, boundary_points_px, line_residual_px) -> DistortionFit:
    """The radial distortion k1 the rim and the boundary show together, and its effect.

    Parameters
    ----------
    mapping : wheelsink.calibration.ViewMapping
        View <-> camera mapping the frame was measured with.
    frame_size_px : (int, int)
        Camera frame (width, height), px: the distortion's centre and scale.
    center_px, radius_px : (float, float), float
        The fitted rim circle, view px.
    rim_points_px : ndarray (N, 2)
        The rim edge points the circle was fitted to, view px.
    rim_residual_px : float
        Their RMS residual, px.
    line_ab : (float, float)
        The fitted boundary y = a x + b, view px.
    boundary_points_px : ndarray (M, 2)
        The boundary points the line was fitted to, view px.
    line_residual_px : float
        Their RMS residual, px.

    Returns
    -------
    DistortionFit; NaN fields with fewer than 8 points on either edge or a singular fit.
    """
    rim = np.asarray(rim_points_px, dtype=np.float64).reshape(-1, 2)
    poly = np.asarray(boundary_points_px, dtype=np.float64).reshape(-1, 2)
    vals = (radius_px, rim_residual_px, line_residual_px, *center_px, *line_ab)
    if len(rim) < 8 or len(poly) < 8 or not all(math.isfinite(v) for v in vals):
        return DistortionFit()
    cx, cy = center_px
    a, b = line_ab
    s = math.hypot(1.0, a)
    d = rim - (cx, cy)
    dist = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    n = d / dist[:, None]
    k_rim = np.sum(n * _view_shift_per_k1(mapping, frame_size_px, rim), axis=1)
    a_line = _view_shift_per_k1(mapping, frame_size_px, poly)
    k_line = (a_line[:, 1] - a * a_line[:, 0]) / s
    zeros_r, zeros_l = np.zeros(len(rim)), np.zeros(len(poly))
    # residuals linear in (d cx, d cy, d r, d a, d b, k1): the rim's radial, the line's normal
    J_rim = np.column_stack([-n[:, 0], -n[:, 1], -np.ones(len(rim)), zeros_r, zeros_r, k_rim])
    J_line = np.column_stack([zeros_l, zeros_l, zeros_l, -poly[:, 0] / s, -np.ones(len(poly)) / s, k_line])
    w_rim = 1.0 / math.sqrt(RIM_CORRELATION_RAYS) / max(rim_residual_px, MIN_RESIDUAL_PX)
    w_line = 1.0 / math.sqrt(BOUNDARY_CORRELATION_COLUMNS) / max(line_residual_px, MIN_RESIDUAL_PX)
    J = np.vstack([J_rim * w_rim, J_line * w_line])
    res_line = (poly[:, 1] - a * poly[:, 0] - b) / s
    y = -np.concatenate([(dist - radius_px) * w_rim, res_line * w_line])
    JtJ = J.T @ J
    if np.linalg.cond(JtJ) > 1e14:
        return DistortionFit()
    theta = np.linalg.solve(JtJ, J.T @ y)
    theta0 = np.linalg.lstsq(J[:, :5], y, rcond=None)[0]

    def view_sinkage(t):
        # (r - l) / r: the sinkage in wheel radii, as the metric sinkage reads it (the distortion
        # also shrinks the rim), at the fitted radius
        c = (cx + t[0], cy + t[1])
        r = radius_px + t[2]
        return (r - ((a + t[3]) * c[0] - c[1] + b + t[4]) / math.hypot(1.0, a + t[3])) / r * radius_px

    k1 = float(theta[5])
    k1_std = float(math.sqrt(max(np.linalg.inv(JtJ)[5, 5], 0.0)))
    shift = view_sinkage(theta) - view_sinkage(theta0)
    return DistortionFit(k1=k1, k1_std=k1_std, shift_px=float(shift), sag_px=-k1 * parabola_sag(poly[:, 0], k_line) * s)
