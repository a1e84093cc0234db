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

Trouble. The terms above assume a sharp frame of the soil and wheel the geometry expects; the
residuals show random trouble (noise, JPEG blocks, rough soil) but not what moves an edge as a
whole. Four such signs are measured per frame (:class:`wheelsink.types.FrameQuality`, from
``Detector._quality``) and add ``trouble_px`` to the offset error in quadrature:

- blur: the box-equivalent width w of the boundary and rim edges (defocus). A blurred step's 0.5
  level stays put only if the step is isolated; the face's rings, the rim band's inner edge,
  grousers and the soil's texture lie within a blur width of it, so the edge moves by a share of
  the width: ``BLUR_GAIN sqrt(sum max(w^2 - SHARP_WIDTH_PX^2, 0))``. On a disc defocus of radius
  5 px (w 5-9 px) the sinkage came out 0.05-0.45 mm shallow (1-2 px; 1.1 px RMS on the defocus
  rows of the tuning seeds 0 and 1, where the gain 0.3 the grid over all kinds chose gave 2.3 px
  and RMS e / sigma 0.47 / 0.51; gain 0.12, fitted on those seeds with the JPEG term below: 1.06
  / 1.09).
- motion: a blur of length L along the travel (``FrameQuality.motion_blur_px``) widens the rim on
  the rays across it, which the detector smooths to the blur (``Detector._set_blur``); the rim's
  width then says little, and ``MOTION_GAIN L`` takes its place (0.1-0.8 px at L = 15-20 px).
- bow: the sag s of a parabola fitted to the boundary points over their span. A straight soil
  edge seen through a lens whose distortion the homography does not model (``synth.degrade``
  "lens_distortion", k1 = -0.12) bows by 1-7 px and the sinkage is then off by about 0.8 s px
  (the rim circle shrinks with the distortion as the line moves); rough soil bows the fitted span
  by up to a few pixels with a scattered edge (its line residual rho large against the bow), and
  a coarse camera's pixel staircase by a share of g. ``SAG_GAIN max(|s| - SAG_FREE_PX g -
  SAG_ROUGH_SHARE rho, 0)``.
- JPEG: coarse coding (quality 12) moves the colour edge as a whole (1.2 mm off at 0.13 mm
  sigma before this term). How far follows the edge's scatter under the blocks, not the blocking
  alone: on the JPEG rows of seeds 0-6 the sinkage is off by 1-6 px where the coded edge scatters
  by 3-4 px RMS (the same scenes' unencoded edges by 0.5-1.2 px: the blocks made that scatter),
  and by 0.0-0.5 px at a scatter under 1.5 px, whatever B (2.3-11). So the blocking B
  (``FrameQuality.blockiness``) adds ``JPEG_GAIN rho min(max(B - BLOCKINESS_FREE, 0), 1)``, rho
  the line's RMS residual. The term it replaces, 3 g px whatever the edge, put sigma 3-10x over
  the error on smooth edges (RMS e / sigma 0.08-0.16 by seed).

- lens: a radial distortion the homography does not know, fitted on the rim and boundary points
  together (:func:`wheelsink.distortion.radial_distortion_fit`). Beyond ``LENS_SIGNIFICANCE``
  sigma of its k1 the sinkage shift undoing it would make (view px) is added, gain 1 (it predicts
  the error to 0-30 % on the lens frames of seeds 0 and 1), and the bow it accounts for leaves the
  bow term. It answers the rows below ("which no figure here predicts"): on the held-out seed 3 the
  degraded rows went from 1 wrong and RMS 1.42 / 1.87 to 0 wrong and 0.70 / 0.80 (its lens rows
  3.78 / 5.12 -> 0.99 / 1.07); on the fresh seed 6 from 5 wrong (one scene whose boundary bends)
  to 0. With the JPEG term on the edge's scatter and the blur gain refitted (0.3 -> 0.12), RMS e /
  sigma z / theta1 / theta2 of the degraded rows: tuning seeds 0 and 1 1.02 / 0.86 / 1.29 -> 1.11 /
  0.96 / 1.38 and 0.89 / 0.71 / 0.64 -> 0.93 / 0.78 / 0.70; held out 2 and 3 1.13 / 1.03 / 0.76 ->
  1.21 / 1.24 / 1.08 and 0.70 / 0.80 / 0.70 -> 0.86 / 0.95 / 0.87; fresh 4-6 0.62-0.72 / 0.63-0.78
  -> 0.71-0.86 / 0.73-0.96; no wrong row added; clean seed 7 unchanged (0.76 / 0.86 / 0.68). What
  keeps seeds 4 and 6 under 0.8 is the clean, under-exposed, dust and limb-shadow rows of their
  scenes (0.4-0.6: smooth soils whose errors of 0.03-0.1 px sit under the floors).

The gains (and ``SMOOTH_FLOOR_PX``, the sub-pixel floor on anti-aliased frames; the hard-edged
raster keeps ``FLOOR_PX``, fitted on the PyBullet loops) were fitted by a grid search minimising
the squared log-RMS of e / sigma of z and theta1 on the clean and on the degraded rows, plus the
wrong rows, on the degraded sets of seeds 0 and 1 (``synth.make_degraded_dataset(8, seed)``, 8
scenes x 11 degradations) and 120 clean frames of seed 1 (``synth.make_dataset(120, 1,
camera="mixed")``). Where the clean sigma went: on the 220 clean frames of the test suite
(seed 7), with the gains before (bow 0.7 over 1 px, blur 0.2, floor 0.1 px), the bow term made
58 % of the mean square sigma, on the 27 frames of rough soil that bow by 1-4 px (their RMS e /
sigma 0.98, the other 159 frames 0.66: there the line term, 33 %, and the two floors cover
errors of 0.04 mm RMS). Halving the smooth-edge floor raises those 159; the bow's
allowance for the line's own scatter lowers the rough frames' sigma, and the steeper bow term the
lens-distorted frames ask for (1.3 over 0.5 px) raises it again: the bow is the one sign of both,
and the grid's optimum trades them. Held out (seeds 2, 3 and a fresh 4; seed 7 clean): RMS e /
sigma of z / theta1 on the degraded rows 1.16 / 1.05, 1.43 / 1.88 and 0.68 / 0.80 (1.52 / 1.76
and 1.46 / 1.88 before on seeds 2 and 3), one row wrong beyond the gross-error limits over the
three (5 before on seeds 2 and 3); clean 0.74 / 0.82 (0.71 / 0.82 before); on the tuning sets
(seeds 0, 1 degraded, clean seed 1) degraded 1.12 / 1.07 and clean 0.96 / 0.83. The spread
between seeds is that of a few rows: lens distortion at a small bow (|s| under 1.2 px with the
sinkage 0.9-1.5 px off), which no figure here predicts, carries most of what is above 1.25
(seed 3: 8 rows at 2-3), and the clean seed-7 frames sit below the clean seed-1 ones at any one
setting (0.71 against 1.01 with the gains before).

Frame-to-frame correlation. sigma is the 1-sigma of one frame's error, not of a mean over
frames. On those loops (10 Hz, 2.5-3.3 cm/s) a median 30 % of a run's mean square e / sigma is a
bias constant over the run (up to 84 % at 0.40 m), and the rest has an integrated
autocorrelation time of 7 frames (2-21; lag-1 autocorrelation 0.4-0.9): the soil edge and the
rut change slowly as the wheel rolls, and the pose's systematic part not at all. A consumer that
averages frames must not count them as independent: :func:`window_std`.

Hard-edged rasters. A renderer without anti-aliasing (PyBullet's ER_TINY_RENDERER, the closed
loop's camera) draws the soil edge as a staircase of whole camera pixels: where the chord crosses
few pixel rows (its minor-axis extent in the camera, ``raster_steps`` k, from
:func:`chord_raster_extent`), the line's offset is known only to a fraction of a pixel and its
tilt only to about a pixel over the chord's camera length L. On the rendered frames of
``sim.vision_error_study`` (poses from the closed-loop study's ranges, five soils, sinkage
1.6-18 mm) the line's offset error falls from 0.21 camera px RMS at k < 0.5 to 0.10 at k 4-8
and 0.05 at k > 8, and its tilt times L from 1.0 camera px to 0.1: the error is a deterministic
function of where the line sits on the pixel grid, nearly constant while the sinkage is, so it is
the run-constant bias the closed loops showed, and it is largest where the sinkage is shallow
(short, flat chords). When the caller passes ``raster_steps`` and ``chord_camera_px``,
:func:`measurement_std` replaces the two camera-pixel pose floors by
``RASTER_OFFSET_CAMERA_PX g / sqrt(1 + k^2)`` (offset) and
``RASTER_TILT_CAMERA_PX / (L sqrt(1 + k^2))`` (tilt, rad), the 1/k decay of the least-squares
error of a line fitted to a k-step staircase, and the slope's lever is the span of the fitted
boundary (``column_step_px`` times the boundary points, at most the chord): at shallow sinkage
the fine pass finds the boundary over a third to a half of the chord only, and the contact
points are an extrapolation.

Thin soil strip. Where the soil below the line (the view sinkage z_px, in camera px) is thinner
than about two camera pixels, the soil edge is found too high: the sinkage error, in camera px,
averages +0.27 at z_px / g = 1-1.5, +0.13 at 1.5-2, +0.06 at 2-3 and 0.00 +- 0.05 beyond 3 (sd
0.07-0.10 within each band), on both the fit and the held-out poses: +0.12 mm in z and +0.1 to +0.8
deg in the angles below 3 mm of terramech sinkage. The cause is the detector's column cut 3 px
inside the rim (``Detector._columns``): the lower half of the edge's one-camera-pixel transition
falls past it, so the 0.5 crossing is found on its upper half. Cutting 2 px beyond the rim instead
leaves +0.07 mm below 3 mm of sinkage (+0.16 mm with today's cut, the same 24 runs of pose seed 3).
Until the cut moves, the raster model carries the bias as sigma, ``THIN_STRIP_CAMERA_PX g exp(-z_px
/ (g THIN_STRIP_SCALE_CAMERA_PX))`` on the offset (its mean curve above, not fitted to the RMS).
As sigma alone it averaged away: a bias that follows the depth tilts the sinkage-load curve, and
on the closed-loop study's clayey soils (1-2.5 mm of view sinkage, 1-2 camera px at its 1.3-1.5
camera px per mm) the angles read +1.0 to +1.4 deg at the lightest loads and +0.2 deg at the
heaviest, n came out 0.1-0.2 high and k_eq 2-3x with 2-sigma intervals that missed (11 of the
study's 30 clay patches). So the detector now moves a hard-edged frame's reported line down by
the mean curve (:func:`thin_strip_px`; tracking keeps the line as found), and the frame reports
the residual's 1-sigma scale in sinkage, :func:`thin_strip_bias_m` (``Measurement.sinkage_bias_m``,
:data:`THIN_STRIP_BIAS_GAIN` = 1.0 times the curve), which the estimator considers as one
amplitude over its window (``terramech.ProbeSample.sinkage_bias_m``). On the held-out pose seed 2
frames the mean z error in the bands below 1.5, 1.5-2 and 2-3 camera px goes from +0.23 / +0.10
/ +0.065 mm to +0.08 / -0.01 / 0.00 mm, against residual scales of 0.15 / 0.12 / 0.06 mm. On
two of the closed-loop study's runs (24 and 26, clayey loam and clayey soil, where the frames
near the detection limit are also selected: below 1.2 mm of view sinkage 5-38 % are ok) the raw
z bias was 1.3-1.9 times the curve below 1.2 mm, 0.8-1.4 at 1.2-1.6 mm and 0.65-0.9 at 1.6-2 mm,
so the residual is within 1 sigma of the gain-1 scale there.

The two raster constants were fitted (:func:`sim.vision_error_study.fit_raster_constants`) on 8
poses (pose seed 1, 5 soils, 594 frames) and checked on 8 others (pose seed 2, 4 soils, the three
patch colours, other seeds, 292 frames; ``tests/wheelsink/test_uncertainty_raster.py``): RMS of e /
sigma by pose 0.55-1.43 (z), 0.53-1.09 (theta1), 0.49-1.17 (theta2), 97 / 97 / 96 % of frames
within 2 sigma; with the smooth-edge pose floors 0.80-2.18, 0.82-3.49, 0.71-4.47 and 90 / 83 / 81
%. A second held-out set (pose seed 3, 3 shallow soils, 166 frames): 0.54-2.00, 0.58-1.69,
0.39-1.34 and 90 / 90 / 95 % (the worst pose: elevation 15 deg, azimuth 9.5 deg, g 2.8); with the
pose floors 0.76-2.91, 0.89-7.01, 0.56-5.16 and 77 / 71 / 71 %. On those frames the raster errors
of the angles decorrelate once the line has moved a quarter to a half camera pixel (correlation of
e / sigma between frames of one run 0.5 within 0.25 camera px of line motion, 0.0-0.1 beyond 0.5),
so under a held load they are a bias until the next load step; z keeps 0.3-0.5 (the thin-strip
bias). Within a sinkage band the run-constant share of the mean square e / sigma is 0.16-0.49 for
the angles and 0.35-0.78 for z under the study's load ramps: :data:`BIAS_SHARE` (0.3) is the
angles' middle.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["measurement_std", "view_px_per_camera_px", "LINE_CORRELATION_COLUMNS", "FLOOR_PX", "ANGLE_FLOOR_RAD",
           "SLOPE_GAIN", "POSE_FLOOR_CAMERA_PX", "POSE_TILT_CAMERA_PX", "BIAS_SHARE", "CORRELATION_FRAMES",
           "window_std", "chord_raster_extent", "RASTER_OFFSET_CAMERA_PX", "RASTER_TILT_CAMERA_PX",
           "THIN_STRIP_CAMERA_PX", "THIN_STRIP_SCALE_CAMERA_PX", "THIN_STRIP_BIAS_GAIN", "thin_strip_bias_m",
           "thin_strip_px", "trouble_px", "SHARP_WIDTH_PX", "BLUR_GAIN",
           "SAG_GAIN", "SAG_FREE_PX", "MOTION_GAIN", "SMOOTH_FLOOR_PX", "SAG_ROUGH_SHARE",
           "BLOCKINESS_FREE", "JPEG_GAIN", "LENS_SIGNIFICANCE", "lens_trouble"]

LINE_CORRELATION_COLUMNS = 4
#: px: the sub-pixel edge's floor on a hard-edged raster (fitted with the camera-pixel floors on
#: the PyBullet loops) and on anti-aliased frames (the generator's: module docstring, "Trouble")
FLOOR_PX = 0.1
SMOOTH_FLOOR_PX = 0.05
ANGLE_FLOOR_RAD = math.radians(0.02)
SLOPE_GAIN = 0.5
#: camera px: floor of the boundary's and rim's location (times g in view px)
POSE_FLOOR_CAMERA_PX = 0.067
#: camera px over a lever of the rim radius: floor of the boundary line's tilt
POSE_TILT_CAMERA_PX = 0.15
#: camera px: the offset error of a line on a hard-edged raster whose chord crosses no pixel row
RASTER_OFFSET_CAMERA_PX = 0.088
#: camera px over the chord's camera length: its tilt error there (both fitted, module docstring)
RASTER_TILT_CAMERA_PX = 0.88
#: camera px: the soil edge's localisation bias where the soil strip below the line (the view
#: sinkage, in camera px) is thin, and the strip depth over which it decays (module docstring)
THIN_STRIP_CAMERA_PX = 1.0
THIN_STRIP_SCALE_CAMERA_PX = 1.0
#: 1-sigma of the thin-strip bias left after the correction, against the mean curve above (module docstring)
THIN_STRIP_BIAS_GAIN = 1.0
#: box-equivalent edge width a sharp frame may show, view px per unit g (so camera px): the
#: generator's anti-aliased edges under its 0-1.5 px Gaussian lens blur read 1.3-4 px at g 1-1.2
#: (:class:`wheelsink.types.FrameQuality`)
SHARP_WIDTH_PX = 5.0
#: boundary offset error per px of edge width beyond SHARP_WIDTH_PX, and per px of boundary bow
#: (module docstring, "Trouble"; the bow's on the degraded sets of seeds 0 and 1, the width's on
#: their defocus rows with JPEG_GAIN)
BLUR_GAIN = 0.12
SAG_GAIN = 1.3
#: bow a straight-edged frame may show, camera px (times g in the view; generated clean frames at
#: g 0.8-1.4: |sag| <= 0.4 px on smooth
#: soil, 1-4 px on rough, where the larger bows come with errors far below SAG_GAIN times them)
SAG_FREE_PX = 0.5
#: ... and beyond this share of the line's RMS residual: rough soil (residual 1-3 px) bows the
#: fitted span with no error of that size in the offset, a lens bows a smooth edge (residual /
#: |bow| 0.3-0.7 on the degraded set's lens distortion, 1-3.7 on rough clean frames)
SAG_ROUGH_SHARE = 0.25
#: boundary offset error per px of motion blur along the travel, with the rays matched to it
#: (module docstring, "Trouble"; fitted with the gains above)
MOTION_GAIN = 0.05
#: JPEG blocking a frame may show without trouble (never block-coded frames read 0.94-1.18,
#: quality 60-95 1.2-2 with no error to show for it, quality 12 2.3-11), and the boundary
#: offset error, as a share of the line's RMS residual, per unit of blocking beyond it (fitted on
#: the JPEG rows of seeds 0 and 1: RMS e / sigma 0.87 / 0.83 in z / theta1)
BLOCKINESS_FREE = 2.0
JPEG_GAIN = 0.5
#: sigmas of the fitted radial distortion k1 beyond which a frame is taken to hold one (2-3 % of the
#: clean frames of the tuning sets reach 3: :data:`wheelsink.distortion.RIM_CORRELATION_RAYS`)
LENS_SIGNIFICANCE = 3.0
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


def chord_raster_extent(mapping, entry_point_px, departure_point_px) -> tuple[float, float]:
    """How the chord between the contact points lies on the camera's pixel grid.

    Parameters
    ----------
    mapping : wheelsink.calibration.ViewMapping
        Anything with ``view_to_camera(x, y)``.
    entry_point_px, departure_point_px : (float, float)
        The chord's ends, view px.

    Returns
    -------
    (raster_steps, chord_camera_px): the chord's extent along the camera axis it crosses least
    (the pixel rows or columns a staircase drawing of it steps over) and along the other one,
    camera px; NaN where a point is not finite.
    """
    u, v = mapping.view_to_camera(np.array([entry_point_px[0], departure_point_px[0]], dtype=float),
                                  np.array([entry_point_px[1], departure_point_px[1]], dtype=float))
    du, dv = abs(float(u[0] - u[1])), abs(float(v[0] - v[1]))
    return min(du, dv), max(du, dv)


def lens_trouble(boundary_sag_px=None, lens_k1=None, lens_k1_std=None, lens_shift_px=None, lens_sag_px=None):
    """(bow left, view px; sinkage shift, view px) of a frame whose rim and boundary show a
    radial distortion (:func:`wheelsink.distortion.radial_distortion_fit`) beyond
    :data:`LENS_SIGNIFICANCE` of its 1-sigma: the bow less what the distortion accounts for, and
    the shift of the view sinkage undoing it would make (module docstring, "Trouble"). Below that,
    or without the figures, (the bow as read, 0)."""
    ok = lambda v: v is not None and math.isfinite(v)  # noqa: E731
    if not (ok(lens_k1) and ok(lens_k1_std) and ok(lens_shift_px)) or abs(lens_k1) <= LENS_SIGNIFICANCE * lens_k1_std:
        return boundary_sag_px, 0.0
    sag = boundary_sag_px - lens_sag_px if ok(boundary_sag_px) and ok(lens_sag_px) else boundary_sag_px
    return sag, abs(float(lens_shift_px))


def trouble_px(boundary_width_px=None, rim_width_px=None, boundary_sag_px=None,
               view_px_per_camera_px: float = 1.0, *, motion_blur_px=None, blockiness=None,
               line_residual_px=None, lens_k1=None, lens_k1_std=None, lens_shift_px=None,
               lens_sag_px=None) -> float:
    """The frame-trouble part of the boundary's offset error, view px (module docstring,
    "Trouble"): ``BLUR_GAIN`` times the edge widths' excess over ``SHARP_WIDTH_PX g`` (in
    quadrature over boundary and rim), ``SAG_GAIN`` times the boundary's bow beyond
    :data:`SAG_FREE_PX` g and :data:`SAG_ROUGH_SHARE` times the line's RMS residual
    ``line_residual_px``, and, when the detector matched its
    rays to a motion blur along the travel of ``motion_blur_px``, ``MOTION_GAIN`` times that
    length in place of the rim's width (which the motion widens on the rays across it, and the
    matched rays take out), and ``JPEG_GAIN`` times ``line_residual_px`` times the JPEG blocking
    beyond :data:`BLOCKINESS_FREE`, at most 1 (:class:`wheelsink.types.FrameQuality` ``blockiness``:
    coarse chroma blocks move the colour edge as a whole, as far as they scatter it); g (view px
    per camera px, at least 1) scales the width a sharp edge and a straight edge's bow read in the
    view (a staircase of camera pixels); a radial lens distortion the rim and
    boundary show beyond :data:`LENS_SIGNIFICANCE` sigma (``lens_*``, :func:`lens_trouble`) adds
    the sinkage shift it predicts and takes its own bow out of the bow term. 0 for a
    sharp, straight frame; NaN or None inputs add nothing."""
    ok = lambda v: v is not None and math.isfinite(v)  # noqa: E731
    boundary_sag_px, lens = lens_trouble(boundary_sag_px, lens_k1, lens_k1_std, lens_shift_px, lens_sag_px)
    g = max(float(view_px_per_camera_px), 1.0)
    sharp = SHARP_WIDTH_PX * g
    motion = float(motion_blur_px) if ok(motion_blur_px) and motion_blur_px > 0 else 0.0
    widths = (boundary_width_px,) if motion > 0 else (boundary_width_px, rim_width_px)
    excess2 = sum(max(w * w - sharp ** 2, 0.0) for w in widths if ok(w))
    # a bow within a share of the line's own scatter is what rough soil makes by itself
    rough = SAG_ROUGH_SHARE * float(line_residual_px) if ok(line_residual_px) else 0.0
    sag = max(abs(boundary_sag_px) - SAG_FREE_PX * g - rough, 0.0) if ok(boundary_sag_px) else 0.0
    # saturating: past a unit the blocking's reading follows how flat the blocks are, not the coding;
    # the shift the blocks make shows in the scatter they give the edge
    scatter = float(line_residual_px) if ok(line_residual_px) else 0.0
    block = JPEG_GAIN * scatter * min(max(float(blockiness) - BLOCKINESS_FREE, 0.0), 1.0) if ok(blockiness) else 0.0
    return math.sqrt((BLUR_GAIN ** 2) * excess2 + (SAG_GAIN * sag) ** 2 + (MOTION_GAIN * motion) ** 2 + block ** 2
                     + lens ** 2)


def thin_strip_px(radius_px, entry_angle_rad, departure_angle_rad, g) -> float:
    """Mean thin-strip bias of the soil edge, view px along the line's normal (module docstring,
    "Thin soil strip"): the line sits z_px = r (1 - cos(half angle)) above the rim's lowest point,
    and below a camera pixel or two of soil the edge is found too high by
    ``THIN_STRIP_CAMERA_PX g exp(-z_px / (g THIN_STRIP_SCALE_CAMERA_PX))``. The detector moves a
    hard-edged frame's line down by it (:class:`wheelsink.Detector`)."""
    half = 0.5 * (abs(entry_angle_rad) + abs(departure_angle_rad))
    z_camera_px = radius_px * (1.0 - math.cos(half)) / g
    return THIN_STRIP_CAMERA_PX * g * math.exp(-z_camera_px / THIN_STRIP_SCALE_CAMERA_PX)


def thin_strip_bias_m(*, radius_px, entry_angle_rad, departure_angle_rad, wheel_radius_m,
                      view_px_per_camera_px=1.0) -> float:
    """1-sigma of the run-constant thin-strip bias of a hard-edged frame's sinkage, m.

    The soil edge's bias where the strip below the line is thin is a deterministic function of
    the strip's depth in camera px (module docstring, "Thin soil strip"), so frames at one depth
    share it and frames at other depths carry it scaled by :func:`thin_strip_px`: an error that
    does not average out over frames and that changes with the load, which read as a soil whose
    sinkage grows less with load (n too high by 0.1-0.2 and k_eq 2-3x too high, with 2-sigma
    intervals that missed, on the closed-loop study's clayey soils at 1-2.5 mm of view
    sinkage). The detector removes the mean curve (:func:`thin_strip_px`); this is the residual's
    scale, :data:`THIN_STRIP_BIAS_GAIN` times the curve, in metres of sinkage; the estimator
    considers it as one unknown amplitude over its window
    (:class:`terramech.MeasurementNoise`, ``ProbeSample.sinkage_bias_m``).

    Parameters
    ----------
    radius_px : float
        Fitted rim radius, view px.
    entry_angle_rad, departure_angle_rad : float
        Measured contact angles, rad.
    wheel_radius_m : float
        Wheel radius R, m.
    view_px_per_camera_px : float
        g at the boundary.

    Returns
    -------
    float, m (NaN where an input is not finite).
    """
    vals = (radius_px, entry_angle_rad, departure_angle_rad, view_px_per_camera_px)
    if not all(math.isfinite(v) for v in vals) or radius_px <= 0.0 or view_px_per_camera_px <= 0.0:
        return math.nan
    s_px = thin_strip_px(radius_px, entry_angle_rad, departure_angle_rad, view_px_per_camera_px)
    return THIN_STRIP_BIAS_GAIN * s_px * wheel_radius_m / radius_px


def measurement_std(*, radius_px, line_residual_px, boundary_points, rim_residual_px, rim_points,
                    entry_angle_rad, departure_angle_rad, wheel_radius_m, view_px_per_camera_px=1.0,
                    raster_steps=None, chord_camera_px=None, column_step_px=3.0,
                    boundary_width_px=None, rim_width_px=None, boundary_sag_px=None, motion_blur_px=None,
                    blockiness=None, lens_k1=None, lens_k1_std=None, lens_shift_px=None, lens_sag_px=None):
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
    raster_steps, chord_camera_px : float, optional
        For a hard-edged raster (no anti-aliasing): the chord's camera-pixel extents from
        :func:`chord_raster_extent`; then the raster model (module docstring) replaces the
        camera-pixel pose floors. None (default): edges with sub-pixel grey levels.
    column_step_px : float
        Spacing of the boundary columns, view px (``detection.column_step_px``); with the raster
        model the slope's lever is the fitted span, this times ``boundary_points``.
    boundary_width_px, rim_width_px : float, optional
        Box-equivalent edge widths across the boundary and the rim, view px
        (:class:`wheelsink.types.FrameQuality`); beyond :data:`SHARP_WIDTH_PX` they add the
        blur term (module docstring, "Trouble"). None or NaN: no term.
    boundary_sag_px : float, optional
        The boundary's bow over its fitted span, view px; adds the sag term.
    motion_blur_px : float, optional
        The motion blur along the travel the rays were matched to, view px
        (:class:`wheelsink.types.FrameQuality`); adds the motion term in place of the rim width.
    blockiness : float, optional
        JPEG blocking near the boundary (:class:`wheelsink.types.FrameQuality`); adds the JPEG term.
    lens_k1, lens_k1_std, lens_shift_px, lens_sag_px : float, optional
        The radial distortion the rim and boundary show (:class:`wheelsink.types.FrameQuality`);
        beyond :data:`LENS_SIGNIFICANCE` sigma its sinkage shift adds the lens term (:func:`lens_trouble`).

    Returns
    -------
    (sinkage_std_m, entry_angle_std_rad, departure_angle_std_rad); NaN where an input is not
    finite.
    """
    g = view_px_per_camera_px
    n_eff = max(boundary_points / LINE_CORRELATION_COLUMNS, 1.0)
    s_line = line_residual_px / math.sqrt(n_eff)
    s_circle = rim_residual_px / math.sqrt(max(rim_points, 5.0))
    r = radius_px
    chord_px = max(r * (math.sin(abs(entry_angle_rad)) + math.sin(abs(departure_angle_rad))), 10.0)
    if raster_steps is None or chord_camera_px is None:
        floor = SMOOTH_FLOOR_PX
        s_pose = POSE_FLOOR_CAMERA_PX * g
        lever_px = chord_px
        s_tilt = POSE_TILT_CAMERA_PX * g / r
    else:
        # a k-step staircase: the least-squares line's offset and tilt errors fall as 1 / k
        quantised = 1.0 / math.sqrt(1.0 + float(raster_steps) ** 2)
        # the line sits z_px = r (1 - cos(half angle)) above the rim's lowest point; below a camera
        # pixel or two of soil the edge is found too high (a bias, not noise: carried as sigma)
        s_thin = thin_strip_px(r, entry_angle_rad, departure_angle_rad, g)
        s_pose = math.hypot(RASTER_OFFSET_CAMERA_PX * g * quantised, s_thin)
        lever_px = min(max(column_step_px * boundary_points, 10.0), chord_px)
        s_tilt = RASTER_TILT_CAMERA_PX * quantised / max(float(chord_camera_px), 1.0)
        floor = FLOOR_PX
    s_px = math.sqrt(s_line ** 2 + 2.0 * s_circle ** 2 + floor ** 2 + s_pose ** 2
                     + trouble_px(boundary_width_px, rim_width_px, boundary_sag_px, g, motion_blur_px=motion_blur_px,
                                  blockiness=blockiness, line_residual_px=line_residual_px, lens_k1=lens_k1,
                                  lens_k1_std=lens_k1_std, lens_shift_px=lens_shift_px,
                                  lens_sag_px=lens_sag_px) ** 2)
    # the line's slope error: its offset error spread over the horizontal extent it was fitted on
    s_slope = math.hypot(SLOPE_GAIN * s_line / (lever_px / math.sqrt(12.0)), s_tilt)
    # a shift along the line's normal turns both contact points by the same angle (chord half angle)
    half_angle = 0.5 * (abs(entry_angle_rad) + abs(departure_angle_rad))
    s_angle = math.sqrt((s_px / (r * max(math.sin(half_angle), 0.05))) ** 2 + s_slope ** 2 + ANGLE_FLOOR_RAD ** 2)
    return s_px * wheel_radius_m / r, s_angle, s_angle
