"""Plain data types passed between the vision stages.

Coordinates are pixels of the wheel-plane view (the image after the homography): x right, y
down, origin top-left, pixel centres at integers (OpenCV convention). Points are (x, y), never
(row, col).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["CircleFit", "LineFit", "Measurement", "STATUSES"]

#: Per-frame statuses, in the order a consumer should read them. ``implausible``: a boundary was
#: found but a gross-error check refutes it (the reason says which); not a measurement.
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
    boundary_polyline_px: np.ndarray = field(default_factory=lambda: np.empty((0, 2)), repr=False, compare=False)

    @property
    def ok(self) -> bool:
        return self.status == "ok"
