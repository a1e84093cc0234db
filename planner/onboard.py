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

What the estimate has not seen
    An estimate speaks for the ground its samples came from. Frames the estimator cannot take
    (vision failed, implausible, the probe's own rut) leave it where it was, and the soil-change
    detector, which tests the same frames, blind: over a stretch of such frames the soil may have
    changed without a trace. So once the probe has travelled :data:`STALE_AFTER_M` past the last
    sample the estimator took (:data:`STALE_AFTER_FRAMES` frames where the log has no positions),
    the chain's assessment is UNKNOWN with that reason and P(go) NaN, until the estimator has taken
    :data:`terramech.segments.SHRINK_RUN` (4) samples again: the change test alarms on a clear
    change's fourth frame, so one sample after a stale gap does not yet say the ground is the
    estimate's (one sample at 0.9 mm after 27 blind frames on a loam once brought a loose sand's
    NO_GO back for 7 frames). The threshold follows from the calibration studies' seam targets:
    after a soil change the verdict is to be the new soil's within 10 cm of travel, and the detector
    needs up to 10 frames once it sees again (2.5-3.3 cm at the studies' 10 Hz and 2.5-3.3 cm/s);
    blind for more than the 7 cm left, the chain cannot keep that, so it says so. (The gaps of
    normal operation, own-rut frames after the excitation's down-steps, were 3-4.5 cm on the
    studies' runs: a 3 cm limit made the verdict flicker on every one.) Without this a probe that
    stepped from a deep loose sand onto a firm loam the camera could not measure kept the sand's
    NO_GO, P(go) 0.000, over the whole GO patch (three of the closed-loop study's five wrong-way
    cases). A gap of frames the camera could not measure at all (a vision status other than ok) is
    stale sooner, after :data:`STALE_BLIND_M`: that is what a seam onto a soil the camera cannot see
    looks like, and the old verdict then stood for 4-5 cm past the contact length (16-23 frames a
    patch on the closed-loop study, a loose sand onto a firm loam on a load down-step, where the
    setpoint may not raise the load it cannot measure the sinkage of). The own-rut gaps of normal
    operation are measured frames the estimator skips (93 of 93 own-rut frames on a deep sand run
    were ok), so they keep the 7 cm; the own-rut flag itself is no sign of a gap's kind: off a 30 mm
    sand rut onto a firm loam the unmeasured frames carried it too. A frame the camera sees out of
    contact while the limb still presses (the load at least :data:`LOADED_CONTACT_FRAC` of the last
    sample's the estimator took) makes the assessment stale at once (and after it, as after any
    stale gap, for SHRINK_RUN samples): the estimate's soil sank the wheel where the ground now
    holds it up, so it is not the ground under the probe. On the closed-loop runs replayed every
    such frame after the first contact was within 2 cm of a seam onto a firmer soil (HIT-LSS1 onto a
    clayey soil: 9 frames, the old GO standing 3 frames past the new soil's 1.3 cm contact length
    before the blind gap reached its 2 cm). So does a frame on which the limb reads less than that
    share of the load, whatever the camera saw: the wheel left the ground the estimate's soil held
    it on. Off a deep rut onto a firmer soil the new soil's reaction throws the wheel clear: all 6
    frames the closed-loop study decided the wrong way more than a contact length into a patch
    were of this (runs 4, 8, 9, 19 and 33: HIT-LSS1's 11 mm rut onto the Shibly clayey soil, a
    22-31 mm sand or simulant rut onto the North Gower loam). The seam's first frame read 0 N
    with the old verdict standing, and once (run 33) the camera, blind on the frames after it,
    let that verdict stand one frame past the loam's 1.7 cm contact length before the blind gap
    reached its 2 cm.

A suspect estimate
    A learned noise scale beyond :data:`planner.passability.SUSPECT_NOISE_SCALE` (10x nominal) is
    not noise but a window its estimate does not fit; :meth:`planner.PassabilityModel.assess`
    answers UNKNOWN with P(go) NaN and the reason (:func:`planner.passability.suspect_reasons`,
    the case that showed it), so the chain, ``wheelsink assess`` and the simulator's patch scores
    all see it.

A suspected soil change
    An estimate belongs to the positions of the samples it used. The soil-change detector confirms
    a change only at 1 false alarm per 1e5 frames (3-10 frames past a seam on the studies'
    streams), and the new segment's estimate needs :data:`MIN_ASSESS_SAMPLES` more before it is
    assessed; until then the old estimate was applied to the probe's position, and the closed loop
    said GO (P(go) >= 0.95) on 19 frames more than 3 cm into a NO_GO patch (issue 17). On generated
    seam streams (:mod:`sim.seam_decision`) all such frames came after the change was confirmed: the
    old segment's assessment stood until the new estimate was assessed (the new estimator's first
    estimate is not None), 15-40 frames of the old verdict more than 3 cm past 7 of 16 seams, none
    since a new segment starts without an assessment. Before the confirmation, while the
    detector's statistic is at or above its suspect level (1 false alarm per
    :data:`terramech.segments.SUSPECT_FRAMES` frames, :class:`terramech.segments.SoilChangeDetector`)
    and for :data:`SUSPECT_HOLD_FRAMES` frames after it last was, the assessment at the probe's
    position is UNKNOWN with P(go) NaN and a reason naming the statistic, the level and what the
    segment's estimate said; after a confirmed change the new segment's own estimate decides.

A decision
    A segment is decided (:attr:`ChainStep.decided`) on a frame whose assessment is GO or NO_GO,
    neither stale nor under a suspected change. The mismatch check is the passability model's:
    under the estimator's ``model_mismatch`` a GO or NO_GO is only given with P(go) beyond 0.999 /
    0.001 and a 25 % nominal margin (:meth:`planner.PassabilityModel.assess`), else UNKNOWN, so a
    decided frame has passed it. The chain records a :class:`DecisionEvent` (:attr:`OnboardChain.decisions`)
    where the segment is first decided (``decided``), where a decided segment turns undecided
    (``lost``) or flips verdict (``flipped``), and where it is decided again (``redecided``): the
    lasting decision of a segment is its last ``decided``, ``redecided`` or ``flipped`` event with
    no ``lost`` after it (:func:`lasting_decisions`).

The sinkage guard of the setpoint reads the frame's own entry angle, zero sinkage on a frame the
vision found not in contact (the soil line at or below the rim), and on a frame without a
reading the filter's prediction only while that is below where the guard starts cutting (then
only the guard's Bekker cap acts, as before); above it nothing, and the setpoint holds the load.
The prediction on such frames runs on the last soil's sinkage: fed to the guard after a step from
a 31 mm sand rut onto firm loam, it cut the load to the 5 N floor, where the loam sinks 0.6 mm
(0.3 mm visible), and the probe stayed there for the rest of the patch. Held, the load stays at
22-45 N there; the loam's 1 mm of visible sinkage was still not measured at those camera poses (a
vision limit), which the rule above then reports as UNKNOWN. The setpoint's sinkage floor
(:data:`SINKAGE_FLOOR_FRAC`) raises the load wherever the guard reads a sinkage under it (a
frame's own angle, or zero on a frame not in contact), so such a soil is pressed until the
camera sees it. Holding on every frame without a
reading was worse on a clay the camera saw only at the excitation's high step: the load stayed
on the low one (a setpoint under a NaN sinkage takes no step up) and the patch went unmeasured.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

__all__ = ["LimbSample", "ChainStep", "OnboardChain", "MIN_ASSESS_SAMPLES", "STALE_AFTER_M", "STALE_AFTER_FRAMES",
           "STALE_BLIND_M", "LOADED_CONTACT_FRAC", "SUSPECT_HOLD_FRAMES", "DecisionEvent", "decision_summary",
           "lasting_decisions", "unknown_assessment", "probe_chain"]

NAN = float("nan")

#: Samples an estimate must have used before the planner assesses it or the setpoint reads it.
MIN_ASSESS_SAMPLES = 20

#: Travel past the last sample the estimator took beyond which the estimate no longer speaks for
#: the ground under the probe, m (module notes).
STALE_AFTER_M = 0.07

#: The same in frames, for logs without positions (7 cm at the studies' 3.3 cm/s and 10 Hz).
STALE_AFTER_FRAMES = 20

#: The same over a gap of frames the camera could not measure (vision status not ok), m: about
#: a contact length R sin(theta1) of a firm soil under the seed probe (1.7-2.3 cm on the clayey
#: loams), the distance past a seam the issue allows the old soil's verdict (module notes).
STALE_BLIND_M = 0.02

#: Share of the last taken sample's load above which a frame the camera sees out of contact is
#: one where the ground holds the wheel up, and below which a frame the estimator does not take is
#: one where the wheel left the ground (module notes): the excitation's down-steps are -50 %
LOADED_CONTACT_FRAC = 0.25

#: Frames the verdict stays UNKNOWN after the change statistic last was at or above its suspect
#: level (module notes, "A suspected soil change"): the suspect runs of the detector's calibration
#: streams (:class:`terramech.segments.SoilChangeDetector`, "Suspect level") dipped below it for 1-2
#: frames inside a run (frames 159-178 less 174-175, 256-259 less 258), which without a hold give
#: the verdict back for those frames and take it again.
SUSPECT_HOLD_FRAMES = 3

@dataclass(frozen=True, slots=True)
class DecisionEvent:
    """A change of a segment's decision (module notes, "A decision").

    Attributes
    ----------
    kind : str
        ``decided`` (the segment's first decided frame), ``lost`` (a decided segment's verdict
        turned UNKNOWN, or its assessment went away), ``redecided`` (decided again after a
        ``lost``) or ``flipped`` (decided the other way without an undecided frame between).
    segment : int
        The soil segment.
    frame : int
        The chain's frame index (0 = the first frame stepped).
    x_m : float
        Carriage position at the frame, m (NaN where not logged).
    time_s : float
        Sample time, s.
    verdict : str
        ``GO`` or ``NO_GO`` (``lost``: the verdict it had).
    p_go : float
        P(go) at the frame (NaN on a ``lost`` frame whose assessment has none).
    reason : str
        Why a ``lost`` event: the assessment's first reason, or ``no assessment``; empty otherwise.
    """

    kind: str
    segment: int
    frame: int
    x_m: float
    time_s: float
    verdict: str
    p_go: float
    reason: str = ""

    def as_dict(self) -> dict:
        """Plain JSON-ready dict (NaN as None)."""
        def num(v):
            return None if not math.isfinite(v) else round(float(v), 6)

        return {"kind": self.kind, "segment": self.segment, "frame": self.frame, "x_m": num(self.x_m),
                "time_s": num(self.time_s), "verdict": self.verdict, "p_go": num(self.p_go), "reason": self.reason}


def decision_summary(events) -> list[dict]:
    """Per segment with an event, in segment order: ``segment``, ``decided_at_x_m``,
    ``decided_at_time_s``, ``verdict`` and ``p_go`` of its first ``decided`` event, ``lasting``
    (the :func:`lasting_decisions` event as a dict, None: it ended undecided) and ``events`` (all
    of its :class:`DecisionEvent` records as dicts): what summary.json and the report list."""
    by_segment: dict = {}
    for e in events:
        by_segment.setdefault(e.segment, []).append(e)
    lasting = lasting_decisions(events)
    out = []
    for k in sorted(by_segment):
        first = by_segment[k][0].as_dict()  # a segment's first event is always its ``decided``
        out.append({"segment": k, "decided_at_x_m": first["x_m"], "decided_at_time_s": first["time_s"],
                    "verdict": first["verdict"], "p_go": first["p_go"],
                    "lasting": lasting[k].as_dict() if lasting.get(k) is not None else None,
                    "events": [e.as_dict() for e in by_segment[k]]})
    return out


def lasting_decisions(events) -> dict:
    """Segment -> its lasting decision: the last ``decided``, ``redecided`` or ``flipped``
    :class:`DecisionEvent` with no ``lost`` after it (None where the segment ended undecided)."""
    out: dict = {}
    for e in events:
        out[e.segment] = None if e.kind == "lost" else e
    return out



def unknown_assessment(assessment, reasons: tuple):
    """``assessment`` relabelled UNKNOWN with P(go) NaN, ``reasons`` first (its own after them)."""
    from dataclasses import replace

    from .passability import Verdict

    return replace(assessment, verdict=Verdict.UNKNOWN, p_go=NAN, reasons=tuple(reasons) + tuple(assessment.reasons))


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
    accepted : bool
        The estimator took this frame's sample (it passed the estimator's validation: vision
        ``ok``, not the own rut, readings in range).
    unseen_m : float
        Travel since the last sample the estimator took (0 on an accepted frame), m; NaN where
        the log has no positions or no sample was taken yet.
    unseen_frames : int
        Frames since the last sample the estimator took (0 on an accepted frame).
    stale : bool
        The probe is beyond :attr:`OnboardChain.stale_after_m` (or ``stale_after_frames``) of the
        last sample taken: the assessment is UNKNOWN, P(go) NaN (module notes).
    assessment : Assessment or None
        The latest assessment (made every ``assess_every`` frames once the estimate has used
        :data:`MIN_ASSESS_SAMPLES` samples; it stands between them; None after a change until
        the new segment's first); None without a passability model. While ``stale``, that
        assessment with verdict UNKNOWN, P(go) NaN and the reason first.
    p_go : float
        ``assessment.p_go``, NaN without one.
    command : SetpointCommand or None
        The force setpoint for the next frame; None without a setpoint.
    change_suspect : bool
        The soil-change statistic is at or above its suspect level, or was within
        :attr:`OnboardChain.suspect_hold_frames` frames: the assessment is UNKNOWN, P(go) NaN
        (module notes).
    change_ratio : float
        The statistic over the suspect level at this frame
        (:attr:`terramech.segments.SegmentStep.change_ratio`).
    decided : bool
        The segment is decided at this frame (module notes, "A decision").
    decision : DecisionEvent or None
        The decision event of this frame, if any.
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
    accepted: bool = False
    unseen_m: float = NAN
    unseen_frames: int = 0
    stale: bool = False
    change_suspect: bool = False
    change_ratio: float = 0.0
    decided: bool = False
    decision: DecisionEvent | None = None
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
    stale_after_m : float
        Travel past the last sample the estimator took after which the assessment is UNKNOWN, m
        (default :data:`STALE_AFTER_M`; module notes).
    stale_after_frames : int
        The same in frames where positions are not logged (default :data:`STALE_AFTER_FRAMES`).
    stale_blind_m : float
        The same where every frame since that sample was one the camera could not measure
        (default :data:`STALE_BLIND_M`; at most ``stale_after_m``).
    seam_aware : bool
        UNKNOWN while a soil change is suspected (module notes); False: the old estimate's verdict
        stands until the change is confirmed (the chain before issue 17).
    suspect_hold_frames : int
        Frames the suspect UNKNOWN is held after the statistic falls below the level (default
        :data:`SUSPECT_HOLD_FRAMES`).
    detector_options : dict, optional
        Keyword arguments of :class:`terramech.segments.SoilChangeDetector` (e.g. ``suspect_frames``).
    """

    def __init__(self, wheel, *, prior=None, noise=None, window: int = 100, solve_every: int = 5, model=None,
                 setpoint=None, detector=None, assess_every: int = 5, slope_rad: float = 0.0, jit: bool = False,
                 detect_changes: bool = True, stale_after_m: float = STALE_AFTER_M,
                 stale_after_frames: int = STALE_AFTER_FRAMES, stale_blind_m: float = STALE_BLIND_M,
                 seam_aware: bool = True,
                 suspect_hold_frames: int = SUSPECT_HOLD_FRAMES, detector_options: dict | None = None):
        # terramech.segments needs the estimator's optional dependencies: imported where the chain is built
        from terramech.segments import SHRINK_RUN, SegmentedEstimator
        from terramech.stream import LIMB_STD_FIELDS, ProbeSample

        if isinstance(assess_every, bool) or not isinstance(assess_every, int) or assess_every < 1:
            from .errors import PlannerError

            raise PlannerError(f"OnboardChain assess_every = {assess_every!r} must be a positive integer")
        for key, value in (("stale_after_m", stale_after_m), ("stale_blind_m", stale_blind_m)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0.0:
                from .errors import PlannerError

                raise PlannerError(f"OnboardChain {key} = {value!r} must be a positive distance in m")
        if isinstance(stale_after_frames, bool) or not isinstance(stale_after_frames, int) or stale_after_frames < 1:
            from .errors import PlannerError

            raise PlannerError(f"OnboardChain stale_after_frames = {stale_after_frames!r} must be a positive integer")
        if (isinstance(suspect_hold_frames, bool) or not isinstance(suspect_hold_frames, int)
                or suspect_hold_frames < 0):
            from .errors import PlannerError

            raise PlannerError(f"OnboardChain suspect_hold_frames = {suspect_hold_frames!r} must be a whole number "
                               "of frames >= 0")
        from .passability import Verdict

        self._decisive = {Verdict.GO: "GO", Verdict.NO_GO: "NO_GO"}  # verdict -> its name, decided ones only
        self.stale_after_m, self.stale_after_frames = float(stale_after_m), stale_after_frames
        self.stale_blind_m = min(float(stale_blind_m), self.stale_after_m)
        self.seam_aware, self.suspect_hold_frames = bool(seam_aware), suspect_hold_frames
        self.wheel, self.model, self.setpoint, self.detector = wheel, model, setpoint, detector
        self.assess_every, self.slope_rad = assess_every, float(slope_rad)
        self.estimation = SegmentedEstimator(wheel, prior, noise=noise, window=window, solve_every=solve_every,
                                             jit=jit, detect_changes=detect_changes,
                                             detector_options=detector_options)
        self._probe_sample = ProbeSample
        self._limb_std_fields = LIMB_STD_FIELDS
        self._frame = 0
        self._assessment = None
        self._stale_of = None  # (assessment, kind, its stale version): one per assessment and kind, not per frame
        self._taken_x = NAN  # position of the last sample the estimator took, m
        self._unseen_frames = None  # frames since it (None: none taken yet)
        self._measured_x = NAN  # position of the last frame the camera measured (status ok), m
        self._taken_load = NAN  # load of the last sample the estimator took, N
        self._off_ground = None  # ("held_up" or "unloaded", load in N) of a frame since it (module notes)
        self._gap_stale = False  # the gap since that sample went stale
        self._reacquire = 0  # samples the estimator must still take after a stale gap before it speaks again
        self._shrink_run = SHRINK_RUN  # frames the change test needs to alarm on a clear change
        self._hold = 0  # frames of the suspect UNKNOWN still to hold
        self._suspect_seen = (0.0, math.inf)  # (statistic, suspect level) at the start of the suspect run
        self._suspect_of = None  # (assessment, its suspect version): one per run and assessment
        self._suspect_prev = False  # the previous frame was suspect (or held)
        self._decided = None  # the current segment's decided verdict name (None: undecided)
        #: the :class:`DecisionEvent` records so far, in frame order
        self.decisions: list[DecisionEvent] = []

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
                      sinkage_bias_m=getattr(measurement, "sinkage_bias_m", NAN),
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
        accepted = seg.accepted
        x = getattr(sample, "x_m", None)
        x = float(x) if x is not None else NAN
        if seg.record.status == "ok" or accepted:
            self._measured_x = x
        load = float(getattr(sample, "load_n", NAN))
        if accepted:
            self._taken_x, self._unseen_frames, self._taken_load, self._off_ground = x, 0, load, None
            # after a stale gap the change test has to see the new ground before the old estimate
            # speaks for it again: a clear change alarms on its SHRINK_RUN-th tested frame
            self._reacquire = self._shrink_run - 1 if self._gap_stale else max(self._reacquire - 1, 0)
            self._gap_stale = False
        elif self._unseen_frames is not None:
            self._unseen_frames += 1
            if seg.record.status == "not_in_contact" and load >= LOADED_CONTACT_FRAC * self._taken_load:
                self._off_ground = ("held_up", load)
            elif load < LOADED_CONTACT_FRAC * self._taken_load:
                self._off_ground = ("unloaded", load)
        unseen_m = abs(x - self._taken_x) if self._unseen_frames is not None else NAN
        # the trailing run of frames the camera measured none of: a gap that opens with measured
        # own-rut frames and goes blind (off a deep rut onto a soil the camera cannot see) counts
        blind = bool(self._unseen_frames) and abs(x - self._measured_x) > self.stale_blind_m
        if self._off_ground is not None:
            kind = self._off_ground[0]
        elif math.isfinite(unseen_m):
            kind = "blind" if blind else ("gap" if unseen_m > self.stale_after_m else "")
        elif self._unseen_frames is not None and self._unseen_frames > self.stale_after_frames:
            kind = "gap_frames"
        else:
            kind = ""
        if not kind and self._reacquire > 0:
            kind = "reacquire"
        self._gap_stale = self._gap_stale or (kind not in ("", "reacquire") and not accepted)
        stale = bool(kind)
        est = seg.estimate
        trusted = est if est is not None and est.samples_used >= MIN_ASSESS_SAMPLES else None
        if self.model is not None:
            # the latest assessment stands until the next one: the setpoint's excitation decision
            # must not flip between the frames that have one and those that do not
            if seg.new_segment:
                # the old segment's assessment does not carry into the new one: the new
                # estimator's first estimate (one sample) is not None, so without this the old
                # soil's verdict stood until the new estimate had MIN_ASSESS_SAMPLES (a GO 10 cm
                # into a NO_GO patch on a generated seam stream)
                self._assessment = None
            if trusted is not None and self._frame % self.assess_every == 0:
                self._assessment = self.model.assess(trusted, self.slope_rad)
            elif est is None:
                self._assessment = None
        a = own = self._assessment
        if stale and a is not None:
            a = self._stale(a, kind)
        suspect = self._suspect_step(seg)
        if suspect and a is not None:
            a = self._suspected(a, own)
        decision = self._decide(seg, a, suspect or stale, sample, x) if self.model is not None else None
        command = None
        if self.setpoint is not None:
            # the visible boundary sits on the rut behind the wheel, so the image's z reads low;
            # the entry angle gives the sinkage below the undisturbed soil ahead. The guard reads
            # this frame's own angle and nothing where the frame has none (the setpoint holds the
            # load): the filter's, which ran on upwards after each load drop, cut the load again
            # (a 20-45 N cycle on the DLR simulant), and on frames the vision lost after a soil
            # change it carried the last soil's sinkage (module notes)
            r = seg.record
            radius = float(self.wheel.radius_m)
            if r.status == "ok":
                th1 = float(r.raw_theta1_rad)
            elif r.status == "not_in_contact":
                th1 = 0.0  # the frame's own reading: the soil line at or below the rim
            else:
                # no reading: the filter's prediction, but only where it keeps the guard off its
                # cut (its Bekker cap still applies); beyond the guard's start it is held
                th1 = float(r.theta1_rad)
                z_start = self.setpoint.config.guard_start_frac * self.setpoint.config.probe_sinkage_limit_m
                if not radius * (1.0 - math.cos(th1)) < z_start:
                    th1 = NAN
            probe_sinkage = radius * (1.0 - math.cos(th1)) if 0.0 <= th1 < math.pi / 2 else NAN
            # the measured slip: under the scenario's schedule the design scores the loads at it
            command = self.setpoint.update(sample.time_s, probe_sinkage_m=probe_sinkage, estimate=trusted,
                                           assessment=a, load_n=sample.load_n, slip=sample.slip)
        t3 = time.perf_counter()
        self._frame += 1
        return ChainStep(measurement=measurement, sample=sample, record=seg.record, own_rut=seg.own_rut,
                         segment=seg.segment, new_segment=seg.new_segment, estimate=est, solved=seg.solved,
                         assessment=a, p_go=float(a.p_go) if a is not None else NAN, command=command,
                         accepted=accepted, unseen_m=unseen_m,
                         unseen_frames=self._unseen_frames if self._unseen_frames is not None else 0, stale=stale,
                         change_suspect=suspect, change_ratio=float(seg.change_ratio),
                         decided=self._decided is not None, decision=decision,
                         vision_s=t1 - t0, estimation_s=t2 - t1, planner_s=t3 - t2)

    def _suspect_step(self, seg) -> bool:
        """The suspect flag of this frame, with its hold (module notes); False on a new segment."""
        was, self._suspect_prev = self._suspect_prev, False
        if not self.seam_aware or seg.new_segment:
            self._hold = 0
            return False
        if seg.change_suspect:
            if not was:  # a new run of suspect frames: its statistic names the relabel
                change = self.estimation.change
                self._suspect_seen = (float(change.statistic), float(change.suspect_level))
                self._suspect_of = None
            self._hold = self.suspect_hold_frames
        elif self._hold > 0:
            self._hold -= 1
        else:
            return False
        self._suspect_prev = True
        return True

    def _suspected(self, assessment, own):
        """``assessment`` as UNKNOWN with P(go) NaN: a soil change is suspected under the probe;
        ``own`` the segment's assessment before any relabelling (what its estimate said). One
        relabel per run of suspect frames and assessment, as :meth:`_stale` (the step stays cheap)."""
        if self._suspect_of is None or self._suspect_of[0] is not assessment:
            g, level = self._suspect_seen
            change = self.estimation.change
            p = float(own.p_go)
            said = f"{own.verdict.name}, P(go) {p:.3f}" if math.isfinite(p) else own.verdict.name
            reason = (f"UNKNOWN: the soil-change statistic reached {g:.1f}, at or above its suspect level "
                      f"{level:.1f} (1 false alarm per {change.suspect_frames:g} frames; a change is confirmed at "
                      f"{change.threshold:.1f}; held {self.suspect_hold_frames} frames after it falls below): the "
                      f"ground under the probe may no longer be segment {self.estimation.segment_index}'s soil, "
                      f"whose estimate said {said}")
            self._suspect_of = (assessment, unknown_assessment(assessment, (reason,)))
        return self._suspect_of[1]

    def _decide(self, seg, a, withheld: bool, sample, x: float):
        """The segment's decision at this frame (module notes); the :class:`DecisionEvent` of the
        frame or None."""
        if seg.new_segment:
            self._decided = None
        now = self._decisive.get(a.verdict) if a is not None and not withheld else None
        before = self._decided
        self._decided = now
        kind = None
        if now is not None and before is None:
            # a segment's events all follow its first ``decided`` (segments only grow)
            kind = "redecided" if self.decisions and self.decisions[-1].segment == seg.segment else "decided"
        elif now is not None and now != before:
            kind = "flipped"
        elif now is None and before is not None:
            kind = "lost"
        if kind is None:
            return None
        reason = "" if kind != "lost" else (a.reasons[0] if a is not None and a.reasons else "no assessment")
        event = DecisionEvent(kind=kind, segment=seg.segment, frame=self._frame, x_m=x,
                              time_s=float(sample.time_s), verdict=now if now is not None else before,
                              p_go=float(a.p_go) if a is not None else NAN, reason=reason)
        self.decisions.append(event)
        return event

    def _stale(self, assessment, kind: str):
        """``assessment`` as UNKNOWN with P(go) NaN: the probe is past what its estimate has seen
        (``kind``: ``held_up``, ``unloaded``, ``blind``, ``gap`` (m), ``gap_frames`` or ``reacquire``, as
        :meth:`step` found it)."""
        if self._stale_of is None or self._stale_of[0] is not assessment or self._stale_of[1] != kind:
            p = float(assessment.p_go)
            said = f"{assessment.verdict.name} there, P(go) {p:.3f}" if math.isfinite(p) else assessment.verdict.name
            if kind == "held_up":
                reason = (f"UNKNOWN: the camera saw the wheel out of contact under {self._off_ground[1]:.3g} N (the "
                          f"last sample the estimator took was at {self._taken_load:.3g} N): the ground holds it up "
                          f"where the estimate's soil sank it, so the estimate is of the ground behind ({said})")
            elif kind == "unloaded":
                reason = (f"UNKNOWN: the limb read {self._off_ground[1]:.3g} N where the last sample the estimator "
                          f"took carried {self._taken_load:.3g} N: the wheel left the ground the estimate's soil "
                          f"held it on, so the estimate is of the ground behind ({said})")
            elif kind == "reacquire":
                k = self._shrink_run
                reason = (f"UNKNOWN: the estimator has taken fewer than {k} samples since it was blind past its "
                          f"limit; the soil-change test needs {k} to tell whether the ground is still the "
                          f"estimate's ({said})")
            else:
                if kind == "blind":
                    limit, what = f"{self.stale_blind_m * 100:g} cm", "the camera has measured no frame over it"
                else:
                    limit = (f"{self.stale_after_m * 100:g} cm" if kind == "gap"
                             else f"{self.stale_after_frames} frames")
                    what = "frames failed, implausible or on the own rut"
                reason = (f"UNKNOWN: the probe is more than {limit} past the last sample the estimator could take "
                          f"({what}); the estimate is of the ground behind it ({said})")
            self._stale_of = (assessment, kind, unknown_assessment(assessment, (reason,)))
        return self._stale_of[2]

    def close(self, *, solve_pending: bool = False):
        """The last segment's final estimate (:meth:`terramech.segments.SegmentedEstimator.close`);
        by default the latest estimate as it stands, as a rover reports it at the end of a run."""
        return self.estimation.close(solve_pending=solve_pending)


#: The probe's sinkage floor, fraction of its radius (planner.SetpointConfig.sinkage_floor_m): 6 %,
#: 4.8 mm on the seed probe, about 2.5 mm of soil strip in the camera's view (the visible edge on
#: the rut sits near R (1 - cos((theta1 + theta2) / 2)), about half the sinkage ahead at a rebound
#: of 0.2), where the thin-strip bias of the soil edge has died out
#: (wheelsink.uncertainty.thin_strip_px: 0 beyond about 2 mm on the closed-loop cameras).
SINKAGE_FLOOR_FRAC = 0.06


def probe_chain(wheel, rover, *, prior_name: str, geometry_bias_share: float, detector=None,
                sinkage_limit_frac: float = 0.55, sinkage_floor_frac: float = SINKAGE_FLOOR_FRAC,
                excitation: str = "verdict", step_fraction: float = 0.3,
                initial_force_n: float | None = None, window: int = 100, solve_every: int = 5,
                assess_every: int = 5, slope_rad: float = 0.0, seam_aware: bool = True,
                slip_control: str = "schedule") -> OnboardChain:
    """The onboard chain of a probe wheel for a rover, as the simulator and the replay run it.

    Parameters
    ----------
    wheel : terramech.Wheel
        The probe wheel.
    rover : planner.RoverConfig
        The rover the verdicts are for (and the setpoint's baseline load).
    prior_name : str
        ``generic`` (:meth:`terramech.SoilPrior.generic` of sand) or a class of
        :data:`terramech.priors.PRIOR_CLASSES`.
    geometry_bias_share : float
        Run-constant share of a frame's geometry error (z and theta1 share one boundary line).
    detector : object with ``measure(frame)``, optional
    sinkage_limit_frac : float
        The probe's sinkage limit, fraction of its radius (0.55: theta1 about 63 deg, inside the
        model's range and the camera's view of the rim).
    sinkage_floor_frac : float
        The setpoint's sinkage floor, fraction of the radius (:data:`SINKAGE_FLOOR_FRAC`; 0: none).
    excitation, step_fraction, initial_force_n, slip_control
        The setpoint's (:class:`planner.SetpointConfig`, :class:`planner.ForceSetpoint`); an optimal
        excitation designs for this wheel (grousers included), the rover's passability model and
        the chain's own noise model (:func:`planner.excitation.design_for`).
    window, solve_every, assess_every, slope_rad, seam_aware
        The chain's (:class:`OnboardChain`).

    Raises
    ------
    planner.PlannerError
        A setpoint the rover cannot have. A prior name outside the classes: ValueError.
    """
    from terramech.estimate import MeasurementNoise, SoilPrior
    from terramech.priors import PRIOR_CLASSES, class_prior

    from .excitation import design_for
    from .passability import PassabilityModel
    from .setpoint import ForceSetpoint, SetpointConfig, baseline_load

    if prior_name == "generic":
        prior = SoilPrior.generic("sand")
    elif prior_name in PRIOR_CLASSES:
        prior = class_prior(prior_name, float(wheel.width_m))
    else:
        raise ValueError(f"prior {prior_name!r}: expected generic or one of {', '.join(PRIOR_CLASSES)}")
    radius = float(wheel.radius_m)
    noise = MeasurementNoise(fuse_sinkage=False, geometry_bias_share=geometry_bias_share)
    config = SetpointConfig(probe_sinkage_limit_m=sinkage_limit_frac * radius,
                            sinkage_floor_m=sinkage_floor_frac * radius, excitation=excitation,
                            step_fraction=step_fraction, slip_control=slip_control)
    design = design_for(wheel, rover, noise=noise) if excitation.startswith("optimal") else None
    setpoint = ForceSetpoint(baseline_load(rover, radius, float(wheel.width_m)), config, initial_force_n, design)
    return OnboardChain(wheel, prior=prior, noise=noise, window=window, solve_every=solve_every,
                        model=PassabilityModel(rover), setpoint=setpoint, detector=detector,
                        assess_every=assess_every, slope_rad=slope_rad, seam_aware=seam_aware)
