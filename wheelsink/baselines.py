"""Baseline sinkage methods, measured on the same frames and written to the same CSV.

- ``algorithm1``: the seed paper's Algorithm 1 done straight (Hough circle, Canny edges in a
  junction ROI, one least-squares line), with the listing's two slips fixed (eqs. 10 and 16).
- ``vse``: visual sinkage estimation after Reina et al. 2006: equally spaced dark concentric
  circles on the wheel face; where the soil interrupts each circle gives contact points.
- ``rim-intensity``: after Brooks, Iagnemma et al. 2006: the largest intensity change along
  an annulus on the rim, on the front and on the rear, gives the contact points.

All three take the wheel circle from the Hough transform as published (no sub-pixel rim fit),
which is what sets them apart from the WTB-WCP detector.
"""
from __future__ import annotations

import time

import cv2
import numpy as np

from . import geometry
from .calibration import ViewMapping
from .config import Config
from .detector import check_frame
from .types import Measurement
from .wtb import _ls_line

__all__ = ["Algorithm1Detector", "VSEDetector", "RimIntensityDetector", "DEFAULT_VSE_RING_FRACTIONS"]

#: radii of the face's concentric rings as fractions of the wheel radius (generator default,
#: plus the sticker's outline ring)
DEFAULT_VSE_RING_FRACTIONS = (0.35, 0.5, 0.65, 0.8, 0.92)


class _HoughBaseline:
    method = ""

    def __init__(self, config: Config):
        self.config = config
        self.mapping = ViewMapping.from_config(config)

    def reset(self):
        pass

    def _circle(self, frame):
        """Warp, grey (eq. 11), Gaussian 3x3 (eq. 12), Hough gradient (eqs. 13-15)."""
        view = cv2.warpPerspective(frame, self.config.homography.matrix, self.mapping.view_size_px)
        gray = cv2.GaussianBlur(cv2.cvtColor(view, cv2.COLOR_BGR2GRAY), (3, 3), 0)
        lo, hi = self.config.detection.radius_px
        circles = cv2.HoughCircles(gray, cv2.HOUGH_GRADIENT, dp=1, minDist=hi, param1=100, param2=30,
                                   minRadius=int(lo), maxRadius=int(np.ceil(hi)))
        if circles is None:
            return view, gray, None
        cx, cy, r = (float(v) for v in circles[0, 0, :3])
        if r <= 0:
            return view, gray, None
        return view, gray, (cx, cy, r)

    def measure(self, frame) -> Measurement:
        t0 = time.perf_counter()
        reason = check_frame(frame)
        if reason:
            return Measurement(status="bad_frame", reason=reason, time_ms=_ms(t0))
        view, gray, circle = self._circle(frame)
        if circle is None:
            return Measurement(status="no_wheel", reason="no Hough circle in the radius window", time_ms=_ms(t0))
        line, reason = self._boundary(view, gray, circle)
        if line is None:
            return Measurement(status="no_boundary", reason=reason, center_px=circle[:2], radius_px=circle[2],
                               time_ms=_ms(t0))
        return self._result(circle, line, _ms(t0))

    def _result(self, circle, line, time_ms) -> Measurement:
        cx, cy, r = circle
        common = dict(center_px=(cx, cy), radius_px=r, line=line, time_ms=time_ms)
        ang = geometry.contact_angles((cx, cy), r, line, self.config.wheel.travel_direction)
        z = geometry.sinkage_from_fit((cx, cy), r, line, self.config.wheel.radius_m)
        if ang is None or z <= 0:
            return Measurement(status="not_in_contact", reason="boundary does not cut the wheel", **common)
        return Measurement(status="ok", sinkage_m=z, entry_angle_rad=ang[0], departure_angle_rad=ang[1],
                           entry_point_px=ang[2], departure_point_px=ang[3], **common)

    def _boundary(self, view, gray, circle):
        raise NotImplementedError


class Algorithm1Detector(_HoughBaseline):
    """The seed paper's Algorithm 1, straight: every Canny edge pixel in the ROI is a boundary
    point, one least-squares line (eq. 10) through them."""

    method = "algorithm1"

    def _boundary(self, view, gray, circle):
        cx, cy, r = circle
        roi = self.config.detection.boundary_roi_px
        if roi is None:  # the junction: the lower half of the wheel
            roi = (cx - 0.95 * r, cy + 0.5 * r, cx + 0.95 * r, cy + r)
        h, w = gray.shape
        x0, y0 = max(int(roi[0]), 0), max(int(roi[1]), 0)
        x1, y1 = min(int(roi[2]), w), min(int(roi[3]), h)
        edges = cv2.Canny(gray, 50, 150)
        ys, xs = np.nonzero(edges[y0:y1, x0:x1])
        if len(xs) < 2 or np.ptp(xs) == 0:
            return None, "no edge points in the junction ROI"
        return _ls_line((xs + x0).astype(float), (ys + y0).astype(float)), ""


def _ring_samples(gray, cx, cy, radius, phi):
    x = (cx + radius * np.sin(phi)).astype(np.float32)
    y = (cy + radius * np.cos(phi)).astype(np.float32)
    return cv2.remap(gray, x[None], y[None], cv2.INTER_LINEAR).astype(np.float32)[0]


def _arc_around_bottom(present: np.ndarray, phi: np.ndarray, run=3):
    """Ends of the run of 'absent' samples around phi = 0 (straight down): the first angle on
    each side after which ``run`` consecutive samples are present again."""
    n = len(phi)
    if present[0]:
        return None
    ends = []
    for direction in (1, -1):
        count = 0
        for k in range(1, n // 2):
            if present[(direction * k) % n]:
                count += 1
                if count >= run:
                    ends.append((k - run + 0.5) * (2 * np.pi / n))
                    break
            else:
                count = 0
        else:
            return None
    return ends[0], ends[1]  # towards +x, towards -x


class VSEDetector(_HoughBaseline):
    """Reina et al. 2006: where the soil interrupts the face's concentric dark circles."""

    method = "vse"

    def __init__(self, config, ring_fractions=DEFAULT_VSE_RING_FRACTIONS):
        super().__init__(config)
        self.ring_fractions = ring_fractions

    def _boundary(self, view, gray, circle):
        cx, cy, r = circle
        phi = np.linspace(0, 2 * np.pi, 1440, endpoint=False)
        g = gray.astype(np.float32)
        up = np.abs(np.angle(np.exp(1j * (phi - np.pi)))) < np.deg2rad(60)  # the face above the hub
        pts, scale = [], []
        for f in self.ring_fractions:
            # the ring itself: the darkest circle near its nominal radius on the upper face
            # (the Hough radius may be an inner edge's, so the search is wide)
            cand = f * r * (1 + np.arange(-0.12, 0.1201, 0.003))
            means = [_ring_samples(g, cx, cy, rr, phi[up]).mean() for rr in cand]
            rho = float(cand[int(np.argmin(means))])
            ring = np.minimum.reduce([_ring_samples(g, cx, cy, rho + d, phi) for d in (-1.5, 0, 1.5)])
            ref = 0.5 * (_ring_samples(g, cx, cy, rho - 6, phi) + _ring_samples(g, cx, cy, rho + 6, phi))
            contrast = ref - ring
            typical = float(np.median(contrast[up]))  # the ring's own contrast where no soil is
            if typical < 15:
                continue
            scale.append(rho / f)
            arc = _arc_around_bottom(contrast > 0.5 * typical, phi, run=12)
            if arc is None:
                continue
            for a in (arc[0], -arc[1]):
                pts.append((cx + rho * np.sin(a), cy + rho * np.cos(a)))
        if len(pts) < 2:
            return None, "soil interrupts no face circle (sinkage above the outermost circle?)"
        pts = np.array(pts)
        if np.ptp(pts[:, 0]) < 1:
            return None, "contact points are degenerate"
        # the rings are a calibrated pattern: they give the wheel radius in pixels too
        self._radius_px = float(np.median(scale))
        return _ls_line(pts[:, 0], pts[:, 1]), ""

    def measure(self, frame):
        self._radius_px = None
        m = super().measure(frame)
        if self._radius_px is None or not m.ok:
            return m
        circle = (m.center_px[0], m.center_px[1], self._radius_px)
        return self._result(circle, m.line, m.time_ms)


class RimIntensityDetector(_HoughBaseline):
    """Brooks, Iagnemma et al. 2006: the largest intensity change along the rim annulus."""

    method = "rim-intensity"

    def _boundary(self, view, gray, circle):
        cx, cy, r = circle
        phi = np.linspace(-np.pi / 2, np.pi / 2, 721)  # lower half, 0 = straight down
        g = gray.astype(np.float32)
        prof = np.mean([_ring_samples(g, cx, cy, f * r, phi) for f in (0.965, 0.975, 0.985)], axis=0)
        prof = cv2.GaussianBlur(prof[None], (1, 9), 0)[0]
        d = np.abs(np.gradient(prof))
        front = phi > np.deg2rad(1)
        rear = phi < -np.deg2rad(1)
        if d[front].max() < 2 or d[rear].max() < 2:
            return None, "no intensity change along the rim"
        a1 = phi[front][np.argmax(d[front])]
        a2 = phi[rear][np.argmax(d[rear])]
        rho = 0.975 * r
        x = np.array([cx + rho * np.sin(a1), cx + rho * np.sin(a2)])
        y = np.array([cy + rho * np.cos(a1), cy + rho * np.cos(a2)])
        if abs(x[1] - x[0]) < 1:
            return None, "contact points are degenerate"
        a = (y[1] - y[0]) / (x[1] - x[0])
        return (float(a), float(y[0] - a * x[0])), ""


def _ms(t0):
    return (time.perf_counter() - t0) * 1e3
