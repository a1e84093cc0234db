"""The onboard chain: one object a rover steps once per camera frame.

frame (or a vision measurement) + the limb's sample -> joined :class:`terramech.ProbeSample`
-> Kalman filter -> own-rut gate -> soil-change detector -> window estimator per soil segment
(:class:`terramech.segments.SegmentedEstimator`) -> :class:`planner.PassabilityModel` assessment
-> :class:`planner.ForceSetpoint` command for the limb.

``sim/loop.py`` runs it with the simulated world around it (physics, render, truth, sensor
noise), ``wheelsink estimate`` runs its estimation half on a recorded log, so what the simulator
proves is what a rover runs. Importable without PyBullet, OpenCV or wheelsink: the vision stage
is any object with a ``measure(frame)`` method (duck-typed, e.g. :class:`wheelsink.Detector`),
and a measurement is any object with wheelsink's :class:`~wheelsink.Measurement` attributes.

The limb's side of a frame is a :class:`LimbSample`. A log row that already joins both sides (a
:class:`terramech.ProbeSample`, as ``wheelsink estimate`` reads them) can be stepped as it is:
``step(sample)`` with neither ``frame`` nor ``measurement``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

__all__ = ["LimbSample", "ChainStep", "OnboardChain", "MIN_ASSESS_SAMPLES"]

NAN = float("nan")

#: Samples an estimate must have used before the planner assesses it or the setpoint reads it.
MIN_ASSESS_SAMPLES = 20


@dataclass(frozen=True, slots=True)
class LimbSample:
    """The limb's readings at one frame time (SI units; NaN where not measured).

    Attributes
    ----------
    time_s : float
        Sample time, s (the frame's).
    load_n : float
        Normal load W, N.
    slip : float
        Slip s = 1 - v / (omega R).
    drawbar_pull_n, torque_nm : float
        DP (N) and wheel torque T (N m).
    x_m : float
        Carriage position of the wheel centre along the track, m.
    load_std_n, drawbar_pull_std_n, torque_std_nm, slip_std : float
        1-sigma of each reading where the sensor gives one (NaN: the estimator's noise model).
        Passed on to the :class:`terramech.ProbeSample` where that has the field.
    """

    time_s: float
    load_n: float
    slip: float
    drawbar_pull_n: float = NAN
    torque_nm: float = NAN
    x_m: float = NAN
    load_std_n: float = NAN
    drawbar_pull_std_n: float = NAN
    torque_std_nm: float = NAN
    slip_std: float = NAN


@dataclass(frozen=True, eq=False)
class ChainStep:
    """What one :meth:`OnboardChain.step` gives.

    Attributes
    ----------
    measurement : object or None
        The vision measurement of the frame (None when a joined sample was stepped).
    sample : terramech.ProbeSample
        The joined sample the estimation ran on.
    record : terramech.FilteredSample
        The Kalman filter's record.
    own_rut : bool
        The frame measured the probe's own deeper rut; the estimator skipped it.
    segment : int
        Soil segment index; ``new_segment``: a soil change was detected at this frame.
    estimate : SoilEstimate or None
        The segment's latest estimate (None right after a change until it has one).
    solved : bool
        ``estimate`` is new at this frame.
    assessment : Assessment or None
        The latest assessment (made every ``assess_every`` frames once the estimate has used
        :data:`MIN_ASSESS_SAMPLES` samples; it stands between them; None after a change until
        the new segment's first); None without a passability model.
    p_go : float
        ``assessment.p_go``, NaN without one.
    command : SetpointCommand or None
        The force setpoint for the next frame; None without a setpoint.
    vision_s, estimation_s, planner_s : float
        Wall time of the three stages at this frame, s.
    """

    measurement: Any
    sample: Any
    record: Any
    own_rut: bool
    segment: int
    new_segment: bool
    estimate: Any
    solved: bool
    assessment: Any
    p_go: float
    command: Any
    vision_s: float = 0.0
    estimation_s: float = 0.0
    planner_s: float = 0.0


class OnboardChain:
    """The rover-side chain, stepped once per frame.

    Parameters
    ----------
    wheel : terramech.Wheel
        Probe wheel.
    prior : terramech.SoilPrior, optional
        Each soil segment's estimator starts from it (default: the generic sand prior).
    noise : terramech.estimate.MeasurementNoise, optional
        The estimator's noise model.
    window, solve_every : int
        The estimator's window and how often it solves (accepted samples).
    model : PassabilityModel, optional
        The rover's passability model; None: no assessment (offline estimation).
    setpoint : ForceSetpoint, optional
        The limb's force setpoint; None: no command (a rover-less chain).
    detector : object, optional
        Vision stage, anything with ``measure(frame)`` returning a measurement; needed only to
        step with ``frame=``.
    assess_every : int
        Frames between assessments.
    slope_rad : float
        Terrain slope the assessment is for, rad.
    jit : bool
        Compile the estimator's model functions (:class:`terramech.WindowEstimator`).
    detect_changes : bool
        Run the soil-change detector.
    """

    def __init__(self, wheel, *, prior=None, noise=None, window: int = 100, solve_every: int = 5, model=None,
                 setpoint=None, detector=None, assess_every: int = 5, slope_rad: float = 0.0, jit: bool = False,
                 detect_changes: bool = True):
        from terramech.segments import SegmentedEstimator
        from terramech.stream import LIMB_STD_FIELDS, ProbeSample

        if isinstance(assess_every, bool) or not isinstance(assess_every, int) or assess_every < 1:
            from .errors import PlannerError

            raise PlannerError(f"OnboardChain assess_every = {assess_every!r} must be a positive integer")
        self.wheel, self.model, self.setpoint, self.detector = wheel, model, setpoint, detector
        self.assess_every, self.slope_rad = assess_every, float(slope_rad)
        self.estimation = SegmentedEstimator(wheel, prior, noise=noise, window=window, solve_every=solve_every,
                                             jit=jit, detect_changes=detect_changes)
        self._probe_sample = ProbeSample
        self._limb_std_fields = LIMB_STD_FIELDS
        self._frame = 0
        self._assessment = None

    @property
    def segments(self) -> list:
        """The soil segments so far (:class:`terramech.segments.Segment`)."""
        return self.estimation.segments

    def join(self, limb: LimbSample, measurement) -> Any:
        """The :class:`terramech.ProbeSample` of a vision measurement and a limb sample.

        ``measurement`` needs ``status``, ``sinkage_m``, ``entry_angle_rad``,
        ``departure_angle_rad`` and the matching ``*_std_*`` attributes (wheelsink's Measurement).
        """
        values = dict(time_s=limb.time_s, sinkage_m=measurement.sinkage_m, theta1_rad=measurement.entry_angle_rad,
                      theta2_rad=measurement.departure_angle_rad, load_n=limb.load_n, slip=limb.slip,
                      drawbar_pull_n=limb.drawbar_pull_n, torque_nm=limb.torque_nm,
                      sinkage_std_m=getattr(measurement, "sinkage_std_m", NAN),
                      theta1_std_rad=getattr(measurement, "entry_angle_std_rad", NAN),
                      theta2_std_rad=getattr(measurement, "departure_angle_std_rad", NAN),
                      status=measurement.status, x_m=limb.x_m)
        values.update({key: getattr(limb, key, NAN) for key in self._limb_std_fields})
        return self._probe_sample(**values)

    def step(self, limb, *, frame=None, measurement=None) -> ChainStep:
        """One frame through the chain.

        Parameters
        ----------
        limb : LimbSample or terramech.ProbeSample
            The limb's readings; a ProbeSample (vision and limb already joined) when neither
            ``frame`` nor ``measurement`` is given.
        frame : ndarray, optional
            The camera frame, measured with the chain's ``detector``.
        measurement : object, optional
            A measurement made elsewhere (ignored when ``frame`` is given).

        Returns
        -------
        ChainStep
        """
        t0 = time.perf_counter()
        if frame is not None:
            if self.detector is None:
                from .errors import PlannerError

                raise PlannerError("OnboardChain.step(frame=...) needs a detector (OnboardChain(detector=...))")
            measurement = self.detector.measure(frame)
        t1 = time.perf_counter()
        sample = limb if measurement is None and hasattr(limb, "theta1_rad") else self.join(limb, measurement)
        seg = self.estimation.push(sample)
        t2 = time.perf_counter()
        est = seg.estimate
        trusted = est if est is not None and est.samples_used >= MIN_ASSESS_SAMPLES else None
        if self.model is not None:
            # the latest assessment stands until the next one: the setpoint's excitation decision
            # must not flip between the frames that have one and those that do not
            if trusted is not None and self._frame % self.assess_every == 0:
                self._assessment = self.model.assess(trusted, self.slope_rad)
            elif est is None:
                self._assessment = None
        command = None
        if self.setpoint is not None:
            # the visible boundary sits on the rut behind the wheel, so the image's z reads low;
            # the entry angle gives the sinkage below the undisturbed soil ahead. The guard acts
            # on this frame's own angle where it has one: on the filter's, which ran on upwards
            # after each load drop, it cut the load again (a 20-45 N cycle on the DLR simulant)
            th1 = seg.record.frame_theta1_rad
            radius = float(self.wheel.radius_m)
            probe_sinkage = radius * (1.0 - math.cos(th1)) if math.isfinite(th1) else NAN
            command = self.setpoint.update(sample.time_s, probe_sinkage_m=probe_sinkage, estimate=trusted,
                                           assessment=self._assessment, load_n=sample.load_n)
        t3 = time.perf_counter()
        self._frame += 1
        a = self._assessment
        return ChainStep(measurement=measurement, sample=sample, record=seg.record, own_rut=seg.own_rut,
                         segment=seg.segment, new_segment=seg.new_segment, estimate=est, solved=seg.solved,
                         assessment=a, p_go=float(a.p_go) if a is not None else NAN, command=command,
                         vision_s=t1 - t0, estimation_s=t2 - t1, planner_s=t3 - t2)

    def close(self, *, solve_pending: bool = False):
        """The last segment's final estimate (:meth:`terramech.segments.SegmentedEstimator.close`);
        by default the latest estimate as it stands, as a rover reports it at the end of a run."""
        return self.estimation.close(solve_pending=solve_pending)
