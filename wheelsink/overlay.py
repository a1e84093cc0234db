"""Result overlays in the style of the seed paper's Figure 6, drawn on the wheel-plane view."""
from __future__ import annotations

import math

import cv2
import numpy as np

from .types import Measurement

__all__ = ["draw_overlay"]

_PINK = (203, 102, 255)
_GREEN = (60, 220, 60)
_RED = (40, 40, 230)
_BLUE = (230, 120, 40)
_YELLOW = (40, 220, 240)


def _pt(p, shift=4):
    return (int(round(p[0] * (1 << shift))), int(round(p[1] * (1 << shift))))


def draw_overlay(view_bgr: np.ndarray, m: Measurement) -> np.ndarray:
    """A copy of the view with the circle, centre, boundary, contact points and z drawn.

    Parameters
    ----------
    view_bgr : ndarray (H, W, 3) uint8, the wheel-plane view of the frame.
    m : Measurement of that frame.
    """
    img = view_bgr.copy()
    h, w = img.shape[:2]
    sh = 4
    if np.isfinite(m.radius_px):
        cv2.circle(img, _pt(m.center_px), int(round(m.radius_px * (1 << sh))), _PINK, 2, cv2.LINE_AA, sh)
        cv2.circle(img, _pt(m.center_px), 5 << sh, _GREEN, -1, cv2.LINE_AA, sh)
    a, b = m.line
    if np.isfinite(a) and np.isfinite(b):
        cv2.line(img, _pt((0, b)), _pt((w - 1, a * (w - 1) + b)), _GREEN, 2, cv2.LINE_AA, sh)
    poly = m.boundary_polyline_px
    if len(poly) > 1:
        cv2.polylines(img, [np.array([_pt(p) for p in poly], np.int32)], False, _YELLOW, 1, cv2.LINE_AA, sh)
    lines = [f"status: {m.status}"]
    if m.ok:
        for p, colour in ((m.entry_point_px, _RED), (m.departure_point_px, _BLUE)):
            cv2.circle(img, _pt(p), 6 << sh, colour, 2, cv2.LINE_AA, sh)
            cv2.line(img, _pt(m.center_px), _pt(p), colour, 1, cv2.LINE_AA, sh)
        lines += [f"z = {m.sinkage_m * 1e3:.2f} mm",
                  f"theta1 = {math.degrees(m.entry_angle_rad):.1f} deg (entry)",
                  f"theta2 = {math.degrees(m.departure_angle_rad):.1f} deg (departure)"]
    elif m.reason:
        lines.append(m.reason[:60])
    scale = max(0.5, w / 1400)
    for i, text in enumerate(lines):
        org = (12, int(28 * scale * (i + 1)))
        cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 4, cv2.LINE_AA)
        cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return img
