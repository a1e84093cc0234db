"""The ``wheelsink`` command: a thin layer over the library.

Heavy imports (OpenCV, casadi, pybullet) happen inside the subcommands that need them, so
``wheelsink --help`` and ``wheelsink measure`` start quickly.
"""
from __future__ import annotations

import argparse
import sys

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="wheelsink", description=(
        "Probe-wheel sinkage from a monocular camera (WTB-WCP), for rover passability."))
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    m = sub.add_parser("measure", help="measure sinkage and contact angles in frames",
                       description="Measure wheel sinkage z, entry angle theta1 and departure angle "
                                   "theta2 in each frame; one CSV row per frame.")
    m.add_argument("inputs", nargs="*", metavar="INPUT", help="image files, folders of images, videos")
    m.add_argument("--camera", type=int, metavar="N", help="read from camera N instead of files")
    m.add_argument("--config", metavar="CFG.yaml", help="measurement config (default: configs/default.yaml)")
    m.add_argument("--out", required=True, metavar="results.csv", help="output CSV")
    m.add_argument("--overlay", metavar="DIR", help="write an overlay image per frame into DIR")
    m.add_argument("--method", default="wtb-wcp", help="wtb-wcp (default), vse, rim-intensity, algorithm1")
    m.add_argument("--no-progress", action="store_true", help="no progress bar")

    c = sub.add_parser("calibrate", help="homography from a ChArUco board image",
                       description="Detect a ChArUco board lying in the wheel plane and write the "
                                   "camera -> wheel-plane homography as a config YAML block.")
    c.add_argument("image", metavar="IMAGE")
    c.add_argument("--board", required=True, metavar="BOARD.yaml", help="board description (configs/boards/)")
    c.add_argument("--out", required=True, metavar="H.yaml", help="output YAML (camera.homography block)")
    c.add_argument("--view-size", nargs=2, type=int, metavar=("W", "H"), help="wheel-plane view size in px")

    e = sub.add_parser("estimate", help="soil parameters from a recorded probe stream",
                       description="Kalman-filter a recorded probe stream (measurements CSV of "
                                   "`wheelsink measure` joined with the limb's force / slip CSV) and "
                                   "estimate the identifiable soil parameters with their intervals. "
                                   "Force CSV columns: frame or time_s, load_n, slip, optional "
                                   "drawbar_pull_n, torque_nm, x_m (carriage position; SI units).")
    e.add_argument("log", metavar="LOG.csv", help="measurements CSV (or one CSV with both parts)")
    e.add_argument("--forces", metavar="FORCES.csv", help="force / slip CSV, joined on frame or time_s")
    e.add_argument("--wheel", default="probe_wheel", help="probe wheel: library name or YAML (default probe_wheel)")
    e.add_argument("--prior", default="sand",
                   help="prior: 'sand' or 'clay' (generic), or a soil library name / YAML to centre it on")
    e.add_argument("--window", type=int, default=100, help="samples in the estimation window (default 100)")
    e.add_argument("--solve-every", type=int, default=5, help="solve every N accepted samples (default 5)")
    e.add_argument("--rate-hz", type=float, default=10.0, help="frame rate when the logs have no time_s")
    e.add_argument("--out", metavar="DIR", help="write estimate.json, history.csv and convergence.png here")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")

    from planner.cli_commands import add_assess_parser, add_passability_parser

    add_passability_parser(sub)
    add_assess_parser(sub)

    b = sub.add_parser("bench", help="benchmarks (printed tables)",
                       description="vision: speed (cold / tracking, one core) and accuracy of every "
                                   "method on generated frames; terramech: the wheel-soil model's speed; "
                                   "estimate: Kalman filter, window estimator and UKF step times; "
                                   "planner: map queries per second and the force controller's step; "
                                   "sim: the closed loop's real-time factor and its split.")
    b.add_argument("what", choices=["vision", "terramech", "estimate", "planner", "sim"], help="what to benchmark")
    b.add_argument("--frames", type=int, default=40, help="frames per timing case")
    b.add_argument("--accuracy-frames", type=int, default=200, help="frames in the accuracy set")
    b.add_argument("--seed", type=int, default=7)

    s = sub.add_parser("simulate", help="closed-loop PyBullet run of the probe (the main job; writes out/)",
                       description="Run the probe wheel through the scenario's soil bin in PyBullet: rendered "
                                   "frames -> wheelsink -> Kalman filter -> soil estimate -> passability and "
                                   "force setpoint -> limb. Writes report.html, frames.csv, estimates.csv, "
                                   "summary.json and overlays/ into --out.")
    s.add_argument("scenario", nargs="?", metavar="SCENARIO.yaml",
                   help="scenario (default: the embedded configs/scenarios/default.yaml)")
    s.add_argument("--out", default="out", metavar="DIR")
    s.add_argument("--seed", type=int, help="override the scenario's seed")
    s.add_argument("--rover", default="probe_rover", help="rover config the verdicts are for (configs/rovers)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")

    w = sub.add_parser("sweep", help="a study: many closed-loop runs over soils, loads, slips, camera noise",
                       description="Run a study (configs/studies/*.yaml: base scenario, axes, metrics, seed): "
                                   "each run is a closed loop in its own PyBullet DIRECT client, on a local "
                                   "process pool (default) or a Dask cluster. Rows are appended run by run to "
                                   "OUT/results.csv (a rerun skips finished runs); OUT/report.html has the plots.")
    w.add_argument("study", nargs="?", metavar="STUDY.yaml", help="study (default: configs/studies/default.yaml)")
    w.add_argument("--out", metavar="DIR", help="output folder (default: out/studies/<study name>)")
    where = w.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N", help="local process pool of N workers (default 2)")
    where.add_argument("--scheduler", metavar="tcp://host:port", help="run on the Dask scheduler at this address")
    where.add_argument("--dask-local", type=int, metavar="N",
                       help="start a Dask LocalCluster of N worker processes on 127.0.0.1")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")

    d = sub.add_parser("demo", help="vision only: measure a built-in set of generated frames (writes out/demo)")
    d.add_argument("--out", default="out", metavar="DIR")
    d.add_argument("--frames", type=int, default=60)
    d.add_argument("--seed", type=int, default=1)
    return p


def _err(msg: str) -> int:
    print(f"wheelsink: error: {msg}", file=sys.stderr)
    return 2


def _measure(args) -> int:
    from .config import ConfigError, load_config
    from .io import InputError
    from .pipeline import METHODS, measure_stream

    if args.method not in METHODS:
        return _err(f"--method: expected one of {', '.join(METHODS)}, got {args.method!r}")
    if not args.inputs and args.camera is None:
        return _err("give at least one INPUT or --camera N")
    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        return _err(str(exc))
    try:
        summary = measure_stream(args.inputs, cfg, args.out, overlay_dir=args.overlay,
                                 method=args.method, camera=args.camera,
                                 progress=not args.no_progress)
    except InputError as exc:
        return _err(str(exc))
    except OSError as exc:
        return _err(f"{exc.filename or args.out}: {exc.strerror or exc}")
    print(f"{args.out}: {summary.line()}")
    return 130 if summary.interrupted else 0


def _calibrate(args) -> int:
    from .board import calibrate_file

    try:
        cal = calibrate_file(args.image, args.board, args.out,
                             view_size_px=tuple(args.view_size) if args.view_size else None)
    except ValueError as exc:
        return _err(str(exc))
    print(f"{args.out}: homography from {cal.n_corners} corners, reprojection RMS "
          f"{cal.reprojection_rms_px:.3f} px")
    return 0


def _estimate(args) -> int:
    import json
    import math
    from pathlib import Path

    from terramech import SoilConfigError, TerramechError, load_soil, load_wheel
    from terramech.estimate import MeasurementNoise, SoilPrior
    from terramech.offline import estimate_stream, format_estimate, plot_convergence
    from terramech.probe_log import ProbeLogError, read_probe_log

    try:
        samples = read_probe_log(args.log, args.forces, rate_hz=args.rate_hz)
        wheel = load_wheel(args.wheel)
        if args.prior in ("sand", "clay"):
            prior = SoilPrior.generic(args.prior)
        else:
            prior = SoilPrior.from_soil(load_soil(args.prior), wheel.width_m)
    except (ProbeLogError, SoilConfigError, TerramechError) as exc:
        return _err(str(exc))
    if args.window < 1 or args.solve_every < 1:
        return _err("--window and --solve-every: expected positive integers")
    if not samples:
        return _err(f"{args.log}: no rows")
    from tqdm import tqdm

    # z and theta1 of one frame come from the same circle and line: their errors are correlated,
    # so the estimator must not average them as independent
    noise = MeasurementNoise(fuse_sinkage=False)
    with tqdm(total=len(samples), unit="sample", disable=args.no_progress, leave=False) as bar:
        result = estimate_stream(samples, wheel, prior=prior, window=args.window, solve_every=args.solve_every,
                                 noise=noise, progress=bar.update)
    counts = ", ".join(f"{k} {v}" for k, v in sorted(result.filter_counts.items()))
    print(f"{args.log}: {result.samples} samples; Kalman filter: {counts}")
    print(format_estimate(result.estimate))
    if args.out:
        out = Path(args.out)
        try:
            out.mkdir(parents=True, exist_ok=True)
            (out / "estimate.json").write_text(json.dumps(result.estimate.as_dict(), indent=2))
            with open(out / "history.csv", "w") as fh:
                names = result.estimate.names
                fh.write("time_s," + ",".join(f"{n},{n}_lo,{n}_hi" for n in names) + "\n")
                for t, est in zip(result.times_s, result.history):
                    cells = []
                    for n in names:
                        f = math.degrees(1.0) if n == "phi" else 1.0
                        lo, hi = est.interval(n)
                        cells += [f"{est.value(n) * f:.6g}", f"{lo * f:.6g}", f"{hi * f:.6g}"]
                    fh.write(f"{t:.4f}," + ",".join(cells) + "\n")
            plot_convergence(result, out / "convergence.png")
        except OSError as exc:
            return _err(f"{exc.filename or args.out}: {exc.strerror or exc}")
        print(f"wrote {out / 'estimate.json'}, {out / 'history.csv'}, {out / 'convergence.png'} (phi in degrees)")
    return 0


def _bench(args) -> int:
    if args.what == "sim":
        from sim.bench import run_bench

        print(run_bench())
        return 0
    if args.what == "planner":
        from planner.bench import format_bench

        print(format_bench())
        return 0
    if args.what == "estimate":
        from terramech.bench import information_bound_table, run_estimation_bench

        print(run_estimation_bench())
        print("\nInformation bound on issue 4's streams (200 samples; the Gauss-Newton posterior at the "
              "truth):\nno estimator does better than these on average\n")
        print(information_bound_table())
        return 0
    if args.what == "terramech":
        from terramech import bench

        print(bench.format_table(bench.run()))
        return 0
    from .bench import run_vision_bench

    run_vision_bench(frames=args.frames, accuracy_frames=args.accuracy_frames, seed=args.seed)
    return 0


def _simulate(args) -> int:
    from pathlib import Path

    from planner import PlannerError, load_rover
    from sim.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
        load_rover(args.rover)
    except (ScenarioError, PlannerError) as exc:
        return _err(str(exc))
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return _err(f"{args.out}: {exc.strerror or exc}")
    from tqdm import tqdm

    from sim.loop import run_loop, write_outputs

    with tqdm(total=scenario.n_frames, unit="frame", disable=args.no_progress, leave=False) as bar:
        result = run_loop(scenario, seed=args.seed, rover=args.rover, progress=bar.update)
    paths = write_outputs(result, out)
    run = result.summary["run"]
    print(f"{run['frames']} frames, {run['simulated_s']} s simulated in {run['wall_s']} s "
          f"(real-time factor {run['real_time_factor']})")
    for p in result.summary["patches"]:
        v = p["vision"]
        print(f"  {p['name']}: verdict {p.get('verdict_estimate')} (true parameters: {p.get('verdict_truth')}), "
              f"vision mean |dz| {v.get('mean_abs_sinkage_err_mm')} mm on {v.get('frames_ok')}/{v.get('frames')} frames")
    print(f"wrote {paths['report.html']} and the logs in {out}")
    return 0


def _sweep(args) -> int:
    from pathlib import Path

    from sim.sweep import StudyError, load_study, open_backend, run_study

    try:
        study = load_study(args.study)
        backend = open_backend(workers=args.workers, scheduler=args.scheduler, dask_local=args.dask_local)
    except StudyError as exc:
        return _err(str(exc))
    out = Path(args.out) if args.out else Path("out") / "studies" / study.name
    try:
        backend.__enter__()  # connects (or starts the cluster) before any run
    except StudyError as exc:
        return _err(str(exc))
    try:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            return _err(f"{out}: {exc.strerror or exc}")
        print(f"{study.name}: {len(study.runs)} runs on {backend.describe()}", flush=True)
        result = run_study(study, out, backend=backend, progress=not args.no_progress)
    except OSError as exc:
        return _err(f"{exc.filename or out}: {exc.strerror or exc}")
    finally:
        backend.__exit__(None, None, None)
    print(f"{result.total} runs: {result.skipped} already finished, {result.ran} run in {result.wall_s:.1f} s, "
          f"{result.failed} failed")
    for r in result.rows:
        if r.get("status") != "ok":
            print(f"  run {r.get('index')} ({r.get('run_id')}) failed: {r.get('reason')}")
    print(f"wrote {result.results_csv} and {result.report_html}")
    return 1 if result.failed else 0


def _demo(args) -> int:
    from .demo import run_demo

    return run_demo(args.out, n_frames=args.frames, seed=args.seed)


def main(argv=None) -> int:
    """Entry point; returns the exit code (0 ok, 2 bad arguments or config, 130 interrupted; sweep: 1 when a
    run failed)."""
    args = _parser().parse_args(argv)
    if hasattr(args, "func"):  # the planner's commands bring their own handler
        return args.func(args)
    handler = {"measure": _measure, "calibrate": _calibrate, "estimate": _estimate, "simulate": _simulate,
               "bench": _bench, "sweep": _sweep, "demo": _demo}[args.command]
    return handler(args)


if __name__ == "__main__":
    sys.exit(main())
