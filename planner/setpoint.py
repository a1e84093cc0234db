"""The limb's constant-force setpoint (baseline, safety, excitation) and a force-tracking controller.

Baseline rule (contact pressure matched)
----------------------------------------
The seed paper presses the probe with the load the rover's wheel applies. With a different
probe wheel the load is scaled so the probe sees the rover's contact pressure at the rover's
sinkage: a rigid wheel's contact length is sqrt(2 R z) and Bekker's W = b k sqrt(2R) z^(n + 1/2)
(3 - n) / 3, so equal sinkage and equal mean pressure W / (b sqrt(2 R z)) need W ~ b sqrt(R)::

    W_probe = W_rover (b_probe / b_rover) sqrt(R_probe / R_rover)

(exact for width-independent k_eq; a cohesive share changes k_eq with the width, which the
passability model carries as its width-exponent uncertainty). For the seed probe (R 80 mm,
b 53.3 mm) and the reference rover (R 125 mm, b 160 mm, 170 N) this is 45.3 N.

Safety (in this order, each step keeps the command inside [force_min_n, force_max_n])
-------------------------------------------------------------------------------------
1. Sinkage guard: above ``guard_start_frac`` of the probe's sinkage limit (z0) the target falls
   linearly to ``force_min_n`` at the limit; and at any sinkage z the target never exceeds
   ``F (z0 / z)^(n + 1/2)``, the load F the sinkage was measured under scaled by Bekker's
   W ~ z^(n + 1/2) to the load that gives z0 (n from the estimate, else 1), so the guard settles
   the sinkage at z0 on any soil instead of cycling. A NaN sinkage (vision failed) allows no
   increase.
2. Sinkage floor (``sinkage_floor_m`` > 0; the probe chain sets it): below the floor the base
   the excitation steps around is raised towards the load that gives the floor, by the same
   Bekker step ``F (z_floor / z)^(n + 1/2)`` from the load the sinkage was measured under
   (only once the limb has reached its command, so a transient does not count), smoothed over
   ``floor_tau_s`` and at most ``floor_max_factor`` x the baseline; the down step never goes
   below it. On a firm soil the rover-matched baseline can leave the camera a soil strip of a
   pixel or two (the clayey soils at 45 N: 2.5-3.3 mm below the soil ahead, 1.3-1.7 mm in view),
   where the soil edge is biased and often not found at all: the seams into them were found
   late and the estimate ran on the filter's prediction. The guard still acts after it.
3. Clip to [force_min_n, force_max_n]; force_min_n > 0 keeps the wheel in contact (never a
   lift-off command).
4. Rate limits: rise at most ``rate_up_n_per_s``, fall at most ``rate_down_n_per_s``. Because
   the previous command and the clipped target both lie in the band, so does every step.

Excitation (aimed at the go/no-go answer)
-----------------------------------------
Load steps of +-``step_fraction`` (30 %) around the baseline, ``dwell_s`` each, starting upward.
``excitation`` chooses when they run:

``"verdict"`` (default: the probe serves the path planner) -- only while the go/no-go answer is
open and load steps can close it:

* with a passability :class:`~planner.passability.Assessment`: only while the verdict is
  UNKNOWN and a parameter that load changes separate (k_eq, n: pressure-sinkage; c, phi: shear
  at different normal stress) is unresolved and carries at least ``min_share`` of the binding
  margin's variance. If the verdict is decided, or the open margin hangs on K, c1, c2 (slip
  steps resolve those) or on the width exponent (only a second probe width does), the probe
  holds the baseline and the reason says what would help;
* without one: while any of k_eq, n, c, phi is unresolved (``identifiable`` False or
  ``std_ratio`` >= ``resolve_ratio``).

``"until_resolved"`` (soil characterisation: the parameters are the product, as in the soil bin
of the simulator) -- while any of k_eq, n, c, phi is unresolved, whatever the verdict: under a
constant load the window constrains only a ridge of (k_eq, n, c, phi) and the estimate can sit
25-50 % off in k_eq with the verdict long decided. Resolved here means the 2-sigma interval fits
the estimation tolerances (``SoilEstimate.resolved``: k_eq 5 %, n 0.05, phi 1 deg, c
max(20 %, 150 Pa)) where the estimate offers that, else the ``std_ratio`` test above.

``"optimal"`` (the verdict's question) and ``"optimal_until_resolved"`` (characterisation) run
while ``"verdict"`` and ``"until_resolved"`` would (with a slip the limb commands, K, c1, c2 and
n1 count as open parameters too: slip steps resolve them), but the target is chosen, not fixed:
at each decision point (the start of the excitation and every ``dwell_s`` after it, not every
frame) :class:`planner.excitation.ExcitationDesign` takes, from 7 loads within
baseline x (1 +- ``step_fraction``) (the envelope of the fixed steps) and, when the limb sets
the slip, 4 slips in [``slip_min``, ``slip_max``], the candidate whose samples over the next
dwell most shrink the variance of the verdict's binding margin (c-optimal) or the posterior
variances of k_eq, n, c, phi in tolerance units (weighted A-optimal); the criteria, the
measurement model and the references are in :mod:`planner.excitation`. Candidates beyond the
sinkage guard (predicted sinkage above its start, or above its Bekker cap) are excluded, and
the rate limits count: a candidate's samples are spread over the path the load and slip rate
limits give it over the dwell (the ramp, then the hold). The guard, the band and the rate
limits below still act on every frame. A failed design (no candidate carried) holds the
baseline, with the reason; where the margin does not move with the parameters (its gradient
zero: clipped, or beyond capacity) the ``optimal`` policy takes the characterising criterion
instead.

Slip command
------------
``slip_control="schedule"`` (default): the command's ``slip`` is NaN, the scenario's schedule
drives the slip. ``"limb"``: the command carries a slip in [``slip_min``, ``slip_max``], moving
at most ``slip_rate_per_s``: ``slip_baseline`` when not exciting; with the fixed steps the slip
alternates between ``slip_min`` and ``slip_max`` every second dwell, so the four (load, slip)
corners of a 2 x 2 factorial design are visited; with the optimal policies the design's choice.

Force controller
----------------
:class:`ForceMPC`: a condensed QP (horizon 20, casadi ``conic`` with qpOASES, about 0.3 ms a
step here; ``solver="qrqp"`` about 0.9 ms) on the linearised
contact force F_{k+1} = F_k + k_eff dt v_k (v the limb's downward speed, k_eff = dW/dz the
soil's contact stiffness), tracking the setpoint with speed and acceleration limits and soft
force bounds [force_min_n, force_max_n]. :class:`AdmittanceController` is the light fallback
(first-order force closing under the same limits); the MPC uses it when the QP fails.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import PlannerError
from .passability import PARAMETER_NAMES, Assessment, Verdict
from .rover import RoverConfig

__all__ = [
    "SetpointConfig",
    "SetpointCommand",
    "ForceSetpoint",
    "baseline_load",
    "ControllerLimits",
    "AdmittanceController",
    "ForceMPC",
    "simulate_force_tracking",
]

#: Parameters that load steps separate (the rest need slip steps or a second width).
LOAD_RESOLVABLE = ("k_eq", "n", "c", "phi")


def _positive(where: str, key: str, value, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise PlannerError(f"{where}.{key} = {value!r} must be a number")
    v = float(value)
    if not math.isfinite(v) or (v < 0.0 if allow_zero else v <= 0.0):
        raise PlannerError(f"{where}.{key} = {value!r} must be "
                           f"{'non-negative' if allow_zero else 'positive'} and finite")
    return v


def baseline_load(rover: RoverConfig, probe_radius_m: float, probe_width_m: float) -> float:
    """Probe load with the rover wheel's contact pressure at equal sinkage (module docstring), N."""
    if not isinstance(rover, RoverConfig):
        raise PlannerError(f"rover must be a RoverConfig, got {type(rover).__name__}")
    rp = _positive("probe", "radius_m", probe_radius_m)
    bp = _positive("probe", "width_m", probe_width_m)
    return rover.wheel_load_n * (bp / rover.wheel_width_m) * math.sqrt(rp / rover.wheel_radius_m)


#: when load steps run and how their targets are chosen (module docstring)
EXCITATION_MODES = ("verdict", "until_resolved", "optimal", "optimal_until_resolved")
#: who sets the slip (module docstring, "Slip command")
SLIP_CONTROLS = ("schedule", "limb")
#: Parameters slip steps separate (counted as open by the optimal policies when the limb sets the slip).
SLIP_RESOLVABLE = ("K", "c1", "c2", "n1")
#: Load levels of the optimal policies' candidate set, fractions of ``step_fraction``.
_DESIGN_LOAD_LEVELS = np.linspace(-1.0, 1.0, 7)
_DESIGN_SLIP_LEVELS = 4
#: nodes along a candidate's path over the dwell (the ramp under the rate limits, then the hold)
_DESIGN_PATH_NODES = 4
#: samples per second assumed until the setpoint has seen its own update rate (the camera's 10 Hz)
_DEFAULT_RATE_HZ = 10.0


@dataclass(frozen=True)
class SetpointConfig:
    """Limits and excitation of the probe's force setpoint (SI)."""

    force_min_n: float = 5.0
    force_max_n: float = 120.0
    rate_up_n_per_s: float = 20.0
    rate_down_n_per_s: float = 60.0
    probe_sinkage_limit_m: float = 0.03
    guard_start_frac: float = 0.7
    step_fraction: float = 0.3
    dwell_s: float = 3.0
    resolve_ratio: float = 0.5
    min_share: float = 0.15
    excitation: str = "verdict"
    slip_control: str = "schedule"
    slip_min: float = 0.05
    slip_max: float = 0.5
    slip_rate_per_s: float = 0.1
    slip_baseline: float = 0.2
    sinkage_floor_m: float = 0.0
    floor_max_factor: float = 2.0
    floor_tau_s: float = 1.0

    def __post_init__(self) -> None:
        w = "SetpointConfig"
        if self.excitation not in EXCITATION_MODES:
            raise PlannerError(f"{w}.excitation = {self.excitation!r} must be one of {', '.join(EXCITATION_MODES)}")
        if self.slip_control not in SLIP_CONTROLS:
            raise PlannerError(f"{w}.slip_control = {self.slip_control!r} must be one of {', '.join(SLIP_CONTROLS)}")
        for key in ("slip_min", "slip_max", "slip_baseline"):
            v = _positive(w, key, getattr(self, key), allow_zero=True)
            if v >= 0.95:  # the driving branch the scene and the model take
                raise PlannerError(f"{w}.{key} = {v!r} must be in [0, 0.95)")
            object.__setattr__(self, key, v)
        object.__setattr__(self, "slip_rate_per_s", _positive(w, "slip_rate_per_s", self.slip_rate_per_s))
        if self.slip_max <= self.slip_min:
            raise PlannerError(f"{w}.slip_max = {self.slip_max} must exceed slip_min = {self.slip_min}")
        if not self.slip_min <= self.slip_baseline <= self.slip_max:
            raise PlannerError(f"{w}.slip_baseline = {self.slip_baseline} must be in [slip_min, slip_max] = "
                               f"[{self.slip_min}, {self.slip_max}]")
        for key in ("force_min_n", "force_max_n", "rate_up_n_per_s", "rate_down_n_per_s", "probe_sinkage_limit_m",
                    "dwell_s", "resolve_ratio", "floor_tau_s"):
            object.__setattr__(self, key, _positive(w, key, getattr(self, key)))
        for key in ("guard_start_frac", "step_fraction", "min_share"):
            v = _positive(w, key, getattr(self, key), allow_zero=True)
            if v >= 1.0:
                raise PlannerError(f"{w}.{key} = {v!r} must be < 1")
            object.__setattr__(self, key, v)
        if self.force_max_n <= self.force_min_n:
            raise PlannerError(f"{w}.force_max_n = {self.force_max_n} must exceed force_min_n = {self.force_min_n}")
        object.__setattr__(self, "sinkage_floor_m", _positive(w, "sinkage_floor_m", self.sinkage_floor_m,
                                                              allow_zero=True))
        if self.sinkage_floor_m >= self.guard_start_frac * self.probe_sinkage_limit_m:
            raise PlannerError(f"{w}.sinkage_floor_m = {self.sinkage_floor_m} must be below the guard's start "
                               f"guard_start_frac x probe_sinkage_limit_m = "
                               f"{self.guard_start_frac * self.probe_sinkage_limit_m:.4g} m")
        v = _positive(w, "floor_max_factor", self.floor_max_factor)
        if v < 1.0:
            raise PlannerError(f"{w}.floor_max_factor = {v!r} must be >= 1 (times the baseline)")
        object.__setattr__(self, "floor_max_factor", v)


@dataclass(frozen=True)
class SetpointCommand:
    """One setpoint: ``force_n`` is what the limb controller tracks; ``slip`` the slip command
    (NaN: the scenario's schedule drives the slip, ``SetpointConfig.slip_control="schedule"``)."""

    t_s: float
    force_n: float
    target_n: float
    baseline_n: float
    mode: str  # "baseline" | "sinkage_floor" | "excite_up" | "excite_down" | "sinkage_guard" | "sinkage_unknown"
    reason: str
    slip: float = math.nan


class ForceSetpoint:
    """Stateful setpoint generator; call :meth:`update` once per control period.

    Parameters
    ----------
    baseline_n : float
        Baseline load (:func:`baseline_load`), clipped into the force band.
    config : SetpointConfig
    initial_force_n : float, optional
        The load the limb applies when the setpoint takes over (clipped into the force band);
        default ``config.force_min_n``, the limb coming down onto the soil from light contact.
        Until a sinkage is measured the setpoint never rises above it.
    design : planner.excitation.ExcitationDesign, optional
        The design of the optimal policies (needed with ``excitation`` ``optimal*``;
        :meth:`for_rover` builds one for the probe wheel and the rover).

    Attributes
    ----------
    last_design : planner.excitation.DesignChoice or None
        The optimal policies' last choice (its scores and solve time).
    """

    def __init__(self, baseline_n: float, config: SetpointConfig = SetpointConfig(),
                 initial_force_n: float | None = None, design: Any = None):
        if not isinstance(config, SetpointConfig):
            raise PlannerError(f"config must be a SetpointConfig, got {type(config).__name__}")
        if config.excitation.startswith("optimal") and design is None:
            raise PlannerError(f"SetpointConfig.excitation = {config.excitation!r} needs a design "
                               "(ForceSetpoint.for_rover, or design=planner.excitation.ExcitationDesign(...))")
        self.config = config
        self.design = design
        self.baseline_n = min(max(_positive("ForceSetpoint", "baseline_n", baseline_n), config.force_min_n),
                              config.force_max_n)
        if initial_force_n is not None:
            _positive("ForceSetpoint", "initial_force_n", initial_force_n)
        self._initial_force_n = initial_force_n
        self.reset()

    @classmethod
    def for_rover(cls, rover: RoverConfig, probe_radius_m: float, probe_width_m: float,
                  config: SetpointConfig = SetpointConfig(), initial_force_n: float | None = None) -> ForceSetpoint:
        """The setpoint of a probe wheel (radius, width, m) for a rover; with an optimal policy its
        design is for that (smooth) wheel and the rover's passability model."""
        design = None
        if config.excitation.startswith("optimal"):
            import terramech as tm

            from .excitation import design_for

            design = design_for(tm.Wheel(radius_m=_positive("probe", "radius_m", probe_radius_m),
                                         width_m=_positive("probe", "width_m", probe_width_m)), rover)
        return cls(baseline_load(rover, probe_radius_m, probe_width_m), config, initial_force_n, design)

    def reset(self) -> None:
        cfg = self.config
        f0 = cfg.force_min_n if self._initial_force_n is None else self._initial_force_n
        self._force = min(max(float(f0), cfg.force_min_n), cfg.force_max_n)
        self._t: float | None = None
        self._excite_t0: float | None = None
        self._slip = cfg.slip_baseline
        self._decision_t: float | None = None
        self._design_target: tuple[float, float, str] | None = None
        self._rate_hz = _DEFAULT_RATE_HZ
        self._floor_n = 0.0  # the load that gives the sinkage floor (0: not known, or no floor)
        self.last_design = None

    @property
    def slip(self) -> float:
        """The current slip command (NaN when the schedule drives the slip)."""
        return self._slip if self.config.slip_control == "limb" else math.nan

    @property
    def force_n(self) -> float:
        return self._force

    @property
    def base_n(self) -> float:
        """The load the excitation steps around: the baseline, or the sinkage floor's load above it, N."""
        return max(self.baseline_n, self._floor_n)

    def _update_floor(self, z: float, load_n: float, dt: float, estimate: Any) -> None:
        """Move the sinkage floor's load towards the Bekker step to ``sinkage_floor_m`` (module
        docstring, safety 2) from the sinkage ``z`` measured under ``load_n`` (NaN: the command)."""
        cfg = self.config
        # only a settled pair: while the limb still ramps the sinkage lags the load
        if not (math.isfinite(z) and z >= 0.0 and dt > 0.0 and _finite_or(load_n, self._force) >= 0.9 * self._force):
            return
        z_eff = max(z, 0.25 * cfg.sinkage_floor_m)  # a soil line at the rim: at most 4^(n + 1/2) at once
        goal = self._bekker_load(z_eff, cfg.sinkage_floor_m, load_n, estimate)
        goal = min(goal, cfg.floor_max_factor * self.baseline_n, cfg.force_max_n)
        self._floor_n += min(dt / cfg.floor_tau_s, 1.0) * (goal - self._floor_n)

    # ----------------------------------------------------------------- excitation decision
    def excitation_needed(self, estimate: Any = None, assessment: Assessment | None = None) -> tuple[bool, str]:
        """Whether load steps help now, and why (see the module docstring)."""
        cfg = self.config
        if estimate is None:
            return False, "no soil estimate yet: baseline"
        ident = getattr(estimate, "identifiable", None)
        ratio = getattr(estimate, "std_ratio", None)
        names = tuple(getattr(estimate, "names", PARAMETER_NAMES))
        unresolved = set()
        for i, name in enumerate(names):
            bad = ident is not None and not bool(np.asarray(ident)[i])
            if ratio is not None:
                r = float(np.asarray(ratio, dtype=float)[i])
                bad = bad or not math.isfinite(r) or r >= cfg.resolve_ratio
            if bad:
                unresolved.add(name)
        optimal = cfg.excitation.startswith("optimal")
        # the optimal policies with a commanded slip can also resolve what slip steps separate
        resolvable = LOAD_RESOLVABLE + (SLIP_RESOLVABLE if optimal and cfg.slip_control == "limb" else ())
        load_open = [n for n in resolvable if n in unresolved]
        if cfg.excitation in ("until_resolved", "optimal_until_resolved"):
            resolved = getattr(estimate, "resolved", None)
            if callable(resolved):  # to the estimation tolerances, not just against the prior
                load_open = [n for n in LOAD_RESOLVABLE if n in names and not resolved(n)]
            if load_open:
                return True, "unresolved " + ", ".join(load_open) + ": load steps until resolved"
            return False, "k_eq, n, c, phi resolved: baseline"
        if assessment is not None:
            if assessment.verdict != Verdict.UNKNOWN:
                return False, f"verdict {assessment.verdict.name} is decided (P(go) {assessment.p_go:.3f}): baseline"
            shares = assessment.variance_shares or {}
            useful = [n for n in load_open if shares.get(n, 0.0) >= cfg.min_share]
            if useful:
                return True, "verdict UNKNOWN and its margin hangs on unresolved " + ", ".join(useful) + ": load steps"
            top = max(shares.items(), key=lambda kv: kv[1])[0] if shares else "?"
            hint = {"width_exponent": "a probe run at a second width", "K": "slip steps", "c1": "slip steps",
                    "c2": "slip steps"}.get(top, "more samples")
            return False, f"verdict UNKNOWN but load steps would not resolve it (dominant: {top}); needs {hint}"
        if load_open:
            return True, "unresolved " + ", ".join(load_open) + ": load steps"
        return False, "k_eq, n, c, phi resolved: baseline"

    # ----------------------------------------------------------------- update
    def update(self, t_s: float, *, probe_sinkage_m: float, estimate: Any = None,
               assessment: Assessment | None = None, load_n: float = math.nan,
               slip: float = math.nan) -> SetpointCommand:
        """Next setpoint at time ``t_s`` from the measured probe sinkage and the latest estimate.

        ``load_n`` is the load the sinkage was measured under (the limb's force sensor), N; NaN
        takes the last command, which the force controller tracks. ``slip`` is the measured slip
        (the optimal policies design for it when the schedule drives the slip; NaN: they average
        the information over [slip_min, slip_max]).

        Never raises on stream values: a NaN sinkage holds the force (no increase) and a time
        that is NaN or goes backwards is treated as no time passing.
        """
        cfg = self.config
        try:
            t = float(t_s)
        except (TypeError, ValueError):
            t = math.nan
        if self._t is None or not math.isfinite(t):
            dt = 0.0
        else:
            dt = max(t - self._t, 0.0)
            if dt > 0.0:  # the samples a dwell will bring: the update rate, smoothed
                self._rate_hz += 0.1 * (min(max(1.0 / dt, 0.1), 1e3) - self._rate_hz)
        if math.isfinite(t) and (self._t is None or t >= self._t):
            self._t = t
        try:
            z = float(probe_sinkage_m)
        except (TypeError, ValueError):
            z = math.nan
        excite, reason = self.excitation_needed(estimate, assessment)
        if cfg.sinkage_floor_m > 0.0:
            self._update_floor(z, load_n, dt, estimate)
        base = self.base_n
        target = base
        slip_target = cfg.slip_baseline
        mode = "baseline"
        if base > self.baseline_n and not excite:
            mode = "sinkage_floor"
            reason = (f"probe sinkage {z * 1e3:.1f} mm under the floor's {cfg.sinkage_floor_m * 1e3:.1f} mm: "
                      f"load raised to {base:.1f} N from the baseline {self.baseline_n:.1f} N; " + reason)
        if excite:
            now = self._t if self._t is not None else 0.0
            if self._excite_t0 is None:
                self._excite_t0 = now
            if cfg.excitation.startswith("optimal"):
                if self._decision_t is None or now - self._decision_t >= cfg.dwell_s - 1e-9:
                    self._decision_t = now
                    self._design_target = self._decide(estimate, assessment, z, load_n, slip)
                target, slip_target, reason = self._design_target
                mode = "excite_up" if target >= base else "excite_down"
            else:
                dwell = int((now - self._excite_t0) // cfg.dwell_s)
                sign = 1.0 if dwell % 2 == 0 else -1.0
                target = max(base * (1.0 + sign * cfg.step_fraction), self._floor_n)
                mode = "excite_up" if sign > 0 else "excite_down"
                # with a commanded slip: low for two dwells, high for two (a 2 x 2 factorial)
                slip_target = cfg.slip_min if (dwell // 2) % 2 == 0 else cfg.slip_max
        else:
            self._excite_t0 = None
            self._decision_t = None
        if not math.isfinite(z):
            target = min(target, self._force)
            mode, reason = "sinkage_unknown", "probe sinkage not measured: no load increase"
        else:
            z_lim = cfg.probe_sinkage_limit_m
            z0 = cfg.guard_start_frac * z_lim
            share = min(max((z_lim - z) / max(z_lim - z0, 1e-12), 0.0), 1.0)
            guarded = cfg.force_min_n + (target - cfg.force_min_n) * share
            if z > 1e-3 * z0:  # (below that the cap is far above the band anyway)
                # never above the load that gives z0 by Bekker's W ~ z^(n + 1/2), from the load
                # this sinkage was measured under: a Newton step on the power law, on either
                # side of z0. The taper alone has a loop gain (its dF/dz times the soil's dz/dW)
                # above 1 on soft soil and cycled there (DLR simulant: 38-50 N every 0.8 s).
                guarded = min(guarded, self._bekker_load(z, z0, load_n, estimate))
            if guarded < target:
                target = guarded
                # a cap the rate limit would not reach this step leaves the command as it is:
                # the guard is what sets the load only once it holds or cuts it, or past z0
                if z > z0 or guarded < self._force + cfg.rate_up_n_per_s * dt:
                    mode = "sinkage_guard"
                    reason = (f"probe sinkage {z * 1e3:.1f} mm against the guard's {z0 * 1e3:.1f} mm "
                              f"(limit {z_lim * 1e3:.1f} mm): load held to {guarded:.1f} N")
        target = min(max(target, cfg.force_min_n), cfg.force_max_n)
        step = min(max(target - self._force, -cfg.rate_down_n_per_s * dt), cfg.rate_up_n_per_s * dt)
        force = min(max(self._force + step, cfg.force_min_n), cfg.force_max_n)
        self._force = force
        slip_target = min(max(slip_target, cfg.slip_min), cfg.slip_max)
        ds = min(max(slip_target - self._slip, -cfg.slip_rate_per_s * dt), cfg.slip_rate_per_s * dt)
        self._slip = min(max(self._slip + ds, cfg.slip_min), cfg.slip_max)
        return SetpointCommand(t_s=t, force_n=force, target_n=target, baseline_n=self.baseline_n, mode=mode,
                               reason=reason, slip=self.slip)

    def _bekker_load(self, z: float, z_target: float, load_n: float, estimate: Any) -> float:
        """The load that gives the sinkage ``z_target`` by Bekker's W ~ z^(n + 1/2), from the load
        ``load_n`` (NaN: the last command) the sinkage ``z`` was measured under, N: the guard's cap
        (``z_target`` its start) and the floor's goal."""
        return _finite_or(load_n, self._force) * (z_target / z) ** (_sinkage_exponent(estimate) + 0.5)

    def _decide(self, estimate: Any, assessment: Assessment | None, z: float, load_n: float,
                slip_meas: float) -> tuple[float, float, str]:
        """The optimal policies' (load target, slip target, reason) at a decision point."""
        cfg = self.config
        criterion = "parameters" if cfg.excitation == "optimal_until_resolved" else "margin"
        loads = self.base_n * (1.0 + cfg.step_fraction * _DESIGN_LOAD_LEVELS)
        loads = np.unique(np.clip(loads, max(cfg.force_min_n, self._floor_n), cfg.force_max_n))
        z0 = cfg.guard_start_frac * cfg.probe_sinkage_limit_m
        if math.isfinite(z) and z > 1e-3 * z0:  # the guard's Bekker cap (update), from this sinkage
            cap = self._bekker_load(z, z0, load_n, estimate)
            loads = loads[loads <= max(cap, cfg.force_min_n)]
            if loads.size == 0:
                loads = np.array([cfg.force_min_n])
        limb = cfg.slip_control == "limb"
        if limb:
            slip_now = self._slip
            slips = np.linspace(cfg.slip_min, cfg.slip_max, _DESIGN_SLIP_LEVELS)
        else:
            try:
                m = float(slip_meas)
            except (TypeError, ValueError):
                m = math.nan
            known = math.isfinite(m) and 0.0 <= m < 0.95
            slip_now = m if known else 0.5 * (cfg.slip_min + cfg.slip_max)
            slips = np.array([slip_now]) if known else np.linspace(cfg.slip_min, cfg.slip_max, 3)
        L, S = (a.ravel() for a in np.meshgrid(loads, slips if limb else slips[:1]))
        # each candidate's path under the rate limits, at the dwell's midpoint nodes: the ramp's
        # samples count where the ramp is
        t_nodes = (np.arange(_DESIGN_PATH_NODES) + 0.5) / _DESIGN_PATH_NODES * cfg.dwell_s
        dl = (L - self._force)[:, None]
        path_l = self._force + np.clip(dl, -cfg.rate_down_n_per_s * t_nodes, cfg.rate_up_n_per_s * t_nodes)
        path_s = slip_now + np.clip((S - slip_now)[:, None], -cfg.slip_rate_per_s * t_nodes,
                                    cfg.slip_rate_per_s * t_nodes)
        samples = cfg.dwell_s * self._rate_hz / _DESIGN_PATH_NODES
        def choose(criterion, assessment=None):
            return self.design.choose(estimate, path_l, path_s if limb else None, samples, criterion=criterion,
                                      assessment=assessment, current=(self._force, slip_now), sinkage_max_m=z0,
                                      nuisance_slips=None if limb else slips)

        try:
            choice = choose(criterion, assessment)
            if criterion == "margin" and not choice.value_now > 0.0:
                # the margin does not move with the parameters here (clipped, or beyond capacity):
                # no candidate is better than another for it, so learn the soil instead
                criterion = "parameters"
                choice = choose(criterion)
        except (PlannerError, np.linalg.LinAlgError, ValueError, AttributeError) as exc:
            self.last_design = None
            return self.base_n, cfg.slip_baseline, f"optimal design failed ({exc}): baseline"
        self.last_design = choice
        what = "binding margin's variance" if criterion == "margin" else "k_eq, n, c, phi variance (tolerance units)"
        load, slip = float(L[choice.index]), float(S[choice.index])
        slip_txt = f", slip {slip:.2f}" if limb else ""
        reason = (f"{criterion}-optimal load {load:.1f} N{slip_txt}: {what} {choice.value_now:.3g} -> "
                  f"{choice.value:.3g} over the dwell (holding: {choice.value_hold:.3g})")
        return load, slip if limb else cfg.slip_baseline, reason


def _finite_or(value: Any, default: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return default
    return v if math.isfinite(v) and v > 0.0 else default


def _sinkage_exponent(estimate: Any) -> float:
    """The estimate's sinkage exponent n where it offers a plausible one, else 1 (W ~ z^1.5)."""
    try:
        n = float(estimate.value("n"))
    except (AttributeError, KeyError, TypeError, ValueError):  # no estimate, or one without n
        return 1.0
    return min(max(n, 0.1), 2.0) if math.isfinite(n) else 1.0


# --------------------------------------------------------------------------- force controllers

@dataclass(frozen=True)
class ControllerLimits:
    """Limb limits shared by the controllers (SI; v is the downward speed of the probe axle)."""

    dt_s: float = 0.01
    speed_max_m_per_s: float = 0.02
    accel_max_m_per_s2: float = 0.5
    force_min_n: float = 5.0
    force_max_n: float = 120.0

    def __post_init__(self) -> None:
        for key in ("dt_s", "speed_max_m_per_s", "accel_max_m_per_s2", "force_min_n", "force_max_n"):
            object.__setattr__(self, key, _positive("ControllerLimits", key, getattr(self, key)))
        if self.force_max_n <= self.force_min_n:
            raise PlannerError("ControllerLimits.force_max_n must exceed force_min_n")


def _check_step(force_n, force_ref_n, stiffness_n_per_m):
    f, r, k = (float(v) for v in (force_n, force_ref_n, stiffness_n_per_m))
    if not math.isfinite(r):
        raise PlannerError(f"force_ref_n = {force_ref_n!r} must be finite")
    if not (math.isfinite(k) and k > 0.0):
        raise PlannerError(f"stiffness_n_per_m = {stiffness_n_per_m!r} must be positive and finite")
    return f, r, k


class AdmittanceController:
    """v = (F_ref - F) / (k_eff tau), then acceleration and speed limits (N, m/s)."""

    def __init__(self, limits: ControllerLimits = ControllerLimits(), *, tau_s: float = 0.1):
        self.limits = limits
        self.tau_s = _positive("AdmittanceController", "tau_s", tau_s)
        self.v = 0.0

    def reset(self) -> None:
        self.v = 0.0

    def step(self, force_n: float, force_ref_n: float, stiffness_n_per_m: float) -> float:
        """Downward speed command; a NaN force measurement commands a stop (decelerating)."""
        f, r, k = _check_step(force_n, force_ref_n, stiffness_n_per_m)
        lim = self.limits
        r = min(max(r, lim.force_min_n), lim.force_max_n)
        desired = 0.0 if not math.isfinite(f) else (r - f) / (k * self.tau_s)
        dv = lim.accel_max_m_per_s2 * lim.dt_s
        v = min(max(desired, self.v - dv, -lim.speed_max_m_per_s), self.v + dv, lim.speed_max_m_per_s)
        self.v = v
        return v


class ForceMPC:
    """Force-tracking MPC on the linearised contact force (module docstring), casadi qrqp.

    ``step`` returns the downward speed for this period; ``last_solve_ms`` and ``failures`` report
    the QP's cost and any fallbacks to the admittance law.
    """

    def __init__(self, limits: ControllerLimits = ControllerLimits(), *, horizon: int = 20, q: float = 1.0,
                 r: float = 1e-4, r_delta: float = 1e-2, slack_weight: float = 1e4, solver: str = "qpoases"):
        import casadi

        if not isinstance(horizon, int) or not 2 <= horizon <= 200:
            raise PlannerError(f"horizon = {horizon!r} must be an integer in [2, 200]")
        self.limits = limits
        self.N = horizon
        self.q, self.r, self.r_delta, self.rho = q, r, r_delta, slack_weight
        N = horizon
        self._tri = np.tril(np.ones((N, N)))
        D = np.eye(N) - np.eye(N, k=-1)
        self._D = D
        n = N + 1  # speeds and one slack
        a_rows = 2 * N + N  # force lower / upper, speed increments
        H_sp = casadi.Sparsity.dense(n, n)
        A_sp = casadi.Sparsity.dense(a_rows, n)
        if solver == "qpoases":
            opts = {"printLevel": "none", "error_on_fail": False}
        elif solver == "qrqp":
            opts = {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False}
        else:
            raise PlannerError(f"solver = {solver!r} is not one of ['qpoases', 'qrqp']")
        self.solver_name = solver
        self._solver = casadi.conic("force_mpc", solver, {"h": H_sp, "a": A_sp}, opts)
        self._fallback = AdmittanceController(limits)
        self.v = 0.0
        self.last_solve_ms = math.nan
        self.failures = 0
        self._x0 = np.zeros(n)

    def reset(self) -> None:
        self.v = 0.0
        self._fallback.reset()
        self._x0[:] = 0.0

    def step(self, force_n: float, force_ref_n: float, stiffness_n_per_m: float) -> float:
        f, r, k = _check_step(force_n, force_ref_n, stiffness_n_per_m)
        lim = self.limits
        r = min(max(r, lim.force_min_n), lim.force_max_n)
        if not math.isfinite(f):
            self._fallback.v = self.v
            self.v = self._fallback.step(math.nan, r, k)
            return self.v
        t0 = time.perf_counter()
        N, dt = self.N, lim.dt_s
        # Forces are scaled by the band width so the QP is O(1).
        scale = lim.force_max_n - lim.force_min_n
        S = (k * dt / scale) * self._tri  # F_k / scale = f0 + S v
        f0 = f / scale
        e = np.full(N, r / scale - f0)
        vs = lim.speed_max_m_per_s
        Sv = S * vs  # speeds scaled by speed_max
        D = self._D
        e1 = np.zeros(N)
        e1[0] = self.v / vs
        H = np.zeros((N + 1, N + 1))
        H[:N, :N] = 2.0 * (self.q * Sv.T @ Sv + self.r * np.eye(N) + self.r_delta * D.T @ D)
        H[N, N] = 2.0 * self.rho
        g = np.zeros(N + 1)
        g[:N] = -2.0 * (self.q * Sv.T @ e + self.r_delta * D.T @ e1)
        g[N] = self.rho
        A = np.zeros((3 * N, N + 1))
        A[:N, :N] = Sv
        A[:N, N] = 1.0  # f0 + S v + s >= f_min
        A[N:2 * N, :N] = Sv
        A[N:2 * N, N] = -1.0  # f0 + S v - s <= f_max
        A[2 * N:, :N] = D
        lo, hi = lim.force_min_n / scale - f0, lim.force_max_n / scale - f0
        dv = lim.accel_max_m_per_s2 * dt / vs
        lba = np.concatenate([np.full(N, lo), np.full(N, -np.inf), e1 - dv])
        uba = np.concatenate([np.full(N, np.inf), np.full(N, hi), e1 + dv])
        lbx = np.concatenate([np.full(N, -1.0), [0.0]])
        ubx = np.concatenate([np.full(N, 1.0), [np.inf]])
        sol = self._solver(h=H, g=g, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx, x0=self._x0)
        ok = bool(self._solver.stats().get("success", False))
        x = np.array(sol["x"]).ravel()
        self.last_solve_ms = (time.perf_counter() - t0) * 1e3
        if not ok or not np.all(np.isfinite(x)):
            self.failures += 1
            self._fallback.v = self.v
            self.v = self._fallback.step(f, r, k)
            return self.v
        self._x0 = np.concatenate([x[1:N], x[N - 1:N], [0.0]])
        v = float(np.clip(x[0] * vs, self.v - lim.accel_max_m_per_s2 * dt - 1e-12,
                          self.v + lim.accel_max_m_per_s2 * dt + 1e-12))
        self.v = float(np.clip(v, -vs, vs))
        return self.v


def simulate_force_tracking(controller, soil, wheel, force_ref_n: Callable[[float], float] | float, *,
                            duration_s: float = 5.0, noise_n: float = 0.2, seed: int = 0,
                            z0_m: float = 1e-4) -> dict:
    """Quasi-static probe-on-soil loop: sinkage z follows the limb (rigid limb), F = W(z) (terramech).

    The controller gets the noisy force and the model stiffness dW/dz at the current sinkage.
    Returns arrays ``t_s``, ``force_n``, ``ref_n``, ``sinkage_m``, ``speed_m_per_s`` and the median /
    max step time, ms.
    """
    from terramech import wheel_forces

    rng = np.random.default_rng(seed)
    lim = controller.limits
    z_grid = np.linspace(1e-5, 0.6 * float(wheel.radius_m), 600)
    w_grid = np.asarray(wheel_forces(sinkage_m=z_grid, slip=0.0, soil=soil, wheel=wheel).load_n, dtype=float)
    k_grid = np.gradient(w_grid, z_grid)
    ref = force_ref_n if callable(force_ref_n) else (lambda t, v=float(force_ref_n): v)
    n = int(round(duration_s / lim.dt_s))
    z = z0_m
    out = {k: np.empty(n) for k in ("t_s", "force_n", "ref_n", "sinkage_m", "speed_m_per_s")}
    times = np.empty(n)
    for i in range(n):
        t = i * lim.dt_s
        f = float(np.interp(z, z_grid, w_grid))
        k = max(float(np.interp(z, z_grid, k_grid)), 1.0)
        f_meas = f + noise_n * rng.standard_normal()
        t0 = time.perf_counter()
        v = controller.step(f_meas, ref(t), k)
        times[i] = (time.perf_counter() - t0) * 1e3
        for key, val in (("t_s", t), ("force_n", f), ("ref_n", ref(t)), ("sinkage_m", z), ("speed_m_per_s", v)):
            out[key][i] = val
        z = min(max(z + v * lim.dt_s, 0.0), z_grid[-1])
    out["step_ms_median"] = float(np.median(times))
    out["step_ms_p99"] = float(np.percentile(times, 99))
    out["step_ms_max"] = float(np.max(times))
    out["step_ms_first"] = float(times[0])  # includes the solver's first-call set-up
    return out
