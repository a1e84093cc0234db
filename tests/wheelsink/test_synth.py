"""Tests of the synthetic frame generator against truth computed independently here."""
from __future__ import annotations

import csv
import math

import cv2
import numpy as np
import pytest

from wheelsink import synth as S


def plain_scene(**kw) -> S.Scene:
    """No textures, no photometric effects, uniform face (no spokes, rings, bolts, logo)."""
    base = dict(textures=False, spoke_count=0, vse_ring_fracs=(), bolt_count=0, logo=False,
                rim_shading=0.0, grouser_count=0)
    base.update(kw)
    return S.Scene(**base)


def grey(frame) -> np.ndarray:
    return frame.astype(float).mean(axis=2)


def column_edge_area(col, y_true, half=6):
    """Edge position on a column by the area method: exact for a symmetric linear ramp of width 1."""
    k = int(math.floor(y_true))
    top, bot = col[k - half], col[k + half + 1]
    p = (col[k - half:k + half + 2] - top) / (bot - top)
    return (k - half) - 0.5 + np.sum(1 - p)


def linear_crossing(values, positions):
    """First 0.5 crossing of a normalised monotone profile, by linear interpolation."""
    j = np.where((values[:-1] < 0.5) & (values[1:] >= 0.5))[0][0]
    return positions[j] + (0.5 - values[j]) / (values[j + 1] - values[j]) * (positions[j + 1] - positions[j])


@pytest.mark.parametrize("tilt_deg, rough", [(0.0, ()), (-9.0, ()), (6.0, ((2.5, 57.0, 0.3), (1.0, 23.0, 2.0)))])
def test_boundary_column_crossing_at_true_profile(tilt_deg, rough):
    sc = plain_scene(tilt_rad=math.radians(tilt_deg), sinkage_px=80.37, roughness=rough)
    frame, truth = S.render(sc)
    g = grey(frame)
    xs = np.arange(300, 520, 5)
    errs = [column_edge_area(g[:, x], float(sc.boundary_y(x))) - float(sc.boundary_y(x)) for x in xs]
    assert np.max(np.abs(errs)) < 0.05

    # with a 2 px ramp two samples always straddle the edge on the ramp: plain 0.5 crossing
    frame2, _ = S.render(replace_scene(sc, aa_width_px=2.0))
    g2 = grey(frame2)
    errs2 = []
    for x in xs:
        yb = float(sc.boundary_y(x))
        k = int(yb)
        col = g2[:, x]
        p = (col - col[k - 6]) / (col[k + 7] - col[k - 6])
        ks = np.arange(k - 4, k + 6)
        errs2.append(linear_crossing(p[ks], ks) - yb)
    assert np.max(np.abs(errs2)) < 0.05


def replace_scene(sc, **kw):
    from dataclasses import replace
    return replace(sc, **kw)


def test_rim_edge_on_radial_rays_at_true_radius():
    r = 371.3
    sc = plain_scene(center_px=(430.0, 420.0), radius_px=r, sinkage_px=30.0, aa_width_px=3.0,
                     background_top_bgr=(40.0, 40.0, 40.0), background_bottom_bgr=(40.0, 40.0, 40.0))
    frame, truth = S.render(sc)
    g = grey(frame)
    cx, cy = 430, 420
    # rays along the axes and diagonals: samples are pixel centres, distance exactly known
    for ux, uy in [(0, -1), (-1, 0), (1, 0), (1, -1), (-1, -1)]:
        step = math.hypot(ux, uy)
        ks = np.arange(int(r / step) - 6, int(r / step) + 7)
        vals = g[cy + uy * ks, cx + ux * ks]
        p = (vals - vals[0]) / (vals[-1] - vals[0])  # rim (inside) -> background (outside)
        rho = linear_crossing(p, ks * step)
        assert abs(rho - r) < 0.05, (ux, uy, rho)


def test_truth_horizontal_line_closed_form():
    r, d = 378.0, 52.5
    sc = S.Scene(center_px=(409.0, 381.0), radius_px=r, sinkage_px=d, wheel_radius_m=0.08)
    t = S.scene_truth(sc)
    lp = r - d
    assert t.in_contact and t.in_view
    assert t.line == pytest.approx((0.0, 381.0 + lp), abs=1e-9)
    assert t.sinkage_m == pytest.approx(0.08 * d / r, rel=1e-12)
    theta = math.acos(lp / r)
    assert t.entry_angle_rad == pytest.approx(theta, abs=1e-9)
    assert t.departure_angle_rad == pytest.approx(theta, abs=1e-9)
    assert t.entry_point_px[0] > 409.0 > t.departure_point_px[0]
    tl = S.scene_truth(S.Scene(center_px=(409.0, 381.0), radius_px=r, sinkage_px=d, travel_direction="left"))
    assert tl.entry_point_px[0] < 409.0 and tl.entry_angle_rad == pytest.approx(theta, abs=1e-9)
    # profile: integer columns strictly inside the chord
    half = math.sqrt(r * r - lp * lp)
    xs = t.boundary_profile_px[:, 0]
    assert xs[0] == math.ceil(409 - half) and xs[-1] == math.floor(409 + half)
    assert np.allclose(t.boundary_profile_px[:, 1], 381.0 + lp)


def test_truth_seed_paper_example():
    # y = -0.13 x + 739, centre (409, 381), r 378: z = 16.02 mm, angles about 29.5 / 44.3 deg
    a, b, cx, cy, r = -0.13, 739.0, 409.0, 381.0, 378.0
    lp = (a * cx - cy + b) / math.sqrt(a * a + 1)
    sc = S.Scene(center_px=(cx, cy), radius_px=r, sinkage_px=r - lp, tilt_rad=math.atan(a))
    t = S.scene_truth(sc)
    assert t.line == pytest.approx((a, b), abs=1e-9)
    assert t.sinkage_mm == pytest.approx(16.02, abs=0.01)
    assert sorted([t.entry_angle_deg, t.departure_angle_deg]) == pytest.approx([29.5, 44.3], abs=0.1)
    # a < 0 in a y-down image: the line rises to the right, so the right (entry) point sits
    # higher on the wheel, further from the lowest point: the larger angle
    assert t.entry_angle_deg == pytest.approx(44.3, abs=0.1)
    assert t.entry_point_px[0] > cx and t.entry_point_px[1] < t.departure_point_px[1]


def test_rough_truth_line_is_least_squares_of_profile_over_its_chord():
    sc = S.Scene(sinkage_px=60.0, tilt_rad=math.radians(4.0),
                 roughness=((3.0, 41.0, 0.7), (1.0, 150.0, 2.2)))
    t = S.scene_truth(sc)
    cx, cy = sc.center_px
    r = sc.radius_px
    a, b = t.line
    # independent chord and fit
    A, B, C = 1 + a * a, 2 * (a * (b - cy) - cx), cx * cx + (b - cy) ** 2 - r * r
    x1, x2 = sorted(np.roots([A, B, C]).real)
    cols = np.arange(math.ceil(x1), math.floor(x2) + 1)
    ys = sc.boundary_y(cols)
    fit = np.polyfit(cols, ys, 1)
    assert (a, b) == pytest.approx(tuple(fit), abs=1e-9)
    assert np.array_equal(t.boundary_profile_px[:, 0], cols)
    assert abs(a - math.tan(math.radians(4.0))) > 1e-6  # roughness really moved the fit


def test_same_seed_same_frame_and_different_seed_differs():
    rng = np.random.default_rng(7)
    sc = S.random_scene(rng)
    f1, t1 = S.render(sc)
    f2, t2 = S.render(sc)
    f3, _ = S.render(sc, rng_seed=sc.seed + 1)
    assert np.array_equal(f1, f2)
    assert t1.sinkage_m == t2.sinkage_m
    assert not np.array_equal(f1, f3)
    a = S.make_dataset(2, 11, camera="mixed")
    b = S.make_dataset(2, 11, camera="mixed")
    assert all(np.array_equal(x[0], y[0]) for x, y in zip(a, b))
    assert len(a[0]) == 3 and isinstance(a[0][2], S.CameraModel)


def test_oblique_camera_geometry_and_truth_survives_warp():
    cam = S.oblique_camera((860, 860), (1280, 960), tilt_deg=22.0, yaw_deg=8.0, roll_deg=2.0, fill=0.85)
    assert cam.H_cam_to_view[2, 2] == pytest.approx(1.0)
    corners = np.array([[-0.5, -0.5], [859.5, -0.5], [859.5, 859.5], [-0.5, 859.5]])
    uv = cam.view_to_cam(corners)
    assert np.all(uv >= -0.5) and np.all(uv[:, 0] <= 1279.5) and np.all(uv[:, 1] <= 959.5)
    span = (uv.max(0) - uv.min(0)) / np.array([1280, 960])
    assert max(span) == pytest.approx(0.85, abs=1e-6)
    assert not np.allclose(cam.H_cam_to_view / cam.H_cam_to_view[2, 2], np.eye(3), atol=1e-3)
    cfg = cam.homography_config(view_px_per_m=4725.0)
    assert np.allclose(cfg["matrix"], cam.H_cam_to_view) and cfg["view_size_px"] == [860, 860]

    sc = plain_scene(sinkage_px=85.2, tilt_rad=math.radians(5.0), roughness=((2.0, 90.0, 1.0),))
    frame, truth = S.render(sc, cam)
    assert frame.shape == (960, 1280, 3)
    view = cv2.warpPerspective(frame, cam.H_cam_to_view, (860, 860), flags=cv2.INTER_LINEAR)
    g = grey(view)
    errs = [column_edge_area(g[:, x], float(sc.boundary_y(x))) - float(sc.boundary_y(x))
            for x in range(300, 520, 10)]
    assert np.max(np.abs(errs)) < 0.2
    assert abs(np.mean(errs)) < 0.05  # no systematic offset from the camera path
    assert np.array_equal(truth.boundary_profile_px, S.scene_truth(sc).boundary_profile_px)


def test_out_of_contact_and_out_of_view():
    sc = plain_scene(sinkage_px=-25.0)
    t = S.scene_truth(sc)
    assert not t.in_contact and t.in_view
    assert t.sinkage_m == pytest.approx(-25.0 / sc.radius_px * 0.08)
    assert math.isnan(t.entry_angle_rad) and len(t.boundary_profile_px) == 0
    # the rendered gap: background between the rim bottom and the soil line, on the centre column
    frame, _ = S.render(sc)
    g = grey(frame)
    cx, cy, r = 409, 381, sc.radius_px
    bg = g[int(cy + r) + 8, cx]
    assert abs(bg - S._luma_bgr(sc.background_top_bgr)) < 25
    assert abs(g[int(cy + r) - 6, cx] - bg) > 40 and abs(g[int(cy + r + 25) + 6, cx] - bg) > 40

    rng = np.random.default_rng(3)
    for _ in range(6):
        sc = S.random_scene(rng, out_of_view_prob=1.0)
        t = S.scene_truth(sc)
        assert not t.in_view and t.visible_fraction < 0.4
        assert not t.in_contact or sc.wheel_present
    rng = np.random.default_rng(4)
    for _ in range(5):
        t = S.scene_truth(S.random_scene(rng, out_of_contact_prob=1.0))
        assert not t.in_contact and t.sinkage_m < 0


def test_random_scenes_truth_ranges_and_frame():
    rng = np.random.default_rng(5)
    for _ in range(4):
        sc = S.random_scene(rng)
        frame, t = S.render(sc)
        assert frame.shape == (860, 860, 3) and frame.dtype == np.uint8
        assert t.in_view and t.in_contact and t.visible_fraction == 1.0
        # roughness moves the fitted line by at most a few px from the base line
        assert -0.5 <= t.sinkage_px / t.radius_px * 100 <= 47
        assert 0 < t.entry_angle_rad < math.pi / 2 and -0.3 < t.departure_angle_rad < math.pi / 2
        assert 350 <= t.radius_px <= 400
        assert frame.std() > 10


def test_write_dataset_files_and_config(tmp_path):
    from wheelsink.config import load_config

    cam = S.oblique_camera(tilt_deg=15.0)
    S.write_dataset(tmp_path, 2, 3, camera=cam, view_px_per_m=378 / 0.08)
    rows = list(csv.DictReader(open(tmp_path / "truth.csv")))
    assert [r["frame"] for r in rows] == ["frame_0000.png", "frame_0001.png"]
    assert tuple(rows[0]) == S.CSV_COLUMNS
    img = cv2.imread(str(tmp_path / "frame_0001.png"))
    assert img.shape == (960, 1280, 3)
    cfg = load_config(tmp_path / "config.yaml")
    assert np.allclose(cfg.homography.matrix, cam.H_cam_to_view)
    assert cfg.detection.radius_px == (350.0, 400.0) and cfg.wheel.radius_m == 0.08
    with pytest.raises(ValueError):
        S.write_dataset(tmp_path / "x", 1, 0, camera="mixed")
