"""The closed loop: scene -> rendered frame -> wheelsink -> Kalman filter -> soil estimate ->
passability + force setpoint -> limb -> scene.

One camera frame per step of the loop:

1. the scene runs ``steps_per_frame`` physics steps under the current normal-force command and
   the scenario's slip schedule (terramech forces only), then renders the frame;
2. :class:`wheelsink.Detector` measures z, theta1, theta2 (tracking mode after the first frame);
3. the limb's sensors read W, DP, T and the slip with seeded noise (2 % and 0.005);
4. :class:`terramech.FilteredStream` filters the geometry; :class:`terramech.WindowEstimator`
   updates the soil estimate every few samples;
5. :class:`planner.PassabilityModel` gives P(go) from the estimate; :class:`planner.ForceSetpoint`
   the next normal-force command (baseline, sinkage guard, excitation steps while unresolved).

A change of soil under the probe is not told to the estimator: it shows as a jump of the
geometry the load does not explain, which the Kalman filter answers with a re-initialisation;
the estimator then restarts from its prior. Each estimator segment is tagged with the probe's
positions, so the per-patch summary compares a patch's truth with the segment that lay in it.
"""
from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = ["LoopResult", "run_loop", "write_outputs", "SoilChangeDetector"]

_FORCE_NOISE = 0.02
_SLIP_NOISE = 0.005


@dataclass
class LoopResult:
    """Logs of one closed-loop run (plain lists, one entry per frame or per solve)."""

    frames: dict = field(default_factory=dict)
    estimates: dict = field(default_factory=dict)
    segments: list = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    overlays: list = field(default_factory=list)
    truth_by_patch: dict = field(default_factory=dict)


class SoilChangeDetector:
    """Flags a change of soil under the probe from the load the current estimate predicts.

    At the measured (theta1, theta2, slip) the estimate's soil must carry the measured load. Its
    relative miss ``W_meas / W_pred - 1`` stays within a few per cent inside one soil (2 % load
    noise, the theta1 noise propagated through dW/dtheta1, the estimate's own error) and jumps
    by tens of per cent where the soil changes. ``run`` consecutive frames beyond
    ``max(rel_threshold, k_sigma x the theta1-propagated spread)`` make a change. The frames
    are tested against the estimate of the run's first frame (:attr:`reference`), not the
    latest one, which already starts to follow the new soil.

    Parameters
    ----------
    wheel : terramech.Wheel
    rel_threshold : float
        Smallest relative load miss that counts, -.
    k_sigma : float
        ... and at least this many sigmas of the miss from the entry angle's noise.
    run : int
        Consecutive frames needed.
    min_samples : int
        Samples the estimate must have used before it is trusted for this test.
    """

    def __init__(self, wheel, *, rel_threshold=0.15, k_sigma=4.0, run=6, min_samples=30):
        self.wheel, self.rel_threshold, self.k_sigma = wheel, rel_threshold, k_sigma
        self.run, self.min_samples = run, min_samples
        self._count = 0
        self._soil_of = (None, None)
        self.reference = None  #: the estimate the current run of misses is tested against

    def update(self, estimate, record) -> bool:
        """True when this record completes a run of frames the estimate's soil does not explain."""
        import terramech as tm

        if self._count == 0:
            self.reference = estimate
        estimate = self.reference
        if estimate is None or not estimate.success or estimate.samples_used < self.min_samples:
            self._count = 0
            return False
        th1, th2 = record.raw_theta1_rad, record.raw_theta2_rad
        s1 = record.raw_theta1_std_rad
        W, slip = record.load_n, record.slip
        # raw values, not the filter's verdict: its gate also rejects the frames of load ramps,
        # and a run of six frames is this test's own guard against single outliers
        if not (record.status == "ok" and all(map(math.isfinite, (th1, th2, s1, W, slip))) and W > 0
                and 0.0 < th1 < math.pi / 2 and 0.0 <= th2 <= math.pi / 2 and 0.0 <= slip < 1.0):
            return False  # nothing to test on this frame; the run is neither broken nor extended
        if self._soil_of[0] is not estimate:
            self._soil_of = (estimate, estimate.to_soil())
        th = np.array([th1, max(th1 - s1, 1e-3), min(th1 + s1, math.pi / 2)])
        try:
            w = tm.wheel_forces(theta1_rad=th, slip=slip, soil=self._soil_of[1], wheel=self.wheel,
                                theta2_rad=min(th2, th1)).load_n
        except ValueError:
            return False
        if not np.all(np.isfinite(w)) or w[0] <= 0:
            return False
        miss = W / w[0] - 1.0
        spread = 0.5 * abs(w[2] - w[1]) / w[0]
        if abs(miss) > max(self.rel_threshold, self.k_sigma * math.hypot(spread, 0.02)):
            self._count += 1
        else:
            self._count = 0
        if self._count >= self.run:
            self._count = 0
            return True
        return False


def _true_parameters(soil, width_m: float) -> dict:
    from terramech.equations import pressure_modulus, sinkage_exponent

    return {"k_eq": float(pressure_modulus(soil, width_m, sinkage_exponent(soil, 0.0))), "n": float(soil.n0),
            "c": float(soil.c), "phi": float(soil.phi_rad), "K": float(soil.K), "c1": float(soil.c1),
            "c2": float(soil.c2)}


def run_loop(scenario=None, *, seed: int | None = None, rover: str = "probe_rover", window: int = 100,
             solve_every: int = 5, assess_every: int = 5, n_overlays: int = 6,
             progress: Callable[[int], None] | None = None) -> LoopResult:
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

    Returns
    -------
    LoopResult
    """
    import cv2

    from planner import ForceSetpoint, PassabilityModel, SetpointConfig, load_rover
    from terramech import FilteredStream, OwnRutGate, ProbeSample, SoilPrior, WindowEstimator
    from terramech.estimate import MeasurementNoise
    from wheelsink import Detector
    from wheelsink.overlay import draw_overlay

    from .scene import ProbeScene

    scene = ProbeScene(scenario, seed)
    sc = scene.sc
    rng = np.random.default_rng(sc.seed + 7919)
    wheel = sc.wheel
    det = Detector(scene.vision_config(parallel=False))
    stream = FilteredStream(keep=False)
    noise = MeasurementNoise(fuse_sinkage=False)  # z and theta1 of a frame share one boundary line

    def new_estimator():
        return WindowEstimator(wheel, SoilPrior.generic("sand"), window=window, solve_every=solve_every, noise=noise)

    estimator = new_estimator()
    rover_cfg = load_rover(rover)
    model = PassabilityModel(rover_cfg)
    # the probe's own sinkage limit: 55 % of its radius (theta1 about 63 deg), inside the
    # model's range and the camera's view of the rim
    setpoint = ForceSetpoint.for_rover(rover_cfg, float(wheel.radius_m), float(wheel.width_m),
                                       SetpointConfig(probe_sinkage_limit_m=0.55 * float(wheel.radius_m),
                                                      excitation=sc.excitation, step_fraction=sc.load_step_fraction),
                                       initial_force_n=sc.normal_load_n)  # the scene starts settled under it
    truth_by_patch = {p.soil_name: _true_parameters(p.soil, float(wheel.width_m)) for p in sc.patches}
    verdict_true = {p.soil_name: model.predict(p.soil, 0.0) for p in sc.patches}

    cols = ("time_s", "x_m", "patch", "status", "true_sinkage_m", "true_view_sinkage_m", "true_theta1_rad",
            "true_theta2_rad", "true_view_theta1_rad", "true_view_theta2_rad", "meas_sinkage_m", "meas_theta1_rad", "meas_theta2_rad", "meas_sinkage_std_m",
            "meas_theta1_std_rad", "meas_theta2_std_rad", "meas_line_residual_px",
            "filt_sinkage_m", "filt_theta1_rad", "filt_theta2_rad", "filt_sinkage_std_m", "filt_theta1_std_rad",
            "filt_theta2_std_rad", "true_load_n", "load_n", "true_drawbar_pull_n", "drawbar_pull_n",
            "true_torque_nm", "torque_nm", "true_slip", "slip", "own_rut", "setpoint_n", "setpoint_mode", "p_go",
            "p_go_true", "segment")
    frames = {c: [] for c in cols}
    est_cols = ["time_s", "x_m", "patch", "segment", "samples_used", "solver_status"]
    for name in ("k_eq", "n", "c", "phi", "K", "c1", "c2"):
        est_cols += [name, name + "_lo", name + "_hi"]
    estimates = {c: [] for c in est_cols}
    segments = [{"index": 0, "start_time_s": 0.0, "x_m": [], "estimate": None}]
    overlay_frames = set(np.linspace(5, sc.n_frames - 1, n_overlays).astype(int).tolist()) if n_overlays else set()
    overlays = []
    split = {"physics_s": 0.0, "render_s": 0.0, "vision_s": 0.0, "estimation_s": 0.0, "planner_s": 0.0}
    force_cmd = setpoint.force_n
    last_est = assessment = None
    p_go = math.nan
    change = SoilChangeDetector(wheel)
    rut_gate = OwnRutGate(float(wheel.radius_m))
    wall0 = time.perf_counter()
    try:
        for k in range(sc.n_frames):
            t0 = time.perf_counter()
            for _ in range(sc.steps_per_frame):
                scene.step(force_cmd)
            t1 = time.perf_counter()
            frame = scene.render()
            truth = scene.truth()
            t2 = time.perf_counter()
            m = det.measure(frame)
            t3 = time.perf_counter()
            sample = ProbeSample(
                time_s=truth.time_s, sinkage_m=m.sinkage_m, theta1_rad=m.entry_angle_rad,
                theta2_rad=m.departure_angle_rad,
                load_n=truth.load_n * (1.0 + _FORCE_NOISE * rng.standard_normal()),
                slip=min(max(truth.slip + _SLIP_NOISE * rng.standard_normal(), 0.0), 0.999),
                drawbar_pull_n=truth.drawbar_pull_n + _FORCE_NOISE * abs(truth.drawbar_pull_n) * rng.standard_normal(),
                torque_nm=truth.torque_nm * (1.0 + _FORCE_NOISE * rng.standard_normal()),
                sinkage_std_m=m.sinkage_std_m, theta1_std_rad=m.entry_angle_std_rad,
                theta2_std_rad=m.departure_angle_std_rad, status=m.status, x_m=truth.x_m)
            record = stream.push(sample)
            # a frame whose rear contact is on the deeper rut of a heavier pass measures that rut,
            # not the soil under the present load: the filter tracks it, the estimator skips it
            own_rut = rut_gate.push(record)
            if not own_rut and change.update(last_est, record):
                # the load the estimate predicts at the measured geometry has stopped matching the
                # load cell: the soil changed under the probe; estimate it afresh. The old soil's
                # estimate is the one from before the first frame that did not fit.
                segments[-1]["estimate"] = change.reference
                segments.append({"index": len(segments), "start_time_s": truth.time_s, "x_m": [], "estimate": None})
                estimator = new_estimator()
                last_est = None
            # the estimator takes the raw measurement: it has its own robust loss and gate, and
            # the filter's gate also drops the frames of fast load changes, the informative ones
            est = estimator.push(replace(sample, status="own_rut") if own_rut else sample)
            segments[-1]["x_m"].append(truth.x_m)
            t4 = time.perf_counter()
            if est is not last_est and est.samples_used:
                last_est = est
                estimates["time_s"].append(truth.time_s)
                estimates["x_m"].append(truth.x_m)
                estimates["patch"].append(truth.patch_name)
                estimates["segment"].append(len(segments) - 1)
                estimates["samples_used"].append(est.samples_used)
                estimates["solver_status"].append(est.solver_status)
                for name in ("k_eq", "n", "c", "phi", "K", "c1", "c2"):
                    lo, hi = est.interval(name)
                    estimates[name].append(est.value(name))
                    estimates[name + "_lo"].append(lo)
                    estimates[name + "_hi"].append(hi)
            # the latest assessment stands until the next one: the setpoint's excitation decision
            # must not flip between the frames that have one and those that do not
            if last_est is not None and last_est.samples_used >= 20 and k % assess_every == 0:
                assessment = model.assess(last_est, 0.0)
                p_go = float(assessment.p_go)
            elif last_est is None:
                assessment, p_go = None, math.nan
            # the visible boundary sits on the rut behind the wheel, so the image's z reads low;
            # the entry angle gives the sinkage below the undisturbed soil ahead. The guard acts
            # on this frame's own angle where it has one: on the filter's, which ran on upwards
            # after each load drop, it cut the load again (a 20-45 N cycle on the DLR simulant)
            th1 = record.frame_theta1_rad
            probe_sinkage = float(wheel.radius_m) * (1.0 - math.cos(th1)) if math.isfinite(th1) else math.nan
            cmd = setpoint.update(truth.time_s, probe_sinkage_m=probe_sinkage,
                                  estimate=last_est if last_est is not None and last_est.samples_used >= 20 else None,
                                  assessment=assessment, load_n=sample.load_n)
            force_cmd = cmd.force_n
            t5 = time.perf_counter()
            split["physics_s"] += t1 - t0
            split["render_s"] += t2 - t1
            split["vision_s"] += t3 - t2
            split["estimation_s"] += t4 - t3
            split["planner_s"] += t5 - t4
            vt = verdict_true[truth.patch_name]
            row = dict(time_s=truth.time_s, x_m=truth.x_m, patch=truth.patch_name, status=m.status,
                       true_sinkage_m=truth.sinkage_m, true_view_sinkage_m=truth.view_sinkage_m,
                       true_theta1_rad=truth.theta1_rad, true_theta2_rad=truth.theta2_rad,
                       true_view_theta1_rad=truth.entry_angle_rad, true_view_theta2_rad=truth.departure_angle_rad,
                       meas_sinkage_m=m.sinkage_m, meas_theta1_rad=m.entry_angle_rad,
                       meas_theta2_rad=m.departure_angle_rad, meas_sinkage_std_m=m.sinkage_std_m,
                       meas_theta1_std_rad=m.entry_angle_std_rad, meas_theta2_std_rad=m.departure_angle_std_rad,
                       meas_line_residual_px=m.line_residual_px,
                       filt_sinkage_m=record.sinkage_m, filt_theta1_rad=record.theta1_rad,
                       filt_theta2_rad=record.theta2_rad, filt_sinkage_std_m=record.sinkage_std_m,
                       filt_theta1_std_rad=record.theta1_std_rad, filt_theta2_std_rad=record.theta2_std_rad,
                       true_load_n=truth.load_n, load_n=sample.load_n, true_drawbar_pull_n=truth.drawbar_pull_n,
                       drawbar_pull_n=sample.drawbar_pull_n, true_torque_nm=truth.torque_nm,
                       torque_nm=sample.torque_nm, true_slip=truth.slip, slip=sample.slip, own_rut=own_rut, setpoint_n=cmd.force_n,
                       setpoint_mode=cmd.mode, p_go=p_go, p_go_true=1.0 if bool(vt.go) else 0.0,
                       segment=len(segments) - 1)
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
    finally:
        scene.close()
        det.close()
    segments[-1]["estimate"] = last_est
    wall = time.perf_counter() - wall0
    result = LoopResult(frames=frames, estimates=estimates, segments=segments, overlays=overlays,
                        truth_by_patch=truth_by_patch)
    result.summary = _summary(sc, frames, segments, truth_by_patch, verdict_true, model, wall, split, rover)
    return result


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


def _summary(sc, frames, segments, truth_by_patch, verdict_true, model, wall, split, rover) -> dict:
    from planner.passability import Verdict
    from terramech.estimate import TOLERANCES, within_tolerance

    patch_of = np.asarray(frames["patch"])
    x = np.asarray(frames["x_m"], float)
    seg_of = np.asarray(frames["segment"])
    patches = []
    for p in sc.patches:
        sel = patch_of == p.soil_name
        info = {"name": p.soil_name, "from_m": p.from_m, "to_m": p.to_m, "vision": _vision_stats(frames, sel)}
        # the segment that spent most frames on this patch, and its last estimate
        segs, counts = np.unique(seg_of[sel], return_counts=True) if sel.any() else (np.array([]), np.array([]))
        est = None
        if segs.size:
            seg = int(segs[np.argmax(counts)])
            est = segments[seg]["estimate"]
            info["segment"] = seg
            info["segment_frames_on_patch"] = int(counts.max())
        vt = verdict_true[p.soil_name]
        info["verdict_truth"] = "GO" if bool(vt.go) else "NO_GO"
        info["true_binding"] = ("traction", "sinkage", "torque")[int(vt.binding)]
        if est is None:
            info["verdict_estimate"] = "UNKNOWN"
            info["note"] = "no estimate for this patch"
        else:
            a = model.assess(est, 0.0)
            info["verdict_estimate"] = Verdict(a.verdict).name
            info["p_go"] = round(float(a.p_go), 4)
            info["estimate_reasons"] = list(a.reasons)
            params = {}
            true = truth_by_patch[p.soil_name]
            for name in ("k_eq", "n", "c", "phi", "K", "c1", "c2"):
                f = math.degrees(1.0) if name == "phi" else 1.0
                lo, hi = est.interval(name)
                entry = {"truth": _round(true[name] * f), "estimate": _round(est.value(name) * f),
                         "interval_2sigma": [_round(lo * f), _round(hi * f)],
                         "identifiable": bool(est.identifiable[est.names.index(name)]),
                         "covered": bool(lo <= true[name] <= hi)}
                if name in TOLERANCES:
                    entry["within_tolerance"] = within_tolerance(name, est.value(name), true[name])
                params[name if name != "phi" else "phi_deg"] = entry
            info["parameters"] = params
            info["samples_used"] = int(est.samples_used)
            info["solver_status"] = est.solver_status
        patches.append(info)
    simulated = sc.n_frames / sc.camera_rate_hz
    run = {"scenario": str(sc.source), "seed": sc.seed, "rover": rover, "frames": sc.n_frames,
           "simulated_s": round(simulated, 3), "wall_s": round(wall, 2),
           "real_time_factor": round(simulated / wall, 3) if wall > 0 else None,
           "segments": len(segments),
           **{k: round(v, 2) for k, v in split.items()}}
    return {"run": run, "vision": _vision_stats(frames, np.ones(len(x), dtype=bool)), "patches": patches}


def _round(v, nd=6):
    v = float(v)
    if not math.isfinite(v):
        return None
    return float(f"{v:.{nd}g}")


def write_outputs(result: LoopResult, out_dir) -> dict:
    """Write ``frames.csv``, ``estimates.csv``, ``summary.json``, ``overlays/*.png`` and
    ``report.html`` into ``out_dir``; returns the paths."""
    from .report import write_report

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, table in (("frames.csv", result.frames), ("estimates.csv", result.estimates)):
        keys = list(table)
        with open(out / name, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(keys)
            for row in zip(*(table[k] for k in keys)):
                w.writerow([_fmt(v) for v in row])
        paths[name] = out / name
    (out / "summary.json").write_text(json.dumps(result.summary, indent=2))
    paths["summary.json"] = out / "summary.json"
    ov = out / "overlays"
    ov.mkdir(exist_ok=True)
    for i, (_, png) in enumerate(result.overlays):
        (ov / f"overlay_{i:02d}.png").write_bytes(png)
    frames = {k: np.asarray(v) if k in ("patch", "status", "setpoint_mode") else np.asarray(v, dtype=float)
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


def _fmt(v):
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.6g}"
    return v
