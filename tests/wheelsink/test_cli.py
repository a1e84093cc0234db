"""The ``wheelsink`` command as a user runs it: inputs, CSV, overlays, errors, interruption."""
import csv
import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from configs import config_path
from wheelsink import synth
from wheelsink.cli import main
from wheelsink.io import CSV_COLUMNS, FrameItem

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Six frames of one oblique camera, with truth.csv and the matching config.yaml."""
    folder = tmp_path_factory.mktemp("frames")
    cam = synth.oblique_camera((860, 860), (1280, 960), tilt_deg=18.0)
    synth.write_dataset(folder, 6, seed=3, camera=cam, sinkage_frac=(0.1, 0.4))
    return folder


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_measure_folder_writes_one_row_per_frame(dataset, tmp_path, capsys):
    out = tmp_path / "results.csv"
    code = main(["measure", str(dataset), "--config", str(dataset / "config.yaml"), "--out", str(out),
                 "--overlay", str(tmp_path / "ov"), "--no-progress"])
    assert code == 0
    rows = _rows(out)
    assert len(rows) == 6
    assert list(rows[0]) == CSV_COLUMNS
    truth = _rows(dataset / "truth.csv")
    for r, t in zip(rows, truth):
        assert Path(r["source"]).name == t["frame"]
        if t["in_contact"] == "1" and float(t["sinkage_mm"]) > 2:
            assert r["status"] == "ok", r["reason"]
            assert float(r["sinkage_mm"]) == pytest.approx(float(t["sinkage_mm"]), abs=0.3)
            assert float(r["entry_angle_deg"]) == pytest.approx(float(t["entry_angle_deg"]), abs=1.0)
    assert len(list((tmp_path / "ov").glob("*.png"))) == 6
    assert "6 frames" in capsys.readouterr().out


def test_corrupt_and_wrong_images_are_rows_and_the_stream_goes_on(dataset, tmp_path):
    folder = tmp_path / "mixed"
    folder.mkdir()
    frames = sorted(dataset.glob("frame_*.png"))
    (folder / "a.png").write_bytes(frames[0].read_bytes())
    (folder / "b.png").write_bytes(b"\x89PNG\r\n\x1a\n not really a png")
    cv2.imwrite(str(folder / "c.png"), np.zeros((960, 1280, 3), np.uint8))  # all black
    (folder / "d.png").write_bytes(frames[1].read_bytes())
    out = tmp_path / "r.csv"
    assert main(["measure", str(folder), "--config", str(dataset / "config.yaml"), "--out", str(out),
                 "--no-progress"]) == 0
    rows = _rows(out)
    assert [r["status"] for r in rows][1:3] == ["bad_frame", "bad_frame"]
    assert "cannot read image" in rows[1]["reason"]
    assert "all black" in rows[2]["reason"]
    assert rows[0]["status"] == rows[3]["status"] == "ok"


def _write_video(path, frames):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (frames[0].shape[1], frames[0].shape[0]))
    for f in frames:
        w.write(f)
    w.release()


def test_video_empty_and_truncated(dataset, tmp_path):
    frames = [cv2.imread(str(p)) for p in sorted(dataset.glob("frame_*.png"))]
    good = tmp_path / "run.avi"
    _write_video(good, frames)
    cut = tmp_path / "cut.avi"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    empty = tmp_path / "empty.avi"
    empty.write_bytes(b"")
    out = tmp_path / "v.csv"
    assert main(["measure", str(good), str(cut), str(empty), "--config", str(dataset / "config.yaml"),
                 "--out", str(out), "--no-progress"]) == 0
    rows = _rows(out)
    n_good = sum(r["source"].startswith(str(good)) for r in rows)
    assert n_good == 6
    cut_rows = [r for r in rows if r["source"].startswith(str(cut))]
    assert 1 <= len(cut_rows) <= 6
    assert "truncated" in cut_rows[-1]["reason"]
    assert "cannot open video" in rows[-1]["reason"] and rows[-1]["source"] == str(empty)
    assert [int(r["frame"]) for r in rows] == list(range(len(rows)))


def test_config_errors_exit_2_with_one_line(dataset, tmp_path, capsys):
    cfg = yaml.safe_load((dataset / "config.yaml").read_text())
    del cfg["wheel"]["radius_m"]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(cfg))
    code = main(["measure", str(dataset), "--config", str(bad), "--out", str(tmp_path / "x.csv")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.count("\n") == 0
    assert str(bad) in err and "wheel.radius_m" in err
    assert not (tmp_path / "x.csv").exists()


def test_missing_input_and_bad_method(dataset, tmp_path, capsys):
    assert main(["measure", str(tmp_path / "nope"), "--out", str(tmp_path / "x.csv")]) == 2
    assert "no such file or folder" in capsys.readouterr().err
    assert main(["measure", str(dataset), "--method", "magic", "--out", str(tmp_path / "x.csv")]) == 2
    assert "--method" in capsys.readouterr().err


def test_interrupted_stream_keeps_valid_rows(dataset, tmp_path, monkeypatch):
    from wheelsink import pipeline

    frames = [cv2.imread(str(p)) for p in sorted(dataset.glob("frame_*.png"))]

    def stream(inputs, camera=None, topic=None):
        for k, f in enumerate(frames[:3]):
            yield FrameItem(k, f"f{k}", f)
        raise KeyboardInterrupt

    monkeypatch.setattr(pipeline, "iter_frames", stream)
    out = tmp_path / "int.csv"
    code = main(["measure", str(dataset), "--config", str(dataset / "config.yaml"), "--out", str(out),
                 "--no-progress"])
    assert code == 130
    rows = _rows(out)
    assert len(rows) == 3 and all(r["status"] for r in rows)
    assert out.read_text().endswith("\n")


def test_measure_starts_without_heavy_imports(dataset, tmp_path):
    code = (
        "import sys\n"
        "from wheelsink.cli import main\n"
        f"main(['measure', {str(dataset)!r}, '--config', {str(dataset / 'config.yaml')!r}, "
        f"'--out', {str(tmp_path / 'c.csv')!r}, '--no-progress'])\n"
        "print(sorted(m for m in ('pybullet', 'casadi', 'filterpy', 'matplotlib') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_calibrate_from_rendered_board(tmp_path, capsys):
    from wheelsink.board import load_board, render_board, render_transform

    board_path = config_path("boards", "charuco_5x7.yaml")
    spec = load_board(board_path)
    img = render_board(spec, px_per_m=2000, margin_px=20)
    # board image px -> board metres -> view px (the board's placement), then an oblique camera
    T_img = render_transform(2000, 20)  # board metres -> board image px
    S = np.array([[spec.view_px_per_m, 0, spec.origin_view_px[0]], [0, spec.view_px_per_m, spec.origin_view_px[1]],
                  [0, 0, 1.0]])
    H_cam_to_view = np.array([[1.05, 0.08, -60.0], [-0.02, 1.12, -40.0], [1e-5, 9e-5, 1.0]])
    H_img_to_cam = np.linalg.inv(H_cam_to_view) @ S @ np.linalg.inv(T_img)
    cam = cv2.warpPerspective(img, H_img_to_cam, (1280, 960), flags=cv2.INTER_LINEAR, borderValue=255)
    cam = cv2.cvtColor(cam, cv2.COLOR_GRAY2BGR) if cam.ndim == 2 else cam
    cv2.imwrite(str(tmp_path / "board.png"), cam)
    out = tmp_path / "H.yaml"
    assert main(["calibrate", str(tmp_path / "board.png"), "--board", str(board_path), "--out", str(out)]) == 0
    assert "homography from" in capsys.readouterr().out
    H = np.array(yaml.safe_load(out.read_text())["camera"]["homography"]["matrix"])
    pts = np.array([[300.0, 250.0, 1], [600, 300, 1], [450, 500, 1]])
    a = pts @ H.T
    b = pts @ H_cam_to_view.T
    np.testing.assert_allclose(a[:, :2] / a[:, 2:], b[:, :2] / b[:, 2:], atol=0.3)
    assert main(["calibrate", str(tmp_path / "nothing.png"), "--board", str(board_path), "--out", str(out)]) == 2


@pytest.mark.slow
def test_bench_runs_and_prints_tables(capsys):
    assert main(["bench", "vision", "--frames", "4", "--accuracy-frames", "8"]) == 0
    text = capsys.readouterr().out
    assert "| camera frame | mode" in text and "tracking" in text and "algorithm 1" in text
    for method in ("wtb-wcp", "vse", "rim-intensity", "algorithm1"):
        assert f"| {method}" in text


@pytest.mark.slow
def test_demo_writes_its_outputs(tmp_path, capsys):
    import json

    assert main(["demo", "--out", str(tmp_path), "--frames", "14"]) == 0
    d = tmp_path / "demo"
    for name in ("measurements.csv", "sinkage.png", "summary.json", "frames/truth.csv"):
        assert (d / name).exists(), name
    s = json.loads((d / "summary.json").read_text())
    assert s["false_ok"] == 0
    assert s["mean_abs_sinkage_err_mm"] < 0.3


def test_a_failing_frame_is_a_row_not_a_crash(dataset, tmp_path, monkeypatch):
    from wheelsink import detector

    real = detector.Detector.measure
    calls = {"n": 0}

    def flaky(self, frame):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("simulated fault")
        return real(self, frame)

    monkeypatch.setattr(detector.Detector, "measure", flaky)
    out = tmp_path / "f.csv"
    assert main(["measure", str(dataset), "--config", str(dataset / "config.yaml"), "--out", str(out),
                 "--no-progress"]) == 0
    rows = _rows(out)
    assert len(rows) == 6
    assert rows[1]["status"] == "bad_frame" and "internal error: RuntimeError: simulated fault" in rows[1]["reason"]
    assert rows[2]["status"] != "bad_frame"


def test_sixteen_bit_images_are_read(dataset, tmp_path):
    frame = cv2.imread(str(sorted(dataset.glob("frame_*.png"))[2]))
    cv2.imwrite(str(tmp_path / "deep.png"), frame.astype(np.uint16) * 257)
    out = tmp_path / "d.csv"
    assert main(["measure", str(tmp_path / "deep.png"), "--config", str(dataset / "config.yaml"), "--out",
                 str(out), "--no-progress"]) == 0
    row8 = tmp_path / "e.csv"
    cv2.imwrite(str(tmp_path / "flat.png"), frame)
    main(["measure", str(tmp_path / "flat.png"), "--config", str(dataset / "config.yaml"), "--out", str(row8),
          "--no-progress"])
    assert _rows(out)[0]["sinkage_mm"] == _rows(row8)[0]["sinkage_mm"]


def test_unwritable_output_is_an_error_line(dataset, tmp_path, capsys):
    code = main(["measure", str(dataset), "--config", str(dataset / "config.yaml"), "--out", str(tmp_path),
                 "--no-progress"])
    assert code == 2
    assert str(tmp_path) in capsys.readouterr().err


def test_estimate_command_on_a_recorded_stream(tmp_path, capsys):
    import json

    from terramech import load_soil, load_wheel
    from terramech.probe_log import write_probe_log
    from terramech.stream import load_schedule, simulate_stream, slip_schedule

    soil = load_soil("lunar_nominal_ding2015")
    samples, truth = simulate_stream(soil, load_wheel("probe_wheel"), load_n=load_schedule(120, 60.0),
                                     slip=slip_schedule(120), seed=5)
    log = tmp_path / "log.csv"
    write_probe_log(log, samples)
    out = tmp_path / "est"
    assert main(["estimate", str(log), "--out", str(out), "--no-progress", "--solve-every", "10"]) == 0
    text = capsys.readouterr().out
    assert "120 samples" in text and "2-sigma interval" in text
    est = json.loads((out / "estimate.json").read_text())
    lo, hi = est["interval_2sigma"]["phi_deg"]
    assert lo - 1.0 <= math.degrees(float(soil.phi_rad)) <= hi + 1.0
    lo, hi = est["interval_2sigma"]["k_eq"]
    assert lo / 1.1 <= truth.pressure_modulus <= hi * 1.1
    rows = list(csv.DictReader(open(out / "history.csv")))
    assert len(rows) >= 10 and {"time_s", "k_eq", "phi_lo"} <= set(rows[0])
    assert (out / "convergence.png").stat().st_size > 10_000


def test_estimate_command_bad_input_exits_2(tmp_path, capsys):
    log = tmp_path / "m.csv"
    log.write_text("frame,status,sinkage_mm,entry_angle_deg,departure_angle_deg\n0,ok,1,2,3\n")
    assert main(["estimate", str(log)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "m.csv" in err and "load_n" in err
    assert main(["estimate", str(log), "--forces", str(tmp_path / "nope.csv")]) == 2
    assert "nope.csv" in capsys.readouterr().err
    good = tmp_path / "good.csv"
    good.write_text("frame,status,sinkage_mm,entry_angle_deg,departure_angle_deg,load_n,slip\n0,ok,10,30,5,40,0.2\n")
    assert main(["estimate", str(good), "--prior", "no_such_soil"]) == 2
    assert "no_such_soil" in capsys.readouterr().err
    assert main(["estimate", str(good), "--window", "0"]) == 2
    assert "--window" in capsys.readouterr().err


def test_assess_command_from_one_and_two_probe_widths(tmp_path, capsys):
    """estimate.json of two probes (53.3 and 106.6 mm) -> the reference rover's verdict, against the
    verdict from the true parameters; one estimate alone carries k_eq by the exponent prior."""
    import json

    from planner import PassabilityModel, load_rover
    from terramech import load_soil, load_wheel
    from terramech.probe_log import write_probe_log
    from terramech.stream import load_schedule, simulate_stream, slip_schedule

    soil = load_soil("wong2008_lete_sand")
    wide = tmp_path / "wide_wheel.yaml"
    wide.write_text("description: a second probe, twice as wide\ncitation: test\nradius_mm: 80\nwidth_mm: 106.6\n"
                    "width_source: test\n")
    outs = []
    for name, wheel in (("narrow", "probe_wheel"), ("wide", str(wide))):
        samples, _ = simulate_stream(soil, load_wheel(wheel), load_n=load_schedule(150, 60.0),
                                     slip=slip_schedule(150), seed=3)
        write_probe_log(tmp_path / f"{name}.csv", samples)
        out = tmp_path / name
        # one prior for both widths (the mixed default is weighted per log), so the fusion can
        # count it once
        assert main(["estimate", str(tmp_path / f"{name}.csv"), "--wheel", wheel, "--out", str(out), "--no-progress",
                     "--solve-every", "25", "--prior", "generic"]) == 0
        outs.append(out / "estimate.json")
    capsys.readouterr()
    truth = PassabilityModel(load_rover("reference_rover")).predict(soil, 0.0)
    assert abs(float(truth.margin)) > 0.1  # a case the verdict must get right
    code = main(["assess", str(outs[0]), str(outs[1]), "--json"])
    two = json.loads(capsys.readouterr().out)
    assert two["width_carry"].startswith("two probe widths") and "common prior counted once" in two["width_carry"]
    assert two["verdict"] == ("GO" if bool(truth.go) else "NO_GO")
    assert code == {"GO": 0, "NO_GO": 3, "UNKNOWN": 4}[two["verdict"]]
    main(["assess", str(outs[0]), "--json"])
    one = json.loads(capsys.readouterr().out)
    assert one["width_carry"].startswith("one probe width") and one["verdict"] in ("GO", "NO_GO", "UNKNOWN")
    # bad input: one line naming the file or argument, exit 2
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"width_m": 0.05, "values": {}}))
    for argv, needle in ((["assess", str(old)], "old.json"), (["assess", str(tmp_path / "none.json")], "none.json"),
                         (["assess", str(outs[0]), "--rover", "no_such_rover"], "no_such_rover"),
                         (["assess", str(outs[0]), str(outs[0])], "differ by at least 10 %")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and needle in err, err


def test_assess_averages_over_the_class_mixture_where_c_and_phi_are_the_priors(tmp_path, capsys):
    """A log without drawbar pull or torque (c and phi left to the prior): estimate --prior mix
    writes the class posteriors, and assess's P(go) is their weighted average, checked against
    assess on each component written as its own estimate file; never the wrong way on a clear
    NO_GO soil (the stream study's wrong-way case, true margin -1.5). --combine single reads the
    one estimate; --combine mixture on a file without a mixture, or a malformed block: exit 2."""
    import json

    from planner import PassabilityModel, load_rover

    _write_stream(tmp_path / "log.csv", soil="wong2008_sandy_loam_lll_15", n=200, seed=11,
                  drawbar_pull_n=math.nan, torque_nm=math.nan)
    out = tmp_path / "est"
    assert main(["estimate", str(tmp_path / "log.csv"), "--out", str(out), "--no-progress"]) == 0
    data = json.loads((out / "estimate.json").read_text())
    block = data["class_mixture"]
    assert block["segment"] == data["segment"] and block["samples"] == 200
    weights = [c["weight"] for c in block["components"]]
    assert abs(sum(weights) - 1.0) < 1e-9 and len(weights) >= 2
    capsys.readouterr()
    parts = []
    for k, comp in enumerate(block["components"]):
        one = tmp_path / f"component{k}.json"
        one.write_text(json.dumps(comp["estimate"]))
        main(["assess", str(one), "--rover", "probe_rover", "--json"])
        parts.append(json.loads(capsys.readouterr().out)["p_go"])
    code = main(["assess", str(out / "estimate.json"), "--rover", "probe_rover", "--json"])
    mixed = json.loads(capsys.readouterr().out)
    assert "class posteriors" in mixed["width_carry"]
    assert mixed["p_go"] == pytest.approx(float(np.dot(weights, parts)), abs=1e-9)
    truth = PassabilityModel(load_rover("probe_rover")).predict(tm_soil("wong2008_sandy_loam_lll_15"), 0.0)
    assert float(truth.margin) < -0.1 and mixed["verdict"] != "GO"
    assert code == {"NO_GO": 3, "UNKNOWN": 4}[mixed["verdict"]]
    main(["assess", str(out / "estimate.json"), "--rover", "probe_rover", "--json", "--combine", "single"])
    single = json.loads(capsys.readouterr().out)
    assert "class posteriors" not in single["width_carry"]
    bare = dict(data)
    del bare["class_mixture"]
    (tmp_path / "bare.json").write_text(json.dumps(bare))
    broken = dict(data, class_mixture={"segment": data["segment"], "components": [{"weight": "x"}]})
    (tmp_path / "broken.json").write_text(json.dumps(broken))
    for argv, needle in ((["assess", str(tmp_path / "bare.json"), "--combine", "mixture"], "no class mixture"),
                         (["assess", str(tmp_path / "broken.json")], "class_mixture.components[0]")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and needle in err, err


def tm_soil(name):
    from terramech import load_soil

    return load_soil(name)


def _write_stream(path, soil="lunar_nominal_ding2015", n=120, seed=5, **changes):
    import dataclasses

    from terramech import load_soil, load_wheel
    from terramech.probe_log import write_probe_log
    from terramech.stream import load_schedule, simulate_stream, slip_schedule

    samples, truth = simulate_stream(load_soil(soil), load_wheel("probe_wheel"), load_n=load_schedule(n, 60.0),
                                     slip=slip_schedule(n), seed=seed)
    if changes:
        samples = [dataclasses.replace(s, **changes) for s in samples]
    write_probe_log(path, samples)
    return samples, truth


def test_estimate_across_a_soil_change_gives_the_second_soils_verdict(tmp_path, capsys):
    """Firm HIT-LSS1, then soft DLR simulant in one log (before the offline chain ran the soil-change
    detector, the estimate kept the first soil and assess said GO, P(go) = 1.000, on the NO_GO soil)."""
    import dataclasses
    import json

    from planner import PassabilityModel, load_rover
    from terramech import load_soil, load_wheel
    from terramech.probe_log import write_probe_log
    from terramech.stream import load_schedule, simulate_stream, slip_schedule

    wheel = load_wheel("probe_wheel")
    log, truths, t0, x0 = [], [], 0.0, 0.0
    for i, name in enumerate(("hit_lss1_ding2015", "dlr_mars_simulant")):
        samples, truth = simulate_stream(load_soil(name), wheel, load_n=load_schedule(300, 60.0),
                                         slip=slip_schedule(300), seed=1 + i)
        log += [dataclasses.replace(s, time_s=t0 + s.time_s, x_m=x0 + 0.02 * k) for k, s in enumerate(samples)]
        t0, x0 = log[-1].time_s + 0.1, x0 + 0.02 * 300
        truths.append(truth)
    path = tmp_path / "crossing.csv"
    write_probe_log(path, log)
    out = tmp_path / "est"
    assert main(["estimate", str(path), "--out", str(out), "--no-progress"]) == 0
    assert "segment 1: t 30." in capsys.readouterr().out
    est = json.loads((out / "estimate.json").read_text())
    segs = est["segments"]
    assert [s["index"] for s in segs] == [0, 1] and est["segment"] == 1
    assert 30.0 <= segs[1]["start_time_s"] <= 31.0 and sum(s["samples"] for s in segs) == 600
    assert segs[0]["x_span_m"][0] == 0.0 and segs[1]["x_span_m"][1] == pytest.approx(log[-1].x_m)
    # the first soil's estimate speaks for the positions before the change's estimated start: up to
    # 3 samples (6 cm here) past the seam at 6 m, within the segment's own span
    own = segs[0]["estimate_x_span_m"]
    assert own[0] == 0.0 and own[1] <= min(6.0 + 3 * 0.02, segs[0]["x_span_m"][1])
    assert segs[1]["estimate_x_span_m"][1] == pytest.approx(log[-1].x_m)
    assert segs[1]["estimate"]["values"] == est["values"]  # the top level is the last segment's
    # near the second soil (k_eq 0.29 MN/m^(n+2)), far from the first (2.7): what this slice
    # fixes is which soil the estimate is of; its accuracy on DLR is the noise model's
    assert abs(math.log(est["values"]["k_eq"] / truths[1].pressure_modulus)) < math.log(1.5)
    assert segs[0]["estimate"]["values"]["k_eq"] > 5 * est["values"]["k_eq"]
    rows = _rows(out / "history.csv")
    assert {r["segment"] for r in rows} == {"0", "1"}
    assert (out / "convergence.png").stat().st_size > 10_000
    model = PassabilityModel(load_rover("probe_rover"))
    truth_verdicts = ["GO" if bool(model.predict(t.soil, 0.0).go) else "NO_GO" for t in truths]
    assert truth_verdicts == ["GO", "NO_GO"]
    for argv, expected in (([], truth_verdicts[1]), (["--segment", "1"], truth_verdicts[1]),
                           (["--segment", "0"], truth_verdicts[0])):
        code = main(["assess", str(out / "estimate.json"), "--rover", "probe_rover", "--json", *argv])
        answer = json.loads(capsys.readouterr().out)
        assert answer["verdict"] == expected and code == {"GO": 0, "NO_GO": 3, "UNKNOWN": 4}[expected], (argv, answer)
    assert main(["assess", str(out / "estimate.json"), "--segment", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "out of range" in err and "2 soil segments" in err


def test_estimate_noise_options(tmp_path, capsys):
    import json

    log = tmp_path / "log.csv"
    _write_stream(log)
    for argv, needle in ((["--force-noise-frac", "0"], "--force-noise-frac"),
                         (["--force-noise-frac", "nan"], "--force-noise-frac"),
                         (["--angle-noise-deg", "95"], "--angle-noise-deg"),
                         (["--slip-noise", "-1"], "--slip-noise"),
                         (["--sinkage-noise-mm", "inf"], "--sinkage-noise-mm"),
                         (["--force-floor-n", "0"], "--force-floor-n"),
                         (["--geometry-bias-share", "1"], "--geometry-bias-share")):
        assert main(["estimate", str(log), "--no-progress", *argv]) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and needle in err, (argv, err)
    # the options reach the estimator: with the noise taken as known, four times the force noise
    # widens the intervals; learned from the residuals (the default), the nominal level is only a
    # weak prior, and the stream's own 2 % noise sets the width either way (the generated log's
    # geometry errors are independent frame to frame: no camera bias to consider)
    widths = {}
    for fixed in (True, False):
        for frac in ("0.02", "0.08"):
            out = tmp_path / f"{frac}_{fixed}"
            argv = ["estimate", str(log), "--out", str(out), "--no-progress", "--force-noise-frac", frac,
                    "--geometry-bias-share", "0"]
            assert main(argv + (["--fixed-noise"] if fixed else [])) == 0
            widths[fixed, frac] = json.loads((out / "estimate.json").read_text())["std"]["phi_deg"]
    assert widths[True, "0.08"] > 1.5 * widths[True, "0.02"], widths
    assert abs(widths[False, "0.08"] / widths[False, "0.02"] - 1.0) < 0.3, widths


def test_estimate_no_usable_sample_exits_2_without_an_estimate(tmp_path, capsys):
    log = tmp_path / "log.csv"
    _write_stream(log, n=30, slip=1.5)
    out = tmp_path / "est"
    assert main(["estimate", str(log), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no estimate: 0 of 30 samples usable (slip_out_of_range 30)" in err
    assert not (out / "estimate.json").exists() and not (out / "history.csv").exists()


def test_estimate_rejected_counts_are_the_estimators(tmp_path, capsys):
    import dataclasses
    import json

    from terramech.probe_log import write_probe_log

    log = tmp_path / "log.csv"
    samples, _ = _write_stream(log, n=130)
    # a tail the last solve never sees: the wheel lifted (slip out of range), then the load lost
    samples = samples[:100] + [dataclasses.replace(s, slip=1.2) for s in samples[100:124]] + \
        [dataclasses.replace(s, load_n=float("nan")) for s in samples[124:]]
    write_probe_log(log, samples)
    out = tmp_path / "est"
    assert main(["estimate", str(log), "--out", str(out), "--no-progress"]) == 0
    rejected = json.loads((out / "estimate.json").read_text())["rejected"]
    assert rejected["slip_out_of_range"] == 24 and rejected["nonfinite_load"] == 6
    assert "130 samples, 100 usable" in capsys.readouterr().out


def test_estimate_forces_that_do_not_join(tmp_path, capsys):
    meas = tmp_path / "m.csv"
    meas.write_text("frame,status,sinkage_mm,entry_angle_deg,departure_angle_deg\n0,ok,10,30,5\n1,ok,10,30,5\n")
    forces = tmp_path / "f.csv"
    forces.write_text("frame,load_n,slip\n10,40,0.2\n11,40,0.2\n")
    assert main(["estimate", str(meas), "--forces", str(forces), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "f.csv" in err and "m.csv" in err and "join" in err


def test_estimate_unwritable_out_fails_before_the_work(tmp_path, capsys, monkeypatch):
    import terramech.offline

    log = tmp_path / "log.csv"
    _write_stream(log, n=20)
    monkeypatch.setattr(terramech.offline, "estimate_stream", lambda *a, **k: pytest.fail("ran before the check"))
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    assert main(["estimate", str(log), "--out", str(blocker / "sub"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a_file" in err and "--out" in err


def test_estimate_never_overwrites_its_input(tmp_path, capsys):
    folder = tmp_path / "run"
    folder.mkdir()
    log = folder / "log.csv"
    _write_stream(log, n=40)
    before = log.read_bytes()
    assert main(["estimate", str(log), "--out", str(folder), "--no-progress"]) == 0
    assert log.read_bytes() == before and (folder / "estimate.json").exists()
    named = folder / "history.csv"
    named.write_bytes(before)
    assert main(["estimate", str(named), "--out", str(folder), "--no-progress"]) == 2
    assert "would overwrite the input" in capsys.readouterr().err and named.read_bytes() == before


@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_estimate_interrupted_keeps_the_history(tmp_path, capsys, monkeypatch, how):
    import os
    import signal

    from terramech import segments

    log = tmp_path / "log.csv"
    _write_stream(log, n=120)
    push = segments.SegmentedEstimator.push
    calls = {"n": 0}

    def interrupted(self, sample):
        calls["n"] += 1
        if calls["n"] > 50:
            if how == "sigterm":  # kill PID: the handler main() installed turns it into the interrupt
                os.kill(os.getpid(), signal.SIGTERM)
                raise AssertionError("SIGTERM did not interrupt the command")
            raise KeyboardInterrupt
        return push(self, sample)

    before = signal.getsignal(signal.SIGTERM)
    monkeypatch.setattr(segments.SegmentedEstimator, "push", interrupted)
    out = tmp_path / "est"
    assert main(["estimate", str(log), "--out", str(out), "--no-progress", "--solve-every", "10"]) == 130
    err = capsys.readouterr().err
    rows = _rows(out / "history.csv")
    assert err.count("\n") == 1 and "interrupted after 50 of 120 samples" in err and f"keeps {len(rows)} rows" in err
    assert len(rows) >= 4 and float(rows[-1]["time_s"]) <= 5.0 and not (out / "estimate.json").exists()
    assert signal.getsignal(signal.SIGTERM) is before  # the command's handler does not outlive it
