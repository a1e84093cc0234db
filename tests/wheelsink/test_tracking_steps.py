"""Tracking through a load step: the boundary moves 1.5-2 mm a frame (7-10 view px) for six frames.

Before the band followed the line's last move, every frame of such a ramp went to the cold
search (the PyBullet loop's load steps sent 6 frames in a row there, 94.9 % of its frames with
z >= 3 mm tracked). Ground truth: the generator's sinkage of each frame."""
from dataclasses import replace

import numpy as np
import pytest

from wheelsink import Detector, synth
from wheelsink.evaluate import config_for_camera


def _ramp(seed: int, step_mm: float):
    rng = np.random.default_rng(seed)
    cam = synth.random_oblique_camera(rng)
    base = synth.random_scene(rng, sinkage_frac=(0.2, 0.2), tilt_deg=(-4, -4), out_of_contact_prob=0.0,
                              out_of_view_prob=0.0)
    z_mm = [16.0] * 4 + [16.0 - step_mm * (k + 1) for k in range(6)] + [16.0 - step_mm * 6] * 3
    frames = [synth.render(replace(base, sinkage_px=base.radius_px * z / 80.0,
                                   wheel_angle_rad=base.wheel_angle_rad + 0.02 * k, seed=seed * 1000 + k), cam)
              for k, z in enumerate(z_mm)]
    return cam, frames


@pytest.mark.parametrize("seed, step_mm", [(0, 2.0), (1, 1.5)])
def test_a_sinkage_ramp_stays_tracked_and_right(seed, step_mm):
    cam, frames = _ramp(seed, step_mm)
    det = Detector(config_for_camera(cam, parallel=False), camera_on_limb=True)
    ms = [det.measure(f) for f, _ in frames]
    # the ramp's first frame has no speed to go on and may go cold; every later one is tracked
    assert all(m.tracking for m in ms[5:]), [m.tracking for m in ms]
    for m, (_, t) in zip(ms, frames):
        assert m.status == "ok"
        assert abs(m.sinkage_m - t.sinkage_m) <= max(3 * m.sinkage_std_m, 0.3e-3), (t.sinkage_m, m.sinkage_m)
