"""Benchmark helpers for the lead's table (not tests): map query throughput and controller step time."""
from __future__ import annotations

import math
import time

import numpy as np

__all__ = ["time_queries", "time_controller_step", "excitation_stream", "excitation_comparison", "policy_bound"]


def _filled_map(shape, seed):
    from .map import PassabilityMap
    from .passability import PassabilityModel
    from .rover import load_rover

    rng = np.random.default_rng(seed)
    m = PassabilityMap(PassabilityModel(load_rover("reference_rover")), shape, 0.1, (0.0, 0.0))
    # Synthetic fill (every cell known): a probit that falls with slope at a per-cell rate. The
    # query cost does not depend on the values; the physics fill is timed by add_estimate.
    z0 = rng.normal(2.0, 1.5, shape).astype(np.float32)
    rate = rng.uniform(0.1, 0.6, shape).astype(np.float32)
    m._probit[:] = z0[..., None] - rate[..., None] * np.arange(m.slope_bins_rad.size, dtype=np.float32)
    m._slot[:] = 0
    return m


def time_queries(n_points: int = 1_000_000, shape=(1000, 1000), seed: int = 0, repeats: int = 5) -> dict:
    """Point queries per second on a filled map (best of ``repeats``).

    ``scalar_slope_points_per_s``: one slope for all points (the slope layer is cached after the
    first call; ``first_call_s`` includes building it); ``per_point_slope_points_per_s``: a slope
    per point (probit interpolation per point).
    """
    m = _filled_map(shape, seed)
    rng = np.random.default_rng(seed + 1)
    ny, nx = m.shape
    pts = np.column_stack([rng.uniform(-0.05 * nx, 1.05 * nx, n_points) * m.resolution_m,
                           rng.uniform(-0.05 * ny, 1.05 * ny, n_points) * m.resolution_m])
    slopes = rng.uniform(0.0, math.radians(20.0), n_points)
    t0 = time.perf_counter()
    m.query(pts, slope_rad=math.radians(7.0))
    first = time.perf_counter() - t0
    best_s = best_p = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        m.query(pts, slope_rad=math.radians(7.0))
        best_s = min(best_s, time.perf_counter() - t0)
        t0 = time.perf_counter()
        m.query(pts, slope_rad=slopes)
        best_p = min(best_p, time.perf_counter() - t0)
    return {"n_points": n_points, "shape": tuple(shape), "first_call_s": first,
            "scalar_slope_points_per_s": n_points / best_s, "per_point_slope_points_per_s": n_points / best_p}


def time_controller_step(n_steps: int = 500, seed: int = 0, solver: str = "qpoases") -> dict:
    """Step times (ms) of the force MPC, the admittance law and the setpoint update, dry sand probe."""
    import terramech as tm

    from .rover import load_rover
    from .setpoint import AdmittanceController, ForceMPC, ForceSetpoint, simulate_force_tracking

    soil, wheel = tm.load_soil("shibly2005_dry_sand"), tm.load_wheel("probe_wheel")
    duration = n_steps * 0.01
    ref = lambda t: 45.0 * (1.3 if (t // 1.0) % 2 else 0.7)  # noqa: E731  load steps every second
    out = {}
    for name, ctrl in (("mpc", ForceMPC(solver=solver)), ("admittance", AdmittanceController())):
        sim = simulate_force_tracking(ctrl, soil, wheel, ref, duration_s=duration, seed=seed)
        out[f"{name}_step_ms_median"] = sim["step_ms_median"]
        out[f"{name}_step_ms_max"] = sim["step_ms_max"]
        out[f"{name}_step_ms_p99"] = sim["step_ms_p99"]
        out[f"{name}_step_ms_first"] = sim["step_ms_first"]
    sp = ForceSetpoint.for_rover(load_rover("reference_rover"), float(wheel.radius_m), float(wheel.width_m))
    rng = np.random.default_rng(seed)
    times = []
    for i in range(n_steps):
        t0 = time.perf_counter()
        sp.update(i * 0.01, probe_sinkage_m=float(rng.uniform(0, 0.03)))
        times.append((time.perf_counter() - t0) * 1e3)
    out["setpoint_update_ms_median"] = float(np.median(times))
    out["setpoint_update_ms_p95"] = float(np.percentile(times, 95))
    out["setpoint_update_ms_max"] = float(np.max(times))
    out["mpc_solver"] = solver
    return out


#: The generated stream of the excitation comparison: HIT-LSS1 (the default scenario's first patch)
#: under the probe wheel's baseline for the reference rover, 200 samples at 10 Hz.
EXCITATION_SOIL = "hit_lss1_ding2015"
EXCITATION_SAMPLES = 200


def _gaussian_estimate(x, cov, width_m):
    """A stand-in for a SoilEstimate at coordinates x with covariance cov: what the setpoint and the
    design read. Every parameter is reported open, so every policy excites over the whole stream."""
    from types import SimpleNamespace

    from terramech.coordinates import PARAMETER_NAMES, from_estimation

    values = from_estimation(np.asarray(x, float))
    return SimpleNamespace(names=PARAMETER_NAMES, identifiable=np.zeros(len(PARAMETER_NAMES), bool),
                           std_ratio=np.ones(len(PARAMETER_NAMES)), est_values=np.asarray(x, float),
                           est_covariance=np.asarray(cov, float), values=values, width_m=float(width_m),
                           noise_scale={}, value=lambda name: float(values[PARAMETER_NAMES.index(name)]))


class _StreamPosterior:
    """The stand-in estimate of :func:`excitation_stream`: the Gaussian at the truth whose covariance
    is (P0^-1 + sum_k M_k)^-1 over the samples added so far, their information computed in one
    batch when the covariance is read (the design reads it at its decision points only)."""

    def __init__(self, design, x, prior, width_m):
        self._design, self._pending = design, []
        self._info = np.linalg.inv(prior)
        self._base = _gaussian_estimate(x, prior, width_m)

    def add(self, load_n: float, slip: float) -> None:
        self._pending.append((load_n, slip))

    @property
    def est_covariance(self) -> np.ndarray:
        self.flush()
        return np.linalg.inv(self._info)

    def flush(self) -> None:
        """Fold the pending samples' information in."""
        if self._pending:
            loads, slips = np.array(self._pending).T
            M, _ = self._design.information(self._base.est_values, loads, slips)
            self._info = self._info + np.nan_to_num(M).sum(axis=0)
            self._pending = []

    def __getattr__(self, name):
        return getattr(self._base, name)


def excitation_stream(excitation: str, *, slip_control: str = "schedule", soil_name: str = EXCITATION_SOIL,
                      rover_name: str = "reference_rover", n_samples: int = EXCITATION_SAMPLES,
                      rate_hz: float = 10.0, step_fraction: float = 0.5, dwell_s: float = 3.0) -> dict:
    """The (load, slip) sequence a setpoint policy commands on a generated stream, and its cost.

    The probe wheel on ``soil_name`` (truth x*), the setpoint of the reference rover
    (``excitation``, ``slip_control``; rate limits, guard and band as in :class:`SetpointConfig`)
    stepped at ``rate_hz``. Each sample is taken at the commanded load and at the slip the limb
    commands or, under ``schedule``, :func:`terramech.stream.slip_schedule`'s triangle (0.05-0.5);
    its sinkage is the model's at the truth. The estimate the setpoint reads is the Gaussian at x*
    whose covariance is the default prior's updated with the design's per-sample information of
    the samples so far, (P0^-1 + sum_k M_k)^-1 (the linearised posterior at the truth, as the
    information bound takes it), up to date whenever it is read.

    Returns
    -------
    dict
        ``load_n``, ``slip`` (arrays, n_samples), ``posterior`` (8 x 8, after all samples),
        ``prior`` (8 x 8), ``truth`` (x*), ``step_ms`` (setpoint update per frame), ``design_ms``
        (the design solves at the decision points), ``decision_frames`` (their frame indices),
        ``design`` (the ExcitationDesign),
        ``estimate`` (the final stand-in).
    """
    import time as _time

    import terramech as tm
    from terramech.estimate import DEFAULT_PRIOR_STD, _to_estimation, _true_values
    from terramech.stream import simulate_stream, slip_schedule

    from .excitation import design_for
    from .rover import load_rover
    from .setpoint import ForceSetpoint, SetpointConfig

    rover = load_rover(rover_name)
    wheel = tm.load_wheel("probe_wheel")
    soil = tm.load_soil(soil_name)
    _, truth = simulate_stream(soil, wheel, load_n=np.full(2, 45.0), slip=np.full(2, 0.2), seed=0)
    x = _to_estimation(_true_values(truth))
    radius, width = float(wheel.radius_m), float(wheel.width_m)
    cfg = SetpointConfig(excitation=excitation, slip_control=slip_control, step_fraction=step_fraction,
                         dwell_s=dwell_s, probe_sinkage_limit_m=0.55 * radius)
    design = design_for(wheel, rover)
    from .setpoint import baseline_load

    base = baseline_load(rover, radius, width)
    sp = ForceSetpoint(base, cfg, initial_force_n=base,
                       design=design if excitation.startswith("optimal") else None)
    schedule = slip_schedule(n_samples)
    P0 = np.diag(DEFAULT_PRIOR_STD**2)
    loads, slips, step_ms, design_ms, decided = [], [], [], [], []
    est = _StreamPosterior(design, x, P0, width)
    slip = float(schedule[0]) if slip_control == "schedule" else cfg.slip_baseline
    force = base
    for k in range(n_samples):
        th1 = float(design.entry_angle(x, force, slip))
        z = radius * (1.0 - math.cos(th1)) if math.isfinite(th1) else math.nan
        before = sp.last_design
        if sp._decision_t is None or k / rate_hz - sp._decision_t >= dwell_s - 1e-9:
            est.flush()  # the stand-in's bookkeeping before a decision, outside the timing
        t0 = _time.perf_counter()
        cmd = sp.update(k / rate_hz, probe_sinkage_m=z, estimate=est, load_n=force, slip=slip)
        step_ms.append((_time.perf_counter() - t0) * 1e3)
        if sp.last_design is not before and sp.last_design is not None:
            design_ms.append(sp.last_design.solve_ms)
            decided.append(k)
        # the sample of this frame: the load the limb holds, the slip the drive holds
        loads.append(force)
        slips.append(slip)
        est.add(force, slip)
        force = cmd.force_n
        slip = float(schedule[min(k + 1, n_samples - 1)]) if slip_control == "schedule" else cmd.slip
    return {"load_n": np.array(loads), "slip": np.array(slips), "posterior": est.est_covariance, "prior": P0,
            "truth": x, "step_ms": np.array(step_ms), "design_ms": np.array(design_ms), "design": design,
            "decision_frames": np.array(decided, int),
            "estimate": est}


def policy_bound(loads_n, slips, soil_name: str = EXCITATION_SOIL) -> dict:
    """:func:`terramech.bench.information_bound` (the window estimator's Gauss-Newton posterior at
    the truth, mismatch inflation taken out) of a (load, slip) sequence instead of its fixed schedules.
    """
    from terramech.bench import information_bound

    loads = np.asarray(loads_n, float)
    return information_bound(soil_name, float(np.median(loads)), load_n=loads, slip=np.asarray(slips, float))


def excitation_comparison(slip_control: str = "schedule", *, with_bound: bool = True) -> dict:
    """The fixed +-50 % steps against the optimal policies on one generated stream (:func:`excitation_stream`).

    For each policy: the linearised posterior sd of ln k_eq, the parameters criterion (sum of
    k_eq, n, c, phi variances in tolerance units), the margin's sd (the c-criterion, at the
    reference rover's binding margin), the setpoint's step times and the design solves; with
    ``with_bound`` the information bound of the same sequence through the window estimator
    (:func:`policy_bound`).
    """
    out = {}
    policies = (("fixed", "until_resolved"), ("optimal_parameters", "optimal_until_resolved"),
                ("optimal_margin", "optimal"))
    for name, excitation in policies:
        r = excitation_stream(excitation, slip_control=slip_control)
        design, est, post = r["design"], r["estimate"], r["posterior"]
        q = design.parameter_weights(est)
        g, limit = design.margin_gradient(est)
        row = {"excitation": excitation, "sigma_ln_k_eq": float(math.sqrt(post[0, 0])),
               "parameters_criterion": float(np.dot(q, np.diag(post))), "margin_sd": float(math.sqrt(g @ post @ g)),
               "margin_limit": limit, "load_n": r["load_n"], "slip": r["slip"], "step_ms": r["step_ms"],
               "design_ms": r["design_ms"],
               "between_ms": np.delete(r["step_ms"], r["decision_frames"])}
        if with_bound:
            row["bound"] = policy_bound(r["load_n"], r["slip"])
        out[name] = row
    return out


def format_excitation(slip_control: str = "schedule") -> str:
    """:func:`excitation_comparison` as a Markdown table (step times, design solves, bounds)."""
    rows = excitation_comparison(slip_control)
    lines = [f"Excitation policies on a generated HIT-LSS1 stream ({EXCITATION_SAMPLES} samples at 10 Hz, "
             f"slip: {slip_control}; fixed = +-50 % steps of 3 s). 'sd ln k_eq (design)' is the linearised posterior "
             "from the design's Jacobians; the bound is terramech.bench.information_bound of the same sequence "
             "(the window estimator's posterior at the truth, its mismatch-test inflation taken out).", "",
             "| policy | setpoint step median / p95 / max ms | between decisions p99 / max ms | "
             "design solve median / max ms | sd ln k_eq (design) | k_eq bound (window estimator) | "
             "parameters criterion | margin sd |",
             "|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        st, ds = r["step_ms"], r["design_ms"]
        dtxt = f"{np.median(ds):.1f} / {np.max(ds):.1f}" if ds.size else "-"
        b = r.get("bound")
        btxt = f"{100 * b['sigma_ln_k_eq']:.1f} % (P within 5 %: {b['p_k_eq']:.0%})" if b else "-"
        bt = r["between_ms"]
        lines.append(f"| {name} ({r['excitation']}) | {np.median(st):.4f} / {np.percentile(st, 95):.4f} / "
                     f"{np.max(st):.2f} | {np.percentile(bt, 99):.3f} / {np.max(bt):.2f} | {dtxt} | "
                     f"{100 * r['sigma_ln_k_eq']:.1f} % | {btxt} | "
                     f"{r['parameters_criterion']:.2f} | {r['margin_sd']:.4f} ({r['margin_limit']}) |")
    return "\n".join(lines)


def format_bench(seed: int = 0) -> str:
    """The planner benchmarks as Markdown tables (targets: >= 1e6 queries/s, step <= 1 ms; README, Benchmarks):
    map queries, the controllers' and the setpoint's steps, the excitation policies
    (:func:`format_excitation`, the slip by the schedule and by the limb) and the passability model."""
    import os
    import platform

    from .passability_bench import format_passability_bench

    q = time_queries(seed=seed)
    c = time_controller_step(seed=seed)
    rows = [
        ("map point queries, 1000 x 1000 map, one slope", f"{q['scalar_slope_points_per_s'] / 1e6:.1f} M/s",
         ">= 1 M/s"),
        ("map point queries, a slope per point", f"{q['per_point_slope_points_per_s'] / 1e6:.1f} M/s", ""),
        (f"force MPC step ({c['mpc_solver']}, horizon 20), median / 99th percentile / max",
         f"{c['mpc_step_ms_median']:.3f} / {c['mpc_step_ms_p99']:.3f} / {c['mpc_step_ms_max']:.3f} ms", "<= 1 ms"),
        ("  first MPC step (solver set-up)", f"{c['mpc_step_ms_first']:.3f} ms", ""),
        ("admittance law step, median", f"{c['admittance_step_ms_median']:.4f} ms", ""),
        ("setpoint update (verdict policy, no estimate), median / 95th percentile / max",
         f"{c['setpoint_update_ms_median']:.4f} / {c['setpoint_update_ms_p95']:.4f} / "
         f"{c['setpoint_update_ms_max']:.4f} ms", "<= 1 ms"),
    ]
    lines = [f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
             f"Python {platform.python_version()}", "",
             "| step | result | target |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {t} |" for a, b, t in rows]
    return ("\n".join(lines) + "\n\n" + format_excitation("schedule") + "\n\n" + format_excitation("limb") + "\n\n"
            + format_passability_bench())
