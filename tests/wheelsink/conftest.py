"""Shared generated data for the vision tests (rendered once per session)."""
import numpy as np
import pytest

from wheelsink import synth


@pytest.fixture(scope="session")
def accuracy_set():
    """>= 200 frames: z = 0-45 % of R, tilt +-15 deg, noise, blur, JPEG, lighting, shadows,
    identity and oblique cameras, 8 % out of contact, 5 % out of view."""
    return synth.make_dataset(220, 7, camera="mixed", out_of_contact_prob=0.08, out_of_view_prob=0.05)


@pytest.fixture(scope="session")
def demo_camera():
    return synth.oblique_camera((860, 860), (1280, 960), tilt_deg=20.0)


@pytest.fixture(scope="session")
def rolling(demo_camera):
    """(frames, truths): 30 frames seen by one fixed camera, sinkage rising 10 -> 35 % of R."""
    from wheelsink.bench import rolling_stream

    return rolling_stream(30, demo_camera, seed=11, with_truth=True)


@pytest.fixture
def clean_scene():
    rng = np.random.default_rng(21)
    return synth.random_scene(rng, sinkage_frac=(0.25, 0.25), tilt_deg=(-6, -6), photometric=False,
                              roughness=False)
