"""The ChArUco board rendered in the wheel plane calibrates (wheelsink.board) to the closed-form
homography: the wheel circle maps within 2 px (mean 1 px) of where the closed form puts it."""
import numpy as np

from sim import ProbeScene, load_scenario
from sim.camera import apply_homography
from wheelsink.board import calibrate_homography


def test_rendered_board_calibrates_to_the_closed_form():
    with ProbeScene(load_scenario(None)) as scene:
        spec = scene.board_spec()
        frame = scene.calibration_frame(spec)
        cal = calibrate_homography(frame, spec, scene.camera.view_size_px)
        cam = scene.camera
        ring = cam.wheel_circle_camera_px(180)
        closed = apply_homography(cam.homography_camera_to_view(), ring)
        fitted = apply_homography(cal.H_cam_to_view, ring)
        err = np.hypot(*(fitted - closed).T)
        r_fit = np.hypot(fitted[:, 0] - cam.center_view_px[0], fitted[:, 1] - cam.center_view_px[1])
        print(f"board: {cal.n_corners} corners, RMS {cal.reprojection_rms_px:.3f} view px; wheel circle "
              f"max {err.max():.3f} px, mean {err.mean():.3f} px from the closed form; radius "
              f"{r_fit.mean():.2f} px (closed form {cam.radius_view_px:.2f})")
        assert cal.n_corners >= 12
        assert err.max() <= 2.0 and err.mean() <= 1.0  # TinyRenderer samples textures without filtering
        # the state is put back after the shot
        assert scene.truth().sinkage_m > 0
