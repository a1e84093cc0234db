"""The per-frame 1-sigma stays honest off the default camera: generated frames seen by coarse,
oblique cameras (one camera pixel spans 2.9-3.9 view pixels), checked against the generator's
closed-form truth (wheelsink.synth computes it without detector code)."""
import numpy as np
import pytest

from wheelsink import Detector, synth
from wheelsink.calibration import ViewMapping
from wheelsink.evaluate import config_for_camera
from wheelsink.uncertainty import view_px_per_camera_px

#: (camera, bounds on the RMS of e / sigma). The coarser the camera pixel, the more the sigma
#: rests on the camera-pixel floors; without them the 480x360 camera gave 1.47 / 1.79 / 1.52
#: (z / theta1 / theta2). On clean frames at 640x480 the floor makes z conservative (0.70).
CAMERAS = {
    "480x360, tilt 20, yaw 8, roll 2": (dict(frame_size_px=(480, 360), tilt_deg=20.0, yaw_deg=8.0, roll_deg=2.0),
                                        (0.8, 1.25)),
    "640x480, tilt 30, yaw 10, roll 3": (dict(frame_size_px=(640, 480), tilt_deg=30.0, yaw_deg=10.0, roll_deg=3.0),
                                         (0.6, 1.25)),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CAMERAS))
def test_sigma_is_honest_on_coarse_oblique_cameras(name):
    kw, (lo, hi) = CAMERAS[name]
    camera = synth.oblique_camera((860, 860), **kw)
    g = view_px_per_camera_px(ViewMapping(camera.H_cam_to_view, camera.view_size_px), (430.0, 700.0))
    assert g > 2.5  # the point of the test: a camera pixel much coarser than a view pixel
    u = {"z": [], "theta1": [], "theta2": []}
    for frame, truth in synth.make_dataset(40, 7, camera=camera, photometric=False):
        if not (truth.in_view and truth.in_contact):
            continue
        m = Detector(config_for_camera(camera, parallel=False)).measure(frame)
        if not m.ok:
            continue
        u["z"].append((m.sinkage_m - truth.sinkage_m) / m.sinkage_std_m)
        u["theta1"].append((m.entry_angle_rad - truth.entry_angle_rad) / m.entry_angle_std_rad)
        u["theta2"].append((m.departure_angle_rad - truth.departure_angle_rad) / m.departure_angle_std_rad)
    assert len(u["z"]) >= 35
    for key, values in u.items():
        v = np.asarray(values)
        rms = float(np.sqrt(np.mean(v ** 2)))
        assert lo <= rms <= hi, f"{name}: {key} RMS(e/sigma) {rms:.2f} outside [{lo}, {hi}]"
        assert np.mean(np.abs(v) > 3) <= 0.06, key
