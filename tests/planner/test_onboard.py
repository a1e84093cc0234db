"""The onboard chain: what it gives per frame against the same stages run one by one."""
import dataclasses
import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from planner import ForceSetpoint, PassabilityModel, PlannerError, SetpointConfig, load_rover
from planner.onboard import (
    LOADED_CONTACT_FRAC,
    MIN_ASSESS_SAMPLES,
    STALE_AFTER_FRAMES,
    STALE_AFTER_M,
    STALE_BLIND_M,
    LimbSample,
    OnboardChain,
    unknown_assessment,
)
from planner.passability import SUSPECT_NOISE_SCALE, suspect_reasons
from terramech import load_soil, load_wheel
from terramech.estimate import MeasurementNoise, SoilPrior
from terramech.segments import SHRINK_RUN, SegmentedEstimator
from terramech.stream import ProbeSample, load_schedule, simulate_stream, slip_schedule

WHEEL = load_wheel("probe_wheel")


@pytest.fixture(scope="module")
def stream():
    samples, truth = simulate_stream(load_soil("shibly2005_dry_sand"), WHEEL, load_n=load_schedule(120, 60.0),
                                     slip=slip_schedule(120), seed=6)
    return [dataclasses.replace(s, x_m=0.01 * k) for k, s in enumerate(samples)], truth


def _split(sample):
    """A sample as wheelsink's Measurement attributes and the limb's LimbSample."""
    m = SimpleNamespace(status=sample.status, sinkage_m=sample.sinkage_m, entry_angle_rad=sample.theta1_rad,
                        departure_angle_rad=sample.theta2_rad, sinkage_std_m=sample.sinkage_std_m,
                        entry_angle_std_rad=sample.theta1_std_rad, departure_angle_std_rad=sample.theta2_std_rad)
    limb = LimbSample(time_s=sample.time_s, load_n=sample.load_n, slip=sample.slip,
                      drawbar_pull_n=sample.drawbar_pull_n, torque_nm=sample.torque_nm, x_m=sample.x_m)
    return m, limb


class _Detector:
    """Duck-typed vision stage: a 'frame' is an index into prepared measurements."""

    def __init__(self, measurements):
        self.measurements = measurements

    def measure(self, frame):
        return self.measurements[frame]


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def test_importable_without_pybullet_opencv_or_wheelsink():
    code = ("import sys; from planner import OnboardChain, LimbSample; from terramech import load_wheel; "
            "c = OnboardChain(load_wheel('probe_wheel')); "
            "c.step(LimbSample(0.0, 40.0, 0.2), measurement=type('M', (), dict(status='ok', sinkage_m=0.01, "
            "entry_angle_rad=0.5, departure_angle_rad=0.1))()); "
            "bad = [m for m in ('pybullet', 'cv2', 'wheelsink', 'sim') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_chain_equals_the_stages_run_one_by_one(stream):
    samples, _ = stream
    noise = MeasurementNoise(fuse_sinkage=False)
    ref = SegmentedEstimator(WHEEL, SoilPrior.generic("sand"), noise=noise, window=50, solve_every=5)
    expected = [ref.push(s) for s in samples]
    measurements = [_split(s)[0] for s in samples]
    chain = OnboardChain(WHEEL, noise=noise, window=50, solve_every=5, detector=_Detector(measurements))
    joined = OnboardChain(WHEEL, noise=noise, window=50, solve_every=5)
    for k, (s, e) in enumerate(zip(samples, expected)):
        step = chain.step(_split(s)[1], frame=k)
        assert step.measurement is measurements[k]
        # the join rebuilds the sample field for field (NaN where both have NaN: not unequal)
        assert all(_same(getattr(step.sample, f), getattr(s, f)) for f in ProbeSample.__dataclass_fields__)
        direct = joined.step(s)  # a joined log row goes in as it is
        for got in (step, direct):
            assert got.own_rut == e.own_rut and got.segment == e.segment and got.solved == e.solved
            if e.estimate is None:
                assert got.estimate is None
            else:
                np.testing.assert_array_equal(got.estimate.est_values, e.estimate.est_values)
        assert step.assessment is None and step.command is None and math.isnan(step.p_go)
    assert [s.samples for s in chain.segments] == [s.samples for s in ref.segments]


def test_assessment_cadence_and_setpoint_inputs(stream):
    samples, _ = stream
    rover = load_rover("probe_rover")
    config = SetpointConfig(probe_sinkage_limit_m=0.55 * float(WHEEL.radius_m))

    def setpoint():
        return ForceSetpoint.for_rover(rover, float(WHEEL.radius_m), float(WHEEL.width_m), config,
                                       initial_force_n=60.0)

    chain = OnboardChain(WHEEL, window=50, solve_every=5, model=PassabilityModel(rover), setpoint=setpoint(),
                         assess_every=4)
    replay = setpoint()  # the setpoint fed by hand what the chain should feed it
    previous = None
    first = None
    for k, s in enumerate(samples):
        m, limb = _split(s)
        step = chain.step(limb, measurement=m)
        est = step.estimate
        if step.stale:  # the standing assessment relabelled UNKNOWN (a new one may be made meanwhile)
            previous = "stale"
        elif step.assessment is not previous:
            # a new assessment only on the cadence and from an estimate on enough samples
            assert previous == "stale" or (k % 4 == 0 and est.samples_used >= MIN_ASSESS_SAMPLES)
            first = k if first is None else first
            previous = step.assessment
        if step.assessment is not None:
            assert _same(step.p_go, float(step.assessment.p_go))
        # the guard reads the frame's own entry angle; without one the filter's below the guard's start
        R = float(WHEEL.radius_m)
        z_start = config.guard_start_frac * config.probe_sinkage_limit_m
        th1 = s.theta1_rad if s.status == "ok" else step.record.theta1_rad
        z = R * (1 - math.cos(th1)) if 0.0 < th1 < math.pi / 2 else math.nan
        if s.status != "ok" and not z < z_start:
            z = math.nan
        trusted = est if est is not None and est.samples_used >= MIN_ASSESS_SAMPLES else None
        cmd = replay.update(s.time_s, probe_sinkage_m=z, estimate=trusted, assessment=step.assessment,
                            load_n=s.load_n)
        assert (step.command.force_n, step.command.mode) == (cmd.force_n, cmd.mode)
    assert first is not None and first <= 40


def _lost(sample, status="no_boundary"):
    """The sample with the frame lost: no geometry, the limb's readings as they were."""
    return dataclasses.replace(sample, status=status, sinkage_m=math.nan, theta1_rad=math.nan,
                               theta2_rad=math.nan)


@pytest.mark.parametrize("positions, gap", [(True, "mixed"), (False, "mixed"), (True, "blind"), (False, "blind"),
                                            (True, "opens_measured")])
def test_assessment_is_unknown_past_what_the_estimate_has_seen(stream, positions, gap):
    """Frames the estimator cannot take: stale past 7 cm (20 frames without positions); where the
    camera measured none of them at all (``blind``), past STALE_BLIND_M = 2 cm already. The
    ``mixed`` gap is of measured frames the estimator rejects (their load reading NaN); the
    ``opens_measured`` one starts with such a frame and goes blind: stale 2 cm after it."""
    samples, _ = stream
    head = [s if positions else dataclasses.replace(s, x_m=math.nan) for s in samples[:50]]
    model = PassabilityModel(load_rover("probe_rover"))
    chain = OnboardChain(WHEEL, window=50, solve_every=5, model=model, assess_every=1)
    for s in head:
        step = chain.step(s)
    assert step.accepted and not step.stale and step.assessment is not None
    decided = step.assessment
    x0 = head[-1].x_m
    # frames the vision lost, the probe moving on 9.5 mm a frame
    assert (STALE_AFTER_M, STALE_AFTER_FRAMES, STALE_BLIND_M) == (0.07, 20, 0.02)
    # STALE_AFTER_M = 7 cm (7 x 9.5 mm inside it), STALE_BLIND_M = 2 cm (2 x 9.5 mm), STALE_AFTER_FRAMES = 20
    limit = {"mixed": 7, "blind": 2, "opens_measured": 3}[gap] if positions else 20
    for k in range(1, limit + 3):
        lost = _lost(head[-1])
        if gap == "mixed" or (gap == "opens_measured" and k == 1):
            lost = dataclasses.replace(head[-1], load_n=math.nan)
        lost = dataclasses.replace(lost, time_s=head[-1].time_s + 0.1 * k,
                                   x_m=x0 + 0.0095 * k if positions else math.nan)
        step = chain.step(lost)
        assert not step.accepted and step.unseen_frames == k
        if positions:
            assert step.unseen_m == pytest.approx(0.0095 * k)
        else:
            assert math.isnan(step.unseen_m)
        # the estimate stands; only what it is said to speak for changes
        assert step.estimate is not None
        if k <= limit:
            assert not step.stale and step.assessment.verdict == decided.verdict
            assert step.p_go == decided.p_go and step.assessment.reasons == decided.reasons
        else:
            assert step.stale and step.assessment.verdict.name == "UNKNOWN" and math.isnan(step.p_go)
            assert "past the last sample" in step.assessment.reasons[0]
            assert step.assessment.reasons[1:] == decided.reasons
    # samples the estimator takes again: after SHRINK_RUN (4) of them, the change test's delay on a
    # clear change, the estimate speaks for the ground again
    assert SHRINK_RUN == 4
    taken = 0
    for j in range(1, 30):
        back = dataclasses.replace(samples[49 + j], x_m=x0 + 0.0095 * (limit + 2 + j) if positions else math.nan)
        step = chain.step(back)
        taken += step.accepted
        if taken == SHRINK_RUN:
            break
        if taken:
            assert step.stale and math.isnan(step.p_go)
            if step.accepted:
                assert f"fewer than {SHRINK_RUN} samples" in step.assessment.reasons[0]
    assert taken == SHRINK_RUN and not step.stale
    assert step.assessment.verdict.name != "UNKNOWN" or math.isfinite(step.p_go)


@pytest.mark.parametrize("status, load_frac, kind", [
    ("not_in_contact", 1.0, "held_up"), ("not_in_contact", 0.3, "held_up"), ("not_in_contact", 0.2, "unloaded"),
    ("not_in_contact", 0.0, "unloaded"), ("no_boundary", 0.0, "unloaded"), ("no_boundary", 0.2, "unloaded"),
    ("no_boundary", 0.3, None), ("no_boundary", 1.0, None)])
def test_a_wheel_off_the_estimates_ground_makes_the_assessment_stale_at_once(stream, status, load_frac, kind):
    """A frame the estimator does not take, on which the camera sees the wheel out of contact while
    the limb presses with at least LOADED_CONTACT_FRAC (0.25) of the last taken sample's load (the
    ground holds the wheel up where the estimate's soil sank it: ``held_up``), or on which the limb
    reads less than that whatever the camera saw (the wheel left the ground: ``unloaded``), makes
    the assessment UNKNOWN from that frame (well inside STALE_BLIND_M) until SHRINK_RUN samples are
    taken again. A lost frame under load is an ordinary blind gap."""
    samples, _ = stream
    model = PassabilityModel(load_rover("probe_rover"))
    chain = OnboardChain(WHEEL, window=50, solve_every=5, model=model, assess_every=1)
    for s in samples[:50]:
        step = chain.step(s)
    decided, last = step.assessment, samples[49]
    assert LOADED_CONTACT_FRAC == 0.25 and step.accepted and decided.verdict.name != "UNKNOWN"
    out = dataclasses.replace(_lost(last, status), time_s=last.time_s + 0.1, x_m=last.x_m + 0.003,
                              load_n=load_frac * last.load_n)
    step = chain.step(out)
    assert step.stale == (kind is not None)
    if kind is not None:
        assert step.assessment.verdict.name == "UNKNOWN" and math.isnan(step.p_go)
        said = {"held_up": "out of contact under", "unloaded": "the wheel left the ground"}[kind]
        assert said in step.assessment.reasons[0]
        # a measured frame the estimator does not take keeps it UNKNOWN, under full load too
        rut = dataclasses.replace(last, time_s=last.time_s + 0.2, x_m=last.x_m + 0.006, load_n=math.nan)
        assert chain.step(rut).stale
        lost = dataclasses.replace(_lost(last), time_s=last.time_s + 0.3, x_m=last.x_m + 0.009)
        assert chain.step(lost).stale
    else:
        assert step.assessment.verdict == decided.verdict
    taken = 0
    for j in range(1, 30):  # stale until the change test has seen SHRINK_RUN samples
        back = dataclasses.replace(samples[49 + j], x_m=last.x_m + 0.009 + 0.003 * j)
        step = chain.step(back)
        taken += step.accepted
        if taken:
            assert step.stale == (kind is not None and taken < SHRINK_RUN)
        if taken == SHRINK_RUN:
            break
    assert taken == SHRINK_RUN


def test_guard_holds_the_load_on_a_frame_without_its_own_angle(stream):
    samples, _ = stream
    rover = load_rover("probe_rover")
    # a guard that acts on the stream's sinkage (its limit just above the sinkage the stream has)
    z_max = max(s.sinkage_m for s in samples[:30])
    config = SetpointConfig(probe_sinkage_limit_m=1.2 * z_max)
    chain = OnboardChain(WHEEL, window=50, solve_every=5, model=PassabilityModel(rover),
                         setpoint=ForceSetpoint.for_rover(rover, float(WHEEL.radius_m), float(WHEEL.width_m), config,
                                                          initial_force_n=60.0))
    for s in samples[:30]:
        step = chain.step(s)
    force = step.command.force_n
    assert step.command.mode == "sinkage_guard"  # the guard holds the load on the measured sinkage
    # the filter still predicts the last sinkage on a lost frame; the guard must not act on it
    step = chain.step(dataclasses.replace(_lost(samples[30]), load_n=samples[29].load_n))
    assert math.isfinite(step.record.theta1_rad)
    assert step.command.mode == "sinkage_unknown" and step.command.force_n <= force + 1e-9
    # a frame the vision found out of contact reads as no sinkage: the guard lets go
    step = chain.step(dataclasses.replace(_lost(samples[31], "not_in_contact"), load_n=samples[29].load_n))
    assert step.command.mode not in ("sinkage_unknown", "sinkage_guard")
    # far below the guard's start the filter's prediction stands in for a lost frame (no hold)
    wide = OnboardChain(WHEEL, window=50, solve_every=5,
                        setpoint=ForceSetpoint.for_rover(rover, float(WHEEL.radius_m), float(WHEEL.width_m),
                                                         SetpointConfig(probe_sinkage_limit_m=10 * z_max),
                                                         initial_force_n=60.0))
    for s in samples[:30]:
        wide.step(s)
    step = wide.step(dataclasses.replace(_lost(samples[30]), load_n=samples[29].load_n))
    assert step.command.mode != "sinkage_unknown"


def test_suspect_reasons_from_the_learned_noise_scales():
    assert suspect_reasons(SimpleNamespace(noise_scale={})) == ()
    assert suspect_reasons(SimpleNamespace()) == ()
    # up to 5x nominal is what the estimator is built for; 10x is the line
    assert suspect_reasons(SimpleNamespace(noise_scale={"W": 5.0, "DP": 0.05, "T_load": SUSPECT_NOISE_SCALE})) == ()
    (reason,) = suspect_reasons(SimpleNamespace(noise_scale={"W": 290.7, "DP": 49.5, "T": 2.0}))
    assert reason.startswith("UNKNOWN: suspect estimate") and "W 291x, DP 50x" in reason and "T " not in reason


def test_a_window_its_estimate_does_not_fit_is_assessed_unknown():
    # a clayey soil (NO_GO for the rover) then HIT-LSS1 (GO), the change not looked for: the
    # window fills with HIT-LSS1 while the arrival cost holds the clay, and the learned noise
    # grows to take up the misfit (as in the closed-loop study's run 34: 290-650x on W)
    model = PassabilityModel(load_rover("probe_rover"))
    soils = [load_soil("shibly2005_clayey_soil"), load_soil("hit_lss1_ding2015")]
    assert [bool(model.predict(s).go) for s in soils] == [False, True]
    n = 60
    parts = [simulate_stream(soil, WHEEL, load_n=load_schedule(n, 45.0), slip=slip_schedule(n), seed=3 + i)[0]
             for i, soil in enumerate(soils)]
    samples = [dataclasses.replace(s, time_s=s.time_s + i * (parts[0][-1].time_s + 0.1), x_m=0.003 * (k + i * n))
               for i, part in enumerate(parts) for k, s in enumerate(part)]
    chain = OnboardChain(WHEEL, window=30, solve_every=5, model=model, detect_changes=False, assess_every=5)
    steps = [chain.step(s) for s in samples]
    first, second = steps[:n], steps[n:]
    assert not any(s.estimate is not None and suspect_reasons(s.estimate) for s in first)
    assert any(s.assessment is not None and s.assessment.verdict.name == "NO_GO" for s in first)
    last = second[-1]
    assert max(last.estimate.noise_scale.values()) > SUSPECT_NOISE_SCALE
    assert last.assessment.verdict.name == "UNKNOWN" and math.isnan(last.p_go)
    assert last.assessment.reasons[0].startswith("UNKNOWN: suspect estimate")
    # never a decided verdict from a suspect estimate (assessments are made every 5th frame)
    made = [s for k, s in enumerate(steps) if k % 5 == 0 and s.estimate is not None
            and s.estimate.samples_used >= MIN_ASSESS_SAMPLES and suspect_reasons(s.estimate)]
    assert made and all(s.assessment.verdict.name == "UNKNOWN" for s in made)


def test_unknown_assessment_keeps_the_reasons_after_its_own(stream):
    samples, _ = stream
    chain = OnboardChain(WHEEL, window=50, solve_every=5, model=PassabilityModel(load_rover("probe_rover")))
    for s in samples[:50]:
        step = chain.step(s)
    assert step.assessment is not None
    a = unknown_assessment(step.assessment, ("why",))
    assert a.verdict.name == "UNKNOWN" and math.isnan(a.p_go) and a.reasons == ("why",) + step.assessment.reasons
    assert a.margins == step.assessment.margins


def test_limb_std_fields_reach_the_sample_where_it_has_them():
    m = SimpleNamespace(status="ok", sinkage_m=0.01, entry_angle_rad=0.5, departure_angle_rad=0.1)
    limb = LimbSample(time_s=0.0, load_n=40.0, slip=0.2, load_std_n=0.7, slip_std=0.01)
    sample = OnboardChain(WHEEL).join(limb, m)
    assert isinstance(sample, ProbeSample) and sample.load_n == 40.0 and math.isnan(sample.sinkage_std_m)
    for key in ("load_std_n", "slip_std"):
        if hasattr(sample, key):  # ProbeSample gains these 1-sigma fields
            assert getattr(sample, key) == getattr(limb, key)


def test_bad_use_is_a_planner_error():
    with pytest.raises(PlannerError, match="detector"):
        OnboardChain(WHEEL).step(LimbSample(0.0, 40.0, 0.2), frame=np.zeros((2, 2)))
    with pytest.raises(PlannerError, match="assess_every"):
        OnboardChain(WHEEL, assess_every=0)
    with pytest.raises(PlannerError, match="stale_after_m"):
        OnboardChain(WHEEL, stale_after_m=0.0)
    with pytest.raises(PlannerError, match="stale_after_frames"):
        OnboardChain(WHEEL, stale_after_frames=0)
