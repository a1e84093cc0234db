"""Probe log files: the 1-sigma columns, read / write round trip, and forces that do not join."""
import csv
import math

import numpy as np
import pytest

import terramech as tm
from terramech.probe_log import LIMB_STD_COLUMNS, ProbeLogError, read_probe_log, write_probe_log
from terramech.stream import ProbeSample, StreamNoise, load_schedule, simulate_stream, slip_schedule

FIELDS = [f for f in ProbeSample.__dataclass_fields__ if f != "status"]


def _stream(wheel, **noise):
    samples, _ = simulate_stream(tm.load_soil("shibly2005_sandy_loam"), wheel, load_n=load_schedule(60, 40.0),
                                 slip=slip_schedule(60), noise=StreamNoise(dropout_runs=1, dropout_length=5, **noise),
                                 seed=2)
    return samples


def test_round_trip_keeps_every_field(tmp_path, probe_wheel):
    samples = _stream(probe_wheel, force_model="load", write_limb_std=True)
    # a sample with some 1-sigmas missing (NaN), a position and a thin-strip bias
    samples[3] = ProbeSample(**{**{f: getattr(samples[3], f) for f in ProbeSample.__dataclass_fields__},
                                "torque_std_nm": math.nan, "x_m": 0.25, "sinkage_bias_m": 1.5e-4})
    path = tmp_path / "log.csv"
    write_probe_log(path, samples)
    with open(path, newline="") as fh:
        header = next(csv.reader(fh))
    assert set(LIMB_STD_COLUMNS) <= set(header)
    back = read_probe_log(path)
    assert len(back) == len(samples)
    assert [s.status for s in back] == [s.status for s in samples]
    for f in FIELDS:
        a = np.array([getattr(s, f) for s in samples])
        b = np.array([getattr(s, f) for s in back])
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=0, equal_nan=True, err_msg=f)
    assert math.isnan(back[3].torque_std_nm) and back[3].x_m == 0.25
    assert back[3].sinkage_bias_m == pytest.approx(1.5e-4, rel=1e-12) and math.isnan(back[2].sinkage_bias_m)
    assert np.all(np.isfinite([s.load_std_n for s in back])) and back[0].slip_std == 0.005


def test_std_columns_come_from_the_forces_file(tmp_path, probe_wheel):
    samples = _stream(probe_wheel, write_limb_std=True)
    both = tmp_path / "both.csv"
    write_probe_log(both, samples)
    with open(both, newline="") as fh:
        rows = list(csv.DictReader(fh))
    geometry = ["frame", "status", "sinkage_mm", "entry_angle_deg", "departure_angle_deg"]
    limb = ["frame", "load_n", "slip", "drawbar_pull_n", "torque_nm", *LIMB_STD_COLUMNS]
    for name, cols in (("meas.csv", geometry), ("forces.csv", limb)):
        with open(tmp_path / name, "w", newline="") as fh:
            w = csv.DictWriter(fh, cols, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
    back = read_probe_log(tmp_path / "meas.csv", tmp_path / "forces.csv")
    np.testing.assert_allclose([s.load_std_n for s in back], [s.load_std_n for s in samples], rtol=1e-12)
    np.testing.assert_allclose([s.drawbar_pull_std_n for s in back], [s.drawbar_pull_std_n for s in samples],
                               rtol=1e-12, equal_nan=True)
    assert all(math.isnan(s.sinkage_std_m) for s in back)  # not in this measurements file


def _write(path, header, rows):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


MEAS_HEADER = ["frame", "status", "sinkage_mm", "entry_angle_deg", "departure_angle_deg"]


def test_forces_that_join_no_measurement_name_both_files(tmp_path):
    meas, forces = tmp_path / "meas.csv", tmp_path / "forces.csv"
    _write(meas, MEAS_HEADER, [[i, "ok", 10.0, 30.0, 10.0] for i in range(5)])
    _write(forces, ["frame", "load_n", "slip"], [[i + 100, 40.0, 0.2] for i in range(5)])
    with pytest.raises(ProbeLogError) as info:
        read_probe_log(meas, forces)
    assert str(forces) in str(info.value) and str(meas) in str(info.value)
    assert "\n" not in str(info.value)
    # an empty forces file joins nothing either
    _write(forces, ["frame", "load_n", "slip"], [])
    with pytest.raises(ProbeLogError, match="no row joins"):
        read_probe_log(meas, forces)


def test_a_partial_join_is_not_an_error(tmp_path):
    meas, forces = tmp_path / "meas.csv", tmp_path / "forces.csv"
    _write(meas, MEAS_HEADER, [[i, "ok", 10.0, 30.0, 10.0] for i in range(5)])
    _write(forces, ["frame", "load_n", "slip", "load_std_n"], [[i, 40.0, 0.2, 0.8] for i in range(3)])
    back = read_probe_log(meas, forces)
    assert [s.load_n for s in back[:3]] == [40.0] * 3 and all(math.isnan(s.load_n) for s in back[3:])
    assert back[0].load_std_n == 0.8 and math.isnan(back[4].load_std_n)
    assert math.isnan(back[0].torque_std_nm)  # column absent: the consumer's default


def test_the_cli_exits_2_on_forces_that_do_not_join(tmp_path, capsys):
    from wheelsink.cli import main

    meas, forces = tmp_path / "meas.csv", tmp_path / "forces.csv"
    _write(meas, MEAS_HEADER, [[i, "ok", 10.0, 30.0, 10.0] for i in range(5)])
    _write(forces, ["frame", "load_n", "slip"], [[i + 100, 40.0, 0.2] for i in range(5)])
    assert main(["estimate", str(meas), "--forces", str(forces), "--out", str(tmp_path / "est")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "forces.csv" in err and "meas.csv" in err
    assert not (tmp_path / "est" / "estimate.json").exists()


def test_braking_slips_round_trip(tmp_path, probe_wheel):
    """Skid samples (s = omega R / v - 1 < 0) are read as written: the range is the consumer's."""
    driving, _ = simulate_stream(tm.load_soil("shibly2005_sandy_loam"), probe_wheel, load_n=load_schedule(20, 40.0),
                                 slip=slip_schedule(20), seed=3)
    # (simulate_stream checks its own slip range, the driving branch: the log is the subject here)
    samples = [ProbeSample(**{**{f: getattr(s, f) for f in ProbeSample.__dataclass_fields__}, "slip": -s.slip,
                              "drawbar_pull_n": -abs(s.drawbar_pull_n)}) for s in driving]
    assert min(s.slip for s in samples) < -0.1
    path = tmp_path / "skid.csv"
    write_probe_log(path, samples)
    back = read_probe_log(path)
    np.testing.assert_allclose([s.slip for s in back], [s.slip for s in samples], rtol=1e-12, atol=0)
    np.testing.assert_allclose([s.drawbar_pull_n for s in back], [s.drawbar_pull_n for s in samples], rtol=1e-12,
                               atol=0, equal_nan=True)
