"""Boundary stages: robust line fit and sub-pixel column crossing against generated truth."""
import numpy as np
import pytest

from wheelsink.wtb import colour_model, column_boundaries, fit_boundary_line


@pytest.mark.parametrize("outlier_share", [0.3, 0.6])
def test_line_fit_with_one_sided_outliers(outlier_share):
    # rim, grouser and pebble edges all sit on one side of the true line (pitfalls.md)
    rng = np.random.default_rng(4)
    a, b = -0.13, 739.0
    x = rng.uniform(150, 650, 300)
    y = a * x + b + rng.normal(0, 0.3, x.size)
    bad = rng.random(x.size) < outlier_share
    y[bad] += rng.uniform(4, 40, bad.sum())
    fit = fit_boundary_line(np.column_stack([x, y]))
    assert fit
    for xq in (150, 400, 650):
        assert abs((fit.a * xq + fit.b) - (a * xq + b)) < 0.2
    assert fit.n_inliers == pytest.approx((~bad).sum(), rel=0.05)


def test_line_fit_keeps_rough_boundary_mean():
    # sinusoidal roughness: RANSAC alone would pick a crest; the MAD band keeps the mean line
    x = np.arange(100.0, 700.0, 2.0)
    y = 0.1 * x + 600 + 4.0 * np.sin(2 * np.pi * x / 90.0)
    fit = fit_boundary_line(np.column_stack([x, y]))
    a_ls, b_ls = np.polyfit(x, y, 1)
    assert fit.a == pytest.approx(a_ls, abs=1e-3)
    assert fit.b == pytest.approx(b_ls, abs=0.3)
    assert fit.n_inliers == len(x)


def test_line_fit_failure_is_falsy():
    fit = fit_boundary_line(np.array([[0.0, 1.0], [1.0, 2.0]]))
    assert not fit and "too few" in fit.reason


def _columns(edge_y, n_rows=60, n_cols=30, blur=0.7, seed=0):
    """Soil below edge_y (exact sub-pixel), a wheel face with dark spokes above."""
    rng = np.random.default_rng(seed)
    y = np.arange(n_rows, dtype=float)[:, None] * np.ones(n_cols)
    cover = np.clip((y - edge_y) / (2 * blur) + 0.5, 0, 1)  # soil coverage of each pixel
    soil = np.array([70.0, 120.0, 160.0])
    wheel = np.where((np.arange(n_cols) % 7 == 0)[None, :, None], 25.0, 232.0) * np.ones(3)
    wheel = np.broadcast_to(wheel, (n_rows, n_cols, 3))
    img = cover[..., None] * soil + (1 - cover[..., None]) * wheel
    return img + rng.normal(0, 2.0, img.shape), y


def test_column_crossing_is_subpixel():
    edge = 30.37 + 0.05 * np.arange(30)
    img, ys = _columns(edge[None, :])
    soil = img[50:].reshape(-1, 3)
    wheel = img[:20].reshape(-1, 3)
    model = colour_model(soil, wheel)
    yb, contrast = column_boundaries(img, ys, model)
    ok = np.isfinite(yb)
    assert ok.sum() == 30
    assert np.abs(yb - edge).max() < 0.15
    assert abs(np.mean(yb - edge)) < 0.03


def test_dark_face_features_are_not_soil():
    # a dark spoke runs into the boundary: the column still finds the soil edge, not the spoke
    edge = np.full(30, 33.6)
    img, ys = _columns(edge[None, :])
    model = colour_model(img[50:].reshape(-1, 3), img[:20].reshape(-1, 3))
    yb, _ = column_boundaries(img, ys, model)
    assert np.nanmax(np.abs(yb - 33.6)) < 0.2


def test_no_soil_column_gives_nan():
    img, ys = _columns(np.full((1, 30), 80.0))  # edge below the sampled rows: all wheel
    soil = np.random.default_rng(1).normal([70, 120, 160], 3, (200, 3))
    model = colour_model(soil, img[:20].reshape(-1, 3))
    yb, _ = column_boundaries(img, ys, model)
    assert np.all(np.isnan(yb))
