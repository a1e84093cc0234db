"""Camera <-> view mapping: homography from points, lens model, sparse sampling == full warp."""
import cv2
import numpy as np
import pytest

from wheelsink.calibration import ViewMapping, homography_from_points


def test_homography_from_points_large_offsets():
    # getPerspectiveTransform misbehaves with large-offset coordinates (OpenCV 11944)
    H_true = np.array([[0.9, 0.05, 1500.0], [-0.03, 1.1, 2200.0], [1e-5, -2e-5, 1.0]])
    src = np.array([[3000.0, 4000.0], [3900.0, 4020.0], [3950.0, 4800.0], [2990.0, 4850.0], [3400, 4400]])
    p = np.column_stack([src, np.ones(len(src))]) @ H_true.T
    dst = p[:, :2] / p[:, 2:]
    H = homography_from_points(src, dst)
    q = np.column_stack([src, np.ones(len(src))]) @ H.T
    np.testing.assert_allclose(q[:, :2] / q[:, 2:], dst, atol=1e-3)


@pytest.mark.parametrize("src, msg", [
    ([[0, 0], [1, 0], [1, 1]], "at least 4"),
    ([[0, 0], [1, 1], [2, 2], [3, 3]], "collinear"),
    ([[0, 0], [1, 0], [1, np.nan], [0, 1]], "finite"),
])
def test_homography_bad_points(src, msg):
    dst = [[0, 0], [1, 0], [1, 1], [0, 1]][: len(src)]
    with pytest.raises(ValueError, match=msg):
        homography_from_points(src, dst if len(dst) == len(src) else dst + [[0, 0]])


def test_round_trip_with_lens_distortion():
    K = np.array([[900.0, 0, 640], [0, 905.0, 480], [0, 0, 1]])
    dist = np.array([-0.12, 0.05, 0.001, -0.0005, -0.01])
    H = np.array([[1.1, 0.02, -80.0], [0.01, 1.05, -40.0], [1e-5, 2e-5, 1.0]])
    m = ViewMapping(H, (860, 860), K, dist)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 860, 200), rng.uniform(0, 860, 200)
    u, v = m.view_to_camera(x, y)
    # independent: OpenCV's own projection of the undistorted (ideal) points
    ideal = np.column_stack([x, y, np.ones_like(x)]) @ np.linalg.inv(H).T
    ideal = ideal[:, :2] / ideal[:, 2:]
    norm = np.column_stack([(ideal[:, 0] - K[0, 2]) / K[0, 0], (ideal[:, 1] - K[1, 2]) / K[1, 1], np.ones(200)])
    proj, _ = cv2.projectPoints(norm, np.zeros(3), np.zeros(3), K, dist)
    np.testing.assert_allclose(np.column_stack([u, v]), proj.reshape(-1, 2), atol=1e-6)
    xb, yb = m.camera_to_view(u, v)
    np.testing.assert_allclose(xb, x, atol=1e-3)
    np.testing.assert_allclose(yb, y, atol=1e-3)


def test_sparse_samples_match_full_warp():
    rng = np.random.default_rng(1)
    frame = cv2.GaussianBlur(rng.integers(0, 255, (480, 640, 3), dtype=np.uint8), (7, 7), 2)
    H = np.array([[1.2, 0.1, -30.0], [-0.05, 1.3, -20.0], [2e-4, 1e-4, 1.0]])
    m = ViewMapping(H, (500, 400))
    view = m.warp(frame).astype(np.float32)
    ref = cv2.warpPerspective(frame, H, (500, 400), flags=cv2.INTER_LINEAR).astype(np.float32)
    ys, xs = np.mgrid[20:380:7, 20:480:7].astype(np.float64)
    s = m.sample(frame, xs, ys)
    inside = np.all(np.isfinite(s), axis=-1)
    assert inside.mean() > 0.5
    # fixed-point maps and float maps differ by 1/32 px interpolation steps
    assert np.abs(s[inside] - view[ys.astype(int), xs.astype(int)][inside]).max() < 3.0
    assert np.abs(view[50:350, 50:450] - ref[50:350, 50:450]).mean() < 0.6


def test_samples_outside_frame_are_nan():
    m = ViewMapping(np.eye(3), (100, 100))
    s = m.sample(np.full((50, 50, 3), 100, np.uint8), np.array([[10.0, 80.0]]), np.array([[10.0, 10.0]]))
    assert np.isfinite(s[0, 0]).all() and np.isnan(s[0, 1]).all()
