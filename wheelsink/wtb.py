"""Wheel-terrain boundary (WTB): where the soil in front of the wheel face ends.

A column-wise search inside the wheel circle. Each sampled pixel is classified soil or wheel
by a likelihood ratio between a soil colour model (sampled below the wheel, or below the last
boundary) and a few wheel colour modes (sampled from the upper face: sticker, spokes, rim band).
The boundary in a column is the topmost soil pixel that soil runs (almost) unbroken below, down
to the rim: so spokes, bolts and dark stickers on the face are never taken for soil, and edges
inside the soil (pebbles, shadows) lie below the boundary, not on it. The crossing is refined to
a sub-pixel position on the colour profile, and a line is fitted robustly (RANSAC for one-sided
outliers, then least squares with a MAD-scaled inlier band that keeps rough-soil undulation;
eq. 10 is the final least-squares step).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ._stats import median, quantile
from .types import LineFit

__all__ = ["ColourModel", "colour_model", "soil_log_ratio", "column_boundaries", "fit_boundary_line"]


@dataclass(frozen=True)
class ColourModel:
    """Soil Gaussian and wheel colour modes (Gaussians too), in BGR grey levels."""

    soil_mean: np.ndarray  #: (3,)
    soil_whitener: np.ndarray  #: (3, 3) W with W Sigma W' = I
    soil_logdet: float
    wheel_means: np.ndarray  #: (K, 3)
    wheel_whiteners: np.ndarray  #: (K, 3, 3)
    wheel_logdets: np.ndarray  #: (K,)


def _gaussian(mean, cov, *, brightness_rel_sd, floor_sd):
    """Whitener and log-determinant of ``cov`` widened for noise and for illumination.

    The covariance gets a floor for sensor noise and an extra spread along the mean colour's
    direction: brightness varies with illumination (shadows, gradients) far more than
    chromaticity does, for soil and wheel alike.
    """
    u = mean / max(np.linalg.norm(mean), 1e-6)
    cov = cov + floor_sd ** 2 * np.eye(3) + (brightness_rel_sd * np.linalg.norm(mean)) ** 2 * np.outer(u, u)
    L = np.linalg.cholesky(cov)
    return np.linalg.inv(L), float(2 * np.log(np.diag(L)).sum())


def _gaussians(means, covs, *, brightness_rel_sd, floor_sd):
    """:func:`_gaussian` for a stack of K means (K, 3) and covariances (K, 3, 3)."""
    norm = np.linalg.norm(means, axis=1)
    u = means / np.maximum(norm, 1e-6)[:, None]
    v = brightness_rel_sd * norm[:, None] * u  # the brightness direction, scaled
    spread = v[:, :, None] * v[:, None, :]
    L = np.linalg.cholesky(covs + floor_sd ** 2 * np.eye(3) + spread)
    return np.linalg.inv(L), 2 * np.log(np.diagonal(L, axis1=1, axis2=2)).sum(axis=1)


def _soil_gaussian(samples: np.ndarray, *, brightness_rel_sd=0.2, floor_sd=4.0, prior=None):
    """Mean, whitener and log-determinant of the soil colour, robust to pebbles.

    Pebbles and stray wheel pixels are trimmed: with a ``prior`` model (tracking) those its
    Gaussian puts beyond 5 sigma, else the 10 % farthest from the median colour. A ``prior``
    over other features than BGR (:class:`wheelsink.mono.MonoModel`) re-estimates its own soil.
    """
    if prior is not None and hasattr(prior, "soil_gaussian"):
        return prior.soil_gaussian(samples)
    if prior is not None:
        z = (samples - prior.soil_mean) @ prior.soil_whitener.T
        core = samples[(z * z).sum(axis=1) < 25.0]
        if len(core) < 10:
            core = samples
    else:
        med = np.array([median(samples[:, 0]), median(samples[:, 1]), median(samples[:, 2])])
        d = np.linalg.norm(samples - med, axis=1)
        core = samples[d <= quantile(d, 0.9)] if len(samples) > 20 else samples
    mean = core.mean(axis=0)
    dev = core - mean
    cov = (dev.T @ dev) / (len(core) - 1) if len(core) > 3 else np.zeros((3, 3))  # np.cov, less overhead
    W, logdet = _gaussian(mean, cov, brightness_rel_sd=brightness_rel_sd, floor_sd=floor_sd)
    return mean, W, logdet


def colour_model(soil_samples: np.ndarray, wheel_samples: np.ndarray, *, n_modes=6, floor_sd=4.0,
                 brightness_rel_sd=0.15, min_mode_d2=1.0):
    """Build the soil / wheel colour model.

    Parameters
    ----------
    soil_samples : ndarray (N, 3), BGR of pixels known to be soil (N >= 10).
    wheel_samples : ndarray (M, 3), BGR of pixels on the visible upper wheel face.
    n_modes : int
        Wheel colour modes (k-means): sticker, spokes and rings, rim band, hub, logo...
    min_mode_d2 : float
        Wheel modes closer than this (squared Mahalanobis distance) to the soil mean are dropped.

    Returns
    -------
    ColourModel, or None when either sample set is too small.
    """
    soil_samples = soil_samples[np.all(np.isfinite(soil_samples), axis=1)]
    wheel_samples = wheel_samples[np.all(np.isfinite(wheel_samples), axis=1)]
    if len(soil_samples) < 10 or len(wheel_samples) < 4 * n_modes:
        return None
    mean, W, logdet = _soil_gaussian(soil_samples, floor_sd=floor_sd)
    # k-means from brightness-quantile labels: deterministic whatever the state of OpenCV's
    # (thread-local) random generator
    brightness = wheel_samples.sum(axis=1)
    init = np.minimum((np.argsort(np.argsort(brightness)) * n_modes) // len(brightness), n_modes - 1)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.5)
    _, labels, centres = cv2.kmeans(wheel_samples.astype(np.float32), n_modes,
                                    init.astype(np.int32).reshape(-1, 1), crit, 1, cv2.KMEANS_USE_INITIAL_LABELS)
    labels = labels.ravel()
    # all modes at once (a loop of small numpy calls per mode costs more than the maths)
    onehot = (labels[None, :] == np.arange(n_modes)[:, None]).astype(np.float64)  # (K, M)
    count = onehot.sum(axis=1)
    keep = count >= 3
    means = (onehot @ wheel_samples)[keep] / count[keep, None]
    zm = (means - mean) @ W.T
    # a wheel colour inside the soil's own spread (a grey rim band on grey regolith) cannot be
    # told from soil by colour; as a mode it would claim the soil itself
    far = (zm * zm).sum(axis=1) >= min_mode_d2
    if not far.any():
        return None
    modes = np.nonzero(keep)[0][far]
    means = means[far]
    dev = wheel_samples[None, :, :] - means[:, None, :]  # (K, M, 3)
    w = onehot[modes][:, :, None]
    covs = np.matmul((dev * w).transpose(0, 2, 1), dev) / (count[modes] - 1)[:, None, None]
    Ws, logdets = _gaussians(means, covs, brightness_rel_sd=brightness_rel_sd, floor_sd=floor_sd)
    return ColourModel(mean, W, logdet, means, Ws, logdets)


def soil_log_ratio(colours: np.ndarray, model: ColourModel, *, max_soil_d2=16.0) -> np.ndarray:
    """Log-likelihood ratio wheel : soil of BGR colours (..., 3); negative means soil.

    A colour farther than ``max_soil_d2`` (squared Mahalanobis distance; 16 is the 0.999
    quantile of chi-square with 3 degrees of freedom) from the soil model is never soil, even
    when it is farther still from every wheel mode (a face lit differently from the samples).
    """
    if hasattr(model, "capped"):  # a model of other features than BGR (wheelsink.mono)
        colours = model.capped(colours)
    # channels-first (3, N) layout: numpy reduces fast over a leading axis, slowly over a
    # trailing axis of 3
    cT = np.ascontiguousarray(colours.reshape(-1, 3).T, dtype=np.float32)
    n = cT.shape[1]
    # soil and every wheel mode in one product: z_k = W_k c - W_k m_k, stacked (3 (K + 1), N)
    K = len(model.wheel_means)
    W = np.concatenate([model.soil_whitener[None], model.wheel_whiteners])
    means = np.concatenate([model.soil_mean[None], model.wheel_means])
    z = W.reshape(3 * (K + 1), 3).astype(np.float32) @ cT
    z -= np.einsum("kdc,kc->kd", W, means).reshape(-1, 1).astype(np.float32)
    np.square(z, out=z)
    z3 = z.reshape(K + 1, 3, n)
    d2 = z3[:, 0] + z3[:, 1]
    d2 += z3[:, 2]
    d2_soil = d2[0]
    # -2 log-likelihood of each Gaussian up to the shared constant
    ll_soil = -0.5 * (d2_soil + np.float32(model.soil_logdet))
    d2k = d2[1:]
    d2k += model.wheel_logdets.astype(np.float32)[:, None]
    ll_wheel = -0.5 * d2k.min(axis=0)
    llr = ll_wheel - ll_soil
    far = d2_soil > max_soil_d2
    llr[far] = np.maximum(llr[far], 1.0)
    return llr.reshape(colours.shape[:-1])


def column_boundaries(colours: np.ndarray, ys: np.ndarray, model: ColourModel, *,
                      below_soil_share=0.85, min_contrast=12.0):
    """Sub-pixel boundary position in each sampled column.

    Parameters
    ----------
    colours : ndarray (n_rows, n_cols, 3)
        BGR samples down each column (rows top to bottom, one pixel apart); NaN where the
        sample is outside the search region (above it, or past the rim).
    ys : ndarray (n_rows, n_cols)
        y coordinate (view px) of each sample.
    below_soil_share : float
        Share of soil pixels required between the boundary and the bottom of the column.
    min_contrast : float
        Smallest colour difference across the boundary, grey levels.

    Returns
    -------
    y_boundary (n_cols,) in view px (NaN where no boundary), contrast (n_cols,).
    """
    n_rows, n_cols = colours.shape[:2]
    valid = np.isfinite(colours[..., 0])  # samples are NaN in all channels or none
    filled = colours.copy()
    filled[~valid] = 0.0
    llr = soil_log_ratio(filled, model)
    # a 3-row running mean: one noisy pixel does not make or break a run of soil
    lv = np.where(valid, llr, 0.0)
    acc = lv.copy()
    acc[1:] += lv[:-1]
    acc[:-1] += lv[1:]
    vf = valid.astype(np.float32)
    cnt = vf.copy()
    cnt[1:] += vf[:-1]
    cnt[:-1] += vf[1:]
    smooth_soil = acc < 0
    soil = valid & smooth_soil
    wheel = valid & ~smooth_soil
    # soil share from each row down to the last valid row of the column
    n_valid_below = np.cumsum(vf[::-1], axis=0)[::-1]
    n_soil_below = np.cumsum(soil[::-1], axis=0)[::-1]
    cand = soil & (n_soil_below >= below_soil_share * np.maximum(n_valid_below, 1)) & (n_valid_below >= 3)
    cand[:-1] &= soil[1:]
    cand[-1] = False
    cand[1:] &= wheel[:-1]
    cand[2:] &= wheel[:-2]
    cand[:2] = False
    has = cand.any(axis=0)
    i0 = np.argmax(cand, axis=0)

    y_out = np.full(n_cols, np.nan)
    contrast = np.zeros(n_cols)
    cols = np.nonzero(has & (i0 >= 5) & (i0 <= n_rows - 4))[0]
    if cols.size == 0:
        return y_out, contrast
    rows = i0[cols]
    # colour on each side of the edge. Soil: the soil-classified pixels 2-5 rows below, else
    # the soil model's mean. Wheel: rows i0-5 and i0-4, clear of the blurred edge (the smoothed
    # classification may put i0 two rows past the crossing, and rows i0-4 and i0-3 then still
    # hold some soil, which biased the edge 0.3 px into the soil) -- unless the colour changes
    # between them and row i0-2: then a dark ring or the sticker outline runs just above the
    # soil, and its colour (row i0-2), not the face's beyond it, is what the soil meets
    c4 = filled[rows - 5, cols]
    c3 = filled[rows - 4, cols]
    c2 = filled[rows - 2, cols]
    cw_ok = valid[rows - 5, cols] & valid[rows - 4, cols] & valid[rows - 2, cols]
    off_s = np.arange(2, 6)
    rs = np.minimum(rows[:, None] + off_s, n_rows - 1)
    raw_soil = (llr[rs, cols[:, None]] < 0) & valid[rs, cols[:, None]]
    cs_sum = (filled[rs, cols[:, None]] * raw_soil[..., None]).sum(axis=1)
    n_s = raw_soil.sum(axis=1)
    cs = np.where(n_s[:, None] > 0, cs_sum / np.maximum(n_s, 1)[:, None], model.soil_mean)
    far = 0.5 * (c3 + c4)
    # a model of other features than BGR (wheelsink.mono) says which of them draw the edge
    # (intensity: its texture energies are window means, blurred across rows i0-5 to i0-2)
    ch = getattr(model, "edge_channels", None)
    e2, ef, es = (c2, far, cs) if ch is None else (c2[:, ch], far[:, ch], cs[:, ch])
    step_above = ((ef - e2) ** 2).sum(axis=1) > 0.25 * ((e2 - es) ** 2).sum(axis=1)
    # ... but row i0-2 can also be a blend of face and soil when the smoothed classification
    # lands two rows past a blurred edge. A blend lies on the face-soil segment short of the
    # soil colour; a ring is at or beyond the soil colour along it, or off it.
    axis = es - ef
    axis2 = np.maximum((axis ** 2).sum(axis=1), 1e-9)
    along = ((e2 - ef) * axis).sum(axis=1) / axis2
    off2 = ((e2 - ef - along[:, None] * axis) ** 2).sum(axis=1) / axis2
    ring = step_above & ((along >= 0.75) | (off2 > 0.35 ** 2))
    cw = np.where(ring[:, None], c2, far)
    u = cw - cs
    norm = np.sqrt(u[:, 0] ** 2 + u[:, 1] ** 2 + u[:, 2] ** 2)
    ok = cw_ok & (norm >= min_contrast)
    u = u / np.maximum(norm, 1e-9)[:, None]
    if hasattr(model, "edge_positions"):  # a model of other features than BGR (wheelsink.mono)
        y_sub, has_cross = model.edge_positions(colours, ys, rows, cols, cs, cw)
    else:
        # profile projected on the colour difference, normalised: 0 at soil, 1 at wheel;
        # the 0.5 crossing is the edge for any symmetric blur
        win = np.arange(-4, 4)
        rw = np.minimum(rows[:, None] + win, n_rows - 1)
        prof = colours[rw, cols[:, None]]
        t = ((prof - cs[:, None, :]) @ u[:, :, None])[..., 0] / np.maximum(norm, 1e-9)[:, None]
        yw = ys[rw, cols[:, None]]
        # downward crossings of 0.5; the one nearest the classified edge
        cross = (t[:, :-1] >= 0.5) & (t[:, 1:] < 0.5)
        has_cross = cross.any(axis=1)
        centre = np.abs(np.arange(len(win) - 1) + 0.5 - 4.0)
        k = np.argmin(np.where(cross, centre, np.inf), axis=1)
        r = np.arange(len(cols))
        t0, t1 = t[r, k], t[r, k + 1]
        frac = np.clip((t0 - 0.5) / np.where(t0 != t1, t0 - t1, 1.0), 0, 1)
        y_sub = yw[r, k] + frac * (yw[r, k + 1] - yw[r, k])
    good = ok & has_cross & np.isfinite(y_sub)
    y_out[cols[good]] = y_sub[good]
    contrast[cols[good]] = norm[good]
    return y_out, contrast


def _ls_line(x, y):
    """Least-squares y = a x + b (eq. 10), by the 2x2 normal equations on centred x."""
    xm, ym = x.mean(), y.mean()
    dx = x - xm
    sxx = float(dx @ dx)
    a = float(dx @ (y - ym)) / sxx if sxx > 0 else 0.0
    return a, float(ym - a * xm)


def fit_boundary_line(points: np.ndarray, *, min_points=12, ransac_px=1.5, n_trials=64, seed=0,
                      max_roughness_px=8.0, init=None, local_tol_px=None) -> LineFit:
    """Robust straight-line fit to boundary points.

    A 2-point RANSAC finds the consensus line (the outliers from rim, grouser and pebble edges
    all sit on one side of the true line, which biases plain or Huber least squares), then
    least squares (eq. 10) on inliers inside a band of max(2 px, 3 MAD sigmas), three times, so the
    undulation of rough soil is averaged instead of cut.

    Parameters
    ----------
    points : ndarray (N, 2), (x, y) boundary points in view px.
    seed : int
        RANSAC sampling seed (results are deterministic).
    max_roughness_px : float
        Largest undulation of the boundary about its mean line that is still boundary; the
        inlier scale is estimated from the points within this distance.
    init : (a, b), optional
        A line known to be near (tracking: the last frame's); replaces the RANSAC stage.
    local_tol_px : float, optional
        If given, points farther than this from the running median of their neighbours are
        outliers (:func:`locally_consistent`); only meaningful for closely spaced columns.

    Returns
    -------
    LineFit, falsy with a reason when there are too few points.
    """
    pts = np.asarray(points, dtype=np.float64)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    n = len(pts)
    if n < min_points:
        return LineFit(reason=f"too few boundary points ({n} < {min_points})", n_points=n)
    x, y = pts[:, 0], pts[:, 1]
    if init is not None:  # already near: two banded passes settle it
        return _banded_ls(x, y, pts, *init, min_points=min_points, max_roughness_px=max_roughness_px,
                          local_tol_px=local_tol_px, passes=2)
    rng = np.random.default_rng(seed)
    i = rng.integers(0, n, n_trials)
    j = rng.integers(0, n, n_trials)
    keep = np.abs(x[i] - x[j]) > max(4.0, 0.1 * np.ptp(x))
    i, j = i[keep], j[keep]
    best = None
    if i.size:
        a = (y[j] - y[i]) / (x[j] - x[i])
        b = y[i] - a * x[i]
        res = np.abs(y[None, :] - a[:, None] * x[None, :] - b[:, None]) / np.sqrt(1 + a[:, None] ** 2)
        score = (res < ransac_px).sum(axis=1)
        k = int(np.argmax(score))
        inl = res[k] < ransac_px
        if inl.sum() >= max(2, min_points // 2):
            best = _ls_line(x[inl], y[inl])
    if best is None:
        best = _ls_line(x, y)
    return _banded_ls(x, y, pts, *best, min_points=min_points, max_roughness_px=max_roughness_px,
                      local_tol_px=local_tol_px)


def locally_consistent(x, y, *, window=5, tol_px=3.0) -> np.ndarray:
    """Mask of boundary points within ``tol_px`` of the running median of their neighbours.

    A soil profile is smooth on the scale of a few columns, so a point far from its neighbours
    is an edge of something else (a shadowed clod, a pebble), even inside the roughness band.

    Parameters
    ----------
    x, y : ndarray (N,), boundary points, view px.
    window : int, odd
        Neighbours (including the point) in the running median, ordered by x.
    tol_px : float
        Largest distance from the running median, px.

    Returns
    -------
    ndarray of bool (N,), in the order of the input.
    """
    n = len(x)
    if n < window:
        return np.ones(n, dtype=bool)
    order = np.argsort(x, kind="stable")
    half = window // 2
    ys = np.pad(y[order], half, mode="edge")
    med = np.partition(np.lib.stride_tricks.sliding_window_view(ys, window), half, axis=1)[:, half]
    ok = np.empty(n, dtype=bool)
    ok[order] = np.abs(y[order] - med) <= tol_px
    return ok


def _banded_ls(x, y, pts, a, b, *, min_points, max_roughness_px, local_tol_px=None, passes=3) -> LineFit:
    """Least squares (eq. 10) on the points inside a max(2 px, 3 MAD sigma) band, ``passes`` times."""
    n = len(x)
    smooth = True if local_tol_px is None else locally_consistent(x, y, tol_px=local_tol_px)
    for _ in range(passes):
        res = (y - a * x - b) / np.sqrt(1 + a * a)
        # scale of the points near the line; far one-sided outliers must not set it
        near = np.abs(res) < max_roughness_px
        sigma = 1.4826 * median(np.abs(res[near])) if near.sum() >= min_points else 0.0
        inl = (np.abs(res) <= max(2.0, 3.0 * sigma)) & smooth
        if inl.sum() < min_points:
            return LineFit(reason=f"too few consistent boundary points ({int(inl.sum())})", n_points=n)
        a, b = _ls_line(x[inl], y[inl])  # eq. (10)
    res = (y - a * x - b) / np.sqrt(1 + a * a)
    order = np.argsort(x[inl])
    return LineFit(a=a, b=b, residual_px=float(np.sqrt(np.mean(res[inl] ** 2))), n_points=n,
                   n_inliers=int(inl.sum()), polyline_px=pts[inl][order])
