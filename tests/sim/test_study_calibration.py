"""Calibration of studies (sim.study_report, sim.stream_study, the sweep's soil-change metrics):
coverage, binomial intervals, P(go) reliability and ECE on synthetic rows with known answers, the
stream generator's noise models against their definition, and a tiny stream study end to end."""
import math
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from scipy.stats import binomtest

from sim.study_report import (
    binomial_interval,
    breakdown,
    calibration_records,
    calibration_text,
    coverage_table,
    decision_stats,
    reliability,
    verdict_stats,
)
from sim.study_runner import _decision_metrics
from sim.sweep import StudyError, _seam_metrics, _Table, load_study, read_results
from wheelsink.cli import main

# -- binomial interval, reliability, ECE -------------------------------------------------------------

@pytest.mark.parametrize("k, n", [(0, 10), (10, 10), (27, 30), (285, 300), (1, 3)])
def test_binomial_interval_is_scipys_exact_interval(k, n):
    ci = binomtest(k, n).proportion_ci(0.95, method="exact")
    assert binomial_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-10)
    assert all(math.isnan(v) for v in binomial_interval(0, 0))


def test_reliability_by_hand():
    # bin 0: P 0.05 twice, one GO -> error 0.45; bin 9: P 0.95 and P 1.0 (the last bin holds 1.0),
    # both GO -> mean 0.975, error 0.025
    rel = reliability([0.05, 0.05, 0.95, 1.0], [0, 1, 1, 1])
    assert rel["count"][0] == 2 and rel["count"][9] == 2 and rel["count"].sum() == 4
    assert rel["max_error"] == pytest.approx(0.45)
    assert rel["ece"] == pytest.approx((2 * 0.45 + 2 * 0.025) / 4)
    assert math.isnan(rel["freq"][5])
    assert reliability([np.nan, 0.3], [1, 0])["n"] == 1  # NaN P(go) (no estimate) is left out
    # the worst bin holds 2 patches, 1 GO: Clopper-Pearson 0.013-0.987 holds its mean 0.05, and bin
    # 9's (2 of 2 GO: 0.158-1) holds 0.975: no bin is evidence of miscalibration
    assert rel["max_error_count"] == 2
    assert rel["max_error_ci"] == pytest.approx((0.0126, 0.9874), abs=1e-3)
    assert rel["inconsistent_bins"] == [] and rel["bins_used"] == 2


def test_calibrated_draws_give_ece_near_zero_and_a_shift_gives_the_shift():
    rng = np.random.default_rng(7)
    p = rng.uniform(0.0, 1.0, 20_000)
    y = rng.random(p.size) < p
    rel = reliability(p, y)
    # sampling error: about sqrt(p (1 - p) / 2000) ~ 0.01 per bin, ECE ~ 0.8 of that
    assert rel["ece"] < 0.02 and rel["max_error"] < 0.04
    # over-confident by +0.2 everywhere: P(go) reads 0.2 above the true frequency
    p_true = rng.uniform(0.0, 0.8, 20_000)
    y = rng.random(p_true.size) < p_true
    shifted = reliability(p_true + 0.2, y)
    assert shifted["ece"] == pytest.approx(0.2, abs=0.015)
    assert shifted["max_error"] == pytest.approx(0.2, abs=0.04)
    # with 2000 draws a bin, a 0.2 shift lies far outside every bin's frequency interval
    assert len(shifted["inconsistent_bins"]) == shifted["bins_used"] == 8  # P 0.2-1.0: bins 2-9
    assert len(rel["inconsistent_bins"]) <= 1


# -- coverage and verdicts from results rows (strings, as results.csv gives them) -----------------------

def _stream_row(i, soil, model, covered_k, covered_n, p_go, truth, margin, estimate):
    return {"status": "ok", "index": str(i), "soil": soil, "noise_model": model,
            "k_eq_err": "0.01", "k_eq_covered": covered_k, "k_eq_within_tol": "1", "k_eq_identified": "1",
            "n_err": "-0.02", "n_covered": covered_n, "n_within_tol": "0", "n_identified": "1",
            "bound_p_k_eq": "0.5", "verdict_estimate": estimate, "verdict_truth": truth, "p_go": str(p_go),
            "true_margin": str(margin), "clear_case": "1" if abs(margin) > 0.1 else "0"}


def test_coverage_and_verdicts_of_synthetic_streams():
    rows = []
    for i in range(40):  # k_eq covered in 36 of 40, n in 20 of 40 (all on the load noise model)
        model = "force" if i < 20 else "load"
        rows.append(_stream_row(i, "sand" if i % 2 else "clay", model, "1" if i >= 4 else "0",
                                "1" if model == "force" else "0", 0.0, "NO_GO", -1.5, "NO_GO"))
    rows[0].update(verdict_estimate="GO", p_go="0.99")                        # wrong way, clear
    rows[1].update(verdict_estimate="UNKNOWN", p_go="0.5")                    # unknown, clear
    rows[2].update(verdict_estimate="GO", verdict_truth="NO_GO", true_margin="-0.05", clear_case="0")  # not clear
    rows.append({"status": "failed", "index": "40"})
    recs = calibration_records(rows, "streams")
    assert len(recs) == 40
    table = {t["name"]: t for t in coverage_table(recs)}
    assert (table["k_eq"]["covered"], table["k_eq"]["n"]) == (36, 40)
    assert table["k_eq"]["ci"] == pytest.approx(binomial_interval(36, 40))
    assert (table["n"]["covered"], table["n"]["within_tol"]) == (20, 0)
    assert table["k_eq"]["bound_share"] == pytest.approx(0.5) and table["n"]["n_bound"] == 0
    assert table["n"]["median_abs_err"] == pytest.approx(0.02)
    v = verdict_stats(recs)
    assert (v["clear"], v["agree"], v["wrong_way"], v["unknown_clear"], v["wrong_way_all"]) == (39, 37, 1, 1, 2)
    by_model = {r["noise_model"]: r for r in breakdown(recs, "noise_model")}
    assert by_model["force"]["n"] == (20, 20) and by_model["load"]["n"] == (0, 20)
    text = calibration_text(rows, "streams")
    assert "k_eq" in text and "36/40 (90 %)" in text and "wrong-way verdicts on clear cases" in text


# -- the closed loop's soil-change metrics -----------------------------------------------------------

class _Model:
    """predict(soil).margin / .go from a table by soil name (the planner's interface)."""

    def __init__(self, margins):
        self.margins = margins

    def predict(self, soil, slope):
        m = self.margins[soil.name]
        return SimpleNamespace(margin=m, go=m >= 0.0)


def test_seam_metrics_on_synthetic_frames():
    patches = [{"soil": "hit_lss1_ding2015", "from_m": -0.4, "to_m": 0.1},
               {"soil": "shibly2005_dry_sand", "from_m": 0.1, "to_m": 0.2},
               {"soil": "shibly2005_dry_sand", "from_m": 0.2, "to_m": 1.0}]
    x = np.arange(60) * 0.005                       # frames 0-19 on patch 0, 20-39 patch 1, 40- patch 2
    segment = np.zeros(60, int)
    segment[23:] = 1                                # the new segment starts 3 frames after the seam
    segment[50:] = 2                                # and a spurious one later (same soil)
    p_go = np.full(60, 1.0)
    p_go[20:30] = np.nan                            # no estimate after the reset
    p_go[30:33] = 0.5                               # UNKNOWN
    p_go[33:] = 0.0                                 # NO_GO: the dry sand's verdict from frame 33 on
    frames = {"x_m": x.tolist(), "segment": segment.tolist(), "p_go": p_go.tolist()}
    model = _Model({"hit_lss1_ding2015": 0.15, "shibly2005_dry_sand": -1.5})
    out = _seam_metrics({"run": {"segments": 3}}, frames, {"soil_bin": {"patches": patches}}, model)
    assert out["p1.seam_delay_frames"] == 3 and out["p1.seam_found"] is True
    assert out["p1.travel_to_verdict_m"] == pytest.approx(x[33] - 0.1)
    assert "p2.seam_found" not in out               # same soil as before it: no seam
    assert (out["seams"], out["seams_found"], out["spurious_segments"]) == (1, 1, 1)
    assert out["p0.true_margin"] == 0.15 and out["p0.clear_case"] is True
    # a change that is never found: the patch stays in the first segment
    frames["segment"] = [0] * 60
    out = _seam_metrics({"run": {"segments": 1}}, frames, {"soil_bin": {"patches": patches}}, model)
    assert out["p1.seam_found"] is False and "p1.seam_delay_frames" not in out and out["spurious_segments"] == 0


def test_decision_metrics_on_synthetic_frames():
    # a GO soil, then a NO_GO one from x = 0.1 m, then more of it; wheel radius 0.1 m and a true
    # entry angle of 0.3 rad: the contact reaches 0.1 sin 0.3 = 2.955 cm ahead of the centre
    patches = [{"soil": "hit_lss1_ding2015", "from_m": -0.4, "to_m": 0.1},
               {"soil": "shibly2005_dry_sand", "from_m": 0.1, "to_m": 0.2},
               {"soil": "shibly2005_dry_sand", "from_m": 0.2, "to_m": 1.0}]
    x = np.arange(60) * 0.005
    p_go = np.full(60, 1.0)
    p_go[28:] = 0.0                                 # GO until frame 27 (x 13.5 cm), NO_GO from 14 cm
    frames = {"x_m": x.tolist(), "time_s": (np.arange(60) * 0.1).tolist(), "p_go": p_go.tolist(),
              "true_theta1_rad": [0.3] * 60}
    estimates = {"time_s": [1.0, 2.5, 3.9], "x_m": [0.05, 0.125, 0.195], "k_eq": [1100.0, 2500.0, 2050.0]}
    truth = {"hit_lss1_ding2015": {"k_eq": 1000.0}, "shibly2005_dry_sand": {"k_eq": 2000.0}}
    model = _Model({"hit_lss1_ding2015": 0.15, "shibly2005_dry_sand": -1.5})
    scenario = {"soil_bin": {"patches": patches}}
    out = _decision_metrics(frames, estimates, scenario, model, 0.1, truth)
    # GO frames past the seam by more than 2.955 cm: x = 13.0 and 13.5 cm (12.5 cm is within)
    assert out["p1.wrong_way_past_contact_frames"] == 2 and out["wrong_way_past_contact_frames"] == 2
    assert out["p0.wrong_way_past_contact_frames"] == 0 and out["p2.wrong_way_past_contact_frames"] == 0
    assert out["p1.decision_travel_m"] == pytest.approx(0.04)
    assert out["p0.decision_travel_m"] == 0.0 and out["p2.decision_travel_m"] == 0.0
    # k_eq by 15 s: patch 0 10 % off (its only estimate), patch 1's last one 2.5 %, patch 2 none
    assert out["p0.k_eq_err_at_15s"] == pytest.approx(0.1) and out["p0.k_eq_within_5pct_by_15s"] is False
    assert out["p1.k_eq_err_at_15s"] == pytest.approx(0.025) and out["p1.k_eq_within_5pct_by_15s"] is True
    assert "p2.k_eq_err_at_15s" not in out
    row = {"status": "ok", **{f"p{i}.soil": p["soil"] for i, p in enumerate(patches)},
           **_seam_metrics({"run": {"segments": 2}}, {**frames, "segment": [0] * 20 + [1] * 40}, scenario, model),
           **out}
    d = decision_stats([{k: str(v) for k, v in row.items()}])
    assert (d["patches"], d["wrong_way_frames"], d["wrong_way_patches"]) == (3, 2, 1)
    # clear cases crossed by >= 8 cm: patch 0 (from the first frame, 9.5 cm) and patch 2 (9.5 cm);
    # patch 1 spans 9.5 cm too: decided at 0, 4 and 0 cm
    assert d["clear_crossed"] == 3 and d["never_decided"] == 0
    assert d["median_travel_m"] == 0.0 and d["p95_travel_m"] == pytest.approx(0.04)
    assert (d["k_eq_within"], d["k_eq_cases"], d["k_eq_no_estimate"]) == (1, 2, 1)


def test_results_table_widens_for_new_parameter_columns(tmp_path):
    path = tmp_path / "results.csv"
    t = _Table(path, ["run_id", "p0.k_eq_est", "scenario"])
    t.append({"run_id": "a", "p0.k_eq_est": 1.0, "scenario": {"x": 1}})
    t.append({"run_id": "b", "p0.k_eq_est": 2.0, "p0.n1_est": 0.4, "scenario": {"x": 2}})
    t.close()
    rows = read_results(path)
    assert list(rows[0]) == ["run_id", "p0.k_eq_est", "p0.n1_est", "scenario"]
    assert [r["p0.n1_est"] for r in rows] == ["", "0.4"] and rows[0]["p0.k_eq_est"] == "1.0"
    kept = _Table(tmp_path / "kept.csv", ["run_id"], keep=("p0.k_eq_*",))
    kept.append({"run_id": "a", "p0.k_eq_est": 1.0, "p0.n1_est": 0.4})
    kept.close()
    assert list(read_results(tmp_path / "kept.csv")[0]) == ["run_id", "p0.k_eq_est"]


# -- the stream generator ----------------------------------------------------------------------------

def _truth(n=4000):
    import terramech as tm
    from sim.stream_study import stream_from_dict, stream_schedules
    from terramech.stream import StreamNoise, simulate_stream

    spec = stream_from_dict({"soil": "shibly2005_dry_sand", "samples": n, "outlier_frac": 0.0}, check_sinkage=False)
    soil, wheel = tm.load_soil(spec["soil"]), tm.load_wheel(spec["wheel"])
    load, slip = stream_schedules(spec, soil, wheel)
    _, truth = simulate_stream(soil, wheel, load_n=load, slip=slip, noise=StreamNoise(0, 0, 0, 0, 0), seed=0)
    return spec, truth


def test_noise_models_are_what_they_say():
    from sim.stream_study import noisy_samples

    spec, truth = _truth()
    R = float(truth.wheel.radius_m)
    for model, scale in (("force", 2.0), ("load", 0.5)):
        samples, outlier = noisy_samples(truth, {**spec, "noise_model": model, "noise_scale": scale},
                                         np.random.default_rng(1))
        assert not outlier.any()
        f = 0.02 * scale
        W, DP, T = truth.load_n, truth.drawbar_pull_n, truth.torque_nm
        dW = np.array([s.load_n for s in samples]) - W
        dDP = np.array([s.drawbar_pull_n for s in samples]) - DP
        dT = np.array([s.torque_nm for s in samples]) - T
        ref = (W, np.abs(DP), T) if model == "force" else (W, W, W * R)
        for d, r in zip((dW, dDP, dT), ref):
            assert np.std(d / r) == pytest.approx(f, rel=0.05)
        dz = np.array([s.sinkage_m for s in samples]) - truth.sinkage_m
        assert np.std(dz) == pytest.approx(0.3e-3 * scale, rel=0.05)
        assert samples[0].sinkage_std_m == pytest.approx(0.3e-3 * scale)
        # the slip noise follows noise_scale, or slip_noise_scale where set (the geometry does not)
        for slip_scale in (None, 4.0):
            samples, _ = noisy_samples(truth, {**spec, "noise_model": model, "noise_scale": scale,
                                               "slip_noise_scale": slip_scale}, np.random.default_rng(1))
            ds = np.array([s.slip for s in samples]) - truth.slip
            assert np.std(ds) == pytest.approx(0.005 * (scale if slip_scale is None else slip_scale), rel=0.06)
            dz = np.array([s.sinkage_m for s in samples]) - truth.sinkage_m
            assert np.std(dz) == pytest.approx(0.3e-3 * scale, rel=0.05)
    # without forces and theta2: NaN; absent vision 1-sigma: NaN
    samples, _ = noisy_samples(truth, {**spec, "forces": False, "theta2": False, "vision_std": "absent"},
                               np.random.default_rng(1))
    assert math.isnan(samples[0].drawbar_pull_n) and math.isnan(samples[0].torque_nm)
    assert math.isnan(samples[0].theta2_rad) and math.isnan(samples[0].sinkage_std_m)


def test_baseline_load_sinks_the_wheel_as_stated():
    import terramech as tm
    from sim.stream_study import BASELINE_SINKAGE_FRAC, baseline_load_n

    wheel = tm.load_wheel("probe_wheel")
    for name in ("shibly2005_dry_sand", "mars_simulant_zhou2023", "wong2008_heavy_clay_wes"):
        soil = tm.load_soil(name)
        sol = tm.solve_load(load_n=baseline_load_n(soil, wheel), slip=0.2, soil=soil, wheel=wheel,
                            theta2_rad=None, rebound_height_ratio=0.2)  # the inverse solver: a second method
        assert float(sol.sinkage_m) / float(wheel.radius_m) == pytest.approx(BASELINE_SINKAGE_FRAC, rel=1e-6)


# -- stream studies: validation and a tiny one end to end -----------------------------------------------

def _study(tmp_path, stream=None, axes=None, runs=3, name="s.yaml", **top):
    data = {"name": "tiny", "kind": "streams", "seed": 11, "stream": stream or {},
            "sweep": {"mode": "random", "runs": runs, "axes": axes or {"noise_model": ["force", "load"]}}, **top}
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.parametrize("stream, axes, top, expect", [
    ({"noise": 1}, None, {}, "key 'stream.noise': unknown stream key"),
    (None, {"noise_modle": ["force"]}, {}, "unknown axis: 'noise_modle' is not a stream key"),
    (None, {"noise_model": ["gaussian"]}, {}, "noise_model"),
    (None, {"soil": ["no_such_soil"]}, {}, "unknown soil 'no_such_soil'"),
    ({"load_factor": 40.0}, None, {}, "key 'load_factor'"),
    ({"slip_low": 0.3, "slip_high": 0.2}, None, {}, "slip_high"),
    (None, None, {"scenario": "default"}, "key 'scenario': is a key of closed_loop studies"),
    (None, None, {"kind": "stream"}, "key 'kind': expected one of closed_loop, streams"),
    ({"verdict": "average"}, None, {}, "key 'verdict': expected cli, estimate or class_average"),
    ({"verdict": "class_average", "prior": "auto"}, None, {}, "key 'verdict': class_average needs prior: mix"),
])
def test_bad_stream_studies_fail_before_any_run(tmp_path, capsys, stream, axes, top, expect):
    path = _study(tmp_path, stream, axes, **top)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(path) in err and expect in err, err
    assert not (tmp_path / "out" / "results.csv").exists()


def test_stream_study_is_seeded_and_keeps_its_ids(tmp_path):
    axes = {"noise_scale": {"loguniform": [0.5, 3.0]}, "soil": ["shibly2005_dry_sand", "hit_lss1_ding2015"]}
    a = load_study(_study(tmp_path, None, axes, runs=4))
    b = load_study(_study(tmp_path, None, axes, runs=4, name="again.yaml"))
    assert [r.run_id for r in a.runs] == [r.run_id for r in b.runs] and len({r.seed for r in a.runs}) == 4
    assert all(r.kind == "streams" and r.scenario["noise_scale"] == r.params["noise_scale"] for r in a.runs)
    assert "k_eq_covered" in a.columns and "stream" in a.columns and "scenario" not in a.columns
    with pytest.raises(StudyError, match="'p0.k_eq_est' matches no metric"):
        load_study(_study(tmp_path, None, axes, metrics=["p0.k_eq_est"], name="m.yaml"))


@pytest.mark.slow
def test_a_tiny_stream_study_end_to_end(tmp_path, capsys):
    path = _study(tmp_path, {"samples": 30, "soil": "shibly2005_dry_sand"},
                  {"noise_model": ["force", "load"], "forces": [True, False]}, runs=3)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "calibration over 3 streams" in printed and "P(go) reliability: ECE" in printed
    rows = read_results(out / "results.csv")
    assert len(rows) == 3 and all(r["status"] == "ok" for r in rows)
    for r in rows:
        spec = yaml.safe_load(r["stream"])
        assert r["noise_model"] == spec["noise_model"] and r["soil"] == "shibly2005_dry_sand"
        assert float(r["k_eq_true"]) == pytest.approx(1.5403e6, rel=1e-3)  # kc / b + kphi at b = 53.3 mm
        assert r["verdict_truth"] == "NO_GO" and float(r["true_margin"]) < -0.1 and r["clear_case"] == "1"
        assert r["k_eq_covered"] in ("0", "1") and r["phi_deg_true"] and 0.0 <= float(r["gated_share"]) <= 1.0
        assert r["param.forces"] == str(int(spec["forces"])) and math.isfinite(float(r["c_est"]))
        assert 0.0 < float(r["bound_p_k_eq"]) < 1.0
    html = (out / "report.html").read_text()
    for title in ("Coverage of the 2-sigma intervals", "P(go) reliability diagram", "Coverage per soil",
                  "Coverage per noise model", "Estimation error against the noise scale"):
        assert title in html
    assert html.count("<img src='data:image/png;base64,") == 4
    # a rerun runs nothing and scores the same rows
    assert main(["sweep", str(path), "--out", str(out), "--no-progress"]) == 0
    assert "3 already finished, 0 run" in capsys.readouterr().out


# -- the two calibration studies (configs/studies) ----------------------------------------------------

def test_the_calibration_studies_load_and_span_what_they_must():
    from pathlib import Path

    import terramech as tm
    from planner import PassabilityModel, load_rover

    root = Path(__file__).resolve().parents[2] / "configs" / "studies"
    streams = load_study(root / "streams.yaml")
    assert streams.kind == "streams" and len(streams.runs) >= 300
    specs = [r.scenario for r in streams.runs]
    assert {s["soil"] for s in specs} == set(tm.list_soils())  # every library soil, n1 > 0 and snow included
    assert {s["noise_model"] for s in specs} == {"force", "load"} and {s["forces"] for s in specs} == {True, False}
    scale = np.array([s["noise_scale"] for s in specs])
    assert scale.min() >= 0.5 and scale.max() <= 3.0 and scale.min() < 0.6 and scale.max() > 2.5
    assert max(s["slip_high"] for s in specs) > 0.55 and min(s["slip_high"] for s in specs) < 0.25
    assert all(0.0 <= s["outlier_frac"] <= 0.1 and 0.5 <= s["load_factor"] <= 1.5 for s in specs)

    loop = load_study(root / "closed_loop.yaml")
    assert loop.kind == "closed_loop" and len(loop.runs) >= 40 and len({r.seed for r in loop.runs}) == len(loop.runs)
    model = PassabilityModel(load_rover(loop.rover))
    go = {name: bool(model.predict(tm.load_soil(name)).go) for name in tm.list_soils()}
    soils = [p["soil"] for r in loop.runs for p in r.scenario["soil_bin"]["patches"]]
    assert sum(go[s] for s in soils) >= len(soils) / 3  # at least a third of the patches GO
    cams = np.array([[r.scenario["camera"][k] for k in ("elevation_deg", "azimuth_deg", "distance_m", "roll_deg")]
                     for r in loop.runs])
    assert np.all(cams.min(axis=0) >= [15, -10, 0.25, -3]) and np.all(cams.max(axis=0) <= [35, 10, 0.40, 3])


def test_a_setting_changes_every_run_and_keeps_the_draws(tmp_path, capsys):
    """``wheelsink sweep --set``: the same study with one choice changed, every drawn run otherwise equal."""
    from pathlib import Path

    from sim.study import parse_setting

    path = Path(__file__).resolve().parents[2] / "configs" / "studies" / "closed_loop.yaml"
    base = load_study(path)
    changed = load_study(path, dict([parse_setting("drive.excitation=optimal_until_resolved")]))
    assert [r.params for r in changed.runs] == [r.params for r in base.runs]
    assert {r.scenario["drive"]["excitation"] for r in changed.runs} == {"optimal_until_resolved"}
    assert {r.scenario["drive"]["excitation"] for r in base.runs} == {"until_resolved"}
    assert parse_setting("samples=120") == ("samples", 120)
    with pytest.raises(StudyError, match="expected KEY=VALUE"):
        parse_setting("drive.excitation")
    # a value the scenario refuses fails before any run, one line naming the key
    assert main(["sweep", str(path), "--set", "drive.excitation=sometimes", "--out", str(tmp_path)]) == 2
    msg = capsys.readouterr().err.strip()
    assert "excitation" in msg and "\n" not in msg and not (tmp_path / "results.csv").exists()
