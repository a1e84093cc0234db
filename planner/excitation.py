"""Information-optimal excitation: the probe's next (load, slip) from the estimator's Jacobians.

The question a load step should answer
--------------------------------------
The estimator's posterior on the soil coordinates x = (ln k_eq, n, asinh(c / 200 Pa), phi, ln K,
c1, c2, n1) is N(x_hat, P) (:class:`terramech.estimate.SoilEstimate`, ``est_covariance``). m more
samples at a probe load W and slip s add the Fisher information m M(W, s) (Gauss-Newton, at
x_hat), so the posterior after them is, to first order (the Bayesian design of Chaloner &
Verdinelli 1995, Statistical Science 10(3), eq. 6)::

    Sigma(W, s) = (P^-1 + m M(W, s))^-1.

A design is scored by a linear criterion phi(Sigma) = tr(Q Sigma) (Pukelsheim 1993, Optimal
Design of Experiments, sec. 6.5 and 9.8: L-optimality, with c-optimality its rank-one case), and
the candidate with the smallest phi is taken:

* ``criterion="margin"`` (the planner's question, excitation ``optimal``): c-optimality,
  Q = g g^T, phi = g^T Sigma g, the first-order variance of the verdict's binding margin, with g
  = d margin / dx at x_hat (central differences of :class:`planner.PassabilityModel`'s margin of
  the riskiest limit, the one with the smallest mean / std). P(go) = P(margin > 0) moves away
  from the undecided band fastest when the margin's std falls fastest: a parameter the margin
  does not depend on is not worth a sample, however poorly it is known.
* ``criterion="parameters"`` (characterising the soil, excitation ``optimal_until_resolved``):
  weighted A-optimality on k_eq, n, c, phi, Q = diag(1 / tol_i^2) on those four, 0 elsewhere:
  phi = sum_i Sigma_ii / tol_i^2, the posterior variances in units of the estimation
  tolerances (:data:`terramech.estimation_space.TOLERANCES` mapped into the coordinates: k_eq
  ln 1.05, n 0.05, c max(20 %, 150 Pa) / sqrt(c^2 + 200^2), phi 1 deg). Why not D-optimality
  (log det of the 4 x 4 block, Fedorov 1972, Theory of Optimal Experiments, ch. 2): it is
  scale-free and so rewards shrinking an already resolved parameter as much as an open one;
  "resolved" is defined by these tolerances, and A in their units spends the samples where
  the tolerance is furthest away.

The measurement model and its Jacobian
--------------------------------------
The estimator's own (errors in variables, :mod:`terramech.estimate`): one sample measures
y = (W, DP, T) (:func:`terramech.equations.contact_forces` at the latent true entry angle theta1
and departure angle theta2), the camera's theta1, the sinkage z = R (1 - cos theta1) and the
camera's theta2. Under load control the true theta1 is the one that carries the commanded load
at the candidate slip (solved on a grid of theta1 under the current estimate, theta2 from the
rebound ratio). With the Jacobians J_x (6 x 8) and J_l (6 x 2, the latents) and the noise
covariance R (forces: sqrt((2 % F)^2 + floor^2), times the estimate's learned scale per channel,
plus g_s g_s^T sigma_s^2 from the slip noise; camera 0.5 deg, z 0.3 mm:
:class:`terramech.estimate.MeasurementNoise`), the latents are eliminated by their Schur
complement, as the estimator's posterior does::

    M = J_x^T R^-1 J_x - J_x^T R^-1 J_l (J_l^T R^-1 J_l)^-1 J_l^T R^-1 J_x.

Derivatives are central differences of the numpy forward model in the estimation coordinates.
Serial correlation of the camera errors and the run-constant geometry bias scale every
candidate's information alike and are left out: they change phi, not the ranking.

Candidates and limits
---------------------
Loads on a grid within [force_min_n, force_max_n] (and no higher than the sinkage guard's cap and
a predicted sinkage below the guard's start), slips on a grid within [slip_min, slip_max] when
the limb sets the slip, else the slip the scenario drives. The rate limits count: a candidate's
m samples are taken along the path the limits give it from the current (load, slip) (a ramp,
then the hold), its information the sum over that path (4 midpoint nodes of the dwell), so a far
target that the ramp reaches late gets its samples where the ramp is, not at the target. The
choice is one step ahead (a greedy sequential design, Fedorov 1972,
ch. 4): it is re-made at every dwell boundary on the then current estimate.

Check and cost
--------------
On a noise-free HIT-LSS1 stream the design's (P^-1 + sum M)^-1 gives the window estimator's own
Gauss-Newton posterior at the truth (casadi derivatives, its latent elimination) to within 1 %
in the sd of k_eq, n, c, phi once the estimator's mismatch-test inflation is divided out
(``tests/planner/test_excitation.py``). The information of 28 candidates takes about 5 ms, a
design solve 2-36 ms (the first per estimate includes the margin's gradient), at decision points
only; the setpoint's per-frame step stays at 0.03-0.06 ms median (``wheelsink bench planner``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from .errors import PlannerError

__all__ = ["CRITERIA", "CHARACTERISED", "DesignChoice", "ExcitationDesign", "design_for"]

#: Design criteria (module docstring).
CRITERIA = ("margin", "parameters")
#: The parameters the characterising criterion weighs (load steps separate them).
CHARACTERISED = ("k_eq", "n", "c", "phi")
#: Entry-angle grid on which the load is inverted, rad (0.55 R, the probe's limit, is 1.12 rad).
_THETA1_GRID = np.linspace(0.004, 1.3, 160)
_NOISE_CHANNELS = ("W", "DP", "T")


@dataclass(frozen=True)
class DesignChoice:
    """The chosen candidate and the scores behind it.

    Attributes
    ----------
    load_n, slip : float
        The chosen load target (N) and slip.
    criterion : str
        ``margin`` or ``parameters``.
    value : float
        phi after the dwell at the chosen candidate (margin: variance, -^2; parameters: sum of
        variances in tolerance units).
    value_now : float
        phi of the current posterior (no new samples).
    value_hold : float
        phi after the dwell at the current (load, slip) (NaN when the current point is not a
        candidate, e.g. beyond the guard).
    loads_n, slips, values : ndarray
        Every candidate (the end of its path) and its phi (inf where excluded).
    index : int
        The chosen candidate's row.
    solve_ms : float
        Wall time of the design solve, ms.
    """

    load_n: float
    slip: float
    criterion: str
    value: float
    value_now: float
    value_hold: float
    loads_n: np.ndarray
    slips: np.ndarray
    values: np.ndarray
    index: int
    solve_ms: float


def _soil_fields(x: np.ndarray) -> SimpleNamespace:
    """Bekker soil attributes (kc = 0, kphi = k_eq) from estimation coordinates x (..., 8)."""
    from terramech.estimation_space import LOWER, UPPER, c_from_coordinate

    t = np.clip(np.asarray(x, dtype=float), LOWER, UPPER)
    return SimpleNamespace(form="bekker", kc=np.zeros(t.shape[:-1]), kphi=np.exp(t[..., 0]), n0=t[..., 1],
                           n1=t[..., 7], c=c_from_coordinate(t[..., 2]), phi_rad=t[..., 3], K=np.exp(t[..., 4]),
                           c1=t[..., 5], c2=t[..., 6])


class ExcitationDesign:
    """Chooses the probe's next load (and slip) by a c- or weighted A-optimal criterion.

    Parameters
    ----------
    wheel : terramech.Wheel (or anything with ``radius_m``, ``width_m``, ``shear_radius_m``)
        The probe wheel.
    model : planner.PassabilityModel, optional
        The rover's passability model (the margin's gradient); needed for ``criterion="margin"``.
    noise : terramech.estimate.MeasurementNoise, optional
        The estimator's nominal noise (default ``MeasurementNoise()``).
    rebound_height_ratio : float
        Rear contact height over sinkage for the candidate's theta2 (0.2, the scenarios').
    slope_rad : float
        Slope the margin is for, rad.
    nodes : int
        Gauss-Legendre nodes of the forward model.
    """

    def __init__(self, wheel, *, model=None, noise=None, rebound_height_ratio: float = 0.2,
                 slope_rad: float = 0.0, nodes: int = 8):
        from terramech.estimate import MeasurementNoise

        for key in ("radius_m", "width_m"):
            v = getattr(wheel, key, None)
            if v is None or not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v > 0):
                raise PlannerError(f"ExcitationDesign wheel.{key} = {v!r} must be a positive length in m")
        if not (isinstance(rebound_height_ratio, (int, float)) and 0.0 <= rebound_height_ratio <= 1.0):
            raise PlannerError(f"ExcitationDesign rebound_height_ratio = {rebound_height_ratio!r} must be in [0, 1]")
        self.wheel = wheel
        self.radius_m, self.width_m = float(wheel.radius_m), float(wheel.width_m)
        shear = getattr(wheel, "shear_radius_m", self.radius_m)
        self._shear = None if abs(float(shear) - self.radius_m) < 1e-15 else float(shear)
        self.model = model
        self.noise = MeasurementNoise() if noise is None else noise
        self.rebound_height_ratio = float(rebound_height_ratio)
        self.slope_rad = float(slope_rad)
        self.nodes = int(nodes)
        self._gradient_cache: tuple | None = None

    # ----------------------------------------------------------------- forward model
    def _forces(self, x, theta1, slip, theta2):
        from terramech.equations import contact_forces

        soil = _soil_fields(x)
        return contact_forces(theta1, slip, theta2, soil, self.radius_m, self.width_m, np, self.nodes,
                              shear_radius_m=self._shear)

    def _theta2(self, theta1):
        from terramech import theta2_from_rebound

        return np.asarray(theta2_from_rebound(theta1, self.rebound_height_ratio), dtype=float)

    def entry_angle(self, x, loads_n, slips) -> np.ndarray:
        """True entry angle carrying each load at its slip under soil x, rad (NaN beyond the grid).

        ``loads_n`` and ``slips`` broadcast together; W(theta1) is inverted on a 160-point grid.
        """
        loads, slips = np.broadcast_arrays(np.asarray(loads_n, float), np.asarray(slips, float))
        out = np.full(loads.shape, np.nan)
        th = _THETA1_GRID
        for s in np.unique(slips):
            w = np.asarray(self._forces(np.asarray(x, float)[None, :], th, s, self._theta2(th))[0], dtype=float)
            w = np.maximum.accumulate(w)  # W rises with theta1; guard the interpolation's order
            sel = slips == s
            f = loads[sel]
            out[sel] = np.where((f >= w[0]) & (f <= w[-1]), np.interp(f, w, th), np.nan)
        return out

    # ----------------------------------------------------------------- information
    def information(self, x, loads_n, slips, noise_scale: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per-sample Fisher information M (C, 8, 8) at each candidate and its sinkage (C,), m.

        Latent theta1, theta2 eliminated (module docstring); NaN information where the load is not
        carried on the grid.
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        loads, slips = (np.atleast_1d(np.asarray(v, float)).ravel() for v in np.broadcast_arrays(loads_n, slips))
        th1 = self.entry_angle(x, loads, slips)
        ok = np.isfinite(th1)
        th1 = np.where(ok, th1, 0.3)
        th2 = self._theta2(th1)
        d = x.size
        hx = 1e-4 * np.maximum(1.0, np.abs(x))
        hl, hs = 1e-5, 1e-5
        # variants: centre, +-x_i, +-theta1, +-theta2, +-slip (rows), candidates (columns)
        X = np.repeat(x[None, :], 1 + 2 * d + 6, axis=0)
        for i in range(d):
            X[1 + 2 * i, i] += hx[i]
            X[2 + 2 * i, i] -= hx[i]
        n_v = X.shape[0]
        T1 = np.tile(th1, (n_v, 1))
        T2 = np.tile(th2, (n_v, 1))
        S = np.tile(slips, (n_v, 1))
        b = 1 + 2 * d
        T1[b] += hl
        T1[b + 1] -= hl
        T2[b + 2] += hl
        T2[b + 3] -= hl
        S[b + 4] += hs
        S[b + 5] -= hs
        W, DP, T = (np.asarray(v, float) for v in self._forces(X[:, None, :], T1, S, T2))
        Y = np.stack([W, DP, T], axis=-1)  # (variants, C, 3)
        Jx = np.stack([(Y[1 + 2 * i] - Y[2 + 2 * i]) / (2 * hx[i]) for i in range(d)], axis=-1)  # (C, 3, d)
        j_th1 = (Y[b] - Y[b + 1]) / (2 * hl)
        j_th2 = (Y[b + 2] - Y[b + 3]) / (2 * hl)
        j_s = (Y[b + 4] - Y[b + 5]) / (2 * hs)
        nz = self.noise
        scale = {k: float((noise_scale or {}).get(k, 1.0)) for k in _NOISE_CHANNELS}
        floors = (nz.force_floor_n, nz.force_floor_n, nz.torque_floor_nm)
        var_f = np.stack([(scale[k] ** 2) * ((nz.force_frac * Y[0][:, j]) ** 2 + floors[j] ** 2)
                          for j, k in enumerate(_NOISE_CHANNELS)], axis=-1)  # (C, 3)
        cov_f = np.einsum("ci,ij->cij", var_f, np.eye(3)) + nz.slip_std**2 * np.einsum("ci,cj->cij", j_s, j_s)
        inv_f = np.linalg.inv(cov_f)
        # the camera's theta1, z = R (1 - cos theta1) and theta2 on the latents only
        geo_z = self.radius_m * np.sin(th1)
        Jl_f = np.stack([j_th1, j_th2], axis=-1)  # (C, 3, 2)
        A = np.einsum("cki,ckl,clj->cij", Jx, inv_f, Jx)
        B = np.einsum("cki,ckl,clj->cij", Jx, inv_f, Jl_f)
        C = np.einsum("cki,ckl,clj->cij", Jl_f, inv_f, Jl_f)
        C[:, 0, 0] += 1.0 / nz.angle_std_rad**2 + geo_z**2 / nz.sinkage_std_m**2
        C[:, 1, 1] += 1.0 / nz.angle_std_rad**2
        M = A - B @ np.linalg.solve(C, np.swapaxes(B, 1, 2))
        M = 0.5 * (M + np.swapaxes(M, 1, 2))
        M[~ok] = np.nan
        return M, np.where(ok, self.radius_m * (1.0 - np.cos(th1)), np.nan)

    # ----------------------------------------------------------------- criteria
    def margin_gradient(self, estimate, assessment=None) -> tuple[np.ndarray, str]:
        """g = d margin / dx (8,) of the riskiest limit at the estimate, and that limit's name.

        The riskiest limit is the one with the smallest propagated mean / std (the assessment's
        ``margin_mean`` / ``margin_std``), else the smallest nominal margin. Cached per estimate.
        """
        from .passability import SoilBelief, _performance, _soil_from_coords

        if self.model is None:
            raise PlannerError("ExcitationDesign needs a passability model for criterion 'margin' (model=...)")
        names = ("traction", "sinkage", "torque")
        mu = dict(getattr(assessment, "margin_mean", None) or {})
        sd = dict(getattr(assessment, "margin_std", None) or {})
        key = (id(estimate), bytes(np.asarray(estimate.est_values, float)), tuple(sorted(mu.items())))
        if self._gradient_cache is not None and self._gradient_cache[0] == key:
            return self._gradient_cache[1]
        belief = SoilBelief.from_estimate(estimate)
        x = np.asarray(belief.mean, float)
        d = x.size
        h = np.maximum(0.25 * np.sqrt(np.clip(np.diag(belief.cov), 1e-12, None)), 1e-4)
        X = np.repeat(x[None, :], 1 + 2 * d, axis=0)
        for i in range(d):
            X[1 + 2 * i, i] += h[i]
            X[2 + 2 * i, i] -= h[i]
        ln_ratio = self.model.ln_width_ratio(belief.width_m)
        if ln_ratio != 0.0:
            X = np.column_stack([X, np.full(X.shape[0], self.model.width_transfer.exponent_mean)])
        pred = _performance(_soil_from_coords(X[:, None, :], ln_ratio), self.model.rover,
                            np.array([self.slope_rad]), self.model.nodes)
        G = np.stack([pred.margin_traction, pred.margin_sinkage, pred.margin_torque], axis=-1)[:, 0, :]
        if all(k in mu and k in sd for k in names):
            z = [mu[k] / sd[k] if sd[k] > 0 else math.inf for k in names]
        else:
            z = list(G[0])
        k = int(np.argmin(z))
        g = np.array([(G[1 + 2 * i, k] - G[2 + 2 * i, k]) / (2 * h[i]) for i in range(d)])
        g = np.where(np.isfinite(g), g, 0.0)
        self._gradient_cache = (key, (g, names[k]))
        return g, names[k]

    @staticmethod
    def parameter_weights(estimate) -> np.ndarray:
        """Q's diagonal of the ``parameters`` criterion: 1 / tol^2 on k_eq, n, c, phi (coordinates)."""
        from terramech.estimation_space import C_REF_PA, PARAMETER_NAMES, TOLERANCES

        q = np.zeros(len(PARAMETER_NAMES))
        for name in CHARACTERISED:
            i = PARAMETER_NAMES.index(name)
            v = float(estimate.values[i])
            tol = TOLERANCES[name](v)
            if name == "k_eq":
                tol = math.log1p(tol)
            elif name == "c":
                tol = tol / math.hypot(v, C_REF_PA)  # d asinh(c / c_ref) / dc
            q[i] = 1.0 / tol**2
        return q

    def criterion_matrix(self, estimate, criterion: str, assessment=None) -> np.ndarray:
        """Q of phi = tr(Q Sigma) (module docstring)."""
        if criterion == "margin":
            g, _ = self.margin_gradient(estimate, assessment)
            return np.outer(g, g)
        if criterion == "parameters":
            return np.diag(self.parameter_weights(estimate))
        raise PlannerError(f"criterion = {criterion!r} must be one of {', '.join(CRITERIA)}")

    @staticmethod
    def posterior_value(Q: np.ndarray, precision: np.ndarray, information: np.ndarray, samples) -> np.ndarray:
        """phi = tr(Q (precision + m M)^-1) for candidates M (C, d, d) with m samples each (C,)."""
        m = np.broadcast_to(np.asarray(samples, float), information.shape[:1])
        H = precision[None] + m[:, None, None] * np.nan_to_num(information)
        return np.einsum("ij,cji->c", Q, np.linalg.inv(H))

    # ----------------------------------------------------------------- the choice
    def choose(self, estimate, loads_n, slips, samples, *, criterion: str = "margin", assessment=None,
               current: tuple[float, float] | None = None, sinkage_max_m: float = math.inf,
               nuisance_slips=None) -> DesignChoice:
        """The candidate (load, slip) with the smallest posterior phi after its samples.

        Parameters
        ----------
        estimate : terramech.estimate.SoilEstimate
            The current estimate (``est_values``, ``est_covariance``, ``values``, ``width_m``;
            ``noise_scale`` scales the force noise where present).
        loads_n : array_like, (C,) or (C, J)
            Candidate loads, N; a row of J entries is the candidate's path over the dwell (its
            samples spread over the path's nodes), its last entry the target.
        slips : array_like or None
            Candidate slips, broadcast with ``loads_n``; None: the slip is not ours to set, and
            each point's information is the mean over ``nuisance_slips`` (the slips the drive may
            take; the expected information over them, Chaloner & Verdinelli 1995, sec. 2.2).
        samples : array_like
            Samples at each entry of ``loads_n`` (broadcast with it).
        criterion : {"margin", "parameters"}
        assessment : planner.Assessment, optional
            Picks the riskiest limit for ``margin``.
        current : (float, float), optional
            The current (load, slip), for ``value_hold`` (held for as many samples as the most
            any candidate gets).
        sinkage_max_m : float
            Candidates whose predicted sinkage anywhere on their path (at any of its slips)
            exceeds this are excluded, m.
        nuisance_slips : array_like, optional
            Needed when ``slips`` is None.

        Raises
        ------
        PlannerError
            An unknown criterion, ``slips`` None without ``nuisance_slips``, or no candidate the
            soil carries within ``sinkage_max_m``.
        """
        t0 = time.perf_counter()
        loads = np.asarray(loads_n, float)
        loads = loads.reshape(-1, 1) if loads.ndim < 2 else loads
        if slips is None:
            if nuisance_slips is None or np.size(nuisance_slips) == 0:
                raise PlannerError("ExcitationDesign.choose: slips=None needs nuisance_slips")
            nuisance = np.atleast_1d(np.asarray(nuisance_slips, float)).ravel()
            path_slips = np.full(loads.shape, np.nan)
        else:
            nuisance = None
            path_slips = np.asarray(slips, float)
            path_slips = np.broadcast_to(path_slips.reshape(-1, 1) if path_slips.ndim < 2 else path_slips,
                                         loads.shape)
        m = np.broadcast_to(np.asarray(samples, float).reshape(-1, 1) if np.ndim(samples) == 1
                            else np.asarray(samples, float), loads.shape)
        if current is not None:
            hold_m = m.sum(axis=1).max(initial=0.0) / loads.shape[1]
            loads = np.vstack([loads, np.full((1, loads.shape[1]), float(current[0]))])
            path_slips = np.vstack([path_slips, np.full((1, loads.shape[1]),
                                                        float(current[1]) if nuisance is None else np.nan)])
            m = np.vstack([m, np.full((1, loads.shape[1]), hold_m)])
        x = np.asarray(estimate.est_values, float)
        P = np.asarray(estimate.est_covariance, float)
        precision = np.linalg.inv(0.5 * (P + P.T) + 1e-12 * np.eye(P.shape[0]))
        Q = self.criterion_matrix(estimate, criterion, assessment)
        noise_scale = getattr(estimate, "noise_scale", None)
        if nuisance is None:
            M, z = self.information(x, loads.ravel(), path_slips.ravel(), noise_scale)
        else:
            L, S = np.meshgrid(loads.ravel(), nuisance, indexing="ij")
            M, z = self.information(x, L.ravel(), S.ravel(), noise_scale)
            M = M.reshape(loads.size, nuisance.size, *M.shape[1:]).mean(axis=1)
            z = z.reshape(loads.size, nuisance.size).max(axis=1)  # NaN anywhere: not carried
        d = x.size
        M = np.nan_to_num(M).reshape(*loads.shape, d, d)
        total = np.einsum("cj,cjab->cab", m, M)  # the path's information
        z = z.reshape(loads.shape).max(axis=1)  # NaN anywhere on the path: not carried
        values = self.posterior_value(Q, precision, total, 1.0)
        excluded = ~np.isfinite(z) | (z > sinkage_max_m) | ~np.isfinite(values)
        values = np.where(excluded, np.inf, values)
        n_cand = loads.shape[0] - (current is not None)
        hold = float(values[-1]) if current is not None else math.nan
        values = values[:n_cand]
        now = float(np.einsum("ij,ji->", Q, P))
        if not np.any(np.isfinite(values)):
            raise PlannerError("ExcitationDesign.choose: no candidate is carried within the sinkage limit")
        k = int(np.argmin(values))
        ends_l, ends_s = loads[:n_cand, -1].copy(), path_slips[:n_cand, -1].copy()
        return DesignChoice(load_n=float(ends_l[k]), slip=float(ends_s[k]), criterion=criterion,
                            value=float(values[k]), value_now=now, value_hold=hold if math.isfinite(hold) else math.nan,
                            loads_n=ends_l, slips=ends_s, values=values, index=k,
                            solve_ms=(time.perf_counter() - t0) * 1e3)


def design_for(wheel: Any, rover: Any = None, **kwargs) -> ExcitationDesign:
    """An :class:`ExcitationDesign` for a probe wheel and (optionally) the rover the margin is for."""
    from .passability import PassabilityModel

    return ExcitationDesign(wheel, model=None if rover is None else PassabilityModel(rover), **kwargs)
