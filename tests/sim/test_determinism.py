"""Check 5: same scenario and seed, fresh clients -> bitwise-identical truth and frames."""
import hashlib

from sim import ProbeScene, load_scenario


def _run(n_frames, seed=0):
    digest = hashlib.sha256()
    records = []
    with ProbeScene(load_scenario(None), seed=seed) as scene:
        for _ in range(n_frames):
            frame, truth = scene.advance_frame()
            digest.update(frame.tobytes())
            records.append(truth.as_dict())
    return digest.hexdigest(), records


def _exact(v):
    if isinstance(v, float):
        return v.hex()  # bitwise
    if isinstance(v, tuple):
        return tuple(_exact(x) for x in v)
    return v


def _bits(records):
    return [{k: _exact(v) for k, v in r.items()} for r in records]


def test_same_seed_same_run():
    h1, r1 = _run(12)
    h2, r2 = _run(12)
    assert h1 == h2
    assert _bits(r1) == _bits(r2)
    assert abs(r1[-1]["time_s"] - 1.2) < 1e-12 and r1[-1]["frame_index"] == 12


def test_other_seed_changes_only_the_soil_grain():
    h1, r1 = _run(2, seed=0)
    h2, r2 = _run(2, seed=1)
    assert h1 != h2  # the grain texture is seeded
    assert _bits(r1) == _bits(r2)  # the physics is not random
