"""A Kalman filter over the probe's contact geometry, with gating, drop-outs and input checks.

State and model
---------------
``x = [z, theta1, theta2, dz/dt, dtheta1/dt, dtheta2/dt]`` (m, rad, rad, m/s, rad/s, rad/s),
constant velocity with white-noise acceleration of spectral density ``q`` per channel
(continuous model discretised exactly: Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]] per channel, the
same as ``filterpy.common.Q_continuous_white_noise``). ``dt`` comes from the sample times, so
irregular frame times are handled.

The measurement is ``[z, theta1, theta2]`` (H = [I 0]) with a diagonal R built from each
sample's ``sinkage_std_m``, ``theta1_std_rad``, ``theta2_std_rad`` (NaN -> the constructor
defaults, 0.3 mm and 0.5 deg as :class:`terramech.stream.StreamNoise`).

z and theta1 are tied by the geometry (z = r (1 - cos theta1), r the wheel radius) and a wrong
wheel-terrain boundary moves all three together. This filter keeps them as three separate
measured channels with independent noise: it does not know the wheel radius, the vision stage
reports only three 1-sigma figures (no correlation), and the per-frame noise of the simulated
streams is independent per channel. The price is that gross errors, which are correlated, are
gated on their joint 3-dof innovation rather than on a constraint residual.

Gating and recovery
-------------------
Before each update the innovation y = z - H x with S = H P H' + R is tested against the
chi-square quantile ``chi2.ppf(gate_probability, 3)`` (default probability 0.999, threshold
16.27); a sample that fails is counted (``gated_outlier``) and skipped (predict only).

A real jump of the geometry (a load step, a change of soil) would then be gated until the
predicted covariance had grown to reach it: six frames for a 10 mm jump at the default q, for ever
as q goes to zero. Two mechanisms prevent that lock-out:

* *Known load steps.* The filter sees the limb's load. When the measured load changes by more
  than ``load_step_frac`` (default 10 %, 3.5 sigma of the difference of two readings with 2 %
  force noise) from the last valid load, the position block of P is inflated by a jump prior of
  1-sigma ``load_jump_gain * |dW / W| * max(c_i |x_i|, sigma_i)`` per channel, c = (1, 1/2, 1/2).
  Bekker's z ~ W^(2/(2n+1)) moves the sinkage by 0.6 to 1 times the relative load change for
  n in 0.5 to 1.1 (2 times as n goes to 0), and the angles (~ sqrt(z)) by half of that, so the
  default gain 1 puts a real step within one sigma (two at worst), well inside the gate, while a
  gross outlier at the step is still gated where the sinkage is small compared with it.
* *Unexplained jumps (re-initialisation from agreeing gated samples).* Gated samples seed a
  candidate track: the first one initialises a fresh constant-velocity filter (position from the
  measurement, rates zero with the wide ``candidate_rate_std``, so the second sample sets the
  rates: a jump onto a ramp is followed too); each further gated sample must pass the
  candidate's own chi-square gate, else it restarts the candidate. When ``reinit_count``
  consecutive gated samples agree (default 3), the candidate replaces the main filter. A genuine
  jump costs ``reinit_count - 1`` gated frames; a false re-initialisation needs three gross
  outliers in a row (1e-3 at 10 % outliers) that also agree with each other to a fraction of a
  millimetre, and is itself undone the same way by the good frames that follow. Any accepted
  update of the main filter discards the candidate.

Dropped frames (NaN geometry, or a vision status other than ``"ok"``) and rejected samples are
predict-only steps: the state moves to the frame time and P grows; on dropped frames the
geometry is held inside what a wheel in contact allows (:meth:`GeometryFilter.hold_in_contact`).
When the track has taken no sample for longer than ``max_gap_s`` (10 s), one long gap or a run
of dropped frames, it restarts from the next usable frame.

Input checks
------------
A sample whose readings are invalid (NaN or inf load or slip, negative load, slip outside
(-1, 1) (skid s = omega R / v - 1 in (-1, 0], driving s = 1 - v / (omega R) in [0, 1)), inf
drawbar pull or torque) is not used for the update even if its geometry is good: the
record is suspect as a whole, and the estimator needs load and geometry together. The state is
still predicted to its time, and its valid readings pass through (invalid ones become NaN). A
sample with no usable time (NaN, not increasing) or that is not a sample at all changes nothing
and its record carries no estimate (NaN geometry, x and P). Geometry beyond 1e3 (m, rad) and
1-sigma outside [1e-9, 1e3] are rejected so that no product in the filter can overflow.

Using the filtered stream
-------------------------
Filtered values at consecutive frames are strongly correlated (each posterior carries most of the
previous one). The stream is meant for the planner and the limb controller. A soil estimator that
treats samples as independent must use the raw measurement (``raw_*`` fields, with the
``raw_*_std`` it was given) or decimate, and may use the gate decisions (``updated`` and
``reason``) to drop the outliers.

SI units throughout. Rejected input never raises from :meth:`FilteredStream.push`: the sample gets
a reason from :data:`REJECT_REASONS`, counted in :attr:`FilteredStream.counts`.

Reference: Simon, D. (2010), Kalman filtering with state constraints: a survey of linear and
nonlinear algorithms, IET Control Theory & Applications 4(8), 1303-1318.
"""
from __future__ import annotations

import math
import numbers
import time
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.stats import chi2

from .errors import TerramechError
from .stream import LIMB_STD_FIELDS as _LIMB_STD
from .stream import ProbeSample

# time_update is the benchmark's hook, importable from here but not part of the surface.
__all__ = ["GeometryFilter", "FilteredSample", "FilteredStream", "REJECT_REASONS"]

NAN = float("nan")

REJECT_REASONS = {
    "bad_type": "not a probe sample: a field is missing or not a number (status not a string); "
                "nothing done, no estimate in the record",
    "nan_input": "NaN or inf time, load or slip, or inf drawbar pull, torque or geometry; "
                 "a finite time is still predicted to, a non-finite one is not",
    "time_not_increasing": "sample time not after the previous sample's; nothing done, no estimate "
                           "in the record",
    "negative_load": "normal load below zero; predict only, load NaN in the record",
    "slip_out_of_range": "slip outside (-1, 1) (skid (-1, 0], driving [0, 1)); predict only, slip NaN in the record",
    "geometry_out_of_range": "|z| or an angle above 1e3 (m, rad): not a measurement; predict only",
    "bad_std": "a measurement 1-sigma outside [1e-9, 1e3] (m, rad), zero and negative included; "
               "predict only",
    "dropped_frame": "vision status not 'ok', or neither sinkage nor theta1 measured; predict only, the "
                     "covariance grows (a NaN theta2 alone, or a NaN theta1 beside a sinkage, is a "
                     "partial update on the measured channels)",
    "gated_outlier": "innovation outside the chi-square gate; predict only (may seed a re-initialisation)",
    "numeric_overflow": "the update would make the state non-finite (absurd magnitudes); predict only",
}

# Bounds that keep every product in the filter far inside double range (no overflow, no
# singular S), far outside any real measurement.
_MAX_GEOMETRY = 1e3
#: what a wheel in contact allows of (z, theta1, theta2), m and rad: a prediction is held inside it
_GEOMETRY_LOW = np.array([0.0, 0.0, -0.5 * math.pi])
_GEOMETRY_HIGH = np.array([math.inf, 0.5 * math.pi, 0.5 * math.pi])
_STD_RANGE = (1e-9, 1e3)
#: 1-sigma given to a geometry channel the sample does not measure (m or rad): no information
_UNMEASURED_STD = 1e3

# Channels of the measurement, in state order.
_DIM_Z = 3
_DIM_X = 6


@dataclass(frozen=True, slots=True, eq=False)
class FilteredSample:
    """One frame time of the filtered stream; field names of :class:`ProbeSample` where shared.

    Attributes
    ----------
    time_s : float
        Frame time, s (the input sample's time).
    sinkage_m, theta1_rad, theta2_rad : float
        Posterior geometry z (m), theta1, theta2 (rad) at ``time_s``; NaN when the record carries
        no estimate (before the first usable frame, or a sample whose time is unusable).
    sinkage_std_m, theta1_std_rad, theta2_std_rad : float
        Square roots of the posterior covariance diagonal, m and rad.
    load_n, slip, drawbar_pull_n, torque_nm : float
        The sample's readings after validation (N, -, N, N m); an invalid reading is NaN.
    status : str
        The input's vision status (``""`` for a non-sample).
    x : ndarray, shape (6,)
        Posterior state, read-only copy (m, rad, m/s, rad/s).
    P : ndarray, shape (6, 6)
        Posterior covariance, read-only copy.
    updated : bool
        True if the frame's measurement entered the estimate (an update or a re-initialisation).
    reason : str
        Key of :data:`REJECT_REASONS` when not updated, ``""`` when updated.
    nis : float
        Normalised innovation squared y' S^-1 y of the main filter; NaN when not computed
        (no measurement, or the frame that initialised the filter).
    raw_sinkage_m, raw_theta1_rad, raw_theta2_rad : float
        The measured geometry as given (NaN on a dropped frame).
    raw_sinkage_std_m, raw_theta1_std_rad, raw_theta2_std_rad : float
        The 1-sigma used for the raw measurement (defaults filled in), m and rad.
    x_m : float
        The sample's position along the track, m (NaN where it has none).
    load_std_n, drawbar_pull_std_n, torque_std_nm, slip_std : float
        The sample's limb 1-sigma figures as given (NaN: the consumer's default), passed on so
        the estimator sees them through the filter's records.
    sinkage_bias_m : float
        The sample's thin-strip bias scale as given (:attr:`terramech.ProbeSample.sinkage_bias_m`),
        passed on likewise.

    Notes
    -----
    Filtered values at consecutive frames are correlated; see the module notes before treating
    them as independent measurements. ``eq=False``: records compare by identity (they hold arrays).
    """

    time_s: float
    sinkage_m: float
    theta1_rad: float
    theta2_rad: float
    sinkage_std_m: float
    theta1_std_rad: float
    theta2_std_rad: float
    load_n: float
    slip: float
    drawbar_pull_n: float
    torque_nm: float
    status: str
    x: np.ndarray
    P: np.ndarray
    updated: bool
    reason: str
    nis: float
    raw_sinkage_m: float
    raw_theta1_rad: float
    raw_theta2_rad: float
    raw_sinkage_std_m: float
    raw_theta1_std_rad: float
    raw_theta2_std_rad: float
    x_m: float = NAN
    load_std_n: float = NAN
    drawbar_pull_std_n: float = NAN
    torque_std_nm: float = NAN
    slip_std: float = NAN
    sinkage_bias_m: float = NAN

    @property
    def frame_theta1_rad(self) -> float:
        """The frame's own entry angle where vision measured one, else the filter's, rad.

        What a guard on the present sinkage should read: after a load reversal the filter's
        constant-rate prediction runs on for a few frames (the soil bin's DLR patch: 36 mm of
        sinkage read for a true 20 mm), the measurement does not.
        """
        th1 = self.raw_theta1_rad
        if self.status == "ok" and math.isfinite(th1) and 0.0 < th1 < math.pi / 2:
            return float(th1)
        return float(self.theta1_rad)


def _position(sample) -> float:
    """The sample's ``x_m`` as a finite float, else NaN (a position is optional)."""
    v = getattr(sample, "x_m", NAN)
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        return NAN
    v = float(v)
    return v if math.isfinite(v) else NAN


def _read_only(array: np.ndarray) -> np.ndarray:
    out = array.copy()
    out.flags.writeable = False
    return out


_NAN_X = _read_only(np.full(_DIM_X, NAN))
_NAN_P = _read_only(np.full((_DIM_X, _DIM_X), NAN))


def _inv3(S: np.ndarray) -> np.ndarray:
    """Inverse of a 3x3 matrix by cofactors (S is symmetric positive definite here).

    Three times faster than ``np.linalg.inv`` on one small matrix, whose call overhead dominates.
    """
    (a, b, c), (d, e, f), (g, h, i) = S.tolist()
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    r = 1.0 / (a * A + b * B + c * C)
    return np.array(((A * r, (c * h - b * i) * r, (b * f - c * e) * r),
                     (B * r, (a * i - c * g) * r, (c * d - a * f) * r),
                     (C * r, (b * g - a * h) * r, (a * e - b * d) * r)))


# Relative jump of z, theta1, theta2 per relative jump of the sinkage: the angles go as sqrt(z).
_JUMP_SHAPE = np.array([1.0, 0.5, 0.5])
_EYE6 = np.eye(_DIM_X)
_SHIFT = np.eye(_DIM_X, k=_DIM_Z)


def _positive_triple(name: str, value) -> np.ndarray:
    array = np.broadcast_to(np.asarray(value, dtype=np.float64), (_DIM_Z,)).copy()
    if not np.all(np.isfinite(array) & (array > 0.0)):
        raise TerramechError(f"{name} = {value!r} must be positive and finite (one value or three)")
    return array


class GeometryFilter:
    """Constant-velocity Kalman filter on [z, theta1, theta2] and their rates, with a gate.

    The predict / update steps are ``filterpy.kalman.KalmanFilter``'s (Joseph-form covariance
    update), held in :attr:`kf`; this class adds the time-dependent F and Q, the chi-square gate,
    the load-step inflation and the re-initialisation from a candidate track. It takes validated
    numbers (finite, increasing time); :class:`FilteredStream` does the per-sample checks and
    never raises.

    Parameters
    ----------
    accel_psd : float or sequence of 3 floats
        Spectral density q of the white-noise acceleration for z (m^2/s^3), theta1 and theta2
        (rad^2/s^3). Defaults (1e-5, 5e-3, 1e-3) let the rates wander by about 1 mm/s,
        0.02 rad/s and 0.01 rad/s over a tenth of a second (sqrt(q dt)): the size of the
        slip-driven rate reversals in the simulated probe streams (sinkage rates of about
        2 mm/s turning round within a frame), while the 0.3 mm noise is still averaged over
        several frames.
    sinkage_std_m, theta1_std_rad, theta2_std_rad : float
        Measurement 1-sigma used when a sample gives NaN (default 0.3 mm, 0.5 deg).
    rate_std_init : float or sequence of 3 floats
        1-sigma of the rates when a track starts (they are not measured): m/s, rad/s, rad/s.
    candidate_rate_std : float or sequence of 3 floats
        The same for the candidate track of a re-initialisation. Wide (default 50 mm/s and
        1 rad/s): the geometry may be on a fast ramp (the limb shedding load at its sinkage
        guard moves theta1 by 2-7 deg per frame), so the candidate's second sample fixes its
        rates and only the third is a test (two-point track initiation).
    gate_probability : float or None
        Probability of the chi-square gate on the 3-dof innovation; None disables the gate.
    reinit_count : int or None
        Consecutive, mutually consistent gated samples that replace the track; None disables.
    load_step_frac : float or None
        Relative load change that counts as a load step (inflates P); None disables.
    load_jump_gain : float
        Jump 1-sigma per unit relative load change, relative to the current geometry.
    max_gap_s : float
        Longest time (s) the track is predicted without taking a sample (one gap, or a run of
        dropped and gated frames); past it the track restarts from the next usable frame (after
        10 s at the defaults the sinkage prior is already ~80 mm wide).

    Attributes
    ----------
    kf : filterpy.kalman.KalmanFilter
        The main track; ``x`` (6,), ``P`` (6, 6), ``F``, ``Q``, ``H``, ``R``, ``y``, ``S``,
        ``K`` are its textbook arrays, also readable here.
    nis : float
        y' S^-1 y of the last gate test.
    time_s : float
        Time of the state, s (NaN before the first sample).
    threshold : float
        Chi-square gate threshold on the NIS.
    reinitialisations, load_steps, track_losses : int
        Number of track re-initialisations, of detected load steps and of tracks dropped because
        a prediction overflowed.
    """

    dim_x = _DIM_X
    dim_z = _DIM_Z

    def __init__(
        self,
        *,
        accel_psd=(1e-5, 5e-3, 1e-3),
        sinkage_std_m: float = 0.3e-3,
        theta1_std_rad: float = math.radians(0.5),
        theta2_std_rad: float = math.radians(0.5),
        rate_std_init=(5e-3, 0.05, 0.05),
        candidate_rate_std=(0.05, 1.0, 1.0),
        gate_probability: float | None = 0.999,
        reinit_count: int | None = 3,
        load_step_frac: float | None = 0.1,
        load_jump_gain: float = 1.0,
        max_gap_s: float = 10.0,
    ) -> None:
        self.q = _positive_triple("accel_psd", accel_psd)
        self.default_std = _positive_triple("default measurement std",
                                            (sinkage_std_m, theta1_std_rad, theta2_std_rad))
        self.rate_std_init = _positive_triple("rate_std_init", rate_std_init)
        self.candidate_rate_std = _positive_triple("candidate_rate_std", candidate_rate_std)
        if gate_probability is None:
            self.threshold = math.inf
        elif not 0.0 < gate_probability < 1.0:
            raise TerramechError(f"gate_probability = {gate_probability!r} must be in (0, 1) or None")
        else:
            self.threshold = float(chi2.ppf(gate_probability, _DIM_Z))
        self.gate_probability = gate_probability
        if reinit_count is not None and (not isinstance(reinit_count, int) or reinit_count < 1):
            raise TerramechError(f"reinit_count = {reinit_count!r} must be a positive integer or None")
        self.reinit_count = reinit_count
        if load_step_frac is not None and not (load_step_frac > 0.0 and math.isfinite(load_step_frac)):
            raise TerramechError(f"load_step_frac = {load_step_frac!r} must be positive and finite or None")
        self.load_step_frac = load_step_frac
        if not (load_jump_gain >= 0.0 and math.isfinite(load_jump_gain)):
            raise TerramechError(f"load_jump_gain = {load_jump_gain!r} must be non-negative and finite")
        self.load_jump_gain = float(load_jump_gain)
        if not (max_gap_s > 0.0 and math.isfinite(max_gap_s)):
            raise TerramechError(f"max_gap_s = {max_gap_s!r} must be positive and finite")
        self.max_gap_s = float(max_gap_s)

        self.H = np.hstack([np.eye(_DIM_Z), np.zeros((_DIM_Z, _DIM_Z))])
        self.kf = self._new_track()
        self.nis = NAN
        self.time_s = NAN
        self._seen_s = NAN  # time of the last sample the track took (update, start, re-initialisation)
        self.initialised = False
        self.reinitialisations = 0
        self.load_steps = 0
        self.track_losses = 0
        self._dt = NAN
        diag_q = np.diag(self.q)
        zero = np.zeros((_DIM_Z, _DIM_Z))
        self._Q3 = np.block([[diag_q, zero], [zero, zero]])
        self._Q2 = np.block([[zero, diag_q], [diag_q, zero]])
        self._Q1 = np.block([[zero, zero], [zero, diag_q]])
        # The candidate track of the re-initialisation: a second filter, its time and its length.
        self._candidate = self._new_track()
        self._candidate_time = NAN
        self._candidate_count = 0

    def _new_track(self) -> KalmanFilter:
        kf = KalmanFilter(dim_x=_DIM_X, dim_z=_DIM_Z)
        kf.x = np.zeros(_DIM_X)
        kf.H = self.H
        # filterpy inverts S with np.linalg.inv, whose call overhead dominates on 3 x 3.
        kf.inv = _inv3
        return kf

    # The textbook names, read from the main track.
    x = property(lambda self: self.kf.x, doc="State (6,): m, rad, rad, m/s, rad/s, rad/s; never NaN.")
    P = property(lambda self: self.kf.P, doc="Covariance (6, 6) of x; never NaN.")
    F = property(lambda self: self.kf.F, doc="State transition of the last predict.")
    Q = property(lambda self: self.kf.Q, doc="Process noise of the last predict.")
    R = property(lambda self: self.kf.R, doc="Measurement noise of the last update (m^2, rad^2).")
    y = property(lambda self: self.kf.y, doc="Innovation of the last update.")
    S = property(lambda self: self.kf.S, doc="Innovation covariance of the last update.")
    K = property(lambda self: self.kf.K, doc="Kalman gain of the last update.")

    # -- model -----------------------------------------------------------------------------

    def transition_model(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """F and Q over ``dt`` (s): constant velocity, white-noise acceleration.

        Q is the exact discretisation q [[dt^3/3, dt^2/2], [dt^2/2, dt]] per channel (as
        ``filterpy.common.Q_continuous_white_noise``). The returned arrays are shared: do not
        modify them. A ``dt`` within 1e-9 relative of the previous one reuses its F and Q.
        """
        # Frame times i / rate differ from a constant dt only by rounding: reuse F and Q unless
        # dt really changed. Q is a polynomial in dt over three fixed matrices, cheaper than
        # building it entry by entry.
        if not abs(dt - self._dt) <= 1e-9 * dt:
            self._F_dt = _EYE6 + dt * _SHIFT
            self._Q_dt = (dt * dt * dt / 3.0) * self._Q3 + (dt * dt / 2.0) * self._Q2 + dt * self._Q1
            self._dt = dt
        return self._F_dt, self._Q_dt

    def _start(self, kf: KalmanFilter, z, R: np.ndarray, rate_std=None) -> None:
        # Position from the measurement, rates unknown (zero mean, rate_std_init).
        kf.x = np.concatenate([np.asarray(z, dtype=np.float64), np.zeros(_DIM_Z)])
        P = np.zeros((_DIM_X, _DIM_X))
        P[:_DIM_Z, :_DIM_Z] = R
        P[_DIM_Z:, _DIM_Z:] = np.diag((self.rate_std_init if rate_std is None else rate_std) ** 2)
        kf.P = P
        kf.R = R

    def initialise(self, time_s: float, z, R: np.ndarray) -> None:
        """Start the track at ``time_s`` (s) from measurement ``z`` with noise ``R``; rates zero."""
        self._start(self.kf, z, R)
        self.time_s = self._seen_s = float(time_s)
        self.initialised = True
        self._candidate_count = 0

    # -- the textbook steps ----------------------------------------------------------------

    def _predict(self, kf: KalmanFilter, dt: float) -> None:
        kf.F, kf.Q = self.transition_model(dt)
        kf.predict()

    def _update(self, kf: KalmanFilter, z, R: np.ndarray) -> None:
        kf.update(z, R=R)
        kf.R = R
        # Joseph form is symmetric in exact arithmetic; keep it so in floating point.
        kf.P = 0.5 * (kf.P + kf.P.T)

    @staticmethod
    def _nis(kf: KalmanFilter, z, R: np.ndarray) -> float:
        # filterpy has no gate: y and S computed here (H = [I 0] as a slice) before update.
        y = z - kf.x[:_DIM_Z]
        return float(y @ _inv3(kf.P[:_DIM_Z, :_DIM_Z] + R) @ y)

    @staticmethod
    def _finite(kf: KalmanFilter) -> bool:
        # One sum per array: any NaN or inf makes it non-finite.
        return math.isfinite(float(kf.x.sum())) and math.isfinite(float(kf.P.sum()))

    def predict(self, time_s: float) -> bool:
        """Move the state to ``time_s`` (s): x = F x, P = F P F' + Q.

        Returns True; False if the time since the last sample the track took exceeds
        ``max_gap_s`` (one long gap, or a run of dropped and gated frames): the track is then
        dropped (``initialised`` False, ``track_losses`` counted) and the next usable frame starts
        a new one, since a constant-velocity prediction that long carries no information.

        Raises
        ------
        TerramechError
            Not initialised, or ``time_s`` not finite and after the state's time.
        """
        dt = time_s - self.time_s
        if not self.initialised or not dt > 0.0 or not math.isfinite(dt):
            raise TerramechError(f"predict to time_s = {time_s!r}: the state is at {self.time_s!r} "
                                 f"(initialised: {self.initialised}); time must increase")
        self.time_s = float(time_s)
        if time_s - self._seen_s <= self.max_gap_s:
            self._predict(self.kf, dt)
            return True
        self.kf = self._new_track()
        self.initialised = False
        self._candidate_count = 0
        self.track_losses += 1
        return False

    def hold_in_contact(self) -> None:
        """Project the state's geometry onto what a wheel in contact allows (z >= 0, theta1 in
        [0, pi/2], |theta2| <= pi/2), zeroing the rate of a clipped channel: estimate projection
        onto inequality constraints (Simon 2010). For frames the camera lost: a rate the frames
        no longer confirm must not carry the state past the bound (on measured frames the
        filter's linear model is left as it is: the data hold it there)."""
        kf = self.kf
        x = kf.x
        low, high = x[:_DIM_Z] < _GEOMETRY_LOW, x[:_DIM_Z] > _GEOMETRY_HIGH
        if low.any() or high.any():
            x = x.copy()
            x[:_DIM_Z] = np.clip(x[:_DIM_Z], _GEOMETRY_LOW, _GEOMETRY_HIGH)
            x[_DIM_Z:][low | high] = 0.0
            kf.x = x

    def innovation(self, z, R: np.ndarray) -> float:
        """NIS y' S^-1 y of measurement ``z`` (3,) with noise ``R`` against the current state."""
        self.nis = self._nis(self.kf, z, R)
        return self.nis

    def update(self, z, R: np.ndarray) -> None:
        """Kalman update with measurement ``z`` (m, rad, rad) and noise ``R``, without a gate."""
        self._update(self.kf, z, R)

    def inflate_position(self, std) -> None:
        """Add independent jumps of 1-sigma ``std`` (m, rad, rad) to the geometry's covariance."""
        idx = np.arange(_DIM_Z)
        P = self.kf.P.copy()
        P[idx, idx] += np.asarray(std, dtype=np.float64) ** 2
        self.kf.P = P

    def load_step(self, relative_change: float) -> bool:
        """Inflate P for a load step of ``relative_change`` = |dW| / W if it exceeds the threshold.

        Returns True when the step was taken as one.
        """
        if self.load_step_frac is None or not self.initialised or not relative_change > self.load_step_frac:
            return False
        rel = min(relative_change, 1.0)
        scale = np.maximum(np.abs(self.kf.x[:_DIM_Z]) * _JUMP_SHAPE, self.default_std)
        self.inflate_position(self.load_jump_gain * rel * scale)
        self.load_steps += 1
        return True

    # -- gated measurement step ------------------------------------------------------------

    def correct(self, z, R: np.ndarray) -> tuple[str, float]:
        """Gate and apply one measurement ``z`` (m, rad, rad) with noise ``R`` after :meth:`predict`.

        Returns
        -------
        reason : str
            ``""`` after an update or a re-initialisation from the candidate track,
            ``"gated_outlier"`` for a gated sample, ``"numeric_overflow"`` if the update would
            leave x or P non-finite (state kept as it was).
        nis : float
            y' S^-1 y of the main filter (before any re-initialisation).
        """
        nis = self.innovation(z, R)
        if nis <= self.threshold:
            kf = self.kf
            x, P = kf.x, kf.P  # filterpy makes new arrays: these stay the prior
            self._update(kf, z, R)
            if not self._finite(kf):
                kf.x, kf.P = x, P
                return "numeric_overflow", nis
            self._candidate_count = 0
            self._seen_s = self.time_s
            return "", nis
        if self._feed_candidate(z, R):
            self._seen_s = self.time_s
            return "", nis
        return "gated_outlier", nis

    def _feed_candidate(self, z, R: np.ndarray) -> bool:
        if self.reinit_count is None:
            return False
        cand = self._candidate
        agrees = False
        if self._candidate_count:
            self._predict(cand, self.time_s - self._candidate_time)
            agrees = self._nis(cand, z, R) <= self.threshold
        if agrees:
            self._update(cand, z, R)
            self._candidate_count += 1
        else:
            self._start(cand, z, R, self.candidate_rate_std)
            self._candidate_count = 1
        self._candidate_time = self.time_s
        if not self._finite(cand):
            self._candidate_count = 0
            return False
        if self._candidate_count >= self.reinit_count:
            # The candidate becomes the track; the old track's filter is reused as the next candidate.
            self.kf, self._candidate = cand, self.kf
            self._candidate_count = 0
            self.reinitialisations += 1
            return True
        return False


# -- the streaming layer ---------------------------------------------------------------------

_NUMERIC_FIELDS = ("time_s", "sinkage_m", "theta1_rad", "theta2_rad", "load_n", "slip",
                   "drawbar_pull_n", "torque_nm", "sinkage_std_m", "theta1_std_rad", "theta2_std_rad")
_FAST_REAL = (float, int, np.float64, np.float32, np.int64)


def _read(sample) -> tuple | None:
    """The sample's numeric fields as floats and its status, or None if it is not a sample."""
    values = []
    for name in _NUMERIC_FIELDS:
        value = getattr(sample, name, None)
        if type(value) not in _FAST_REAL and (not isinstance(value, numbers.Real) or isinstance(value, bool)):
            return None
        values.append(float(value))
    status = getattr(sample, "status", None)
    if not isinstance(status, str):
        return None
    return (*values, status)


class FilteredStream:
    """Filters probe samples one at a time: one :class:`FilteredSample` per input, never raises.

    Parameters
    ----------
    source : iterable of ProbeSample, optional
        Iterating the stream filters this source lazily (once).
    geometry_filter : GeometryFilter, optional
        Default: ``GeometryFilter(**filter_options)``.
    keep : bool
        Keep every output in :attr:`samples` (set False on a long-running rover stream).
    **filter_options
        Passed to :class:`GeometryFilter` when ``geometry_filter`` is not given.

    Attributes
    ----------
    counts : collections.Counter
        Outputs per reason (keys of :data:`REJECT_REASONS`); ``counts["updated"]`` counts updates.
    samples : list of FilteredSample
        The outputs so far (if ``keep``).
    """

    def __init__(self, source: Iterable | None = None, *, geometry_filter: GeometryFilter | None = None,
                 keep: bool = True, **filter_options) -> None:
        if geometry_filter is not None and filter_options:
            raise TerramechError("give either geometry_filter or filter options, not both")
        self.filter = geometry_filter if geometry_filter is not None else GeometryFilter(**filter_options)
        self.counts: Counter = Counter()
        self.samples: list[FilteredSample] = []
        self.keep = keep
        self._default_std = tuple(self.filter.default_std.tolist())
        self._source = source
        self._last_time = -math.inf
        self._load_ref = NAN

    def __iter__(self) -> Iterator[FilteredSample]:
        source, self._source = self._source, None
        for sample in source if source is not None else ():
            yield self.push(sample)

    def run(self, samples: Iterable) -> list[FilteredSample]:
        """Push every sample; return their outputs in order."""
        return [self.push(sample) for sample in samples]

    def push(self, sample) -> FilteredSample:
        """Filter one sample (any object with :class:`ProbeSample`'s fields); never raises."""
        kf = self.filter
        fields = _read(sample)
        if fields is None:
            return self._emit(self._blank("bad_type", NAN, ""))
        t, z, th1, th2, load, slip, dp, torque, z_std, th1_std, th2_std, status = fields
        x_m = _position(sample)
        passed = (*(getattr(sample, k, NAN) for k in _LIMB_STD), getattr(sample, "sinkage_bias_m", NAN))
        raw = (z, th1, th2, z_std, th1_std, th2_std)
        if not math.isfinite(t):
            return self._emit(self._blank("nan_input", t, status, raw, x_m=x_m, passed=passed))
        if not t > self._last_time:
            return self._emit(self._blank("time_not_increasing", t, status, raw, x_m=x_m, passed=passed))
        self._last_time = t
        if kf.initialised:
            kf.predict(t)

        reason = ""
        if not (math.isfinite(load) and math.isfinite(slip)):
            reason = "nan_input"
        elif load < 0.0:
            reason = "negative_load"
        elif not -1.0 < slip < 1.0:
            reason = "slip_out_of_range"
        elif math.isinf(dp) or math.isinf(torque):
            reason = "nan_input"
        # A reading is passed on only when it is valid on its own.
        load_out = load if math.isfinite(load) and load >= 0.0 else NAN
        slip_out = slip if math.isfinite(slip) and -1.0 < slip < 1.0 else NAN
        dp_out = NAN if math.isinf(dp) else dp
        torque_out = NAN if math.isinf(torque) else torque

        if not math.isnan(load_out):
            ref = self._load_ref
            if not math.isnan(ref):
                kf.load_step(abs(load_out - ref) / ref if ref > 0.0 else (math.inf if load_out > 0.0 else 0.0))
            self._load_ref = load_out

        d = self._default_std
        std = (d[0] if math.isnan(z_std) else z_std, d[1] if math.isnan(th1_std) else th1_std,
               d[2] if math.isnan(th2_std) else th2_std)
        raw = (z, th1, th2, *std)
        updated, nis = False, NAN
        if not reason:
            if status != "ok" or (math.isnan(z) and math.isnan(th1)):
                reason = "dropped_frame"
            elif math.isinf(z) or math.isinf(th1) or math.isinf(th2):
                reason = "nan_input"
            elif not all(math.isnan(v) or abs(v) <= _MAX_GEOMETRY for v in (z, th1, th2)):
                reason = "geometry_out_of_range"
            elif not all(_STD_RANGE[0] <= s <= _STD_RANGE[1] for s in std):
                reason = "bad_std"
            else:
                # A channel the rig does not measure (no departure angle on a force-only rig, no
                # angles from a sinkage sensor) enters with an uninformative variance at the
                # predicted value: the update then uses the measured channels only (the limit of
                # R -> inf for that row), and the track and its gate carry on.
                zv = np.array((z, th1, th2))
                var = np.array((std[0] * std[0], std[1] * std[1], std[2] * std[2]))
                missing = np.isnan(zv)
                if missing.any():
                    zv[missing] = kf.x[:_DIM_Z][missing] if kf.initialised else 0.0
                    var[missing] = _UNMEASURED_STD**2
                R = np.diag(var)
                if not kf.initialised:
                    kf.initialise(t, zv, R)
                    updated = True
                else:
                    reason, nis = kf.correct(zv, R)
                    updated = not reason
        if not kf.initialised:
            return self._emit(self._blank(reason, t, status, raw, load_out, slip_out, dp_out, torque_out, x_m,
                                          passed))
        if reason == "dropped_frame":
            kf.hold_in_contact()
        x, P = kf.x, kf.P
        var = P.diagonal().tolist()
        xs = x.tolist()
        out = FilteredSample(
            t, xs[0], xs[1], xs[2], math.sqrt(var[0]), math.sqrt(var[1]), math.sqrt(var[2]),
            load_out, slip_out, dp_out, torque_out, status,
            _read_only(x), _read_only(P), updated, reason, nis, *raw, x_m, *passed)
        return self._emit(out)

    @staticmethod
    def _blank(reason: str, t: float, status: str, raw=(NAN,) * 6, load=NAN, slip=NAN, dp=NAN,
               torque=NAN, x_m=NAN, passed=(NAN,) * 5) -> FilteredSample:
        """A record without an estimate (no usable time, or before the first usable frame)."""
        return FilteredSample(t, NAN, NAN, NAN, NAN, NAN, NAN, load, slip, dp, torque, status,
                              _NAN_X, _NAN_P, not reason, reason, NAN, *raw, x_m, *passed)

    def _emit(self, out: FilteredSample) -> FilteredSample:
        self.counts[out.reason or "updated"] += 1
        if self.keep:
            self.samples.append(out)
        return out


def time_update(n: int = 5000, seed: int = 0) -> dict:
    """Mean wall time of the filter steps, microseconds (a benchmark, not a test).

    Runs ``n`` frames of a noisy constant-velocity stream at 10 Hz.

    Returns
    -------
    dict
        ``predict_update_us``: :meth:`GeometryFilter.predict` + :meth:`GeometryFilter.correct`;
        ``predict_us``: predict only; ``push_us``: :meth:`FilteredStream.push` of a
        :class:`ProbeSample` (checks, filter and output record); ``n``.
    """
    rng = np.random.default_rng(seed)
    times = 0.1 * np.arange(1, n + 1)
    truth = np.array([0.02, 0.5, 0.2]) + 1e-3 * np.cumsum(rng.normal(size=(n, _DIM_Z)), axis=0)
    std = np.array([0.3e-3, math.radians(0.5), math.radians(0.5)])
    meas = truth + std * rng.normal(size=(n, _DIM_Z))
    R = np.diag(std**2)

    kf = GeometryFilter()
    kf.initialise(0.0, meas[0], R)
    start = time.perf_counter()
    for i in range(n):
        kf.predict(times[i])
        kf.correct(meas[i], R)
    t_update = time.perf_counter() - start

    kf = GeometryFilter(max_gap_s=2.0 * times[-1])  # predict-only for all n frames
    kf.initialise(0.0, meas[0], R)
    start = time.perf_counter()
    for i in range(n):
        kf.predict(times[i])
    t_predict = time.perf_counter() - start

    samples = [ProbeSample(time_s=float(times[i]), sinkage_m=float(meas[i, 0]), theta1_rad=float(meas[i, 1]),
                           theta2_rad=float(meas[i, 2]), load_n=40.0, slip=0.2) for i in range(n)]
    stream = FilteredStream(keep=False)
    start = time.perf_counter()
    for sample in samples:
        stream.push(sample)
    t_push = time.perf_counter() - start
    return {"predict_update_us": 1e6 * t_update / n, "predict_us": 1e6 * t_predict / n,
            "push_us": 1e6 * t_push / n, "n": n}
