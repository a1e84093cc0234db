"""Soil estimates per soil segment: Kalman filter -> own-rut gate -> soil-change detector ->
window estimator restarted from its prior at each detected change.

One :class:`SegmentedEstimator` is the estimation half of the onboard chain
(:class:`planner.onboard.OnboardChain`), and :func:`terramech.offline.estimate_stream` runs the
same object on a recorded log, so a log that crosses a soil change gets one estimate per soil
instead of a blend that keeps the first soil.

A change of soil under the probe is not told to the estimator: it shows as a load the current
estimate's soil does not carry at the measured geometry (:class:`SoilChangeDetector`). The
estimate of the closed segment is the detector's :attr:`~SoilChangeDetector.reference`, the one
from before the first frame that did not fit (the latest one already starts to follow the new
soil).

Stages pass plain frozen dataclasses: :class:`~terramech.filter.FilteredSample` out of the
filter, :class:`SegmentStep` out of :meth:`SegmentedEstimator.push`, :class:`Segment` per soil.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field, replace

import numpy as np

from .estimate import MeasurementNoise, SoilEstimate, SoilPrior, WindowEstimator
from .filter import FilteredSample, FilteredStream
from .params import Wheel
from .stream import OwnRutGate

__all__ = ["SoilChangeDetector", "SegmentedEstimator", "SegmentStep", "Segment"]

NAN = float("nan")


class SoilChangeDetector:
    """Flags a change of soil under the probe from the load the current estimate predicts.

    At the measured (theta1, theta2, slip) the estimate's soil must carry the measured load. Its
    relative miss ``W_meas / W_pred - 1`` stays within a few per cent inside one soil (2 % load
    noise, the theta1 noise propagated through dW/dtheta1, the estimate's own error) and jumps
    by tens of per cent where the soil changes. ``run`` consecutive frames beyond
    ``max(rel_threshold, k_sigma x the theta1-propagated spread)`` make a change. The frames
    are tested against the estimate of the run's first frame (:attr:`reference`), not the
    latest one, which already starts to follow the new soil.

    Parameters
    ----------
    wheel : terramech.Wheel
    rel_threshold : float
        Smallest relative load miss that counts, -.
    k_sigma : float
        ... and at least this many sigmas of the miss from the entry angle's noise.
    run : int
        Consecutive frames needed.
    min_samples : int
        Samples the estimate must have used before it is trusted for this test.
    """

    def __init__(self, wheel, *, rel_threshold=0.15, k_sigma=4.0, run=6, min_samples=30):
        self.wheel, self.rel_threshold, self.k_sigma = wheel, rel_threshold, k_sigma
        self.run, self.min_samples = run, min_samples
        self._count = 0
        self._soil_of = (None, None)
        self.reference = None  #: the estimate the current run of misses is tested against

    @property
    def run_length(self) -> int:
        """Consecutive frames of the current run of misses (0: none)."""
        return self._count

    def update(self, estimate, record) -> bool:
        """True when this record completes a run of frames the estimate's soil does not explain.

        Parameters
        ----------
        estimate : SoilEstimate or None
            The latest estimate of the current segment.
        record : FilteredSample
            The frame's filter record (its raw geometry and readings are tested).
        """
        if self._count == 0:
            self.reference = estimate
        estimate = self.reference
        if estimate is None or not estimate.success or estimate.samples_used < self.min_samples:
            self._count = 0
            return False
        th1, th2 = record.raw_theta1_rad, record.raw_theta2_rad
        s1 = record.raw_theta1_std_rad
        W, slip = record.load_n, record.slip
        # raw values, not the filter's verdict: its gate also rejects the frames of load ramps,
        # and a run of six frames is this test's own guard against single outliers
        if not (record.status == "ok" and all(map(math.isfinite, (th1, th2, s1, W, slip))) and W > 0
                and 0.0 < th1 < math.pi / 2 and 0.0 <= th2 <= math.pi / 2 and 0.0 <= slip < 1.0):
            return False  # nothing to test on this frame; the run is neither broken nor extended
        if self._soil_of[0] is not estimate:
            self._soil_of = (estimate, _soil_inputs(estimate.to_soil()))
        form, params = self._soil_of[1]
        radius, width, th2 = float(self.wheel.radius_m), float(self.wheel.width_m), min(th2, th1)
        w0 = _load_at(form, np.array([th1]), slip, th2, params, radius, width)[0]
        # a negative load is no physical contact state (terramech.wheel_forces raises on it)
        if not math.isfinite(w0) or w0 <= 0:
            return False
        miss = W / w0 - 1.0
        # the threshold is at least rel_threshold: a smaller miss breaks the run whatever the
        # spread, so the two angles of the spread are evaluated only beyond it (most frames
        # are inside; the detector runs on every frame of a long log)
        beyond = abs(miss) > self.rel_threshold
        if beyond:
            th = np.array([max(th1 - s1, 1e-3), min(th1 + s1, math.pi / 2)])
            w = _load_at(form, th, slip, th2, params, radius, width)
            if not np.all(np.isfinite(w)) or np.any(w < 0.0):
                return False
            spread = 0.5 * abs(w[1] - w[0]) / w0
            beyond = abs(miss) > max(self.rel_threshold, self.k_sigma * math.hypot(spread, 0.02))
        if beyond:
            self._count += 1
        else:
            self._count = 0
        if self._count >= self.run:
            self._count = 0
            return True
        return False


_LOAD_FUNCTIONS: dict = {}


def _soil_inputs(soil) -> tuple[str, list[float]]:
    """A scalar Soil as (form, parameter values in the order of :func:`terramech.symbolic.forces_function`)."""
    from .symbolic import SymbolicSoil

    symbols = SymbolicSoil.bekker_symbols() if soil.form == "bekker" else SymbolicSoil.reece_symbols()
    return soil.form, [float(getattr(soil, p.name())) for p in symbols.parameters()]


def _load_at(form: str, theta1_rad: np.ndarray, slip: float, theta2_rad: float, params: list, radius_m: float,
             width_m: float) -> np.ndarray:
    """Normal load W (N) at three entry angles: the Wong-Reece model through its casadi form
    (:func:`terramech.symbolic.forces_function`, the same equations as
    :func:`terramech.wheel_forces`, at its default 16 nodes). Per frame this costs tens of
    microseconds where the vectorised numpy path, built for large batches, costs about a
    millisecond of call overhead: the detector runs on every frame of a 100 000-row log."""
    key = (form, theta1_rad.size, len(params))
    f = _LOAD_FUNCTIONS.get(key)
    if f is None:
        import casadi

        from .symbolic import forces_function

        # one vector of inputs, so a call converts two arrays instead of a dozen scalars
        one = forces_function(form)
        th, x = casadi.SX.sym("theta1", theta1_rad.size), casadi.SX.sym("x", 4 + len(params))
        rest = [x[i] for i in range(2, 2 + len(params))]
        load = [one(th[i], x[0], x[1], *rest, x[2 + len(params)], x[3 + len(params)])[0]
                for i in range(theta1_rad.size)]
        f = _LOAD_FUNCTIONS[key] = casadi.Function("detector_load", [th, x], [casadi.vertcat(*load)])
    out = f(theta1_rad, np.array([slip, theta2_rad, *params, radius_m, width_m]))
    return np.asarray(out).ravel()


@dataclass(frozen=True, eq=False)
class SegmentStep:
    """What one :meth:`SegmentedEstimator.push` gives.

    Attributes
    ----------
    record : FilteredSample
        The Kalman filter's record of the sample.
    own_rut : bool
        The frame's rear contact rides on the probe's own deeper rut (:class:`OwnRutGate`): the
        estimator skipped it.
    segment : int
        Index of the soil segment the sample belongs to (0, 1, ...).
    new_segment : bool
        This sample opened a new segment (a soil change was detected on it).
    estimate : SoilEstimate or None
        The segment's latest estimate with at least one sample used; None right after a change
        until the restarted estimator has one.
    solved : bool
        ``estimate`` is new at this sample (a solve used new samples).
    """

    record: FilteredSample
    own_rut: bool
    segment: int
    new_segment: bool
    estimate: SoilEstimate | None
    solved: bool


@dataclass(frozen=True, eq=False)
class Segment:
    """One stretch of the stream the change detector took for one soil.

    Attributes
    ----------
    index : int
        0, 1, ... in time order.
    start_time_s, end_time_s : float
        Times of its first and last sample, s.
    x_min_m, x_max_m : float
        Span of the logged carriage positions, m; NaN where the stream has none.
    samples : int
        Samples pushed in the segment (all of them, rejected ones included).
    usable : int
        Samples the segment's estimator accepted (passed its validation).
    rejected : dict
        Reason -> count of the segment's estimator: its validation rejects over the whole
        segment plus the estimate's ``gated_outlier`` (what ``estimate.json`` reports).
    estimate : SoilEstimate or None
        The segment's final estimate: for a closed segment the change detector's
        :attr:`~SoilChangeDetector.reference` (the estimate before the first frame of the new
        soil), for the last one the latest estimate (or the closing solve, :meth:`SegmentedEstimator.close`).
    """

    index: int
    start_time_s: float
    end_time_s: float
    x_min_m: float
    x_max_m: float
    samples: int
    usable: int
    rejected: dict = field(default_factory=dict)
    estimate: SoilEstimate | None = None

    @property
    def x_span_m(self) -> tuple[float, float] | None:
        """(min, max) position, m, or None where the stream logs none."""
        if math.isnan(self.x_min_m):
            return None
        return (self.x_min_m, self.x_max_m)


class _OpenSegment:
    """Accumulator of the segment being estimated (mutable; frozen as a :class:`Segment`)."""

    def __init__(self, index: int, estimator: WindowEstimator):
        self.index, self.estimator = index, estimator
        self.start_time_s = self.end_time_s = NAN
        self.x_min_m, self.x_max_m = math.inf, -math.inf
        self.samples = 0
        self.filled = False  # the window has been full once (SegmentedEstimator.offline_schedule)

    def add(self, time_s: float, x_m: float) -> None:
        if self.samples == 0:
            self.start_time_s = time_s
        self.end_time_s = time_s
        self.samples += 1
        if math.isfinite(x_m):
            self.x_min_m, self.x_max_m = min(self.x_min_m, x_m), max(self.x_max_m, x_m)

    def freeze(self, estimate: SoilEstimate | None) -> Segment:
        counts = Counter(self.estimator.rejected)
        validation = sum(counts.values())
        if estimate is not None and estimate.rejected.get("gated_outlier"):
            counts["gated_outlier"] = int(estimate.rejected["gated_outlier"])
        logged = math.isfinite(self.x_min_m)
        return Segment(index=self.index, start_time_s=self.start_time_s, end_time_s=self.end_time_s,
                       x_min_m=self.x_min_m if logged else NAN, x_max_m=self.x_max_m if logged else NAN,
                       samples=self.samples, usable=self.samples - validation, rejected=dict(counts),
                       estimate=estimate)


class SegmentedEstimator:
    """Kalman filter, own-rut gate, soil-change detector and a window estimator per segment.

    Parameters
    ----------
    wheel : Wheel
        Probe wheel.
    prior : SoilPrior, optional
        Each segment's estimator starts from it; default :meth:`SoilPrior.generic` ``("sand")``.
    noise : MeasurementNoise, optional
        The estimator's residual weighting.
    window : int
        Samples in the estimator's window.
    solve_every : int
        The estimator solves every this many accepted samples (``window`` for offline speed: the
        estimator still solves before a never-solved sample leaves the window).
    jit : bool
        Compile the estimator's model functions to C (:class:`WindowEstimator`).
    detect_changes : bool
        Run the soil-change detector (False: one segment, the whole stream).
    detector_options : dict, optional
        Keyword arguments of :class:`SoilChangeDetector`.
    offline_schedule : bool
        Extra solves for a sparse ``solve_every`` (the offline ``solve_every = window``), so that
        it gives what solving at every sample gives:

        * when a segment's window first fills: the samples then retire with the latents, Huber
          weights and gate of a full-window solve rather than of the solve on the first
          sample, near the prior (the estimator re-linearises its arrival cost, but a weight
          or gate from near the prior stays with a retired sample);
        * every ``min_samples // 3`` accepted samples until the segment's estimate has used the
          change detector's ``min_samples``: the detector trusts an estimate from then on, as
          online, instead of from the first full window (a soil shorter than a window would
          otherwise go unnoticed);
        * at the second frame of a run of load misses: the rest of the run is tested against,
          and a closed segment keeps, an estimate on the segment's samples so far (one frame
          of the new soil included, which the robust loss bounds) instead of one up to a
          window old.

        Off by default so the closed loop (``solve_every`` 5) stays as it was;
        :func:`terramech.offline.estimate_stream` turns it on.

    Notes
    -----
    Both the filter and the estimator get each sample: the estimator takes the raw sample (its
    own robust loss and gate; the filter's gate also drops the frames of fast load changes, the
    informative ones), relabelled ``own_rut`` where the gate flags it. The change detector tests
    the frames the own-rut gate passes.
    """

    def __init__(self, wheel: Wheel, prior: SoilPrior | None = None, *, noise: MeasurementNoise | None = None,
                 window: int = 100, solve_every: int = 5, jit: bool = False, detect_changes: bool = True,
                 detector_options: dict | None = None, offline_schedule: bool = False):
        self.wheel = wheel
        self.prior = prior if prior is not None else SoilPrior.generic("sand")
        self.noise, self.window, self.solve_every, self.jit = noise, window, solve_every, jit
        self.offline_schedule = bool(offline_schedule)
        self.stream = FilteredStream(keep=False)
        self.rut_gate = OwnRutGate(float(wheel.radius_m))
        self.change = SoilChangeDetector(wheel, **(detector_options or {})) if detect_changes else None
        # the offline schedule's cadence until the detector trusts a segment's estimate
        self._early_every = max(1, self.change.min_samples // 3) if self.change is not None else 1
        self._closed: list[Segment] = []
        self._open = _OpenSegment(0, self._new_estimator())
        self._last: SoilEstimate | None = None

    def _new_estimator(self) -> WindowEstimator:
        return WindowEstimator(self.wheel, self.prior, window=self.window, solve_every=self.solve_every,
                               noise=self.noise, jit=self.jit)

    @property
    def estimator(self) -> WindowEstimator:
        """The current segment's window estimator."""
        return self._open.estimator

    @property
    def estimate(self) -> SoilEstimate | None:
        """The current segment's latest estimate with samples used (None before one)."""
        return self._last

    @property
    def segment_index(self) -> int:
        """Index of the current segment."""
        return self._open.index

    @property
    def segments(self) -> list[Segment]:
        """Closed segments and the current one (with its latest estimate), in time order."""
        return self._closed + ([self._open.freeze(self._last)] if self._open.samples else [])

    def push(self, sample) -> SegmentStep:
        """Filter, gate and estimate one sample (a :class:`~terramech.stream.ProbeSample`)."""
        record = self.stream.push(sample)
        # a frame whose rear contact is on the deeper rut of a heavier pass measures that rut,
        # not the soil under the present load: the filter tracks it, the estimator skips it
        own_rut = self.rut_gate.push(record)
        new = False
        before = self._last
        if self.change is not None and not own_rut:
            if self.change.update(self._last, record):
                # the load the estimate predicts at the measured geometry has stopped matching
                # the load cell: the soil changed under the probe; estimate it afresh
                self._closed.append(self._open.freeze(self.change.reference))
                self._open = _OpenSegment(self._open.index + 1, self._new_estimator())
                self._last = before = None
                new = True
            elif self.offline_schedule and self.change.run_length == 2:
                # two misses in a row (one is an outlier's doing): test the rest of the run
                # against, and close a segment on, the segment's samples so far, not a solve
                # up to a window old
                fresh = self._solve_pending()
                if fresh is not None:
                    self.change.reference = fresh
        estimator = self._open.estimator
        est = estimator.push(replace(sample, status="own_rut") if own_rut else sample)
        if est.samples_used and est is not self._last:
            self._last = est
        if self.offline_schedule:
            if estimator.samples_in_window >= self.window and not self._open.filled:
                self._open.filled = True
                self._solve_pending()
            elif (self.change is not None and estimator.pending_samples >= self._early_every
                  and (self._last is None or self._last.samples_used < self.change.min_samples)):
                self._solve_pending()
        self._open.add(record.time_s, record.x_m)
        solved = self._last is not before
        return SegmentStep(record=record, own_rut=own_rut, segment=self._open.index, new_segment=new,
                           estimate=self._last, solved=solved)

    def _solve_pending(self) -> SoilEstimate | None:
        """Solve the current segment's window if it holds unused samples; the new estimate or None."""
        estimator = self._open.estimator
        if not estimator.pending_samples:
            return None
        est = estimator.estimate()
        if not est.samples_used:
            return None
        self._last = est
        return est

    def close(self, *, solve_pending: bool = True) -> SoilEstimate | None:
        """The current segment's final estimate.

        Parameters
        ----------
        solve_pending : bool
            Solve once more when accepted samples are still unused (``solve_every`` > 1); an
            estimator with no usable sample gives its prior's estimate. False: keep the latest
            estimate as it stands (what the closed loop reports at the end of a run).

        Returns
        -------
        SoilEstimate or None
            None only with ``solve_pending=False`` before any estimate. Also what :attr:`segments` reports for the last segment from now on (the estimator
            is left as it is, so pushing more samples afterwards continues the segment).
        """
        estimator = self._open.estimator
        if solve_pending and (self._last is None or estimator.pending_samples):
            est = estimator.estimate()
            if est.samples_used or self._last is None:
                self._last = est
        return self._last
