"""Soil estimates per soil segment: Kalman filter -> own-rut gate -> soil-change detector ->
window estimator restarted from its prior at each detected change.

One :class:`SegmentedEstimator` is the estimation half of the onboard chain
(:class:`planner.onboard.OnboardChain`), and :func:`terramech.offline.estimate_stream` runs the
same object on a recorded log, so a log that crosses a soil change gets one estimate per soil
instead of a blend that keeps the first soil.

A change of soil under the probe is not told to the estimator: it shows as forces (load, and
drawbar pull and torque where measured) the current estimate's soil does not produce at the
measured geometry, found by a sequential test on those innovations (:class:`SoilChangeDetector`). The
estimate of the closed segment is the detector's :attr:`~SoilChangeDetector.reference`, the one
from before the first frame that did not fit (the latest one already starts to follow the new
soil).

Stages pass plain frozen dataclasses: :class:`~terramech.filter.FilteredSample` out of the
filter, :class:`SegmentStep` out of :meth:`SegmentedEstimator.push`, :class:`Segment` per soil.
"""
from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from .estimate import (
    PARAMETER_NAMES,
    SERIAL_MIN_PAIRS,
    SERIAL_RHO_MAX,
    MeasurementNoise,
    SoilEstimate,
    SoilPrior,
    WindowEstimator,
    prepare_sample,
)
from .filter import FilteredSample, FilteredStream
from .params import Wheel
from .stream import OwnRutGate

__all__ = ["SoilChangeDetector", "SegmentedEstimator", "SegmentStep", "Segment", "SUSPECT_FRAMES"]

NAN = float("nan")

#: 1 / alpha_s of the detector's suspect level, frames (:class:`SoilChangeDetector`, "Suspect level")
SUSPECT_FRAMES = 500.0


class SoilChangeDetector:
    """Flags a change of soil under the probe: a windowed GLR test on the innovations of every
    measured force channel against what the current estimate predicts.

    Innovation (one frame k)
        r_k = y_k - h(theta_hat; u_k), y = (W, DP, T) as measured (channels not measured drop
        out), u_k = (theta1_k, s_k, theta2_k) the measured geometry and slip read as the
        estimator reads them (:func:`terramech.estimate.prepare_sample`: theta1 fused with the
        sinkage), h the estimator's own Wong-Reece model (:mod:`terramech.estimate`, Bekker
        with k_eq at the probe width and n = n0 + n1 s), theta_hat the reference estimate in
        estimation coordinates. Within one soil, to first order,

            r_k ~ N(0, R_k + G_k P G_k'),   R_k = Sigma_y,k + H_k Sigma_u,k H_k',

        Sigma_y the estimate's learned force noise (:attr:`SoilEstimate.noise_scale`: a_c times
        the nominal variance plus b_c (f W)^2, as :class:`~terramech.estimate.MeasurementNoise`),
        H = dh/du with Sigma_u the geometry and slip variances, G = dh/dtheta and P the
        estimate's covariance (``est_covariance``). The parameter error theta - theta_hat is
        one draw shared by every frame, so it is not white noise: it is kept as a shared
        Gaussian nuisance, marginalised in the window sums below. An early, uncertain estimate
        (large P) therefore needs a larger miss, and P alone bounds how far any persistent
        miss can drive the statistic: |sum r|^2 grows as L^2, and so does (sum G) P (sum G)'.
        The load channel is read on the variance-stabilised scale asinh(W / w0) of its noise
        model (:func:`_innovations`), where a wide k_eq belief is the spread in ln W it is, not
        a linear spread reaching below zero load. On six seeded seamless streams (300 frames,
        default stream noise; 1574 tested frames) the suspect level was passed on no frame with
        either scale and no alarm came.

    Robustness (Huber 1964, on isolated misses)
        Each r_k is shrunk to norm c_m in its own whitened metric (C_k = R_k + G_k P G_k'),
        c_m^2 the 99 % quantile of chi2(m) for the frame's m channels, unless the
        :data:`SHRINK_RUN` (4) frames up to it all miss by more (then to the smallest of their
        norms): a gross geometry outlier counts as a 2.6-3.4 sigma frame, no more, while a soil
        change, which misses on every frame, counts in full from its fourth frame. Shrinking
        every frame would cap a persistent miss too: with the shared P term the statistic of a
        clipped miss tends to c_m^2 C / (G P G'), below h when P is not small.

    Statistic (Basseville & Nikiforov 1993, sec. 2.4.3 and 7.2: GLR for a change of unknown
    magnitude and direction in the mean of a Gaussian vector; windowed as in Willsky & Jones 1976)
        The change is a mean shift nu of the innovations from the change time j on. Over the
        last L = k - j + 1 frames, S_L = sum_{i=j..k} r_i and

            V_L = sum_i R_i + (sum_i G_i) P (sum_i G_i)',
            T_L = S_L' V_L^-1 S_L  (twice the log GLR of nu != 0 against nu = 0),
            g_k = max_{1 <= L <= M} T_L,   alarm when g_k >= h_m.

        Under no change T_L ~ chi2(m) for each L. By the union bound over the M windows the
        per-frame false-alarm probability is at most alpha = M chi2_m.sf(h_m), so with
        h_m = chi2_m.isf(alpha / M) and alpha = 1 / ``false_alarm_frames``, P(false alarm
        within N frames) <= N alpha, and the average run length to a false alarm is at least
        about 1 / alpha frames (Lorden 1971 relates ARL and per-frame rate for such tests).

    Operating point
        ``false_alarm_frames`` = 1e5 (2.8 h at 10 Hz; a 1000-frame closed-loop run then has at
        most 1 % false-alarm probability under the noise model, leaving the rest of the 5 % budget
        to model error) and M = 20 frames: h = 25.3 / 29.0 / 32.1 for 1 / 2 / 3 channels.
        A sustained shift of noncentrality lambda = nu' R^-1 nu per frame is found after about
        h / lambda frames (ignoring P), so within 10 frames for a shift of 1.6-1.8 sigma per
        frame (a 3-4 % load miss at the nominal 2 % noise, W alone); a single clipped outlier
        (at most c_m^2 = 6.6-11.3) and two of them in a row cannot alarm (at most 2 c_m^2 < h
        where G P G' << R). A clear change
        (tens of sigmas) alarms on its fourth frame (:data:`SHRINK_RUN`). Ten times more false
        alarms (one per 1e4 frames) would cut h by 15-18 % (20.8 / 24.4 / 27.3), so the delay
        by the same share only: a rare false alarm is cheap in delay, which is why it is set rare.

    Suspect level (seam-aware verdicts, :class:`planner.onboard.OnboardChain`)
        A second, lower level s_m = chi2_m.isf(alpha_s / M), alpha_s = 1 / ``suspect_frames``, by
        the same union bound: g_k >= s_m on at most alpha_s of the frames of one soil. It does
        not close the segment; it says the window has started to miss, so the estimate may
        already be the soil behind the probe (:attr:`suspect`, :attr:`suspect_ratio`).
        ``suspect_frames`` = 500: s = 15.1 / 18.4 / 21.1 for 1 / 2 / 3 channels, 60-66 % of h, so a
        sustained shift reaches it in about 0.6 of the alarm's delay, and a clear change, whose
        first frames are Huber-shrunk to c_m^2 each, on its second frame with three channels
        (2 c_m^2 = 22.7) and its third with fewer (3 c_m^2 = 19.9 / 27.6), where the alarm takes
        the fourth (:data:`SHRINK_RUN`; less where G P G' is not small). Measured on six seeded seamless streams of
        300 frames (0.5-3x nominal noise, 10 % outliers, force and load noise, W alone, white and
        loop-correlated camera errors; ``tests/terramech/test_segments_suspect.py`` keeps a short
        one), the statistic was at or above it on 35 of 1659 tested frames (2.1 %), all on two
        streams, 31 of them in two runs of 13-18 frames where the load first stepped to 0.7 of its
        base, a load the window had not yet held (ratio at most 1.5, no alarm): a persistent miss
        of the estimate, not noise, which no level between 1 per 100
        (3.3 % of the frames) and 1 per 1000 (1.9 %) removes; the warning level chi2_m.ppf(0.99)
        (6.6 / 9.2 / 11.3) was passed on 14 % of them, each such frame an UNKNOWN verdict.

    Serially correlated, mis-scaled noise (``calibrate``)
        A camera's frame errors are correlated from frame to frame (the closed loops: lag-1
        autocorrelation 0.4-0.9, correlation time about 7 frames) and its reported 1-sigmas are
        0.5-2x off: read as independent frames of the stated R, a 20-frame window sum is about
        five times as variable as V_L says and the union bound fails (on AR(1) innovations of a
        7-frame correlation time, 57 alarms per 1000 frames at a threshold set for one). So the
        test reads the innovations' own scale and autocorrelation off the frames it has passed:
        each tested frame's innovation, whitened by its predictive C_k = R_k + G_k P G_k', joins
        a history of ``history`` frames; the frames older than the window (those the current
        windows do not hold) and not tested during a run of warnings give s2 (their robust
        mean square per channel, at least 1) and an ARMA(1, 1) autocorrelation c rho^k
        (:func:`_calibration`, read as :meth:`terramech.estimate.WindowEstimator._serial_factors`
        reads the estimator's residuals), and the window variance becomes
        V_L = s2 sum_i sum_j corr(i, j) (R_i + R_j) / 2 + (sum G) P (sum G)' (:func:`_sum_weights`),
        which keeps T_L ~ chi2(m) and so the threshold. Until the history holds pairs of frames
        the autocorrelation is mixed with a prior worth ``prior_frames`` pairs: the project
        camera's 7-frame correlation time where the noise model declares a camera bias
        (``geometry_bias_share`` > 0, :data:`CAMERA_CORRELATION_FRAMES`), independent frames
        otherwise. The cost is delay on correlated streams, not on white ones (s2 = 1, c = 0
        there): a shift must beat the correlated noise of its window.

    A change of shear strength that leaves the load alike still shows in DP and T where they
    are measured; with W only, it is invisible to any test (the load does not see it).

    The frames are tested against :attr:`reference`, the estimate at the start of the current
    run of evidence (the latest estimate already starts to follow the new soil): the reference
    follows the latest estimate while g_k stays below the warning level chi2_m.ppf(0.99)
    (:attr:`run_length` 0), and is held while it is above. After an alarm the window is emptied
    (the new segment starts with a new estimator).

    Parameters
    ----------
    wheel : terramech.Wheel
    noise : MeasurementNoise, optional
        Nominal noise of the readings (the estimator's; default ``MeasurementNoise()``), scaled by
        the estimate's learned ``noise_scale``.
    window : int
        M, longest window of the GLR, frames.
    false_alarm_frames : float
        1 / alpha, the bound on the per-frame false-alarm rate above, frames.
    suspect_frames : float or None
        1 / alpha_s, the same bound for the suspect level (above), frames; None: no suspect level
        (:attr:`suspect` always False). Above ``false_alarm_frames`` the level is above the
        alarm's and a change is confirmed before it is suspected.
    min_samples : int
        Samples the estimate must have used before it is tested against (its covariance carries
        its uncertainty; this only keeps the first few Gauss-Newton covariances out).
    nodes : int
        Gauss-Legendre nodes of the model (the estimator's default 8).
    calibrate : bool
        Read the innovations' scale and serial correlation off the history (above); False: the
        model's R and independent frames.
    history : int
        Frames of whitened innovations kept for the calibration.
    prior_correlation_frames : float, optional
        Integrated correlation time tau >= 1 of the prior autocorrelation, frames
        (rho = (tau - 1) / (tau + 1), c = 1); default as above.
    prior_frames : float
        Weight of that prior, in pairs of frames.
    own_rut : str
        ``"latent"``: frames on an older, deeper rut are tested with theta2 latent
        (:meth:`update`); ``"skip"``: not tested (a change to a firmer soil then goes unseen while
        the wheel climbs out of the old soil's rut).
    """

    def __init__(self, wheel, *, noise=None, window=20, false_alarm_frames=1e5, suspect_frames=SUSPECT_FRAMES,
                 min_samples=20, nodes=8, calibrate=True, history=100, prior_correlation_frames=None,
                 prior_frames=20.0, own_rut="latent"):
        from scipy.stats import chi2

        if not (isinstance(window, int) and window >= 2):
            raise ValueError(f"window = {window!r} must be a whole number of frames >= 2")
        if not (math.isfinite(false_alarm_frames) and false_alarm_frames > window):
            raise ValueError(f"false_alarm_frames = {false_alarm_frames!r} must be finite and > window")
        self.wheel = wheel
        self.noise = noise if noise is not None else MeasurementNoise()
        self.window, self.false_alarm_frames = window, float(false_alarm_frames)
        self.min_samples, self.nodes = min_samples, nodes
        alpha = 1.0 / self.false_alarm_frames
        #: alarm threshold h_m and warning level per number of channels m (index m)
        self.thresholds = np.array([math.inf] + [float(chi2.isf(alpha / window, m)) for m in (1, 2, 3)])
        self.warn_levels = np.array([math.inf] + [float(chi2.ppf(0.99, m)) for m in (1, 2, 3)])
        if suspect_frames is not None and not (math.isfinite(suspect_frames) and suspect_frames > window):
            raise ValueError(f"suspect_frames = {suspect_frames!r} must be None or finite and > window")
        self.suspect_frames = None if suspect_frames is None else float(suspect_frames)
        #: suspect level s_m per number of channels m (index m; inf: none)
        self.suspect_levels = (np.full(4, math.inf) if suspect_frames is None else np.array(
            [math.inf] + [float(chi2.isf(1.0 / self.suspect_frames / window, m)) for m in (1, 2, 3)]))
        self._clip2 = self.warn_levels.copy()  # c_m^2, the Huber radius of one frame
        self._radius = float(wheel.radius_m)
        if not (isinstance(history, int) and history >= 0):
            raise ValueError(f"history = {history!r} must be a whole number of frames >= 0")
        if prior_correlation_frames is None:
            # a declared run-constant camera bias is the camera whose errors were measured
            # correlated (wheelsink.uncertainty: bias share 0.3, correlation time 7 frames)
            prior_correlation_frames = CAMERA_CORRELATION_FRAMES if self.noise.geometry_bias_share > 0.0 else 1.0
        if not (math.isfinite(prior_correlation_frames) and prior_correlation_frames >= 1.0):
            raise ValueError(f"prior_correlation_frames = {prior_correlation_frames!r} must be finite and >= 1")
        if not (math.isfinite(prior_frames) and prior_frames >= 0.0):
            raise ValueError(f"prior_frames = {prior_frames!r} must be finite and >= 0")
        if own_rut not in ("latent", "skip"):
            raise ValueError(f"own_rut = {own_rut!r} is not one of ['latent', 'skip']")
        self.own_rut = own_rut
        self.calibrate, self.prior_frames = bool(calibrate), float(prior_frames)
        self.prior_correlation_frames = float(prior_correlation_frames)
        self._prior_rho = (self.prior_correlation_frames - 1.0) / (self.prior_correlation_frames + 1.0)
        self._history: deque = deque(maxlen=history)
        self._frame_no = 0
        self.calibration = (1.0, 0.0, 0.0)  #: (s2, c, rho) the last tested frame used (:func:`_calibration`)
        self._rows: deque = deque(maxlen=window)
        self._frames: deque = deque(maxlen=window)  # (r, R, G, present) per row against _evaluated
        self._evaluated = None
        self._count = 0
        self.reference = None  #: the estimate the current run of evidence is tested against
        self.statistic = 0.0  #: g_k of the last tested frame
        self.threshold = math.inf  #: h_m of the last tested frame
        self.change_frames = 0  #: L at the maximum of the last tested frame (frames since the change, estimated)
        self.suspect_level = math.inf  #: s_m of the last tested frame
        self.alarm_frames = 0  #: L at the last alarm (the frames of the new soil the closed segment holds, estimated)

    @property
    def suspect_ratio(self) -> float:
        """g_k / s_m of the last tested frame (0 before one, after an alarm and without a level)."""
        return self.statistic / self.suspect_level if math.isfinite(self.suspect_level) else 0.0

    @property
    def suspect(self) -> bool:
        """The last tested frame's g_k is at or above the suspect level s_m (class notes)."""
        return self.suspect_ratio >= 1.0

    @property
    def run_length(self) -> int:
        """Consecutive tested frames with g_k above the warning level (0: none)."""
        return self._count

    def reset(self) -> None:
        """Empty the window and the run (a new segment)."""
        self._rows.clear()
        self._frames.clear()
        self._history.clear()
        self._evaluated = None
        self._count = 0
        self.statistic, self.threshold, self.change_frames = 0.0, math.inf, 0
        self.suspect_level = math.inf

    def update(self, estimate, record, own_rut: bool = False) -> bool:
        """True when the window's innovations reject the reference estimate's soil (an alarm).

        Parameters
        ----------
        estimate : SoilEstimate or None
            The latest estimate of the current segment.
        record : FilteredSample
            The frame's filter record (its raw geometry and readings are tested, whatever the
            filter's own gate said: that gate also rejects the informative frames of load ramps).
        own_rut : bool
            The frame's rear contact rides on an older, deeper rut (:class:`OwnRutGate`): with
            ``own_rut="latent"`` it is tested with its departure angle latent under the rebound
            prior (:func:`terramech.estimate.prepare_sample` on a NaN theta2: the measured rear
            is the old rut floor, the front is the soil's) and kept out of the calibration
            history; with ``own_rut="skip"`` it is not tested.

        Returns
        -------
        bool
            An alarm on this frame; the window is then emptied and :attr:`reference` is the
            estimate of the soil before the change.
        """
        if self._count == 0:
            self.reference = estimate
        self._frame_no += 1
        if own_rut and self.own_rut == "skip":
            return False
        row, _ = prepare_sample(_RawRecord(record, own_rut), self.noise, self._radius)
        if row is None:
            return False  # nothing to test on this frame; the run is neither broken nor extended
        self._rows.append(row)
        ref = self.reference
        if ref is None or not ref.success or ref.samples_used < self.min_samples:
            self._count = 0
            return False
        if self._evaluated is not ref:
            fresh = _innovations(ref, np.array(self._rows), self.noise, self.wheel, self.nodes)
            self._frames.clear()
            self._frames.extend(f for f in fresh if f is not None)
            self._evaluated = ref
            newest = fresh[-1]
        else:
            newest = _innovations(ref, row[None, :], self.noise, self.wheel, self.nodes)[0]
            if newest is not None:
                self._frames.append(newest)
        calibration = self.calibration = self._calibrate(newest, ref.est_covariance, own_rut)
        g, m, length = _window_glr(list(self._frames), ref.est_covariance, self._clip2, self.thresholds, calibration)
        self.statistic, self.threshold, self.change_frames = g, float(self.thresholds[m]), length
        self.suspect_level = float(self.suspect_levels[m])
        if g >= self.threshold:
            self.alarm_frames = length
            self.reset()
            return True
        self._count = self._count + 1 if g >= self.warn_levels[m] else 0
        return False

    def _calibrate(self, newest, P, own_rut: bool) -> tuple[float, float, float]:
        """Adds the newest frame's whitened innovation to the history and reads (s2, c, rho) off
        the history frames older than the window (:func:`_calibration`); (1, 0, 0) when off.

        Frames tested during a run of warnings are left out (they may be the new soil's: a
        change in progress must not teach the test its own size)."""
        if not self.calibrate:
            return (1.0, 0.0, 0.0)
        if newest is not None and self._count == 0 and not own_rut:
            r, R, G, present = newest
            C = R + G @ P @ G.T
            C = np.where(present[:, None] & present[None, :], C, np.eye(3))
            try:
                d = np.linalg.solve(np.linalg.cholesky(C), r)
            except np.linalg.LinAlgError:
                d = None
            if d is not None and np.all(np.isfinite(d)):
                self._history.append((self._frame_no, d, int(present.sum())))
        old = [h for h in self._history if h[0] <= self._frame_no - self.window]
        return _calibration(old, self._clip2, self._prior_rho, self.prior_frames)


#: integrated correlation time of the project camera's frame errors, frames (the vision study,
#: wheelsink.uncertainty.CORRELATION_FRAMES): the detector's prior where the noise model declares
#: a camera bias (:class:`SoilChangeDetector`)
CAMERA_CORRELATION_FRAMES = 7.0

#: consecutive frames that must all miss beyond the Huber radius before a frame's innovation
#: counts in full (:func:`_window_glr`): at a 10 % outlier rate four outliers in a row occur on
#: 1e-4 of the frames, and a change of soil is then found on its fourth frame at the latest
SHRINK_RUN = 4


class _RawRecord:
    """A filter record read by :func:`terramech.estimate.prepare_sample` as its raw measurement,
    also where the filter's gate did not update on it."""

    __slots__ = ("_record", "_latent_theta2")
    updated = True

    def __init__(self, record, latent_theta2: bool = False):
        self._record = record
        self._latent_theta2 = latent_theta2

    def __getattr__(self, name):
        if self._latent_theta2 and name in ("raw_theta2_rad", "theta2_rad"):
            return NAN
        return getattr(self._record, name)


@lru_cache(maxsize=8)
def _predictor(radius_m: float, width_m: float, nodes: int, shear_radius_m: float | None = None):
    """casadi Function (theta (8), u = (theta1, s, theta2)) -> (h = (W, DP, T), dh/du, dh/dtheta):
    the window estimator's model (:class:`terramech.estimate._SymbolicParameters`), theta in its
    estimation coordinates; called with u of n columns it maps over them. ``shear_radius_m``: a
    grousered wheel's R_s (:attr:`terramech.Wheel.shear_radius_m`), None for a smooth rim."""
    import casadi

    from .equations import contact_forces
    from .estimate import _SymbolicParameters

    th, u = casadi.SX.sym("theta", len(PARAMETER_NAMES)), casadi.SX.sym("u", 3)
    h = casadi.vertcat(*contact_forces(u[0], u[1], u[2], _SymbolicParameters(th, u[1], casadi), radius_m, width_m,
                                       casadi, nodes, shear_radius_m=shear_radius_m))
    return casadi.Function("detector_predict", [th, u], [h, casadi.jacobian(h, u), casadi.jacobian(h, th)])


def _innovations(estimate, rows: np.ndarray, noise, wheel, nodes: int) -> list:
    """Per prepared sample row (:data:`terramech.estimate._ROW`): (r (3), R (3, 3), G (3, 8),
    present (3,)) against ``estimate``, zero rows and columns for the channels not measured;
    None for a row whose innovation is not finite.

    R = Sigma_y + H Sigma_u H' with Sigma_y from the nominal variances of the row scaled by the
    estimate's learned noise components (:meth:`terramech.estimate.WindowEstimator._noise_basis`).

    The load is tested as t(W) = asinh(W / w0), w0 = ``force_floor_n / force_frac`` of the
    nominal noise: t is the variance-stabilising transform of that noise, sigma^2 = (f W)^2 + b^2
    (Durbin, Hardin, Hawkins and Rocke 2002: the generalised log of the two-component
    error model), ln(2 W / w0) above w0. r_W = t(W) - t(h_W), and R and G take the delta method's
    factor t'(h_W) = 1 / sqrt(h_W^2 + w0^2). Under no change this is the linear test to first
    order; where it matters is a large miss against a wide estimate: W is linear in k_eq, so the
    estimate's spread is one of ln W (measured on a loam onto the DLR simulant: a 15x load miss
    at a k_eq belief 7x wide was 2.9 sigma read linearly, 8 in t).

    Reference: Durbin, B. P., Hardin, J. S., Hawkins, D. M. and Rocke, D. M. (2002), A
    variance-stabilizing transformation for gene-expression microarray data, Bioinformatics 18
    (Suppl. 1), S105-S110."""
    f = _predictor(float(wheel.radius_m), float(wheel.width_m), nodes,
                   float(wheel.shear_radius_m) if wheel.grousered else None)
    n = rows.shape[0]
    h, H, G = f(estimate.est_values, rows[:, 0:3].T)
    h = np.asarray(h).reshape(3, n).T
    H = np.asarray(H).reshape(3, n, 3).transpose(1, 0, 2)
    G = np.asarray(G).reshape(3, n, len(PARAMETER_NAMES)).transpose(1, 0, 2)
    y = rows[:, 6:9]
    present = np.isfinite(y)
    ns = estimate.noise_scale
    a = np.array([ns.get("W", 1.0), ns.get("DP", 1.0), ns.get("T", 1.0)]) ** 2
    b = np.array([0.0, ns.get("DP_load", 0.0), ns.get("T_load", 0.0)]) ** 2
    load_var = (noise.force_frac * rows[:, 6]) ** 2
    var_y = a * np.nan_to_num(rows[:, 9:12]) + b * load_var[:, None] * np.array([0.0, 1.0, wheel.radius_m**2])
    var_u = rows[:, 3:6]
    R = np.einsum("nij,nj,nkj->nik", H, var_u, H) + var_y[:, :, None] * np.eye(3)[None]
    r = y - h
    # the load channel on its variance-stabilised scale: the load is k_eq times a
    # geometry term, so a wide k_eq belief is a spread in ln W, which a linear spread in W makes
    # reach below zero (a 15x miss at a 7x-wide k_eq read as 3 sigma, not 8)
    w0 = noise.force_floor_n / noise.force_frac if noise.force_frac > 0.0 else math.inf
    if math.isfinite(w0):
        r[:, 0] = np.arcsinh(y[:, 0] / w0) - np.arcsinh(h[:, 0] / w0)
        d = np.ones((n, 3))
        d[:, 0] = 1.0 / np.sqrt(h[:, 0] ** 2 + w0 * w0)
        R = R * d[:, :, None] * d[:, None, :]
        G = G * d[:, :, None]
    mask = present[:, :, None] & present[:, None, :]
    R = np.where(mask, R, 0.0)
    r = np.where(present, r, 0.0)
    G = np.where(present[:, :, None], G, 0.0)
    ok = np.all(np.isfinite(r), axis=1) & np.all(np.isfinite(R), axis=(1, 2)) & np.all(np.isfinite(G), axis=(1, 2))
    return [(r[i], R[i], G[i], present[i]) if ok[i] else None for i in range(n)]


def _window_glr(frames: list, P: np.ndarray, clip2: np.ndarray, thresholds: np.ndarray,
                calibration: tuple = (1.0, 0.0, 0.0)) -> tuple[float, int, int]:
    """max over L of T_L = S_L' V_L^-1 S_L over the last L frames (see :class:`SoilChangeDetector`),
    P the estimate's covariance, ``clip2`` and ``thresholds`` c_m^2 and h_m indexed by m,
    ``calibration`` (s2, c, rho) the innovations' noise scale and ARMA(1, 1) autocorrelation
    c rho^k (:func:`_calibration`; (1, 0, 0): the model's R, independent frames).

    Returns (g, m, L): T_L at the window nearest its own threshold, its number of channels m,
    and its L."""
    if not frames:
        return 0.0, 0, 0
    r = np.array([f[0] for f in frames])
    R = np.array([f[1] for f in frames])
    G = np.array([f[2] for f in frames])
    present = np.array([f[3] for f in frames])
    eye = np.eye(3)[None]
    # Huber on isolated misses: a frame's innovation is shrunk to norm c_m in its own predictive
    # metric unless the SHRINK_RUN frames up to it all miss by more (frames before the window
    # count as no miss); a change of soil misses on every frame, an outlier on one
    C = R + np.einsum("nip,pq,njq->nij", G, P, G)
    mask = present[:, :, None] & present[:, None, :]
    C = np.where(mask, C, eye)
    d2 = np.einsum("ni,ni->n", r, np.linalg.solve(C, r[:, :, None])[:, :, 0])
    d2 = np.where(np.isfinite(d2), d2, 0.0)
    c2 = clip2[present.sum(axis=1)]
    padded = np.concatenate([np.zeros(SHRINK_RUN - 1), d2])
    radius2 = np.maximum(c2, np.lib.stride_tricks.sliding_window_view(padded, SHRINK_RUN).min(axis=1))
    r = r * np.sqrt(np.minimum(1.0, radius2 / np.maximum(d2, 1e-300)))[:, None]
    # newest first: cumulative sums are the windows ending now
    r, R, G, present = r[::-1], R[::-1], G[::-1], present[::-1]
    S, sG = np.cumsum(r, axis=0), np.cumsum(G, axis=0)
    seen = np.logical_or.accumulate(present, axis=0)  # channels measured in each window
    V = np.einsum("li,inj->lnj", _sum_weights(len(frames), *calibration), R) + np.einsum("nip,pq,njq->nij", sG, P, sG)
    V = np.where(seen[:, :, None] & seen[:, None, :], V, eye)
    T = np.einsum("ni,ni->n", S, np.linalg.solve(V, S[:, :, None])[:, :, 0])
    T = np.where(np.isfinite(T), T, 0.0)
    m = seen.sum(axis=1)
    # windows with different channels (m) compare by the share of their own threshold
    score = T / thresholds[np.maximum(m, 1)]
    best = int(np.argmax(score))
    return float(T[best]), int(m[best]), best + 1


@lru_cache(maxsize=64)
def _sum_weights_cached(n: int, s2: float, c: float, rho: float) -> np.ndarray:
    k = np.arange(n)
    lag = np.abs(k[:, None] - k[None, :])
    corr = np.where(lag == 0, 1.0, c * rho ** lag)
    # W[L - 1, i] = s2 sum_{j < L} corr(i, j) for i < L, else 0 (frames newest first)
    inside = k[None, :] <= k[:, None]
    cum = np.cumsum(corr, axis=1)  # cum[i, L - 1] = sum_{j < L} corr(i, j)
    return s2 * np.where(inside, cum.T, 0.0)


def _sum_weights(n: int, s2: float, c: float, rho: float) -> np.ndarray:
    """(n, n) weights W with Var(S_L) ~ sum_i W[L - 1, i] R_i for the window sums of the newest
    L frames (index 0 newest), when the whitened innovations have variance s2 and the
    autocorrelation c rho^k at lag k >= 1 (an ARMA(1, 1), Box & Jenkins 1976, sec. 3.4.3).

    Cov(r_i, r_j) = s2 c rho^|i-j| (R_i R_j)^(1/2) is taken as s2 c rho^|i-j| (R_i + R_j) / 2 (the
    frames' covariances vary slowly within a window), so Var(S_L) = s2 sum_i R_i sum_{j < L}
    corr(i, j); for c = 0 this is s2 sum R_i."""
    return _sum_weights_cached(int(n), round(float(s2), 3), round(float(c), 3), round(float(rho), 3))


def _calibration(history: list, clip2: np.ndarray, prior_rho: float, prior_frames: float) -> tuple[float, float, float]:
    """(s2, c, rho) of the whitened innovations ``history`` [(frame number, d (3,), m)], each d
    r C^-1/2 of one frame against the reference of its time (C = R + G P G').

    s2: the median of |d|^2 over the median of chi2(m) (robust to the gross geometry outliers),
    floored at 1 (the test is never made bolder than the noise model says). The lag-k
    autocorrelations r_k (k = 1, 2) are pooled over the channels and the pairs of frames k apart,
    each d first shrunk to the norm sqrt(s2 c_m^2) (Huber 1964), then each shrunk by its iid
    standard error 1 / sqrt(m_k) (Bartlett 1946) and floored at 0, as the window estimator reads
    its residuals (:meth:`terramech.estimate.WindowEstimator._serial_factors`): rho = r_2 / r_1
    within [r_1, 0.95], c = r_1 / rho. With few pairs the reading is mixed with ``prior_rho``
    (c = 1) worth ``prior_frames`` pairs."""
    from scipy.stats import chi2

    if history:
        frame = np.array([h[0] for h in history])
        d = np.array([h[1] for h in history])
        m = np.array([h[2] for h in history])
        d2 = np.einsum("ni,ni->n", d, d)
        s2 = max(1.0, float(np.median(d2 / chi2.ppf(0.5, np.maximum(m, 1)))))
        radius2 = s2 * clip2[m]
        d = d * np.sqrt(np.minimum(1.0, radius2 / np.maximum(d2, 1e-300)))[:, None]
    else:
        frame, d, s2 = np.zeros(0, int), np.zeros((0, 3)), 1.0
    index = {int(f): i for i, f in enumerate(frame)}
    r, pairs = [], []
    for k in (1, 2):
        i = np.array([index[f] for f in frame if f + k in index], int)
        j = np.array([index[int(frame[a]) + k] for a in i], int)
        pairs.append(i.size)
        if i.size < SERIAL_MIN_PAIRS:
            r.append(0.0)
            continue
        a, b = d[i], d[j]
        den = math.sqrt(float(np.sum(a * a)) * float(np.sum(b * b)))
        r.append(max(float(np.sum(a * b)) / den - 1.0 / math.sqrt(i.size), 0.0) if den > 0.0 else 0.0)
    r1 = min(r[0], SERIAL_RHO_MAX)
    rho = min(max(r[1] / r1, r1), SERIAL_RHO_MAX) if r1 > 0.0 else 0.0
    c = r1 / rho if rho > 0.0 else 0.0
    # mixed with the prior by weight of pairs: the autocorrelation c rho^k at lag 1 and 2
    w = pairs[0] / (pairs[0] + prior_frames) if pairs[0] >= SERIAL_MIN_PAIRS else 0.0
    a1 = w * c * rho + (1.0 - w) * prior_rho
    a2 = w * c * rho**2 + (1.0 - w) * prior_rho**2
    if a1 <= 0.0:
        return s2, 0.0, 0.0
    rho = min(max(a2 / a1, a1), SERIAL_RHO_MAX)
    return s2, a1 / rho, rho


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
    accepted : bool
        The estimator took the sample: its segment's estimator counted no new rejection over
        this push (after a change, the new segment's estimator, which starts from none).
    change_suspect : bool
        The change detector's statistic is at or above its suspect level
        (:attr:`SoilChangeDetector.suspect`): the window has started to miss the estimate's
        soil, no change confirmed yet. False on the frame that confirms one (a new segment).
    change_ratio : float
        The statistic over the suspect level (:attr:`SoilChangeDetector.suspect_ratio`; 0 without
        a detector).
    """

    record: FilteredSample
    own_rut: bool
    segment: int
    new_segment: bool
    estimate: SoilEstimate | None
    solved: bool
    accepted: bool = False
    change_suspect: bool = False
    change_ratio: float = 0.0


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
    estimate_x_min_m, estimate_x_max_m : float
        Span of the positions the segment's ``estimate`` speaks for, m: for a segment closed by a
        detected change, its frames before the change's estimated start (the alarm's window
        length, :attr:`SoilChangeDetector.alarm_frames`: the frames after it are already the new
        soil's and the estimate is the one from before them); else ``x_min_m``, ``x_max_m``.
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
    estimate_x_min_m: float = NAN
    estimate_x_max_m: float = NAN

    @property
    def x_span_m(self) -> tuple[float, float] | None:
        """(min, max) position, m, or None where the stream logs none."""
        if math.isnan(self.x_min_m):
            return None
        return (self.x_min_m, self.x_max_m)

    @property
    def estimate_x_span_m(self) -> tuple[float, float] | None:
        """(min, max) position the estimate speaks for, m, or None where the stream logs none."""
        if math.isnan(self.estimate_x_min_m):
            return None
        return (self.estimate_x_min_m, self.estimate_x_max_m)


class _OpenSegment:
    """Accumulator of the segment being estimated (mutable; frozen as a :class:`Segment`)."""

    def __init__(self, index: int, estimator: WindowEstimator):
        self.index, self.estimator = index, estimator
        self.start_time_s = self.end_time_s = NAN
        self.x_min_m, self.x_max_m = math.inf, -math.inf
        self.samples = 0
        self.filled = False  # the window has been full once (SegmentedEstimator.offline_schedule)
        self.xs: list[float] = []  # every frame's position (NaN: none), for the estimate's span

    def add(self, time_s: float, x_m: float) -> None:
        if self.samples == 0:
            self.start_time_s = time_s
        self.end_time_s = time_s
        self.samples += 1
        self.xs.append(x_m)
        if math.isfinite(x_m):
            self.x_min_m, self.x_max_m = min(self.x_min_m, x_m), max(self.x_max_m, x_m)

    def freeze(self, estimate: SoilEstimate | None, new_soil_frames: int = 0) -> Segment:
        """The segment as it stands; ``new_soil_frames``: its last frames, already of the next soil
        (a change confirmed on the frame after them), left out of the estimate's span."""
        counts = Counter(self.estimator.rejected)
        validation = sum(counts.values())
        if estimate is not None and estimate.rejected.get("gated_outlier"):
            counts["gated_outlier"] = int(estimate.rejected["gated_outlier"])
        logged = math.isfinite(self.x_min_m)
        own = [x for x in self.xs[:max(len(self.xs) - new_soil_frames, 1)] if math.isfinite(x)]
        return Segment(index=self.index, start_time_s=self.start_time_s, end_time_s=self.end_time_s,
                       x_min_m=self.x_min_m if logged else NAN, x_max_m=self.x_max_m if logged else NAN,
                       samples=self.samples, usable=self.samples - validation, rejected=dict(counts),
                       estimate=estimate, estimate_x_min_m=min(own) if own else NAN,
                       estimate_x_max_m=max(own) if own else NAN)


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
    every frame, those the own-rut gate flags with their departure angle latent
    (:meth:`SoilChangeDetector.update`): a change to a firmer soil lifts the wheel out of its rut
    just as a load drop does, and skipping those frames held the test off the seam for a
    contact length (14 frames on a closed loop).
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
        self.change = (SoilChangeDetector(wheel, **{"noise": noise, **(detector_options or {})}) if detect_changes
                       else None)
        self._refreshed = False  # the offline schedule re-solved for the current run of warnings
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
        rejected_before = sum(self._open.estimator.rejected.values())
        if self.change is not None:
            if self.change.update(self._last, record, own_rut):
                # the load the estimate predicts at the measured geometry has stopped matching
                # the load cell: the soil changed under the probe; estimate it afresh
                # the alarm's window ends on this frame, which opens the new segment: the
                # closed one's last L - 1 frames are already the new soil's
                self._closed.append(self._open.freeze(self.change.reference, self.change.alarm_frames - 1))
                self._open = _OpenSegment(self._open.index + 1, self._new_estimator())
                self._last = before = None
                rejected_before = 0
                new = True
            elif (self.offline_schedule and not self._refreshed and self.change.run_length >= 2
                  and self.change.statistic >= 0.5 * self.change.threshold):
                # a run of warnings half-way to an alarm (one warning is an outlier's doing):
                # test the rest of the run against, and close a segment on, the segment's
                # samples so far, not a solve up to a window old
                self._refreshed = True
                fresh = self._solve_pending()
                if fresh is not None:
                    self.change.reference = fresh
            if self.change.run_length == 0:
                self._refreshed = False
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
        accepted = sum(estimator.rejected.values()) == rejected_before
        change = self.change
        return SegmentStep(record=record, own_rut=own_rut, segment=self._open.index, new_segment=new,
                           estimate=self._last, solved=solved, accepted=accepted,
                           change_suspect=change is not None and change.suspect,
                           change_ratio=change.suspect_ratio if change is not None else 0.0)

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
            None only with ``solve_pending=False`` before any estimate. Also what :attr:`segments`
            reports for the last segment from now on (the estimator is left as it is, so pushing
            more samples afterwards continues the segment).
        """
        estimator = self._open.estimator
        if solve_pending and (self._last is None or estimator.pending_samples):
            est = estimator.estimate()
            if est.samples_used or self._last is None:
                self._last = est
        return self._last
