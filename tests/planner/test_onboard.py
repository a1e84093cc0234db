"""The onboard chain: what it gives per frame against the same stages run one by one."""
import dataclasses
import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from planner import ForceSetpoint, PassabilityModel, PlannerError, SetpointConfig, load_rover
from planner.onboard import MIN_ASSESS_SAMPLES, LimbSample, OnboardChain
from terramech import load_soil, load_wheel
from terramech.estimate import MeasurementNoise, SoilPrior
from terramech.segments import SegmentedEstimator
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
        if step.assessment is not previous:
            # a new assessment only on the cadence and from an estimate on enough samples
            assert k % 4 == 0 and est.samples_used >= MIN_ASSESS_SAMPLES
            first = k if first is None else first
        previous = step.assessment
        if step.assessment is not None:
            assert step.p_go == pytest.approx(float(step.assessment.p_go))
        th1 = step.record.frame_theta1_rad
        z = float(WHEEL.radius_m) * (1 - math.cos(th1)) if math.isfinite(th1) else math.nan
        trusted = est if est is not None and est.samples_used >= MIN_ASSESS_SAMPLES else None
        cmd = replay.update(s.time_s, probe_sinkage_m=z, estimate=trusted, assessment=step.assessment,
                            load_n=s.load_n)
        assert (step.command.force_n, step.command.mode) == (cmd.force_n, cmd.mode)
    assert first is not None and first <= 40


def test_limb_std_fields_reach_the_sample_where_it_has_them():
    m = SimpleNamespace(status="ok", sinkage_m=0.01, entry_angle_rad=0.5, departure_angle_rad=0.1)
    limb = LimbSample(time_s=0.0, load_n=40.0, slip=0.2, load_std_n=0.7, slip_std=0.01)
    sample = OnboardChain(WHEEL).join(limb, m)
    assert isinstance(sample, ProbeSample) and sample.load_n == 40.0 and math.isnan(sample.sinkage_std_m)
    for key in ("load_std_n", "slip_std"):
        if hasattr(sample, key):  # ProbeSample gains these 1-sigma fields (issue 13)
            assert getattr(sample, key) == getattr(limb, key)


def test_bad_use_is_a_planner_error():
    with pytest.raises(PlannerError, match="detector"):
        OnboardChain(WHEEL).step(LimbSample(0.0, 40.0, 0.2), frame=np.zeros((2, 2)))
    with pytest.raises(PlannerError, match="assess_every"):
        OnboardChain(WHEEL, assess_every=0)
