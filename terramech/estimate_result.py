"""The soil estimate (:class:`SoilEstimate`) and what the data identify (:func:`identifiability`)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .coordinates import C_INDEX, C_REF_PA, COORDINATE_NAMES, PARAMETER_NAMES, from_estimation
from .coordinates import LOWER as _LOWER
from .coordinates import UPPER as _UPPER
from .estimation_space import _DIM, _N_MIN, TOLERANCES
from .params import Soil

__all__ = [
    "SoilEstimate",
    "identifiability",
]

@dataclass(frozen=True, eq=False)
class SoilEstimate:
    """A soil estimate from the probe: values, covariance and what the data identify.

    Attributes
    ----------
    names : tuple of str
        :data:`PARAMETER_NAMES`.
    values : ndarray, shape (8,)
        k_eq (N/m^(n+2), at the probe width), n (n0), c (Pa), phi (rad), K (m), c1, c2, n1.
    covariance : ndarray, shape (8, 8)
        Posterior covariance of ``values`` (Gauss-Newton, linearised through the coordinate map:
        the log scale of k_eq and K, the asinh scale of c; :meth:`interval` uses the coordinates
        themselves).
    identifiable : ndarray of bool, shape (8,)
        Posterior std below ``identifiable_ratio`` times the prior std (estimation coordinates).
    prior_std : ndarray, shape (8,)
        Prior 1-sigma in estimation coordinates (ln for k_eq and K, asinh(c / C_REF_PA) for c, SI
        otherwise).
    residual_rms : float
        RMS of the whitened residuals of the used samples per force channel (about 1 when the
        noise model holds); NaN without samples.
    samples_used : int
        Window samples that entered the fit (not gated).
    rejected : dict
        Reason -> count: validation rejects since the start (:data:`REJECT_REASONS`) plus
        ``gated_outlier``, the gated samples of the current window.
    solver_status : str
        IPOPT's return status, or ``empty_window`` / ``solver_failed: ...``.
    success : bool
        True when the solve succeeded and the values come from it.
    est_values, est_covariance : ndarray
        Values and covariance in estimation coordinates (ln k_eq, n, asinh(c / C_REF_PA), phi,
        ln K, c1, c2, n1; :mod:`terramech.coordinates`).
    std_ratio : ndarray, shape (8,)
        Posterior std over prior std per parameter (estimation coordinates).
    weak_directions : tuple of str
        Poorly determined eigen-directions of the posterior information, as combinations of the
        parameters in prior-std units, e.g. ``"0.71 c - 0.70 phi (std ratio 0.82)"``.
    width_m : float
        Probe width the k_eq refers to.
    iterations : int
        IPOPT iterations of the last solve (summed over re-gating passes).
    prior_mean : ndarray, shape (8,), or None
        Prior mean in estimation coordinates (with ``prior_std`` the estimator's prior: what a
        fusion of two estimates must count once, :func:`planner.belief_at_width`).
    model_mismatch : bool
        The window's residuals are not consistent with the noise model (chi-square or runs test,
        :meth:`WindowEstimator.estimate`); the covariance is then inflated by the measured excess.
    mismatch : dict
        The tests behind ``model_mismatch``: statistics, p-values, ``alpha``, ``inflation`` (the
        factor applied to the covariance, 1 when not flagged) and ``reasons``.
    noise_scale : dict
        Learned noise per force channel against the nominal model: ``W``, ``DP``, ``T`` the
        scale lambda_c (sigma = lambda_c sigma_nominal), ``DP_load``, ``T_load`` the scale of the
        load-proportional component (sigma^2 += (lambda frac W)^2, for T (lambda frac W R)^2);
        ``DP_effective``, ``T_effective`` the channel's whole learned noise against the nominal
        noise of the same shape at the window's typical forces
        (:func:`effective_noise_scale`: what a suspect rule reads, as the split between the two
        components is weakly identified where DP / W varies little); see
        :class:`MeasurementNoise`. Empty when not learned.
    log_evidence : float
        Laplace approximation of the log marginal likelihood of the window, log p(y) ~ -J(x*) -
        1/2 log det H_x + const, with J the solve's cost (data and prior, in the prior-scaled
        coordinates x where the prior is N(0, I)) and H_x its Gauss-Newton Hessian (latents
        eliminated). Every window sample counts, a gated one at its loss at the solution capped
        at the gate (:meth:`WindowEstimator._gated_loss`), so fits that gate different samples
        are scored on the same data. The constant (the noise normalisation) depends only on the data and the
        noise model, so for one stream and one noise model the values of estimators that differ
        only in their prior are comparable: exp of their difference is the Bayes factor of the
        priors. It is the evidence of the samples in the window given the prior term: the
        original prior until samples retire, then the arrival cost (the earlier samples), when it
        is log p(window | earlier samples). To choose a prior, compare on the first window (or
        with ``arrival_cost=False``). NaN without a solve.
    """

    names: tuple
    values: np.ndarray
    covariance: np.ndarray
    identifiable: np.ndarray
    prior_std: np.ndarray
    residual_rms: float
    samples_used: int
    rejected: dict
    solver_status: str
    success: bool
    est_values: np.ndarray
    est_covariance: np.ndarray
    std_ratio: np.ndarray
    weak_directions: tuple = ()
    width_m: float = math.nan
    iterations: int = 0
    prior_mean: Any = None
    model_mismatch: bool = False
    mismatch: dict = field(default_factory=dict)
    noise_scale: dict = field(default_factory=dict)
    log_evidence: float = math.nan

    def __post_init__(self) -> None:
        for key in ("values", "covariance", "identifiable", "prior_std", "est_values", "est_covariance",
                    "std_ratio", "prior_mean"):
            if getattr(self, key) is None:
                continue
            value = np.array(getattr(self, key))
            value.flags.writeable = False
            object.__setattr__(self, key, value)
        object.__setattr__(self, "rejected", dict(self.rejected))
        object.__setattr__(self, "mismatch", dict(self.mismatch))
        object.__setattr__(self, "noise_scale", dict(self.noise_scale))

    def _index(self, name: str) -> int:
        if name not in self.names:
            raise KeyError(f"{name!r} is not one of {self.names}")
        return self.names.index(name)

    def std(self) -> np.ndarray:
        """Posterior 1-sigma of :attr:`values` (SI; linearised for k_eq, K and c)."""
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    def value(self, name: str) -> float:
        """One value by name (SI)."""
        return float(self.values[self._index(name)])

    def interval(self, name: str, sigmas: float = 2.0) -> tuple[float, float]:
        """``sigmas``-sigma interval of one parameter, SI, taken in the estimation coordinate and
        mapped back (log scale for k_eq and K, asinh scale for c: the map is monotonic).

        Clipped to the estimator's physical bounds (c >= 0, ...), which the truth satisfies.
        """
        i = self._index(name)
        half = sigmas * math.sqrt(max(float(self.est_covariance[i, i]), 0.0))
        ends = np.tile(np.asarray(self.est_values, float), (2, 1))
        ends[0, i] = max(float(self.est_values[i]) - half, float(_LOWER[i]))
        ends[1, i] = min(float(self.est_values[i]) + half, float(_UPPER[i]))
        lo, hi = from_estimation(ends)[:, i]
        return float(lo), float(hi)

    def resolved(self, name: str, sigmas: float = 2.0) -> bool:
        """Is the ``sigmas``-sigma half-width of ``name`` within its :data:`TOLERANCES` (at the
        estimate)? For k_eq the half-width is taken on the log scale (a relative error); for c
        it is the larger side of the interval mapped from the asinh coordinate, in Pa."""
        i = self._index(name)
        half = sigmas * math.sqrt(max(float(self.est_covariance[i, i]), 0.0))
        if name == "k_eq":
            half = math.expm1(half)
        elif i == C_INDEX:
            lo, hi = self.interval(name, sigmas)
            half = max(hi - self.value(name), self.value(name) - lo)
        return bool(self.identifiable[i]) and half <= TOLERANCES[name](self.value(name))

    @property
    def poorly_identified(self) -> tuple[str, ...]:
        """Names of the parameters not marked identifiable."""
        return tuple(n for n, ok in zip(self.names, self.identifiable) if not ok)

    def as_dict(self) -> dict:
        """JSON-friendly summary; phi as ``phi_deg`` (degrees), the rest SI."""
        out_names = [("phi_deg" if n == "phi" else n) for n in self.names]
        factor = [math.degrees(1.0) if n == "phi" else 1.0 for n in self.names]
        std = self.std()
        intervals = {}
        for name, key, f in zip(self.names, out_names, factor):
            lo, hi = self.interval(name)
            intervals[key] = [lo * f, hi * f]
        return {
            "names": out_names,
            "values": {k: float(v) * f for k, v, f in zip(out_names, self.values, factor)},
            "std": {k: float(s) * f for k, s, f in zip(out_names, std, factor)},
            "interval_2sigma": intervals,
            "identifiable": {k: bool(v) for k, v in zip(out_names, self.identifiable)},
            "std_ratio": {k: float(v) for k, v in zip(out_names, self.std_ratio)},
            "weak_directions": list(self.weak_directions),
            "residual_rms": None if math.isnan(self.residual_rms) else float(self.residual_rms),
            "samples_used": int(self.samples_used),
            "rejected": {str(k): int(v) for k, v in self.rejected.items()},
            "solver_status": self.solver_status,
            "success": bool(self.success),
            "width_m": float(self.width_m),
            "k_eq_note": "k_eq = kc / b + kphi at the probe width width_m; kc and kphi are not separable",
            "model_mismatch": bool(self.model_mismatch),
            "mismatch": _jsonable(self.mismatch),
            "noise_scale": {str(k): float(v) for k, v in self.noise_scale.items()},
            "log_evidence": None if not math.isfinite(self.log_evidence) else float(self.log_evidence),
            # what `wheelsink assess` and planner.SoilBelief need: the full Gaussian
            "estimation": {
                "coordinates": list(COORDINATE_NAMES),
                "c_ref_pa": C_REF_PA,  # asinh_c = asinh(c / c_ref_pa)
                "values": [float(v) for v in self.est_values],
                "covariance": [[float(v) for v in row] for row in self.est_covariance],
                "prior_mean": None if self.prior_mean is None else [float(v) for v in self.prior_mean],
                "prior_std": [float(v) for v in self.prior_std],
            },
        }

    def to_soil(self, template: Soil | None = None) -> Soil:
        """A Bekker :class:`Soil` with kc = 0 and kphi = k_eq.

        Valid only at the probe width :attr:`width_m`: at any other width the true
        kc / b + kphi differs, and one wheel cannot tell by how much. n1 is the estimated
        slip-sinkage coefficient; ``template`` supplies only the name.
        """
        k_eq, n, c, phi, K, c1, c2, n1 = (float(v) for v in self.values)
        scale = min(1.0, 1.0 / (c1 + c2)) if c1 + c2 > 0 else 1.0
        n1 = max(n1, _N_MIN - n)  # n0 + n1 s > 0 over the whole driving branch, as Soil requires
        base = template.name if template is not None and template.name else "probe"
        return Soil.bekker(kc=0.0, kphi=k_eq, n=n, n1=n1, c=c, phi_deg=math.degrees(phi), K=K, c1=c1 * scale,
                           c2=c2 * scale, name=f"estimate ({base})",
                           citation=f"terramech.estimate SoilEstimate ({self.solver_status}); "
                                    f"kc = 0, kphi = k_eq valid only at width {self.width_m:g} m",
                           defaulted=("kc", "kphi"))


def _jsonable(value):
    """``value`` with numpy scalars and arrays as plain Python (NaN as None), for json.dumps."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


#: Share of a weak eigen-direction (unit vector, prior-std units) from which a parameter counts as
#: involved in it, and so as not identified.
WEAK_COMPONENT = 0.3


def identifiability(information: np.ndarray, ratio: float) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """What a posterior information matrix (prior-std units, original prior = I) identifies.

    A parameter is identified when its posterior std is below ``ratio`` times its prior std and
    it has no share >= :data:`WEAK_COMPONENT` in a weak eigen-direction of the information (one
    whose posterior std is above ``ratio`` prior stds): a parameter well constrained only in
    combination with a poorly constrained one (c with phi at constant load) is not identified.

    Returns
    -------
    identified : ndarray of bool, shape (8,)
    std_ratio : ndarray, shape (8,)
        Marginal posterior std over prior std.
    weak : tuple of str
        The weak directions, e.g. ``"0.71 c - 0.70 phi (std ratio 0.82)"``.
    """
    information = 0.5 * (information + information.T)
    std_ratio = np.sqrt(np.clip(np.diag(np.linalg.inv(information)), 0.0, None))
    involved = np.zeros(_DIM, bool)
    lam, vec = np.linalg.eigh(information)
    out = []
    for j in np.argsort(lam):
        direction_ratio = 1.0 / math.sqrt(max(lam[j], 1e-300))
        if direction_ratio <= ratio:
            continue
        v = vec[:, j] * np.sign(vec[np.argmax(np.abs(vec[:, j])), j])
        share = np.abs(v) >= WEAK_COMPONENT
        involved |= share
        terms = sorted(((abs(v[i]), v[i], PARAMETER_NAMES[i]) for i in np.flatnonzero(share)), reverse=True)
        text = " ".join(f"{'-' if c < 0 else '+'} {abs(c):.2f} {n}" for _, c, n in terms).lstrip("+ ")
        out.append(f"{text} (std ratio {direction_ratio:.2f})")
    return (std_ratio < ratio) & ~involved, std_ratio, tuple(out)
