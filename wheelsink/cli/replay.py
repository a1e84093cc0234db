"""``wheelsink replay``: the onboard chain on a recorded session (a thin layer over
:func:`planner.replay.replay_session`).

Exit codes: 0 replayed; 2 bad input (session, config, force log, option or an ``--out`` that
names an input: one line ``wheelsink: error: ...`` on stderr, nothing written); 130 interrupted
(Ctrl-C or SIGTERM: the outputs hold the frames done, and a line says where it stopped).
"""
from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from ._common import err, require_extra

__all__ = ["NAME", "add_parser", "run"]

NAME = "replay"

_OUTPUTS = ("frames.csv", "estimates.csv", "summary.json", "report.html", "results.mcap")


def add_parser(sub) -> argparse.ArgumentParser:
    """Add ``replay`` to the subparsers ``sub``; returns its parser."""
    p = sub.add_parser(NAME, help="the onboard chain on a recorded session (ROS bag, MCAP, or frames + force log)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Run the onboard chain (vision -> Kalman filter -> soil segments and estimates -> "
                                   "passability -> force setpoint) on a recorded session: a ROS 1 .bag, a ROS 2 bag "
                                   "folder (sqlite3 or mcap), a .mcap file, or a folder of frames with --forces. "
                                   "Topics, frames, axes and the chain's settings: the config's replay: section "
                                   "(planner.replay).",
                       epilog="outputs (--out DIR): frames.csv, estimates.csv, summary.json, report.html and "
                              "results.mcap (ROS 2 messages:\n  measurements, filtered geometry, estimates with "
                              "covariance, decision events, setpoint, nav_msgs/OccupancyGrid, grid_map_msgs/GridMap).\n"
                              "exit codes: 0 replayed; 2 bad input; 130 interrupted (outputs hold the frames done).")
    p.add_argument("session", metavar="SESSION", help="a .bag or .mcap file, a ROS 2 bag folder, or a folder of frames")
    p.add_argument("--config", required=True, metavar="CFG.yaml",
                   help="measurement config with a replay: section (topics, axes, chain settings)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--forces", metavar="FORCES.csv", help="force / slip log of a folder of frames (frame or time_s, "
                                                          "load_n, slip, optional drawbar_pull_n, torque_nm, x_m)")
    p.add_argument("--max-frames", type=int, metavar="N", help="stop after N frames")
    p.add_argument("--no-report", action="store_true", help="no report.html")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _terminated(signum, frame):  # kill PID: stop as Ctrl-C does, outputs kept
    raise KeyboardInterrupt


def run(args) -> int:
    """Run ``wheelsink replay`` with parsed ``args``; returns the exit code."""
    require_extra("estimate", NAME)
    require_extra("ros", NAME)
    from planner.errors import PlannerError
    from planner.replay import ReplayError, replay_session

    from ..config import ConfigError
    from ..io import InputError

    if args.max_frames is not None and args.max_frames < 1:
        return err(f"--max-frames {args.max_frames}: expected a positive number of frames")
    out = Path(args.out)
    inputs = {Path(p).resolve() for p in (args.session, args.config, args.forces) if p}
    for t in (out, *(out / name for name in _OUTPUTS)):
        if t.resolve() in inputs:
            return err(f"--out {args.out}: {t} is an input; choose another folder (no command overwrites its input)")
    if out.exists() and not out.is_dir():
        return err(f"--out {args.out}: exists and is not a folder")
    previous = signal.signal(signal.SIGTERM, _terminated)
    try:
        summary = replay_session(args.session, args.config, out, forces=args.forces,
                                 progress=not args.no_progress, report=not args.no_report,
                                 max_frames=args.max_frames)
    except (ReplayError, ConfigError, InputError, PlannerError) as exc:
        return err(str(exc))
    except KeyboardInterrupt:  # the stream itself ends cleanly on it; this is loading or the final writes
        print("wheelsink: interrupted outside the frame stream (loading the session or writing the outputs)",
              file=sys.stderr)
        return 130
    except OSError as exc:
        return err(f"{exc.filename or args.out}: {exc.strerror or exc}")
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(f"{args.session}: {summary.line()}")
    if summary.stopped_at:
        print(f"wheelsink: {summary.stopped_at}", file=sys.stderr)
    print(f"wrote {', '.join(str(p) for p in summary.paths.values())}")
    return 130 if summary.interrupted else 0
