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


def _soil_gaussian(samples: np.ndarray, *, brightness_rel_sd=0.2, floor_sd=4.0):
    """Mean, whitener and log-determinant of the soil colour, robust to pebbles."""
    med = np.median(samples, axis=0)
    d = np.linalg.norm(samples - med, axis=1)
    core = samples[d <= np.quantile(d, 0.9)] if len(samples) > 20 else samples
    mean = core.mean(axis=0)
    cov = np.cov(core.T) if len(core) > 3 else np.zeros((3, 3))
    W, logdet = _gaussian(mean, cov, brightness_rel_sd=brightness_rel_sd, floor_sd=floor_sd)
    return mean, W, logdet


def colour_model(soil_samples: np.ndarray, wheel_samples: np.ndarray, *, n_modes=6, floor_sd=4.0,
                 brightness_rel_sd=0.15):
    """Build the soil / wheel colour model.

    Parameters
    ----------
    soil_samples : ndarray (N, 3), BGR of pixels known to be soil (N >= 10).
    wheel_samples : ndarray (M, 3), BGR of pixels on the visible upper wheel face.
    n_modes : int
        Wheel colour modes (k-means): sticker, spokes and rings, rim band, hub, logo...

    Returns
    -------
    ColourModel, or None when either sample set is too small.
    """
    soil_samples = soil_samples[np.all(np.isfinite(soil_samples), axis=1)]
    wheel_samples = wheel_samples[np.all(np.isfinite(wheel_samples), axis=1)]
    if len(soil_samples) < 10 or len(wheel_samples) < 4 * n_modes:
        return None
    mean, W, logdet = _soil_gaussian(soil_samples, floor_sd=floor_sd)
    cv2.setRNGSeed(12345)  # kmeans draws its initial centres from OpenCV's global RNG
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.5)
    _, labels, centres = cv2.kmeans(wheel_samples.astype(np.float32), n_modes, None, crit, 2,
                                    cv2.KMEANS_PP_CENTERS)
    labels = labels.ravel()
    Ws, logdets, means = [], [], []
    for k in range(n_modes):
        member = wheel_samples[labels == k]
        if len(member) < 3:
            continue
        m = member.mean(axis=0)
        Wk, ld = _gaussian(m, np.cov(member.T), brightness_rel_sd=brightness_rel_sd, floor_sd=floor_sd)
        Ws.append(Wk), logdets.append(ld), means.append(m)
    return ColourModel(mean, W, logdet, np.array(means), np.array(Ws), np.array(logdets))


def soil_log_ratio(colours: np.ndarray, model: ColourModel, *, max_soil_d2=16.0) -> np.ndarray:
    """Log-likelihood ratio wheel : soil of BGR colours (..., 3); negative means soil.

    A colour farther than ``max_soil_d2`` (squared Mahalanobis distance; 16 is the 0.999
    quantile of chi-square with 3 degrees of freedom) from the soil model is never soil, even
    when it is farther still from every wheel mode (a face lit differently from the samples).
    """
    flat = colours.reshape(-1, 3).astype(np.float32)
    z = (flat - model.soil_mean.astype(np.float32)) @ model.soil_whitener.T.astype(np.float32)
    d2_soil = np.einsum("ij,ij->i", z, z)
    ll_soil = -0.5 * d2_soil - 0.5 * model.soil_logdet
    ll_wheel = np.full(len(flat), -np.inf, dtype=np.float32)
    for m, Wk, ld in zip(model.wheel_means, model.wheel_whiteners, model.wheel_logdets):
        zk = (flat - m.astype(np.float32)) @ Wk.T.astype(np.float32)
        ll_wheel = np.maximum(ll_wheel, -0.5 * np.einsum("ij,ij->i", zk, zk) - 0.5 * ld)
    llr = ll_wheel - ll_soil
    llr = np.where(d2_soil > max_soil_d2, np.maximum(llr, 1.0), llr)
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
    valid = np.all(np.isfinite(colours), axis=2)
    llr = soil_log_ratio(np.where(valid[..., None], colours, 0.0), model)
    # a 3-row running mean: one noisy pixel does not make or break a run of soil
    filled = np.where(valid, llr, 0.0)
    pad_v = np.pad(valid.astype(np.float64), ((1, 1), (0, 0)))
    pad_l = np.pad(filled, ((1, 1), (0, 0)))
    smooth = (pad_l[:-2] + pad_l[1:-1] + pad_l[2:]) / np.maximum(pad_v[:-2] + pad_v[1:-1] + pad_v[2:], 1)
    soil = valid & (smooth < 0)
    wheel = valid & (smooth >= 0)
    # soil share from each row down to the last valid row of the column
    n_valid_below = np.cumsum(valid[::-1], axis=0)[::-1]
    n_soil_below = np.cumsum(soil[::-1], axis=0)[::-1]
    share = n_soil_below / np.maximum(n_valid_below, 1)
    above1 = np.zeros_like(wheel)
    above1[1:] = wheel[:-1]
    above2 = np.zeros_like(wheel)
    above2[2:] = wheel[:-2]
    below = np.zeros_like(soil)
    below[:-1] = soil[1:]
    cand = soil & below & above1 & above2 & (share >= below_soil_share) & (n_valid_below >= 3)
    has = cand.any(axis=0)
    i0 = np.argmax(cand, axis=0)

    y_out = np.full(n_cols, np.nan)
    contrast = np.zeros(n_cols)
    cols = np.nonzero(has & (i0 >= 7) & (i0 <= n_rows - 4))[0]
    if cols.size == 0:
        return y_out, contrast
    rows = i0[cols]
    # colour on each side, away from the blurred edge (the smoothed classification may put
    # i0 one row into the transition): wheel from 3-6 rows above, soil from the soil-classified
    # pixels 2-5 rows below, else the soil model's mean
    cw = np.nanmean(colours[rows[:, None] + np.arange(-6, -2), cols[:, None]], axis=1)
    off_s = np.arange(2, 6)
    rs = np.minimum(rows[:, None] + off_s, n_rows - 1)
    raw_soil = (llr[rs, cols[:, None]] < 0) & valid[rs, cols[:, None]]
    cs_sum = np.where(raw_soil[..., None], np.nan_to_num(colours[rs, cols[:, None]]), 0.0).sum(axis=1)
    n_s = raw_soil.sum(axis=1)
    cs = np.where(n_s[:, None] > 0, cs_sum / np.maximum(n_s, 1)[:, None], model.soil_mean)
    u = cw - cs
    norm = np.linalg.norm(u, axis=1)
    ok = np.isfinite(norm) & (norm >= min_contrast)
    u = u / np.maximum(norm, 1e-9)[:, None]
    # profile projected on the colour difference, normalised: 0 at soil, 1 at wheel;
    # the 0.5 crossing is the edge for any symmetric blur
    win = np.arange(-4, 4)
    rw = np.minimum(rows[:, None] + win, n_rows - 1)
    prof = colours[rw, cols[:, None]]
    t = ((prof - cs[:, None, :]) * u[:, None, :]).sum(axis=2) / np.maximum(norm, 1e-9)[:, None]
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


def _ls_line(x, y, w=None):
    """Least-squares y = a x + b (eq. 10), optionally weighted."""
    if w is None:
        w = np.ones_like(x)
    A = np.column_stack([x, np.ones_like(x)]) * np.sqrt(w)[:, None]
    sol, *_ = np.linalg.lstsq(A, y * np.sqrt(w), rcond=None)
    return float(sol[0]), float(sol[1])


def fit_boundary_line(points: np.ndarray, *, min_points=12, ransac_px=1.5, n_trials=64, seed=0,
                      max_roughness_px=8.0) -> LineFit:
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
    a, b = best
    for _ in range(3):
        res = (y - a * x - b) / np.sqrt(1 + a * a)
        # scale of the points near the line; far one-sided outliers must not set it
        near = np.abs(res) < max_roughness_px
        sigma = 1.4826 * np.median(np.abs(res[near])) if near.sum() >= min_points else 0.0
        inl = np.abs(res) <= max(2.0, 3.0 * sigma)
        if inl.sum() < min_points:
            return LineFit(reason=f"too few consistent boundary points ({int(inl.sum())})", n_points=n)
        a, b = _ls_line(x[inl], y[inl])  # eq. (10)
    res = (y - a * x - b) / np.sqrt(1 + a * a)
    order = np.argsort(x[inl])
    return LineFit(a=a, b=b, residual_px=float(np.sqrt(np.mean(res[inl] ** 2))), n_points=n,
                   n_inliers=int(inl.sum()), polyline_px=pts[inl][order])
