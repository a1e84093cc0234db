"""1-sigma uncertainty of one frame's sinkage and contact angles, from its quality figures.

The Kalman filter downstream (``terramech.filter``) and the soil estimator take these as their
measurement noise R, so they must be honest, not just monotone in quality. The propagation is
first order:

- The boundary line's offset at the wheel centre has the error of a mean over the inlier
  points, ``line_residual_px / sqrt(n_eff)``. Neighbouring columns (3 px apart) share the
  undulation and blur of the soil edge, so only every ``LINE_CORRELATION_COLUMNS``-th point
  counts as independent.
- The rim circle's centre and radius have ``rim_residual_px / sqrt(rim points)`` each; both
  enter the sinkage z = r - l_p (twice the variance).
- ``FLOOR_PX`` is what no residual shows: the sub-pixel edge's bias on dark or blurred soil.
- ``POSE_FLOOR_CAMERA_PX`` is the same kind of floor in *camera* pixels: the rendered or imaged
  soil edge and rim are located to a fraction of a camera pixel at best (rasterisation, the
  rim's and the soil line's small offsets from the calibrated face plane), and one camera pixel
  spans ``g = view_px_per_camera_px`` view pixels across the boundary. g grows with the camera
  distance and with the foreshortening of the face (elevation, azimuth): 2.4 at 0.25 m and 15 deg
  elevation, 3.3 at the default 0.30 m / 25 deg, 4.9 at 0.40 m / 35 deg for the probe camera
  (640x480, 45 deg field of view, view 4750 px/m). The residuals do not show this term: it is
  nearly constant over many frames (a bias that moves slowly with the scene).
- z in metres is z_px R / r_px. Both contact points lie on one chord, so a shift of the line
  along its normal moves each of them by ``s_px / (r sin(phi))`` radians, phi = (theta1 +
  theta2) / 2 the chord's half angle (the angle at either point between the radius and the
  line's normal). A tilt error of the line (its slope error, of which ``SLOPE_GAIN`` reaches
  each contact point, plus ``POSE_TILT_CAMERA_PX`` camera px over a lever of r) adds to both.

Calibration. ``FLOOR_PX``, ``LINE_CORRELATION_COLUMNS`` and ``SLOPE_GAIN`` were set on the 220
generated frames of the test suite (tests/wheelsink/conftest.py ``accuracy_set``, identity and
oblique cameras with g 1.0-1.2): RMS of e / sigma now 0.81 / 0.88 / 0.80 for z / theta1 / theta2
(84 % within 1 sigma, 96-97 % within 2, 98-99 % within 3), 0.89 / 0.96 / 1.06 with the per-angle
lever sin(theta) used before. The two camera-pixel floors were fitted on eight 15 s PyBullet
closed loops (the closed-loop study's pose ranges, corners included: elevation 15-35 deg,
azimuth +-10 deg, distance 0.25-0.40 m, roll +-3 deg, twelve library soils) by minimising the
squared log-RMS of e / sigma over poses and channels (RMS 0.48-2.06 by pose and channel,
0.51-7.2 before).

Frame-to-frame correlation. sigma is the 1-sigma of one frame's error, not of a mean over
frames. On those loops (10 Hz, 2.5-3.3 cm/s) a median 30 % of a run's mean square e / sigma is a
bias constant over the run (up to 84 % at 0.40 m), and the rest has an integrated
autocorrelation time of 7 frames (2-21; lag-1 autocorrelation 0.4-0.9): the soil edge and the
rut change slowly as the wheel rolls, and the pose's systematic part not at all. A consumer that
averages frames must not count them as independent: :func:`window_std`.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["measurement_std", "view_px_per_camera_px", "LINE_CORRELATION_COLUMNS", "FLOOR_PX", "ANGLE_FLOOR_RAD",
           "SLOPE_GAIN", "POSE_FLOOR_CAMERA_PX", "POSE_TILT_CAMERA_PX", "BIAS_SHARE", "CORRELATION_FRAMES",
           "window_std"]

LINE_CORRELATION_COLUMNS = 4
FLOOR_PX = 0.1
ANGLE_FLOOR_RAD = math.radians(0.02)
SLOPE_GAIN = 0.5
#: camera px: floor of the boundary's and rim's location (times g in view px)
POSE_FLOOR_CAMERA_PX = 0.067
#: camera px over a lever of the rim radius: floor of the boundary line's tilt
POSE_TILT_CAMERA_PX = 0.15
#: share of a frame's error variance that is constant over a run (median of the closed loops)
BIAS_SHARE = 0.3
#: integrated autocorrelation time of the rest, frames at 10 Hz (median of the closed loops)
CORRELATION_FRAMES = 7.0


def window_std(frame_std, n_frames: int, *, bias_share: float = BIAS_SHARE,
               correlation_frames: float = CORRELATION_FRAMES):
    """1-sigma of the mean error of ``n_frames`` consecutive frames of 1-sigma ``frame_std``.

    The error model: a part constant over the frames (variance share ``bias_share``) plus a
    stationary part whose integrated autocorrelation time is ``correlation_frames``; the mean of
    n frames has the variance sigma^2 (b + (1 - b) min(tau / n, 1)): the variance of the mean of an
    autocorrelated series is sigma^2 tau / n for n >> tau, tau = 1 + 2 sum_k rho_k (Sokal 1997,
    "Monte Carlo methods in statistical mechanics", whose tau_int is half this tau), capped at
    sigma^2 for windows shorter than tau.

    Parameters
    ----------
    frame_std : float or ndarray
        Per-frame 1-sigma (any unit).
    n_frames : int
        Frames averaged, >= 1.
    bias_share, correlation_frames : float
        The model's constants (defaults: measured, :data:`BIAS_SHARE`, :data:`CORRELATION_FRAMES`).

    Returns
    -------
    float or ndarray, same unit as ``frame_std``. For 100 frames: 0.59 frame_std (the
    estimator, counting them independent, would say 0.10).
    """
    if n_frames < 1:
        raise ValueError(f"n_frames: expected >= 1, got {n_frames}")
    if not 0.0 <= bias_share <= 1.0:
        raise ValueError(f"bias_share: expected a value in [0, 1], got {bias_share}")
    if correlation_frames < 1.0:
        raise ValueError(f"correlation_frames: expected >= 1, got {correlation_frames}")
    share = bias_share + (1.0 - bias_share) * min(correlation_frames / n_frames, 1.0)
    return frame_std * math.sqrt(share)


def view_px_per_camera_px(mapping, point_view_px, line_slope: float = 0.0, step_px: float = 0.5) -> float:
    """View pixels per camera pixel across a boundary line at a view point (the local scale g).

    A camera pixel's displacement normal to the imaged line, mapped into the view: for the local
    Jacobian J = d(u, v) / d(x, y) of the view -> camera mapping and the line's unit direction t
    in the view, g = |J t| / |det J| (the view-normal displacement that moves the imaged line by
    one camera pixel along its own normal).

    Parameters
    ----------
    mapping : wheelsink.calibration.ViewMapping
        Anything with ``view_to_camera(x, y)`` (lens model included).
    point_view_px : (float, float)
        Where on the line, view px (the chord's midpoint).
    line_slope : float
        Slope a of the view line y = a x + b.
    step_px : float
        Central-difference step, view px.

    Returns
    -------
    float, view px per camera px; 1.0 where the mapping is degenerate there.
    """
    x, y = float(point_view_px[0]), float(point_view_px[1])
    xs = np.array([x + step_px, x - step_px, x, x])
    ys = np.array([y, y, y + step_px, y - step_px])
    u, v = mapping.view_to_camera(xs, ys)
    jx = np.array([u[0] - u[1], v[0] - v[1]]) / (2 * step_px)
    jy = np.array([u[2] - u[3], v[2] - v[3]]) / (2 * step_px)
    det = abs(jx[0] * jy[1] - jx[1] * jy[0])
    t = np.array([1.0, line_slope]) / math.hypot(1.0, line_slope)
    jt = math.hypot(*(jx * t[0] + jy * t[1]))
    g = jt / det if det > 1e-12 else float("nan")
    return g if math.isfinite(g) and g > 0 else 1.0


def measurement_std(*, radius_px, line_residual_px, boundary_points, rim_residual_px, rim_points,
                    entry_angle_rad, departure_angle_rad, wheel_radius_m, view_px_per_camera_px=1.0):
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
    view_px_per_camera_px : float
        g at the boundary (:func:`view_px_per_camera_px`); 1 when the frame is the view.

    Returns
    -------
    (sinkage_std_m, entry_angle_std_rad, departure_angle_std_rad); NaN where an input is not
    finite.
    """
    g = view_px_per_camera_px
    n_eff = max(boundary_points / LINE_CORRELATION_COLUMNS, 1.0)
    s_line = line_residual_px / math.sqrt(n_eff)
    s_circle = rim_residual_px / math.sqrt(max(rim_points, 5.0))
    s_px = math.sqrt(s_line ** 2 + 2.0 * s_circle ** 2 + FLOOR_PX ** 2 + (POSE_FLOOR_CAMERA_PX * g) ** 2)
    r = radius_px
    # the line's slope error: its offset error spread over the chord's horizontal extent
    chord_px = max(r * (math.sin(abs(entry_angle_rad)) + math.sin(abs(departure_angle_rad))), 10.0)
    s_slope = math.hypot(SLOPE_GAIN * s_line / (chord_px / math.sqrt(12.0)), POSE_TILT_CAMERA_PX * g / r)
    # a shift along the line's normal turns both contact points by the same angle (chord half angle)
    half_angle = 0.5 * (abs(entry_angle_rad) + abs(departure_angle_rad))
    s_angle = math.sqrt((s_px / (r * max(math.sin(half_angle), 0.05))) ** 2 + s_slope ** 2 + ANGLE_FLOOR_RAD ** 2)
    return s_px * wheel_radius_m / r, s_angle, s_angle
