"""The sliding-window soil estimator (:class:`WindowEstimator`) and its noise learning.

The problem, the arrival cost, the noise learned from the data, the mismatch tests and the
posterior are described in :mod:`terramech.estimate`; the NLP is :mod:`terramech.estimate_nlp`,
the measurement model :mod:`terramech.measurements`, the result
:mod:`terramech.estimate_result`. :func:`effective_noise_scale` reads a channel's learned
noise against the nominal noise of its shape (what the planner's suspect rule reads).
"""
from __future__ import annotations

import math
import time
from collections import Counter, deque
from collections.abc import Iterable
from dataclasses import replace

import numpy as np
from scipy.special import ndtr
from scipy.stats import chi2

from .coordinates import LOWER as _LOWER
from .coordinates import PARAMETER_NAMES, jacobian
from .coordinates import UPPER as _UPPER
from .errors import TerramechError
from .estimate_nlp import _DATA, _ND, _PAD, IPOPT_OPTIONS, _window_solver
from .estimate_result import SoilEstimate, identifiability
from .estimation_space import _C1_PLUS_C2_MAX, _DIM, _from_estimation
from .measurements import MeasurementNoise, _calibrated_slip, _declared_force_noise, _neighbour_median, prepare_sample
from .params import Wheel
from .soil_prior import SoilPrior

__all__ = [
    "WindowEstimator",
    "estimator_inputs",
    "effective_noise_scale",
    "SCALE_TOL",
    "SCALE_TOL_WARM",
    "SERIAL_RHO_MAX",
    "SERIAL_MIN_PAIRS",
    "SERIAL_TOL",
    "MAX_GATED_SHARE",
]

#: Relative change of a learned noise scale (sqrt of a variance component) below which the
#: noise has settled and :meth:`WindowEstimator.estimate` stops re-solving for it.
SCALE_TOL = 0.05
#: The same for a warm estimator (one that has solved before): the scales move a little with each
#: new sample; below this they are used from the next solve on rather than re-solved for (a
#: re-solve on 40 % of the pushes cost 40 % more time per push on average).
SCALE_TOL_WARM = 0.15
_SCALE_MIN = 0.05  # smallest learned noise scale against the nominal (keeps the weights finite)

#: Largest lag-1 autocorrelation of the residuals taken (MeasurementNoise.serial_correlation):
#: variance factor (1 + r) / (1 - r) at most 39, an effective sample size of 100 frames at least
#: 2.6 (the closed loops' longest correlation time, 21 frames, is r = 0.91).
SERIAL_RHO_MAX = 0.95
#: Fewest consecutive used sample pairs for a serial-correlation reading (else factor 1).
SERIAL_MIN_PAIRS = 10
#: Relative change of a group's serial factor that counts as unsettled (another pass).
SERIAL_TOL = 0.1

#: Share of the window above which the first gating pass of a solve is taken as a sign of a wrong
#: estimate rather than of outliers (see :meth:`WindowEstimator.estimate`).
MAX_GATED_SHARE = 0.3


def effective_noise_scale(components: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Each force channel's learned noise against the nominal noise of the same shape (3,).

    The learned variance of channel c is sigma^2 = a v1 + b v2 (``components`` (3, 2) rows
    (a, b); ``basis`` (n, 3, 2) the nominal force-proportional v1 and load-proportional v2 of
    each sample, :meth:`WindowEstimator._noise_basis`). At the window's typical forces (the
    means <v1>, <v2> over the samples where the channel is measured) the two components carry
    p1 = a <v1> and p2 = b <v2>; the nominal variance of that mix of shapes is
    V_nom = (p1 <v1> + p2 <v2>) / (p1 + p2), and the effective scale is
    sqrt((p1 + p2) / V_nom): sqrt(a) for a force-proportional noise, sqrt(b) for a
    load-proportional one, and for a mix a value weighted towards the component that carries
    the variance. Reading one component alone is wrong twice over: the load-proportional
    nominal (frac W) is 3-30x the force-proportional one (frac DP) of a drawbar pull near zero,
    so a correct 1x load noise reads 3-30x against the force-shaped nominal; and where DP / W
    varies little over the window the two shapes are nearly collinear and the data fix the sum,
    not the split (on the fourth session's load-noise streams the force component came out at
    10-22x with the channel's whole noise about right). A component carrying the variance at
    10x or more reads 10x or more, whichever its shape. NaN for a channel measured nowhere.
    """
    basis = np.asarray(basis, float)
    out = np.full(3, math.nan)
    for c in range(3):
        here = basis[:, c, 0] > 0.0
        if not here.any():
            continue
        mean = basis[here, c, :].mean(axis=0)
        part = np.asarray(components[c], float) * mean
        total = float(part.sum())
        nominal = float(part @ mean) / total if total > 0.0 else 0.0
        out[c] = math.sqrt(total / nominal) if nominal > 0.0 else math.nan
    return out


def estimator_inputs(wheel, prior, noise):
    """Checked (wheel, radius_m, width_m, prior, noise) of an estimator; defaults for None.

    The prior defaults to :meth:`SoilPrior.generic` ``("sand")``, the noise to
    :class:`MeasurementNoise` ``()``.
    """
    if not isinstance(wheel, Wheel) or wheel.shape != ():
        raise TypeError("wheel must be a scalar terramech.Wheel")
    if prior is not None and not isinstance(prior, SoilPrior):
        raise TypeError(f"prior must be a SoilPrior, got {type(prior).__name__}")
    if noise is not None and not isinstance(noise, MeasurementNoise):
        raise TypeError(f"noise must be a MeasurementNoise, got {type(noise).__name__}")
    return (wheel, float(wheel.radius_m), float(wheel.width_m),
            SoilPrior.generic("sand") if prior is None else prior, MeasurementNoise() if noise is None else noise)


#: Distance (posterior sigmas, Mahalanobis in the posterior information of x) the estimate may move
#: from the arrival cost's linearisation point before the whole arrival cost is re-linearised at
#: it, whatever the predicted error (:meth:`WindowEstimator._arrival_stale`): the posterior
#: information is taken at that point, and beyond a sigma it is no longer the estimate's.
RELINEARISE_SIGMA = 1.0
#: Predicted shift of the estimate (posterior sigmas) from the arrival cost's linearisation error
#: above which it is re-linearised: a tenth of a sigma is the agreement asked of the offline
#: against the online path, and well inside the 2-sigma intervals.
RELINEARISE_BIAS_SIGMA = 0.1
#: Re-linearisations (each followed by a solve) one :meth:`WindowEstimator.estimate` may add to its
#: ``max_passes``; the solve after one moves the estimate far less than the one before it.
MAX_RELINEARISE_PASSES = 2
#: Gauss-Newton steps on all samples at most per re-linearisation (:meth:`WindowEstimator._relinearise`).
BATCH_GN_STEPS = 4
#: Relative change of a window sample's force 1-sigma (the learned noise against the one the arrival
#: cost's samples are whitened with) above which the arrival cost is re-whitened and re-linearised
#: (:meth:`WindowEstimator._noise_moved`): the segment's samples are weighted by one noise model.
RELINEARISE_NOISE_TOL = 0.15


#: Per retired sample, the noise context of its last solve in the window (what its noise readings
#: at the arrival cost's point need, :meth:`WindowEstimator._noise_readings`): noise basis
#: v1, v2 per force channel, slip part of each channel's variance, the modelled variance
#: a v1 + b v2 its whitening used, the force group's serial factor, residual dof.
_NOISE_CONTEXT = 6 + 3 + 3 + 1 + 1
_BIAS_Z = _DATA.index("bias_z")
#: depth bins of the run-constant camera bias (_consider_bias): frames within one bin share it,
#: frames of other bins have their own. The rendered frames' raster errors decorrelate once the
#: soil line has moved 0.25-0.5 camera px (wheelsink.uncertainty), 0.2-0.4 mm at the closed-loop
#: cameras' 1.3-1.5 px per mm: one constant bias over the window read a 2-3 % compression of
#: theta1 over a deep soil's load range (HIT-LSS1: -0.1 deg at 40-50 deg, +0.06 at 25-30) as no
#: uncertainty, and k_eq came out 5-14 % off with a 4 % 1-sigma on 11 of 28 patches
BIAS_DEPTH_BIN_M = 0.4e-3
_BIAS_BINS = 256


class _RetiredSamples:
    """Growing store of the samples that left the window: data column (see ``_DATA``), latent
    angles (xi, eta), Huber weight and noise context (:data:`_NOISE_CONTEXT`) of each, in
    retirement order (amortised O(1) appends)."""

    def __init__(self):
        self._data = np.empty((_ND, 64))
        self._lat = np.empty((64, 2))
        self._w = np.empty(64)
        self._noise = np.empty((64, _NOISE_CONTEXT))
        self._n = 0
        self.folded = 0  # samples already in the arrival cost

    def __len__(self) -> int:
        return self._n

    def append(self, column, lat, weight, noise) -> None:
        if self._n == self._w.size:
            grow = 2 * self._w.size
            self._data = np.concatenate([self._data, np.empty((_ND, grow - self._n))], axis=1)
            self._lat = np.concatenate([self._lat, np.empty((grow - self._n, 2))])
            self._w = np.concatenate([self._w, np.empty(grow - self._n)])
            self._noise = np.concatenate([self._noise, np.empty((grow - self._n, _NOISE_CONTEXT))])
        self._data[:, self._n] = column
        self._lat[self._n] = lat
        self._w[self._n] = weight
        self._noise[self._n] = noise
        self._n += 1

    def noise_context(self) -> np.ndarray:
        """(n, :data:`_NOISE_CONTEXT`) noise context of the retired samples (a view)."""
        return self._noise[:self._n]

    def view(self):
        """(data (ND, n), latents (n, 2), weights (n,)): views, the latents writable in place."""
        return self._data[:, :self._n], self._lat[:self._n], self._w[:self._n]


class WindowEstimator:
    """Sliding-window soil estimator (casadi + IPOPT), warm-started, with an arrival cost.

    Each window sample carries two latent variables, its true theta1 and theta2, so the noisy
    camera angles enter as measurements (errors in variables) rather than as exact inputs: with
    the angles taken as exact, least squares underestimates the steepness of W(theta1) (regression
    dilution), which biased n and k_eq low by one to three sigma on shallow-sinking soils.

    Parameters
    ----------
    wheel : Wheel
        Probe wheel (scalar radius and width).
    prior : SoilPrior, optional
        Default :meth:`SoilPrior.generic` ``("sand")``.
    window : int
        Samples in the window (the NLP is built once for this size).
    nodes : int
        Gauss-Legendre nodes per contact region in the NLP. 8 keeps the quadrature error near
        1e-5 of the forces over the test soils, far below the 2 % force noise.
    noise : MeasurementNoise, optional
        Residual weighting; defaults match :class:`terramech.stream.StreamNoise`.
    huber_prob, gate_prob : float
        Chi-square quantiles (per sample) of the Huber threshold and of the outlier gate.
    arrival_cost : bool
        Fold samples leaving the window into the prior term (moving-horizon estimation).
    identifiable_ratio : float
        Posterior/prior std ratio below which a parameter counts as identified.
    solve_every : int
        :meth:`push` solves every this many accepted samples (1: every sample).
    max_passes : int
        Re-gating passes (solves) of one update at most.
    ipopt_options : dict, optional
        Extra IPOPT options (``{"ipopt.max_iter": 50}``); the NLP is rebuilt for a new set.
    jit : bool
        Compile the per-sample model functions but the cost (which IPOPT differentiates) to C
        (:func:`_compiled`: needs a C compiler; about 10 s per function once per machine, kept in
        :func:`compiled_cache_dir`), then their evaluations (the Gauss-Newton Hessian, the
        linearisations of the window and of the arrival cost's samples, the weights) run about
        3 times faster, to the same numbers.
    mismatch_alpha : float
        Family-wise level of the model-mismatch tests (chi-square and runs, Bonferroni over them;
        :meth:`_mismatch_tests`).
    """

    def __init__(self, wheel: Wheel, prior: SoilPrior | None = None, *, window: int = 100, nodes: int = 8,
                 noise: MeasurementNoise | None = None, huber_prob: float = 0.99, gate_prob: float = 0.9999,
                 arrival_cost: bool = True, identifiable_ratio: float = 0.5, solve_every: int = 1,
                 max_passes: int = 4, ipopt_options: dict | None = None, jit: bool = False,
                 mismatch_alpha: float = 1e-3):
        self.wheel, self.radius_m, self.width_m, self.prior, self.noise = estimator_inputs(wheel, prior, noise)
        for key, value in (("window", window), ("solve_every", solve_every), ("max_passes", max_passes),
                           ("nodes", nodes)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise TerramechError(f"{key} = {value!r} must be a positive integer")
        for key, value in (("huber_prob", huber_prob), ("gate_prob", gate_prob),
                           ("identifiable_ratio", identifiable_ratio), ("mismatch_alpha", mismatch_alpha)):
            if not 0.0 < value < 1.0:
                raise TerramechError(f"{key} = {value!r} must be in (0, 1)")
        self.window = window
        self.nodes = nodes
        self.mismatch_alpha = float(mismatch_alpha)
        self.arrival_cost = bool(arrival_cost)
        self.identifiable_ratio = float(identifiable_ratio)
        self.solve_every = solve_every
        self.max_passes = max_passes
        options = dict(IPOPT_OPTIONS)
        options.update(ipopt_options or {})
        self._options = tuple(sorted(options.items()))
        self._huber = {dof: math.sqrt(chi2.ppf(huber_prob, dof)) for dof in range(1, 7)}
        # winsorising of one channel's squared residual at the 1-dof Huber threshold k^2, and the
        # mean of min(chi2_1, k^2) that makes it unbiased for Gaussian noise
        k2 = float(chi2.ppf(huber_prob, 1))
        self._winsor_k2 = k2
        self._winsor_mean = float(chi2.cdf(k2, 3) + k2 * chi2.sf(k2, 1))
        self._gate = {dof: float(chi2.ppf(gate_prob, dof)) for dof in range(1, 4)}
        self.jit = bool(jit)
        self._nlp = _window_solver(window, self.radius_m, self.width_m, self.nodes, self._options, self.jit,
                                   float(self.wheel.shear_radius_m) if self.wheel.grousered else None)
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget all samples and return to the prior."""
        self._rows: deque[np.ndarray] = deque()
        self._lat: deque[np.ndarray] = deque()  # latent (xi, eta) per window sample: warm start
        # per sample: (NLP data, latents, weight, noise context) of the last solve
        self._lin: deque[tuple | None] = deque()
        self.rejected: Counter = Counter()
        self._x = np.zeros(_DIM)  # scaled estimate; prior mean at x = 0
        self._lam_x = np.zeros(_DIM)
        self._lam_g = np.zeros(1)
        self._m = np.zeros(_DIM)  # arrival cost centre (scaled)
        self._U = np.eye(_DIM)  # arrival cost square root: |U (x - m)|^2
        self._retired = _RetiredSamples()  # the arrival cost's samples, kept to re-linearise it
        self._H, self._g = np.zeros((_DIM, _DIM)), np.zeros(_DIM)  # their quadratic at _x_lin
        self._window_at_a = None  # (e, Jx, Jl) of the window at _x_lin (_posterior_info)
        self._x_lin = np.zeros(_DIM)  # linearisation point of the arrival cost (scaled)
        self.relinearisations = 0  # times the whole arrival cost was re-linearised
        self._vc = np.array([[1.0, 0.0]] * 3)  # noise components (a, b) per force channel W, DP, T
        # summed noise readings (_noise_readings) of the retired samples, and their residual dof
        self._noise_retired = np.zeros((3, 8))
        self._noise_retired_dof = 0.0
        self._arrival_noise = (self._vc.copy(), 1.0)  # (vc, force serial factor) the retired samples are whitened with
        self._serial = np.ones(2)  # serial-correlation variance factors (geometry, forces)
        self._bias_G = np.zeros((_BIAS_BINS, _DIM, 3))  # arrival cost's d g / d (unit camera bias) per depth bin
        self._thin_G = np.zeros(_DIM)  # and d g / d (unit thin-strip bias amplitude)
        self._solved_once = False
        self._pending = 0
        self._last: SoilEstimate | None = None
        self._gated_last = 0  # samples gated in the window at the last successful solve
        self.solves = 0  # estimate() calls (solves, including failed and empty ones)
        self.last_stats: dict = {}

    @property
    def samples_in_window(self) -> int:
        """Accepted samples currently in the window."""
        return len(self._rows)

    @property
    def pending_samples(self) -> int:
        """Accepted samples no solve has used yet."""
        return self._pending

    # ----------------------------------------------------------------- streaming API
    def push(self, sample) -> SoilEstimate:
        """Add one sample; solve every ``solve_every`` accepted samples; return the estimate.

        Between solves the estimate is the last solve's, with :attr:`SoilEstimate.rejected`
        brought up to date (a new object only when a count changed; :attr:`solves` counts the
        solves, to tell a new solve from a refreshed count).
        """
        if self._add(sample):
            self._pending += 1
        if self._last is None or self._pending >= self.solve_every:
            return self.estimate()
        return self._current()

    def _rejected_counts(self) -> dict:
        """Every sample not used: validation rejects since the start, plus the samples gated in
        the window at the last solve."""
        counts = Counter(self.rejected)
        if self._gated_last:
            counts["gated_outlier"] = self._gated_last
        return dict(counts)

    def _current(self) -> SoilEstimate:
        """The last estimate with the reject counts of now (validation rejects after the last solve
        were missing from it: a log that ended on 23 rejected samples reported 1)."""
        counts = self._rejected_counts()
        if self._last.rejected != counts:
            self._last = replace(self._last, rejected=counts)
        return self._last

    def update(self, samples: Iterable) -> SoilEstimate:
        """Add many samples and solve once at the end (and earlier only where the window would
        slide past samples no solve has used yet, so their arrival-cost linearisation is sound)."""
        for sample in samples:
            if self._add(sample):
                self._pending += 1
        return self.estimate()

    def _add(self, sample) -> bool:
        row, reason = prepare_sample(sample, self.noise, self.radius_m)
        if row is None:
            self.rejected[reason] += 1
            return False
        if len(self._rows) >= self.window:
            if self._lin[0] is None:  # never solved with this sample: solve before it leaves
                self.estimate()
            self._retire()
        self._rows.append(row)
        self._lat.append(np.zeros(2))
        self._lin.append(None)
        return True

    def _retire(self) -> None:
        """Drop the oldest window sample; a used one joins the arrival cost at the next solve."""
        self._rows.popleft()
        self._lat.popleft()
        lin = self._lin.popleft()
        if not self.arrival_cost or lin is None:
            return
        column, lat, weight, noise = lin
        if weight > 0.0:  # gated samples (weight 0) carry no information
            self._retired.append(column, lat, weight, noise)

    def _gauss_newton_terms(self, x, data, lat, weight, evaluated=None, noise_context=None):
        """Gauss-Newton information H and gradient g at ``x`` of the samples with data columns
        ``data`` (ND, N), latents ``lat`` (N, 2) and Huber weights ``weight`` (N,), their latents
        eliminated (Schur complement), and per sample (L'L)^-1 L' e (N, 2) and (L'L)^-1 L' Jx
        (N, 2, 8): a step dx of x takes the latents by -(those) applied to (1, dx).

        Evaluated in blocks of the window's mapped model (one casadi call per ``window`` samples),
        or taken from ``evaluated`` = (e, Jx, Jl) of the samples at (x, lat) when given (at most
        ``window`` samples). With ``noise_context`` (N, :data:`_NOISE_CONTEXT`) of retired
        samples, also their summed noise readings at (x, lat) (:meth:`_retired_readings`) in
        ``self._gn_noise``, ``self._gn_noise_dof``.
        """
        H, g = np.zeros((_DIM, _DIM)), np.zeros(_DIM)
        self._gn_cost = 0.0  # 1/2 sum w |e|^2 at (x, lat): the line search of _relinearise
        self._gn_bias = np.zeros((_BIAS_BINS, _DIM, 3))  # d g / d (unit bias on theta1, z, theta2) per depth bin
        self._gn_thin = np.zeros(_DIM)  # d g / d (unit amplitude of the thin-strip bias)
        self._gn_noise, self._gn_noise_dof = np.zeros((3, 8)), 0.0
        N = weight.size
        lat_e, lat_x = np.empty((N, 2)), np.empty((N, 2, _DIM))
        size = self.window
        for a in range(0, N, size):
            b = min(a + size, N)
            if evaluated is not None:
                e, Jx, Jl = evaluated
            else:
                cols = np.repeat(_PAD[:, None], size, axis=1)
                cols[:, :b - a] = data[:, a:b]
                e, Jx, Jl = self._linear(x, lat[a:b], cols, b - a)
            LtL = np.einsum("nri,nrj->nij", Jl, Jl)
            JlJx = np.einsum("nri,nrj->nij", Jl, Jx)  # L' Jx (n, 2, 8)
            Lte = np.einsum("nri,nr->ni", Jl, e)
            lat_e[a:b] = np.linalg.solve(LtL, Lte[:, :, None])[:, :, 0]
            lat_x[a:b] = np.linalg.solve(LtL, JlJx)
            w = weight[a:b]
            # Schur complement: Jx' (I - P) Jx and Jx' (I - P) e, P the latent hat matrix
            H += np.einsum("n,nri,nrj->ij", w, Jx, Jx) - np.einsum("n,nki,nkj->ij", w, JlJx, lat_x[a:b])
            g += np.einsum("n,nri,nr->i", w, Jx, e) - np.einsum("n,nki,nk->i", w, JlJx, lat_e[a:b])
            self._gn_cost += 0.5 * float(np.einsum("n,nr,nr->", w, e, e))
            if self.noise.geometry_bias_share > 0.0:  # only the consider term reads it (_consider_bias)
                self._gn_bias += self._binned_bias_gradient(data[:, a:b], Jx[:b - a], Jl[:b - a], w)
            if np.any(data[_BIAS_Z, a:b] > 0.0):
                self._gn_thin += self._thin_gradient(data[:, a:b], Jx[:b - a], Jl[:b - a], w)
            if noise_context is not None:
                q, d = self._retired_readings(data[:, a:b], e[:b - a], Jl[:b - a], noise_context[a:b])
                self._gn_noise += q
                self._gn_noise_dof += d
        return H, g, lat_e, lat_x

    def _retired_readings(self, data, e, Jl, context):
        """Summed noise readings (3, 8) and residual dof of retired samples (data columns
        ``data``, residuals ``e`` and latent Jacobians ``Jl`` at one point, noise ``context``):
        :meth:`_noise_readings` with each sample's own whitening (its data column's A, from the
        variances in its context), the IRLS weights at the current noise."""
        n = e.shape[0]
        basis = context[:, :6].reshape(n, 3, 2)
        x_slip, var_model, serial, dof = context[:, 6:9], context[:, 9:12], context[:, 12], context[:, 13]
        present = basis[:, :, 0] > 0.0  # the nominal variance is positive where a channel is measured
        mask = present[:, :, None] & present[:, None, :]
        A = data[12:21].T.reshape(n, 3, 3).transpose(0, 2, 1)  # column-major per slot (_data)
        L = np.linalg.inv(np.where(mask, A, np.eye(3)[None])) * mask  # chol(S_slip), missing channels 0
        whitened = serial[:, None] * var_model + x_slip
        q, d = self._noise_readings((None, e, None, Jl), L, x_slip, basis, self._arrival_noise[0], present,
                                    np.zeros(n, bool), dof, whitened=whitened, share_dof=float(dof.sum()))
        return q.sum(axis=0), float(d.sum())

    def _thin_gradient(self, data, Jx, Jl, w):
        """d g / d beta (8,) for the thin-strip bias beta b_i of each sample's readings: the line
        found b_i too deep (``bias_z``) reads z by b_i and both contact angles by b_i / (R sin h),
        h the half angle (a shift of the chord along its normal turns both ends by the same angle,
        as :func:`wheelsink.uncertainty.measurement_std` has it), with one beta ~ N(0, 1) over the
        window (the bias is a function of the depth, so frames at every load share its amplitude)."""
        half = 0.5 * (np.abs(data[0]) + np.abs(data[3]))
        b = data[_BIAS_Z]
        d_angle = b / (self.radius_m * np.maximum(np.sin(half), 0.05))
        return self._bias_gradient(data, Jx, Jl, w, np.stack([d_angle, b, d_angle], axis=1)).sum(axis=1)

    def _binned_bias_gradient(self, data, Jx, Jl, w):
        """:meth:`_bias_gradient` summed per depth bin (_BIAS_BINS, 8, 3): the bin of a sample is
        its reference sinkage R (1 - cos theta1_ref) over :data:`BIAS_DEPTH_BIN_M`."""
        per = self._bias_gradient(data, Jx, Jl, w, per_sample=True)
        z = self.radius_m * (1.0 - np.cos(data[0]))
        k = np.minimum((z / BIAS_DEPTH_BIN_M).astype(int), _BIAS_BINS - 1)
        out = np.zeros((_BIAS_BINS, _DIM, 3))
        np.add.at(out, k, per)
        return out

    @staticmethod
    def _bias_gradient(data, Jx, Jl, w, scale=None, per_sample=False):
        """sum_i w_i Jx_i' (I - P_i) D_i (8, 3): the change of the Gauss-Newton gradient per unit
        (1 rad, 1 m, 1 rad) bias of the camera theta1, sinkage and theta2 readings, D_i the
        whitened residual's derivative (rows 3-5: -w_theta1, -w_z, -1 / sigma_theta2; the
        reference theta1 moves with the readings, but that direction is the latent's and
        projected out)."""
        D = -np.stack([data[6], data[8], 1.0 / data[4]], axis=1)  # (n, 3)
        if scale is not None:  # per-sample bias (n, 3) in place of the unit one
            D = D * scale
        JxD = Jx[:, 3:6, :] * D[:, :, None]  # (n, 3 rows = bias k, 8)
        JlD = Jl[:, 3:6, :] * D[:, :, None]  # (n, 3, 2)
        LtL = np.einsum("nri,nrj->nij", Jl, Jl)
        lat_d = np.linalg.solve(LtL, np.transpose(JlD, (0, 2, 1)))  # (n, 2, 3)
        JlJx = np.einsum("nri,nrj->nij", Jl, Jx)  # (n, 2, 8)
        if per_sample:
            return np.einsum("n,nki->nik", w, JxD) - np.einsum("n,nji,njk->nik", w, JlJx, lat_d)
        return np.einsum("n,nki->ik", w, JxD) - np.einsum("n,nji,njk->ik", w, JlJx, lat_d)

    @staticmethod
    def _step_latents(data, lat, lat_e, lat_x, dx) -> None:
        """Latents (in place) by their Gauss-Newton step for the step ``dx`` of x, kept inside the
        angles' box (theta1 in [1e-3, pi/2], theta2 in [0, pi/2])."""
        lat -= lat_e + lat_x @ dx
        t1ref, s1, t2m, s2 = data[0], data[1], data[3], data[4]
        lat[:, 0] = np.clip(lat[:, 0], (1e-3 - t1ref) / s1, (math.pi / 2 - t1ref) / s1)
        lat[:, 1] = np.clip(lat[:, 1], -t2m / s2, (math.pi / 2 - t2m) / s2)

    def _linearise_retired(self, x, start: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Information and gradient at ``x`` of the retired samples from ``start`` on (latents
        eliminated); their latents take their Gauss-Newton step at ``x``.

        Each sample keeps the data column (whitening, Huber threshold) and the Huber weight of its
        last solve in the window: re-evaluating the weight at the arrival cost's point would need
        the window's gate and noise context the sample no longer has.
        """
        data, lat, weight = self._retired.view()
        data, lat, weight = data[:, start:], lat[start:], weight[start:]
        context = None
        if self.noise.learn_scale:
            context = self._retired.noise_context()[start:]
            self._rewhiten(data, context)
        H, g, lat_e, lat_x = self._gauss_newton_terms(x, data, lat, weight, noise_context=context)
        self._step_latents(data, lat, lat_e, lat_x, np.zeros(_DIM))
        return H, g

    def _set_arrival_cost(self, H, g) -> None:
        """(m, U) of 1/2 |x|^2 + 1/2 (x - x_a)' H (x - x_a) + g' (x - x_a): the original prior
        (N(0, I) in scaled coordinates) times the retired samples' quadratic at x_a."""
        self._H, self._g = H, g
        lam = np.eye(_DIM) + H
        self._m = np.linalg.solve(lam, H @ self._x_lin - g)
        self._U = np.linalg.cholesky(0.5 * (lam + lam.T)).T

    def _rewhiten(self, data, context) -> None:
        """Whiten retired samples (data columns' A and their context, in place) with the noise
        :attr:`_arrival_noise` = (components vc, force serial factor): the segment's noise is one
        model, so its arrival cost weights every retired sample by it, not by the noise of the
        sample's last window. S = L L' (L = A^-1) loses the variance it was whitened with,
        serial a v1 + b v2 from the context, and gains the one of now; the slip part stays."""
        n = context.shape[0]
        if n == 0:
            return
        vc, serial = self._arrival_noise
        basis = context[:, :6].reshape(n, 3, 2)
        present = basis[:, :, 0] > 0.0
        mask = present[:, :, None] & present[:, None, :]
        eye = np.eye(3)[None]
        A = data[12:21].T.reshape(n, 3, 3).transpose(0, 2, 1)
        L = np.linalg.inv(np.where(mask, A, eye))
        var_now = np.einsum("nck,ck->nc", basis, vc)
        shift = np.where(present, serial * var_now - context[:, 12:13] * context[:, 9:12], 0.0)
        S = L @ np.transpose(L, (0, 2, 1)) + shift[:, :, None] * eye
        A_new = np.linalg.inv(np.linalg.cholesky(np.where(mask, S, eye))) * mask
        data[12:21] = A_new.transpose(0, 2, 1).reshape(n, 9).T
        context[:, 9:12] = var_now
        context[:, 12] = serial

    def _noise_moved(self, basis, x_slip, vc, serial) -> bool:
        """Has the noise (components ``vc``, force serial factor ``serial``) moved from the one
        the arrival cost is whitened with by more than :data:`RELINEARISE_NOISE_TOL` in any window sample's
        force 1-sigma (slip part included)?"""
        if not len(self._retired) or not self.noise.learn_scale:
            return False
        vc_a, serial_a = self._arrival_noise
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = ((serial * np.einsum("nck,ck->nc", basis, vc) + x_slip)
                     / (serial_a * np.einsum("nck,ck->nc", basis, vc_a) + x_slip))
        ok = np.isfinite(ratio) & (ratio > 0.0)
        return bool(np.any(np.abs(np.sqrt(ratio[ok]) - 1.0) > RELINEARISE_NOISE_TOL))

    def _fold_retired(self) -> None:
        """Add the samples retired since the last solve to the arrival cost, at its point x_a."""
        start = self._retired.folded
        if start == len(self._retired):
            return
        if start == 0:  # the first retired samples: linearised at the estimate of their last solve
            self._x_lin = self._x.copy()
        if start == 0:
            self._arrival_noise = (self._vc.copy(), float(self._serial[1]))
        H, g = self._linearise_retired(self._x_lin, start)
        self._retired.folded = len(self._retired)
        if start == 0:
            self._bias_G, self._thin_G = self._gn_bias.copy(), self._gn_thin.copy()
            self._noise_retired, self._noise_retired_dof = self._gn_noise.copy(), self._gn_noise_dof
            self._set_arrival_cost(H, g)
        else:
            self._bias_G, self._thin_G = self._bias_G + self._gn_bias, self._thin_G + self._gn_thin
            self._noise_retired = self._noise_retired + self._gn_noise
            self._noise_retired_dof += self._gn_noise_dof
            self._set_arrival_cost(self._H + H, self._g + g)

    def _arrival_stale(self, x, lat, data, weight, info, at_x, at_a) -> bool:
        """Should the arrival cost be re-linearised at the solution ``x``?

        Yes when ``x`` is more than :data:`RELINEARISE_SIGMA` posterior sigmas (Mahalanobis in
        ``info``) from its point x_a, or when the arrival cost's linearisation error is predicted
        to move the estimate by more than :data:`RELINEARISE_BIAS_SIGMA`: the window's own
        samples (``data`` columns, latents ``lat`` at ``x``, Huber weights) show the error, the
        change of their gradient from x_a to x that their quadratic at x_a does not predict,
        g(x) - g(x_a) - H(x_a) (x - x_a), scaled by the retired samples' share of the weight.
        It is zero for a model linear in x, so on a long, well-determined segment (the model
        nearly linear over a posterior sigma) re-linearisations become rare, where a distance
        threshold alone would re-linearise every few hundred samples at a cost that grows with
        the segment. ``at_x``, ``at_a``: (e, Jx, Jl) of the window at ``x`` and at x_a.
        """
        if not len(self._retired):
            return False
        d = x - self._x_lin
        if float(d @ info @ d) > RELINEARISE_SIGMA**2:
            return True
        H_a, g_a, _, _ = self._gauss_newton_terms(self._x_lin, data, lat, weight, at_a)
        _, g_x, _, _ = self._gauss_newton_terms(x, data, lat, weight, at_x)
        share = float(self._retired.view()[2].sum()) / max(float(weight.sum()), 1e-12)
        miss = share * (g_x - g_a - H_a @ d)
        return float(miss @ np.linalg.solve(info, miss)) > RELINEARISE_BIAS_SIGMA**2

    def _arrival_state(self) -> tuple:
        """A copy of the arrival cost (point, quadratic, retired latents) for :meth:`_set_arrival_state`."""
        return (self._x_lin.copy(), self._H.copy(), self._g.copy(), self._m.copy(), self._U.copy(),
                self._retired.view()[1].copy(), self._retired.folded, self._bias_G.copy(), self._thin_G.copy(),
                self._noise_retired.copy(), self._noise_retired_dof, self._arrival_noise,
                self._retired.view()[0][12:21].copy(), self._retired.noise_context()[:, 9:13].copy())

    def _set_arrival_state(self, state: tuple) -> None:
        (self._x_lin, self._H, self._g, self._m, self._U, lat, self._retired.folded, self._bias_G, self._thin_G,
         self._noise_retired, self._noise_retired_dof, self._arrival_noise, whitening, context) = state
        self._retired.view()[0][12:21] = whitening
        self._retired.noise_context()[:, 9:13] = context
        self._retired.view()[1][:] = lat

    def _relinearise(self, x, window=None, noise=None) -> np.ndarray:
        """Re-linearise the whole arrival cost; returns its new point.

        Without ``window`` the point is ``x``. With ``window`` = (data columns, latents (n, 2),
        Huber weights) of the window at the solution ``x``, first up to :data:`BATCH_GN_STEPS`
        Gauss-Newton steps on all samples (window and retired, each at one point), latents
        included: a window solve against a quadratic arrival cost moves along a curved ridge
        only as far as the ridge stays straight (about 0.2 sigma per solve on dry sand with
        a 100-sample window), where the batch step follows it; the window solve that follows
        starts at the result.
        """
        x = np.array(x, float)
        if noise is not None and self.noise.learn_scale:  # the retired samples are whitened anew with it
            self._arrival_noise = noise
            self._rewhiten(self._retired.view()[0], self._retired.noise_context())
        if window is not None:
            data_w, lat_w, w_w = window
            r_data, r_lat, r_w = self._retired.view()
            data = np.concatenate([r_data, data_w], axis=1)
            lat = np.concatenate([r_lat, lat_w])
            weight = np.concatenate([r_w, w_w])
            lo, hi = (_LOWER - self.prior.mean) / self.prior.std, (_UPPER - self.prior.mean) / self.prior.std
            H, g, lat_e, lat_x = self._gauss_newton_terms(x, data, lat, weight)
            cost = self._gn_cost + 0.5 * float(x @ x)
            for _ in range(BATCH_GN_STEPS):
                lam = np.eye(_DIM) + H
                dx = -np.linalg.solve(lam, x + g)  # prior 1/2 |x|^2 plus the samples' quadratic
                if float(dx @ lam @ dx) < (0.5 * RELINEARISE_BIAS_SIGMA) ** 2:
                    break
                # backtracking on the batch cost: a full step along a flat, curved ridge can
                # overshoot it (a c-phi ridge at constant load went round in a 2-cycle)
                for t in (1.0, 0.5, 0.25):
                    x_t = np.clip(x + t * dx, lo, hi)
                    lat_t = lat.copy()
                    self._step_latents(data, lat_t, t * lat_e, lat_x, t * dx)
                    terms = self._gauss_newton_terms(x_t, data, lat_t, weight)
                    cost_t = self._gn_cost + 0.5 * float(x_t @ x_t)
                    if cost_t <= cost:
                        break
                if cost_t > cost:
                    break
                x, lat[:], cost = x_t, lat_t, cost_t
                H, g, lat_e, lat_x = terms
            # the retired latents keep their step; the window's keep the solve's (interior) values
            # as the warm start: a stepped latent clipped onto its bound (theta2 = 0) left IPOPT's
            # barrier crawling (350 iterations for a 0.05 move of x)
            r_lat[:] = lat[:len(r_w)]
        self._x_lin = x
        H, g = self._linearise_retired(self._x_lin)
        self._bias_G, self._thin_G = self._gn_bias.copy(), self._gn_thin.copy()
        self._noise_retired, self._noise_retired_dof = self._gn_noise.copy(), self._gn_noise_dof
        self._retired.folded = len(self._retired)
        self._set_arrival_cost(H, g)
        self.relinearisations += 1
        return x

    # ----------------------------------------------------------------- solve
    def estimate(self) -> SoilEstimate:
        """Solve the window now (warm-started) and return the estimate.

        Each pass: whitening and gate at the current estimate and noise components, a solve, then
        (``noise.learn_scale``) the noise components re-estimated from the solution's residuals.
        Passes repeat while the gate or the learned noise (by more than :data:`SCALE_TOL`, warm
        :data:`SCALE_TOL_WARM`) still change, up to ``max_passes`` solves. With
        ``noise.serial_correlation`` each pass also re-reads the residuals' serial-correlation
        factors (:meth:`_serial_factors`), which scale the next pass's geometry variances and
        force noise (weights and gate); a change beyond :data:`SERIAL_TOL` is another pass. With
        ``noise.geometry_bias_share`` the posterior covariance gains the consider term of a
        run-constant camera bias (:meth:`_consider_bias`).
        """
        t0 = time.perf_counter()
        self._pending = 0
        self.solves += 1
        self._fold_retired()
        n = len(self._rows)
        if n == 0:
            self._gated_last = 0
            self._last = self._prior_estimate("empty_window")
            return self._last
        rows = _calibrated_slip(np.array(self._rows))
        present = np.isfinite(rows[:, 6:9])
        n_force = present.sum(axis=1)
        n_geom = 1 + np.isfinite(rows[:, 13]).astype(int) + np.isfinite(rows[:, 15]).astype(int)
        dof = n_force + np.maximum(n_geom - 2, 0)  # residual rows minus the two latent angles
        kh = np.array([self._huber[int(v)] for v in dof])
        gate_thr = np.array([self._gate[int(v)] for v in n_force])
        cold = not self._solved_once
        x = self._x.copy()
        lat = np.array(self._lat)
        vc = self._vc.copy()
        serial = self._serial.copy() if self.noise.serial_correlation else np.ones(2)
        serial_used = serial
        gate_prev = None
        settled = True
        status, success, iterations, solve_ms, passes = "not_solved", False, 0, 0.0, 0
        A = lin = None
        relinearised = 0  # passes added for a re-linearised arrival cost
        undo = None  # the state before the last re-linearisation, until a solve succeeds after it
        for it in range(self.max_passes + MAX_RELINEARISE_PASSES + 1):
            if cold or it == 0:
                # the force-proportional nominal at the predicted forces: at the warm start for a
                # warm estimator (one basis per update keeps its passes one fixed-point
                # iteration), at each pass's estimate for a cold one (the prior's forces can be
                # far off)
                basis = self._noise_basis(rows, present, x)
            rows_it = self._serial_rows(rows, serial[0])
            A_it, L_it, d2, x_slip = self._weights(x, rows_it, present, basis, vc * serial[1])
            gate = d2 > gate_thr if (it > 0 or not cold) else np.zeros(n, bool)
            if it == 0 and gate.mean() > MAX_GATED_SHARE:
                # Outliers are a few per cent of a stream: a gate that rejects most of the window
                # says the estimate is wrong, not the data (an early solve on a handful of samples
                # far from the prior would otherwise keep every later sample out). Solve ungated,
                # then re-gate at that solution, as a cold start does.
                gate = np.zeros(n, bool)
            if gate_prev is not None and settled and np.array_equal(gate, gate_prev):
                break
            if it == self.max_passes + relinearised:
                break
            A = A_it
            serial_used = serial
            data = self._data(rows_it, present, A, kh, ~gate)
            t_solve = time.perf_counter()
            sol = self._solve_nlp(x, lat, data, rows)
            solve_ms += (time.perf_counter() - t_solve) * 1e3
            passes += 1
            status, success, iterations = sol["status"], sol["success"], iterations + sol["iterations"]
            if not success and undo is not None:
                # the solve after a re-linearisation failed (a flat ridge can leave IPOPT crawling):
                # keep the solution before it, with the arrival cost it was solved against
                arrival, x, lat, cost, lin, gate_prev, L_used, status, learned_from = undo
                self._set_arrival_state(arrival)
                success = True
                break
            if not success:
                break
            undo = None
            x, lat, cost = sol["x"], sol["lat"], sol["f"]
            self._lam_x, self._lam_g = sol["lam_x"], sol["lam_g"]
            gate_prev = gate
            L_used = L_it
            learned_from = (L_it, x_slip, vc.copy(), gate, serial[1], basis)  # the noise readings of this solve
            lin = (data, *self._linear(x, lat, data, n))
            # the solution left the arrival cost's linearisation point: re-linearise it there and
            # solve again (a pass of its own), so the window and the retired samples share a point
            settled = True
            if relinearised < MAX_RELINEARISE_PASSES:
                info_it, w_it, _ = self._posterior_info(lat, lin, kh, gate)
                stale = self._arrival_stale(x, lat, data[:, :n], w_it, info_it, lin[1:], self._window_at_a)
                # the noise moved but not the estimate: re-whitened at the solution, without the
                # batch Gauss-Newton steps (each one evaluates every retired sample again)
                if stale or self._noise_moved(basis, x_slip, vc, serial[1]):
                    undo = (self._arrival_state(), x.copy(), lat.copy(), cost, lin, gate, L_it, status, learned_from)
                    x = self._relinearise(x, (data[:, :n], lat.copy(), w_it) if stale else None,
                                          noise=(vc.copy(), float(serial[1])))
                    relinearised += 1
                    settled = False
            if self.noise.learn_scale:
                new = self._learn_noise(lin, L_it, x_slip, basis, vc, present, gate, dof, serial[1])
                tol = SCALE_TOL if cold else SCALE_TOL_WARM
                # settled when no sample's force 1-sigma moves by more than tol
                with np.errstate(divide="ignore", invalid="ignore"):
                    ratio = np.einsum("nck,ck->nc", basis, new) / np.einsum("nck,ck->nc", basis, vc)
                settled = settled and bool(np.all(np.abs(np.sqrt(ratio[present]) - 1.0) <= tol))
                vc = new
            if self.noise.serial_correlation:
                new_serial = self._serial_factors(lin[1], ~gate)
                settled = settled and bool(np.all(np.abs(new_serial / serial - 1.0) <= SERIAL_TOL))
                serial = new_serial
        stats = {"solve_ms": solve_ms, "iterations": iterations, "passes": passes}
        if not success:
            self._last = self._failed_estimate(f"solver_failed: {status}")
            self.last_stats = {"update_ms": (time.perf_counter() - t0) * 1e3, **stats}
            return self._last
        self._x = x
        self._vc = vc
        self._serial = serial
        self._solved_once = True
        for i in range(n):
            self._lat[i] = lat[i]
        # Posterior at the solution: Gauss-Newton information, latents eliminated per sample.
        data, e, Jx, Jl = lin
        d2_prof = np.einsum("ni,ni->n", e, e)
        info, weight, resid = self._posterior_info(lat, lin, kh, gate_prev)
        # each sample's noise context: its readings join the segment's noise once it retires
        _, slip_r, vc_r, _, serial_r, basis = learned_from
        context = np.concatenate([basis.reshape(n, 6), slip_r, np.einsum("nck,ck->nc", basis, vc_r),
                                  np.full((n, 1), serial_r), dof[:, None]], axis=1)
        for i in range(n):
            self._lin[i] = (data[:, i].copy(), lat[i].copy(), float(weight[i]), context[i])
        used = ~gate_prev
        rms = math.sqrt(float(d2_prof[used].sum()) / max(int(dof[used].sum()), 1)) if used.any() else math.nan
        self._gated_last = int(gate_prev.sum())
        rejected = self._rejected_counts()
        # Laplace evidence (SoilEstimate.log_evidence): -J - 1/2 log det H over x and the latents
        # (latent blocks L'L per sample, then the Schur complement on x), with the
        # normalisations that differ between fits of one stream: the arrival-cost prior's
        # log det U and the learned force whitening (sum of log diag L^-1). Every window sample
        # counts, gated ones at their loss at the solution capped at the gate (_gated_loss, in
        # the whitening of the solve): evidences of fits that gate different samples are then
        # over the same data (left out, each gated sample was a free 0.5 rho of evidence: on a
        # clay stream of the stream study the simulant prior's fit gated 12 of the first 100
        # samples, the clay prior's 2, and the simulant won that block by 22 nats).
        LtL = np.einsum("nri,nrj->nij", Jl, Jl)
        diag_L = np.diagonal(L_used, axis1=1, axis2=2)
        d2_sol = self._weights(x, self._serial_rows(rows, serial_used[0]), present, basis, vc_r * serial_r)[2]
        rho_gated = self._gated_loss(d2_sol, gate_thr, kh)[gate_prev]
        log_evidence = (-cost - 0.5 * float(np.sum(rho_gated))
                        - 0.5 * np.linalg.slogdet(0.5 * (info + info.T))[1]
                        - 0.5 * float(np.sum(np.linalg.slogdet(LtL)[1]))
                        + float(np.sum(np.log(np.abs(np.diag(self._U)))))
                        - float(np.sum(np.log(diag_L[present]))))
        # the chi-square test reads each residual against its per-frame noise, not the
        # serial-correlation-inflated one the weights used
        e_frame = e * np.sqrt(np.repeat(serial_used[::-1], 3))[None, :]
        mismatch = self._mismatch_tests(rows, present, e_frame, L_used, used, dof, data[:, :n], lat)
        factor = mismatch["inflation"] if mismatch["flagged"] else 1.0
        info = info / factor
        if self.noise.geometry_bias_share > 0.0 or np.any(rows[:, 16] > 0.0) or np.any(self._thin_G != 0.0):
            info = self._consider_bias(info, rows, data[:, :n], Jx, Jl, weight)
        noise_scale = {}
        if self.noise.learn_scale:
            noise_scale = {"W": math.sqrt(vc[0, 0]), "DP": math.sqrt(vc[1, 0]), "T": math.sqrt(vc[2, 0]),
                           "DP_load": math.sqrt(vc[1, 1]), "T_load": math.sqrt(vc[2, 1])}
            effective = effective_noise_scale(vc, basis[used])
            for c, name in ((1, "DP"), (2, "T")):
                if math.isfinite(effective[c]):
                    noise_scale[f"{name}_effective"] = float(effective[c])
        self._last = self._make_estimate(x, info, rms, int(used.sum()), rejected, status, True, iterations,
                                         model_mismatch=mismatch.pop("flagged"), mismatch=mismatch,
                                         noise_scale=noise_scale, log_evidence=log_evidence)
        self.last_stats = {"update_ms": (time.perf_counter() - t0) * 1e3, **stats}
        return self._last

    @staticmethod
    def _gated_loss(d2, gate_thr, kh) -> np.ndarray:
        """Loss rho (the window cost is 1/2 sum rho) a gated sample takes in the evidence: the
        Huber loss of its distance at the solution capped at the gate, rho = d^2 for d <= k and
        2 k d - k^2 beyond, at d^2 = min(``d2``, ``gate_thr``) (the gate's statistic at the
        solution and its chi-square quantile), k the sample's Huber threshold ``kh``.

        The gate and the Huber loss together are one skipped (redescending) M-estimator, Huber's
        rho up to the gate and constant beyond it (Hampel et al. 1986, ch. 2, redescending
        M-estimators; as a likelihood, the truncated quadratic is the Gaussian with an outlier
        process, Black & Rangarajan 1996): a gross outlier adds the loss at the gate wherever it
        lies, and a sample gated on an earlier pass that the solution fits adds its own loss, so
        the evidence is a function of the data and the solution, not of the gating passes.
        Element-wise over arrays of one shape; returns rho.
        """
        d = np.sqrt(np.minimum(np.asarray(d2, float), np.asarray(gate_thr, float)))
        k = np.asarray(kh, float)
        return np.where(d <= k, d * d, 2.0 * k * d - k * k)

    def _posterior_info(self, lat, lin, kh, gate):
        """Gauss-Newton information of x: U' U plus per window sample w_i Jx' (I - P) Jx (the
        Schur complement of its 2 x 2 latent block, P the latent hat matrix), w_i the Huber weight
        at the solution (0 where gated).

        With retired samples the window's Jacobians are taken at the arrival cost's point x_a,
        where U' U has its retired samples' ones: information from two linearisation points
        is spurious where a ridge is nearly flat and curved (one stream's k_eq 1-sigma came out
        3 times too small with x 0.2 sigma from x_a; at one point it is the batch posterior's
        within 4 %). Returns (information, w, I - P at the solution).
        """
        data, e, Jx, Jl = lin
        n = e.shape[0]
        dist = np.sqrt(np.einsum("ni,ni->n", e, e))
        weight = np.where(gate, 0.0, np.where(dist <= kh, 1.0, kh / np.maximum(dist, 1e-300)))
        resid = np.eye(6)[None] - self._latent_projector(Jl)
        if len(self._retired):
            self._window_at_a = self._linear(self._x_lin, lat, data, n)  # also for _arrival_stale
            _, Jx_a, Jl_a = self._window_at_a
            resid_a = np.eye(6)[None] - self._latent_projector(Jl_a)
        else:
            Jx_a, resid_a = Jx, resid
        info = self._U.T @ self._U + np.einsum("n,nri,nrs,nsj->ij", weight, Jx_a, resid_a, Jx_a)
        return info, weight, resid

    def _mismatch_tests(self, rows, present, e, L, used, dof, data, lat) -> dict:
        """Is the window consistent with the noise model? (:attr:`SoilEstimate.mismatch`).

        Both chi-square tests count the prior term as pseudo-observations: the solve minimises
        data residuals plus |U (x - m)|^2, the prior (or arrival cost) read as 8 observations of
        x, so for a correct model and prior the minimised sum is chi2(data rows + 8 - 8
        parameters) (the innovation chi-square of a Bayesian linear fit; Bar-Shalom, Li &
        Kirubarajan 2001, sec. 5.4; Gelman et al. 2013, sec. 6.3 on posterior predictive checks
        with the prior's terms). Without it a window of 2-3 soil-bin trials (6-9 force readings,
        8 parameters) has no residual degrees of freedom to test anything.

        * ``chi2``: Q = the used samples' squared whitened residuals (forces at the learned noise,
          geometry at the vision's own 1-sigma) plus the prior term, against chi2(nu),
          nu = sum(dof_i) + 8 - 8 - the learned noise components of the channels present (W 1,
          DP 2, T 2 when learned: estimating a variance from the same residuals uses up their
          degrees of freedom, as an F test does). With the noise learned the force rows fit
          their level by construction, so the test sees what the scales cannot absorb: forces and
          camera geometry that disagree through the latent angles. With ``learn_scale=False`` it
          tests the nominal (or per-sample) noise level as well.
        * ``chi2_declared`` (only where some force channel carries a declared per-sample 1-sigma,
          :func:`_declared_force_noise`): the same sum with the declared channels whitened at
          their declared 1-sigma (the slip noise folded in as in the solve), not at the learned
          one, against chi2(nu) without those channels' learned components. The learned scale
          adapts to whatever misfit there is; a declared 1-sigma is a statement about the rig,
          and residuals far above it (a learned scale far above 1 against it) mean the model,
          or the declaration, is wrong. Streams without declared 1-sigmas (the nominal noise,
          whose true level may be 0.3-5x) are not tested this way.
        * Runs (Wald & Wolfowitz 1940): the signs of each force channel's residual, ordered by
          the slip and by the load (binned by the neighbours' readings, time order within a bin;
          :func:`_neighbour_median`); too few runs (a residual that follows the slip or the load)
          is what a wrong model does and the noise scale cannot hide. Normal approximation of
          the number of runs, one-sided; a channel needs 5 residuals of each sign.

        Flagged when a p-value is below ``mismatch_alpha`` / (number of tests) (Bonferroni).
        ``inflation``: the largest excess of the failed tests over the noise the posterior was
        weighted with: Q / nu of ``chi2`` (for ``chi2_declared`` too: the learned noise has
        already widened the covariance by the level the residuals show, so the declared level
        is not counted again); for residuals correlated along the slip or load, expected /
        observed runs, which approximates the loss of effective sample size (n_eff / n ~ R / E[R]
        for an AR(1)-like sequence), by which the information is too large.

        Parameters
        ----------
        rows : ndarray (n, 16)
            The window's prepared rows (slip regression-calibrated).
        present : ndarray of bool (n, 3)
            W, DP, T measured.
        e : ndarray (n, 6)
            Whitened residuals at the solution, per frame (serial-correlation factors taken out).
        L : ndarray (n, 3, 3)
            Force whitening factor the solve used (raw force residual = L e_forces).
        used : ndarray of bool (n,)
            Samples not gated.
        dof : ndarray of int (n,)
            Residual rows per sample minus its two latent angles.
        data : ndarray (ND, n)
            The solve's data columns (``_DATA``) of the window's samples.
        lat : ndarray (n, 2)
            The latent angles at the solution.
        """
        alpha = self.mismatch_alpha
        out = {"alpha": alpha, "tests": {}, "reasons": [], "inflation": 1.0, "flagged": False}
        k = int(used.sum())
        if k == 0:
            return out
        e_u = e[used]
        pres = present[used]
        x_res = self._U @ (self._x - self._m)
        q_prior = float(x_res @ x_res)
        rows_dof = int(dof[used].sum())  # data rows minus latents; + 8 prior rows - 8 parameters
        components = np.array([1, 2, 2]) * pres.any(axis=0) if self.noise.learn_scale else np.zeros(3, int)
        q_geometry = float(np.einsum("ni,ni->", e_u[:, 3:], e_u[:, 3:]))
        q = float(np.einsum("ni,ni->", e_u[:, :3], e_u[:, :3])) + q_geometry + q_prior
        nu = rows_dof - int(components.sum())
        tests = {}
        if nu >= 1:
            tests["chi2"] = (q, nu, float(chi2.sf(q, nu)))
        r = np.einsum("nij,nj->ni", L[used], e_u[:, :3])  # raw force residuals y - h (signs only)
        runs = {}
        # Ordered by bins of the slip (0.05 wide) and of the load (10 % of the median), in time
        # order within a bin, each sample placed by the median of its time neighbours' readings
        # (three either side, itself left out): ordering or binning by its own reading would sort
        # by its noise, which its residuals share (a high W reading is a high W residual and,
        # through the latent entry angle, a low T one), and make runs where the model is right.
        slip_n, load_n = (_neighbour_median(rows[:, col])[used] for col in (1, 6))
        bins = {"slip": np.floor(slip_n / 0.05), "load": np.floor(load_n / (0.1 * float(np.median(load_n))))}
        for key in ("slip", "load"):
            order = np.argsort(bins[key], kind="stable")
            for c, name in enumerate(("W", "DP", "T")):
                sel = order[pres[order, c]]
                signs = r[sel, c] > 0.0
                n1, n2 = int(signs.sum()), int((~signs).sum())
                if n1 < 5 or n2 < 5:
                    continue
                observed = 1 + int(np.count_nonzero(signs[1:] != signs[:-1]))
                mean = 1.0 + 2.0 * n1 * n2 / (n1 + n2)
                var = (mean - 1.0) * (mean - 2.0) / (n1 + n2 - 1.0)
                z = (observed - mean) / math.sqrt(max(var, 1e-12))
                runs[f"runs_{name}_by_{key}"] = (observed, mean, float(ndtr(z)))
        tests.update(runs)
        # a channel is declared when every used sample that has it carries its own 1-sigma
        declared_rows = _declared_force_noise(rows, self.noise)[used]
        channels = pres.any(axis=0) & ~(pres & ~declared_rows).any(axis=0)
        detail = ""
        nu_dec = rows_dof - int(components[~channels].sum())
        if channels.any() and nu_dec >= 1:
            level = alpha / (len(tests) + 1)
            e_dec = self._declared_residuals(rows, present, data, lat, channels)[used]
            q_dec = float(np.einsum("ni,ni->", e_dec, e_dec)) + q_geometry + q_prior
            if chi2.sf(q_dec, nu_dec) < level:
                # the solution was weighted with the learned noise, so the sum at it is above the
                # declared noise's own minimum (a learned scale that grew lets the fit leave a
                # channel far off): re-solve at the declared noise and test its minimum
                optimum = self._declared_optimum(rows, present, used, lat, channels)
                if optimum is not None and optimum[0] < q_dec:
                    q_dec, e_min = optimum
                    e_dec = e_min[used, :3]
            tests["chi2_declared"] = (q_dec, nu_dec, float(chi2.sf(q_dec, nu_dec)))
            rms = {name: math.sqrt(float(np.mean(e_dec[pres[:, c], c] ** 2)))
                   for c, name in enumerate(("W", "DP", "T")) if channels[c]}
            detail = "; RMS residual / declared 1-sigma " + ", ".join(f"{n} {v:.1f}" for n, v in rms.items())
        if not tests:
            return out
        level = alpha / len(tests)
        factor = 1.0
        learned_excess = q / nu if nu >= 1 else 1.0
        for name, (stat, ref, p) in tests.items():
            out["tests"][name] = {"statistic": float(stat), "expected": float(ref), "p_value": p}
            if p < level:
                excess = learned_excess if name.startswith("chi2") else ref / max(stat, 1.0)
                factor = max(factor, excess)
                what = {"chi2": "chi-square of the window (with the prior term)",
                        "chi2_declared": "chi-square at the declared 1-sigma (with the prior term)"}.get(
                    name, name.replace("_", " "))
                out["reasons"].append(f"{what}: {stat:.1f} against {ref:.1f} expected, p = {p:.2g} < {level:.2g}"
                                      + (detail if name == "chi2_declared" else ""))
        out["flagged"] = bool(out["reasons"])
        out["inflation"] = float(factor)
        return out

    def _declared_components(self, channels):
        """Noise components (3, 2): (1, 0) on the declared ``channels`` (their basis is the
        sample's own variance), the learned ones (:attr:`_vc`) on the others."""
        return np.where(np.asarray(channels)[:, None], np.array([1.0, 0.0])[None, :], self._vc)

    def _predict(self, theta, u):
        """The window's mapped force prediction at (theta1, s, theta2) rows ``u`` (n, 3), n at
        most the window (padded): h (n, 3) and dh/du (n, 3, 3), at the parameters ``theta``."""
        n = u.shape[0]
        U = np.empty((3, self.window))
        U[:] = _PAD[[0, 2, 3]][:, None]
        U[:, :n] = u.T
        h, G = self._nlp["predict"](theta, U)
        return np.array(h)[:, :n].T, np.array(G)[:, :3 * n].reshape(3, n, 3).transpose(1, 0, 2)

    def _declared_residuals(self, rows, present, data, lat, channels):
        """Force residuals at the solution whitened at the declared 1-sigma (n, 3).

        The raw residual y - h(theta1, s, theta2) at the latent angles of the solution, whitened
        by chol(Sigma_y + g_s g_s' sigma_s^2)^-1 (g_s = dh/ds: the slip noise, first order, as in
        the solve), Sigma_y the declared variance on the declared ``channels`` (3,) and the
        learned one (:attr:`_vc`) on the others; 0 where a channel is missing.
        """
        theta = self.prior.mean + self.prior.std * self._x
        col = {name: i for i, name in enumerate(_DATA)}
        u = np.column_stack([data[col["theta1_ref"]] + data[col["theta1_scale"]] * lat[:, 0], data[col["slip"]],
                             data[col["theta2_meas"]] + data[col["theta2_scale"]] * lat[:, 1]])
        h, G = self._predict(theta, u)
        g_s = G[:, :, 1]
        var_y = np.einsum("nck,ck->nc", self._noise_basis(rows, present, self._x),
                          self._declared_components(channels))
        var_y = np.where(present, var_y, 1.0)
        mask = present[:, :, None] & present[:, None, :]
        eye = np.eye(3)[None]
        S = np.einsum("ni,nj->nij", g_s, g_s) * rows[:, 4, None, None] + var_y[:, :, None] * eye
        chol = np.linalg.cholesky(np.where(mask, S, eye))
        r = np.where(present, rows[:, 6:9] - h, 0.0)
        return np.linalg.solve(chol, r[:, :, None])[:, :, 0] * present

    def _declared_optimum(self, rows, present, used, lat, channels):
        """Minimum of the window's least-squares cost at the declared noise: (Q, e) or None.

        The window solved again from the solution, the declared ``channels`` whitened at their
        declared 1-sigma and the others at the learned noise, per frame (no serial factor), the
        gated samples left out, the Huber loss off (a threshold of 1e6: the test is of squared
        residuals); Q = 2 J at its minimum (data rows plus the prior term), e (n, 6) its
        whitened residuals. None when the solve fails.
        """
        n = rows.shape[0]
        basis = self._noise_basis(rows, present, self._x)
        A, _, _, _ = self._weights(self._x, rows, present, basis, self._declared_components(channels))
        data = self._data(rows, present, A, np.full(n, 1e6), used)
        sol = self._solve_nlp(self._x, lat, data, rows)
        if not sol["success"]:
            return None
        e, _, _ = self._linear(sol["x"], sol["lat"], data, n)
        return 2.0 * sol["f"], e

    @staticmethod
    def _latent_projector(Jl):
        """Per sample L (L'L)^-1 L' of the latent-angle Jacobian L (n, 6, 2): its hat matrix."""
        LtL = np.einsum("nri,nrj->nij", Jl, Jl)
        return Jl @ np.linalg.solve(LtL, np.transpose(Jl, (0, 2, 1)))  # (n, 6, 6)

    def _noise_basis(self, rows, present, x):
        """(n, 3, 2) variance components per force channel: [nominal (or the sample's own), load
        proportional (frac W)^2, for T (frac W R)^2]; W has no second component (its nominal noise
        is already proportional to the load), missing channels 0.

        The nominal (force-proportional) component of DP and T is (frac F)^2 + floor^2 at the
        force the model predicts at the scaled parameters ``x`` and the reference angles, not at
        the measured force: a variance function of the observed response is correlated with the
        response's own error and biases the weights and the variance components (Carroll &
        Ruppert 1988, "Transformation and weighting in regression", sec. 2.3: weights from the
        predicted mean). Under load-proportional noise f W the measured DP near zero is mostly
        noise, so the squared residuals grew with the measured |DP| and the force-proportional
        component was learned at 10-38x nominal beside a load component at a third of the truth
        (the 24 suspect load-noise streams of the fourth session's study). W keeps its measured
        value: its noise is a few per cent of it (a bias of O(frac^2)). A declared 1-sigma (the
        sample's own) stays as declared. With the noise held (``learn_scale`` False) the nominal
        model is used as stated, at the measured forces.
        """
        n = rows.shape[0]
        out = np.zeros((n, 3, 2))
        nominal = rows[:, 9:12].copy()
        if n and self.noise.learn_scale:
            h = self._predict(self.prior.mean + self.prior.std * x, rows[:, 0:3])[0]
            frac, floor = self.noise.force_frac, np.array([self.noise.force_floor_n, self.noise.torque_floor_nm])
            own = _declared_force_noise(rows, self.noise)[:, 1:]
            nominal[:, 1:] = np.where(own, nominal[:, 1:], (frac * h[:, 1:]) ** 2 + floor**2)
        out[:, :, 0] = np.where(present, nominal, 0.0)
        load_var = (self.noise.force_frac * rows[:, 6]) ** 2
        out[:, 1, 1] = np.where(present[:, 1], load_var, 0.0)
        out[:, 2, 1] = np.where(present[:, 2], load_var * self.radius_m**2, 0.0)
        return out

    def _noise_readings(self, lin, L, x_slip, basis, vc, present, gate, dof, serial=1.0, *, whitened=None,
                        share_dof=None):
        """Each sample's readings of its force noise at a solution, as sums for
        :meth:`_learn_noise`: ``(q, dof_used)``, q (n, 3, 8) per sample and channel
        [counted, S11, S12, S22, T1, T2, X1, X2] (below), zero for gated samples, missing
        channels and rows without redundancy; ``dof_used`` (n,) the residual rows minus latents
        of the used samples (0 for gated ones).

        The raw force residual r = y - h (unwhitened from the solve's residual) is set against
        its expected value under the current noise, E[r_c^2] = rho_c V_c, with
        V_c = a_c v1 + b_c v2 + (slip part) and rho_c = rho0_c f the redundancy share of that
        row: rho0_c from the residual projector I - P of the whitened rows (latents eliminated),
        f = 1 - 8 / (residual degrees of freedom) the parameters' share on average. The
        reading o = r^2 / rho - (slip part) is then unbiased for a_c v1 + b_c v2, with weight
        w = rho / V^2 (var(r^2) = 2 (rho V)^2); with u = rho0 / V^2 and G = (v1, v2) its
        normal-equation terms are w G G' = f u G G' (S), w G o = G r^2 / V^2 (T) - f u (slip
        part) G (X). Kept apart, f is applied when the readings of a segment are summed
        (:meth:`_learn_noise`: f of all of them). Squared residuals are winsorised at the Huber
        threshold (cap k^2 rho V, with this window's f), with the matching correction
        E[min(chi2_1, k^2)], so one gross reading does not inflate the noise the gate then uses.
        ``serial``: the force group's serial-correlation factor in the whitening ``L`` (its
        variance = serial V_c + slip part); the redundancy shares are read under that whitening,
        the readings are per-reading ones. ``whitened`` (n, 3): the variances ``L`` whitens
        instead (a retired sample's, from an earlier noise ``vc``); ``share_dof``: the residual
        dof of f's cap instead of the window's.
        """
        _, e, _, Jl = lin
        n = e.shape[0]
        keep = ~gate
        q = np.zeros((n, 3, 8))
        r = np.einsum("nij,nj->ni", L, e[:, :3])  # y - h: e = L^-1 r
        R = np.eye(6)[None] - self._latent_projector(Jl)
        cov_r = np.einsum("nij,njk,nlk->nil", L, R[:, :3, :3], L)  # Cov(r) = L (I - P)_ff L'
        var_now = np.einsum("nck,ck->nc", basis, vc) + x_slip
        if whitened is None:
            whitened = serial * (var_now - x_slip) + x_slip
        with np.errstate(divide="ignore", invalid="ignore"):
            rho0 = np.where(present, np.diagonal(cov_r, axis1=1, axis2=2) / whitened, 0.0)
        if share_dof is None:
            share_dof = float(dof[keep].sum())
        f = max(0.0, 1.0 - _DIM / max(share_dof, _DIM + 1.0))  # parameters' share
        rho = rho0 * f
        ok = keep[:, None] & present & (rho > 1e-3)
        v = np.where(ok, var_now, 1.0)
        rr = np.minimum(r**2, self._winsor_k2 * rho * v) / self._winsor_mean
        u = np.where(ok, rho0, 0.0) / v**2
        v1, v2 = basis[:, :, 0], basis[:, :, 1]
        q[:, :, 0] = ok
        q[:, :, 1], q[:, :, 2], q[:, :, 3] = u * v1 * v1, u * v1 * v2, u * v2 * v2
        t = np.where(ok, rr, 0.0) / v**2
        q[:, :, 4], q[:, :, 5] = t * v1, t * v2
        xs = u * x_slip
        q[:, :, 6], q[:, :, 7] = xs * v1, xs * v2
        return q, np.where(keep, dof, 0).astype(float)

    def _learn_noise(self, lin, L, x_slip, basis, vc, present, gate, dof, serial=1.0):
        """Variance components (a_c, b_c) per force channel from the segment's residuals.

        The readings (:meth:`_noise_readings`) are those of the window's samples at the solution
        and, with the arrival cost, of every sample of the segment that has left the window, at
        its last solve in the window (:attr:`_noise_retired`): learned per window, the scale
        followed each window's residuals and the offline schedule (a solve per window) ended
        0.1-0.2 sigma from solving at every sample; over the segment both see the same readings.
        (a_c, b_c) >= 0 are the weighted least-squares fit of the readings o on (v1, v2), each
        reading weighted by rho / V^2 (iterated with the solve: V at the current noise), with the
        prior as ``scale_prior_dof`` pseudo-readings at the nominal model (a = 1, b = 0; Foerstner
        1979, Koch 1999). The parameters' share f of the redundancy is taken over all readings.
        """
        q, d = self._noise_readings(lin, L, x_slip, basis, vc, present, gate, dof, serial)
        sums = q.sum(axis=0) + self._noise_retired
        total_dof = float(d.sum()) + self._noise_retired_dof
        f = max(0.0, 1.0 - _DIM / max(total_dof, _DIM + 1.0))
        out = vc.copy()
        nu = self.noise.scale_prior_dof
        for c in range(3):
            count, s11, s12, s22, t1, t2, x1, x2 = sums[c]
            if count < 2:
                continue
            m = 1 if c == 0 else 2  # W has one component (its nominal noise is proportional to the load)
            N = f * np.array([[s11, s12], [s12, s22]])[:m, :m]
            rhs = np.array([t1, t2])[:m] - f * np.array([x1, x2])[:m]
            # normal equations with the prior: nu pseudo-readings of the nominal variance, each
            # worth the readings' mean weight
            scale = f * s11 / count
            N = N + nu * scale * np.eye(m)
            rhs = rhs + nu * scale * np.array([1.0, 0.0][:m])
            theta = np.linalg.solve(N, rhs)
            if m == 2 and theta[1] < 0.0:  # the load component at its bound: refit a alone
                theta = np.array([(rhs[0]) / N[0, 0], 0.0])
            if m == 2 and theta[0] < 0.0:
                theta = np.array([0.0, max(rhs[1] / N[1, 1], 0.0)])
            out[c, :m] = np.maximum(theta, 0.0)
            out[c, 0] = max(out[c, 0], _SCALE_MIN**2)
        return out

    @staticmethod
    def _serial_rows(rows, factor):
        """``rows`` with the geometry variances (reference and camera theta1, theta2, sinkage)
        times the geometry group's serial-correlation ``factor`` (the reference theta1, their
        inverse-variance mean, is unchanged)."""
        if factor == 1.0:
            return rows
        out = rows.copy()
        out[:, [3, 5, 13, 15]] *= factor
        return out

    @staticmethod
    def _serial_factors(e, used):
        """Variance factors (geometry, forces) of the window's whitened residuals ``e`` (n, 6)
        for their serial correlation, in time order (:class:`MeasurementNoise`).

        Per group and lag k = 1, 2, r_k = sum_t <e_t, e_t+k> / sqrt(sum |e_t|^2 sum |e_t+k|^2)
        over the m_k pairs of used samples (``used``) k apart, pooled over the group's rows
        (missing rows are 0 and add nothing), each shrunk to max(0, r_k - 1 / sqrt(m_k)) (one
        standard error of r_k for iid readings, Bartlett 1946). A residual is a white part (the
        other channels' noise, through the latent angles) plus an AR(1) part, whose
        autocorrelation is r_k = c rho^k (an ARMA(1, 1), Box & Jenkins 1976, sec. 3.4.3): rho =
        r_2 / r_1, within [r_1, :data:`SERIAL_RHO_MAX`] (c <= 1), and the variance factor of a
        mean of n readings, 1 + 2 sum_k r_k = 1 + 2 r_1 / (1 - rho) (Bayley & Hammersley 1946,
        eq. 7), which is (1 + r_1) / (1 - r_1) for a pure AR(1). Fitting the AR(1) to r_1 alone
        would take the diluted r_1 (0.4-0.6 on the study's correlated streams, rho 0.75) for
        rho and give a factor 2-3 where the readings carry 5-7 times less information. 1 with
        fewer than :data:`SERIAL_MIN_PAIRS` pairs.

        Both groups get the larger of the two factors: they are coupled through the latent
        angles, so a correlated camera error also drives the force residuals, where the forces'
        own white noise dilutes it below the shrinkage (measured on 16 streams with AR(1)
        camera errors, tau = 7 frames: both groups at 7, z of ln k_eq with std 0.92; the
        geometry alone at 7, 1.38; independent weighting, 2.47).
        """
        out = np.ones(2)
        pairs = [used[:-k] & used[k:] for k in (1, 2)]
        m = [int(ok.sum()) for ok in pairs]
        if m[1] < SERIAL_MIN_PAIRS:
            return out
        for g, cols in enumerate((slice(3, 6), slice(0, 3))):
            r = []
            for k, ok in zip((1, 2), pairs):
                a, b = e[:-k, cols][ok], e[k:, cols][ok]
                den = math.sqrt(float(np.sum(a * a)) * float(np.sum(b * b)))
                r.append(max(float(np.sum(a * b)) / den - 1.0 / math.sqrt(m[k - 1]), 0.0) if den > 0.0 else 0.0)
            r1 = min(r[0], SERIAL_RHO_MAX)
            if r1 <= 0.0:
                continue
            rho = min(max(r[1] / r1, r1), SERIAL_RHO_MAX)
            out[g] = 1.0 + 2.0 * r1 / (1.0 - rho)
        return np.full(2, out.max())

    def _consider_bias(self, info, rows, data, Jx, Jl, weight):
        """Posterior information with the camera's biases considered (Schmidt 1966; Tapley, Schutz
        & Born 2004, sec. 6.3): (info^-1 + sum_k S_k S_k')^-1, S_k = -info^-1 G_k, one term per
        bias amplitude beta_k ~ N(0, 1), each over the window and the arrival cost's samples
        (kept with it), at the solution with the Huber weights ``weight``.

        - The run-constant bias (``noise.geometry_bias_share``): G (8, 3) = d g / d (bias of
          theta1, z, theta2) (:meth:`_bias_gradient`) times b = sqrt(share) times the window's
          RMS per-frame 1-sigma of each reading (one beta on all three: one fitted line).
        - The thin-strip bias (the samples' ``sinkage_bias_m``, :meth:`_thin_gradient`): a bias
          that follows the depth, so it tilts the sinkage-load curve that a constant bias only
          shifts, and n and k_eq move along their ridge.
        """
        cov = np.linalg.inv(info)
        share = self.noise.geometry_bias_share
        if share > 0.0:
            with np.errstate(invalid="ignore"):
                rms = [math.sqrt(float(np.mean(v[np.isfinite(v)]))) if np.isfinite(v).any() else 0.0
                       for v in (rows[:, 13], rows[:, 15], rows[:, 5])]
            G = self._binned_bias_gradient(data, Jx, Jl, weight)
            if len(self._retired):
                G = G + self._bias_G
            G = G[np.any(G != 0.0, axis=(1, 2))]
            S = -np.linalg.solve(info, (G @ (math.sqrt(share) * np.array(rms))).T)  # (8, bins)
            cov = cov + S @ S.T
        G_thin = self._thin_gradient(data, Jx, Jl, weight) + (self._thin_G if len(self._retired) else 0.0)
        if np.any(G_thin != 0.0):
            S = -np.linalg.solve(info, G_thin)
            cov = cov + np.outer(S, S)
        return np.linalg.inv(0.5 * (cov + cov.T))

    def _weights(self, x, rows, present, basis, vc):
        """Whitening of the force residuals and the linearised distance of each sample.

        The force covariance is Sigma_y = diag(a_c v1 + b_c v2) from the noise components
        ``vc`` (3, 2) on the ``basis`` (n, 3, 2) (:meth:`_noise_basis`; a = 1, b = 0 is the
        nominal model). Returns ``A`` (n, 3, 3), chol(S_slip)^-1 with S_slip = Sigma_y +
        g_s g_s' sigma_s^2 (the slip noise, first order; the angles are latent in the NLP), its
        inverse ``L`` = chol(S_slip), ``d2`` (n,), the squared Mahalanobis distance of the force
        residual at the reference angles under the full first-order covariance
        Sigma_y + G Sigma_u G' (G = dh/d(theta1, s, theta2)): the gate, and the slip part of each
        channel's variance (n, 3). Missing channels get zero rows and columns.
        """
        h, G = self._predict(self.prior.mean + self.prior.std * x, rows[:, 0:3])
        var_u = rows[:, 3:6]
        mask = present[:, :, None] & present[:, None, :]
        eye = np.eye(3)[None]
        var_y = np.einsum("nck,ck->nc", basis, vc)
        diag_y = np.where(present, var_y, 1.0)[:, :, None] * eye
        slip_part = G[:, :, 1] ** 2 * var_u[:, 1, None]
        S_slip = np.einsum("ni,nj->nij", G[:, :, 1], G[:, :, 1]) * var_u[:, 1, None, None] + diag_y
        S_full = np.einsum("nij,nj,nkj->nik", G, var_u, G) + diag_y  # S = Sy + G Su G'
        r = np.where(present, rows[:, 6:9] - h, 0.0)
        L_slip = np.linalg.cholesky(np.where(mask, S_slip, eye))
        A_slip = np.linalg.inv(L_slip) * mask
        A_full = np.linalg.inv(np.linalg.cholesky(np.where(mask, S_full, eye))) * mask
        e = np.einsum("nij,nj->ni", A_full, r)
        return A_slip, L_slip * mask, np.einsum("ni,ni->n", e, e), np.where(present, slip_part, 0.0)

    def _data(self, rows, present, A, kh, weight):
        """The NLP's per-slot data matrix (see ``_DATA``), padded to the window size."""
        n = rows.shape[0]
        data = np.repeat(_PAD[:, None], self.window, axis=1)
        cols = data[:, :n]
        cols[0] = rows[:, 0]
        cols[1] = np.sqrt(rows[:, 3])
        cols[2] = rows[:, 1]
        cols[3] = rows[:, 2]
        cols[4] = np.sqrt(rows[:, 5])
        cols[5] = rows[:, 12]
        cols[6] = 1.0 / np.sqrt(rows[:, 13])  # 0 where not measured (inf variance)
        cols[7] = rows[:, 14]
        cols[8] = 1.0 / np.sqrt(rows[:, 15])
        cols[9:12] = np.where(present, rows[:, 6:9], 0.0).T
        cols[12:21] = A.transpose(0, 2, 1).reshape(n, 9).T  # column-major 3 x 3 per slot
        cols[21] = kh
        cols[22] = weight.astype(float)
        cols[23] = rows[:, 16]
        return data

    def _bounds(self, rows):
        n = rows.shape[0]
        size = self.window
        lbx = np.concatenate([(_LOWER - self.prior.mean) / self.prior.std, np.full(2 * size, -1.0)])
        ubx = np.concatenate([(_UPPER - self.prior.mean) / self.prior.std, np.full(2 * size, 1.0)])
        s1, s2 = np.sqrt(rows[:, 3]), np.sqrt(rows[:, 5])
        lbx[_DIM:_DIM + n] = (1e-3 - rows[:, 0]) / s1
        ubx[_DIM:_DIM + n] = (math.pi / 2 - rows[:, 0]) / s1
        lbx[_DIM + size:_DIM + size + n] = -rows[:, 2] / s2
        ubx[_DIM + size:_DIM + size + n] = (math.pi / 2 - rows[:, 2]) / s2
        return lbx, ubx

    def _solve_nlp(self, x0, lat0, data, rows):
        n = rows.shape[0]
        size = self.window
        p = np.concatenate([self.prior.mean, self.prior.std, data.ravel(order="F"), self._m,
                            self._U.ravel(order="F")])
        lbx, ubx = self._bounds(rows)
        w0 = np.zeros(_DIM + 2 * size)
        w0[:_DIM] = x0
        w0[_DIM:_DIM + n] = lat0[:, 0]
        w0[_DIM + size:_DIM + size + n] = lat0[:, 1]
        lam0 = np.zeros_like(w0)
        lam0[:_DIM] = self._lam_x
        solver = self._nlp["solver"]
        try:
            res = solver(x0=np.clip(w0, lbx, ubx), p=p, lbx=lbx, ubx=ubx, lbg=-np.inf, ubg=_C1_PLUS_C2_MAX,
                         lam_x0=lam0, lam_g0=self._lam_g)
        except RuntimeError as exc:  # casadi evaluation error: report, never raise on the stream
            return {"status": f"error {exc}".splitlines()[0][:120], "success": False, "iterations": 0}
        stats = solver.stats()
        w = np.array(res["x"]).ravel()
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(w)))
        lat = np.stack([w[_DIM:_DIM + n], w[_DIM + size:_DIM + size + n]], axis=1)
        return {"x": w[:_DIM], "lat": lat, "lam_x": np.array(res["lam_x"]).ravel()[:_DIM], "f": float(res["f"]),
                "lam_g": np.array(res["lam_g"]).ravel(), "status": str(stats.get("return_status", "unknown")),
                "success": ok, "iterations": int(stats.get("iter_count", 0))}

    def _linear(self, x, lat, data, n):
        """Whitened residuals and their Jacobians at the solution, per sample."""
        size = self.window
        L = np.zeros((2, size))
        L[:, :n] = lat.T
        e, Jx, Jl = self._nlp["linear"](x, self.prior.mean, self.prior.std, L, data)
        e = np.array(e)[:, :n].T  # (n, 6)
        Jx = np.array(Jx)[:, :_DIM * n].reshape(6, n, _DIM).transpose(1, 0, 2)  # (n, 6, 8)
        Jl = np.array(Jl)[:, :2 * n].reshape(6, n, 2).transpose(1, 0, 2)  # (n, 6, 2)
        return e, Jx, Jl

    # ----------------------------------------------------------------- results
    def _make_estimate(self, x, info, rms, used, rejected, status, success, iterations, **extra) -> SoilEstimate:
        scale = self.prior.std
        cov_x = np.linalg.inv(0.5 * (info + info.T))
        theta = self.prior.mean + scale * x
        cov_theta = cov_x * np.outer(scale, scale)
        values = _from_estimation(theta)
        jac = jacobian(theta)  # d value / d theta
        identified, ratio, weak = identifiability(info, self.identifiable_ratio)
        return SoilEstimate(
            names=PARAMETER_NAMES, values=values, covariance=cov_theta * np.outer(jac, jac),
            identifiable=identified, prior_std=scale.copy(), residual_rms=rms,
            samples_used=used, rejected=dict(rejected), solver_status=status, success=success,
            est_values=theta, est_covariance=cov_theta, std_ratio=ratio, weak_directions=weak,
            width_m=self.width_m, iterations=iterations, prior_mean=self.prior.mean.copy(), **extra)

    def _prior_estimate(self, status: str) -> SoilEstimate:
        """The current prior term (prior, plus the arrival cost) under ``status``."""
        info = self._U.T @ self._U
        return self._make_estimate(self._m.copy(), info, math.nan, 0, self._rejected_counts(), status, False, 0)

    def _failed_estimate(self, status: str) -> SoilEstimate:
        """The last good estimate (or the prior) under a failure status: never a poisoned value."""
        base = self._last if self._last is not None and self._last.success else None
        if base is None:
            return self._prior_estimate(status)
        return SoilEstimate(**{**base.__dict__, "solver_status": status, "success": False,
                               "rejected": self._rejected_counts()})
