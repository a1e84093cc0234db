"""The WTB-WCP detector: camera frame in, sinkage and contact angles out.

Pipeline per frame (seed paper section 2.3, Figure 4), done in two parallel stages:

cold search (first frame, or when tracking fails its check)
    grey (eq. 11) -> wheel-plane view -> Hough circle at reduced scale (eqs. 12-15)
    stage 1, in parallel:  WCP: rim edges on rays over the whole radius window
                           WTB: coarse column scan inside the Hough circle -> coarse line
    stage 2, in parallel:  WCP: narrow rim rays on the visible arc -> sub-pixel circle
                           WTB: fine column scan around the coarse line -> boundary line
    plausibility: the region below the line must not look like the wheel face (else the
                  frame is ``implausible``: a face ring or outline taken for the soil)
    mono frames:  boundary points on a concentric edge of the face (its radii read on the
                  upper face) are left out of the fine line fit, and a frame with most of
                  them there and too few others is ``implausible``
tracking (the camera is fixed to the limb, so the circle barely moves)
    stage 2 only, seeded by the previous frame's circle and line; the circle must stay put
    and pass the rim checks (support, residual, in view) and the boundary must stay in its
    band, else the frame is measured again by the cold search. (The soil-arc cross-check of
    the cold search costs a ring of rays and is not repeated per tracked frame.)

Motion blur along the travel (the view's x): the cold search reads its length from the frame
(:meth:`Detector._motion_blur`, the second derivative's autocorrelation along and across it) and,
when there is one, smooths each rim ray to the blur's component along it, widens the per-ray
tolerances by a quarter of it and takes the centre's x from the rim's two sides
(:meth:`Detector._centre_x_across_blur`); tracked frames keep the blur of their cold search.

Only the pixels each step needs are mapped from the camera frame (through the homography and
the lens model), so tracking mode never warps the whole frame.
"""
from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import NamedTuple

import cv2
import numpy as np

from . import geometry
from ._stats import median
from .calibration import ViewMapping
from .config import Config
from .distortion import radial_distortion_fit
from .mono import BoundaryCue  # boundary cue hook: colour or mono (intensity and texture)
from .types import CircleFit, FrameQuality, LineFit, Measurement
from .uncertainty import chord_raster_extent, measurement_std, thin_strip_bias_m, thin_strip_px, view_px_per_camera_px
from .wcp import (
    edge_peaks,
    fit_circle,
    hough_candidates,
    motion_blur_px,
    outermost_coherent_edge,
    radial_gradient,
    ransac_circle,
    ray_directions,
    to_gray,
)
from .wtb import ColourModel, _soil_gaussian, column_boundaries, fit_boundary_line

__all__ = ["Detector", "check_frame", "MAX_CLIPPED_SHARE", "MIN_BOUNDARY_CONTRAST", "MIN_BOUNDARY_CNR",
           "MAX_JUMP_FRAC", "REACQUIRE_FRAMES", "MOTION_BLUR_ENGAGE_PX", "FULL_QUALITY_EVERY",
           "BAND_QUALITY_EVERY"]

#: Plausibility limits (:meth:`Detector._refusal`), set on the degraded set of seed 1
#: (``synth.make_degraded_dataset(8, 1)``) and checked on seeds 2 and 3. Largest share of
#: clipped / crushed samples in both the face and the soil band at the boundary (or in the rim
#: band): glare that clips the face but not the soil leaves the edge where it is (0.77-0.83 of
#: the face clipped, every frame within 0.12 mm), both sides clipped moved it by 5-37 mm.
MAX_CLIPPED_SHARE = 0.6
#: Least colour step across the boundary, grey levels (``wtb.column_boundaries``' own floor),
#: and least step over the soil side's noise: a grey frame of a soil as bright as the face read
#: 3.5 grey levels and 0.9 x its noise, and came out 36 mm deep; frames measured to 0.1 mm read
#: 5.6 x and more under heavy noise.
MIN_BOUNDARY_CONTRAST = 12.0
MIN_BOUNDARY_CNR = 3.0
#: Least motion blur along the travel (camera px, :meth:`Detector._motion_blur`) for which the rays
#: are smoothed to it: a sharp frame reads 2.5-4.5 px (a camera pixel or two and the lens blur,
#: times the view px per camera px where the camera is coarse), and a 4 px ramp moves a peak by
#: less than the 1 px smoothing does not
MOTION_BLUR_ENGAGE_PX = 4.0
#: ... and the least ratio of the blur read along the travel to the one read across it, both in
#: camera px (a disc defocus of radius 5 px reads 8-11 px both ways; a 5 px motion 4.4-5.8
#: along, 2.5-4.5 across)
MOTION_BLUR_ANISOTROPY = 1.3
#: The weakest edge a ray keeps, grey levels per px, on a sharp frame (``wcp.edge_peaks``' default)
EDGE_MIN_GRADIENT = 4.0
#: A cold search's circle may move this fraction of the radius (centre, or radius change) from
#: the last measured frame's before it is refused; REACQUIRE_FRAMES such frames in a row and it
#: is taken as the new position (the camera was moved).
MAX_JUMP_FRAC = 0.03
REACQUIRE_FRAMES = 3
#: A tracked frame takes the full quality figures (edge widths, the rim band) every this many
#: frames and carries them over in between (tracking's budget is 2 ms a frame)
FULL_QUALITY_EVERY = 8
#: ... and the boundary band's figures (clipping, contrast, noise) every this many: about 1 ms
#: a frame on the benchmark machine, which every tracked frame taking them put at 2.9 ms
#: against 1.9 ms; a change of exposure on a limb camera is then refused within this many
#: frames (0.4 s at 10 Hz), and the bow, which the frame's sigma reads, is each frame's own
BAND_QUALITY_EVERY = 4

#: A mono frame's boundary point within this distance (view px) of the radius of a concentric
#: intensity step of the upper face (:meth:`Detector._face_edge_radii`) is not taken as the soil
#: line (:meth:`Detector._fine_boundary`): the column scan cannot tell the two apart there. The
#: sub-pixel boundary and the face's radial profile place one edge within a few tenths of a px.
FACE_EDGE_TOL_PX = 1.0
#: Reason prefix (status ``implausible``) of a cold mono frame most of whose boundary points lie
#: on the face's edges and the rest are too few for a line
_ON_FACE_EDGES = "boundary points on the face's concentric edges"

#: Half-height of a tracked frame's boundary band around the last line (and around the line moved
#: by its last shift, :meth:`Detector._measure_tracking`), view px.
TRACK_HALF_BAND_PX = 8
#: A boundary moving at least this much a frame (view px) is searched in both bands.
TRACK_FAST_SHIFT_PX = 3.0


def check_frame(frame) -> str:
    """Why a frame cannot be measured ('' if it can): type, shape, dtype, blank or saturated."""
    if not isinstance(frame, np.ndarray):
        return f"frame is not an image array (got {type(frame).__name__})"
    if frame.dtype != np.uint8:
        return f"frame dtype is {frame.dtype}, expected uint8"
    if frame.ndim != 3 or frame.shape[2] != 3:
        return f"frame shape is {frame.shape}, expected (H, W, 3) BGR or (H, W) grey"
    if frame.shape[0] < 16 or frame.shape[1] < 16:
        return f"frame is too small ({frame.shape[1]}x{frame.shape[0]})"
    small = cv2.resize(frame, (64, 48), interpolation=cv2.INTER_NEAREST)  # a sparse look, in C
    if small.max() < 12:
        return "frame is all black"
    if small.min() > 243:
        return "frame is saturated"
    if float(small.std()) < 2.0:
        return "frame has no contrast"
    return ""


class _Gray(NamedTuple):
    image: np.ndarray
    mapping: ViewMapping


@dataclass
class _Track:
    circle: CircleFit
    line: LineFit
    colours: ColourModel
    quality: FrameQuality  #: the last full quality figures (:meth:`Detector._quality`)
    light_frames: int = 0  #: tracked frames since they were taken
    blur_px: float = 0.0  #: the motion blur along the travel, view px (:meth:`Detector._motion_blur`)
    #: the boundary's shift from the tracked frame before, at the wheel centre's x, view px per frame
    line_shift_px: float = 0.0


class Detector:
    """Measures wheel sinkage and contact angles in camera frames (WTB-WCP method).

    One detector per stream (it keeps the tracking state) and per thread; call ``close()``
    (or use it as a context manager) to stop its worker thread.

    Parameters
    ----------
    config : Config
        From :func:`wheelsink.load_config`.
    camera_on_limb : bool, optional
        The frames are a stream from a camera fixed to the limb, so the wheel stays put in the
        view: a cold search whose circle jumped from the last measured frame's is refused
        (``implausible``). Default: ``config.detection.camera_on_limb`` when the config has it,
        else False (a folder of unrelated frames).

    Examples
    --------
    >>> det = Detector(load_config("configs/default.yaml"))     # doctest: +SKIP
    >>> m = det.measure(frame_bgr)                                # doctest: +SKIP
    >>> m.status, m.sinkage_m, m.entry_angle_rad                  # doctest: +SKIP
    """

    method = "wtb-wcp"

    def __init__(self, config: Config, *, camera_on_limb: bool | None = None):
        self.config = config
        self.camera_on_limb = bool(getattr(config.detection, "camera_on_limb", False)
                                   if camera_on_limb is None else camera_on_limb)
        self.mapping = ViewMapping.from_config(config)
        d = config.detection
        self.n_rays = d.n_rays
        self.directions = ray_directions(d.n_rays)
        self.ray_angles = 2 * np.pi * np.arange(d.n_rays) / d.n_rays  # from downward vertical
        self.ray_off_down = np.minimum(self.ray_angles, 2 * np.pi - self.ray_angles)  # either side
        self._track: _Track | None = None
        self._last_circle: CircleFit | None = None  # the last measured frame's circle
        self._jumps = 0  # cold frames in a row whose circle jumped from it
        self._frames_seen = 0  # frames given to measure()
        self._ok_line = None  # (frame number, boundary line) of the last frame measured ok
        self._frame_size = None
        self._frame_problem = ""
        self._gray_mapping = None  # ((x0, y0), the mapping of the grey crop at that offset)
        ang = np.linspace(np.deg2rad(110), np.deg2rad(250), 32)
        self._wheel_sample_dirs = np.stack([np.sin(ang), np.cos(ang)], axis=1)
        self._wheel_sample_radii = np.concatenate([np.linspace(0.2, 0.93, 10), np.linspace(0.95, 0.985, 3)])
        self._pool = ThreadPoolExecutor(max_workers=1) if d.parallel else None
        self._cue = BoundaryCue(d.boundary_cue)  # boundary cue hook: WTB samples and models
        self._blur_px = 0.0  # this frame's motion blur along the travel, view px
        self._ray_smooth = None  # per-ray smoothing sigma, px, matched to it (None: 1 px on every ray)
        self._ray_min_gradient = None  # ... and the weakest edge kept on each ray, grey levels per px

    def reset(self):
        """Forget the tracking state and the last circle: the next frame gets a cold search
        and no comparison with the frames before."""
        self._track = None
        self._last_circle, self._jumps = None, 0
        self._ok_line = None

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- stages ------------------------------------------------------------------------------
    def _run_pair(self, wtb_fn, wcp_fn):
        """WTB and WCP of one stage, concurrently when configured (OpenCV drops the GIL)."""
        if self._pool is None:
            return wtb_fn(), wcp_fn()
        fut = self._pool.submit(wtb_fn)
        wcp = wcp_fn()
        return fut.result(), wcp

    def _gray_samples(self, frame, gray, x, y):
        if gray is not None:
            return gray.mapping.sample(gray.image, x, y)
        return to_gray(self.mapping.sample(frame, x, y))

    def _ray_edges(self, frame, gray, center, r_lo, r_hi, step, rays=None, noise_factor=5.0, per_ray=None):
        """Edge peaks on radial rays from ``center`` between radii r_lo and r_hi.

        A narrow band across an edge cannot measure the noise (the edge fills it): pass
        noise_factor=0 there. ``per_ray`` keeps only the strongest peaks of each ray.

        Returns (ray index (M,), radius (M,), points (M, 2), strength (M,)).
        """
        idx = np.arange(self.n_rays) if rays is None else np.nonzero(rays)[0]
        rs = np.arange(r_lo, r_hi + 1e-9, step)
        if idx.size == 0:
            return idx, np.empty(0), np.empty((0, 2)), np.empty(0)
        D = self.directions[idx]
        x = center[0] + D[:, :1] * rs
        y = center[1] + D[:, 1:] * rs
        blur = {} if self._ray_smooth is None else dict(smooth_px=self._ray_smooth[idx],
                                                        min_gradient=self._ray_min_gradient[idx])
        ri, pos, strength = edge_peaks(self._gray_samples(frame, gray, x, y), step, noise_factor=noise_factor,
                                       **blur)
        if per_ray is not None and ri.size:
            # by ray, strongest first: one stable sort on a combined key (exact in float64,
            # strengths are below ``span``) costs a third of np.lexsort on the two keys
            span = float(strength.max()) + 1.0
            order = np.argsort(ri * span - strength.astype(np.float64), kind="stable")
            ri, pos, strength = ri[order], pos[order], strength[order]
            start = np.searchsorted(ri, ri, side="left")
            keep = (np.arange(ri.size) - start) < per_ray
            ri, pos, strength = ri[keep], pos[keep], strength[keep]
        rad = rs[0] + pos * step
        pts = np.asarray(center) + D[ri] * rad[:, None]
        return idx[ri], rad, pts, strength

    def _blur_reach_px(self) -> float:
        """How far a peak of a ray smoothed to the motion blur (:meth:`_set_blur`) may lie from
        the edge: a quarter of the blur's length (0 without one)."""
        return 0.25 * self._blur_px

    def _ray_tol(self, tol_px: float, ray):
        """``tol_px`` on sharp rays, widened in quadrature by a quarter of the motion blur's
        component along each ray in ``ray`` (a peak within a ramp that long is found at its
        centre only to the noise's share of it)."""
        if self._blur_px <= 0:
            return tol_px
        return np.hypot(tol_px, 0.25 * self._blur_px * np.abs(self.directions[ray, 0]))

    def _nearest_per_ray(self, ray, pts, center, r_target, tol, *extra):
        """Per ray, the edge point nearest the circle (center, r_target) within ``tol`` (px,
        scalar or one per point); arrays in ``extra`` are selected alongside."""
        dist = np.abs(np.hypot(pts[:, 0] - center[0], pts[:, 1] - center[1]) - r_target)
        sel = np.nonzero(dist <= tol)[0]
        order = sel[np.lexsort((dist[sel], ray[sel]))]
        first = order[np.unique(ray[order], return_index=True)[1]]
        return (ray[first], pts[first]) + tuple(e[first] for e in extra)

    def _coarse_circle(self, frame, gray, c0) -> CircleFit:
        """Stage 1 WCP: the rim from rays over the whole radius window.

        A RANSAC circle over the strong edge peaks gives an accurate centre (every concentric
        ring shares it, whichever ring it is); rays from that centre then show the rim as the
        outermost edge in their averaged gradient profile, and the per-ray edges nearest it
        are fitted.
        """
        lo, hi = self.config.detection.radius_px
        # any concentric ring fixes the centre: search radii well inside the window too
        ray, _, pts, _ = self._ray_edges(frame, gray, c0, 0.6 * lo, hi + 12.0, 1.0, per_ray=6)
        best = ransac_circle(pts, ray, self.n_rays, (0.6 * lo, hi), center_hint=c0)
        if best is None:
            return CircleFit(reason="no circle of the radius window is supported by enough rays")
        c1, fit, r_prev = best[:2], None, None
        if self._blur_px > 0:
            c1 = (self._centre_x_across_blur(frame, gray, c1), c1[1])
        # twice: the rim's coherent peak is sharpest from an exact centre, and the first
        # centre (from whichever ring RANSAC found) can be a pixel or two off
        for _ in range(2):
            rs = np.arange(lo - 6.0, hi + 14.0, 0.5)
            x = c1[0] + self.directions[:, :1] * rs
            y = c1[1] + self.directions[:, 1:] * rs
            g, valid = radial_gradient(self._gray_samples(frame, gray, x, y), 0.5,
                                       smooth_px=1.0 if self._ray_smooth is None else self._ray_smooth)
            r_rim = outermost_coherent_edge(g, valid, rs)
            if not np.isfinite(r_rim):
                return fit or CircleFit(reason="no rim edge in the averaged radial profile")
            if r_prev is not None and abs(r_rim - r_prev) < 3.0:
                break
            w = self._blur_reach_px()
            ray, _, pts, st = self._ray_edges(frame, gray, c1, r_rim - 4.0 - w, r_rim + 4.0 + w, 0.5,
                                              noise_factor=0.0)
            ray, pts, st = self._nearest_per_ray(ray, pts, c1, r_rim, self._ray_tol(2.0, ray), st)
            fit = fit_circle(pts, init=(c1[0], c1[1], r_rim))
            if not fit:
                return fit
            fit = replace(fit, edge_strength=median(st))
            if math.hypot(fit.center_px[0] - c1[0], fit.center_px[1] - c1[1]) < 0.5:
                break  # the profile was taken from the right centre already
            c1, r_prev = fit.center_px, fit.radius_px
        return fit

    def _centre_x_across_blur(self, frame, gray, c, n_rows=16, search_px=30.0) -> float:
        """The wheel centre's x from the left and right edges on rows of the view, under a motion
        blur along x (``self._blur_px``).

        A horizontal box blur smears each concentric ring (a thin line) into a band L |sin phi|
        wide, and a RANSAC circle through the band's inner edge on one side and its outer edge on
        the other is off by half the band in x (5-10 px at 10-15 px of blur). On rows from 0.85
        of the largest radius above ``c`` to 0.2 below (above the soil at the sinkages searched),
        smoothed to the blur's box, every strong edge left of ``c`` is paired with every one
        right of it: the pairs of one concentric structure (the rim's step, a ring's inner and
        outer edges) have their midpoint at the centre's x on every row, mixed pairs of a band
        only half as often and at +-half its width, unrelated pairs anywhere. The centre's x is
        the mode of the midpoints within ``search_px`` of ``c`` (1 px bins, then the mean within
        1.5 px of it); the RANSAC x when no mode is seen.
        """
        hi = self.config.detection.radius_px[1]
        cx, cy = c
        xs = cx + np.arange(-(hi + 20.0), hi + 20.0 + 1e-9, 1.0)
        ys = cy + np.linspace(-0.85, 0.2, n_rows) * hi
        prof = self._gray_samples(frame, gray, np.broadcast_to(xs, (n_rows, xs.size)),
                                  np.broadcast_to(ys[:, None], (n_rows, xs.size)))
        g, valid = radial_gradient(prof, 1.0, smooth_px=math.hypot(1.0, self._blur_px / math.sqrt(12.0)))
        thr = 4.0 * 1.4826 * float(np.median(g[valid])) if valid.any() else 0.0
        peak = (g[:, 1:-1] >= g[:, :-2]) & (g[:, 1:-1] > g[:, 2:]) & (g[:, 1:-1] > max(thr, 2.0))
        mids = []
        half = xs.size // 2
        for k in range(n_rows):
            j = np.nonzero(peak[k])[0] + 1
            left, right = xs[j[j < half]], xs[j[j > half]]
            if left.size and right.size:
                mids.append((0.5 * (left[:, None] + right[None, :])).ravel())
        if not mids:
            return float(cx)
        m = np.concatenate(mids)
        m = m[np.abs(m - cx) <= search_px]
        if m.size < n_rows:
            return float(cx)
        hist = np.bincount(np.rint(m - cx + search_px).astype(int), minlength=int(2 * search_px) + 1)
        hist = np.convolve(hist, np.ones(3), mode="same")
        mode = cx - search_px + float(np.argmax(hist))
        near = m[np.abs(m - mode) <= 1.5]
        return float(near.mean()) if near.size else mode

    def _face_edge_radii(self, frame, gray, circle, half_angle_deg=60.0) -> np.ndarray:
        """Radii (view px, from the circle's centre) of the wheel face's concentric intensity
        steps: the rim band's inner edge, the sticker outline's edges, the face rings.

        Read where the soil never is, on the rays within ``half_angle_deg`` of straight up,
        between the deepest boundary searched and the rim: the median over the rays of the grey
        level at each radius (every 0.5 px; spokes, bolts and the logo cover few of the rays),
        its step over 3 px (the column scan's own base, :meth:`wheelsink.mono.MonoModel.edge_positions`),
        and the local maxima of its size of at least :data:`MIN_BOUNDARY_CONTRAST` grey levels,
        refined by a parabola. Radii with fewer than a third of the rays in view are skipped.
        """
        up = np.abs(self.ray_angles - np.pi) <= np.deg2rad(half_angle_deg) + 1e-9
        (cx, cy), r = circle.center_px, circle.radius_px
        step = 0.5
        rs = np.arange((1.0 - self.config.detection.max_sinkage_frac) * r, r - 1.0, step)
        D = self.directions[up]
        prof = self._gray_samples(frame, gray, cx + D[:, :1] * rs, cy + D[:, 1:] * rs)
        med = _nanmedian0(prof)
        med[np.isfinite(prof).sum(axis=0) < up.sum() / 3] = np.nan
        k = int(round(3.0 / step))
        a = np.abs(med[k:] - med[:-k])  # a[j]: the step centred on rs[j] + 1.5 px
        a = np.where(np.isfinite(a), a, 0.0)
        j = np.nonzero((a[1:-1] >= a[:-2]) & (a[1:-1] > a[2:]) & (a[1:-1] >= MIN_BOUNDARY_CONTRAST))[0] + 1
        den = a[j - 1] - 2 * a[j] + a[j + 1]
        off = np.clip(np.where(den < 0, 0.5 * (a[j - 1] - a[j + 1]) / np.where(den < 0, den, -1.0), 0.0), -0.5, 0.5)
        return rs[j] + 0.5 * k * step + off * step

    def _visible_rays(self, circle_c, r, line, margin_px=3.0):
        """Rays whose rim segment lies above the boundary line (not covered by soil)."""
        if line is None:
            return np.ones(self.n_rays, dtype=bool)
        a, b = line
        ok = np.ones(self.n_rays, dtype=bool)
        for rr in (r - 6.0, r + 6.0):
            px = circle_c[0] + self.directions[:, 0] * rr
            py = circle_c[1] + self.directions[:, 1] * rr
            ok &= py < a * px + b - margin_px
        return ok

    def _soil_samples(self, frame, circle_c, r, line=None, covered_rays=None, fallback=True):
        """Soil colour samples (N, 3) for the colour model: below the boundary inside the wheel
        when a line is known; else just inside the rim on the bottom rays whose rim edge is
        covered; the strip below the wheel when those are too few and ``fallback``."""
        cx, cy = circle_c
        vh = self.mapping.view_size_px[1]
        parts = []
        if line is not None:
            a, b = line
            xs = cx + np.linspace(-0.6, 0.6, 40) * r
            yl = a * xs + b
            ybot = cy + np.sqrt(np.maximum(r * r - (xs - cx) ** 2, 0))
            t = np.linspace(0, 1, 8)[:, None]
            ys = (yl + 5) + t * (ybot - 6 - (yl + 5))
            ok = (ybot - 6) > (yl + 5)
            if ok.sum() >= 4:
                X = np.broadcast_to(xs, ys.shape)[:, ok]
                parts.append(self._cue.sample(self.mapping, frame, X, ys[:, ok]).reshape(-1, 3))
        if covered_rays is not None and covered_rays.any():
            D = self.directions[covered_rays]
            rr = r - np.arange(3.0, 9.0)
            parts.append(self._cue.sample(self.mapping, frame, cx + D[:, :1] * rr, cy + D[:, 1:] * rr).reshape(-1, 3))
        if fallback and sum(len(p) for p in parts) < 40:
            xs = cx + np.linspace(-0.4, 0.4, 60) * r
            ys = cy + r + np.linspace(5, 5 + 0.08 * r, 10)
            X, Y = np.meshgrid(xs, ys)
            keep = Y < vh - 1
            if keep.any():
                parts.append(self._cue.sample(self.mapping, frame, X[keep][None], Y[keep][None]).reshape(-1, 3))
        return np.concatenate(parts) if parts else np.empty((0, 3))

    def _wheel_samples(self, frame, circle_c, r):
        """Wheel colour samples (N, 3): the upper face, which the soil never reaches at these
        sinkages, and the rim band densely enough to get a colour mode of its own."""
        rad = self._wheel_sample_radii[:, None] * r
        x = circle_c[0] + rad * self._wheel_sample_dirs[:, 0]
        y = circle_c[1] + rad * self._wheel_sample_dirs[:, 1]
        return self._cue.sample(self.mapping, frame, x, y).reshape(-1, 3)

    def _columns(self, frame, xs, ys, circle_c, r):
        """BGR samples (n_rows, n_cols, 3) of columns xs at rows ys, NaN past the rim (3 px
        inside it) and outside the configured ROI."""
        X = np.broadcast_to(xs, ys.shape)
        ybot = circle_c[1] + np.sqrt(np.maximum(r * r - (xs - circle_c[0]) ** 2, 0.0)) - 3.0
        cols = self._cue.sample(self.mapping, frame, X, ys)
        invalid = ys > ybot
        roi = self.config.detection.boundary_roi_px
        if roi is not None:
            invalid |= (X < roi[0]) | (X > roi[2]) | (ys < roi[1]) | (ys > roi[3])
        cols[invalid] = np.nan
        return cols

    def _scan(self, frame, model, xs, ys, circle_c, r):
        """Boundary points (M, 2) from columns xs (n_cols,) sampled at rows ys (n_rows, n_cols)."""
        yb, _ = column_boundaries(self._columns(frame, xs, ys, circle_c, r), ys, model)
        ok = np.isfinite(yb)
        return np.column_stack([xs[ok], yb[ok]])

    def _coarse_boundary(self, frame, model, circle_c, r) -> LineFit:
        """Stage 1 WTB: sparse columns over the wheel's lower part, down to max_sinkage."""
        cx, cy = circle_c
        xs = cx + np.arange(-0.98 * r, 0.98 * r, 16.0)
        # 6 rows above the deepest boundary searched hold the wheel-side colour window
        y0 = max(cy + (1.0 - self.config.detection.max_sinkage_frac) * r - 7.0, 0.0)
        ys = np.arange(y0, cy + r, 1.0)[:, None] + np.zeros_like(xs)
        pts = self._scan(frame, model, xs, ys, circle_c, r)
        return fit_boundary_line(pts, min_points=max(4, self.config.detection.min_boundary_points // 3))

    def _fine_boundary(self, frame, model, circle_c, r, line, half_band=8, refresh_soil=False, face_edges=None):
        """Boundary line from columns in a band of +-``half_band`` px around ``line``.

        With ``refresh_soil`` the soil colour is re-estimated from the band's own rows well
        below ``line`` (tracking: soil and illumination drift between frames) before the scan.
        ``face_edges`` (radii from ``circle_c``, view px; :meth:`_face_edge_radii`): boundary
        points within :data:`FACE_EDGE_TOL_PX` of one are left out of the fit, and when too
        few are left the reason starts with ``_ON_FACE_EDGES``.
        Returns (LineFit, the colour model used).
        """
        a, b = line
        inter = geometry.line_circle_intersections(circle_c, r, line)
        if inter is None:
            return LineFit(reason="boundary does not cut the wheel circle"), model
        step = self.config.detection.column_step_px
        xs = np.arange(math.ceil(inter[0, 0]) + 1, inter[1, 0] - 1, step, dtype=np.float64)
        if xs.size < 3:
            return LineFit(reason="contact chord too short to measure"), model
        # rows beyond +-half_band hold the colour windows on either side of the crossing
        offsets = np.arange(-half_band - 7, half_band + 5, 1.0)
        ys = (a * xs + b)[None, :] + offsets[:, None]
        cols = self._columns(frame, xs, ys, circle_c, r)
        if refresh_soil:
            below = cols[offsets >= half_band - 2].reshape(-1, 3)
            model = _refresh_soil(model, below[np.isfinite(below[:, 0])])
            if model is None:
                return LineFit(reason="too few soil samples below the boundary"), None
        yb, _ = column_boundaries(cols, ys, model)
        ok = np.isfinite(yb)
        pts = np.column_stack([xs[ok], yb[ok]])
        off = np.ones(len(pts), dtype=bool)
        if face_edges is not None and len(face_edges):
            off = _off_face_edges(pts, circle_c, face_edges)
        fit = fit_boundary_line(pts[off], min_points=self.config.detection.min_boundary_points, init=line,
                                local_tol_px=3.0)
        if not fit and not off.all():
            # most of the points on the face's edges: the line found is one of them
            prefix = (_ON_FACE_EDGES if np.mean(~off) > 0.5
                      else "too few boundary points off the face's concentric edges")
            rho = np.hypot(pts[~off, 0] - circle_c[0], pts[~off, 1] - circle_c[1])
            hit = [e for e in face_edges if np.any(np.abs(rho - e) <= FACE_EDGE_TOL_PX)]
            return replace(fit, reason=f"{prefix}: {int((~off).sum())} of {len(pts)} lie within "
                           f"{FACE_EDGE_TOL_PX:g} px of a radius where the upper face steps in intensity "
                           f"({', '.join(f'{e / r:.3f}' for e in hit)} R), the rest are too few "
                           "for a soil line"), model
        if fit:
            # the band must hold the boundary: points at its edge mean it moved out of it. All the
            # points found count (those on a face edge were found in the band too), unless the
            # band is centred on the line of the rest already: then the face edge lies at its edge
            res = pts[:, 1] - (a * pts[:, 0] + b)
            edge = np.abs(res) > half_band - 2
            left = np.mean(edge) > 0.3
            if left and not off.all():
                ends = geometry.line_circle_intersections(circle_c, r, (fit.a, fit.b))
                centred = ends is not None and np.abs((fit.a - a) * ends[:, 0] + (fit.b - b)).max() < 2.0
                left = not centred or np.mean(edge[off]) > 0.3
            if left:
                return replace(fit, reason="boundary left the search band"), model
        return fit, model

    def _refined_boundary(self, frame, model, circle_c, r, line0, max_passes=3, face_edges=None) -> LineFit:
        """Fine passes around the coarse line until the band is centred on the boundary (the
        coarse line may be off at one end of the chord, where the band then misses it);
        ``face_edges`` as in :meth:`_fine_boundary`."""
        line = line0
        for _ in range(max_passes):
            fit, _ = self._fine_boundary(frame, model, circle_c, r, (line.a, line.b), face_edges=face_edges)
            if not fit:
                return fit
            inter = geometry.line_circle_intersections(circle_c, r, (fit.a, fit.b))
            if inter is None:
                return fit
            shift = np.abs((fit.a - line.a) * inter[:, 0] + (fit.b - line.b)).max()
            line = fit
            if shift < 2.0:
                break
        return line

    def _fine_circle(self, frame, gray, circle_c, r, line, ray_stride=1):
        """Stage 2 WCP: narrow rays across the rim on the arc the soil does not cover (every
        ``ray_stride``-th ray: tracking refines a circle that is already close)."""
        vis = self._visible_rays(circle_c, r, line)
        if ray_stride > 1:
            vis &= np.arange(self.n_rays) % ray_stride == 0
        w = self._blur_reach_px()
        ray, _, pts, _ = self._ray_edges(frame, gray, circle_c, r - 4.0 - w, r + 4.0 + w, 0.5, rays=vis,
                                         noise_factor=0.0)
        ray, pts = self._nearest_per_ray(ray, pts, circle_c, r, self._ray_tol(2.5, ray))
        fit = fit_circle(pts, init=(circle_c[0], circle_c[1], r))
        if not fit:
            return fit, vis
        n_vis = max(int(vis.sum()), 1)
        return replace(fit, inlier_fraction=len(fit.points_px) / n_vis), vis

    def _circle_in_view(self, c: CircleFit) -> str:
        vw, vh = self.mapping.view_size_px
        (cx, cy), r = c.center_px, c.radius_px
        if cx - r < -2 or cy - r < -2 or cx + r > vw + 1 or cy + r > vh + 1:
            return "wheel circle extends outside the view"
        lo, hi = self.config.detection.radius_px
        if not (lo - 3 <= r <= hi + 3):
            return f"rim radius {r:.1f} px outside the window [{lo:g}, {hi:g}]"
        return ""

    # -- measurement -------------------------------------------------------------------------
    def measure(self, frame_bgr) -> Measurement:
        """Measure one camera frame.

        Parameters
        ----------
        frame_bgr : ndarray (H, W, 3), uint8, BGR
            A camera frame (before the homography).

        Returns
        -------
        Measurement with ``status`` one of ok, not_in_contact, no_wheel, no_boundary,
        implausible, bad_frame and a ``reason`` for every status but ok. Never raises on bad pixels.
        """
        t0 = time.perf_counter()
        self._frames_seen += 1
        frame_bgr = self._cue.begin(frame_bgr)  # boundary cue hook: 2-D frames as BGR, cue chosen
        reason = check_frame(frame_bgr)
        if not reason:
            size = (frame_bgr.shape[1], frame_bgr.shape[0])
            if size != self._frame_size:
                self._frame_size, self._frame_problem = size, self.mapping.frame_problem(size)
            reason = self._frame_problem
        if reason:
            self._track = None
            return Measurement(status="bad_frame", reason=reason, time_ms=_ms(t0))
        m = None
        if self._track is not None and self.config.detection.tracking:
            m = self._measure_tracking(frame_bgr)
        if m is None:
            m = self._measure_cold(frame_bgr)
        return replace(m, time_ms=_ms(t0))

    def _measure_tracking(self, frame):
        tr = self._track
        self._set_blur(tr.blur_px)
        c, r = tr.circle.center_px, tr.circle.radius_px
        prev = (tr.line.a, tr.line.b)
        (line, model), (circle, vis) = self._run_pair(
            lambda: self._fine_boundary(frame, tr.colours, c, r, prev, half_band=TRACK_HALF_BAND_PX,
                                        refresh_soil=True),
            lambda: self._fine_circle(frame, None, c, r, prev, ray_stride=2))
        # the boundary moving: under a load step the sinkage changes 1.2-3 mm a frame for half a
        # second (6-15 view px on the PyBullet loop's camera, where 6 frames in a row went to the
        # cold search, four times the cost). The band is also tried shifted by the line's last
        # move: as a fallback when the boundary left the band, and beside it while the line moves
        # fast, when the band around the last line can hold an edge of the face instead of the
        # line (1 mm at 4.5 sigma); the fit with more boundary points wins. Never alone: a band
        # that led the line on every frame biased the frames after a step (0.6 mm at 5 sigma)
        shift = min(max(tr.line_shift_px, -TRACK_HALF_BAND_PX + 2.0), TRACK_HALF_BAND_PX - 2.0)
        if circle and (abs(shift) >= TRACK_FAST_SHIFT_PX or (not line and abs(shift) >= 1.0)):
            moved_line, moved_model = self._fine_boundary(frame, tr.colours, c, r, (tr.line.a, tr.line.b + shift),
                                                          half_band=TRACK_HALF_BAND_PX, refresh_soil=True)
            if moved_line and (not line or moved_line.n_inliers > line.n_inliers):
                line, model = moved_line, moved_model
        if not line or not circle:
            return None
        moved = math.hypot(circle.center_px[0] - c[0], circle.center_px[1] - c[1])
        d = self.config.detection
        if (moved > 3.0 or abs(circle.radius_px - r) > 2.0 or circle.inlier_fraction < d.min_rim_support
                or circle.residual_px > d.max_rim_residual_px or self._circle_in_view(circle)):
            return None
        return self._finish(frame, circle, line, model, tracking=True)

    def _motion_blur(self, gray: _Gray, center) -> float:
        """The motion blur along the travel (the view's x) around a wheel centre, view px.

        :func:`wheelsink.wcp.motion_blur_px` on 8 lines along the travel across the wheel (1.1
        times the largest radius of the window either side, from 0.9 of it above the centre to
        0.3 below) and, when those show a blur, on 8 across it: a defocus (and a sharp frame's own
        edges, 2.5-4.5 px) reads alike on both, a motion along the travel on the first only. The
        length along (view px) when, in camera px (the view's length of a camera pixel along x
        and y here), it is at least :data:`MOTION_BLUR_ANISOTROPY` times the length across and
        :data:`MOTION_BLUR_ENGAGE_PX`, else 0 (a motion under a defocus as long is not told
        from it, and is left to the defocus's sigma).
        """
        hi = self.config.detection.radius_px[1]
        cx, cy = center
        t = np.arange(-1.1, 1.1, 1.0 / hi) * hi
        along_y = cy + np.linspace(-0.9, 0.3, 8)[:, None] * hi
        across_x = cx + np.linspace(-0.8, 0.8, 8)[:, None] * hi
        along = self._gray_samples(None, gray, cx + t[None, :] + 0 * along_y, along_y + 0 * t[None, :])
        # one camera pixel's length in the view along x and along y here: a sharp frame's own
        # edges read about a camera pixel or two, wider in the view where the camera is coarse
        u, v = self.mapping.view_to_camera(np.array([cx - 0.5, cx + 0.5, cx, cx]),
                                           np.array([cy, cy, cy - 0.5, cy + 0.5]))
        gx = 1.0 / max(math.hypot(u[1] - u[0], v[1] - v[0]), 1e-6)
        gy = 1.0 / max(math.hypot(u[3] - u[2], v[3] - v[2]), 1e-6)
        la = motion_blur_px(along)
        if la < MOTION_BLUR_ENGAGE_PX * max(gx, 1.0):
            return 0.0  # (most frames: the lines across are not needed)
        lc = motion_blur_px(self._gray_samples(None, gray, across_x + 0 * t[None, :],
                                               cy - 0.2 * hi + t[None, :] + 0 * across_x))
        return la if la / gx >= MOTION_BLUR_ANISOTROPY * lc / gy else 0.0

    def _set_blur(self, blur_px: float):
        """Per-ray smoothing for a motion blur of ``blur_px`` along the view's x: a ray at angle
        phi crosses the rim's edge smeared into a ramp L |sin phi| long (the blur's component
        along the ray), smoothed by a Gaussian of that box's standard deviation L |sin phi| /
        sqrt(12) (in quadrature with the 1 px every ray gets) so its gradient peaks at the
        ramp's centre, where the unblurred edge was."""
        self._blur_px = float(blur_px)
        if self._blur_px <= 0:
            self._ray_smooth = None
            return
        ramp = self._blur_px * np.abs(self.directions[:, 0])
        self._ray_smooth = np.hypot(1.0, ramp / math.sqrt(12.0))
        # a step's gradient spreads over the ramp: a sharp edge's 2 px become hypot(2, ramp)
        self._ray_min_gradient = EDGE_MIN_GRADIENT * 2.0 / np.hypot(2.0, ramp)

    def _gray_view(self, frame) -> _Gray:
        """Grey image (eq. 11) of the part of the frame that holds the view, and its mapping."""
        x0, y0, x1, y1 = self.mapping.camera_roi((frame.shape[1], frame.shape[0]))
        if self._gray_mapping is None or self._gray_mapping[0] != (x0, y0):
            self._gray_mapping = ((x0, y0), self.mapping.cropped(x0, y0))
        return _Gray(cv2.cvtColor(frame[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY), self._gray_mapping[1])

    def _measure_cold(self, frame):
        self._track = None
        gray = self._gray_view(frame)
        d = self.config.detection
        cands = hough_candidates(gray.mapping.warp_scaled(gray.image, d.hough_scale), d.radius_px,
                                 scale=d.hough_scale)
        if len(cands) == 0:
            return Measurement(status="no_wheel", reason="no circle in the radius window")
        self._set_blur(self._motion_blur(gray, (float(cands[0][0]), float(cands[0][1]))))
        last = None
        # the Hough radius may belong to an inner ring: stage 1 takes only the centre from it
        for cx, cy, _ in cands[:3]:
            circle0 = self._coarse_circle(frame, gray, (float(cx), float(cy)))
            if not circle0 or len(circle0.points_px) < 0.25 * self.n_rays:
                last = Measurement(status="no_wheel", reason="no rim edge supported by enough rays"
                                   + (f" ({circle0.reason})" if circle0.reason else ""))
                continue
            why = self._circle_in_view(circle0)
            if why:
                last = Measurement(status="no_wheel", reason=why)
                continue
            return self._cold_boundary(frame, gray, circle0)
        return last

    def _ring_outside(self, frame, gray, circle, rim_strength, half_angle_deg=45.0, min_share=0.4) -> str:
        """Why ``circle`` is an inner ring of the face rather than the rim ('' if it may be the rim).

        The rim is the wheel's outermost circular edge. On the rays within ``half_angle_deg`` of
        straight up (never covered by soil; a blur along the travel leaves edges there sharp,
        their tangent lying along it) a concentric edge 7 px to 12 % of r outside the fit, as
        strong as half the rim, 3x above the ray's noise and near one radius (MAD <= 3 % of r: a
        blur along the travel shifts it with the ray's angle) on at least ``min_share`` of
        the rays, means the fit took an inner ring (the rim band's inner edge, the sticker
        outline). Grouser tips outside the rim cover about a tenth of the rays, too few.
        """
        up = np.abs(self.ray_angles - np.pi) <= np.deg2rad(half_angle_deg) + 1e-9
        c, r = circle.center_px, circle.radius_px
        if not np.isfinite(rim_strength):
            return ""
        # from 7 px out: a defocused rim's own gradient reaches 5 px past its 0.5 level; peaks must
        # stand 3x out of each ray's noise (heavy sensor noise makes strong peaks anywhere)
        # under a motion blur the smoothed rays' gradients fill most of this window (the rim band's
        # ramps): their median is no noise level, and the smoothing has taken the noise out
        ray, rad, _, st = self._ray_edges(frame, gray, c, r + 7.0, r * 1.12, 0.5, rays=up,
                                          noise_factor=3.0 if self._blur_px <= 0 else 0.0, per_ray=1)
        strong = st >= 0.5 * rim_strength
        n_up = int(up.sum())
        if strong.sum() < min_share * n_up:
            return ""
        rr = rad[strong]
        med = float(np.median(rr))
        if float(np.median(np.abs(rr - med))) > 0.03 * r:
            return ""
        return (f"a circular edge {med - r:.1f} px outside the fitted rim on {strong.sum()}/{n_up} upper rays: "
                "the fit took an inner ring of the face for the rim")

    def _rim_seen(self, frame, gray, circle, half_angle_deg=100.0):
        """Rays within ``half_angle_deg`` of straight down, and which of them see the rim edge
        (an edge at the rim radius as strong as the rim elsewhere, not soil texture)."""
        lower = self.ray_off_down <= np.deg2rad(half_angle_deg) + 1e-9
        c, r = circle.center_px, circle.radius_px
        w = self._blur_reach_px()
        ray, _, pts, st = self._ray_edges(frame, gray, c, r - 5 - w, r + 5 + w, 0.5, rays=lower, noise_factor=0.0)
        ray, _, st = self._nearest_per_ray(ray, pts, c, r, self._ray_tol(2.0, ray), st)
        seen = np.zeros(self.n_rays, dtype=bool)
        seen[ray[st >= 0.3 * circle.edge_strength]] = True
        return lower, seen

    def _arc_consistent(self, circle, line, lower, seen) -> bool:
        """Does the soil arc that ``line`` implies agree with where the rim edge is hidden?

        A gross-error check: soil texture makes edges at the rim radius on many covered rays,
        so inside the implied arc (2 deg in from its ends) up to 70 % of the rays may "see" the
        rim; in the 12 deg beyond each end, where the rim is above the soil, at least 30 % must
        (grousers and rough soil hide some).
        """
        pts = geometry.line_circle_intersections(circle.center_px, circle.radius_px, (line.a, line.b))
        if pts is None:
            return True
        c = np.asarray(circle.center_px)
        phi = np.arctan2(pts[:, 0] - c[0], pts[:, 1] - c[1])  # ray angle: 0 down, + towards +x
        lo_, hi_ = np.sort(phi)
        a = np.arctan2(np.sin(self.ray_angles), np.cos(self.ray_angles))
        inside = lower & (a > lo_ + np.deg2rad(2)) & (a < hi_ - np.deg2rad(2))
        margin = np.deg2rad(12)
        beyond = lower & (((a >= hi_ + np.deg2rad(2)) & (a <= hi_ + margin))
                          | ((a <= lo_ - np.deg2rad(2)) & (a >= lo_ - margin)))
        if inside.sum() >= 3 and seen[inside].mean() > 0.7:
            return False
        return not (beyond.sum() >= 4 and seen[beyond].mean() < 0.3)

    def _cold_boundary(self, frame, gray, circle0):
        """Contact check, colour model, coarse boundary, then stage 2 (WTB || WCP)."""
        c, r = circle0.center_px, circle0.radius_px
        lower, seen = self._rim_seen(frame, gray, circle0)
        bottom = self.ray_off_down <= np.deg2rad(20) + 1e-9
        # soil 1 mm deep already hides the rim on >= 45 % of these rays; grousers hide ~10 %
        if seen[bottom].mean() >= 0.75:
            return self._not_in_contact(circle0, None, "rim visible at the bottom: no soil on the wheel")
        covered = bottom & ~seen
        model = self._cue.model(self._soil_samples(frame, c, r, covered_rays=covered), self._wheel_samples(frame, c, r))
        if model is None:
            return Measurement(status="no_boundary", reason="too few soil or wheel colour samples in view",
                               center_px=c, radius_px=r)
        # a mono frame's face band can lie within the soil's grey spread: the column scan then
        # runs on past the soil to the next step of the face, a concentric edge
        edges = self._face_edge_radii(frame, gray, circle0) if self._cue.mono else None
        line0 = self._coarse_boundary(frame, model, c, r)
        if not line0:
            return Measurement(status="no_boundary", reason=line0.reason, center_px=c, radius_px=r,
                               rim_inlier_fraction=circle0.inlier_fraction, rim_residual_px=circle0.residual_px)
        if geometry.signed_line_distance(c, (line0.a, line0.b)) >= r:
            return self._not_in_contact(circle0, line0, "boundary passes below the wheel")
        if not self._arc_consistent(circle0, line0, lower, seen):
            return Measurement(status="no_boundary", reason="boundary disagrees with where the soil hides the rim",
                               center_px=c, radius_px=r)
        # the soil right below the coarse boundary, nearer the edge than the rim samples
        soil = self._soil_samples(frame, c, r, (line0.a, line0.b), fallback=False)
        model = _refresh_soil(model, soil[np.isfinite(soil[:, 0])]) or model
        line, (circle, vis) = self._run_pair(
            lambda: self._refined_boundary(frame, model, c, r, line0, face_edges=edges),
            lambda: self._fine_circle(frame, gray, c, r, (line0.a, line0.b)))
        if not circle or circle.inlier_fraction < self.config.detection.min_rim_support:
            return Measurement(status="no_wheel", reason="rim fit not supported by the visible rays"
                               + (f" ({circle.reason})" if circle.reason else ""))
        if circle.residual_px > self.config.detection.max_rim_residual_px:
            return Measurement(status="no_wheel", reason=f"rim fit residual {circle.residual_px:.2f} px: "
                               "the edge found is not a circle")
        why = self._circle_in_view(circle) or self._ring_outside(frame, gray, circle, circle0.edge_strength)
        if why:
            return Measurement(status="no_wheel", reason=why)
        if line and not self._arc_consistent(circle, line, lower, seen):
            line = replace(line, reason="boundary disagrees with where the soil hides the rim")
        if not line:
            return Measurement(status="implausible" if line.reason.startswith(_ON_FACE_EDGES) else "no_boundary",
                               reason=line.reason, center_px=circle.center_px,
                               radius_px=circle.radius_px, rim_inlier_fraction=circle.inlier_fraction,
                               rim_residual_px=circle.residual_px)
        why = self._implausible_soil(frame, circle, line)
        if why:
            return Measurement(status="implausible", reason=why, center_px=circle.center_px,
                               radius_px=circle.radius_px, line=(line.a, line.b),
                               rim_inlier_fraction=circle.inlier_fraction, rim_residual_px=circle.residual_px,
                               line_residual_px=line.residual_px, boundary_points=line.n_inliers)
        return self._finish(frame, circle, line, model, tracking=False)

    def _implausible_soil(self, frame, circle, line, min_samples=40, max_wheel_share=0.5) -> str:
        """Why the region the boundary calls soil is not soil ('' when it may be).

        A gross-error check independent of the boundary itself: the wheel face below ``line``
        (inside the rim) is classified against a colour model whose soil part comes from the
        strip below the wheel (soil whatever the sinkage) and whose wheel part comes from the
        upper face. A line locked onto an inner ring of the face texture (a 0.35 R ring reads as
        a 0.65 R sinkage) leaves wheel face below it: most of those pixels then lie within a
        wheel mode and nearer to it than to the soil. A true boundary leaves soil there. Where
        the region is too thin to sample (shallow sinkage), or the strip is out of view, the
        check cannot refute the line and passes it.

        Parameters
        ----------
        min_samples : int
            Fewest pixels below the line (and in the strip) for a verdict.
        max_wheel_share : float
            Largest share of wheel-like pixels below the line that a soil region may have
            (a half: the region must look more like soil than like the wheel).

        Returns
        -------
        str, the reason for status ``implausible``, or ''.
        """
        c, r = circle.center_px, circle.radius_px
        below = self._soil_samples(frame, c, r, (line.a, line.b), fallback=False)
        below = below[np.all(np.isfinite(below), axis=1)]
        if len(below) < min_samples:
            return ""
        strip = self._soil_samples(frame, c, r, None, fallback=True)
        if len(strip) < min_samples:
            return ""
        model = self._cue.model(strip, self._wheel_samples(frame, c, r))
        if model is None:
            return ""
        share = float(np.mean(_wheel_like(below, model)))
        if share > max_wheel_share:
            return (f"{100 * share:.0f} % of the region below the boundary looks like the wheel face, "
                    "not the soil below the wheel: the line is a wheel-face edge")
        return ""

    def _quality(self, frame, circle: CircleFit, line: LineFit, light: bool = False) -> FrameQuality:
        """The frame's quality where the measurement reads it (:class:`FrameQuality`).

        Boundary: 24 columns over the inner 80 % of the chord, sampled every 0.5 px from 10 px
        above to 10 px below the fitted line (NaN past the rim); the face band is 3-8 px above
        the line, the soil band 3-8 px below. Rim: every third ray of the arc above the soil,
        from 8 px inside to 8 px outside the rim. An edge's width is the box width
        sqrt(12 var) of its derivative's second moment within 7 px of its centroid (a box blur
        of length L reads L; a sharp anti-aliased edge about 1-1.5 px). ``light`` (tracking,
        whose budget is 2 ms a frame): the boundary band only, 12 columns sampled every 1 px,
        no edge widths (NaN: the caller carries them over from the last full figures).
        """
        c, r = circle.center_px, circle.radius_px
        nan = float("nan")
        inter = geometry.line_circle_intersections(c, r, (line.a, line.b))
        q = {}
        bands = []
        if inter is not None:
            x0, x1 = float(inter[0, 0]), float(inter[1, 0])
            xs = np.linspace(x0 + 0.1 * (x1 - x0), x1 - 0.1 * (x1 - x0), 12 if light else 24)
            row_step = 1.0 if light else 0.5
            offs = np.arange(-10.0, 10.01, row_step)
            ys = (line.a * xs + line.b)[None, :] + offs[:, None]
            cols = self._columns(frame, xs, ys, c, r)  # (41, 24, 3)
            face = cols[(offs >= -8) & (offs <= -3)]
            soil = cols[(offs >= 3) & (offs <= 8)]
            q["clipped_face"] = _clipped_share(face)
            q["clipped_soil"] = _clipped_share(soil)
            bands += [face.reshape(-1, 3), soil.reshape(-1, 3)]
            cw = _nanmedian0(face)  # (24, 3); NaN in columns past the rim
            cs = _nanmedian0(soil)
            good = np.all(np.isfinite(cw), axis=1) & np.all(np.isfinite(cs), axis=1)
            if good.sum() >= 4:
                u = cw[good] - cs[good]
                q["boundary_contrast"] = float(np.median(np.linalg.norm(u, axis=1)))
                e = np.median(u, axis=0)
                e = e / max(float(np.linalg.norm(e)), 1e-9)
                t = (cols[:, good] - cs[good][None]) @ e  # (41, n): wheel side high, soil low
                ts = t[(offs >= 3) & (offs <= 8)]
                nf = np.isfinite(ts).sum(axis=0)
                mu = np.where(np.isfinite(ts), ts, 0.0).sum(axis=0) / np.maximum(nf, 1)
                var = np.where(np.isfinite(ts), (ts - mu) ** 2, 0.0).sum(axis=0) / np.maximum(nf - 1, 1)
                sd = np.sqrt(var[nf >= 3])
                if sd.size:
                    q["boundary_noise"] = float(np.median(sd))
                if not light:
                    ctr = np.median(u @ e)
                    q["boundary_width_px"] = _edge_width(t / max(ctr, 1e-6), row_step, 10.0 / row_step)
        vis = self._visible_rays(c, r, (line.a, line.b))
        vis &= np.arange(self.n_rays) % 3 == 0
        if not light and vis.sum() >= 6:
            D = self.directions[vis]
            rs = np.arange(r - 8.0, r + 8.01, 0.5)
            bgr = self.mapping.sample(frame, c[0] + D[:, :1] * rs, c[1] + D[:, 1:] * rs)  # (n, 33, 3)
            d = rs - r
            band = bgr[:, (np.abs(d) >= 2) & (np.abs(d) <= 6)]
            q["clipped_rim"] = _clipped_share(band)
            bands.append(band.reshape(-1, 3))
            g = to_gray(bgr)
            g_in = _nanmedian0(g[:, (d >= -6) & (d <= -3)].T)
            g_out = _nanmedian0(g[:, (d >= 3) & (d <= 6)].T)
            step = g_in - g_out
            ok = np.isfinite(step) & (np.abs(step) >= 8.0)
            if ok.sum() >= 4:
                q["rim_contrast"] = float(np.median(np.abs(step[ok])))
                tn = (g[ok] - g_out[ok, None]) / step[ok, None]  # 1 inside the rim, 0 outside
                q["rim_width_px"] = _edge_width(tn.T, 0.5, 16)
        q["boundary_sag_px"] = _boundary_sag(line)
        q["motion_blur_px"] = self._blur_px  # (a tracked frame's is its track's, :meth:`_set_blur`)
        if not light and inter is not None:
            q["blockiness"] = self._blockiness(frame, (0.5 * (inter[0, 0] + inter[1, 0]),
                                                       0.5 * (inter[0, 1] + inter[1, 1])))
        if not light:
            lens = radial_distortion_fit(self.mapping, (frame.shape[1], frame.shape[0]), c, r, circle.points_px,
                                         circle.residual_px, (line.a, line.b), line.polyline_px, line.residual_px)
            q.update(lens_k1=lens.k1, lens_k1_std=lens.k1_std, lens_shift_px=lens.shift_px, lens_sag_px=lens.sag_px)
        if bands:
            b = np.concatenate(bands)
            b = b[np.all(np.isfinite(b), axis=1)]
            if len(b):
                # a mono frame's bands are intensity and texture features, not colour channels
                q["chroma"] = 0.0 if self._cue.mono else float(np.mean(b.max(axis=1) - b.min(axis=1)))
        return FrameQuality(**{k: (v if v is not None else nan) for k, v in q.items()})

    def _blockiness(self, frame, point_view_px, half_px=(128, 32)) -> float:
        """JPEG blocking around a view point: the mean absolute grey step between horizontal
        neighbours that straddle the 8 px block grid of the camera frame, over the mean of the
        other seven phases, in a window of +-``half_px`` camera px (x, y) about the point; 1 for
        a frame that was never block-coded, about 2 at quality 12 (Wang, Bovik and Evans 2000,
        "Blind measurement of blocking artifacts in images", ICIP, the differences across block
        edges against those inside). NaN where the window is outside the frame."""
        u, v = self.mapping.view_to_camera(np.array([point_view_px[0]]), np.array([point_view_px[1]]))
        h, w = frame.shape[:2]
        u0 = int(np.clip(u[0] - half_px[0], 0, w)) // 8 * 8
        u1 = int(np.clip(u[0] + half_px[0], 0, w))
        v0, v1 = int(np.clip(v[0] - half_px[1], 0, h)), int(np.clip(v[0] + half_px[1], 0, h))
        if u1 - u0 < 32 or v1 - v0 < 8:
            return float("nan")
        g = cv2.cvtColor(frame[v0:v1, u0:u1], cv2.COLOR_BGR2GRAY).astype(np.float32)
        d = np.abs(np.diff(g, axis=1)).mean(axis=0)  # d[k]: step between columns u0 + k and u0 + k + 1
        d = d[: d.size // 8 * 8].reshape(-1, 8).mean(axis=0)
        inside = float(np.delete(d, 7).mean())
        return float(d[7] / inside) if inside > 1e-6 else float("nan")

    def _refusal(self, z_m, entry_angle_rad, circle, q: FrameQuality, tracking: bool):
        """(status, reason) when the plausibility checks refute a fitted frame, else None.

        In order: the bands the cues read are clipped (``bad_frame``: a saturated or crushed
        pixel holds no edge position, and with both sides of the boundary clipped the colour
        model finds an edge where the clipping ends), the boundary has too little contrast for
        the colour cue (``bad_frame``), the contact geometry the wheel allows is left (sinkage
        beyond ``detection.max_sinkage_frac`` of R, entry angle beyond 90 deg: ``implausible``),
        and, with ``camera_on_limb``, on a cold search the circle has moved from the last
        measured frame's (``implausible``; after :data:`REACQUIRE_FRAMES` such frames
        in a row the new circle is taken: the camera was moved).
        """
        both = min(_nan0(q.clipped_face), _nan0(q.clipped_soil))
        if both > MAX_CLIPPED_SHARE:
            return ("bad_frame", f"{100 * both:.0f} % of the face and soil bands at the boundary are clipped "
                    "or crushed: the edge there is not where the colours change")
        if _nan0(q.clipped_rim) > MAX_CLIPPED_SHARE:
            return ("bad_frame", f"{100 * q.clipped_rim:.0f} % of the rim band is clipped or crushed: "
                    "the rim edge is not seen")
        # NaN (no soil band inside the rim at a shallow sinkage): the check cannot refute the frame
        if q.boundary_contrast < MIN_BOUNDARY_CONTRAST or q.boundary_cnr < MIN_BOUNDARY_CNR:
            cue = "mono" if self._cue.mono else "colour"
            return ("bad_frame", f"wheel/soil contrast {_nan0(q.boundary_contrast):.1f} grey levels "
                    f"({_nan0(q.boundary_cnr):.1f} x the soil's noise) is too little for the {cue} cue "
                    f"(at least {MIN_BOUNDARY_CONTRAST:g} and {MIN_BOUNDARY_CNR:g} x)")
        R = self.config.wheel.radius_m
        z_max = self.config.detection.max_sinkage_frac * R
        if z_m > z_max * 1.02:
            return ("implausible", f"sinkage {1e3 * z_m:.1f} mm beyond the configured maximum "
                    f"{1e3 * z_max:.1f} mm (detection.max_sinkage_frac)")
        if entry_angle_rad > math.pi / 2:
            return ("implausible", f"entry angle {math.degrees(entry_angle_rad):.0f} deg beyond 90 deg: "
                    "the soil would reach above the wheel's axle at the front")
        last = self._last_circle
        if self.camera_on_limb and not tracking and last is not None:
            moved = math.hypot(circle.center_px[0] - last.center_px[0], circle.center_px[1] - last.center_px[1])
            if (moved > MAX_JUMP_FRAC * last.radius_px
                    or abs(circle.radius_px - last.radius_px) > MAX_JUMP_FRAC * last.radius_px):
                self._jumps += 1
                if self._jumps < REACQUIRE_FRAMES:
                    return ("implausible", f"wheel circle moved {moved:.1f} px "
                            f"(radius {circle.radius_px - last.radius_px:+.1f} "
                            "px) from the previous frame's, with the camera fixed to the limb")
        return None

    def _not_in_contact(self, circle, line, reason):
        return Measurement(status="not_in_contact", reason=reason, center_px=circle.center_px,
                           radius_px=circle.radius_px,
                           line=(line.a, line.b) if line else (float("nan"), float("nan")),
                           rim_inlier_fraction=circle.inlier_fraction, rim_residual_px=circle.residual_px)

    def _finish(self, frame, circle: CircleFit, line: LineFit, model, tracking: bool) -> Measurement:
        R = self.config.wheel.radius_m
        ab = (line.a, line.b)
        z = geometry.sinkage_from_fit(circle.center_px, circle.radius_px, ab, R)
        common = dict(center_px=circle.center_px, radius_px=circle.radius_px, line=ab,
                      rim_inlier_fraction=circle.inlier_fraction, rim_residual_px=circle.residual_px,
                      line_residual_px=line.residual_px, boundary_points=line.n_inliers,
                      tracking=tracking, boundary_polyline_px=line.polyline_px)
        ang = geometry.contact_angles(circle.center_px, circle.radius_px, ab,
                                      self.config.wheel.travel_direction)
        if z <= 0 or ang is None:
            self._track = None
            return Measurement(status="not_in_contact", reason="boundary does not cut the wheel", **common)
        th1, th2, pe, pd = ang
        tr = self._track
        light = tracking and tr is not None and tr.light_frames < FULL_QUALITY_EVERY - 1
        if light and (tr.light_frames + 1) % BAND_QUALITY_EVERY:
            # between the band figures: the last ones carried over, the bow this frame's own
            quality = replace(tr.quality, boundary_sag_px=_boundary_sag(line))
        elif light:
            # blur and the rim band change slowly on a limb camera: carried over from the last
            # full figures; clipping, contrast and the bow are this frame's own
            p = tr.quality
            quality = replace(self._quality(frame, circle, line, light=True), boundary_width_px=p.boundary_width_px,
                              rim_width_px=p.rim_width_px, rim_contrast=p.rim_contrast, clipped_rim=p.clipped_rim,
                              chroma=p.chroma, blockiness=p.blockiness, lens_k1=p.lens_k1,
                              lens_k1_std=p.lens_k1_std, lens_shift_px=p.lens_shift_px, lens_sag_px=p.lens_sag_px)
        else:
            quality = self._quality(frame, circle, line)
        refusal = self._refusal(z, th1, circle, quality, tracking)
        if refusal is not None:
            self._track = None
            return Measurement(status=refusal[0], reason=refusal[1], quality=quality, **common)
        shift = 0.0
        if self._ok_line is not None and self._ok_line[0] == self._frames_seen - 1:
            # the frame before was measured (tracked or cold): the line's shift since, at the centre
            cx, (a0, b0) = circle.center_px[0], self._ok_line[1]
            shift = (line.a * cx + line.b) - (a0 * cx + b0)
        self._ok_line = (self._frames_seen, (line.a, line.b))
        self._track = _Track(circle, line, model, quality, tr.light_frames + 1 if light else 0, self._blur_px,
                             shift)
        self._last_circle, self._jumps = circle, 0
        # the camera pixel's size across the boundary, at the chord's midpoint
        g = view_px_per_camera_px(self.mapping, ((pe[0] + pd[0]) / 2, (pe[1] + pd[1]) / 2), line.a)
        raster, bias_z = {}, math.nan
        if self.config.detection.hard_edged_raster:
            # a thin soil strip's edge is found too high by a known mean (wheelsink.uncertainty, "Thin
            # soil strip"): the reported line moves down by it, the residual's scale goes with the
            # frame; tracking keeps the line as found
            bias_z = thin_strip_bias_m(radius_px=circle.radius_px, entry_angle_rad=th1, departure_angle_rad=th2,
                                       wheel_radius_m=R, view_px_per_camera_px=g)
            down = thin_strip_px(circle.radius_px, th1, th2, g) * math.hypot(1.0, line.a)
            ab_c = (line.a, line.b + down)
            z_c = geometry.sinkage_from_fit(circle.center_px, circle.radius_px, ab_c, R)
            ang_c = geometry.contact_angles(circle.center_px, circle.radius_px, ab_c,
                                            self.config.wheel.travel_direction)
            if z_c > 0 and ang_c is not None:
                z, (th1, th2, pe, pd) = z_c, ang_c
                common["line"] = ab_c
            steps, chord = chord_raster_extent(self.mapping, pe, pd)
            raster = dict(raster_steps=steps, chord_camera_px=chord,
                          column_step_px=self.config.detection.column_step_px)
        s_z, s_1, s_2 = measurement_std(
            radius_px=circle.radius_px, line_residual_px=line.residual_px, boundary_points=line.n_inliers,
            rim_residual_px=circle.residual_px, rim_points=circle.inlier_fraction * self.n_rays,
            entry_angle_rad=th1, departure_angle_rad=th2, wheel_radius_m=R, view_px_per_camera_px=g,
            boundary_width_px=quality.boundary_width_px, rim_width_px=quality.rim_width_px,
            boundary_sag_px=quality.boundary_sag_px, motion_blur_px=quality.motion_blur_px,
            blockiness=quality.blockiness, lens_k1=quality.lens_k1, lens_k1_std=quality.lens_k1_std,
            lens_shift_px=quality.lens_shift_px, lens_sag_px=quality.lens_sag_px, **raster)
        return Measurement(status="ok", sinkage_m=z, entry_angle_rad=th1, departure_angle_rad=th2,
                           entry_point_px=pe, departure_point_px=pd, sinkage_std_m=s_z,
                           entry_angle_std_rad=s_1, departure_angle_std_rad=s_2, sinkage_bias_m=bias_z,
                           quality=quality, **common)


def _refresh_soil(model: ColourModel, soil_samples) -> ColourModel | None:
    """The tracked colour model with the soil part re-estimated from this frame."""
    if len(soil_samples) < 10:
        return None
    mean, W, logdet = _soil_gaussian(soil_samples, prior=model)
    return replace(model, soil_mean=mean, soil_whitener=W, soil_logdet=logdet)


def _wheel_like(colours: np.ndarray, model: ColourModel, max_d2: float = 16.0) -> np.ndarray:
    """Which BGR colours (N, 3) lie within a wheel mode (squared Mahalanobis distance at most
    ``max_d2``: 16 is the 0.999 quantile of chi-square with 3 degrees of freedom) and are more
    likely under it than under the soil Gaussian. Unlike :func:`wheelsink.wtb.soil_log_ratio`,
    a colour far from every model (another soil past a seam) does not count as wheel."""
    c = np.asarray(colours, dtype=np.float64)
    zs = (c - model.soil_mean) @ model.soil_whitener.T
    ll_soil = -0.5 * ((zs * zs).sum(axis=1) + model.soil_logdet)
    zw = np.einsum("kij,knj->kni", model.wheel_whiteners, c[None, :, :] - model.wheel_means[:, None, :])
    d2w = (zw * zw).sum(axis=2)  # (K, N)
    ll_wheel = -0.5 * (d2w + model.wheel_logdets[:, None]).min(axis=0)
    return (d2w.min(axis=0) <= max_d2) & (ll_wheel > ll_soil)


def _off_face_edges(points: np.ndarray, center, radii: np.ndarray) -> np.ndarray:
    """Which boundary points (N, 2) lie farther than :data:`FACE_EDGE_TOL_PX` from every circle
    of ``radii`` (view px) about ``center``."""
    rho = np.hypot(points[:, 0] - center[0], points[:, 1] - center[1])
    return np.all(np.abs(rho[:, None] - np.asarray(radii)[None, :]) > FACE_EDGE_TOL_PX, axis=1)


def _nan0(v: float) -> float:
    return 0.0 if not math.isfinite(v) else float(v)


def _clipped_share(bgr) -> float:
    """Share of finite BGR samples (..., 3) with a channel at 255 or every channel at 0 (a
    clipped or crushed pixel carries no edge position); NaN without samples."""
    b = np.asarray(bgr).reshape(-1, 3)
    b = b[np.all(np.isfinite(b), axis=1)]
    if not len(b):
        return float("nan")
    return float(np.mean((b.max(axis=1) >= 254.5) | (b.max(axis=1) <= 0.5)))


def _nanmedian0(a: np.ndarray) -> np.ndarray:
    """Median along axis 0 ignoring NaN (NaN where a slice has none); np.nanmedian goes
    through masked arrays for small inputs, ten times slower."""
    srt = np.sort(a, axis=0)  # NaN sort last
    n = np.isfinite(a).sum(axis=0)
    lo = np.clip((n - 1) // 2, 0, None)
    hi = np.clip(n // 2, 0, a.shape[0] - 1)
    med = 0.5 * (np.take_along_axis(srt, lo[None], 0)[0] + np.take_along_axis(srt, hi[None], 0)[0])
    return np.where(n > 0, med, np.nan)


def _edge_width(t, step_px, centre_index, half_window_px=6.0) -> float:
    """Box-equivalent width (px) of an edge from profiles ``t`` (n_samples, n_profiles) that
    fall from 1 (before the edge) to 0 (after it), sampled every ``step_px``.

    Each profile is shifted to its own 0.5 crossing nearest ``centre_index`` (rough soil and a
    rim fitted to a fraction of a pixel put it off the nominal position), the shifted profiles
    are averaged (texture and noise average out) and the width is twice the distance between
    the mean profile's 0.75 and 0.25 crossings: a box blur of length L spreads a step linearly
    over L, its 0.75-0.25 distance L / 2. NaN with fewer than 3 usable profiles. Samples that
    are NaN (past the rim) repeat the last valid one above them.
    """
    t = np.asarray(t, dtype=np.float64)
    n = t.shape[0]
    valid = np.isfinite(t)
    usable = valid.sum(axis=0) >= n // 2
    # fill NaN from the nearest valid sample above (then below, for leading NaN)
    idx = np.where(valid, np.arange(n)[:, None], 0)
    np.maximum.accumulate(idx, axis=0, out=idx)
    c = np.take_along_axis(np.where(valid, t, 0.0), idx, 0)
    first = np.argmax(valid, axis=0)
    lead = np.arange(n)[:, None] < first[None, :]
    c = np.where(lead, np.take_along_axis(c, first[None], 0), c)
    cross = (c[:-1] >= 0.5) & (c[1:] < 0.5)
    usable &= cross.any(axis=0)
    if usable.sum() < 3:
        return float("nan")
    c, cross = c[:, usable], cross[:, usable]
    dist = np.where(cross, np.abs(np.arange(n - 1)[:, None] + 0.5 - centre_index), np.inf)
    k = np.argmin(dist, axis=0)
    j = np.arange(c.shape[1])
    ck, ck1 = c[k, j], c[k + 1, j]
    p = k + (ck - 0.5) / np.where(ck != ck1, ck - ck1, 1.0)  # crossing, in samples
    grid = np.arange(-half_window_px, half_window_px + 1e-9, step_px)
    pos = np.clip(p[None, :] + grid[:, None] / step_px, 0, n - 1 - 1e-9)
    i0 = np.floor(pos).astype(int)
    f = pos - i0
    mean = (c[i0, j] * (1 - f) + c[np.minimum(i0 + 1, n - 1), j] * f).mean(axis=1)
    mid = grid.size // 2
    hi = np.nonzero(mean[:mid + 1] >= 0.75)[0]  # last sample at or above 0.75 before the centre
    lo = np.nonzero(mean[mid:] <= 0.25)[0]  # first at or below 0.25 after it
    if not hi.size or not lo.size:
        return float(2 * half_window_px)  # wider than the window
    i, m = hi[-1], mid + lo[0]
    x75 = grid[i] + (mean[i] - 0.75) / max(mean[i] - mean[i + 1], 1e-9) * step_px
    x25 = grid[m - 1] + (mean[m - 1] - 0.25) / max(mean[m - 1] - mean[m], 1e-9) * step_px
    return float(2.0 * (x25 - x75))


def _boundary_sag(line: LineFit) -> float:
    """The boundary's bow, px: the sag at the chord's middle of the parabola fitted to the
    polyline's residuals from the line (:func:`wheelsink.geometry.parabola_sag`; NaN with fewer
    than 8 points or no span)."""
    poly = line.polyline_px
    if len(poly) < 8:
        return float("nan")
    return geometry.parabola_sag(poly[:, 0], poly[:, 1] - (line.a * poly[:, 0] + line.b))


def _ms(t0):
    return (time.perf_counter() - t0) * 1e3
