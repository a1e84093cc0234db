"""The sim rig's cold-search depth (sim.camera.SINKAGE_SEARCH_FRAC): deep enough for every sinkage
the closed loop reaches, short of the wheel face's innermost texture ring."""
import pytest

from sim.camera import SINKAGE_SEARCH_FRAC, CameraPose, LimbCamera
from wheelsink import synth

R, B = 0.08, 0.0533
PROBE_SINKAGE_LIMIT_FRAC = 0.55  # sim/loop.py: SetpointConfig(probe_sinkage_limit_m=0.55 R)


def test_vision_config_searches_to_the_rig_depth_and_can_be_overridden():
    cam = LimbCamera(CameraPose(), wheel_radius_m=R, wheel_width_m=B)
    assert cam.vision_config().detection.max_sinkage_frac == SINKAGE_SEARCH_FRAC
    assert cam.vision_config(max_sinkage_frac=0.7).detection.max_sinkage_frac == 0.7


def test_search_depth_covers_the_setpoint_cap_and_misses_the_inner_ring():
    # the deepest searched row sits 7 px above the deepest boundary (the colour window of the
    # coarse scan, wheelsink.detector.Detector._coarse_boundary); the scene's face texture is the
    # generator's (sim.scene.wheel_face_texture), its innermost ring at vse_ring_fracs[0] R
    scene = synth.Scene()
    ring_lower_edge_frac = min(scene.vse_ring_fracs) + scene.vse_ring_width_frac / 2
    r_px = 380.0  # the default scenario's rim radius in view px
    top_row_frac = 1.0 - SINKAGE_SEARCH_FRAC - 7.0 / r_px
    assert top_row_frac > ring_lower_edge_frac
    assert SINKAGE_SEARCH_FRAC >= PROBE_SINKAGE_LIMIT_FRAC + 0.05


@pytest.mark.parametrize("sinkage_frac", [0.5, 0.55, 0.6])
def test_cold_search_finds_the_deepest_loop_sinkages(sinkage_frac):
    # generated frame at and past the setpoint cap, measured with the sim rig's depth
    import numpy as np

    from wheelsink import Detector
    from wheelsink.evaluate import config_for_camera

    rng = np.random.default_rng(3)
    scene = synth.random_scene(rng, sinkage_frac=(sinkage_frac, sinkage_frac), tilt_deg=(-5, 5),
                               photometric=False, roughness=False)
    frame, truth = synth.render(scene)
    det = Detector(config_for_camera(synth.identity_camera(), max_sinkage_frac=SINKAGE_SEARCH_FRAC,
                                     parallel=False))
    m = det.measure(frame)
    assert m.ok, (m.status, m.reason)
    assert m.sinkage_m == pytest.approx(truth.sinkage_m, rel=0.01)
