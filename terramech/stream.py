"""The probe's measurement stream: plain per-sample records, and a generator with exact truth.

One :class:`ProbeSample` per camera frame joins the vision measurement (z, theta1, theta2 and
their 1-sigma figures) with the limb's readings (normal load W, drawbar pull DP, wheel torque T)
and the wheel slip s. Readings that a platform does not have are NaN (DP and T are only there
where a wheel sensing subsystem is fitted, as in the seed paper); a frame the vision stage could
not measure has NaN geometry and its vision ``status``.

:func:`simulate_stream` produces such a stream from the terramech model itself, with noise,
outliers and dropped frames, plus the noise-free truth, so filters and estimators can be checked
against known values.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ._checks import as_checked_array
from .equations import pressure_modulus, sinkage_exponent
from .errors import TerramechError
from .params import Soil, Wheel
from .solve import solve_load

__all__ = ["ProbeSample", "LIMB_STD_FIELDS", "OwnRutGate", "StreamNoise", "StreamTruth", "simulate_stream",
           "slip_schedule", "load_schedule", "FORCE_NOISE_MODELS", "line_error"]

NAN = float("nan")
#: The limb 1-sigma fields of a :class:`ProbeSample` (and the probe log's columns of that name).
LIMB_STD_FIELDS = ("load_std_n", "drawbar_pull_std_n", "torque_std_nm", "slip_std")


@dataclass(frozen=True, slots=True)
class ProbeSample:
    """One frame time of the probe's stream, SI units; NaN where a reading is missing.

    Attributes
    ----------
    time_s : float
        Sample time, s.
    sinkage_m, theta1_rad, theta2_rad : float
        Vision measurement: sinkage z, entry and departure angle (magnitudes, DESIGN.md).
    sinkage_std_m, theta1_std_rad, theta2_std_rad : float
        1-sigma of the vision measurement (from its quality figures); NaN = use the consumer's
        default.
    load_n : float
        Normal load W from the limb's force sensor, N.
    slip : float
        Slip: driving s = 1 - v / (omega R) in [0, 1), skid s = omega R / v - 1 in (-1, 0].
    drawbar_pull_n, torque_nm : float
        DP (N) and wheel torque T (N m), NaN where not measured.
    status : str
        Vision status of the frame (``wheelsink`` statuses: ``ok``, ``not_in_contact``, ...).
    x_m : float
        Position of the wheel centre along the track (carriage odometry), m; NaN where not
        logged. With it, consumers can leave out frames on the probe's own rut (:class:`OwnRutGate`).
    load_std_n, drawbar_pull_std_n : float
        1-sigma of the limb's W and DP readings, N (from the force sensor's calibration or a
        logger that knows its noise); NaN = use the consumer's default, like the vision ones.
    torque_std_nm : float
        1-sigma of the torque reading, N m; NaN = consumer's default.
    slip_std : float
        1-sigma of the slip reading (dimensionless); NaN = consumer's default.
    sinkage_bias_m : float
        1-sigma of the vision's run-constant sinkage bias at this frame's depth, m (a hard-edged
        camera's thin soil strip, :func:`wheelsink.uncertainty.thin_strip_bias_m`): frames share
        one unknown amplitude of it, so it does not average out over the window; NaN or 0 = none.

    The limb 1-sigma fields come last so that positional construction written before they
    existed keeps its meaning.
    """

    time_s: float
    sinkage_m: float
    theta1_rad: float
    theta2_rad: float
    load_n: float
    slip: float
    drawbar_pull_n: float = NAN
    torque_nm: float = NAN
    sinkage_std_m: float = NAN
    theta1_std_rad: float = NAN
    theta2_std_rad: float = NAN
    status: str = "ok"
    x_m: float = NAN
    load_std_n: float = NAN
    drawbar_pull_std_n: float = NAN
    torque_std_nm: float = NAN
    slip_std: float = NAN
    sinkage_bias_m: float = NAN


class OwnRutGate:
    """Flags frames whose rear contact rides on a deeper rut the probe itself left.

    When the load drops, the wheel rises out of its own rut: behind its lowest point the soil
    was pressed lower by the heavier pass just before, so the rear of the face shows that old
    rut floor, not the departure the terramech model gives on fresh soil, and the boundary is
    no longer one straight line (the entry angle of the line fitted to it moves too). Such a
    frame measures the old rut, not the soil's answer to the present load. The gate keeps the
    sinkage below the undisturbed soil, ``R (1 - cos theta1)``, at each position the wheel's
    lowest point passed, and flags a frame while a position inside the present departure region
    ``[x - R sin theta2, x]`` was passed deeper than the present sinkage by more than
    ``tolerance_m + tolerance_rel z``. Positions are along the direction of travel (x growing
    as the carriage moves forward).

    Parameters
    ----------
    radius_m : float
        Wheel radius R, m.
    tolerance_m, tolerance_rel : float
        How much deeper (m, and as a share of the present sinkage) the old rut must be: above
        the sinkage noise and the slow drift of a steady run.

    Give it the frame's own entry angle where vision measured one: a constant-rate filter runs
    on past the reversal of a load drop for a few frames, while the rut is already shallower.
    """

    def __init__(self, radius_m: float, *, tolerance_m: float = 5e-4, tolerance_rel: float = 0.02):
        if not (np.isfinite(radius_m) and radius_m > 0):
            raise TerramechError(f"OwnRutGate radius_m = {radius_m!r} must be positive, m")
        if not (np.isfinite(tolerance_m) and tolerance_m >= 0 and np.isfinite(tolerance_rel) and tolerance_rel >= 0):
            raise TerramechError(f"OwnRutGate tolerance_m = {tolerance_m!r} and tolerance_rel = {tolerance_rel!r} "
                                 "must be finite and >= 0")
        self.radius_m, self.tolerance_m, self.tolerance_rel = float(radius_m), float(tolerance_m), float(tolerance_rel)
        # (x of the lowest point, sinkage there); bounded for a carriage that stands still
        self._passed: deque[tuple[float, float]] = deque(maxlen=1024)

    def update(self, x_m: float, theta1_rad: float, theta2_rad: float) -> bool:
        """Record a frame and say whether its rear contact is on an older, deeper rut.

        Parameters
        ----------
        x_m : float
            Position of the wheel centre along the track (carriage odometry), m.
        theta1_rad, theta2_rad : float
            Entry and departure angles, rad (a theta2 that is NaN, negative or above theta1 is
            replaced by theta1, which bounds the departure region).

        Returns
        -------
        bool
            True when the frame should not be used as a fresh-soil measurement. Frames without
            a finite position or entry angle are neither recorded nor flagged.
        """
        if not (np.isfinite(x_m) and np.isfinite(theta1_rad) and 0.0 < theta1_rad < np.pi / 2):
            return False
        R = self.radius_m
        z = R * (1.0 - np.cos(theta1_rad))
        th2 = theta2_rad if np.isfinite(theta2_rad) and 0.0 <= theta2_rad <= theta1_rad else theta1_rad
        reach = x_m - R * np.sin(th2)
        # forget only what no contact can reach again (a contact is at most R long behind)
        while self._passed and self._passed[0][0] < x_m - R:
            self._passed.popleft()
        limit = z * (1.0 + self.tolerance_rel) + self.tolerance_m
        deeper = any(zp > limit for xp, zp in self._passed if reach <= xp <= x_m)
        self._passed.append((float(x_m), float(z)))
        return deeper

    def push(self, record) -> bool:
        """:meth:`update` from the filter's record of a sample (:class:`terramech.filter.FilteredSample`:
        its position, the frame's own entry angle where vision measured one, the filtered
        departure angle). False when the sample had no position."""
        return self.update(record.x_m, record.frame_theta1_rad, record.theta2_rad)


#: Force noise models of :class:`StreamNoise` (``force_model``).
FORCE_NOISE_MODELS = ("proportional", "load")


@dataclass(frozen=True)
class StreamNoise:
    """Noise of a simulated stream (1-sigma), outliers and drop-outs.

    Attributes
    ----------
    sinkage_m, angle_rad : float
        Vision noise on z and on both angles (default 0.3 mm, 0.5 deg). Written into the
        samples' vision 1-sigma fields, as the vision stage does.
    force_frac : float
        Nominal relative force noise (2 %); see ``force_model``.
    slip : float
        Nominal absolute noise on the slip reading.
    outlier_frac : float
        Fraction of frames whose geometry is replaced by a gross error (a wrong boundary).
    outlier_sinkage_m : float
        Scale of the gross sinkage error; the angles move consistently with it.
    dropout_runs : int
        Number of runs of dropped frames (status ``no_boundary``, NaN geometry).
    dropout_length : int
        Frames per drop-out run.
    force_model : str
        ``"proportional"``: each force has its own relative noise, sigma_W = f W,
        sigma_DP = f |DP|, sigma_T = f |T| (a sensor whose error scales with its reading).
        ``"load"``: the noise is set by the load range of the limb's sensor, sigma_W = f W,
        sigma_DP = f W and sigma_T = f W R (R the wheel radius: the torque a force error of
        f W at the rim makes), so DP and T near zero are as noisy as at full pull. Here
        f = ``force_frac * scale`` and W is the true load of the sample.
    scale : float
        Multiplies the nominal limb noise (``force_frac`` and ``slip``); 1 = nominal. The
        vision 1-sigmas are set by their own fields (the vision stage reports them per frame).
    force_outlier_frac : float
        Fraction of samples whose limb readings carry a gross error (a load-cell spike): W, DP
        and T each get an independent +-(8 to 16) sigma error on top of the Gaussian noise.
    write_limb_std : bool
        Write the true per-sample limb 1-sigmas into ``load_std_n``, ``drawbar_pull_std_n``,
        ``torque_std_nm`` and ``slip_std`` (a log that carries them); otherwise they stay NaN.
    geometry_bias_share, geometry_corr_frames : float
        Serially correlated vision errors (:func:`line_error`): the run-constant share of the
        geometry errors' mean square and the AR(1) integrated correlation time in frames, one common line
        error on the sinkage and both angles. Both 0 (default): independent draws per frame and
        channel, as before (same draws for a seed). The closed loop's camera measured 0.3 and
        7 frames (wheelsink.uncertainty.BIAS_SHARE, CORRELATION_FRAMES).
    """

    sinkage_m: float = 0.3e-3
    angle_rad: float = float(np.radians(0.5))
    force_frac: float = 0.02
    slip: float = 0.005
    outlier_frac: float = 0.05
    outlier_sinkage_m: float = 8e-3
    dropout_runs: int = 0
    dropout_length: int = 20
    force_model: str = "proportional"
    scale: float = 1.0
    force_outlier_frac: float = 0.0
    write_limb_std: bool = False
    geometry_bias_share: float = 0.0
    geometry_corr_frames: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.geometry_bias_share) and 0.0 <= self.geometry_bias_share < 1.0):
            raise TerramechError(f"StreamNoise.geometry_bias_share = {self.geometry_bias_share!r} must be in [0, 1)")
        if not (np.isfinite(self.geometry_corr_frames) and self.geometry_corr_frames >= 0.0):
            raise TerramechError(f"StreamNoise.geometry_corr_frames = {self.geometry_corr_frames!r} "
                                 "must be finite and >= 0")
        if self.force_model not in FORCE_NOISE_MODELS:
            raise TerramechError(f"StreamNoise.force_model = {self.force_model!r} is not one of "
                                 f"{list(FORCE_NOISE_MODELS)}")
        for key in ("sinkage_m", "angle_rad", "force_frac", "slip", "outlier_sinkage_m"):
            value = getattr(self, key)
            if not (np.isfinite(value) and value >= 0.0):
                raise TerramechError(f"StreamNoise.{key} = {value!r} must be finite and >= 0")
        if not (np.isfinite(self.scale) and self.scale > 0.0):
            raise TerramechError(f"StreamNoise.scale = {self.scale!r} must be positive and finite")
        for key in ("outlier_frac", "force_outlier_frac"):
            value = getattr(self, key)
            if not 0.0 <= value <= 1.0:
                raise TerramechError(f"StreamNoise.{key} = {value!r} must be in [0, 1]")
        for key in ("dropout_runs", "dropout_length"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise TerramechError(f"StreamNoise.{key} = {value!r} must be an integer >= 0")

    def limb_sigmas(self, load_n, drawbar_pull_n, torque_nm, radius_m: float) -> tuple[np.ndarray, ...]:
        """True 1-sigma of the W, DP, T and slip readings per sample under this noise model.

        Parameters
        ----------
        load_n, drawbar_pull_n, torque_nm : array_like
            True W (N), DP (N) and T (N m) per sample.
        radius_m : float
            Wheel radius R, m (the torque scale of the ``"load"`` model).

        Returns
        -------
        sigma_W (N), sigma_DP (N), sigma_T (N m), sigma_s (-), arrays of the samples' shape.
        """
        load = np.asarray(load_n, float)
        frac = self.force_frac * self.scale
        if self.force_model == "proportional":
            sigma_dp = frac * np.abs(np.asarray(drawbar_pull_n, float))
            sigma_t = frac * np.abs(np.asarray(torque_nm, float))
        else:
            sigma_dp = frac * load
            sigma_t = frac * load * float(radius_m)
        return frac * load, sigma_dp, sigma_t, np.full(load.shape, self.slip * self.scale)


@dataclass(frozen=True)
class StreamTruth:
    """Noise-free values behind a simulated stream; arrays of one value per sample.

    ``outlier`` and ``dropped`` mark the frames that were corrupted (``outlier``: the geometry),
    ``force_outlier`` the samples with a gross limb error; ``pressure_modulus`` is the true
    k_eq = kc / b + kphi at the probe width (the only modulus one wheel identifies). The
    ``*_std*`` arrays are the true 1-sigmas of the limb readings (:meth:`StreamNoise.limb_sigmas`),
    written into the samples only with ``StreamNoise.write_limb_std``.
    """

    time_s: np.ndarray
    sinkage_m: np.ndarray
    theta1_rad: np.ndarray
    theta2_rad: np.ndarray
    load_n: np.ndarray
    slip: np.ndarray
    drawbar_pull_n: np.ndarray
    torque_nm: np.ndarray
    outlier: np.ndarray
    dropped: np.ndarray
    soil: Soil
    wheel: Wheel
    pressure_modulus: float = field(default=NAN)
    force_outlier: np.ndarray | None = None
    load_std_n: np.ndarray | None = None
    drawbar_pull_std_n: np.ndarray | None = None
    torque_std_nm: np.ndarray | None = None
    slip_std: np.ndarray | None = None


def slip_schedule(n_samples: int, *, low: float = 0.05, high: float = 0.5, period: int = 40) -> np.ndarray:
    """A triangle wave of slip between ``low`` and ``high`` with ``period`` samples, -."""
    phase = (np.arange(n_samples) % period) / period
    return low + (high - low) * (1.0 - np.abs(2.0 * phase - 1.0))


def load_schedule(n_samples: int, base_n: float, *, step_frac: float = 0.3, period: int = 50) -> np.ndarray:
    """Load steps base, base (1 + step), base, base (1 - step), ... every ``period`` samples, N."""
    levels = np.array([1.0, 1.0 + step_frac, 1.0, 1.0 - step_frac])
    return base_n * levels[(np.arange(n_samples) // period) % levels.size]


def line_error(n: int, bias_share: float, corr_frames: float, rng: np.random.Generator) -> np.ndarray:
    """Unit-variance, serially correlated error of the camera's fitted soil line (n frames).

    u_t = sqrt(b) B + sqrt(1 - b) a_t: a run-constant bias B ~ N(0, 1) carrying the share b of
    the mean square, and a stationary AR(1) a_t = rho a_(t-1) + sqrt(1 - rho^2) w_t, a_0 ~ N(0, 1)
    (Box & Jenkins 1976, sec. 3.2.4), whose integrated autocorrelation time
    tau = 1 + 2 sum_k rho^k = (1 + rho) / (1 - rho) is ``corr_frames``: rho = (tau - 1) / (tau + 1)
    (tau <= 1: white). tau is the quantity the vision study measured (wheelsink.uncertainty:
    median 7 frames, bias share median 0.3; the variance of an n-frame mean is
    sigma^2 (b + (1 - b) tau / n)). One sequence moves the sinkage and both angles together, each times its own
    1-sigma, since all three are read off one line.

    Parameters
    ----------
    n : int
        Frames.
    bias_share : float
        b in [0, 1).
    corr_frames : float
        tau >= 0, frames.
    rng : numpy Generator
        Draws B, then a_0, then the innovations.

    Returns
    -------
    ndarray (n,)
    """
    if not (np.isfinite(bias_share) and 0.0 <= bias_share < 1.0):
        raise TerramechError(f"geometry_bias_share = {bias_share!r} must be in [0, 1)")
    if not (np.isfinite(corr_frames) and corr_frames >= 0.0):
        raise TerramechError(f"geometry_corr_frames = {corr_frames!r} must be finite and >= 0")
    bias = rng.standard_normal()
    rho = (corr_frames - 1.0) / (corr_frames + 1.0) if corr_frames > 1.0 else 0.0
    w = rng.standard_normal(n)
    a = np.empty(n)
    a[0] = w[0]
    gain = np.sqrt(1.0 - rho * rho)
    for t in range(1, n):
        a[t] = rho * a[t - 1] + gain * w[t]
    return np.sqrt(bias_share) * bias + np.sqrt(1.0 - bias_share) * a


def simulate_stream(
    soil: Soil,
    wheel: Wheel,
    *,
    load_n,
    slip,
    rate_hz: float = 10.0,
    rebound_ratio: float = 0.2,
    noise: StreamNoise | None = None,
    with_drawbar_pull: bool = True,
    with_torque: bool | None = None,
    with_theta2: bool = True,
    seed: int = 0,
) -> tuple[list[ProbeSample], StreamTruth]:
    """A probe stream generated by the terramech model, with noise, outliers and drop-outs.

    The true entry angle carries each sample's load at its slip (:func:`terramech.solve_load`,
    theta2 following the rebound ratio); DP and T follow from the same solution. The limb noise
    follows ``noise.force_model`` (:class:`StreamNoise`). The random draws are made in a fixed
    order and the optional ones (force outliers) after all others, so one seed gives one stream,
    and the default noise gives the same stream as before those options existed.

    Parameters
    ----------
    soil : Soil
        True soil (scalar fields).
    wheel : Wheel
        Probe wheel.
    load_n, slip : array_like
        Per-sample normal load (N) and slip in (-1, 1) (skid negative), same length; see
        :func:`load_schedule` and :func:`slip_schedule`.
    rate_hz : float
        Sample rate, Hz.
    rebound_ratio : float
        Rear contact height over sinkage, for the true theta2.
    noise : StreamNoise, optional
        Default: ``StreamNoise()``, vision-like noise with 5 % outliers and no drop-outs.
    with_drawbar_pull : bool
        If False, DP is NaN (a limb without the wheel sensing subsystem).
    with_torque : bool, optional
        If False, T is NaN; default: as ``with_drawbar_pull``.
    with_theta2 : bool
        If False, theta2 and its 1-sigma are NaN (a rig without departure angles: a force-only
        rig or a sinkage sensor).
    seed : int
        Seed of the noise.

    Returns
    -------
    samples : list of ProbeSample
    truth : StreamTruth

    Raises
    ------
    TerramechError
        Loads or slips out of range, or a load the soil cannot carry at some sample.
    """
    noise = StreamNoise() if noise is None else noise
    load = as_checked_array("load_n", load_n, low=0.0, low_open=True)
    slip_true = as_checked_array("slip", slip, low=-1.0, high=1.0, low_open=True, high_open=True)
    if load.ndim != 1 or load.shape != slip_true.shape:
        raise TerramechError(f"load_n and slip must be 1-D of one length, got {load.shape} and {slip_true.shape}")
    rate = float(as_checked_array("rate_hz", rate_hz, low=0.0, low_open=True))
    solution = solve_load(load_n=load, slip=slip_true, soil=soil, wheel=wheel, theta2_rad=None,
                          rebound_height_ratio=rebound_ratio)
    bad = np.flatnonzero(solution.status != "ok")
    if bad.size:
        raise TerramechError(f"load_n[{bad[0]}] = {load[bad[0]]:g} N: solve_load status "
                             f"{solution.status[bad[0]]!s} on soil {soil.name or soil.form!r}")
    n = load.size
    rng = np.random.default_rng(seed)
    time = np.arange(n) / rate
    radius = wheel.radius_m

    if noise.geometry_bias_share > 0.0 or noise.geometry_corr_frames > 0.0:
        u = line_error(n, noise.geometry_bias_share, noise.geometry_corr_frames, rng)
        z = solution.sinkage_m + noise.sinkage_m * u
        theta1 = solution.theta1_rad + noise.angle_rad * u
        theta2 = solution.theta2_rad + noise.angle_rad * u
    else:
        z = solution.sinkage_m + rng.normal(0.0, noise.sinkage_m, n)
        theta1 = solution.theta1_rad + rng.normal(0.0, noise.angle_rad, n)
        theta2 = solution.theta2_rad + rng.normal(0.0, noise.angle_rad, n)
    outlier = rng.random(n) < noise.outlier_frac
    if outlier.any():
        # A wrong boundary moves z and both angles together: the line shifts by dz.
        dz = rng.choice([-1.0, 1.0], outlier.sum()) * noise.outlier_sinkage_m * (1.0 + rng.random(outlier.sum()))
        z_bad = np.clip(solution.sinkage_m[outlier] + dz, 1e-4, radius)
        z[outlier] = z_bad
        theta1[outlier] = np.arccos(1.0 - z_bad / radius)
        theta2[outlier] = np.arccos(np.clip(1.0 - rebound_ratio * z_bad / radius, -1.0, 1.0))
    dropped = np.zeros(n, dtype=bool)
    if noise.dropout_runs:
        starts = rng.choice(max(n - noise.dropout_length, 1), noise.dropout_runs, replace=False)
        for start in starts:
            dropped[start:start + noise.dropout_length] = True
    dp_true, t_true = solution.drawbar_pull_n, solution.torque_nm
    sig_w, sig_dp, sig_t, sig_s = noise.limb_sigmas(load, dp_true, t_true, radius)
    frac = noise.force_frac * noise.scale
    # Unit draws in the order W, DP, T, slip (the order of the original generator).
    e_w, e_dp, e_t = (rng.normal(0.0, 1.0, n) for _ in range(3))
    if noise.force_model == "proportional":
        # written as before (reading times 1 + relative error) so nominal streams stay bit-identical
        load_meas = load * (1.0 + frac * e_w)
        dp_meas = dp_true + frac * e_dp * np.abs(dp_true)
        t_meas = t_true * (1.0 + frac * e_t)
    else:
        load_meas, dp_meas, t_meas = load + sig_w * e_w, dp_true + sig_dp * e_dp, t_true + sig_t * e_t
    slip_meas = np.clip(slip_true + rng.normal(0.0, noise.slip * noise.scale, n), -0.999, 0.999)
    force_outlier = np.zeros(n, dtype=bool)
    if noise.force_outlier_frac > 0.0:
        force_outlier = rng.random(n) < noise.force_outlier_frac
        k = int(force_outlier.sum())
        for meas, sig in ((load_meas, sig_w), (dp_meas, sig_dp), (t_meas, sig_t)):
            gross = rng.choice([-1.0, 1.0], k) * (8.0 + 8.0 * rng.random(k))
            meas[force_outlier] += gross * sig[force_outlier]
        # a spike never makes the load cell read no contact (that is a different failure)
        load_meas[force_outlier] = np.maximum(load_meas[force_outlier], 0.05 * load[force_outlier])
    with_torque = with_drawbar_pull if with_torque is None else bool(with_torque)
    std = noise.write_limb_std

    samples = []
    theta2_std = noise.angle_rad if with_theta2 else NAN
    for i in range(n):
        geometry = (NAN, NAN, NAN) if dropped[i] else (float(z[i]), float(theta1[i]),
                                                        float(theta2[i]) if with_theta2 else NAN)
        samples.append(ProbeSample(
            time_s=float(time[i]), sinkage_m=geometry[0], theta1_rad=geometry[1], theta2_rad=geometry[2],
            load_n=float(load_meas[i]), slip=float(slip_meas[i]),
            drawbar_pull_n=float(dp_meas[i]) if with_drawbar_pull else NAN,
            torque_nm=float(t_meas[i]) if with_torque else NAN,
            sinkage_std_m=noise.sinkage_m, theta1_std_rad=noise.angle_rad, theta2_std_rad=theta2_std,
            status="no_boundary" if dropped[i] else "ok",
            load_std_n=float(sig_w[i]) if std else NAN,
            drawbar_pull_std_n=float(sig_dp[i]) if std and with_drawbar_pull else NAN,
            torque_std_nm=float(sig_t[i]) if std and with_torque else NAN,
            slip_std=float(sig_s[i]) if std else NAN))
    k_eq = float(pressure_modulus(soil, wheel.width_m, sinkage_exponent(soil, 0.0)))
    truth = StreamTruth(time_s=time, sinkage_m=solution.sinkage_m, theta1_rad=solution.theta1_rad,
                        theta2_rad=solution.theta2_rad, load_n=load, slip=slip_true,
                        drawbar_pull_n=solution.drawbar_pull_n, torque_nm=solution.torque_nm,
                        outlier=outlier, dropped=dropped, soil=soil, wheel=wheel, pressure_modulus=k_eq,
                        force_outlier=force_outlier, load_std_n=sig_w, drawbar_pull_std_n=sig_dp,
                        torque_std_nm=sig_t, slip_std=sig_s)
    return samples, truth
