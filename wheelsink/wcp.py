"""Wheel centre position (WCP): coarse Hough search, then a sub-pixel rim fit.

The Hough gradient method (seed paper eqs. 11-15) finds the centre roughly but, where edges are
concentric (rim band, sticker ring, hub), often the wrong radius. So the Hough result only seeds
a second stage: radial rays from its centre, edge peaks along each ray, a RANSAC circle over the
peaks for an accurate centre (every concentric ring shares it), the outermost edge that the rays
see together from there (the rim, never an inner ring), and a robust geometric circle fit on
the per-ray edge points.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from ._stats import median
from .types import CircleFit

__all__ = [
    "GRAY_WEIGHTS_BGR",
    "to_gray",
    "hough_candidates",
    "ray_directions",
    "edge_peaks",
    "radial_gradient",
    "motion_blur_px",
    "MIN_MOTION_BLUR_PX",
    "outermost_coherent_edge",
    "ransac_circle",
    "fit_circle",
    "fit_circle_algebraic",
]

#: eq. (11): H_Y = 0.299 R + 0.587 G + 0.114 B, in OpenCV's B, G, R order
GRAY_WEIGHTS_BGR = np.array([0.114, 0.587, 0.299], dtype=np.float32)


def to_gray(samples_bgr: np.ndarray) -> np.ndarray:
    """Grey values (eq. 11) of BGR samples, shape (..., 3) -> (...), float32."""
    return samples_bgr @ GRAY_WEIGHTS_BGR


def hough_candidates(gray_view: np.ndarray, radius_px, *, scale=1.0, max_candidates=5):
    """Coarse wheel circles by the Hough gradient method (seed paper eqs. 13-15).

    Parameters
    ----------
    gray_view : ndarray (H, W), uint8
        Grey wheel-plane view sampled at ``scale``: its pixel (i, j) is the view point
        ((i + 0.5) / scale - 0.5, (j + 0.5) / scale - 0.5), as
        :meth:`wheelsink.calibration.ViewMapping.warp_scaled` makes it. A reduced scale both
        smooths (the role of eq. 12) and speeds the search up.
    radius_px : (float, float)
        Radius search window in full-scale view pixels.

    Returns
    -------
    ndarray of shape (K, 3): (cx, cy, r) in full-scale view pixels, best first; K may be 0.
    Detections with a non-positive radius or a centre outside the view are dropped
    (HoughCircles can return [0, 0, 0]).
    """
    img = cv2.GaussianBlur(gray_view, (3, 3), 0) if scale >= 1.0 else gray_view  # eq. (12)
    rmin = max(1, int(np.floor(radius_px[0] * scale)))
    rmax = int(np.ceil(radius_px[1] * scale))
    circles = cv2.HoughCircles(img, cv2.HOUGH_GRADIENT, dp=1, minDist=max(8, rmin // 4),
                               param1=100, param2=max(12, int(100 * scale)), minRadius=rmin, maxRadius=rmax)
    if circles is None:
        return np.empty((0, 3))
    c = circles.reshape(-1, circles.shape[-1])[:, :3].astype(np.float64)
    c[:, :2] = (c[:, :2] + 0.5) / scale - 0.5
    c[:, 2] /= scale
    h, w = gray_view.shape[:2]
    W, H = w / scale, h / scale
    keep = (c[:, 2] > 0) & (c[:, 0] >= 0) & (c[:, 0] < W) & (c[:, 1] >= 0) & (c[:, 1] < H)
    return c[keep][:max_candidates]


def ray_directions(n_rays: int) -> np.ndarray:
    """Unit vectors (n_rays, 2) at evenly spaced angles; angle 0 points down (+y), then
    towards +x. Ray k has angle 2 pi k / n from the downward vertical."""
    phi = 2 * np.pi * np.arange(n_rays) / n_rays
    return np.stack([np.sin(phi), np.cos(phi)], axis=1)


def _robust_level(g: np.ndarray, valid: np.ndarray, stride: int = 4) -> float:
    """1.4826 x the median gradient magnitude (mostly flat regions: the noise of this frame).

    Every ``stride``-th sample along the rays is enough for a median of tens of thousands of
    values, at a quarter of the cost.
    """
    v = valid[:, ::stride]
    sub = g[:, ::stride].ravel() if v.all() else g[:, ::stride][v]  # (a mask copy costs more)
    if sub.size < 50:
        sub = g[valid]
    return 1.4826 * median(sub) if sub.size else 0.0


def _smooth_rows(prof, valid, all_valid, sigma):
    """Gaussian smoothing of each row of ``prof`` with ``sigma`` samples (none below 0.3), and the
    valid mask eroded by the kernel where some samples are not valid."""
    if sigma > 0.3:
        k = int(np.ceil(3 * sigma)) * 2 + 1
        prof = cv2.GaussianBlur(prof, (k, 1), sigmaX=sigma, sigmaY=0, borderType=cv2.BORDER_REPLICATE)
        if not all_valid:
            valid = cv2.erode(valid.astype(np.uint8), np.ones((1, k), np.uint8)).astype(bool)
    return prof, valid


def radial_gradient(profiles: np.ndarray, step_px: float, *, smooth_px=1.0):
    """|d profile / dr| in grey levels per pixel after Gaussian smoothing along each ray.

    ``smooth_px`` is one Gaussian sigma (px) for every ray, or one per ray (n_rays,): a ray
    crossing an edge smeared by a motion blur (:func:`motion_blur_px`) is smoothed to the blur's
    scale, so the flat top of its box-shaped gradient becomes one peak at the box's centre (the
    blurred step's 0.5 level: a symmetric kernel does not move an isolated edge). Per-ray sigmas
    are rounded to 0.25 px and each distinct value is one row-wise blur.

    Returns (g, valid): arrays of the profiles' shape; g is 0 where not valid (near NaN).
    """
    valid = np.isfinite(profiles)
    all_valid = bool(valid.all())  # the usual case: every ray inside the frame
    prof = np.asarray(profiles if all_valid else np.where(valid, profiles, 0.0), dtype=np.float32)
    sig = np.asarray(smooth_px, dtype=np.float64)
    if sig.ndim == 0:
        prof, valid = _smooth_rows(prof, valid, all_valid, float(sig) / step_px)
    else:
        levels = np.round(sig / 0.25) * 0.25
        out, val = np.empty_like(prof), valid.copy()
        for lv in np.unique(levels):
            rows = np.nonzero(levels == lv)[0]
            sub_valid = valid[rows]
            out[rows], val[rows] = _smooth_rows(np.ascontiguousarray(prof[rows]), sub_valid,
                                                bool(sub_valid.all()), lv / step_px)
        prof, valid = out, val
    # np.gradient's central and one-sided differences, written out (it costs twice as much)
    g = np.empty_like(prof)
    g[:, 1:-1] = prof[:, 2:] - prof[:, :-2]
    g[:, 1:-1] *= 0.5
    g[:, 0] = prof[:, 1] - prof[:, 0]
    g[:, -1] = prof[:, -1] - prof[:, -2]
    np.abs(g, out=g)
    g *= 1.0 / step_px
    if not all_valid:
        g[~valid] = 0.0
    return g, valid


def outermost_coherent_edge(g: np.ndarray, valid: np.ndarray, radii: np.ndarray, *, rel_height=0.15,
                            min_share=0.5, band_px=1.5, noise_factor=2.0):
    """Radius of the outermost edge that the rays see together.

    With the centre known, a circle's edge adds up coherently in the ray-averaged gradient
    profile while noise and texture average out. The wheel rim is the outermost peak of that
    profile whose height above the baseline is at least ``rel_height`` of the highest and that
    at least ``min_share`` of the rays see as an edge of their own within ``band_px``:
    concentric inner rings are higher but lie inside, grouser tips outside the rim are strong
    but seen by few rays.

    Parameters
    ----------
    g, valid : ndarray (n_rays, n_samples), from :func:`radial_gradient`.
    radii : ndarray (n_samples,), radius of each sample, px.

    Returns the radius (sub-sample, parabolic) or NaN.
    """
    n_valid = valid.sum(axis=0)
    mean = g.sum(axis=0) / np.maximum(n_valid, 1)
    ok = n_valid >= 0.2 * g.shape[0]
    if ok.sum() < 5:
        return float("nan")
    h = np.where(ok, mean - median(mean[ok]), 0.0)
    top = h.max()
    if top <= 0:
        return float("nan")
    step = radii[1] - radii[0]
    thr = noise_factor * _robust_level(g, valid)
    ray_peak = np.zeros_like(valid)
    ray_peak[:, 1:-1] = (g[:, 1:-1] >= g[:, :-2]) & (g[:, 1:-1] > g[:, 2:]) & (g[:, 1:-1] > thr)
    w = max(1, int(round(band_px / step)))
    near = cv2.dilate(ray_peak.astype(np.uint8), np.ones((1, 2 * w + 1), np.uint8)).astype(bool)
    share = near.sum(axis=0) / np.maximum(n_valid, 1)
    is_peak = np.zeros_like(ok)
    is_peak[1:-1] = ((h[1:-1] >= h[:-2]) & (h[1:-1] > h[2:]) & (h[1:-1] >= rel_height * top) & ok[1:-1]
                     & (share[1:-1] >= min_share))
    idx = np.nonzero(is_peak)[0]
    if idx.size == 0:
        return float("nan")
    k = idx[-1]
    left_h, m, r = h[k - 1], h[k], h[k + 1]
    denom = left_h - 2 * m + r
    delta = 0.5 * (left_h - r) / denom if abs(denom) > 1e-12 else 0.0
    return float(radii[k] + np.clip(delta, -0.5, 0.5) * step)


def edge_peaks(profiles: np.ndarray, step_px: float, *, smooth_px=1.0, min_gradient=4.0,
               noise_factor=5.0, rel_gradient=0.0):
    """Sub-pixel gradient peaks along radial intensity profiles.

    Parameters
    ----------
    profiles : ndarray (n_rays, n_samples)
        Grey values sampled along each ray at spacing ``step_px``; NaN where not sampled.
    smooth_px : float or ndarray (n_rays,)
        Gaussian smoothing along the ray before differencing (symmetric, so it does not move
        an edge); keeps pixel noise from making peaks. One per ray: :func:`radial_gradient`.
    min_gradient : float or ndarray (n_rays,)
        Smallest edge strength kept, grey levels per pixel (one per ray: a ray across a
        motion-blurred edge sees its step spread over the blur).
    noise_factor : float
        ... and at least this many robust sigmas of all gradient values (mostly flat regions,
        so this measures the noise of this frame).
    rel_gradient : float
        Peaks weaker than this share of the ray's strongest peak are dropped.

    Returns
    -------
    ray_index (M,), position (M,) in samples (sub-sample, parabolic), strength (M,) in grey
    levels per pixel.
    """
    g, valid = radial_gradient(profiles, step_px, smooth_px=smooth_px)
    floor = np.asarray(min_gradient, dtype=np.float64)
    floor = floor[:, None] if floor.ndim else float(floor)
    thr = np.maximum(floor, noise_factor * _robust_level(g, valid)) if noise_factor > 0 else floor
    left, mid, right = g[:, :-2], g[:, 1:-1], g[:, 2:]
    is_peak = (mid >= left) & (mid > right) & (mid >= thr)
    if rel_gradient > 0:
        is_peak &= mid >= rel_gradient * mid.max(axis=1, keepdims=True)
    ri, si = np.nonzero(is_peak)
    left_h, m, r = left[ri, si], mid[ri, si], right[ri, si]
    denom = left_h - 2 * m + r
    delta = np.where(np.abs(denom) > 1e-12, 0.5 * (left_h - r) / np.where(denom == 0, 1, denom), 0.0)
    return ri, si + 1 + np.clip(delta, -0.5, 0.5), m


def _circles_through(p1, p2, p3):
    """Centres (T, 2) and radii (T,) of the circles through point triples (T, 2) each."""
    ax, ay = p1[:, 0], p1[:, 1]
    bx, by = p2[:, 0], p2[:, 1]
    cx, cy = p3[:, 0], p3[:, 1]
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    d = np.where(np.abs(d) < 1e-9, np.nan, d)
    a2, b2, c2 = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
    ux = (a2 * (by - cy) + b2 * (cy - ay) + c2 * (ay - by)) / d
    uy = (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / d
    return np.column_stack([ux, uy]), np.hypot(ax - ux, ay - uy)


def _in_annulus(points, c, r, band_px):
    """(T, M) bool: point m within ``band_px`` of circle t, i.e. |hypot - r| <= band. Squared
    distances against the annulus' squared radii, in float32 on coordinates relative to the
    points' mean: no square root, and a third of the memory traffic of float64."""
    o = points.mean(axis=0)
    p = (points - o).astype(np.float32)
    cc = (c - o).astype(np.float32)
    dx = p[None, :, 0] - cc[:, :1]
    dy = p[None, :, 1] - cc[:, 1:]
    d2 = dx * dx
    d2 += dy * dy
    lo = np.maximum(r - band_px, 0.0).astype(np.float32)[:, None]
    hi = (r + band_px).astype(np.float32)[:, None]
    return (d2 >= lo * lo) & (d2 <= hi * hi)


def ransac_circle(points: np.ndarray, ray_index: np.ndarray, n_rays: int, radius_px, *, center_hint=None,
                  max_center_shift=40.0, band_px=1.5, n_trials=300, min_share=0.25, seed=0):
    """The best-supported circle among edge points on radial rays, refined.

    A 3-point RANSAC over all edge points; support is the number of distinct rays with an
    edge within ``band_px``. Whichever concentric ring wins (sticker outline, face rings, the
    rim), its centre is the wheel centre, which is what this stage is for; the rim radius is
    chosen afterwards (:func:`outermost_coherent_edge`).

    Parameters
    ----------
    points : ndarray (M, 2), (x, y) edge points; ``ray_index`` (M,) says which ray each is on.
    radius_px : (float, float) radii to consider.
    center_hint : (x, y), optional; circles whose centre is farther than ``max_center_shift``
        from it are not considered.
    min_share : float
        Least share of the rays that must support the circle.

    Returns
    -------
    (cx, cy, r, support) or None.
    """
    m = len(points)
    if m < 3:
        return None
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, m, (n_trials, 3))
    distinct = ((ray_index[idx[:, 0]] != ray_index[idx[:, 1]]) & (ray_index[idx[:, 1]] != ray_index[idx[:, 2]])
                & (ray_index[idx[:, 0]] != ray_index[idx[:, 2]]))
    idx = idx[distinct]
    c, r = _circles_through(points[idx[:, 0]], points[idx[:, 1]], points[idx[:, 2]])
    ok = np.isfinite(r) & (r >= radius_px[0] - 3) & (r <= radius_px[1] + 3)
    if center_hint is not None:
        ok &= np.hypot(c[:, 0] - center_hint[0], c[:, 1] - center_hint[1]) <= max_center_shift
    c, r = c[ok], r[ok]
    if len(r) == 0:
        return None
    # score every circle on a subset of the points, then the best few on all of them
    sub = rng.choice(m, size=min(m, 256), replace=False)
    top = np.argsort(-_in_annulus(points[sub], c, r, band_px).sum(axis=1))[:8]
    c, r = c[top], r[top]
    near = _in_annulus(points, c, r, band_px)
    # distinct rays with support: one vote per ray per circle
    votes = np.zeros((len(r), n_rays), dtype=bool)
    t_idx, p_idx = np.nonzero(near)
    votes[t_idx, ray_index[p_idx]] = True
    support = votes.sum(axis=1)
    k = int(np.argmax(support))
    if support[k] < min_share * n_rays:
        return None
    cx, cy, rk = float(c[k, 0]), float(c[k, 1]), float(r[k])
    # a 3-point circle is noisy: refit it on all edge points near it (both edges of a thin
    # dark ring, so neither is preferred on one side of the wheel, which would shift the centre)
    prev = None
    for band in (2.0 * band_px,) * 3:
        d = np.abs(np.hypot(points[:, 0] - cx, points[:, 1] - cy) - rk)
        sel = d <= band
        if sel.sum() < 5 or (prev is not None and np.array_equal(sel, prev)):
            break  # too few, or the same points as the last refit: it has converged
        prev = sel
        fit = fit_circle(points[sel], init=(cx, cy, rk), inlier_px=band)
        if not fit:
            break
        (cx, cy), rk = fit.center_px, fit.radius_px
    return cx, cy, rk, int(support[k])


def fit_circle_algebraic(points: np.ndarray):
    """Kasa algebraic circle fit: minimises sum (x^2 + y^2 + A x + B y + C)^2.

    Parameters
    ----------
    points : ndarray (N, 2), N >= 3, (x, y)

    Returns
    -------
    (cx, cy, r), or None for degenerate input.
    """
    if len(points) < 3:
        return None
    mean = points.mean(axis=0)
    p = points - mean
    A = np.column_stack([p, np.ones(len(p))])
    rhs = -(p ** 2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    cx, cy = -sol[0] / 2, -sol[1] / 2
    r2 = cx * cx + cy * cy - sol[2]
    if not np.isfinite(r2) or r2 <= 0:
        return None
    return cx + mean[0], cy + mean[1], float(np.sqrt(r2))


def _solve3(M, b):
    """x with (M + 1e-9 I) x = b for a symmetric 3x3 M, by Cramer's rule in Python floats
    (np.linalg.solve costs more in call overhead than the 3x3 arithmetic); None if singular."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = M.tolist()
    a00, a11, a22 = a00 + 1e-9, a11 + 1e-9, a22 + 1e-9
    b0, b1, b2 = b.tolist()
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    det = a00 * c00 + a01 * c01 + a02 * c02
    if not np.isfinite(det) or abs(det) <= 1e-300:
        return None
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    return ((c00 * b0 + c01 * b1 + c02 * b2) / det, (c01 * b0 + c11 * b1 + c12 * b2) / det,
            (c02 * b0 + c12 * b1 + c22 * b2) / det)


def fit_circle(points: np.ndarray, *, init=None, n_iter=8, inlier_px=1.0) -> CircleFit:
    """Robust geometric circle fit (Gauss-Newton on ||p - c|| - r with Huber weights).

    Parameters
    ----------
    points : ndarray (N, 2), (x, y) edge points in pixels, N >= 5.
    init : (cx, cy, r), optional
        Starting circle; the algebraic fit when omitted.
    inlier_px : float
        Smallest inlier band; the band widens to 3 robust sigmas of the residuals.

    Returns
    -------
    CircleFit; falsy with a reason when the points do not determine a circle.
    """
    points = np.asarray(points, dtype=np.float64)
    if len(points) < 5:
        return CircleFit(reason=f"too few rim edge points ({len(points)})", n_points=len(points))
    c = init if init is not None else fit_circle_algebraic(points)
    if c is None:
        return CircleFit(reason="rim edge points are degenerate", n_points=len(points))
    cx, cy, r = map(float, c)
    px, py = points[:, 0].copy(), points[:, 1].copy()
    for _ in range(n_iter):
        dx, dy = px - cx, py - cy
        d = np.maximum(np.sqrt(dx * dx + dy * dy), 1e-9)
        res = d - r
        ares = np.abs(res)
        sigma = max(1.4826 * median(ares), 0.05)
        k = 1.5 * sigma
        w = np.where(ares <= k, 1.0, k / np.maximum(ares, 1e-12))  # Huber IRLS weights
        w[ares > max(6 * sigma, 3 * inlier_px)] = 0.0
        J = np.empty((3, len(d)))  # rows: d res / d (cx, cy, r)
        np.divide(dx, d, out=J[0])
        np.divide(dy, d, out=J[1])
        J[:2] *= -1.0
        J[2] = -1.0
        JW = J * w
        step = _solve3(JW @ J.T, -(JW @ res))
        if step is None:
            return CircleFit(reason="circle fit is singular", n_points=len(points))
        cx, cy, r = cx + step[0], cy + step[1], r + step[2]
        if max(abs(step[0]), abs(step[1]), abs(step[2])) < 1e-3:
            break
    res = np.hypot(points[:, 0] - cx, points[:, 1] - cy) - r
    sigma = max(1.4826 * median(np.abs(res)), 0.05)
    inl = np.abs(res) <= max(inlier_px, 3 * sigma)
    if not np.isfinite(r) or r <= 0 or inl.sum() < 5:
        return CircleFit(reason="circle fit did not converge", n_points=len(points))
    if r > 50 * np.ptp(points, axis=0).max():
        return CircleFit(reason="rim edge points are nearly collinear", n_points=len(points))
    return CircleFit(center_px=(float(cx), float(cy)), radius_px=float(r),
                     inlier_fraction=float(inl.mean()),
                     residual_px=float(np.sqrt(np.mean(res[inl] ** 2))),
                     n_points=len(points), points_px=points[inl])


#: Shortest and longest motion blur :func:`motion_blur_px` reports, px (below, the lens blur and
#: the anti-aliasing of a sharp frame own the second derivative's first lags: sharp generated
#: frames read 2.5-3.4 px along and across alike)
MIN_MOTION_BLUR_PX = 3.0
MAX_MOTION_BLUR_PX = 40.0
#: Depth of the autocorrelation's negative peak, relative to lag 0, that counts as a motion blur
#: (an ideal box blur of an isolated edge reads -0.5; across a wheel with grousers, rings and
#: texture a 15-18 px blur read -0.2, since edges closer than L to each other cancel)
MOTION_BLUR_DEPTH = 0.12


def motion_blur_px(lines: np.ndarray, step_px: float = 1.0) -> float:
    """Length of a uniform motion blur along ``lines``, px; 0 when none is seen.

    A box blur of length L along x turns the image S into I with d2I/dx2 = (dS/dx(x + L/2) -
    dS/dx(x - L/2)) / L: every edge leaves two second-derivative spikes of opposite sign L apart,
    so the autocorrelation of d2I/dx2 along the motion has a negative peak at lag L (about half
    its lag-0 value) wherever the scene has edges (Yitzhaky and Kopeika 1997, "Identification of
    blur parameters from motion blurred images", Graphical Models and Image Processing 59(5),
    the autocorrelation of the derivative image along the motion). Sensor noise and a sharp
    frame's own edge width only reach the first two or three lags.

    Parameters
    ----------
    lines : ndarray (n_lines, n_samples)
        Grey levels sampled along the motion direction every ``step_px``; NaN where not sampled
        (a line's NaN samples and their neighbours are left out).
    step_px : float
        Sample spacing, px.

    Returns
    -------
    float, the blur length (sub-sample, parabolic), px; 0.0 without a peak deeper than
    :data:`MOTION_BLUR_DEPTH` between :data:`MIN_MOTION_BLUR_PX` and :data:`MAX_MOTION_BLUR_PX`.
    """
    x = np.asarray(lines, dtype=np.float64)
    d2 = x[:, 2:] - 2.0 * x[:, 1:-1] + x[:, :-2]
    ok = np.isfinite(d2)
    d2 = np.where(ok, d2, 0.0)
    d2 -= (d2.sum(axis=1, keepdims=True) / np.maximum(ok.sum(axis=1, keepdims=True), 1)) * ok
    lo = max(int(math.floor(MIN_MOTION_BLUR_PX / step_px)), 1)
    hi = min(int(math.ceil(MAX_MOTION_BLUR_PX / step_px)) + 1, d2.shape[1] // 2)
    if hi - lo < 3:
        return 0.0
    # the autocorrelation summed over lines, by the Wiener-Khinchin theorem on zero-padded rows
    n_fft = 1 << int(math.ceil(math.log2(2 * d2.shape[1])))
    spec = np.fft.rfft(d2, n_fft, axis=1)
    full = np.fft.irfft((spec.real ** 2 + spec.imag ** 2).sum(axis=0), n_fft)
    r0 = float(full[0])
    if r0 <= 0:
        return 0.0
    lags = np.arange(lo - 1, hi + 1)
    acf = full[lags] / r0
    i = int(np.argmin(acf[1:-1])) + 1
    if acf[i] > -MOTION_BLUR_DEPTH:
        return 0.0
    denom = acf[i - 1] - 2 * acf[i] + acf[i + 1]
    delta = 0.5 * (acf[i - 1] - acf[i + 1]) / denom if denom > 1e-12 else 0.0
    return float((lags[i] + np.clip(delta, -0.5, 0.5)) * step_px)
