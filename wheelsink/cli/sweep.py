"""``wheelsink sweep``: a study (:mod:`sim.sweep`), many closed-loop runs or generated streams on a
local process pool or a Dask cluster, with its calibration report."""
from __future__ import annotations

import argparse

from ._common import EXIT_FAILED_RUNS, err, require_extra

NAME = "sweep"


def add_parser(sub) -> argparse.ArgumentParser:
    """Add ``sweep`` to the argparse subparsers object ``sub``."""
    w = sub.add_parser(NAME, help="a study: many closed-loop runs or generated streams, with a calibration report",
                       description="Run a study (configs/studies/*.yaml: kind, base scenario or stream, axes, "
                                   "metrics, seed). kind: closed_loop (default) runs each closed loop in its own "
                                   "PyBullet DIRECT client; kind: streams generates probe streams from library "
                                   "soils and estimates them offline. Runs go to a local process pool (default) "
                                   "or a Dask cluster. Rows are appended run by run to OUT/results.csv (a rerun "
                                   "skips finished runs); OUT/report.html has the calibration report (coverage, "
                                   "P(go) reliability) and the plots.")
    w.add_argument("study", nargs="?", metavar="STUDY.yaml", help="study (default: configs/studies/default.yaml)")
    w.add_argument("--out", metavar="DIR", help="output folder (default: out/studies/<study name>)")
    where = w.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N", help="local process pool of N workers (default 2)")
    where.add_argument("--scheduler", metavar="tcp://host:port", help="run on the Dask scheduler at this address")
    where.add_argument("--dask-local", type=int, metavar="N",
                       help="start a Dask LocalCluster of N worker processes on 127.0.0.1")
    w.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="set a scenario path (closed loop, over the study's overrides) or a stream key "
                        "(streams) for every run, e.g. drive.excitation=optimal_until_resolved; repeatable")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")
    return w


def run(args) -> int:
    """Run the study; 0 every run ok, 1 some runs failed (listed), 2 bad input, 130 interrupted
    (the finished rows kept; SIGTERM is taken as SIGINT so the workers are stopped)."""
    import signal
    from pathlib import Path

    from sim.study import parse_setting
    from sim.sweep import StudyError, load_study, open_backend, run_study

    try:
        study = load_study(args.study, dict(parse_setting(t) for t in args.set))
    except StudyError as exc:
        return err(str(exc))
    # a closed loop renders in PyBullet; a stream study only estimates
    require_extra("sim" if study.kind == "closed_loop" else "estimate", NAME)
    if args.scheduler is not None or args.dask_local is not None:
        require_extra("cluster", f"{NAME} --scheduler / --dask-local")
    try:
        backend = open_backend(workers=args.workers, scheduler=args.scheduler, dask_local=args.dask_local)
    except StudyError as exc:
        return err(str(exc))
    out = Path(args.out) if args.out else Path("out") / "studies" / study.name
    try:
        backend.__enter__()  # connects (or starts the cluster) before any run
    except StudyError as exc:
        return err(str(exc))
    try:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            return err(f"{out}: {exc.strerror or exc}")
        print(f"{study.name}: {len(study.runs)} runs on {backend.describe()}", flush=True)

        def terminated(signum, frame):  # kill PID: as Ctrl-C, so the workers are stopped and results kept
            raise KeyboardInterrupt

        previous = signal.signal(signal.SIGTERM, terminated)
        try:
            result = run_study(study, out, backend=backend, progress=not args.no_progress)
        finally:
            signal.signal(signal.SIGTERM, previous)
    except OSError as exc:
        return err(f"{exc.filename or out}: {exc.strerror or exc}")
    finally:
        backend.__exit__(None, None, None)
    print(f"{result.total} runs: {result.skipped} already finished, {result.ran} run in {result.wall_s:.1f} s, "
          f"{result.failed} failed")
    for r in result.rows:
        if r.get("status") != "ok":
            print(f"  run {r.get('index')} ({r.get('run_id')}) failed: {r.get('reason')}")
    print(f"wrote {result.results_csv} and {result.report_html}")
    return EXIT_FAILED_RUNS if result.failed else 0
