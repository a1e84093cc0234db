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


def test_locally_consistent_rejects_isolated_points_on_a_rough_profile():
    from wheelsink.wtb import locally_consistent

    x = np.arange(0.0, 300.0, 3.0)
    y = 500.0 + 0.1 * x + 2.6 * np.sin(2 * np.pi * x / 46.0)  # rough but smooth soil
    bad = np.array([10, 40, 41, 77])
    y_bad = y.copy()
    y_bad[bad] += np.array([6.0, -5.0, 7.0, 9.0])
    ok = locally_consistent(x, y_bad, tol_px=3.0)
    assert not ok[bad].any()
    assert ok.sum() == len(x) - len(bad)
    # the clean profile loses nothing, in any input order
    perm = np.random.default_rng(0).permutation(len(x))
    assert locally_consistent(x[perm], y[perm], tol_px=3.0).all()


def test_fine_fit_ignores_a_clod_edge_inside_the_roughness_band():
    x = np.arange(0.0, 300.0, 3.0)
    y = 500.0 + 0.1 * x + 2.0 * np.sin(2 * np.pi * x / 60.0)
    y_bad = y.copy()
    y_bad[5::7] += 5.5  # one-sided edges of shadowed clods below the boundary
    pts = np.column_stack([x, y_bad])
    a_ref, b_ref = np.polyfit(x, y, 1)
    plain = fit_boundary_line(pts, init=(a_ref, b_ref))
    local = fit_boundary_line(pts, init=(a_ref, b_ref), local_tol_px=3.0)
    assert abs(local.b - b_ref) < 0.1 < abs(plain.b - b_ref)


def _gaussian_edge_columns(edge_y, blur_px, soil, wheel, ring=None, n_rows=60, n_cols=30, seed=0):
    """Columns of an ideal edge blurred by a Gaussian of ``blur_px``; optional (width, grey) dark
    ring on the wheel just above the edge."""
    from scipy.special import erf

    rng = np.random.default_rng(seed)
    y = np.arange(n_rows, dtype=float)[:, None] * np.ones(n_cols)
    cover = 0.5 * (1 + erf((y - edge_y) / (np.sqrt(2) * blur_px)))
    face = np.broadcast_to(np.asarray(wheel, float), (n_rows, n_cols, 3)).copy()
    if ring is not None:
        width, grey = ring
        in_ring = 0.5 * (1 + erf((y - (edge_y - width)) / (np.sqrt(2) * blur_px)))
        face = in_ring[..., None] * grey + (1 - in_ring[..., None]) * face
    img = cover[..., None] * np.asarray(soil, float) + (1 - cover[..., None]) * face
    return img + rng.normal(0, 1.5, img.shape), y


@pytest.mark.parametrize("blur_px", [0.8, 1.2, 1.5])  # the generator's range
def test_wide_blur_edge_is_not_biased_into_the_soil(blur_px):
    # a wide blur can put the classified soil edge two rows past the crossing; the wheel colour
    # must still come from the face, not from a blended row (a bias of +0.3 px is 1 % at z = 8 mm)
    edge = 30.2 + 0.031 * np.arange(30)
    img, ys = _gaussian_edge_columns(edge[None, :], blur_px, soil=(53, 73, 82), wheel=(230, 215, 225))
    model = colour_model(img[50:].reshape(-1, 3), img[:18].reshape(-1, 3))
    yb, _ = column_boundaries(img, ys, model)
    assert np.isfinite(yb).all()
    assert abs(np.mean(yb - edge)) < 0.08
    assert np.abs(yb - edge).max() < 0.3


def test_dark_ring_above_the_soil_is_the_wheel_side():
    # the sticker outline (dark, 4 px) runs right above the soil: the edge is ring -> soil
    edge = np.full(30, 33.4)
    img, ys = _gaussian_edge_columns(edge[None, :], 1.0, soil=(120, 125, 130), wheel=(230, 230, 230),
                                     ring=(4.0, 25.0))
    # the detector samples the wheel colours over the face, rings included
    wheel_samples = np.concatenate([img[:18].reshape(-1, 3), img[30:33].reshape(-1, 3)])
    model = colour_model(img[50:].reshape(-1, 3), wheel_samples)
    yb, _ = column_boundaries(img, ys, model)
    assert np.isfinite(yb).all()
    assert np.abs(yb - 33.4).max() < 0.3
