"""Online soil-parameter estimation from the probe stream: sliding-window least squares.

What one probe wheel identifies
-------------------------------
One wheel width cannot separate kc from kphi (Bekker) or k1 from k2 (Reece): the pressure law only
sees k_eq = kc / b + kphi at the probe width b (``StreamTruth.pressure_modulus``). The unknowns are
therefore

=====  ===============================================  ================================
name   meaning                                          estimation coordinate
=====  ===============================================  ================================
k_eq   pressure modulus at the probe width, N/m^(n+2)    ln k_eq
n      sinkage exponent at zero slip (n0)                n
c      cohesion, Pa                                      asinh(c / 200 Pa)
phi    internal friction angle, rad                      phi
K      Janosi-Hanamoto shear modulus, m                  ln K
c1     Wong-Reece theta_m coefficient                    c1
c2     Wong-Reece theta_m slip coefficient                c2
n1     slip-sinkage coefficient, n = n0 + n1 |s|         n1
=====  ===============================================  ================================

The map is :mod:`terramech.coordinates` (one source for the whole chain; why asinh for c and why
200 Pa: its docstring).

n1 (slip-sinkage, Lyasko 2010 / Ding et al. 2011; Zhou et al. 2023 for the Mars simulant of
``configs/soils``) is appended last, so the indices of the first seven stay. It shows only through
how the load-sinkage law changes with the slip: with the slip held constant only n0 + n1 s is
constrained, n1 stays near its prior (std ratio about 1, reported not identified) and the ridge
along n0 - n1 is a weak direction, so n is reported not identified either instead of being
given a false precision.

theta2 is measured (camera) and enters as an input with its noise. c and phi act only through the
shear stress, so they show in DP and T and, apart, only in how the shear changes with the load:
cohesion scales with the contact area, friction with the normal stress. With the load held
constant only a combination of the two is constrained, and :class:`SoilEstimate` says so.

Estimator
---------
:class:`WindowEstimator` keeps a sliding window of validated samples and solves, with casadi and
IPOPT, a robust weighted nonlinear least-squares problem on the Wong & Reece (1967) equations
(:func:`terramech.equations.contact_forces` with ``xp=casadi``: the same body as the numpy model,
Gauss-Legendre nodes in the graph):

    minimise  1/2 sum_i w_i rho(|e_i|^2) + 1/2 |U (x - m)|^2,   theta = centre + scale * x,
    e_i = [A_i (y_i - h(theta; theta1_i, s_i, theta2_i)); (theta1_i - theta1_meas) / sigma;
           (R (1 - cos theta1_i) - z_meas) / sigma_z; (theta2_i - theta2_meas) / sigma]
    over x and the latent true angles theta1_i, theta2_i of every window sample; bounds on theta
    and on the angles, c1 + c2 <= 0.99.

* Errors in variables: y_i = (W, DP, T) measured; the camera angles are noisy and W is steep in
  theta1 (W ~ theta1^(2n+1)). Taking them as exact inputs, with their noise only folded into the
  weights (effective variance, held fixed in each solve), gave regression dilution: n and k_eq
  came out low by 1-3 sigma on the shallow-sinking soils, growing with the angle noise. So each
  sample's true theta1 and theta2 are NLP variables (scaled by their 1-sigma), measured by the
  camera theta1, by the sinkage through z = R (1 - cos theta1), and by the camera theta2: the
  profile (joint) likelihood, consistent here. The slip noise (0.005 against a 0.05-0.5 schedule)
  stays first-order in the force weights: A_i = chol(Sigma_y + g_s g_s' sigma_s^2)^-1.
* rho is Huber's loss on the per-sample Mahalanobis distance (threshold from the chi-square
  quantile ``huber_prob``). The outlier gate: samples whose force residual at the reference
  angles, under the full first-order covariance Sigma_y + G Sigma_u G', lies beyond the
  ``gate_prob`` quantile at the current estimate get w_i = 0. A cold estimator's first solve is
  ungated (Huber only) and re-gates at its own solution.
* x is scaled by the prior (prior N(0, I)), so every variable is O(1) for IPOPT. IPOPT gets the
  Gauss-Newton Hessian (sum w_i psi_i J_i' J_i + U' U, psi the Huber weight; arrow-shaped through
  the latent angles): positive semi-definite and a fraction of the cost of the exact Hessian.
* Arrival cost (moving-horizon estimation): a sample leaving the window is folded into the
  quadratic prior term (U, m) with its Gauss-Newton linearisation, latents eliminated, at the
  arrival cost's one linearisation point x_a. The retired samples' data columns, latents and
  Huber weights are kept (26 numbers each; weights as at their last solve in the window), so
  when the arrival cost's linearisation error is predicted (from the window's own samples) to
  move the estimate by more than :data:`RELINEARISE_BIAS_SIGMA` (0.1) posterior sigmas, or the
  estimate is more than :data:`RELINEARISE_SIGMA` (1) from x_a, the whole arrival cost is
  re-linearised, after up to :data:`BATCH_GN_STEPS` Gauss-Newton steps on all samples (window
  and retired, latents included), and the window is solved again
  (:meth:`WindowEstimator._arrival_stale`); the posterior information takes the window's
  Jacobians at x_a too, so it comes from one point. Information from two linearisation points is spurious on the curved
  ridges at constant load: the first-estimate-Jacobian scheme this replaced (every retired
  sample at the estimate of the first retirement) gave ln k_eq 13.89 +- 0.078 on a dry-sand
  stream whose one-batch estimate is 13.88 +- 0.24 (truth 14.25), and 2-sigma coverage of
  k_eq of 79 % over the 300-run stream study. Re-linearised, the windowed estimate is the
  batch one (``tests/terramech/test_arrival_cost.py``: within 0.03 sigma, 1-sigma within 1 %);
  on 40 streams of that study (window 100, 200 samples) 2-sigma coverage of k_eq went from
  88 % to 95 % (the one-batch estimate's 95 %), RMS z of ln k_eq from 1.31 to 1.04 (batch
  1.00). It costs about a third more CPU on a long offline log (3000 rows, window 100).
  ``arrival_cost=False`` gives a plain sliding window over the original prior.

* Slip: regression-calibrated over the window (:func:`_calibrated_slip`), so the slip noise
  gives n1 no information of its own when the slip does not vary.
* Noise learned from the data: per force channel a nominal and a load-proportional variance
  component, estimated from the segment's residuals (the window's at the solution, the retired
  samples' at the arrival cost's point) with a weak prior and iterated with the solve
  (:class:`MeasurementNoise`); the weights, the Huber threshold, the gate, the arrival cost
  (its samples re-whitened when the noise moves, :data:`RELINEARISE_NOISE_TOL`) and the
  posterior all use the learned noise. Per-sample limb 1-sigma replace the nominal model.
* Model mismatch: a chi-square test of the window and runs tests of the force residuals
  against the slip and the load; when one fails the estimate says ``model_mismatch`` and its
  covariance is inflated by the measured excess (:meth:`WindowEstimator._mismatch_tests`).
* A NaN theta2 is latent under a rebound prior (:class:`MeasurementNoise`), not a reject.

Posterior covariance: the Gauss-Newton information of x at the solution (latent angles eliminated
by their Schur complement, plus U' U), inverted and mapped to the physical parameters with the
scaling Jacobian. Identifiability (:func:`identifiability`): the posterior is compared with the
original prior in prior-standard-deviation units; eigen-directions of the posterior information
whose std is above ``identifiable_ratio`` (0.5) prior stds are reported as named combinations
(:attr:`SoilEstimate.weak_directions`), and a parameter is identified when its own std ratio is
below 0.5 and it has no large share in a weak direction.

Sources: Bekker (1956) / Wong (2008) pressure-sinkage, Wong & Reece (1967) stress distribution,
Janosi & Hanamoto (1961) shear, as implemented in :mod:`terramech.equations`; Huber (1964) loss;
Foerstner (1979) and Koch (1999) variance components; Carroll et al. (2006) regression
calibration; Wald & Wolfowitz (1940) runs test; Laplace evidence as in MacKay (2003, ch. 27);
Rao, Rawlings & Mayne (2003) for the arrival cost of moving-horizon estimation; Huang, Mourikis &
Roumeliotis (2008) on the inconsistency of estimators linearised at several points.

Modules
-------
The estimator is split along its seams; this module re-exports their public names (and the
private ones other modules and tests use), so ``terramech.estimate`` stays the one import:

* :mod:`terramech.estimation_space`: parameter names, units, the box and its constraints,
  the coordinate map, the tolerances (numpy only: the planner imports it).
* :mod:`terramech.soil_prior`: :class:`SoilPrior` and :data:`DEFAULT_PRIOR_STD`.
* :mod:`terramech.measurements`: :class:`MeasurementNoise`, :func:`prepare_sample`,
  :data:`REJECT_REASONS`, the slip calibration.
* :mod:`terramech.estimate_nlp`: the casadi model of a window and its IPOPT solver.
* :mod:`terramech.estimate_result`: :class:`SoilEstimate`, :func:`identifiability`.
* :mod:`terramech.window_estimator`: :class:`WindowEstimator` and its noise learning
  (:func:`effective_noise_scale`).
"""
from __future__ import annotations

import math
import time

import numpy as np

from .estimate_nlp import (
    _DATA,
    _ND,
    _PAD,
    IPOPT_OPTIONS,
    _Buffered,
    _compiled,
    _sample_functions,
    _SymbolicParameters,
    _window_solver,
    compiled_cache_dir,
    jit_available,
)
from .estimate_result import WEAK_COMPONENT, SoilEstimate, _jsonable, identifiability
from .estimation_space import (
    _C1_PLUS_C2_MAX,
    _DIM,
    _N_MIN,
    C_INDEX,
    C_REF_PA,
    COORDINATE_NAMES,
    LOG_SCALE,
    PARAMETER_NAMES,
    TOLERANCES,
    UNITS,
    _from_estimation,
    _to_estimation,
    within_tolerance,
)
from .estimation_space import LOWER as _LOWER
from .estimation_space import UPPER as _UPPER
from .measurements import (
    _NROW,
    _ROW,
    REJECT_REASONS,
    MeasurementNoise,
    _calibrated_slip,
    _declared_force_noise,
    _neighbour_median,
    prepare_sample,
)
from .soil_prior import DEFAULT_PRIOR_STD, SoilPrior
from .window_estimator import (
    _SCALE_MIN,
    BATCH_GN_STEPS,
    MAX_GATED_SHARE,
    MAX_RELINEARISE_PASSES,
    RELINEARISE_BIAS_SIGMA,
    RELINEARISE_NOISE_TOL,
    RELINEARISE_SIGMA,
    SCALE_TOL,
    SCALE_TOL_WARM,
    SERIAL_MIN_PAIRS,
    SERIAL_RHO_MAX,
    SERIAL_TOL,
    WindowEstimator,
    effective_noise_scale,
    estimator_inputs,
)

__all__ = [
    "PARAMETER_NAMES",
    "LOG_SCALE",
    "C_REF_PA",
    "UNITS",
    "DEFAULT_PRIOR_STD",
    "REJECT_REASONS",
    "SoilPrior",
    "MeasurementNoise",
    "SoilEstimate",
    "TOLERANCES",
    "within_tolerance",
    "WindowEstimator",
    "identifiability",
    "effective_noise_scale",
    "prepare_sample",
    "time_window_solve",
    "jit_available",
    "compiled_cache_dir",
]


def _benchmark_stream(n_samples: int, seed: int):
    from .library import load_soil, load_wheel
    from .stream import load_schedule, simulate_stream, slip_schedule

    soil, wheel = load_soil("shibly2005_dry_sand"), load_wheel("probe_wheel")
    samples, truth = simulate_stream(soil, wheel, load_n=load_schedule(n_samples, 40.0),
                                     slip=slip_schedule(n_samples), seed=seed)
    rng = np.random.default_rng(seed)
    prior = SoilPrior(mean=_to_estimation(_true_values(truth)) + rng.normal(0.0, DEFAULT_PRIOR_STD),
                      name="truth + prior draw")
    return samples, truth, wheel, prior


def _true_values(truth) -> np.ndarray:
    s = truth.soil
    return np.array([truth.pressure_modulus, float(s.n0), float(s.c), float(s.phi_rad), float(s.K),
                     float(s.c1), float(s.c2), float(s.n1)])


def time_window_solve(n_samples: int = 100, repeats: int = 20, seed: int = 0, *, jit: bool = False) -> dict:
    """Wall time of the window estimator on a dry-sand stream (40 N base load), ms.

    Not a test: for the benchmark table. The stream and prior are those of the tests (truth moved
    by a seeded draw of the prior spread).

    ``build_ms``: building the NLP (once per window size); ``cold_ms``: first update of a fresh
    estimator on ``n_samples`` samples (ungated solve plus re-gating passes); ``warm_ms``: median
    of ``repeats`` pushes of one new sample into a full window (validation, weights, solve,
    covariance); ``warm_solve_ms``: the IPOPT part of those; ``warm_iterations``: median IPOPT
    iterations. ``jit``: see :class:`WindowEstimator` (``build_ms`` then includes the compile).
    """
    samples, _, wheel, prior = _benchmark_stream(n_samples + repeats, seed)
    _window_solver.cache_clear()
    _sample_functions.cache_clear()
    t0 = time.perf_counter()
    est = WindowEstimator(wheel, prior, window=n_samples, jit=jit)
    build = (time.perf_counter() - t0) * 1e3
    t0 = time.perf_counter()
    est.update(samples[:n_samples])
    cold = (time.perf_counter() - t0) * 1e3
    warm, solve, iters = [], [], []
    for sample in samples[n_samples:n_samples + repeats]:
        t0 = time.perf_counter()
        est.push(sample)
        warm.append((time.perf_counter() - t0) * 1e3)
        solve.append(est.last_stats.get("solve_ms", math.nan))
        iters.append(est.last_stats.get("iterations", 0))
    return {"n_samples": n_samples, "jit": jit, "build_ms": build, "cold_ms": cold,
            "warm_ms": float(np.median(warm)),
            "warm_solve_ms": float(np.median(solve)), "warm_iterations": float(np.median(iters))}
