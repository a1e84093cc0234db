"""The per-frame uncertainty model against its closed form."""
import math

import numpy as np
import pytest

from wheelsink import synth
from wheelsink.calibration import ViewMapping
from wheelsink.uncertainty import (
    ANGLE_FLOOR_RAD,
    FLOOR_PX,
    LINE_CORRELATION_COLUMNS,
    POSE_FLOOR_CAMERA_PX,
    POSE_TILT_CAMERA_PX,
    SLOPE_GAIN,
    SMOOTH_FLOOR_PX,
    measurement_std,
    view_px_per_camera_px,
    window_std,
)


def _std(**kw):
    args = dict(radius_px=380.0, line_residual_px=0.8, boundary_points=144, rim_residual_px=0.1,
                rim_points=170.0, entry_angle_rad=math.radians(35.0), departure_angle_rad=math.radians(20.0),
                wheel_radius_m=0.08)
    args.update(kw)
    return measurement_std(**args)


@pytest.mark.parametrize("g", [1.0, 3.3])
def test_closed_form(g):
    s_z, s_1, s_2 = _std(view_px_per_camera_px=g)
    s_line = 0.8 / math.sqrt(144 / LINE_CORRELATION_COLUMNS)
    s_px = math.sqrt(s_line ** 2 + 2 * (0.1 / math.sqrt(170)) ** 2 + SMOOTH_FLOOR_PX ** 2
                     + (POSE_FLOOR_CAMERA_PX * g) ** 2)
    assert s_z == pytest.approx(s_px * 0.08 / 380.0, rel=1e-12)
    chord = 380.0 * (math.sin(math.radians(35)) + math.sin(math.radians(20)))
    s_slope = math.hypot(SLOPE_GAIN * s_line / (chord / math.sqrt(12)), POSE_TILT_CAMERA_PX * g / 380.0)
    expect = math.sqrt((s_px / (380 * math.sin(math.radians(27.5)))) ** 2 + s_slope ** 2 + ANGLE_FLOOR_RAD ** 2)
    assert s_1 == pytest.approx(expect, rel=1e-12)
    # both contact points lie on one chord: a shift along its normal turns both by the same angle
    assert s_2 == pytest.approx(s_1, rel=1e-12)


def test_contact_angles_move_with_the_chord_half_angle():
    # independent check of the lever with the detector's own geometry: shift a tilted chord along
    # its normal by dl; both angles move by dl / (r sin(phi)), phi = (theta1 + theta2) / 2
    from wheelsink.geometry import contact_angles

    c, r, dl = (430.0, 400.0), 380.0, 0.05
    for th1_deg, th2_deg in ((40.0, 10.0), (30.0, 25.0), (55.0, 2.0)):
        th1, th2 = math.radians(th1_deg), math.radians(th2_deg)
        pe = (c[0] + r * math.sin(th1), c[1] + r * math.cos(th1))
        pd = (c[0] - r * math.sin(th2), c[1] + r * math.cos(th2))
        a = (pe[1] - pd[1]) / (pe[0] - pd[0])
        b = pe[1] - a * pe[0]
        m1, m2 = contact_angles(c, r, (a, b + dl * math.hypot(1.0, a)), "right")[:2]
        lever = dl / (r * math.sin((th1 + th2) / 2))
        assert abs(m1 - th1) == pytest.approx(lever, rel=2e-3)
        assert abs(m2 - th2) == pytest.approx(lever, rel=2e-3)


def test_worse_quality_means_larger_sigma():
    base = _std()
    assert all(a > b for a, b in zip(_std(line_residual_px=2.0), base))
    assert all(a > b for a, b in zip(_std(boundary_points=30), base))
    assert _std(rim_residual_px=0.8)[0] > base[0]
    assert all(a > b for a, b in zip(_std(view_px_per_camera_px=4.0), base))  # a coarser camera pixel
    # the floors hold for a perfect fit
    floor = math.hypot(SMOOTH_FLOOR_PX, POSE_FLOOR_CAMERA_PX)
    assert _std(line_residual_px=0.0, rim_residual_px=0.0)[0] == pytest.approx(floor * 0.08 / 380.0)


def test_view_scale_of_a_homography():
    # identity: one camera px is one view px; a pure scale k: k view px per camera px
    ident = synth.identity_camera()
    assert view_px_per_camera_px(ViewMapping(ident.H_cam_to_view, ident.view_size_px), (430, 700)) == pytest.approx(1.0)
    k = 2.5
    m = ViewMapping(np.diag([k, k, 1.0]), (860, 860))
    assert view_px_per_camera_px(m, (430, 700), line_slope=0.3) == pytest.approx(k, rel=1e-9)
    # anisotropic: a horizontal line's normal is the view's y axis, so only the y scale counts
    m = ViewMapping(np.diag([1.5, 4.0, 1.0]), (860, 860))
    assert view_px_per_camera_px(m, (430, 700), line_slope=0.0) == pytest.approx(4.0, rel=1e-9)


def test_window_std_against_a_simulated_series():
    # independent truth: a seeded series = constant bias (share b) + AR(1) (rho -> tau = (1+rho)/(1-rho))
    rng = np.random.default_rng(5)
    b, rho, n, runs = 0.3, 0.6, 100, 4000
    tau = (1 + rho) / (1 - rho)
    white = np.empty((runs, n))
    white[:, 0] = rng.standard_normal(runs)
    for k in range(1, n):
        white[:, k] = rho * white[:, k - 1] + np.sqrt(1 - rho ** 2) * rng.standard_normal(runs)
    e = np.sqrt(b) * rng.standard_normal((runs, 1)) + np.sqrt(1 - b) * white
    measured = e.mean(axis=1).std()
    # the AR(1) mean's exact variance differs from tau / n by O(1 / n): 3 % here
    assert window_std(1.0, n, bias_share=b, correlation_frames=tau) == pytest.approx(measured, rel=0.05)
    assert window_std(2.0, 1) == pytest.approx(2.0)  # one frame: its own sigma
    with pytest.raises(ValueError, match="n_frames"):
        window_std(1.0, 0)


def test_raster_model_closed_form():
    from wheelsink.uncertainty import (
        RASTER_OFFSET_CAMERA_PX,
        RASTER_TILT_CAMERA_PX,
        THIN_STRIP_CAMERA_PX,
        THIN_STRIP_SCALE_CAMERA_PX,
    )

    g, k, L = 3.3, 2.5, 60.0
    th1, th2 = math.radians(35.0), math.radians(20.0)
    s_z, s_1, s_2 = _std(view_px_per_camera_px=g, raster_steps=k, chord_camera_px=L, boundary_points=40)
    s_line = 0.8 / math.sqrt(40 / LINE_CORRELATION_COLUMNS)
    q = 1.0 / math.sqrt(1.0 + k * k)
    z_cam = 380.0 * (1.0 - math.cos((th1 + th2) / 2)) / g
    thin = THIN_STRIP_CAMERA_PX * g * math.exp(-z_cam / THIN_STRIP_SCALE_CAMERA_PX)
    s_px = math.sqrt(s_line ** 2 + 2 * (0.1 / math.sqrt(170)) ** 2 + FLOOR_PX ** 2
                     + (RASTER_OFFSET_CAMERA_PX * g * q) ** 2 + thin ** 2)
    assert s_z == pytest.approx(s_px * 0.08 / 380.0, rel=1e-12)
    span = 3.0 * 40  # the fitted span, shorter than the chord (380 (sin 35 + sin 20) = 348 px)
    s_slope = math.hypot(SLOPE_GAIN * s_line / (span / math.sqrt(12)), RASTER_TILT_CAMERA_PX * q / L)
    expect = math.sqrt((s_px / (380 * math.sin(math.radians(27.5)))) ** 2 + s_slope ** 2 + ANGLE_FLOOR_RAD ** 2)
    assert s_1 == pytest.approx(expect, rel=1e-12) and s_2 == s_1


def test_raster_model_follows_the_staircase():
    # the more pixel rows the chord steps over, the better the line is located; a thin soil strip
    # (shallow sinkage, the same quality figures otherwise) is located worse than a thick one
    flat = _std(view_px_per_camera_px=3.3, raster_steps=0.0, chord_camera_px=60.0)
    steep = _std(view_px_per_camera_px=3.3, raster_steps=12.0, chord_camera_px=60.0)
    assert all(a > b for a, b in zip(flat, steep))
    shallow = _std(view_px_per_camera_px=3.3, raster_steps=3.0, chord_camera_px=60.0,
                   entry_angle_rad=math.radians(10.0), departure_angle_rad=math.radians(4.0))
    deep = _std(view_px_per_camera_px=3.3, raster_steps=3.0, chord_camera_px=60.0,
                entry_angle_rad=math.radians(30.0), departure_angle_rad=math.radians(12.0))
    assert shallow[0] > 1.5 * deep[0]
    # without the raster extents: the smooth-edge model, unchanged
    assert _std(view_px_per_camera_px=3.3) == _std(view_px_per_camera_px=3.3, raster_steps=None,
                                                   chord_camera_px=None)


def test_chord_raster_extent_of_known_mappings():
    from wheelsink.uncertainty import chord_raster_extent

    # camera = view / 2.5: a chord 100 px long and 10 px high in the view spans 40 x 4 camera px
    m = ViewMapping(np.diag([2.5, 2.5, 1.0]), (860, 860))
    assert chord_raster_extent(m, (500.0, 700.0), (400.0, 690.0)) == pytest.approx((4.0, 40.0), rel=1e-9)
    # a camera turned by 90 deg: the chord runs along the camera's columns, the same extents
    rot = np.array([[0.0, -1.0, 860.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    steps, length = chord_raster_extent(ViewMapping(rot, (860, 860)), (500.0, 700.0), (400.0, 690.0))
    assert (steps, length) == pytest.approx((10.0, 100.0), rel=1e-9)
