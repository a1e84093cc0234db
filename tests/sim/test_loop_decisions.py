"""The closed loop's per-patch decision fields (sim.loop._patch_decision), on hand-made frames
whose answer is read off by eye."""
import numpy as np

from planner.onboard import DecisionEvent
from sim.loop import _patch_decision


def test_patch_decision_reads_the_first_decision_and_the_lasting_correct_verdict():
    x = [0.01 * k for k in range(10)]
    verdict = ["GO", "GO", "UNKNOWN", "NO_GO", "UNKNOWN", "NO_GO", "NO_GO", "GO", "NO_GO", "NO_GO"]
    frames = {"x_m": x, "verdict": verdict}
    sel = [k >= 2 for k in range(10)]  # the patch: frames 2-9, from 0.015 m
    events = [DecisionEvent("decided", 0, 0, 0.0, 0.0, "GO", 1.0),
              DecisionEvent("decided", 1, 3, 0.03, 0.3, "NO_GO", 0.01)]
    # travel from the first frame on the patch (0.02 m; the patch starts 5 mm before it, or 0.4 m
    # before it where the run starts inside the patch)
    for from_m in (0.015, -0.4):
        out = _patch_decision(frames, np.array(sel), "NO_GO", from_m, events)
        assert out["decided_verdict"] == "NO_GO" and abs(out["decided_at_m"] - 0.01) < 1e-12
        # the last wrong frame is 7 (GO): the verdict lasts from frame 8, 0.08 m
        assert abs(out["correct_lasting_from_m"] - 0.06) < 1e-12
    none = _patch_decision(frames, np.array(sel), "GO", 0.015, [])
    assert none == {"decided_at_m": None, "decided_verdict": None, "correct_lasting_from_m": None}


def test_lasting_start_is_the_first_entry_after_the_last_false():
    from sim.loop import lasting_start

    assert lasting_start([False, True, False, True, True]) == 3
    assert lasting_start([True, True]) == 0
    assert lasting_start([True, False]) is None
    assert lasting_start([]) is None
