"""Stream studies (``kind: streams``): generated probe streams, estimated offline, scored against the truth.

One run of a stream study:

1. generates the noise-free stream of a library soil on the probe wheel with
   :func:`terramech.simulate_stream` (its :class:`~terramech.stream.StreamTruth`): the load steps
   of :func:`terramech.load_schedule` around ``load_factor`` times the soil's baseline load, the
   slip triangle of :func:`terramech.slip_schedule` between ``slip_low`` and ``slip_high``;
2. noises it here (:func:`noisy_samples`), with one of two force-noise models at ``noise_scale``
   times the nominal 1-sigma (2 % force, 0.005 slip, 0.3 mm sinkage, 0.5 deg angles) and a share
   ``outlier_frac`` of gross geometry errors (a wrong boundary, as in :func:`terramech.simulate_stream`);
3. estimates the soil with :func:`terramech.offline.estimate_stream` at its default arguments
   (the chain ``wheelsink estimate`` runs), and assesses it for the study's rover;
4. scores every parameter the estimate carries (``est.names``) that has a truth, the verdict
   against the verdict from the true soil, and (optionally) the information bound of this stream.

The stream spec (the ``stream:`` mapping of a study file, one per run after the axes are applied)
is validated by :func:`stream_from_dict` before any run; see :data:`STREAM_DEFAULTS` for the keys.

Force-noise models (1-sigma, f = 0.02 ``noise_scale``):

* ``force``: proportional to each force, sigma_W = f W, sigma_DP = f |DP|, sigma_T = f T (the
  noise :func:`terramech.simulate_stream` draws and the estimator's default
  :class:`~terramech.estimate.MeasurementNoise` assumes);
* ``load``: proportional to the load, sigma_W = sigma_DP = f W and sigma_T = f W R (a force cell
  whose error scales with its full reading; the torque's noise as a force at the rim).

Baseline load (:func:`baseline_load_n`): the load that sinks the probe wheel to
:data:`BASELINE_SINKAGE_FRAC` = 17 % of R at slip 0.2 (theta2 from the rebound ratio), from the
forward model :func:`terramech.wheel_forces` at that entry angle, so no search is needed. With the
load factors 0.5-1.5, the +-30 % load steps and slips 0.05-0.6 the library soils then sink about
3-52 % of R (checked per run before any run: a stream beyond 3-60 % of R, or one the soil cannot
carry, is an error naming the run).
"""
from __future__ import annotations

import json
import math
import time
from typing import Any

import numpy as np

from terramech.stream import StreamNoise

__all__ = ["STREAM_DEFAULTS", "NOISE_MODELS", "NOMINAL_NOISE", "BASELINE_SINKAGE_FRAC", "N1_TOLERANCE",
           "StreamSpecError", "stream_from_dict", "baseline_load_n", "stream_schedules", "noisy_samples",
           "truth_values", "information_bound", "execute_stream_run", "stream_metric_columns"]

#: Keys of a stream spec and their defaults (SI unless the name says otherwise).
STREAM_DEFAULTS = {
    "seed": 0,                  # seed of the noise (the sweep sets it per run)
    "wheel": "probe_wheel",     # configs/wheels/<name>.yaml
    "soil": "shibly2005_dry_sand",
    "samples": 200,             # samples per stream (as tests/terramech/test_estimate.py)
    "rate_hz": 10.0,
    "noise_model": "force",     # force | load (see the module docstring)
    "noise_scale": 1.0,         # times the nominal 1-sigma of every channel
    "slip_noise_scale": None,   # times the nominal slip 1-sigma on its own (None: noise_scale's)
    "outlier_frac": 0.05,       # share of frames with a gross geometry error
    "outlier_sinkage_m": 8e-3,  # scale of the gross sinkage error (as terramech.StreamNoise)
    "load_factor": 1.0,         # load level, times the soil's baseline load
    "load_step_fraction": 0.3,  # load steps base x (1 +- this), terramech.load_schedule
    "load_period": 50,          # samples per load level
    "slip_low": 0.05,
    "slip_high": 0.5,
    "slip_period": 40,          # samples per slip triangle, terramech.slip_schedule
    "forces": True,             # drawbar pull and torque measured (False: NaN, a limb without them)
    "theta2": True,             # departure angle measured (False: NaN)
    "vision_std": "reported",   # reported: the samples carry the true geometry 1-sigma; absent: NaN
    "rebound_ratio": 0.2,
    "geometry_bias_share": 0.0,  # run-constant share of the vision errors' mean square (0: iid)
    "geometry_corr_frames": 0.0,  # AR(1) correlation time of the vision errors, frames (0: white)
    "bound": True,              # compute this stream's information bound (about 1 s more per run)
    "prior": "mix",             # as wheelsink estimate: mix, auto, generic, estimator (its own default) or a class
    "verdict": "cli",           # cli: as wheelsink estimate + assess: with prior mix the class average on a
                                # stream without drawbar pull and torque, else the one estimate; estimate: the
                                # one estimate; class_average: with prior mix, P(go) averaged over the class
                                # posteriors (terramech.priors.class_mixture) always
}

NOISE_MODELS = ("force", "load")
#: Nominal 1-sigma: relative force noise, slip, sinkage (m), angles (rad).
#: the generator's nominal 1-sigmas (terramech.StreamNoise defaults), which noise_scale multiplies
NOMINAL_NOISE = {key: getattr(StreamNoise(), key) for key in ("force_frac", "slip", "sinkage_m", "angle_rad")}
#: |true margin| beyond which a verdict case counts as clear (the verdict-agreement target is on clear cases)
CLEAR_MARGIN = 0.1
BASELINE_SINKAGE_FRAC = 0.17
_BASELINE_SLIP = 0.2
#: the sinkage range (share of R) a stream must stay in
SINKAGE_RANGE_FRAC = (0.03, 0.60)
#: |n1 error| allowed (terramech.estimate.TOLERANCES has no n1 entry): n = n0 + n1 s moves by at
#: most 0.06 over the slips 0.05-0.6, about the tolerance on n
N1_TOLERANCE = 0.1


class StreamSpecError(ValueError):
    """A stream spec is not valid; one line naming the key."""


def _fail(source: str, key: str, what: str):
    raise StreamSpecError(f"{source}: key '{key}': {what}")


def stream_from_dict(data: Any, source: str = "<stream>", *, check_sinkage: bool = True) -> dict:
    """Validate a stream spec (defaults filled in) and return it as a plain dict.

    Parameters
    ----------
    data : dict
        Keys of :data:`STREAM_DEFAULTS`; missing ones take the default.
    source : str
        For the error messages (study file and run).
    check_sinkage : bool
        Also solve the stream's extreme loads at its extreme slips: the soil must carry them and
        the sinkage must stay within :data:`SINKAGE_RANGE_FRAC` of R.

    Raises
    ------
    StreamSpecError
        One line naming the key.
    """
    import terramech as tm

    if not isinstance(data, dict):
        raise StreamSpecError(f"{source}: expected a mapping of stream keys, got {type(data).__name__}")
    unknown = sorted(set(map(str, data)) - set(STREAM_DEFAULTS))
    if unknown:
        _fail(source, unknown[0], f"unknown stream key; expected {', '.join(STREAM_DEFAULTS)}")
    spec = {**STREAM_DEFAULTS, **data}

    def number(key, low=None, high=None, integer=False, low_open=False):
        v = spec[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            _fail(source, key, f"expected a finite number, got {v!r}")
        if integer and int(v) != v:
            _fail(source, key, f"expected a whole number, got {v!r}")
        if (low is not None and (v <= low if low_open else v < low)) or (high is not None and v > high):
            _fail(source, key, f"expected a number in {'(' if low_open else '['}{low}, {high}], got {v!r}")
        spec[key] = int(v) if integer else float(v)

    number("seed", 0, None, integer=True)
    number("samples", 10, 100_000, integer=True)
    number("rate_hz", 0.0, 1000.0, low_open=True)
    number("noise_scale", 0.0, 100.0, low_open=True)
    if spec["slip_noise_scale"] is not None:
        number("slip_noise_scale", 0.0, 100.0, low_open=True)
    number("outlier_frac", 0.0, 0.5)
    number("outlier_sinkage_m", 0.0, 0.1)
    number("load_factor", 0.0, 100.0, low_open=True)
    number("load_step_fraction", 0.0, 0.9)
    number("load_period", 1, None, integer=True)
    number("slip_low", 0.0, 0.9)
    number("slip_high", 0.0, 0.9)
    number("slip_period", 2, None, integer=True)
    number("rebound_ratio", 0.0, 1.0)
    number("geometry_bias_share", 0.0, 0.99)
    number("geometry_corr_frames", 0.0, 1000.0)
    if spec["slip_high"] < spec["slip_low"]:
        _fail(source, "slip_high", f"expected >= slip_low = {spec['slip_low']!r}, got {spec['slip_high']!r}")
    for key in ("forces", "theta2", "bound"):
        if not isinstance(spec[key], bool):
            _fail(source, key, f"expected true or false, got {spec[key]!r}")
    from terramech.priors import PRIOR_CLASSES

    if spec["prior"] not in ("estimator", "generic", "auto", "mix", *PRIOR_CLASSES):
        _fail(source, "prior", f"expected estimator, generic, auto, mix or one of {', '.join(PRIOR_CLASSES)}, "
                               f"got {spec['prior']!r}")
    if spec["verdict"] not in ("cli", "estimate", "class_average"):
        _fail(source, "verdict", f"expected cli, estimate or class_average, got {spec['verdict']!r}")
    if spec["verdict"] == "class_average" and spec["prior"] != "mix":
        _fail(source, "verdict", f"class_average needs prior: mix, got prior: {spec['prior']!r}")
    if spec["noise_model"] not in NOISE_MODELS:
        _fail(source, "noise_model", f"expected one of {', '.join(NOISE_MODELS)}, got {spec['noise_model']!r}")
    if spec["vision_std"] not in ("reported", "absent"):
        _fail(source, "vision_std", f"expected reported or absent, got {spec['vision_std']!r}")
    if not isinstance(spec["soil"], str) or spec["soil"] not in tm.list_soils():
        _fail(source, "soil", f"unknown soil {spec['soil']!r}; known: {', '.join(tm.list_soils())}")
    try:
        wheel = tm.load_wheel(spec["wheel"])
    except (tm.TerramechError, OSError, ValueError) as exc:
        _fail(source, "wheel", str(exc).splitlines()[0])
    if check_sinkage:
        soil = tm.load_soil(spec["soil"])
        load, slip = stream_schedules(spec, soil, wheel)
        loads = np.array([load.min(), load.max()])
        slips = np.array([slip.min(), slip.max()])
        sol = tm.solve_load(load_n=loads[:, None], slip=slips[None, :], soil=soil, wheel=wheel, theta2_rad=None,
                            rebound_height_ratio=spec["rebound_ratio"])
        status = np.asarray(sol.status)
        if np.any(status != "ok"):
            _fail(source, "load_factor", f"{spec['soil']} does not carry the stream's loads "
                                         f"{loads[0]:.3g}-{loads[1]:.3g} N at slips {slips[0]:g}-{slips[1]:g} "
                                         f"(solve_load status {status[status != 'ok'][0]})")
        frac = np.asarray(sol.sinkage_m) / float(wheel.radius_m)
        lo, hi = SINKAGE_RANGE_FRAC
        if frac.min() < lo or frac.max() > hi:
            _fail(source, "load_factor", f"the stream sinks the wheel {100 * frac.min():.1f}-{100 * frac.max():.1f} % "
                                         f"of R into {spec['soil']}, outside {100 * lo:g}-{100 * hi:g} %")
    return spec


def baseline_load_n(soil, wheel, rebound_ratio: float = 0.2) -> float:
    """The soil's baseline load: the normal load that sinks ``wheel`` to :data:`BASELINE_SINKAGE_FRAC`
    of its radius at slip 0.2, N (Wong & Reece 1967 through :func:`terramech.wheel_forces`)."""
    import terramech as tm

    theta1 = math.acos(1.0 - BASELINE_SINKAGE_FRAC)
    theta2 = float(tm.theta2_from_rebound(theta1, rebound_ratio))
    f = tm.wheel_forces(theta1_rad=theta1, slip=_BASELINE_SLIP, soil=soil, wheel=wheel, theta2_rad=theta2)
    return float(f.load_n)


def stream_schedules(spec: dict, soil, wheel) -> tuple[np.ndarray, np.ndarray]:
    """The stream's true load (N) and slip per sample."""
    from terramech.stream import load_schedule, slip_schedule

    base = baseline_load_n(soil, wheel, spec["rebound_ratio"]) * spec["load_factor"]
    load = load_schedule(spec["samples"], base, step_frac=spec["load_step_fraction"], period=spec["load_period"])
    slip = slip_schedule(spec["samples"], low=spec["slip_low"], high=spec["slip_high"], period=spec["slip_period"])
    return load, slip


def noisy_samples(truth, spec: dict, rng: np.random.Generator) -> tuple[list, np.ndarray]:
    """Probe samples from a stream's noise-free truth, with the spec's noise model and outliers.

    Geometry errors are independent per frame and channel unless the spec sets
    ``geometry_bias_share`` or ``geometry_corr_frames``: then one line error
    (:func:`terramech.stream.line_error`, a run-constant bias plus an AR(1)) moves the sinkage and
    both angles together, each times its 1-sigma, as the closed loop's camera does.

    Parameters
    ----------
    truth : terramech.stream.StreamTruth
        Noise-free stream (sinkage, angles, W, DP, T, slip per sample).
    spec : dict
        Validated stream spec (:func:`stream_from_dict`).
    rng : numpy Generator

    Returns
    -------
    samples : list of ProbeSample
    outlier : ndarray of bool
        The frames given a gross geometry error.
    """
    from terramech.stream import ProbeSample

    s = spec["noise_scale"]
    f, s_slip = NOMINAL_NOISE["force_frac"] * s, NOMINAL_NOISE["slip"] * slip_noise_scale(spec)
    s_z, s_a = NOMINAL_NOISE["sinkage_m"] * s, NOMINAL_NOISE["angle_rad"] * s
    n = truth.load_n.size
    radius = float(truth.wheel.radius_m)
    if spec["geometry_bias_share"] > 0.0 or spec["geometry_corr_frames"] > 0.0:
        # one serially correlated line error on z and both angles (terramech.stream.line_error)
        from terramech.stream import line_error

        u = line_error(n, spec["geometry_bias_share"], spec["geometry_corr_frames"], rng)
        z, th1, th2 = truth.sinkage_m + s_z * u, truth.theta1_rad + s_a * u, truth.theta2_rad + s_a * u
    else:
        z = truth.sinkage_m + rng.normal(0.0, s_z, n)
        th1 = truth.theta1_rad + rng.normal(0.0, s_a, n)
        th2 = truth.theta2_rad + rng.normal(0.0, s_a, n)
    outlier = rng.random(n) < spec["outlier_frac"]
    if outlier.any():
        # a wrong boundary moves z and both angles together (as terramech.simulate_stream)
        k = int(outlier.sum())
        dz = rng.choice([-1.0, 1.0], k) * spec["outlier_sinkage_m"] * (1.0 + rng.random(k))
        z_bad = np.clip(truth.sinkage_m[outlier] + dz, 1e-4, radius)
        z[outlier] = z_bad
        th1[outlier] = np.arccos(1.0 - z_bad / radius)
        th2[outlier] = np.arccos(np.clip(1.0 - spec["rebound_ratio"] * z_bad / radius, -1.0, 1.0))
    W, DP, T = truth.load_n, truth.drawbar_pull_n, truth.torque_nm
    e = rng.standard_normal((3, n))
    if spec["noise_model"] == "force":
        sig = (f * W, f * np.abs(DP), f * np.abs(T))
    else:
        sig = (f * W, f * W, f * W * radius)
    w_m, dp_m, t_m = W + sig[0] * e[0], DP + sig[1] * e[1], T + sig[2] * e[2]
    slip_m = np.clip(truth.slip + rng.normal(0.0, s_slip, n), -0.999, 0.999)
    nan = math.nan
    std = (s_z, s_a, s_a) if spec["vision_std"] == "reported" else (nan, nan, nan)
    samples = [ProbeSample(time_s=float(truth.time_s[i]), sinkage_m=float(z[i]), theta1_rad=float(th1[i]),
                           theta2_rad=float(th2[i]) if spec["theta2"] else nan, load_n=float(w_m[i]),
                           slip=float(slip_m[i]),
                           drawbar_pull_n=float(dp_m[i]) if spec["forces"] else nan,
                           torque_nm=float(t_m[i]) if spec["forces"] else nan,
                           sinkage_std_m=std[0], theta1_std_rad=std[1],
                           theta2_std_rad=std[2] if spec["theta2"] else nan)
               for i in range(n)]
    return samples, outlier


def truth_values(truth) -> dict:
    """True value (SI) of every parameter an estimate may carry: k_eq at the probe width (the
    stream truth's pressure modulus), n = n0, n1, c, phi (rad), K, c1, c2."""
    s = truth.soil
    return {"k_eq": float(truth.pressure_modulus), "n": float(s.n0), "n1": float(s.n1), "c": float(s.c),
            "phi": float(s.phi_rad), "K": float(s.K), "c1": float(s.c1), "c2": float(s.c2)}


def _tolerance(name: str, truth: float):
    """Allowed |error| (k_eq: relative) or None for a parameter without a tolerance."""
    from terramech.estimate import TOLERANCES

    if name in TOLERANCES:
        return TOLERANCES[name](truth)
    if name == "n1":
        return N1_TOLERANCE
    return None


def information_bound(truth, spec: dict) -> dict:
    """This stream's information bound: the best 1-sigma any estimator can have.

    As :func:`terramech.bench.information_bound` (the computation of ``wheelsink bench estimate``):
    the window estimator's Gauss-Newton posterior at the truth, on the noise-free stream, with the
    default prior spread centred on the truth (prior plus Fisher information, the Bayesian
    Van Trees bound in Gaussian form), here on this stream's own loads, slips and noise level.
    The ``load`` noise model is represented by the estimator's absolute force floor at the
    stream's mean load (sigma_W = sigma_DP = f mean(W), sigma_T = f mean(W) R): the load moves
    +-30 % around that mean, so the bound is approximate there. Returns ``{name: P(|error| <=
    tolerance)}`` for the toleranced parameters (phi as ``phi_deg``; n1 with :data:`N1_TOLERANCE`)
    and ``sigma_ln_k_eq``. The noise is held at the stream's own level (``learn_scale=False``): an
    estimator that learns its noise from the residuals would find none on the noise-free stream, and
    the serial correlation of those residuals is the model's smooth structure, not noise
    (``serial_correlation=False``).
    """
    from scipy.stats import norm

    from terramech.bench import bound_sd
    from terramech.coordinates import c_to_coordinate
    from terramech.estimate import MeasurementNoise, SoilPrior, WindowEstimator
    from terramech.stream import ProbeSample

    s = spec["noise_scale"]
    f, s_slip = NOMINAL_NOISE["force_frac"] * s, NOMINAL_NOISE["slip"] * slip_noise_scale(spec)
    s_z, s_a = NOMINAL_NOISE["sinkage_m"] * s, NOMINAL_NOISE["angle_rad"] * s
    radius = float(truth.wheel.radius_m)
    if spec["noise_model"] == "force":
        noise = MeasurementNoise(force_frac=f, slip_std=s_slip, sinkage_std_m=s_z, angle_std_rad=s_a,
                                 learn_scale=False, serial_correlation=False)
    else:
        w_mean = float(np.mean(truth.load_n))
        noise = MeasurementNoise(force_frac=1e-9, force_floor_n=f * w_mean, torque_floor_nm=f * w_mean * radius,
                                 slip_std=s_slip, sinkage_std_m=s_z, angle_std_rad=s_a, learn_scale=False,
                                 serial_correlation=False)
    nan = math.nan
    samples = [ProbeSample(time_s=float(truth.time_s[i]), sinkage_m=float(truth.sinkage_m[i]),
                           theta1_rad=float(truth.theta1_rad[i]),
                           theta2_rad=float(truth.theta2_rad[i]) if spec["theta2"] else nan,
                           load_n=float(truth.load_n[i]), slip=float(truth.slip[i]),
                           drawbar_pull_n=float(truth.drawbar_pull_n[i]) if spec["forces"] else nan,
                           torque_nm=float(truth.torque_nm[i]) if spec["forces"] else nan,
                           sinkage_std_m=s_z, theta1_std_rad=s_a, theta2_std_rad=s_a)
               for i in range(truth.load_n.size)]
    est = WindowEstimator(truth.wheel, SoilPrior.from_soil(truth.soil, float(truth.wheel.width_m), name="truth"),
                          noise=noise)
    result = None
    for start in range(0, len(samples), 10):
        result = est.update(samples[start:start + 10])
    sd, _ = bound_sd(result)  # the noise-free residuals' structure is not a mismatch (terramech.bench)
    true = truth_values(truth)
    out = {"sigma_ln_k_eq": float(sd[result.names.index("k_eq")])}
    for name in result.names:
        tol = _tolerance(name, true[name]) if name in true else None
        if tol is None:
            continue
        i = result.names.index(name)
        if name == "c":
            # c's sigma is on u = asinh(c / c_ref) (terramech.coordinates), where the posterior is
            # Gaussian: the probability of the tolerance band [c - tol, c + tol] mapped to u
            u = float(c_to_coordinate(true[name]))
            lo, hi = (float(c_to_coordinate(true[name] + d)) for d in (-tol, tol))
            out[name] = float(norm.cdf((hi - u) / sd[i]) - norm.cdf((lo - u) / sd[i]))
            continue
        half = math.log1p(tol) if name == "k_eq" else tol  # k_eq's sigma is on the log scale
        out["phi_deg" if name == "phi" else name] = float(2.0 * norm.cdf(half / sd[i]) - 1.0)
    return out


def _key(name: str) -> str:
    return "phi_deg" if name == "phi" else name


def slip_noise_scale(spec: dict) -> float:
    """The stream's slip-noise scale: ``slip_noise_scale`` where set, else ``noise_scale``."""
    v = spec.get("slip_noise_scale")
    return float(spec["noise_scale"] if v is None else v)


def stream_metric_columns(parameters) -> list[str]:
    """Every metric column of a stream run, for the estimate's ``parameters`` (``phi`` as ``phi_deg``)."""
    cols = ["soil", "soil_category", "noise_model", "noise_scale", "slip_noise_scale", "baseline_load_n",
            "sinkage_min_frac",
            "sinkage_max_frac",
            "samples", "outliers_true", "samples_used", "gated", "gated_share", "rejected", "solver_status",
            "success", "model_mismatch", "noise_scale_est", "log_evidence", "verdict_estimate", "verdict_truth",
            "verdict_match", "p_go", "true_margin", "clear_case", "verdict_from", "class_weights"]
    for name in parameters:
        cols += [f"{name}_{s}" for s in ("est", "true", "err", "covered", "within_tol", "identified")]
    cols += ["bound_sigma_ln_k_eq"] + [f"bound_p_{n}" for n in ("k_eq", "n", "n1", "c", "phi_deg") if n in parameters]
    cols += ["bound_note", "estimate_s", "bound_s"]
    return cols


def _jsonable(v):
    if v is None:
        return None
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, float, np.integer, np.floating)):
        return float(v)
    if isinstance(v, dict):
        return json.dumps({str(k): _jsonable(x) for k, x in v.items()}, sort_keys=True)
    try:
        return json.dumps([float(x) for x in np.ravel(v)])
    except (TypeError, ValueError):
        return str(v)


def execute_stream_run(spec_dict: dict, rover: str, source: str = "<stream>") -> dict:
    """Generate, noise, estimate and score one stream (see the module docstring).

    Parameters
    ----------
    spec_dict : dict
        Stream spec (validated again here, without the sinkage check the study already did).
    rover : str
        Rover the verdicts are for (``configs/rovers/<name>.yaml``).
    source : str
        For error messages.

    Returns
    -------
    dict
        The run's metrics (columns of :func:`stream_metric_columns`); parameters as the estimate
        names them, phi in degrees (``phi_deg_*``), k_eq's error relative, the others absolute.
    """
    import terramech as tm
    from planner import PassabilityModel, load_rover
    from planner.passability import Verdict
    from terramech.estimate import within_tolerance
    from terramech.offline import estimate_stream
    from terramech.stream import StreamNoise, simulate_stream

    spec = stream_from_dict(spec_dict, source, check_sinkage=False)
    soil, wheel = tm.load_soil(spec["soil"]), tm.load_wheel(spec["wheel"])
    load, slip = stream_schedules(spec, soil, wheel)
    quiet = StreamNoise(sinkage_m=0.0, angle_rad=0.0, force_frac=0.0, slip=0.0, outlier_frac=0.0)
    _, truth = simulate_stream(soil, wheel, load_n=load, slip=slip, rate_hz=spec["rate_hz"],
                               rebound_ratio=spec["rebound_ratio"], noise=quiet, seed=spec["seed"])
    samples, outlier = noisy_samples(truth, spec, np.random.default_rng([spec["seed"], 0x57E4]))
    t0 = time.perf_counter()
    prior = None  # "estimator": the estimator's own default
    mixture = None
    if spec["prior"] == "generic":
        prior = tm.SoilPrior.generic("sand")
    elif spec["verdict"] == "class_average" or (spec["verdict"] == "cli" and spec["prior"] == "mix"):
        from terramech.priors import mix_prior

        prior, _, mixture = mix_prior(samples, wheel)
    elif spec["prior"] in ("auto", "mix"):
        from terramech.priors import auto_prior

        prior = auto_prior(samples, wheel, mix=spec["prior"] == "mix")[0]
    elif spec["prior"] != "estimator":
        from terramech.priors import class_prior

        prior = class_prior(spec["prior"], float(wheel.width_m))
    est = estimate_stream(samples, wheel, prior=prior).estimate
    est_s = time.perf_counter() - t0

    gated = int(est.rejected.get("gated_outlier", 0))
    frac = truth.sinkage_m / float(wheel.radius_m)
    row = {"soil": spec["soil"], "soil_category": _category(spec["soil"]), "noise_model": spec["noise_model"],
           "noise_scale": spec["noise_scale"], "slip_noise_scale": slip_noise_scale(spec),
           "baseline_load_n": round(float(load.mean()) / spec["load_factor"], 6),
           "sinkage_min_frac": round(float(frac.min()), 5), "sinkage_max_frac": round(float(frac.max()), 5),
           "samples": len(samples), "outliers_true": int(outlier.sum()), "samples_used": int(est.samples_used),
           "gated": gated, "gated_share": round(gated / max(gated + int(est.samples_used), 1), 5),
           "rejected": json.dumps({str(k): int(v) for k, v in sorted(est.rejected.items())}),
           "solver_status": est.solver_status, "success": bool(est.success),
           "model_mismatch": _jsonable(getattr(est, "model_mismatch", None)),
           "noise_scale_est": _jsonable(getattr(est, "noise_scale", None)),
           "log_evidence": _jsonable(getattr(est, "log_evidence", None)), "estimate_s": round(est_s, 3)}

    true = truth_values(truth)
    for i, name in enumerate(est.names):
        if name not in true:
            continue
        f = math.degrees(1.0) if name == "phi" else 1.0
        v, t = est.value(name), true[name]
        lo, hi = est.interval(name)
        err = v / t - 1.0 if name == "k_eq" else (v - t) * f
        tol = _tolerance(name, t)
        if name in ("k_eq", "n", "c", "phi"):
            ok = within_tolerance(name, v, t)
        else:
            ok = None if tol is None else abs(v - t) <= tol
        k = _key(name)
        row.update({f"{k}_est": v * f, f"{k}_true": t * f, f"{k}_err": float(f"{err:.6g}"),
                    f"{k}_covered": bool(lo <= t <= hi), f"{k}_within_tol": ok,
                    f"{k}_identified": bool(est.identifiable[i])})

    model = PassabilityModel(load_rover(rover))
    if mixture is not None:
        row["class_weights"] = json.dumps({c: round(float(w), 4) for c, w in zip(mixture.classes, mixture.weights)})
    if mixture is not None and (spec["verdict"] == "class_average" or not spec["forces"]):
        a = model.assess_mixture(mixture.components, 0.0)
        row["verdict_from"] = "class_average"
    else:
        a = model.assess(est, 0.0)
        row["verdict_from"] = "estimate"
    pred = model.predict(soil, 0.0)
    margin = float(pred.margin)
    row.update({"verdict_estimate": Verdict(a.verdict).name, "verdict_truth": "GO" if bool(pred.go) else "NO_GO",
                "p_go": round(float(a.p_go), 6), "true_margin": round(margin, 6),
                "clear_case": abs(margin) > CLEAR_MARGIN})
    row["verdict_match"] = row["verdict_estimate"] == row["verdict_truth"]

    if spec["bound"]:
        t0 = time.perf_counter()
        try:
            b = information_bound(truth, spec)
            row["bound_sigma_ln_k_eq"] = b.pop("sigma_ln_k_eq")
            row.update({f"bound_p_{k}": v for k, v in b.items()})
        except Exception as exc:  # noqa: BLE001 - the bound is an aside: the run's score stands without it
            row["bound_note"] = " ".join(f"not computed: {type(exc).__name__}: {exc}".split())[:300]
        row["bound_s"] = round(time.perf_counter() - t0, 3)
    else:
        row["bound_note"] = "not computed (bound: false)"
    return row


def _category(name: str) -> str:
    import yaml

    from terramech.library import soil_config_dir

    try:
        data = yaml.safe_load((soil_config_dir() / f"{name}.yaml").read_text())
        return str(data.get("category", ""))
    except (OSError, yaml.YAMLError, AttributeError):
        return ""
