"""Speed of the vectorised model against case-by-case scipy ``quad`` + ``brentq``.

Guards the speed budgets (README, Benchmarks): W, DP, T for 100 000 (theta1, s) pairs in <= 50 ms, and the
inverse for 10 000 loads in <= 0.5 s; the same 100 000 forward cases with slips
mixed over the driving and skid branches (s in (-0.9, 0.9)) in <= 50 ms, and again on a grousered
wheel (:data:`GROUSER_WHEEL`, Ding et al. 2011 lug model). Each row gives the best wall-clock
and the best process CPU time of the repeats (CPU time is less sensitive to a loaded machine). The reference
(:mod:`terramech.reference`) is timed on a subset and extrapolated linearly when the full run
would take long; the table says so. Wall-clock numbers depend on the machine and its load (the
table prints the load average); this is not a test.

    python -c "from terramech import bench; print(bench.format_table(bench.run()))"
"""
from __future__ import annotations

import os
import time
from contextlib import contextmanager

import numpy as np

from ._fast import thread_count
from .forces import wheel_forces
from .library import load_soil, load_wheel
from .reference import reference_forces, reference_solve_load
from .solve import solve_load

__all__ = ["run", "format_table", "machine_reference", "run_estimation_bench", "ESTIMATION_STREAMS",
           "information_bound", "information_bound_table", "offline_speed", "offline_speed_table"]

SOIL = "wong2008_dry_sand_lll"
WHEEL = "probe_wheel"
#: Grousered wheel of the grousered-wheel rows: Wang & Han 2016's 85 mm wheel with 16 x 10 mm grousers.
GROUSER_WHEEL = "wang_han2016_lug10"

#: The estimation benchmark's streams: soil -> base load (N) of the probe wheel, stepped +-30 % by
#: :func:`terramech.stream.load_schedule`, slips 0.05-0.5 (the test suite's Monte Carlo runs).
ESTIMATION_STREAMS = {
    "shibly2005_dry_sand": 60.0,
    "wong2008_lete_sand": 150.0,
    "lunar_nominal_ding2015": 60.0,
    "shibly2005_clayey_soil": 150.0,
}


def _best_time(fn, repeats: int) -> tuple[float, object, float]:
    """(best wall s, last result, best process CPU s) over ``repeats`` calls."""
    best, best_cpu, result = np.inf, np.inf, None
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = fn()
        best = min(best, time.perf_counter() - start)
        best_cpu = min(best_cpu, time.process_time() - start_cpu)
    return best, result, best_cpu


def _load_average() -> float:
    """1-minute load average of the machine (NaN where the OS has none): the timings depend on it."""
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return float("nan")


def machine_reference(repeats: int = 5) -> dict:
    """Speed of the machine itself, for reading the wall-clock rows on another machine.

    The best of ``repeats`` timings of two fixed numpy kernels the forward model is made of: the
    exponential of 10^7 doubles (ufunc throughput, single thread) and a 1024 x 1024 matrix
    product (BLAS). On a shared virtual machine both move with the host's load as the model's
    rows do, so the ratio of a row to ``exp_1e7_s`` compares code across machines where the
    milliseconds alone compare machines.

    Returns
    -------
    dict
        exp_1e7_s, matmul_1024_s (best wall-clock, s).
    """
    x = np.linspace(0.0, 1.0, 10_000_000)
    a = np.random.default_rng(0).standard_normal((1024, 1024))
    exp_s = _best_time(lambda: np.exp(x), repeats)[0]
    matmul_s = _best_time(lambda: a @ a, repeats)[0]
    return {"exp_1e7_s": exp_s, "matmul_1024_s": matmul_s}


def _reference(case, subset: int, n: int):
    """The case-by-case reference on the first ``subset`` cases, and its time extrapolated to
    ``n`` cases, s."""
    start = time.perf_counter()
    out = np.array([case(i) for i in range(subset)])
    return out, (time.perf_counter() - start) * n / subset


def run(quick: bool = False, seed: int = 0) -> list[dict]:
    """Time the forward and inverse model against the scipy reference.

    Parameters
    ----------
    quick : bool
        Fewer repeats and smaller reference subsets (for smoke runs); the vectorised cases keep
        their full size.
    seed : int
        Seed of the random cases.

    Returns
    -------
    list of dict
        One row per task: task, cases, time_s, target_s, reference_s, reference_cases_timed,
        reference_extrapolated, speedup, max_rel_diff (vectorised vs reference on the timed subset).
    """
    rng = np.random.default_rng(seed)
    soil, smooth, lugged = load_soil(SOIL), load_wheel(WHEEL), load_wheel(GROUSER_WHEEL)
    repeats = 2 if quick else 5
    rows = []

    n_forward = 100_000
    theta1 = rng.uniform(0.05, np.pi / 2, n_forward)
    threads = thread_count()
    for task, low, wheel, one in (("forward W, DP, T", 0.0, smooth, False),
                                  ("forward W, DP, T, one thread", 0.0, smooth, True),
                                  ("forward W, DP, T, s in (-0.9, 0.9)", -0.9, smooth, False),
                                  ("forward W, DP, T, s in (-0.9, 0.9), grousers", -0.9, lugged, False)):
        if one and threads == 1:
            continue
        radius, width = float(wheel.radius_m), float(wheel.width_m)
        shear = float(wheel.shear_radius_m) if wheel.grousered else None
        slip = rng.uniform(low, 0.9, n_forward)
        load_before = _load_average()
        # the lambdas run at once inside this iteration; the defaults bind this iteration's values
        with _threads(1 if one else threads):
            t_vec, f, cpu = _best_time(
                lambda slip=slip, wheel=wheel: wheel_forces(theta1_rad=theta1, slip=slip, soil=soil, wheel=wheel),
                repeats)
        subset = 100 if quick else 1000
        ref, t_ref = _reference(
            lambda i, slip=slip, radius=radius, width=width, shear=shear: reference_forces(
                theta1[i], slip[i], 0.0, soil, radius, width, shear_radius_m=shear),
            subset, n_forward)
        vec = np.stack([f.load_n[:subset], f.drawbar_pull_n[:subset], f.torque_nm[:subset]], axis=1)
        # DP relative to max(|W|, |DP|) (DP crosses zero; in skid |DP| can pass W); T to max(|T|, R that)
        force = np.maximum(np.abs(ref[:, 0]), np.abs(ref[:, 1]))
        scale = np.stack([force, force, np.maximum(np.abs(ref[:, 2]), radius * force)], axis=1)
        rows.append(_row(task, n_forward, t_vec, 0.05, t_ref, subset, float(np.max(np.abs(vec - ref) / scale)),
                         load=max(load_before, _load_average()), cpu_s=cpu))

    n_inverse = 10_000
    load = rng.uniform(5.0, 60.0, n_inverse)
    for task, low, wheel in (("inverse theta1 from W", 0.0, smooth),
                             ("inverse theta1 from W, s in (-0.9, 0.9)", -0.9, smooth),
                             ("inverse theta1 from W, s in (-0.9, 0.9), grousers", -0.9, lugged)):
        radius, width = float(wheel.radius_m), float(wheel.width_m)
        shear = float(wheel.shear_radius_m) if wheel.grousered else None
        slip = rng.uniform(low, 0.9, n_inverse)
        t_vec, r, cpu = _best_time(
            lambda slip=slip, wheel=wheel: solve_load(load_n=load, slip=slip, soil=soil, wheel=wheel), repeats)
        subset = 10 if quick else 50
        solved = np.flatnonzero(np.asarray(r.ok))[:subset]  # braked loads past the capacity have a status
        ref_theta1, t_ref = _reference(
            lambda i, solved=solved, slip=slip, radius=radius, width=width, shear=shear: reference_solve_load(
                load[solved[i]], slip[solved[i]], 0.0, soil, radius, width, shear_radius_m=shear),
            solved.size, n_inverse)
        rows.append(_row(task, n_inverse, t_vec, 0.5, t_ref, solved.size,
                         float(np.max(np.abs(r.theta1_rad[solved] - ref_theta1) / ref_theta1)), load=_load_average(),
                         cpu_s=cpu))
    machine = machine_reference(repeats)
    for row in rows:
        row.update(machine)
    return rows


def _row(task, cases, time_s, target_s, reference_s, timed, max_rel_diff, load=float("nan"),
         cpu_s=float("nan")) -> dict:
    return {
        "task": task,
        "cases": cases,
        "time_s": time_s,
        "cpu_s": cpu_s,
        "target_s": target_s,
        "reference_s": reference_s,
        "reference_cases_timed": timed,
        "reference_extrapolated": timed < cases,
        "speedup": reference_s / time_s,
        "max_rel_diff": max_rel_diff,
        "load_average": load,
    }


def format_table(rows: list[dict]) -> str:
    """A markdown table of :func:`run`'s rows."""
    lines = [
        f"soil {SOIL}, wheel {WHEEL} (grousers: {GROUSER_WHEEL}); best of several runs; "
        "reference = scipy quad (+ brentq), case by case",
        "",
        f"(wall-clock; {os.cpu_count()} CPUs, the forward model's blocks on {thread_count()} threads "
        "(TERRAMECH_THREADS) but where a row says one; the 1-minute load average of the machine in the last "
        "column)",
        "",
        "| task | cases | vectorised (ms) | CPU (ms) | target (ms) | reference (s) | speed-up | max rel. diff "
        "| load avg |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    machine = rows[0] if rows and "exp_1e7_s" in rows[0] else None
    for row in rows:
        note = (f" (timed {row['reference_cases_timed']}, extrapolated)" if row["reference_extrapolated"] else "")
        lines.append(
            f"| {row['task']} | {row['cases']} | {row['time_s'] * 1e3:.1f} | "
            f"{row.get('cpu_s', float('nan')) * 1e3:.1f} | {row['target_s'] * 1e3:.0f} | "
            f"{row['reference_s']:.1f}{note} | {row['speedup']:.0f}x | {row['max_rel_diff']:.1e} | "
            f"{row.get('load_average', float('nan')):.2f} |"
        )
    if machine is not None:
        lines += ["", f"machine reference (best of the same repeats): numpy exp of 10^7 doubles "
                  f"{machine['exp_1e7_s'] * 1e3:.1f} ms, 1024 x 1024 matrix product "
                  f"{machine['matmul_1024_s'] * 1e3:.1f} ms; "
                  f"forward rows in units of the exp: "
                  + ", ".join(f"{r['time_s'] / machine['exp_1e7_s']:.2f}"
                              for r in rows if r["task"].startswith("forward"))]
    return "\n".join(lines)


@contextmanager
def _threads(n: int):
    """``TERRAMECH_THREADS`` set to ``n`` inside the block (:func:`terramech._fast.thread_count`)."""
    before = os.environ.get("TERRAMECH_THREADS")
    os.environ["TERRAMECH_THREADS"] = str(n)
    try:
        yield
    finally:
        if before is None:
            del os.environ["TERRAMECH_THREADS"]
        else:
            os.environ["TERRAMECH_THREADS"] = before


def _pin_one_cpu() -> str:
    """Pin the process to one CPU where the OS allows it; a description for the table."""
    import os

    try:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    except (AttributeError, OSError):
        return "not pinned"


def _timed(fn):
    """(result, wall s, process CPU s) of one call."""
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def offline_speed(n_compare: int = 2000, n_timed: int = 20_000, target_rows: int = 100_000, window: int = 100,
                  reference_solve_every: int = 1, soil_name: str = "shibly2005_dry_sand", base_load_n: float = 60.0,
                  seed: int = 0, jit: bool | None = None) -> dict:
    """Offline estimation speed (``wheelsink estimate``) and its agreement with the online path.

    The offline path solves once per ``window`` accepted samples (the window estimator also
    solves before a never-solved sample leaves the window); the online path solves every
    ``reference_solve_every`` samples (1: every sample; 5: the closed loop's cadence). Both run
    the whole :func:`terramech.offline.estimate_stream` (Kalman filter, own-rut gate, soil-change
    detector, estimator) on a stream of ``n_compare`` samples like :data:`ESTIMATION_STREAMS` (load steps
    +-30 %, slip triangle 0.05-0.5, 5 % outliers); the agreement is the largest difference of
    the final estimates over the online posterior 1-sigma, per parameter, in estimation
    coordinates (ln k_eq, n, c, phi, ln K, c1, c2, ...). The speed is timed on a stream of
    ``n_timed`` samples and extrapolated linearly to ``target_rows`` when shorter (the window
    solves make the cost per sample constant once the window is full; the re-linearisations of
    the arrival cost grow with the segment, so a short timed stream flatters a long log).
    ``jit``: the offline path's estimator model functions compiled to C (default: as
    :func:`terramech.offline.estimate_stream`, where a C compiler is found); the NLP build and,
    the first time on a machine, the compile (a child process, cached on disk) are reported
    apart as ``build_s`` (wall).

    Returns
    -------
    dict
        rows_per_s (wall), rows_per_s_cpu (process CPU time), online_rows_per_s(_cpu),
        sigma_diff (name -> |offline - online| / online sigma), max_sigma_diff, target_rows,
        target_wall_s, target_cpu_s, timed_rows, extrapolated, pinned, segments (offline, on
        the timed stream), jit, build_s, solves (offline solves on the timed stream).
    """
    from .estimate import SoilPrior, jit_available
    from .offline import estimate_stream
    from .segments import SegmentedEstimator
    from .stream import load_schedule, simulate_stream, slip_schedule

    pinned = _pin_one_cpu()
    soil, wheel = load_soil(soil_name), load_wheel(WHEEL)
    prior = SoilPrior.generic("sand")
    if jit is None:
        jit = jit_available(float(wheel.radius_m), float(wheel.width_m))

    def stream(n, s):
        return simulate_stream(soil, wheel, load_n=load_schedule(n, base_load_n), slip=slip_schedule(n), seed=s)[0]

    samples = stream(n_compare, seed)
    # the NLP of the window size is built once per process: build it before timing either path
    build_start = time.perf_counter()
    estimate_stream(samples[:window + 5], wheel, prior=prior, window=window, solve_every=window, jit=jit)
    build_s = time.perf_counter() - build_start

    def online_path():
        chain = SegmentedEstimator(wheel, prior, window=window, solve_every=reference_solve_every)
        for sample in samples:
            chain.push(sample)
        chain.close(solve_pending=True)
        return chain

    online, on_wall, on_cpu = _timed(online_path)
    offline = estimate_stream(samples, wheel, prior=prior, window=window, solve_every=window, jit=jit)
    on, off = online.segments[-1].estimate, offline.estimate
    sigma = np.sqrt(np.diag(on.est_covariance))
    diff = np.abs(np.asarray(off.est_values) - np.asarray(on.est_values)) / sigma
    timed = samples if n_timed <= n_compare else stream(n_timed, seed + 1)
    timed = timed[:n_timed]
    result, wall, cpu = _timed(lambda: estimate_stream(timed, wheel, prior=prior, window=window, solve_every=window,
                                                       jit=jit))
    scale = target_rows / len(timed)
    return {"rows_per_s": len(timed) / wall, "rows_per_s_cpu": len(timed) / cpu,
            "speedup_cpu": (len(timed) / cpu) / (len(samples) / on_cpu),
            "online_rows_per_s": len(samples) / on_wall, "online_rows_per_s_cpu": len(samples) / on_cpu,
            "reference_solve_every": reference_solve_every, "window": window, "compare_rows": len(samples),
            "sigma_diff": {n: float(d) for n, d in zip(on.names, diff)}, "max_sigma_diff": float(diff.max()),
            "segments_compare": (len(online.segments), len(offline.segments)),
            "timed_rows": len(timed), "target_rows": target_rows, "extrapolated": len(timed) < target_rows,
            "target_wall_s": wall * scale, "target_cpu_s": cpu * scale, "segments": len(result.segments),
            "pinned": pinned, "soil": soil_name, "jit": bool(jit), "build_s": build_s,
            "solves": len(result.history)}


def offline_speed_table(**kwargs) -> str:
    """:func:`offline_speed` as a Markdown table (wall-clock numbers; not a test)."""
    import os
    import platform

    r = offline_speed(**kwargs)
    how = (f"timed on {r['timed_rows']} rows, extrapolated linearly" if r["extrapolated"]
           else f"timed on {r['timed_rows']} rows")
    diffs = ", ".join(f"{n} {v:.3f}" for n, v in r["sigma_diff"].items())
    rows = [
        (f"offline (solve every {r['window']} samples): rows per second, wall / CPU",
         f"{r['rows_per_s']:.0f} / {r['rows_per_s_cpu']:.0f}", ""),
        (f"online (solve every {r['reference_solve_every']}): rows per second, wall / CPU",
         f"{r['online_rows_per_s']:.0f} / {r['online_rows_per_s_cpu']:.0f}", ""),
        (f"{r['target_rows']} rows offline, s, wall / CPU ({how})",
         f"{r['target_wall_s']:.1f} / {r['target_cpu_s']:.1f}", "60"),
        (f"offline - online, max over parameters, posterior sigmas ({r['compare_rows']} rows)",
         f"{r['max_sigma_diff']:.3f}", "0.1"),
        ("offline speed-up over the online path (CPU time)", f"{r['speedup_cpu']:.0f} x", ""),
    ]
    rows.append(("offline solves on the timed rows; model functions" + (" compiled to C" if r["jit"] else " symbolic"),
                 f"{r['solves']}; build {r['build_s']:.1f} s wall", ""))
    lines = [f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs ({r['pinned']}), "
             f"Python {platform.python_version()}; {r['soil']} stream, probe wheel, window {r['window']}; "
             "CPU time is the process's own (the wall time includes other load on the core)", "",
             "| offline estimation | value | target |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    lines += ["", f"per parameter (sigmas): {diffs}; segments online / offline: "
                  f"{r['segments_compare'][0]} / {r['segments_compare'][1]}"]
    return "\n".join(lines)


def run_estimation_bench(seed: int = 0) -> str:
    """Step times of the Kalman filter, the window estimator and the UKF, as a Markdown table.

    The speed budgets (README, Benchmarks): filter update <= 0.2 ms, warm 100-sample window solve <= 20 ms. The
    process is pinned to one CPU where the OS allows it; wall-clock numbers, not a test.
    """
    import os
    import platform

    from .estimate import time_window_solve
    from .filter import time_update
    from .ukf import time_ukf_update

    pinned = _pin_one_cpu()
    f = time_update(seed=seed)
    w = time_window_solve(seed=seed)
    u = time_ukf_update(seed=seed)
    rows = [
        ("Kalman filter: predict + gated update", f"{f['predict_update_us'] / 1e3:.3f}", "0.2"),
        ("Kalman filter: push (checks + filter + record)", f"{f['push_us'] / 1e3:.3f}", ""),
        ("window estimator: warm push, 100-sample window", f"{w['warm_ms']:.1f}", "20"),
        ("  of which IPOPT", f"{w['warm_solve_ms']:.1f} ({w['warm_iterations']:.0f} iterations)", ""),
        ("window estimator: cold first update", f"{w['cold_ms']:.1f}", ""),
        ("window estimator: NLP build (once per window size)", f"{w['build_ms']:.1f}", ""),
        ("UKF (parameters as random-walk states): push", f"{u['update_ms']:.2f}", ""),
    ]
    lines = [f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs ({pinned}), "
             f"Python {platform.python_version()}",
             "dry sand stream, probe wheel; medians", "",
             "| step | ms | target (ms) |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines)


def bound_sd(result) -> tuple[np.ndarray, float]:
    """1-sigmas of an information bound's posterior (a :class:`terramech.SoilEstimate` of a
    noise-free stream at the truth) with the model-mismatch inflation taken out, and that inflation.

    On a noise-free stream the residuals are the model's own smooth structure, which the runs
    test reads as a mismatch; the covariance it inflated is then a statement about the fit, not
    about the information in the stream (:func:`information_bound`).
    """
    inflation = float(result.mismatch.get("inflation", 1.0)) if result.model_mismatch else 1.0
    return np.sqrt(np.clip(np.diag(result.est_covariance), 0.0, None) / inflation), inflation


def information_bound(soil_name: str, base_load_n: float, n_samples: int = 200, *, load_n=None,
                      slip=None) -> dict:
    """The best 1-sigma any estimator can have on the :data:`ESTIMATION_STREAMS` stream of ``soil_name``.

    The window estimator's Gauss-Newton posterior at the truth (a noise-free stream, so the solve
    lands on the truth; the nominal noise model (z 0.3 mm, angles 0.5 deg, forces 2 %) in the
    weights; the default prior spread centred on the truth): prior plus Fisher information, the
    Bayesian (Van Trees) bound in its Gaussian form. With a 1-sigma s on ln k_eq, even an efficient
    estimator lands within 5 % in P(|N(0, s)| <= ln 1.05) of the runs.

    The noise-free stream's residuals are the model's own smooth structure (quadrature, the
    latent angles), not noise: the estimator's runs test reads them as a model mismatch and
    inflates the covariance by its measured excess (x4.6 in variance on the default schedule), a
    statement about a fit, not about the information. The bound takes that inflation back out.

    Parameters
    ----------
    soil_name : str
        Library soil.
    base_load_n : float
        Base load of :func:`terramech.stream.load_schedule`, N (ignored with ``load_n``).
    n_samples : int
        Samples in the stream (the length of ``load_n`` / ``slip`` where given).
    load_n, slip : sequence of float, optional
        The stream's loads (N) and slips instead of :func:`terramech.stream.load_schedule` and
        :func:`terramech.stream.slip_schedule` (an excitation policy's sequence).

    Returns a dict with the 1-sigma of ln k_eq, n, the cohesion coordinate (``sigma_u_c``: the
    estimator's u = asinh(c / 200 Pa)), phi (deg), the sinkage range (m), the probabilities of
    meeting each tolerance (c: max(20 %, 150 Pa), through the coordinate's local scale) and the
    mismatch inflation taken out (``mismatch_inflation``, 1 when none).
    """
    import dataclasses
    import math

    from scipy.stats import norm

    from .coordinates import c_to_coordinate
    from .estimate import (
        PARAMETER_NAMES,
        TOLERANCES,
        MeasurementNoise,
        SoilPrior,
        WindowEstimator,
        _to_estimation,
        _true_values,
    )
    from .stream import StreamNoise, load_schedule, simulate_stream, slip_schedule

    if load_n is not None or slip is not None:
        n_samples = len(load_n) if load_n is not None else len(slip)
    loads = np.asarray(load_n, float) if load_n is not None else load_schedule(n_samples, base_load_n)
    slips = np.asarray(slip, float) if slip is not None else slip_schedule(n_samples)
    if loads.shape != (n_samples,) or slips.shape != (n_samples,):
        raise ValueError(f"load_n and slip must be sequences of one length (got {loads.shape} and {slips.shape})")
    quiet = StreamNoise(sinkage_m=1e-12, angle_rad=1e-12, force_frac=1e-12, slip=1e-12, outlier_frac=0.0)
    samples, truth = simulate_stream(load_soil(soil_name), load_wheel(WHEEL), load_n=loads, slip=slips, seed=0,
                                     noise=quiet)
    nominal = StreamNoise()
    samples = [dataclasses.replace(s, sinkage_std_m=nominal.sinkage_m, theta1_std_rad=nominal.angle_rad,
                                   theta2_std_rad=nominal.angle_rad) for s in samples]
    true = _true_values(truth)
    # the noise held at its nominal level: learned from a noise-free stream it would vanish, and
    # the residuals' serial correlation read from it would be the model's smooth structure
    est = WindowEstimator(truth.wheel, SoilPrior(mean=_to_estimation(true), name="truth"),
                          noise=MeasurementNoise(learn_scale=False, serial_correlation=False))
    for start in range(0, n_samples, 10):
        result = est.update(samples[start:start + 10])
    sd, inflation = bound_sd(result)

    def p_within(name):
        i = PARAMETER_NAMES.index(name)
        tol = TOLERANCES[name](float(true[i]))
        if name == "c":  # c's sigma is on u = asinh(c / c_ref): the band [c - tol, c + tol] mapped to u
            u, lo, hi = (float(c_to_coordinate(float(true[i]) + d)) for d in (0.0, -tol, tol))
            return float(norm.cdf((hi - u) / sd[i]) - norm.cdf((lo - u) / sd[i]))
        half = math.log1p(tol) if name == "k_eq" else tol  # k_eq's sigma is on the log scale
        return float(2.0 * norm.cdf(half / sd[i]) - 1.0)

    z = np.array([s.sinkage_m for s in samples])
    return {"soil": soil_name, "base_load_n": base_load_n, "sigma_ln_k_eq": float(sd[0]), "sigma_n": float(sd[1]),
            "sigma_u_c": float(sd[2]), "sigma_phi_deg": math.degrees(float(sd[3])),
            "mismatch_inflation": inflation,
            "sinkage_range_m": (float(z.min()), float(z.max())),
            "p_k_eq": p_within("k_eq"), "p_n": p_within("n"), "p_c": p_within("c"), "p_phi": p_within("phi")}


def information_bound_table(streams: dict | None = None) -> str:
    """:func:`information_bound` for each of :data:`ESTIMATION_STREAMS`, as a Markdown table."""
    rows = [information_bound(name, load) for name, load in (streams or ESTIMATION_STREAMS).items()]
    lines = ["| soil (base load) | sinkage mm | 1-sigma: ln k_eq / n / c / phi | best share within tolerance: "
             "k_eq / n / c / phi |", "|---|---|---|---|"]
    for r in rows:
        lo, hi = r["sinkage_range_m"]
        lines.append(f"| {r['soil']} ({r['base_load_n']:g} N) | {lo * 1e3:.1f}-{hi * 1e3:.1f} | "
                     f"{100 * r['sigma_ln_k_eq']:.1f} % / {r['sigma_n']:.3f} / {r['sigma_u_c']:.2f} (asinh c/200 Pa) / "
                     f"{r['sigma_phi_deg']:.2f} deg | {r['p_k_eq']:.0%} / {r['p_n']:.0%} / {r['p_c']:.0%} / "
                     f"{r['p_phi']:.0%} |")
    return "\n".join(lines)
