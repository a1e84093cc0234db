"""The estimator's measurement model: the noise of the probe readings and the validation of a sample.

:class:`MeasurementNoise` (the nominal 1-sigmas, how the noise is learned, serial correlation,
a camera bias), :func:`prepare_sample` (a record to a numeric row or a reject reason, counted
under :data:`REJECT_REASONS`) and the window's slip calibration (:func:`_calibrated_slip`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import TerramechError

# optional per-sample 1-sigma fields of the limb channels (NaN or absent: the nominal model)
from .stream import LIMB_STD_FIELDS as _LIMB_STD

__all__ = [
    "REJECT_REASONS",
    "MeasurementNoise",
    "prepare_sample",
]

#: Reasons a sample is not used, as counted in :attr:`SoilEstimate.rejected`.
REJECT_REASONS = {
    "bad_type": "not a probe sample: a field is missing or not a number",
    "upstream_not_updated": "the upstream Kalman filter flagged the record (updated is False); the "
                            "count key carries the filter's reason, e.g. upstream_gated_outlier",
    "vision_status": "the vision status is not 'ok' (key vision_<status>)",
    "nonfinite_load": "normal load NaN or inf",
    "negative_load": "normal load zero or negative (no contact)",
    "nonfinite_slip": "slip NaN or inf",
    "slip_out_of_range": "slip outside (-1, 1) (skid (-1, 0], driving [0, 1))",
    "no_geometry": "theta1 and sinkage both NaN",
    "nonfinite_geometry": "theta1, sinkage or theta2 infinite (a NaN theta2 is latent under the rebound "
                          "prior of MeasurementNoise)",
    "geometry_out_of_range": "theta1 outside (0, pi/2], theta2 outside [0, pi/2] or sinkage outside [0, R]",
    "nonfinite_force": "drawbar pull or torque infinite (NaN means not measured and is allowed)",
    "bad_std": "a 1-sigma (vision or limb) that is zero, negative or infinite (NaN means use the default)",
    "gated_outlier": "Mahalanobis distance beyond the chi-square gate at the current estimate "
                     "(samples of the current window; not cumulative)",
}


@dataclass(frozen=True)
class MeasurementNoise:
    """Noise model of the probe readings (1-sigma) used to weight the residuals.

    Geometry 1-sigmas come from the samples; the fields here are the defaults for NaN ones. The
    limb channels take a sample's own 1-sigma where it has one (``load_std_n``,
    ``drawbar_pull_std_n``, ``torque_std_nm``, ``slip_std``; NaN or absent: the default here);
    otherwise the nominal model is relative noise with an absolute floor,
    sigma_F = sqrt((frac F)^2 + floor^2).

    Noise learned from the data (``learn_scale``, variance components): per force channel c the
    variance used is sigma_c,i^2 = a_c sigma_c,i,nominal^2 + b_c (frac W_i)^2 (for T
    (frac W_i R)^2), the first component the nominal (or the sample's own) noise, the second one
    proportional to the load instead of to the force. (a_c, b_c) are estimated after each solve
    from the residuals of the whole segment the estimator has seen: the window's at the solution
    and, with the arrival cost, every retired sample's at the arrival cost's linearisation point
    (Foerstner 1979 / Koch 1999 variance-component estimation: each residual's squared value
    against its redundancy share, iterated with the solve; learned per window, the offline
    schedule and solving at every sample ended 0.1-0.2 sigma apart), under
    a weak prior worth ``scale_prior_dof`` samples centred on the nominal model (a = 1, b = 0;
    scaled inverse chi-square for a single component, Gelman et al. 2013 sec. 2.6). Why this and
    not a heavy-tailed likelihood (Student-t): it keeps the Gaussian posterior the planner needs,
    learns 0.3x to 5x nominal noise and the force- against load-proportional shape within a
    segment, and the outliers are already handled by the gate and the Huber loss (residuals
    beyond the Huber threshold are winsorised in the estimate, with the matching correction).
    W has one component (its nominal noise is already proportional to the load).

    Samples without a departure angle (theta2 NaN: force-only rigs, a sinkage sensor only) keep
    theta2 latent under a rebound prior theta2 = rho theta1, rho ~ N(``theta2_ratio_mean``,
    ``theta2_ratio_std``), theta2 >= 0 (the NLP's bound). For small angles the angle ratio is the
    square root of the height ratio of the rear contact to the sinkage, theta2 / theta1 ~
    sqrt(z_r / z): the project's scenarios and :func:`terramech.stream.simulate_stream` use a
    height rebound of 0.2 (angle ratio 0.45), and Wong (2008, sec. 4.2: rebound of sands and
    loams, a few to about 30 % of the sinkage) spans height ratios 0.05-0.35, angle ratios
    0.2-0.6: 0.45 +- 0.2.

    Serially correlated errors (``serial_correlation``): a camera's frame errors are correlated
    from frame to frame (the closed loops: lag-1 autocorrelation 0.4-0.9 of e/sigma), so a
    window of n frames carries less than n frames' information. Per channel group (geometry
    rows; force rows) the estimator reads the lag-1 and lag-2 autocorrelations of the window's whitened
    residuals in time order and divides that group's information by the AR(1) variance factor
    of a mean of n correlated readings, 1 + 2 sum_k r_k (Bayley & Hammersley 1946, eq. 7), in
    the weights, the gate and the posterior alike: (1 + r) / (1 - r) for an AR(1), and for the
    residuals' white-plus-AR(1) mix read from the lag-1 and lag-2 autocorrelations
    (:meth:`WindowEstimator._serial_factors`; both groups take the larger factor, as the latent
    angles couple them). Each r_k is shrunk towards 0 by one standard error
    of its iid null distribution, 1 / sqrt(m) for m pairs (Bartlett 1946), and floored at 0: an
    iid window stays at factor 1 in nearly all windows, a short one always does.

    A run-constant geometry bias (``geometry_bias_share``): the part of the camera's error that
    does not change over a run (a misplaced soil line, a pose error) is no noise a window can
    average away, and its residuals do not show it (the latent angles and the soil parameters
    absorb it). It enters as a consider parameter (Schmidt 1966; Tapley, Schutz & Born 2004,
    "Statistical orbit determination", sec. 6.3): one bias beta ~ N(0, 1) moves every sample's
    camera theta1, sinkage and theta2 by sqrt(share) times the window's RMS 1-sigma of each (they
    come from one fitted line, so one bias shifts all three the same way), and the posterior
    covariance gains S S', S = d x_hat / d beta = -H^-1 sum_i w_i Jx_i' (I - P_i) d_i over the
    window and the arrival cost's samples (d_i the whitened shift of sample i's residual, P_i
    its latent hat matrix). The bias is constant at one depth, not over the whole window: the
    samples are grouped by their reference sinkage in bins of
    :data:`terramech.window_estimator.BIAS_DEPTH_BIN_M` (0.4 mm), one beta per bin, the S S' of
    the bins summed (a block-diagonal stand-in for an error that is a random function of where
    the line sits). The default 0 suits iid generated streams; behind the project's own camera
    use the measured wheelsink.uncertainty.BIAS_SHARE (0.3).

    A thin-strip bias (the samples' ``sinkage_bias_m``, whatever the share): one more beta over
    the window, shifting sample i's line by beta b_i (z by b_i, both angles by b_i / (R sin h));
    a shape given per frame by the camera, so it tilts the sinkage-load curve as it did.
    """

    force_frac: float = 0.02
    force_floor_n: float = 0.05
    torque_floor_nm: float = 0.005
    slip_std: float = 0.005
    sinkage_std_m: float = 0.3e-3
    angle_std_rad: float = math.radians(0.5)
    fuse_sinkage: bool = True
    learn_scale: bool = True
    scale_prior_dof: float = 3.0
    theta2_ratio_mean: float = 0.45
    theta2_ratio_std: float = 0.2
    serial_correlation: bool = True
    geometry_bias_share: float = 0.0

    def __post_init__(self) -> None:
        share = self.geometry_bias_share
        if not (isinstance(share, (int, float)) and math.isfinite(share) and 0.0 <= share < 1.0):
            raise TerramechError(f"MeasurementNoise.geometry_bias_share = {share!r} must be in [0, 1)")
        for key in ("force_frac", "force_floor_n", "torque_floor_nm", "slip_std", "sinkage_std_m", "angle_std_rad",
                    "scale_prior_dof", "theta2_ratio_mean", "theta2_ratio_std"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise TerramechError(f"MeasurementNoise.{key} = {value!r} must be positive and finite")


#: Columns of a prepared sample row. theta1 is the reference entry angle (the inverse-variance
#: mean of the measured theta1 and of arccos(1 - z/R)) with its variance; the raw theta1 and z
#: measurements follow with their variances (inf where absent or not used).
_ROW = ("theta1", "slip", "theta2", "var_theta1", "var_slip", "var_theta2",
        "W", "DP", "T", "var_W", "var_DP", "var_T",
        "theta1_meas", "var_theta1_meas", "sinkage_meas", "var_sinkage", "bias_sinkage")
_NROW = len(_ROW)


def _number(sample, name):
    value = getattr(sample, name)
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(name)
    return float(value)




def _optional_number(sample, name):
    """An optional numeric field: NaN when absent."""
    value = getattr(sample, name, math.nan)
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(name)
    return float(value)


def _std(value: float, default: float) -> float | None:
    """A sample's 1-sigma: NaN -> default; zero, negative or inf -> None (bad)."""
    if math.isnan(value):
        return default
    if not math.isfinite(value) or value <= 0.0:
        return None
    return value


def prepare_sample(sample: Any, noise: MeasurementNoise, radius_m: float) -> tuple[np.ndarray | None, str]:
    """Validate one record and turn it into a numeric row (see ``_ROW``), or give a reject reason.

    Accepts :class:`~terramech.stream.ProbeSample` and anything with its attributes; records of the
    Kalman filter (``updated``, ``reason`` and ``raw_*`` fields) are read through their raw
    measurement (filtered values are correlated from frame to frame), and records it did not
    update are skipped. Never raises.

    Returns
    -------
    row, reason
        ``(row, "")`` for a usable sample, ``(None, reason)`` otherwise.
    """
    try:
        if getattr(sample, "updated", True) is False:
            return None, f"upstream_{getattr(sample, 'reason', '') or 'not_updated'}"
        prefix = "raw_" if hasattr(sample, "raw_theta1_rad") else ""
        status = getattr(sample, "status", "ok")
        if status not in ("ok", ""):
            return None, f"vision_{status}"
        load = _number(sample, "load_n")
        slip = _number(sample, "slip")
        theta1 = _number(sample, prefix + "theta1_rad")
        theta2 = _number(sample, prefix + "theta2_rad")
        sinkage = _number(sample, prefix + "sinkage_m")
        dp = _number(sample, "drawbar_pull_n")
        torque = _number(sample, "torque_nm")
        s_theta1 = _number(sample, prefix + "theta1_std_rad")
        s_theta2 = _number(sample, prefix + "theta2_std_rad")
        s_sinkage = _number(sample, prefix + "sinkage_std_m")
        s_limb = [_optional_number(sample, key) for key in _LIMB_STD]
        bias_z = _optional_number(sample, "sinkage_bias_m")
    except (AttributeError, TypeError, ValueError):
        return None, "bad_type"
    if not math.isfinite(load):
        return None, "nonfinite_load"
    if load <= 0.0:
        return None, "negative_load"
    if not math.isfinite(slip):
        return None, "nonfinite_slip"
    if not -1.0 < slip < 1.0:
        return None, "slip_out_of_range"
    if math.isnan(theta1) and math.isnan(sinkage):
        return None, "no_geometry"
    if math.isinf(theta1) or math.isinf(sinkage) or math.isinf(theta2):
        return None, "nonfinite_geometry"
    if math.isinf(dp) or math.isinf(torque):
        return None, "nonfinite_force"
    if (not math.isnan(theta1) and not 0.0 < theta1 <= math.pi / 2) \
            or (not math.isnan(theta2) and not 0.0 <= theta2 <= math.pi / 2) \
            or (not math.isnan(sinkage) and not 0.0 <= sinkage <= radius_m):
        return None, "geometry_out_of_range"
    s_theta1 = _std(s_theta1, noise.angle_std_rad)
    s_theta2 = _std(s_theta2, noise.angle_std_rad)
    s_sinkage = _std(s_sinkage, noise.sinkage_std_m)
    s_load, s_dp, s_torque, s_slip = (_std(v, math.nan) for v in s_limb)
    if s_theta1 is None or s_theta2 is None or s_sinkage is None or None in (s_load, s_dp, s_torque, s_slip) \
            or math.isinf(bias_z) or bias_z < 0.0:
        return None, "bad_std"
    use_z = not math.isnan(sinkage) and (noise.fuse_sinkage or math.isnan(theta1))
    if math.isnan(theta1) and not 0.0 < sinkage < radius_m:
        return None, "geometry_out_of_range"
    # Reference theta1: z = R (1 - cos theta1) linearised, sigma = sigma_z / (R sin theta1), fused
    # with the measured theta1 by inverse variance (only where z is well above its noise).
    parts = [] if math.isnan(theta1) else [(theta1, s_theta1 * s_theta1)]
    if use_z and 0.0 < sinkage < radius_m and (sinkage > 3.0 * s_sinkage or not parts):
        theta1_z = math.acos(1.0 - sinkage / radius_m)
        parts.append((theta1_z, (s_sinkage / (radius_m * max(math.sin(theta1_z), 1e-3))) ** 2))
    info = sum(1.0 / v for _, v in parts)
    theta1_ref = min(max(sum(t / v for t, v in parts) / info, 1e-3), math.pi / 2)
    var_theta2 = s_theta2 * s_theta2
    if math.isnan(theta2):
        # no departure angle (force-only rig, a sinkage sensor): theta2 latent under the rebound
        # prior theta2 = rho theta1, its variance from rho's spread and theta1's own noise
        theta2 = noise.theta2_ratio_mean * theta1_ref
        var_theta2 = (noise.theta2_ratio_std * theta1_ref) ** 2 + noise.theta2_ratio_mean**2 / info
    var_force = (noise.force_frac * load) ** 2 + noise.force_floor_n**2 if math.isnan(s_load) else s_load**2
    var_dp = (noise.force_frac * dp) ** 2 + noise.force_floor_n**2 if math.isnan(s_dp) else s_dp**2
    var_t = (noise.force_frac * torque) ** 2 + noise.torque_floor_nm**2 if math.isnan(s_torque) else s_torque**2
    if not math.isfinite(dp):
        var_dp = math.nan
    if not math.isfinite(torque):
        var_t = math.nan
    var_slip = noise.slip_std**2 if math.isnan(s_slip) else s_slip**2
    inf = math.inf
    row = np.array([theta1_ref, slip, theta2, 1.0 / info, var_slip, var_theta2,
                    load, dp, torque, var_force, var_dp, var_t,
                    0.0 if math.isnan(theta1) else theta1, inf if math.isnan(theta1) else s_theta1 * s_theta1,
                    sinkage if use_z else 0.0, s_sinkage * s_sinkage if use_z else inf,
                    0.0 if math.isnan(bias_z) else bias_z])
    return row, ""


def _declared_force_noise(rows: np.ndarray, noise: MeasurementNoise) -> np.ndarray:
    """(n, 3) bool: the W, DP, T 1-sigma of each prepared row came with the sample (declared).

    :func:`prepare_sample` stores either the sample's own limb 1-sigma or the nominal model
    sqrt((frac F)^2 + floor^2); a stored variance that is not the nominal one of its reading was
    declared. A declared 1-sigma equal to the nominal one is taken as nominal, which only means
    it is not tested as a declaration (the learned-noise chi-square still applies).
    """
    force = rows[:, 6:9]
    floor = np.array([noise.force_floor_n, noise.force_floor_n, noise.torque_floor_nm])
    nominal = (noise.force_frac * force) ** 2 + floor**2
    stored = rows[:, 9:12]
    with np.errstate(invalid="ignore"):
        return np.isfinite(stored) & ~np.isclose(stored, nominal, rtol=1e-9, atol=0.0)


def _neighbour_median(values: np.ndarray, half: int = 3) -> np.ndarray:
    """Per entry, the median of the up to ``2 half`` entries around it in order, itself left out
    (independent of its own noise); the entry itself where it has no neighbours."""
    values = np.asarray(values, float)
    if values.size < 2:
        return values.copy()
    padded = np.concatenate([np.full(half, np.nan), values, np.full(half, np.nan)])
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1).copy()
    windows[:, half] = np.nan  # itself left out
    return np.nanmedian(windows, axis=1)


def _calibrated_slip(rows: np.ndarray) -> np.ndarray:
    """``rows`` with the measured slip replaced by its regression calibration over the window.

    The slip enters the model as an input, and n1 acts through n = n0 + n1 s: regressed on the
    *measured* slip, n1 picks up information from the slip noise alone. With the slip held
    constant (true spread 0) a 0.005 slip noise gave n1 a std ratio of 0.34 and put n0 and n1 six
    sigma off (Mars simulant, slip 0.3). Regression calibration (Carroll, Ruppert, Stefanski &
    Crainiceanu 2006, ch. 4; Fuller 1987 for the reliability ratio) replaces each measured slip by
    its best linear predictor given the window, s~ = mean + kappa (s - mean), with the
    reliability kappa = max(0, 1 - sigma_s^2 / var(s_meas)), and its variance by the predictor's
    error variance kappa sigma_s^2. A constant slip gives kappa = 0: every sample sees the same
    slip, and n1 only as n0 + n1 s (its prior, reported not identified). On the usual schedules
    (spread 0.13-0.16 against a 0.005 noise) kappa is above 0.998 and nothing changes.
    """
    n = rows.shape[0]
    slip, var_s = rows[:, 1], rows[:, 4]
    spread = float(np.var(slip, ddof=1)) if n > 1 else 0.0
    kappa = max(0.0, 1.0 - float(np.mean(var_s)) / spread) if spread > 0.0 else 0.0
    out = rows.copy()
    centre = float(np.mean(slip))
    out[:, 1] = np.clip(centre + kappa * (slip - centre), -0.999, 0.999)
    out[:, 4] = np.maximum(kappa * var_s, 1e-12)  # error variance of the predictor (kept > 0 for the weights)
    return out
