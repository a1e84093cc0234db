"""Plain data types passed between the vision stages.

Coordinates are pixels of the wheel-plane view (the image after the homography): x right, y
down, origin top-left, pixel centres at integers (OpenCV convention). Points are (x, y), never
(row, col).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["CircleFit", "LineFit", "Measurement", "FrameQuality", "STATUSES"]

#: Per-frame statuses, in the order a consumer should read them. ``implausible``: a boundary was
#: found but a gross-error check refutes it (the reason says which: a wheel-face edge, a sinkage
#: beyond the configured depth or an entry angle beyond 90 deg, a circle that jumped from the
#: previous frame's); not a measurement. ``bad_frame``: the frame cannot be measured (not an
#: image, blank, saturated, or the bands the cues read are clipped or without contrast).
STATUSES = ("ok", "not_in_contact", "no_wheel", "no_boundary", "implausible", "bad_frame")


@dataclass(frozen=True)
class CircleFit:
    """A wheel circle in the wheel-plane view.

    Falsy when the fit failed; ``reason`` then says why.
    """

    center_px: tuple[float, float] = (float("nan"), float("nan"))
    radius_px: float = float("nan")
    inlier_fraction: float = 0.0  #: fraction of visible rim rays whose edge agrees with the circle
    residual_px: float = float("nan")  #: RMS geometric residual of the inliers
    n_points: int = 0
    reason: str = ""
    edge_strength: float = float("nan")  #: median rim gradient, grey levels per px
    #: rim edge points used by the fit, ndarray of shape (N, 2), (x, y)
    points_px: np.ndarray = field(default_factory=lambda: np.empty((0, 2)), repr=False, compare=False)

    def __bool__(self) -> bool:
        return bool(not self.reason and np.isfinite(self.radius_px))


@dataclass(frozen=True)
class LineFit:
    """The wheel-terrain boundary as y = a x + b in the wheel-plane view.

    ``polyline_px`` keeps the measured boundary points (N, 2) sorted by x, since on rugged soil
    the boundary is not straight. Falsy when the fit failed; ``reason`` says why.
    """

    a: float = float("nan")
    b: float = float("nan")
    residual_px: float = float("nan")  #: RMS residual of the inliers (perpendicular)
    n_points: int = 0  #: boundary points found
    n_inliers: int = 0
    reason: str = ""
    polyline_px: np.ndarray = field(default_factory=lambda: np.empty((0, 2)), repr=False, compare=False)

    def __bool__(self) -> bool:
        return bool(not self.reason and np.isfinite(self.a) and np.isfinite(self.b))


@dataclass(frozen=True)
class FrameQuality:
    """What the frame looks like where the detector read it (``wheelsink.detector``'s quality
    figures; they set the plausibility checks and widen sigma, ``wheelsink.uncertainty``).

    Shares are of the samples in each band; grey levels are of the 0-255 camera frame; widths
    are in view px and are the width of the uniform (box) blur with the same second moment of
    the edge's derivative (a sharp anti-aliased edge reads about 1-1.5 px).
    """

    clipped_rim: float = float("nan")  #: share of rim-band samples with a channel at 255 or all at 0
    clipped_face: float = float("nan")  #: the same, in the face band just above the boundary
    clipped_soil: float = float("nan")  #: the same, in the soil band just below the boundary
    boundary_contrast: float = float("nan")  #: colour step across the boundary, grey levels
    boundary_noise: float = float("nan")  #: sd of the soil side along that step, grey levels
    boundary_width_px: float = float("nan")  #: edge width across the boundary (median of columns)
    rim_contrast: float = float("nan")  #: grey step across the rim edge (median of rays)
    rim_width_px: float = float("nan")  #: edge width across the rim (median of rays)
    chroma: float = float("nan")  #: mean channel spread (max - min) of the sampled bands: 0 on a mono camera
    #: the boundary's bow: a parabola's sag over the fitted span (view px; negative when the
    #: ends lie above the middle). A straight soil edge seen through an uncorrected barrel lens
    #: bows like this; rough soil bows too, by less over a whole chord
    boundary_sag_px: float = float("nan")
    #: length of a motion blur along the travel (the view's x), view px; 0 when none is seen
    #: (``wcp.motion_blur_px`` along the travel, less the isotropic blur it shares with the
    #: vertical)
    motion_blur_px: float = float("nan")
    #: JPEG blocking near the boundary: mean grey step across the camera's 8 px block grid over
    #: the mean step inside the blocks (1: never block-coded; about 2 at quality 12)
    blockiness: float = float("nan")
    #: an unmodelled radial lens distortion the rim and boundary show together
    #: (:func:`wheelsink.distortion.radial_distortion_fit`): Brown k1 about the camera frame's
    #: centre (radius over the half-diagonal) and its 1-sigma, the view sinkage shift (view px)
    #: and the boundary bow (view px) it accounts for
    lens_k1: float = float("nan")
    lens_k1_std: float = float("nan")
    lens_shift_px: float = float("nan")
    lens_sag_px: float = float("nan")

    @property
    def boundary_cnr(self) -> float:
        """Contrast-to-noise ratio of the boundary."""
        return self.boundary_contrast / max(self.boundary_noise, 1.0)


@dataclass(frozen=True)
class Measurement:
    """One frame's result.

    ``sinkage_m`` and the angles are NaN unless ``status == "ok"``. Angles are in radians from
    the downward vertical: ``entry_angle_rad`` towards the front (travel direction),
    ``departure_angle_rad`` towards the rear. The departure angle is negative when the rear
    contact point lies ahead of the wheel's lowest point (a steeply tilted boundary); the contact
    arc then runs from -theta2 to theta1 as the terramechanics integrals expect.
    """

    status: str
    reason: str = ""
    sinkage_m: float = float("nan")
    entry_angle_rad: float = float("nan")
    departure_angle_rad: float = float("nan")
    center_px: tuple[float, float] = (float("nan"), float("nan"))
    radius_px: float = float("nan")
    line: tuple[float, float] = (float("nan"), float("nan"))  #: (a, b) of y = a x + b, view px
    entry_point_px: tuple[float, float] = (float("nan"), float("nan"))
    departure_point_px: tuple[float, float] = (float("nan"), float("nan"))
    rim_inlier_fraction: float = 0.0
    rim_residual_px: float = float("nan")
    line_residual_px: float = float("nan")
    boundary_points: int = 0
    tracking: bool = False  #: True when the frame was measured from the previous frame's fit
    #: 1-sigma of sinkage (m) and angles (rad) from the quality figures (wheelsink.uncertainty);
    #: NaN unless ok, and for the baselines
    sinkage_std_m: float = float("nan")
    entry_angle_std_rad: float = float("nan")
    departure_angle_std_rad: float = float("nan")
    time_ms: float = float("nan")
    #: 1-sigma of the run-constant thin-strip bias of the sinkage, m, on hard-edged rasters
    #: (:func:`wheelsink.uncertainty.thin_strip_bias_m`); NaN where not modelled
    sinkage_bias_m: float = float("nan")
    #: the frame's quality where it was read (None when no boundary was fitted, and for the baselines)
    quality: FrameQuality | None = field(default=None, compare=False)
    boundary_polyline_px: np.ndarray = field(default_factory=lambda: np.empty((0, 2)), repr=False, compare=False)

    @property
    def ok(self) -> bool:
        return self.status == "ok"
