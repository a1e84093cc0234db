"""Validation on measured single-wheel soil-bin tests: fit on some slips, predict the others.

The data (``configs/measured/single_wheel_published.csv``, see its README) are published rigid
wheel tests at fixed slip and constant vertical load: Ding et al. (2011, J. Terramechanics 48(1)
27-45; HIT planetary simulant, smooth and 10 mm lugged wheel), Wang & Han (2016, J. Korean
Geotech. Soc. 32(11) 97-108; KLS-1, smooth and 10 mm grousers) and Hurrell et al. (2025, Space
Sci. Rev. 221:37; FJS-1, Rashid-1 wheel with 20 mm grousers). Their numbers were digitised from
the papers' figures, good to about +-5 % of each axis' full scale.

What is checked (issue 13): the window estimator (:class:`terramech.estimate.WindowEstimator`)
is fitted on the trials of a set at some slips; at the slips left out it predicts drawbar pull,
sinkage and torque at the measured load (:func:`terramech.solve_load` on the estimated soil), with
a predictive 2-sigma band: Monte Carlo over the posterior in estimation coordinates (each draw a
soil, solved at the load and slip) plus the digitising noise of the channel. The target: no trial
gated as an outlier, and the band covers every held-out measurement or the estimate says
``model_mismatch``. Errors are reported as the single-wheel validation papers do: drawbar pull in
% of the vertical load, sinkage in % of the wheel radius.

Modelling choices, stated once:

* One sample per trial: a trial is one steady (load, slip) point, not a stream; repeating it
  would fake information.
* theta1 is not measured: the estimator takes it from the sinkage, z = R (1 - cos theta1). theta2
  is not measured either: where the estimator accepts a NaN theta2 (latent under its rebound
  prior) it gets NaN, otherwise theta2 = 0 with :data:`THETA2_STD_RAD` (no rebound, the model's
  usual assumption for sand; the predictions use the same theta2 = 0).
* Per-sample 1-sigma: :data:`DIGITISING_SHARE` of each channel's full scale in the set, taken as
  the largest magnitude of the channel in the set (the smallest axis that shows every point).
* Prior: :func:`default_prior`, the lunar / Mars simulant class prior where
  :mod:`terramech.priors` exists (every soil here is a simulant), else the generic sand prior.
* Lugged wheels are modelled as smooth rims of the rim radius R (the grousers' extra thrust and
  their sinkage are not modelled before issue 14): a mismatch there is expected and reported.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import TerramechError
from .library import _configs_root
from .params import Soil, Wheel
from .solve import LoadStatus, solve_load

__all__ = [
    "MeasuredDataError",
    "Trial",
    "ChannelStd",
    "ChannelPrediction",
    "Prediction",
    "ValidationResult",
    "DIGITISING_SHARE",
    "THETA2_STD_RAD",
    "SPLITS",
    "measured_data_path",
    "read_measured",
    "digitising_std",
    "trials_to_samples",
    "estimator_noise",
    "default_prior",
    "fit_and_predict",
    "split_masks",
    "validation_table",
]

#: 1-sigma of a digitised value as a share of its channel's full scale (the data's README: +-5 %).
DIGITISING_SHARE = 0.05
#: 1-sigma of the theta2 = 0 stand-in where the estimator needs a theta2 (no latent theta2 yet):
#: a rebound of a few degrees at most, as Wong (2008) reports for sands.
THETA2_STD_RAD = math.radians(2.0)
#: Probability inside the predictive band: the Gaussian 2-sigma content, Phi(2) - Phi(-2).
BAND_PROBABILITY = math.erf(2.0 / math.sqrt(2.0))
#: Train/test splits of :func:`validation_table`: fit on even-indexed slips (predict the odd) and
#: the reverse.
SPLITS = ("even", "odd")

_COLUMNS = ("source", "case", "wheel_radius_m", "wheel_width_m", "grouser_height_m", "grouser_count", "soil",
            "vertical_load_n", "slip", "drawbar_pull_n", "sinkage_m", "torque_nm")


class MeasuredDataError(TerramechError):
    """A measured-data file that cannot be read: names the file, line and column."""


@dataclass(frozen=True, kw_only=True)
class Trial:
    """One single-wheel test point, SI units; NaN where the source gives no value.

    Attributes
    ----------
    source, case : str
        Publication key and the case label of the CSV row.
    set_name : str
        ``"<source> smooth"`` or ``"<source> lug<h mm>"``: trials of one wheel on one soil.
    radius_m, width_m : float
        Rim radius R and width b, m.
    grouser_height_m : float
        Lug height, m (0 for a smooth wheel); ``grouser_count`` lugs.
    soil : str
        Soil as the source names it.
    load_n : float
        Vertical load W, N.
    slip : float
        Driving slip s in [0, 1).
    drawbar_pull_n, sinkage_m, torque_nm : float
        Measured DP (N), sinkage z (m) and driving torque T (N m; NaN where not given).
    """

    source: str
    case: str
    set_name: str
    radius_m: float
    width_m: float
    grouser_height_m: float
    grouser_count: int
    soil: str
    load_n: float
    slip: float
    drawbar_pull_n: float
    sinkage_m: float
    torque_nm: float

    @property
    def wheel(self) -> Wheel:
        """The trial's wheel as a smooth rim of radius R (grousers not modelled)."""
        return Wheel(radius_m=self.radius_m, width_m=self.width_m, name=self.set_name, citation=self.source)


def measured_data_path() -> Path:
    """The packaged copy of the published tests (``configs/measured/single_wheel_published.csv``)."""
    return _configs_root() / "measured" / "single_wheel_published.csv"


def _set_name(source: str, grouser_height_m: float) -> str:
    if grouser_height_m == 0.0:
        return f"{source} smooth"
    return f"{source} lug{grouser_height_m * 1e3:g}"


def read_measured(path: str | Path | None = None) -> dict[str, list[Trial]]:
    """Read the single-wheel test table into sets of trials.

    Parameters
    ----------
    path : str or Path, optional
        CSV with the columns of ``single_wheel_published.csv`` (SI units as the column names
        say); default :func:`measured_data_path`.

    Returns
    -------
    dict
        set name (``"ding2011 smooth"``, ``"ding2011 lug10"``, ...) -> its trials sorted by slip,
        sets in the order they first appear.

    Raises
    ------
    MeasuredDataError
        Missing file or column, a value that is not a number or out of range (naming file, line
        and column), or a set whose rows disagree on the wheel, soil or load.
    """
    path = Path(measured_data_path() if path is None else path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise MeasuredDataError(f"{path}: cannot read measured data ({exc.strerror or exc})") from None
    reader = csv.DictReader(text.splitlines())
    missing = [c for c in _COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise MeasuredDataError(f"{path}: missing column(s) {', '.join(missing)}; expected {', '.join(_COLUMNS)}")
    sets: dict[str, list[Trial]] = {}
    for line, row in enumerate(reader, start=2):
        def number(column, *, low=-math.inf, high=math.inf, optional=False, low_open=False):
            raw = (row.get(column) or "").strip()
            if raw == "" and optional:
                return math.nan
            try:
                value = float(raw)
            except ValueError:
                raise MeasuredDataError(f"{path}, line {line}, column {column}: {raw!r} is not a number") from None
            if not math.isfinite(value) or value < low or value > high or (low_open and value == low):
                raise MeasuredDataError(f"{path}, line {line}, column {column}: {value!r} is outside "
                                        f"{'(' if low_open else '['}{low:g}, {high:g}]")
            return value

        radius = number("wheel_radius_m", low=0.0, high=10.0, low_open=True)
        height = number("grouser_height_m", low=0.0, high=radius)
        count = number("grouser_count", low=0.0, high=1000.0)
        if count != int(count):
            raise MeasuredDataError(f"{path}, line {line}, column grouser_count: {count!r} is not a whole number")
        slip = number("slip", low=0.0, high=1.0)
        if slip == 1.0:
            raise MeasuredDataError(f"{path}, line {line}, column slip: 1.0 is outside the driving branch [0, 1)")
        source = row["source"].strip()
        trial = Trial(
            source=source, case=row["case"].strip(), set_name=_set_name(source, height), radius_m=radius,
            width_m=number("wheel_width_m", low=0.0, high=10.0, low_open=True), grouser_height_m=height,
            grouser_count=int(count), soil=row["soil"].strip(),
            load_n=number("vertical_load_n", low=0.0, low_open=True), slip=slip,
            drawbar_pull_n=number("drawbar_pull_n"), sinkage_m=number("sinkage_m", low=0.0, high=radius),
            torque_nm=number("torque_nm", optional=True))
        group = sets.setdefault(trial.set_name, [])
        if group:
            first = group[0]
            for key, column in (("radius_m", "wheel_radius_m"), ("width_m", "wheel_width_m"),
                                ("grouser_count", "grouser_count"), ("soil", "soil"), ("load_n", "vertical_load_n")):
                if getattr(first, key) != getattr(trial, key):
                    raise MeasuredDataError(f"{path}, line {line}, column {column}: set {trial.set_name!r} has "
                                            f"{getattr(first, key)!r} in case {first.case!r} and "
                                            f"{getattr(trial, key)!r} here: one set is one wheel, soil and load")
        group.append(trial)
    if not sets:
        raise MeasuredDataError(f"{path}: no data rows")
    return {name: sorted(trials, key=lambda t: t.slip) for name, trials in sets.items()}


# --------------------------------------------------------------------------- noise and samples

@dataclass(frozen=True)
class ChannelStd:
    """Per-channel 1-sigma of a set's digitised values (SI; NaN where the channel is absent)."""

    load_n: float
    drawbar_pull_n: float
    sinkage_m: float
    torque_nm: float


def _check_trials(trials) -> list[Trial]:
    trials = list(trials)
    if not trials or not all(isinstance(t, Trial) for t in trials):
        raise TerramechError("trials must be a non-empty sequence of terramech.validation.Trial")
    return trials


def digitising_std(trials: Sequence[Trial], share: float = DIGITISING_SHARE) -> ChannelStd:
    """1-sigma of each channel: ``share`` of its full scale in the set.

    The full scale is the largest magnitude of the channel over ``trials`` (the smallest axis
    that shows every point of the figure); NaN for a channel with no value.
    """
    trials = _check_trials(trials)
    if not (math.isfinite(share) and share > 0.0):
        raise TerramechError(f"share = {share!r} must be positive and finite")

    def scale(key):
        values = np.array([getattr(t, key) for t in trials], float)
        values = values[np.isfinite(values)]
        return share * float(np.max(np.abs(values))) if values.size and np.max(np.abs(values)) > 0 else math.nan

    return ChannelStd(load_n=scale("load_n"), drawbar_pull_n=scale("drawbar_pull_n"), sinkage_m=scale("sinkage_m"),
                      torque_nm=scale("torque_nm"))


def _per_sample_force_std() -> bool:
    """Does :class:`ProbeSample` carry 1-sigma fields for the limb channels?"""
    from .stream import ProbeSample

    return "load_std_n" in ProbeSample.__dataclass_fields__


def _latent_theta2(radius_m: float) -> bool:
    """Does the estimator accept a sample without theta2 (theta2 latent under a rebound prior)?

    Asked of the estimator's own sample validation, so the answer follows the code in use.
    """
    from .estimate import MeasurementNoise, prepare_sample
    from .stream import ProbeSample

    probe = ProbeSample(time_s=0.0, sinkage_m=0.1 * radius_m, theta1_rad=math.nan, theta2_rad=math.nan,
                        load_n=10.0, slip=0.2)
    return prepare_sample(probe, MeasurementNoise(), radius_m)[0] is not None


def trials_to_samples(trials: Sequence[Trial], wheel: Wheel, *, std: ChannelStd | None = None,
                      theta2_rad: float | None = None) -> list:
    """One :class:`~terramech.stream.ProbeSample` per trial, for the window estimator.

    Parameters
    ----------
    trials : sequence of Trial
        One set's trials (one sample each: repeating a trial would fake information).
    wheel : Wheel
        The model wheel the samples are for; every sinkage must be below its radius.
    std : ChannelStd, optional
        Per-channel 1-sigma; default :func:`digitising_std` of ``trials``.
    theta2_rad : float, optional
        A departure angle the rig knows (data generated with theta2 = 0, say), given with
        :data:`THETA2_STD_RAD`; default None: not measured (see below).

    Returns
    -------
    list of ProbeSample
        sinkage measured with ``sinkage_std_m``; theta1 NaN (the estimator takes it from z);
        theta2 NaN where the estimator supports it, else 0 with :data:`THETA2_STD_RAD`; load,
        slip, drawbar pull and torque (NaN where absent). Where :class:`ProbeSample` has the
        fields ``load_std_n``, ``drawbar_pull_std_n`` and ``torque_std_nm`` they carry the
        1-sigma; otherwise give the estimator :func:`estimator_noise` instead.
    """
    from .stream import ProbeSample

    trials = _check_trials(trials)
    if not isinstance(wheel, Wheel) or wheel.shape != ():
        raise TypeError("wheel must be a scalar terramech.Wheel")
    radius = float(wheel.radius_m)
    std = digitising_std(trials) if std is None else std
    latent = theta2_rad is None and _latent_theta2(radius)
    theta2 = 0.0 if theta2_rad is None else float(theta2_rad)
    per_sample = _per_sample_force_std()
    out = []
    for i, t in enumerate(trials):
        if not 0.0 < t.sinkage_m < radius:
            raise TerramechError(f"trial {t.case!r}: sinkage_m = {t.sinkage_m!r} is outside (0, {radius:g}) m "
                                 "of the model wheel's radius")
        extra: dict[str, Any] = {}
        if per_sample:
            extra = {"load_std_n": std.load_n, "drawbar_pull_std_n": std.drawbar_pull_n,
                     "torque_std_nm": std.torque_nm}
        out.append(ProbeSample(
            time_s=float(i), sinkage_m=t.sinkage_m, theta1_rad=math.nan,
            theta2_rad=math.nan if latent else theta2, load_n=t.load_n, slip=t.slip,
            drawbar_pull_n=t.drawbar_pull_n, torque_nm=t.torque_nm, sinkage_std_m=std.sinkage_m,
            theta2_std_rad=math.nan if latent else THETA2_STD_RAD, **extra))
    return out


def estimator_noise(trials: Sequence[Trial], *, std: ChannelStd | None = None):
    """The :class:`~terramech.estimate.MeasurementNoise` to fit ``trials`` with.

    Where the samples carry their own force 1-sigma (see :func:`trials_to_samples`), the default
    noise. Otherwise the nearest equivalent of the per-sample figures: the estimator's force noise
    is sqrt((force_frac F)^2 + floor^2) with one floor shared by W and DP, so force_frac =
    sigma_W / W (exact, the load is constant in a set), ``force_floor_n`` = sigma_DP and
    ``torque_floor_nm`` = sigma_T. DP and T then get sqrt((sigma_W / W F)^2 + sigma^2): the
    digitising 1-sigma where the value is small, up to about sqrt(2) of it at full scale.
    """
    from .estimate import MeasurementNoise

    trials = _check_trials(trials)
    std = digitising_std(trials) if std is None else std
    if _per_sample_force_std():
        return MeasurementNoise()
    loads = {t.load_n for t in trials}
    if len(loads) != 1:
        raise TerramechError(f"estimator_noise: loads {sorted(loads)} differ; the fallback needs one load per set")
    torque = std.torque_nm if math.isfinite(std.torque_nm) else MeasurementNoise.torque_floor_nm
    return MeasurementNoise(force_frac=std.load_n / loads.pop(), force_floor_n=std.drawbar_pull_n,
                            torque_floor_nm=torque)


# --------------------------------------------------------------------------- fit and predict

@dataclass(frozen=True)
class ChannelPrediction:
    """Prediction of one channel of one held-out trial (SI units).

    Attributes
    ----------
    measured : float
        The measurement (NaN where the source gives none).
    predicted : float
        At the estimate (posterior mode), solved at the measured load and slip.
    std : float
        Predictive 1-sigma: spread of the posterior draws and the measurement noise.
    low, high : float
        Predictive band holding :data:`BAND_PROBABILITY` (the 2-sigma content) of the draws.
    """

    measured: float
    predicted: float
    std: float
    low: float
    high: float

    @property
    def covered(self) -> bool | None:
        """Is the measurement inside the band? None where nothing was measured."""
        if not math.isfinite(self.measured):
            return None
        return bool(self.low <= self.measured <= self.high)

    @property
    def normalised_error(self) -> float:
        """(measured - predicted) / std."""
        return (self.measured - self.predicted) / self.std if self.std > 0 else math.nan


@dataclass(frozen=True)
class Prediction:
    """Predictions for one held-out trial.

    ``exceeds_capacity_share``: share of the posterior draws for which the soil cannot carry the
    load before the sinkage reaches the radius (those draws predict at theta1 = pi/2).
    """

    trial: Trial
    drawbar_pull: ChannelPrediction
    sinkage: ChannelPrediction
    torque: ChannelPrediction
    status: str
    exceeds_capacity_share: float

    @property
    def covered(self) -> bool:
        """Every measured channel inside its band."""
        return all(c.covered for c in (self.drawbar_pull, self.sinkage, self.torque) if c.covered is not None)

    @property
    def drawbar_pull_error_pct_load(self) -> float:
        """(predicted - measured) DP in % of the vertical load."""
        return 100.0 * (self.drawbar_pull.predicted - self.drawbar_pull.measured) / self.trial.load_n

    @property
    def sinkage_error_pct_radius(self) -> float:
        """(predicted - measured) sinkage in % of the wheel radius."""
        return 100.0 * (self.sinkage.predicted - self.sinkage.measured) / self.trial.radius_m


@dataclass(frozen=True)
class ValidationResult:
    """A fit on some trials of a set and its predictions at the others.

    Attributes
    ----------
    set_name : str
    fit_slips : tuple of float
        Slips of the fitted trials.
    predictions : tuple of Prediction
        One per held-out trial, by slip.
    estimate : SoilEstimate
        The window estimate on the fitted trials.
    gated : int
        Fitted trials the estimator gated as outliers (``rejected['gated_outlier']``).
    model_mismatch : bool or None
        The estimate's ``model_mismatch`` flag; None where the estimator has none.
    noise_source : str
        ``"per-sample"`` (1-sigma on the samples) or ``"MeasurementNoise equivalent"``.
    theta2_source : str
        ``"latent"`` or ``"0 +- 2 deg"`` (see :func:`trials_to_samples`).
    prior_name : str
        The prior the fit started from.
    """

    set_name: str
    fit_slips: tuple
    predictions: tuple
    estimate: Any
    gated: int
    model_mismatch: bool | None
    noise_source: str
    theta2_source: str
    prior_name: str = ""

    @property
    def covered(self) -> int:
        """Held-out trials with every measured channel inside its band."""
        return sum(p.covered for p in self.predictions)

    @property
    def target_met(self) -> bool:
        """Issue 13's target: nothing gated, and every held-out trial covered or the mismatch said."""
        return self.gated == 0 and (self.covered == len(self.predictions) or self.model_mismatch is True)

    def _rms(self, values) -> float:
        values = np.array(list(values), float)
        values = values[np.isfinite(values)]
        return float(np.sqrt(np.mean(values ** 2))) if values.size else math.nan

    @property
    def drawbar_pull_rms_pct_load(self) -> float:
        """RMS drawbar-pull error over the held-out trials, % of the load."""
        return self._rms(p.drawbar_pull_error_pct_load for p in self.predictions)

    @property
    def sinkage_rms_pct_radius(self) -> float:
        """RMS sinkage error over the held-out trials, % of the radius."""
        return self._rms(p.sinkage_error_pct_radius for p in self.predictions)


def split_masks(count: int) -> dict[str, np.ndarray]:
    """Fit masks of :data:`SPLITS` for ``count`` trials sorted by slip: even indices, odd indices."""
    index = np.arange(int(count))
    return {"even": index % 2 == 0, "odd": index % 2 == 1}


def _posterior_soils(estimate, draws: int, rng: np.random.Generator) -> Soil:
    """``draws`` soils (a Soil of shape (draws, 1)) from the posterior in estimation coordinates.

    Draws are clipped to the estimator's box (the posterior is a Gaussian approximation of a
    bounded problem), c1, c2 rescaled to the estimator's c1 + c2 <= 0.99, and a slip-sinkage n1
    (where the estimator has it) kept to 0 < n0 + n1 < 3.
    """
    from .estimate import _C1_PLUS_C2_MAX, _LOWER, _UPPER, LOG_SCALE

    x = rng.multivariate_normal(np.asarray(estimate.est_values, float), np.asarray(estimate.est_covariance, float),
                                size=draws, method="eigh")
    x = np.clip(x, _LOWER, _UPPER)
    values = np.where(np.array(LOG_SCALE), np.exp(np.where(LOG_SCALE, x, 0.0)), x)
    p = {name: values[:, i:i + 1] for i, name in enumerate(estimate.names)}
    n0 = p["n"]
    # n = n0 + n1 s must stay in the model's (0, 3) over the driving branch (Soil checks s up to 1)
    n1 = np.clip(p.get("n1", 0.0), 0.05 - n0, 2.95 - n0)
    total = p["c1"] + p["c2"]
    scale = np.where(total > _C1_PLUS_C2_MAX, _C1_PLUS_C2_MAX / np.where(total > 0, total, 1.0), 1.0)
    return Soil.bekker(kc=0.0, kphi=p["k_eq"], n=n0, n1=n1, c=p["c"],
                       phi_deg=np.degrees(p["phi"]), K=p["K"], c1=p["c1"] * scale, c2=p["c2"] * scale,
                       name="posterior draws")


def default_prior(wheel: Wheel):
    """The prior of the validation fits: the lunar / Mars simulant class prior at the wheel's width.

    Every soil of the measured sets is a planetary simulant (HIT, KLS-1, FJS-1), so the class prior
    of :mod:`terramech.priors` (``"simulant"``) where that module exists; otherwise
    :meth:`SoilPrior.generic` ``("sand")`` (broad on k_eq and K, soils.md's spreads elsewhere).
    """
    from .estimate import SoilPrior

    try:
        from .priors import class_prior
    except ImportError:
        return SoilPrior.generic("sand")
    return class_prior("simulant", float(wheel.width_m))


def fit_and_predict(trials: Sequence[Trial], wheel: Wheel, fit_mask, *, prior=None, noise=None,
                    share: float = DIGITISING_SHARE, draws: int = 1000, seed: int = 0,
                    theta2_rad: float | None = None) -> ValidationResult:
    """Fit the window estimator on the masked trials and predict the others.

    Parameters
    ----------
    trials : sequence of Trial
        One set, sorted by slip (:func:`read_measured`).
    wheel : Wheel
        Model wheel (for a lugged wheel: its rim, grousers not modelled).
    fit_mask : array_like of bool
        True for the trials to fit; at least one True and one False.
    prior : SoilPrior, optional
        Default :func:`default_prior` of the wheel.
    noise : MeasurementNoise, optional
        Default :func:`estimator_noise` of the set.
    share : float
        Digitising 1-sigma as a share of each channel's full scale (:func:`digitising_std`).
    draws : int
        Posterior draws of the predictive band.
    seed : int
        Seed of the draws and of the measurement-noise draws added to them.
    theta2_rad : float, optional
        A known departure angle (:func:`trials_to_samples`); default: not measured.

    Returns
    -------
    ValidationResult
        Per held-out trial: DP, sinkage and torque at the estimate (solved at the measured load
        and slip, theta2 = 0), predictive 1-sigma and band; gated count and ``model_mismatch``.
    """
    from .estimate import WindowEstimator

    trials = _check_trials(trials)
    mask = np.asarray(fit_mask, dtype=bool)
    if mask.shape != (len(trials),):
        raise TerramechError(f"fit_mask has shape {mask.shape}; expected ({len(trials)},), one flag per trial")
    if mask.all() or not mask.any():
        raise TerramechError("fit_mask must select at least one trial to fit and one to predict")
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 10:
        raise TerramechError(f"draws = {draws!r} must be an integer >= 10")
    std = digitising_std(trials, share)
    fit = [t for t, m in zip(trials, mask) if m]
    held = [t for t, m in zip(trials, mask) if not m]
    samples = trials_to_samples(fit, wheel, std=std, theta2_rad=theta2_rad)
    noise = estimator_noise(trials, std=std) if noise is None else noise
    prior = default_prior(wheel) if prior is None else prior
    estimator = WindowEstimator(wheel, prior, window=len(samples), noise=noise)
    estimate = estimator.update(samples)

    load = np.array([t.load_n for t in held])
    slip = np.array([t.slip for t in held])
    point = solve_load(load_n=load, slip=slip, soil=estimate.to_soil(), wheel=wheel, theta2_rad=0.0)
    rng = np.random.default_rng(seed)
    cloud = solve_load(load_n=load[None, :], slip=slip[None, :], soil=_posterior_soils(estimate, draws, rng),
                       wheel=wheel, theta2_rad=0.0)
    over = np.mean(np.asarray(cloud.status) == LoadStatus.EXCEEDS_CAPACITY, axis=0)
    q = (0.5 * (1.0 - BAND_PROBABILITY), 0.5 * (1.0 + BAND_PROBABILITY))

    def channel(key, sigma, j):
        measured = float(getattr(held[j], key))
        model = np.asarray(getattr(cloud, key))[:, j]
        sigma = sigma if math.isfinite(sigma) else 0.0
        predictive = model + rng.normal(0.0, sigma, size=model.shape) if sigma > 0 else model
        low, high = np.quantile(predictive, q)
        return ChannelPrediction(measured=measured, predicted=float(np.atleast_1d(getattr(point, key))[j]),
                                 std=float(math.sqrt(np.var(model) + sigma ** 2)), low=float(low), high=float(high))

    predictions = tuple(
        Prediction(trial=t, drawbar_pull=channel("drawbar_pull_n", std.drawbar_pull_n, j),
                   sinkage=channel("sinkage_m", std.sinkage_m, j), torque=channel("torque_nm", std.torque_nm, j),
                   status=str(np.atleast_1d(point.status)[j]), exceeds_capacity_share=float(over[j]))
        for j, t in enumerate(held))
    return ValidationResult(
        set_name=trials[0].set_name, fit_slips=tuple(t.slip for t in fit), predictions=predictions,
        estimate=estimate, gated=int(estimate.rejected.get("gated_outlier", 0)),
        model_mismatch=getattr(estimate, "model_mismatch", None),
        noise_source="per-sample" if _per_sample_force_std() else "MeasurementNoise equivalent",
        theta2_source="latent" if _latent_theta2(float(wheel.radius_m)) else "0 +- 2 deg", prior_name=prior.name)


def validation_table(path: str | Path | None = None, *, prior=None, share: float = DIGITISING_SHARE,
                     draws: int = 1000, seed: int = 0) -> list[dict]:
    """One row per set and split (:data:`SPLITS`) of the measured tests, for a report or the CLI.

    Parameters
    ----------
    path : str or Path, optional
        Measured-data CSV; default :func:`measured_data_path`.
    prior, share, draws, seed :
        As :func:`fit_and_predict`.

    Returns
    -------
    list of dict
        Keys: ``set``, ``split`` (which indices were fitted), ``fit_slips``, ``heldout_slips``,
        ``dp_rms_pct_load``, ``sinkage_rms_pct_radius``, ``dp_err_pct_load`` and
        ``sinkage_err_pct_radius`` (per held-out trial), ``covered`` and ``heldout`` (trials),
        ``max_abs_normalised_error`` (over the held-out channels), ``gated``, ``model_mismatch``,
        ``residual_rms``, ``solver_status``, ``noise_source``, ``theta2_source``, ``prior`` and ``target_met``.
    """
    rows = []
    for name, trials in read_measured(path).items():
        wheel = trials[0].wheel
        for split, mask in split_masks(len(trials)).items():
            r = fit_and_predict(trials, wheel, mask, prior=prior, share=share, draws=draws, seed=seed)
            normalised = [abs(c.normalised_error) for p in r.predictions
                          for c in (p.drawbar_pull, p.sinkage, p.torque) if c.covered is not None]
            rows.append({
                "set": name, "split": split, "fit_slips": list(r.fit_slips),
                "heldout_slips": [p.trial.slip for p in r.predictions],
                "dp_rms_pct_load": r.drawbar_pull_rms_pct_load, "sinkage_rms_pct_radius": r.sinkage_rms_pct_radius,
                "dp_err_pct_load": [p.drawbar_pull_error_pct_load for p in r.predictions],
                "sinkage_err_pct_radius": [p.sinkage_error_pct_radius for p in r.predictions],
                "covered": r.covered, "heldout": len(r.predictions),
                "max_abs_normalised_error": max(normalised) if normalised else math.nan,
                "gated": r.gated, "model_mismatch": r.model_mismatch,
                "residual_rms": float(r.estimate.residual_rms), "solver_status": r.estimate.solver_status,
                "noise_source": r.noise_source, "theta2_source": r.theta2_source, "prior": r.prior_name,
                "target_met": r.target_met,
            })
    return rows
