"""``wheelsink bench vision``: speed (cold and tracking, one core) and accuracy tables (colour
and grey frames, degraded frames).

Guards the vision targets (README, Benchmarks): tracking <= 2 ms/frame and >= 5x a straight Algorithm 1, cold
>= 100 fps, at camera frames of 1280x960 and 1920x1080; and the accuracy of every method on
the same generated frames.
"""
from __future__ import annotations

import os
import platform
import time
from dataclasses import replace

import numpy as np

__all__ = ["pin_one_core", "rolling_stream", "speed_table", "accuracy_table", "grey_table", "degraded_table",
           "run_vision_bench", "format_table"]


def pin_one_core() -> str:
    """Pin this process to one CPU and OpenCV to one thread; returns a description."""
    import cv2

    cv2.setNumThreads(1)
    try:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    except (AttributeError, OSError):
        return "not pinned (no sched_setaffinity)"


def format_table(header, rows) -> str:
    """A Markdown table with aligned columns."""
    cells = [list(map(str, header))] + [list(map(str, r)) for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    def line(r):
        return "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |"

    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(cells[0]), sep] + [line(r) for r in cells[1:]])


def rolling_stream(n, camera, seed=0, with_truth=False):
    """Frames of a wheel rolling into deepening soil, seen by a fixed ``camera`` (and their
    :class:`wheelsink.synth.FrameTruth` when ``with_truth``)."""
    from . import synth

    rng = np.random.default_rng(seed)
    base = synth.random_scene(rng, sinkage_frac=(0.2, 0.2), tilt_deg=(-6, -6), out_of_contact_prob=0.0,
                              out_of_view_prob=0.0)
    frames, truths = [], []
    for k in range(n):
        s = replace(base, sinkage_px=base.radius_px * (0.1 + 0.25 * k / max(n - 1, 1)),
                    wheel_angle_rad=base.wheel_angle_rad + 0.02 * k, seed=seed * 1000 + k)
        frame, truth = synth.render(s, camera)
        frames.append(frame)
        truths.append(truth)
    return (frames, truths) if with_truth else frames


def _time_per_frame(fn, frames, repeat=1):
    out = []
    for _ in range(repeat):
        for f in frames:
            t0 = time.perf_counter()
            fn(f)
            out.append((time.perf_counter() - t0) * 1e3)
    return np.array(out)


def speed_table(n_frames=40, sizes=((1280, 960), (1920, 1080)), seed=3):
    """Rows: frame size, mode, median ms/frame, frames/s, speed-up over straight Algorithm 1."""
    from . import synth
    from .baselines import Algorithm1Detector
    from .detector import Detector
    from .evaluate import config_for_camera

    rows = []
    for size in sizes:
        cam = synth.oblique_camera((860, 860), size, tilt_deg=20.0)
        frames = rolling_stream(n_frames, cam, seed=seed)
        cfg = config_for_camera(cam, parallel=False)
        det = Detector(cfg)
        ref = Algorithm1Detector(cfg)
        for f in frames[:3]:  # warm caches (remap tables, first Hough)
            det.reset(), det.measure(f), ref.measure(f)
        t_ref = np.median(_time_per_frame(ref.measure, frames))

        t_cold = np.median(_time_per_frame(lambda f, d=det: (d.reset(), d.measure(f)), frames))
        det.reset()
        det.measure(frames[0])
        tracked_flags = []
        t_track = np.median(_time_per_frame(
            lambda f, d=det, out=tracked_flags: out.append(d.measure(f).tracking), frames))
        tracked = sum(tracked_flags) / len(tracked_flags)
        label = f"{size[0]}x{size[1]}"
        for mode, t in (("algorithm 1 (straight)", t_ref), ("cold (full search)", t_cold),
                        (f"tracking ({tracked:.0%} tracked)", t_track)):
            rows.append([label, mode, f"{t:.2f}", f"{1e3 / t:.0f}", f"{t_ref / t:.1f}x"])
    return ["camera frame", "mode", "ms/frame (median)", "frames/s", "vs Algorithm 1"], rows


def accuracy_table(n_frames=200, seed=7, methods=None):
    """Rows of :class:`wheelsink.evaluate.AccuracySummary` per method on one generated set."""
    from . import synth
    from .evaluate import AccuracySummary, evaluate_method, summarise
    from .pipeline import METHODS

    data = synth.make_dataset(n_frames, seed, camera="mixed", out_of_contact_prob=0.08, out_of_view_prob=0.05)
    rows = [summarise(m, evaluate_method(m, data)).row() for m in (methods or METHODS)]
    return AccuracySummary.HEADER, rows


def _grey_row(label, errors) -> list[str]:
    """One row of :func:`grey_table` from per-frame :class:`wheelsink.evaluate.FrameError`."""
    from .evaluate import beyond_limits

    contact = [e for e in errors if e.truth_contact]
    ok = [e for e in contact if e.status == "ok"]
    deep = [e for e in contact if e.truth_sinkage_m >= 0.008]
    within = sum(1 for e in deep if e.status == "ok" and abs(e.sinkage_err_m) <= 0.01 * e.truth_sinkage_m)
    wrong = sum(beyond_limits(e.sinkage_err_m, e.sinkage_std_m, e.entry_err_signed_rad, e.entry_std_rad) for e in ok)
    norm = np.array([e.sinkage_err_m / e.sinkage_std_m for e in ok])
    bulk = norm[np.abs(norm) < 5.0]

    def rms(v):
        return f"{np.sqrt(np.mean(np.square(v))):.2f}" if len(v) else "-"

    mean_dz = f"{1e3 * np.mean([abs(e.sinkage_err_m) for e in ok]):.3f}" if ok else "-"
    return [label, f"{len(ok)}/{len(contact)}", f"{100 * len(ok) / max(len(contact), 1):.0f}", mean_dz,
            f"{within}/{len(deep)}", str(wrong), rms(norm), rms(bulk)]


def grey_table(sets=((7, 200),), method="wtb-wcp"):
    """Rows: the accuracy set (:func:`accuracy_table`) of each (seed, frames) in ``sets`` as grey
    frames (``cv2.cvtColor``, one channel: the mono cue), measured cold: ok / in contact, the
    measured share, mean |dz| (mm), z >= 8 mm within 1 %, the ok rows wrong beyond the gross-error
    limits (:func:`wheelsink.evaluate.beyond_limits`), the RMS of dz / sigma, all and without the
    rows beyond 5 sigma (bulk)."""
    import cv2

    from . import synth
    from .evaluate import evaluate_method

    rows = []
    for seed, n in sets:
        data = synth.make_dataset(n, seed, camera="mixed", out_of_contact_prob=0.08, out_of_view_prob=0.05)
        grey = [(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY), t, c) for f, t, c in data]
        rows.append(_grey_row(f"seed {seed}, {n} frames", evaluate_method(method, grey)))
    return ["set", "ok/contact", "measured %", "mean abs dz mm", "<=1 % (z>=8mm)", "wrong ok", "RMS dz/sigma",
            "RMS dz/sigma (< 5 sigma)"], rows


def degraded_table(n_scenes=8, seed=2, method="wtb-wcp"):
    """Rows of :class:`wheelsink.evaluate.DegradedSummary`: ``n_scenes`` generated scenes, each
    clean and under every degradation of :data:`wheelsink.synth.DEGRADATIONS`: per kind the
    measured share, the ok rows wrong beyond the gross-error limits and the RMS of error / sigma
    (seed 2: not one of the seeds 0 and 1 the plausibility limits and the trouble gains were set
    on)."""
    from . import synth
    from .evaluate import DegradedSummary, evaluate_degraded, summarise_degraded

    data = synth.make_degraded_dataset(n_scenes, seed)
    rows = [s.row() for s in summarise_degraded(evaluate_degraded(data, method))]
    return DegradedSummary.HEADER, rows


def run_vision_bench(frames=40, accuracy_frames=200, seed=7, progress=print, degraded_scenes=None,
                     degraded_seed=2) -> str:
    """The speed, accuracy (colour and grey frames) and degraded-frame tables with the machine
    they ran on, as Markdown; each part is passed to ``progress`` as soon as it is done, and the
    whole text is returned.
    ``degraded_scenes`` defaults to one per 25 accuracy frames, at most 8 (96 frames, about as
    long as the accuracy table), of seed ``degraded_seed``. The accuracy table's RMS error /
    sigma columns are the clean set's beside the degraded table's."""
    if degraded_scenes is None:
        degraded_scenes = max(1, min(8, accuracy_frames // 25))
    pinned = pin_one_core()
    import cv2

    machine = (f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs ({pinned}), "
               f"Python {platform.python_version()}, OpenCV {cv2.__version__}, numpy {np.__version__}")
    parts = [f"# wheelsink bench vision\nmachine: {machine}\n"]
    progress(parts[-1])
    parts.append("## speed, one core\n" + format_table(*speed_table(frames)) + "\n")
    progress(parts[-1])
    parts.append(f"## accuracy on {accuracy_frames} generated frames (seed {seed}; z = 0-45 % of R, "
                 "tilt +-15 deg, noise, blur, JPEG, lighting, shadows, oblique cameras; radius window "
                 "350-400 px)\n" + format_table(*accuracy_table(accuracy_frames, seed)) + "\n")
    progress(parts[-1])
    parts.append("## the same frames in grey (one channel: the mono cue), wtb-wcp cold; wrong ok = off by more "
                 "than max(3 sigma, 0.3 mm) in z or max(3 sigma, 1 deg) in theta1\n"
                 + format_table(*grey_table(((seed, accuracy_frames),))) + "\n")
    progress(parts[-1])
    table = format_table(*degraded_table(degraded_scenes, degraded_seed))
    parts.append(f"## degraded frames: {degraded_scenes} scenes (seed {degraded_seed}, z = 3-45 % of R) under each "
                 "degradation (wheelsink.synth.degrade, full severity); wrong ok = off by more than max(3 sigma, "
                 "0.3 mm) in z or max(3 sigma, 1 deg) in theta1\n" + table + "\n")
    progress(parts[-1])
    return "\n".join(parts)
