"""Estimates per soil segment: filter -> own-rut gate -> change detector -> estimator restarted
at each change, against streams generated from two known soils with a known seam."""
import dataclasses
import math

import pytest

from terramech import load_soil, load_wheel
from terramech.estimate import SoilPrior
from terramech.offline import estimate_stream
from terramech.segments import SegmentedEstimator, SoilChangeDetector
from terramech.stream import load_schedule, simulate_stream, slip_schedule

FIRM, SOFT = "hit_lss1_ding2015", "dlr_mars_simulant"


def two_soil_stream(n_each=300, seed=1, dx_m=0.02, with_x=True):
    """FIRM for n_each samples, then SOFT, times and positions continued across the seam."""
    wheel = load_wheel("probe_wheel")
    out, truths, seams = [], [], []
    t0 = x0 = 0.0
    for i, name in enumerate((FIRM, SOFT)):
        samples, truth = simulate_stream(load_soil(name), wheel, load_n=load_schedule(n_each, 60.0),
                                         slip=slip_schedule(n_each), seed=seed + i)
        seams.append(t0)
        for k, s in enumerate(samples):
            out.append(dataclasses.replace(s, time_s=t0 + s.time_s, x_m=x0 + dx_m * k if with_x else math.nan))
        t0 = out[-1].time_s + 0.1
        x0 = x0 + dx_m * n_each
        truths.append(truth)
    return out, truths, seams[1]


@pytest.fixture(scope="module")
def crossing():
    samples, truths, seam_s = two_soil_stream()
    wheel = load_wheel("probe_wheel")
    seg = SegmentedEstimator(wheel, SoilPrior.generic("sand"), window=100, solve_every=10)
    steps = [seg.push(s) for s in samples]
    seg.close()
    return samples, truths, seam_s, seg, steps


def test_a_soil_change_makes_a_second_segment_near_the_seam(crossing):
    samples, truths, seam_s, seg, steps = crossing
    segments = seg.segments
    assert [s.index for s in segments] == [0, 1]
    assert sum(s.samples for s in segments) == len(samples)
    # found within 10 frames (1 s at 10 Hz) after the true seam, never before it
    assert seam_s <= segments[1].start_time_s <= seam_s + 1.0
    new = [k for k, st in enumerate(steps) if st.new_segment]
    assert len(new) == 1 and samples[new[0]].time_s == segments[1].start_time_s
    assert all(st.segment == (0 if k < new[0] else 1) for k, st in enumerate(steps))
    assert segments[0].start_time_s == samples[0].time_s and segments[1].end_time_s == samples[-1].time_s
    assert segments[0].x_min_m == 0.0 and segments[1].x_max_m == pytest.approx(samples[-1].x_m)
    assert segments[0].x_span_m[1] < segments[1].x_span_m[0]


def test_each_segment_estimates_its_own_soil(crossing):
    _, truths, _, seg, _ = crossing
    for segment, truth in zip(seg.segments, truths):
        est = segment.estimate
        assert est.success and est.samples_used >= 50
        k_true = truth.pressure_modulus
        assert abs(est.value("k_eq") / k_true - 1.0) < 0.3, (segment.index, est.value("k_eq"), k_true)
        assert abs(math.degrees(est.value("phi") - truth.soil.phi_rad)) < 2.0
    # the two soils differ by an order of magnitude in k_eq: the second segment is not the first
    k0, k1 = (s.estimate.value("k_eq") for s in seg.segments)
    assert k0 > 4.0 * k1


def test_one_soil_gives_one_segment_and_no_split_when_disabled():
    wheel = load_wheel("probe_wheel")
    samples, _ = simulate_stream(load_soil("wong2008_lete_sand"), wheel, load_n=load_schedule(300, 150.0),
                                 slip=slip_schedule(300), seed=4)
    seg = SegmentedEstimator(wheel, window=100, solve_every=20)
    for s in samples:
        seg.push(s)
    assert len(seg.segments) == 1 and math.isnan(seg.segments[0].x_min_m) and seg.segments[0].x_span_m is None
    crossing, _, _ = two_soil_stream(n_each=150)
    off = SegmentedEstimator(wheel, window=100, solve_every=20, detect_changes=False)
    for s in crossing:
        off.push(s)
    assert len(off.segments) == 1 and off.segments[0].samples == len(crossing)


def test_segment_rejects_are_the_estimators_own_counts():
    # 23 samples with an impossible slip after the last solve: the last solve's estimate cannot
    # count them, the segment (and the offline result) must
    wheel = load_wheel("probe_wheel")
    samples, _ = simulate_stream(load_soil("shibly2005_dry_sand"), wheel, load_n=load_schedule(123, 60.0),
                                 slip=slip_schedule(123), seed=2)
    bad = [dataclasses.replace(s, slip=1.5) for s in samples[100:]]
    nan_load = [dataclasses.replace(samples[10], load_n=math.nan)]
    stream = samples[:10] + nan_load + samples[11:100] + bad
    assert len(bad) == 23
    result = estimate_stream(stream, wheel, window=100, solve_every=10)
    rejected = result.estimate.rejected
    assert rejected["slip_out_of_range"] == 23 and rejected["nonfinite_load"] == 1
    assert result.segments[-1].rejected == rejected and result.usable == len(stream) - 24
    assert result.rejected == {"slip_out_of_range": 23, "nonfinite_load": 1}


def test_detector_needs_a_trusted_estimate():
    # no estimate, or one on too few samples, never flags (and holds no run)
    wheel = load_wheel("probe_wheel")
    det = SoilChangeDetector(wheel, min_samples=30)
    samples, _, _ = two_soil_stream(n_each=20)
    seg = SegmentedEstimator(wheel, window=50, solve_every=5)
    for s in samples:
        step = seg.push(s)
        assert not det.update(None, step.record)
    assert len(seg.segments) == 1  # 20 samples of the first soil never reach min_samples


def test_offline_schedule_finds_a_change_inside_the_first_window():
    # a first soil of 70 samples, shorter than the 100-sample window: solving only once per window,
    # the detector would have no trusted estimate before the seam
    samples, _, seam_s = two_soil_stream(n_each=70)
    wheel = load_wheel("probe_wheel")
    samples += two_soil_stream(n_each=150)[0][150:]  # more of the second soil, times continued below
    samples = [dataclasses.replace(s, time_s=0.1 * k, x_m=0.02 * k) for k, s in enumerate(samples)]
    result = estimate_stream(samples, wheel, window=100)
    assert len(result.segments) == 2
    assert 7.0 <= result.segments[1].start_time_s <= 8.0
