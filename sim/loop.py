"""The closed loop: scene -> rendered frame -> the onboard chain -> limb -> scene.

One camera frame per step of the loop. The scene owns the world: it runs ``steps_per_frame``
physics steps under the current normal-force command and the scenario's slip schedule
(terramech forces only), renders the frame, and its limb sensors read W, DP, T and the slip
with seeded noise (2 % and 0.005). The rover's logic is :class:`planner.onboard.OnboardChain`,
the same object a rover runs:

1. :class:`wheelsink.Detector` measures z, theta1, theta2 (tracking mode after the first frame);
2. :class:`terramech.FilteredStream` filters the geometry, :class:`terramech.OwnRutGate` flags
   frames on the probe's own rut, :class:`terramech.segments.SoilChangeDetector` finds soil
   changes (a sequential test on the force innovations) and :class:`terramech.WindowEstimator`
   (restarted from its prior at each change) updates the soil estimate every few samples;
3. :class:`planner.PassabilityModel` gives P(go) from the estimate; :class:`planner.ForceSetpoint`
   the next normal-force command (baseline, sinkage guard, excitation steps while unresolved).

A change of soil under the probe is not told to the estimator: it shows as a load the estimate's
soil does not carry at the measured geometry. Each estimator segment is tagged with the probe's
positions, so the per-patch summary compares a patch's truth with the estimate the chain made
from that patch's samples (:func:`_patch_estimate`): a segment that lay in a patch without
measuring it (the camera lost the soil line there) or ran on into it (the change unseen) carries
the soil before it, so the patch has no estimate of its own and its verdict is UNKNOWN; and a
segment that ran on past a patch is scored there with the estimate it had as it left it, not
with one made on the soils after it. A patch is its stretch of soil (:func:`soil_runs`): one
soil met again after another is scored as a patch of its own, two patches of one soil side by
side as one stretch (each scored with it). A suspect estimate (:func:`planner.passability.suspect_reasons`)
is UNKNOWN there as in the chain.

Decisions (issue 17): frames.csv carries the chain's ``verdict``, ``change_suspect`` (the verdict
is UNKNOWN for a suspected soil change, :class:`planner.onboard.OnboardChain`), ``change_ratio``
(the change statistic over its suspect level) and ``decided``; summary.json lists each segment's
"decided at x" and lasting decision (``decisions``, :func:`planner.onboard.decision_summary`) and,
per patch, the travel from its start to its first decision and to the correct verdict that lasts
to its end (:func:`_patch_decision`).

Frames kept for ``wheelsink measure`` (``save_frames``): every rendered frame, as the detector got
it, goes to ``frame_<k>.png`` (lossless, k the frames.csv row from 0, five digits) and the
detector's config to ``measure.yaml`` in the same folder (:func:`measurement_config_yaml`), so
``wheelsink measure DIR --config DIR/measure.yaml`` measures the same frames with the same
config in the same order from a fresh detector, as the loop's did, and gives the run's rows
(:func:`frames_csv_measurements` reads them back out of frames.csv in measure's units).
"""
from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planner.report import round_json

__all__ = ["LoopResult", "run_loop", "write_outputs", "measurement_config_yaml", "frames_csv_measurements",
           "FRAME_NAME"]

#: File name of saved frame k (sorted by name = in frame order, as ``wheelsink measure`` reads a folder).
FRAME_NAME = "frame_{:05d}.png"

_FORCE_NOISE = 0.02
_SLIP_NOISE = 0.005

#: A soil change found within this many frames past a seam is found in time (the study target; README, Calibration).
SEAM_FRAMES = 10


@dataclass
class LoopResult:
    """Logs of one closed-loop run (plain lists, one entry per frame or per solve).

    ``segments`` holds the chain's :class:`terramech.segments.Segment` records, one per soil
    segment the change detector found.
    """

    frames: dict = field(default_factory=dict)
    estimates: dict = field(default_factory=dict)
    segments: list = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    overlays: list = field(default_factory=list)
    truth_by_patch: dict = field(default_factory=dict)


def _true_parameters(soil, width_m: float) -> dict:
    from terramech.equations import pressure_modulus, sinkage_exponent

    return {"k_eq": float(pressure_modulus(soil, width_m, sinkage_exponent(soil, 0.0))), "n": float(soil.n0),
            "c": float(soil.c), "phi": float(soil.phi_rad), "K": float(soil.K), "c1": float(soil.c1),
            "c2": float(soil.c2), "n1": float(soil.n1)}


def run_loop(scenario=None, *, seed: int | None = None, rover: str = "probe_rover", window: int = 100,
             solve_every: int = 5, assess_every: int = 5, n_overlays: int = 6,
             progress: Callable[[int], None] | None = None, save_frames=None) -> LoopResult:
    """Run the closed loop over the whole scenario.

    Parameters
    ----------
    scenario : Scenario, path or None
        None: the default scenario (``configs/scenarios/default.yaml``).
    seed : int, optional
        Overrides the scenario's seed (sensor noise and soil texture).
    rover : str
        Rover config (``configs/rovers``) the verdicts are for.
    window, solve_every : int
        The estimator's window and how often it solves.
    assess_every : int
        Frames between P(go) evaluations.
    n_overlays : int
        Overlay frames kept for the report.
    progress : callable, optional
        Called with 1 after each frame.
    save_frames : path, optional
        Folder for the raw frames (``frame_00000.png`` ..., :data:`FRAME_NAME`) and the
        measurement config (``measure.yaml``), written as the run goes (module docstring).

    Returns
    -------
    LoopResult

    Raises
    ------
    OSError
        ``save_frames`` cannot be created or written.
    """
    import cv2

    from planner import load_rover
    from planner.onboard import LimbSample, probe_chain
    from wheelsink import Detector
    from wheelsink.overlay import draw_overlay
    from wheelsink.uncertainty import BIAS_SHARE

    from .scene import ProbeScene

    scene = ProbeScene(scenario, seed)
    sc = scene.sc
    rng = np.random.default_rng(sc.seed + 7919)
    wheel = sc.wheel
    vision = scene.vision_config(parallel=False)
    det = Detector(vision)
    frames_dir = None
    if save_frames is not None:
        frames_dir = Path(save_frames)
        frames_dir.mkdir(parents=True, exist_ok=True)
        (frames_dir / "measure.yaml").write_text(measurement_config_yaml(vision))
    # z and theta1 of a frame share one boundary line; its run-constant error share is the one
    # measured on these closed loops (wheelsink.uncertainty.BIAS_SHARE), considered in the posterior.
    # The scene owns the world (physics, render, truth, sensor noise); the chain is the rover's,
    # starting settled under the scene's load
    chain = probe_chain(wheel, load_rover(rover), prior_name=sc.prior, geometry_bias_share=BIAS_SHARE, detector=det,
                        excitation=sc.excitation, step_fraction=sc.load_step_fraction,
                        sinkage_floor_frac=sc.sinkage_floor_frac,
                        initial_force_n=sc.normal_load_n, window=window, solve_every=solve_every,
                        assess_every=assess_every, slip_control=sc.slip_control)
    model, setpoint = chain.model, chain.setpoint
    truth_by_patch = {p.soil_name: _true_parameters(p.soil, float(wheel.width_m)) for p in sc.patches}
    verdict_true = {p.soil_name: model.predict(p.soil, 0.0) for p in sc.patches}

    cols = ("time_s", "x_m", "patch", "patch_index", "status", "true_sinkage_m", "true_view_sinkage_m",
            "true_theta1_rad", "true_theta2_rad", "true_view_theta1_rad", "true_view_theta2_rad", "meas_sinkage_m",
            "meas_theta1_rad", "meas_theta2_rad", "meas_sinkage_std_m",
            "meas_theta1_std_rad", "meas_theta2_std_rad", "meas_sinkage_bias_m", "meas_line_residual_px",
            "filt_sinkage_m", "filt_theta1_rad", "filt_theta2_rad", "filt_sinkage_std_m", "filt_theta1_std_rad",
            "filt_theta2_std_rad", "true_load_n", "load_n", "true_drawbar_pull_n", "drawbar_pull_n",
            "true_torque_nm", "torque_nm", "true_slip", "slip", "own_rut", "accepted", "stale", "setpoint_n",
            "setpoint_mode", "p_go", "verdict", "p_go_true", "segment", "new_segment", "change_suspect",
            "change_ratio", "decided")
    frames = {c: [] for c in cols}
    est_cols = ["time_s", "x_m", "patch", "segment", "samples_used", "solver_status"]
    names = None  # the estimate's parameter names, from the first estimate
    estimates = {c: [] for c in est_cols}
    overlay_frames = set(np.linspace(5, sc.n_frames - 1, n_overlays).astype(int).tolist()) if n_overlays else set()
    overlays = []
    held = {}  # (soil run, segment) -> the estimate the chain held at its last frame there
    run_of = soil_runs([p.soil_name for p in sc.patches])
    split = {"physics_s": 0.0, "render_s": 0.0, "vision_s": 0.0, "estimation_s": 0.0, "planner_s": 0.0}
    force_cmd = setpoint.force_n
    slip_cmd = setpoint.slip  # NaN: the scenario's schedule drives the slip (drive.slip_control)
    wall0 = time.perf_counter()
    interrupted = False
    try:
        for k in range(sc.n_frames):
            t0 = time.perf_counter()
            for _ in range(sc.steps_per_frame):
                scene.step(force_cmd, limb_slip=slip_cmd)
            t1 = time.perf_counter()
            frame = scene.render()
            truth = scene.truth()
            t2 = time.perf_counter()
            if frames_dir is not None and not cv2.imwrite(str(frames_dir / FRAME_NAME.format(k)), frame):
                raise OSError(f"{frames_dir / FRAME_NAME.format(k)}: cannot write the frame")
            # the limb's sensors: seeded noise on the true readings (the world's side)
            limb = LimbSample(
                time_s=truth.time_s,
                load_n=truth.load_n * (1.0 + _FORCE_NOISE * rng.standard_normal()),
                slip=min(max(truth.slip + _SLIP_NOISE * rng.standard_normal(), 0.0), 0.999),
                drawbar_pull_n=truth.drawbar_pull_n + _FORCE_NOISE * abs(truth.drawbar_pull_n) * rng.standard_normal(),
                torque_nm=truth.torque_nm * (1.0 + _FORCE_NOISE * rng.standard_normal()), x_m=truth.x_m)
            step = chain.step(limb, frame=frame)
            m, record, est, cmd = step.measurement, step.record, step.estimate, step.command
            held[(run_of[truth.patch_index], step.segment)] = est
            if step.solved:
                if names is None:
                    names = tuple(est.names)
                    for name in names:
                        for key in (name, name + "_lo", name + "_hi"):
                            estimates[key] = []
                estimates["time_s"].append(truth.time_s)
                estimates["x_m"].append(truth.x_m)
                estimates["patch"].append(truth.patch_name)
                estimates["segment"].append(step.segment)
                estimates["samples_used"].append(est.samples_used)
                estimates["solver_status"].append(est.solver_status)
                for name in names:
                    lo, hi = est.interval(name)
                    estimates[name].append(est.value(name))
                    estimates[name + "_lo"].append(lo)
                    estimates[name + "_hi"].append(hi)
            force_cmd = cmd.force_n
            slip_cmd = cmd.slip
            split["physics_s"] += t1 - t0
            split["render_s"] += t2 - t1
            split["vision_s"] += step.vision_s
            split["estimation_s"] += step.estimation_s
            split["planner_s"] += step.planner_s
            vt = verdict_true[truth.patch_name]
            row = dict(time_s=truth.time_s, x_m=truth.x_m, patch=truth.patch_name, patch_index=truth.patch_index,
                       status=m.status,
                       true_sinkage_m=truth.sinkage_m, true_view_sinkage_m=truth.view_sinkage_m,
                       true_theta1_rad=truth.theta1_rad, true_theta2_rad=truth.theta2_rad,
                       true_view_theta1_rad=truth.entry_angle_rad, true_view_theta2_rad=truth.departure_angle_rad,
                       meas_sinkage_m=m.sinkage_m, meas_theta1_rad=m.entry_angle_rad,
                       meas_theta2_rad=m.departure_angle_rad, meas_sinkage_std_m=m.sinkage_std_m,
                       meas_theta1_std_rad=m.entry_angle_std_rad, meas_theta2_std_rad=m.departure_angle_std_rad,
                       meas_sinkage_bias_m=m.sinkage_bias_m, meas_line_residual_px=m.line_residual_px,
                       filt_sinkage_m=record.sinkage_m, filt_theta1_rad=record.theta1_rad,
                       filt_theta2_rad=record.theta2_rad, filt_sinkage_std_m=record.sinkage_std_m,
                       filt_theta1_std_rad=record.theta1_std_rad, filt_theta2_std_rad=record.theta2_std_rad,
                       true_load_n=truth.load_n, load_n=limb.load_n, true_drawbar_pull_n=truth.drawbar_pull_n,
                       drawbar_pull_n=limb.drawbar_pull_n, true_torque_nm=truth.torque_nm,
                       torque_nm=limb.torque_nm, true_slip=truth.slip, slip=limb.slip, own_rut=step.own_rut,
                       accepted=step.accepted, stale=step.stale, setpoint_n=cmd.force_n, setpoint_mode=cmd.mode,
                       p_go=step.p_go,
                       verdict=step.assessment.verdict.name if step.assessment is not None else "UNKNOWN",
                       p_go_true=1.0 if bool(vt.go) else 0.0, segment=step.segment, new_segment=step.new_segment,
                       change_suspect=step.change_suspect, change_ratio=step.change_ratio, decided=step.decided)
            for c in cols:
                frames[c].append(row[c])
            if k in overlay_frames:
                view = det.mapping.warp(frame)
                ok, png = cv2.imencode(".png", draw_overlay(view, m))
                if ok:
                    overlays.append((f"t = {truth.time_s:.1f} s, {truth.patch_name}: z {m.sinkage_m * 1e3:.2f} mm "
                                     f"(true {truth.view_sinkage_m * 1e3:.2f} mm), {m.status}", png.tobytes()))
            if progress is not None:
                progress(1)
    except KeyboardInterrupt:
        # Ctrl-C keeps what was finished: the frames so far are a shorter run, summarised and
        # written like a whole one (a row half appended when the signal came is dropped)
        interrupted = True
        for log in (frames, estimates):
            n = min((len(v) for v in log.values()), default=0)
            for v in log.values():
                del v[n:]
        if frames_dir is not None:  # a frame saved for a row that was dropped goes with it
            (frames_dir / FRAME_NAME.format(len(frames["time_s"]))).unlink(missing_ok=True)
    finally:
        scene.close()
        det.close()
    chain.close(solve_pending=False)
    if names is None:  # no estimate in the whole run: the columns of the prior's parameters
        from terramech.estimate import PARAMETER_NAMES

        for name in PARAMETER_NAMES:
            for key in (name, name + "_lo", name + "_hi"):
                estimates[key] = []
    segments = chain.segments
    wall = time.perf_counter() - wall0
    result = LoopResult(frames=frames, estimates=estimates, segments=segments, overlays=overlays,
                        truth_by_patch=truth_by_patch)
    result.summary = _summary(sc, frames, segments, truth_by_patch, verdict_true, model, wall, split, rover, held,
                              chain.decisions)
    result.summary["run"]["interrupted"] = interrupted
    return result


def _plain(v):
    """YAML-safe copy: numpy scalars and arrays as Python floats / lists (exact: float64 -> float)."""
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def measurement_config_yaml(config) -> str:
    """The YAML of a :class:`wheelsink.config.Config` built from a dict (its ``raw``), loadable by
    :func:`wheelsink.config.load_config` to the same config: floats are written by their repr,
    which reads back to the same double."""
    import yaml

    head = ("# measurement config of a wheelsink simulate run (the simulator's camera: closed-form\n"
            "# homography, rim radius window): wheelsink measure FRAMES_DIR --config this file\n")
    return head + yaml.safe_dump(_plain(config.raw), sort_keys=False)


#: frames.csv measurement columns (SI) -> wheelsink measure's CSV columns (mm, deg), and the factor.
_MEASURE_COLUMNS = {"meas_sinkage_m": ("sinkage_mm", 1e3), "meas_theta1_rad": ("entry_angle_deg", math.degrees(1.0)),
                    "meas_theta2_rad": ("departure_angle_deg", math.degrees(1.0)),
                    "meas_sinkage_std_m": ("sinkage_std_mm", 1e3),
                    "meas_theta1_std_rad": ("entry_angle_std_deg", math.degrees(1.0)),
                    "meas_theta2_std_rad": ("departure_angle_std_deg", math.degrees(1.0)),
                    "meas_line_residual_px": ("line_residual_px", 1.0)}


def frames_csv_measurements(path) -> dict:
    """The measurement columns of a ``frames.csv`` in ``wheelsink measure``'s names and units.

    Returns ``{"status": [...], "sinkage_mm": array, ...}`` (NaN where empty), one entry per
    row, for comparison with a measure CSV of the run's saved frames. frames.csv holds every
    double exactly (:func:`planner.report.csv_cell`); measure's CSV rounds to 4 decimals of mm and 3 of degrees and px.
    """
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = {"status": [r["status"] for r in rows]}
    for src, (dst, f) in _MEASURE_COLUMNS.items():
        out[dst] = np.array([float(r[src]) * f if r[src] not in ("", "nan") else math.nan for r in rows])
    return out


def _vision_stats(frames: dict, sel: np.ndarray) -> dict:
    """Vision against what the frame shows: the soil line visible on the wheel face (its sinkage by
    eq. 16 and its angles), not the terramech contact, which it leaves when the wheel rises out of
    a deeper rut of its own (the rear then shows the old rut floor)."""
    status = np.asarray(frames["status"])[sel]
    ok = (status == "ok") & np.isfinite(np.asarray(frames["true_view_sinkage_m"], float)[sel])

    def err(meas, true):
        return (np.asarray(frames[meas], float) - np.asarray(frames[true], float))[sel][ok]

    dz = err("meas_sinkage_m", "true_view_sinkage_m")
    d1 = err("meas_theta1_rad", "true_view_theta1_rad")
    d2 = err("meas_theta2_rad", "true_view_theta2_rad")
    ang = np.degrees(np.abs(np.concatenate([d1, d2])))

    def r(v, nd=3):
        return round(float(v), nd) if np.size(v) else None

    return {"frames": int(sel.sum()), "frames_ok": int(ok.sum()),
            "mean_abs_sinkage_err_mm": r(np.mean(np.abs(dz)) * 1e3) if dz.size else None,
            "max_abs_sinkage_err_mm": r(np.max(np.abs(dz)) * 1e3) if dz.size else None,
            "mean_angle_err_deg": r(np.mean(ang)) if ang.size else None,
            "max_angle_err_deg": r(np.max(ang)) if ang.size else None}


def soil_runs(names) -> list[int]:
    """For each patch (soil names in bin order), the index of the first patch of its run of
    consecutive patches of one soil: two such patches are one stretch of soil with no seam between
    them, scored as one (a soil met again after another one is a patch of its own)."""
    out = []
    for i, name in enumerate(names):
        out.append(out[i - 1] if i and names[i - 1] == name else i)
    return out


def _patch_estimate(sel: np.ndarray, seg_of: np.ndarray, accepted: np.ndarray, held: dict, run: int,
                    segments: list) -> tuple:
    """The chain's estimate of one patch: (segment, estimate, samples taken on the patch, note).

    The patch's segment is the one whose estimator took most samples on it among those whose
    samples came mostly from it (a segment that ran on from the patch before, its change unseen,
    is that patch's). Its estimate is the segment's own (for a closed segment the one from
    before the change) where the segment ends on the patch or within
    :data:`SEAM_FRAMES` frames past it (a change found in time), else the
    estimate the chain held at the segment's last frame on the patch (a segment that ran on into
    the next soils: its later estimates are theirs). None, with the reason, where no segment's
    samples came mostly from the patch.
    """
    taken = {int(k): int(np.sum(sel & accepted & (seg_of == k))) for k in np.unique(seg_of[sel])}
    home = {k: n for k, n in taken.items() if n > 0 and 2 * n > int(np.sum(accepted & (seg_of == k)))}
    if not home:
        best = max(taken, key=lambda k: (taken[k], k)) if taken else None
        what = f"segment {best}'s estimator took {taken[best]} of its samples here" if best is not None else ""
        return best, None, taken.get(best, 0), ("no estimate of this patch of its own: no segment's samples "
                                                 f"came mostly from it ({what})")
    seg = max(home, key=lambda k: (home[k], k))
    frames_of = np.flatnonzero(seg_of == seg)
    last_here = int(np.flatnonzero(sel & (seg_of == seg))[-1])
    if int(frames_of[-1]) - last_here <= SEAM_FRAMES:
        return seg, segments[seg].estimate, home[seg], ""
    return seg, held.get((run, seg)), home[seg], "the segment ran on past the patch: its estimate as it left it"


def lasting_start(ok) -> int | None:
    """Index of the first entry of ``ok`` from which every entry to the end is true (a verdict
    that is right and stays so); None when the last one is false or ``ok`` is empty."""
    ok = np.asarray(ok, bool)
    bad = np.flatnonzero(~ok)
    if not ok.size or (bad.size and bad[-1] == ok.size - 1):
        return None
    return int(bad[-1]) + 1 if bad.size else 0


def _patch_decision(frames: dict, sel: np.ndarray, truth: str, from_m: float, decisions) -> dict:
    """When the chain's verdict on one patch was right (issue 17): ``decided_at_m`` (travel from
    the patch's start, ``from_m``, or the run's first position where the run starts inside the
    patch, to the first ``decided`` event on it, None: none) with its ``decided_verdict``, and
    ``correct_lasting_from_m`` (travel to the first frame from which the verdict is ``truth`` on
    every frame to the patch's end; None: not by its end)."""
    rows = np.flatnonzero(sel)
    x = np.asarray(frames["x_m"], float)
    if rows.size:
        from_m = max(from_m, float(x[rows[0]]))
    k = lasting_start(np.asarray(frames["verdict"])[rows] == truth)
    first = [e for e in decisions if e.kind == "decided" and rows[0] <= e.frame <= rows[-1]] if rows.size else []
    return {"decided_at_m": round_json(first[0].x_m - from_m) if first else None,
            "decided_verdict": first[0].verdict if first else None,
            "correct_lasting_from_m": round_json(float(x[rows[k]]) - from_m) if k is not None else None}


def _summary(sc, frames, segments, truth_by_patch, verdict_true, model, wall, split, rover, held,
             decisions=()) -> dict:
    from planner.onboard import MIN_ASSESS_SAMPLES, decision_summary
    from planner.passability import Verdict
    from terramech.estimate import TOLERANCES, within_tolerance

    run_of = soil_runs([p.soil_name for p in sc.patches])
    # by the patch's stretch of soil, not its soil's name: a soil met twice in a run is two patches
    run_of_frame = np.asarray(run_of, int)[np.asarray(frames["patch_index"], int)]
    x = np.asarray(frames["x_m"], float)
    seg_of = np.asarray(frames["segment"])
    accepted = np.asarray(frames["accepted"], dtype=bool)
    patches = []
    for i, p in enumerate(sc.patches):
        sel = run_of_frame == run_of[i]
        info = {"name": p.soil_name, "from_m": p.from_m, "to_m": p.to_m, "vision": _vision_stats(frames, sel)}
        est, note = None, "no estimate for this patch"
        if sel.any():
            seg, est, taken, why = _patch_estimate(sel, seg_of, accepted, held, run_of[i], segments)
            info["segment"] = seg
            info["segment_frames_on_patch"] = int(np.sum(sel & (seg_of == seg)))
            info["samples_from_patch"] = taken
            note = why
            if est is not None and taken < MIN_ASSESS_SAMPLES:
                est, note = None, (f"no estimate of this patch: segment {seg}'s estimator took {taken} of its "
                                   f"samples here (needs {MIN_ASSESS_SAMPLES})")
        vt = verdict_true[p.soil_name]
        info["verdict_truth"] = "GO" if bool(vt.go) else "NO_GO"
        info["true_binding"] = ("traction", "sinkage", "torque")[int(vt.binding)]
        info.update(_patch_decision(frames, sel, info["verdict_truth"], sc.patches[run_of[i]].from_m, decisions))
        if note:
            info["note"] = note
        if est is None:
            info["verdict_estimate"] = "UNKNOWN"
        else:
            a = model.assess(est, 0.0)  # a suspect estimate: UNKNOWN, P(go) NaN (planner.passability)
            info["verdict_estimate"] = Verdict(a.verdict).name
            if math.isfinite(a.p_go):
                info["p_go"] = round(float(a.p_go), 4)
            info["estimate_reasons"] = list(a.reasons)
            params = {}
            true = truth_by_patch[p.soil_name]
            for name in (n for n in est.names if n in true):  # n1 where the estimator has it
                f = math.degrees(1.0) if name == "phi" else 1.0
                lo, hi = est.interval(name)
                entry = {"truth": round_json(true[name] * f), "estimate": round_json(est.value(name) * f),
                         "interval_2sigma": [round_json(lo * f), round_json(hi * f)],
                         "identifiable": bool(est.identifiable[est.names.index(name)]),
                         "covered": bool(lo <= true[name] <= hi)}
                if name in TOLERANCES:
                    entry["within_tolerance"] = within_tolerance(name, est.value(name), true[name])
                params[name if name != "phi" else "phi_deg"] = entry
            info["parameters"] = params
            info["samples_used"] = int(est.samples_used)
            info["solver_status"] = est.solver_status
        patches.append(info)
    done = len(frames["time_s"])
    simulated = done / sc.camera_rate_hz
    run = {"scenario": str(sc.source), "seed": sc.seed, "rover": rover, "frames": done,
           "frames_planned": sc.n_frames,
           "simulated_s": round(simulated, 3), "wall_s": round(wall, 2),
           "real_time_factor": round(simulated / wall, 3) if wall > 0 else None,
           "segments": len(segments),
           **{k: round(v, 2) for k, v in split.items()}}
    return {"run": run, "vision": _vision_stats(frames, np.ones(len(x), dtype=bool)), "patches": patches,
            "decisions": decision_summary(decisions)}


def write_outputs(result: LoopResult, out_dir) -> dict:
    """Write ``frames.csv``, ``estimates.csv``, ``summary.json``, ``overlays/*.png`` and
    ``report.html`` into ``out_dir``; returns the paths."""
    from planner.report import write_report

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from planner.report import write_columns_csv

    paths = {name: write_columns_csv(out / name, table)
             for name, table in (("frames.csv", result.frames), ("estimates.csv", result.estimates))}
    (out / "summary.json").write_text(json.dumps(result.summary, indent=2))
    paths["summary.json"] = out / "summary.json"
    ov = out / "overlays"
    ov.mkdir(exist_ok=True)
    for i, (_, png) in enumerate(result.overlays):
        (ov / f"overlay_{i:02d}.png").write_bytes(png)
    frames = {k: np.asarray(v) if k in ("patch", "status", "setpoint_mode", "verdict") else np.asarray(v, dtype=float)
              for k, v in result.frames.items()}
    estimates = {k: np.asarray(v) if k in ("patch", "solver_status") else np.asarray(v, dtype=float)
                 for k, v in result.estimates.items()}
    frames_plot = dict(frames)
    for key in ("sinkage_m", "theta1_rad", "theta2_rad"):
        frames_plot["true_" + key] = frames["true_view_" + key]
    paths["report.html"] = write_report(out / "report.html", title="wheelsink closed loop: probe wheel in the soil bin",
                                        frames=frames_plot, estimates=estimates, summary=result.summary,
                                        truth_by_patch=result.truth_by_patch, overlays=result.overlays)
    return paths


