"""The closed loop (sim -> frame -> wheelsink -> filter -> estimate -> passability + setpoint ->
limb) against the scenario's true soils: checks 3 (estimation tolerances),
4 (verdicts as from the true parameters) and 5 (same seed, same logs)."""
import json
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from sim.loop import _patch_estimate, run_loop, soil_runs, write_outputs
from sim.scenario import default_scenario_path


@pytest.fixture(scope="module")
def default_run():
    return run_loop(None, n_overlays=3)


def _short_scenario(tmp_path, duration_s=2.0, name="short.yaml", **changes):
    data = yaml.safe_load(default_scenario_path().read_text())
    data["drive"]["duration_s"] = duration_s
    for key, value in changes.items():
        data[key] = value
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def _frames(spec):
    """Per-frame arrays from runs of (patch, segment, accepted, frames)."""
    patch, seg, acc = [], [], []
    for p, k, a, n in spec:
        patch += [p] * n
        seg += [k] * n
        acc += [a] * n
    return np.array(patch), np.array(seg), np.array(acc, dtype=bool)


def test_a_patch_is_scored_with_the_estimate_made_from_its_own_samples():
    segments = [SimpleNamespace(estimate=f"final {k}") for k in range(3)]

    def pick(spec, name):
        patch, seg, acc = _frames(spec)
        # the estimate the chain held at each (patch, segment)'s last frame
        held = {(p, k): f"held {p}/{k}" for p, k in zip(patch, seg)}
        return _patch_estimate(patch == name, seg, acc, held, name, segments)

    # the change found 5 frames past the seam: each patch its own segment's final estimate
    found = [("A", 0, True, 50), ("B", 0, True, 5), ("B", 1, True, 45)]
    assert pick(found, "A") == (0, "final 0", 50, "")
    assert pick(found, "B") == (1, "final 1", 45, "")
    # the camera lost the second soil and the change went unseen: no estimate of B of its own
    # (the majority of B's frames are segment 0's: that was the study's wrong-way verdict)
    blind = [("A", 0, True, 50), ("B", 0, False, 40), ("B", 1, True, 10)]
    seg, est, taken, note = pick(blind, "B")
    assert (seg, est, taken) == (1, "final 1", 10)  # the caller then needs MIN_ASSESS_SAMPLES
    blind_all = [("A", 0, True, 50), ("B", 0, False, 50)]
    seg, est, taken, note = pick(blind_all, "B")
    assert est is None and taken == 0 and "of its own" in note
    # segment 0 ran on over B and C: A's estimate as it left A, not one made on B and C
    ran_on = [("A", 0, True, 40), ("B", 0, True, 60), ("C", 0, True, 30)]
    assert pick(ran_on, "A")[1] is None  # 40 of 130 samples: the segment is not A's
    ran_on_a = [("A", 0, True, 90), ("B", 0, True, 30), ("C", 0, True, 20)]
    assert pick(ran_on_a, "A") == (0, "held A/0", 90, "the segment ran on past the patch: its estimate as it left it")
    assert pick(ran_on_a, "B")[1] is None and pick(ran_on_a, "C")[1] is None


def test_a_soil_met_twice_is_two_patches():
    """Patches are stretches of soil, not soil names: HIT, loam, HIT is three patches (the study
    scored both HIT patches with one estimate, the later one's, when it selected frames by name);
    two patches of one soil side by side are one stretch."""
    assert soil_runs(["hit", "loam", "hit"]) == [0, 1, 2]
    assert soil_runs(["hit", "hit", "loam"]) == [0, 0, 2]
    assert soil_runs(["a", "a", "a"]) == [0, 0, 0]
    assert soil_runs(["a", "b", "b", "a"]) == [0, 1, 1, 3]
    segments = [SimpleNamespace(estimate=f"final {k}") for k in range(3)]
    run = np.array([0] * 60 + [1] * 60 + [2] * 60)  # each frame's stretch of soil
    seg = np.array([0] * 63 + [1] * 60 + [2] * 57)  # each change found 3 frames late
    acc = np.ones(run.size, bool)
    held = {(r, k): f"held {r}/{k}" for r, k in zip(run, seg)}
    assert _patch_estimate(run == 0, seg, acc, held, 0, segments)[1] == "final 0"
    assert _patch_estimate(run == 2, seg, acc, held, 2, segments)[1] == "final 2"


@pytest.mark.slow
def test_each_patch_gets_its_own_estimate(default_run):
    # the soil change is found from the data (the load the estimate predicts stops matching),
    # not told to the estimator: one estimator segment per patch
    patches = default_run.summary["patches"]
    assert default_run.summary["run"]["segments"] == len(patches)
    assert [p["segment"] for p in patches] == list(range(len(patches)))
    for p in patches:
        assert p["segment_frames_on_patch"] >= 0.8 * p["vision"]["frames"], p["name"]


@pytest.mark.slow
def test_loop_estimates_are_within_the_estimation_tolerances(default_run):
    # check 3 for n, c and phi: terramech.estimation_space.TOLERANCES on every patch, each marked identifiable
    for p in default_run.summary["patches"]:
        params = p["parameters"]
        for name in ("n", "c", "phi_deg"):
            assert params[name]["within_tolerance"] and params[name]["identifiable"], (p["name"], name, params[name])


@pytest.mark.slow
def test_loop_k_eq_within_tolerance_and_intervals_cover(default_run):
    # check 3 for k_eq, and the intervals honest: each 2-sigma interval covers the truth
    for p in default_run.summary["patches"]:
        params = p["parameters"]
        assert params["k_eq"]["within_tolerance"], (p["name"], params["k_eq"])
        for name in ("k_eq", "n", "phi_deg"):
            assert params[name]["covered"], (p["name"], name, params[name])


@pytest.mark.slow
def test_loop_verdicts_match_the_true_parameters(default_run):
    # check 4: the verdict along the bin equals the verdict from the true patch parameters
    verdicts = [(p["verdict_estimate"], p["verdict_truth"]) for p in default_run.summary["patches"]]
    assert all(e == t for e, t in verdicts), verdicts
    assert {"GO", "NO_GO"} <= {t for _, t in verdicts}  # the bin holds both answers


@pytest.mark.slow
def test_loop_vision_against_truth(default_run):
    for p in default_run.summary["patches"]:
        v = p["vision"]
        assert v["frames_ok"] >= 0.85 * v["frames"], (p["name"], v)
        # check 2, frame by frame, against what the frame shows (the soil line on the face)
        assert v["mean_abs_sinkage_err_mm"] <= 0.3 and v["max_abs_sinkage_err_mm"] <= 0.5, (p["name"], v)
        assert v["max_angle_err_deg"] <= 1.0, (p["name"], v)


@pytest.mark.slow
def test_outputs_and_report(default_run, tmp_path):
    paths = write_outputs(default_run, tmp_path)
    summary = json.loads(paths["summary.json"].read_text())
    assert summary["run"]["frames"] == len(default_run.frames["time_s"])
    assert summary["run"]["real_time_factor"] > 0
    text = paths["report.html"].read_text()
    for heading in ("Measured against true sinkage", "Soil-parameter convergence", "P(go) along the path",
                    "Overlay frames", "Soil parameters per patch"):
        assert heading in text
    assert "src='http" not in text and text.count("data:image/png;base64,") >= 6  # self-contained
    rows = paths["frames.csv"].read_text().splitlines()
    assert len(rows) == summary["run"]["frames"] + 1
    # decided at x (issue 17): each segment's first decided frame in frames.csv is its summary's
    f = default_run.frames
    first = {}
    for x, seg, decided in zip(f["x_m"], f["segment"], f["decided"]):
        if decided:
            first.setdefault(seg, x)
    assert {d["segment"]: d["decided_at_x_m"] for d in summary["decisions"]} == pytest.approx(first, abs=1e-6)
    assert all(not d for d, s in zip(f["decided"], f["change_suspect"]) if s)
    assert all({"decided_at_m", "decided_verdict", "correct_lasting_from_m"} <= set(p) for p in summary["patches"])
    if first:
        assert "Decided at x, per segment" in text


def test_same_seed_same_logs(tmp_path):
    # check 5: bitwise-identical logs from two runs with one seed (fresh PyBullet clients)
    path = _short_scenario(tmp_path)
    a = write_outputs(run_loop(path, n_overlays=1), tmp_path / "a")
    b = write_outputs(run_loop(path, n_overlays=1), tmp_path / "b")
    for name in ("frames.csv", "estimates.csv"):
        assert a[name].read_bytes() == b[name].read_bytes()
    assert (tmp_path / "a" / "overlays" / "overlay_00.png").read_bytes() == \
        (tmp_path / "b" / "overlays" / "overlay_00.png").read_bytes()


def test_simulate_command(tmp_path, capsys):
    from wheelsink.cli import main

    path = _short_scenario(tmp_path)
    assert main(["simulate", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "real-time factor" in out and "report.html" in out
    for name in ("report.html", "frames.csv", "estimates.csv", "summary.json"):
        assert (tmp_path / "out" / name).exists()
    bad = _short_scenario(tmp_path, name="bad.yaml")
    bad.write_text(bad.read_text().replace("hit_lss1_ding2015", "no_such_soil"))
    assert main(["simulate", str(bad), "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no_such_soil" in err and "bad.yaml" in err
    negative = _short_scenario(tmp_path, name="negative.yaml", seed=-1)
    assert main(["simulate", str(negative), "--out", str(tmp_path / "bad")]) == 2
    assert "'seed'" in capsys.readouterr().err
    assert main(["simulate", str(path), "--rover", "no_such_rover"]) == 2
    assert "no_such_rover" in capsys.readouterr().err


def test_simulate_interrupted_keeps_the_frames_it_finished(tmp_path, capsys, monkeypatch):
    """Ctrl-C in simulate (a KeyboardInterrupt at the 8th frame) writes the 8 frames done, says so,
    and exits 130; before, the folder was left empty."""
    import csv
    import json

    import sim.loop as loop
    from wheelsink.cli import main

    real = loop.run_loop

    def interrupted_at(n):
        def run(*args, progress=None, **kwargs):
            count = {"k": 0}

            def tick(k):
                count["k"] += k
                if count["k"] == n:
                    raise KeyboardInterrupt
            return real(*args, progress=tick, **kwargs)
        return run

    monkeypatch.setattr(loop, "run_loop", interrupted_at(8))
    out = tmp_path / "out"
    assert main(["simulate", str(_short_scenario(tmp_path)), "--out", str(out), "--no-progress"]) == 130
    assert "interrupted after 8 of 20 frames" in capsys.readouterr().err
    rows = list(csv.DictReader(open(out / "frames.csv")))
    assert len(rows) == 8
    run = json.loads((out / "summary.json").read_text())["run"]
    assert run["interrupted"] is True and run["frames"] == 8 and run["frames_planned"] == 20
    assert (out / "report.html").stat().st_size > 1000
