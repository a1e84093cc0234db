"""Running a study: one run in a worker (:func:`execute_run`: a closed loop with the study's image
options applied after rendering, or a generated stream), the results table appended run by run
(:func:`read_results`, :class:`_Table`) and :func:`run_study`, which skips finished runs, shows
progress and keeps every finished row when interrupted. The package overview is :mod:`sim.sweep`.
"""
from __future__ import annotations

import csv
import fnmatch
import math
import os
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .loop import lasting_start, soil_runs
from .study import RunSpec, Study, _canonical, result_columns
from .study_backends import ProcessBackend

__all__ = ["execute_run", "read_results", "latest_rows", "StudyResult", "run_study"]


# -- one run (in the worker) --------------------------------------------------------------------------

_HOOK = threading.local()  # the current run's frame perturbation, per thread


def _install_render_hook():
    """Wrap ProbeScene.render once per process so the run's image options apply post-render."""
    from . import scene as scene_mod

    cls = scene_mod.ProbeScene
    if getattr(cls.render, "_sweep_hook", False):
        return
    original = cls.render

    def render(self):
        frame = original(self)
        fx = getattr(_HOOK, "perturb", None)
        return frame if fx is None else fx(frame)

    render._sweep_hook = True
    render.__doc__ = original.__doc__
    cls.render = render


def _perturbation(image: dict, seed: int):
    noise, gain = float(image.get("noise_std_dn", 0.0)), float(image.get("gain", 1.0))
    if noise == 0.0 and gain == 1.0:
        return None
    rng = np.random.default_rng([seed, 0x1A6E])

    def perturb(frame: np.ndarray) -> np.ndarray:
        out = frame.astype(np.float32)
        if gain != 1.0:
            out *= np.float32(gain)
        if noise > 0.0:
            out += rng.standard_normal(out.shape, dtype=np.float32) * np.float32(noise)
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)

    return perturb


def _cell(v):
    if v is None:
        return None
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def _flatten(summary: dict, frames: dict, scenario: dict | None = None, model=None, estimates: dict | None = None,
             radius_m: float | None = None, truth_by_patch: dict | None = None) -> dict:
    """A closed-loop run's flat metrics: run, vision, per patch (``p<i>.``), the soil-change
    metrics (:func:`_seam_metrics`, with the scenario dict's patch bounds and ``model``, a
    :class:`planner.PassabilityModel`, for the patches' true margins) and, with the run's
    ``estimates`` log, the probe wheel's ``radius_m`` and the true parameters per soil
    (``truth_by_patch``, :attr:`sim.loop.LoopResult.truth_by_patch`), the decision metrics
    (:func:`_decision_metrics`)."""
    run, vision = summary["run"], summary["vision"]
    row = {"frames": run["frames"], "frames_ok": vision["frames_ok"], "simulated_s": run["simulated_s"],
           "segments": run["segments"], "mean_abs_dz_mm": vision["mean_abs_sinkage_err_mm"],
           "max_abs_dz_mm": vision["max_abs_sinkage_err_mm"], "mean_angle_err_deg": vision["mean_angle_err_deg"],
           "max_angle_err_deg": vision["max_angle_err_deg"], "loop_wall_s": run["wall_s"],
           "real_time_factor": run["real_time_factor"]}
    for k in ("physics_s", "render_s", "vision_s", "estimation_s", "planner_s"):
        row[k] = run.get(k)
    run_of = soil_runs([p["name"] for p in summary["patches"]])
    run_of_frame = np.asarray(run_of, int)[np.asarray(frames["patch_index"], int)]
    ok = np.asarray(frames["status"]) == "ok"
    z_true = np.asarray(frames["true_view_sinkage_m"], float)
    for i, p in enumerate(summary["patches"]):
        pre = f"p{i}."
        v = p["vision"]
        sel = (run_of_frame == run_of[i]) & ok & np.isfinite(z_true)
        row.update({pre + "soil": p["name"], pre + "frames": v["frames"], pre + "frames_ok": v["frames_ok"],
                    pre + "true_sinkage_mm": round(float(np.mean(z_true[sel])) * 1e3, 4) if sel.any() else None,
                    pre + "mean_abs_dz_mm": v["mean_abs_sinkage_err_mm"],
                    pre + "max_abs_dz_mm": v["max_abs_sinkage_err_mm"],
                    pre + "mean_angle_err_deg": v["mean_angle_err_deg"],
                    pre + "verdict_estimate": p.get("verdict_estimate"), pre + "verdict_truth": p.get("verdict_truth"),
                    pre + "verdict_match": (int(p.get("verdict_estimate") == p.get("verdict_truth"))
                                            if v["frames"] else None),
                    pre + "p_go": p.get("p_go"), pre + "samples_used": p.get("samples_used")})
        for name, e in p.get("parameters", {}).items():
            est, true = e.get("estimate"), e.get("truth")
            err = None
            if est is not None and true is not None:
                err = (est / true - 1.0) if name == "k_eq" else (est - true)
                err = float(f"{err:.6g}")
            row.update({f"{pre}{name}_est": est, f"{pre}{name}_true": true, f"{pre}{name}_err": err,
                        f"{pre}{name}_covered": e.get("covered"), f"{pre}{name}_identified": e.get("identifiable")})
            if "within_tolerance" in e:
                row[f"{pre}{name}_within_tol"] = e["within_tolerance"]
    if scenario is not None and model is not None:
        row.update(_seam_metrics(summary, frames, scenario, model))
        if estimates is not None and radius_m is not None and truth_by_patch is not None:
            row.update(_decision_metrics(frames, estimates, scenario, model, radius_m, truth_by_patch))
    return {k: _cell(v) for k, v in row.items()}


#: Time from a patch's start within which k_eq is to be within :data:`KEQ_DECISION_TOL` (s; issue 17).
KEQ_DECISION_S = 15.0
#: Relative k_eq tolerance of that check.
KEQ_DECISION_TOL = 0.05


def _patch_index(scenario: dict, x: np.ndarray) -> np.ndarray:
    """Index of the patch under each wheel-centre position (as :meth:`sim.scenario.Scenario.patch_index`)."""
    patches = scenario["soil_bin"]["patches"]
    edges = np.array([float(p["to_m"]) for p in patches])
    return np.minimum(np.searchsorted(edges, x, side="right"), len(patches) - 1)


def _decision_metrics(frames: dict, estimates: dict, scenario: dict, model, radius_m: float,
                      truth_by_patch: dict) -> dict:
    """How soon and how rightly a closed-loop run decided each patch, from its frames and estimates.

    Per patch ``p<i>.`` reached:

    * ``wrong_way_past_contact_frames``: frames whose verdict (:func:`planner.passability.verdict_codes`
      of the frame's P(go)) is the opposite of the patch's true verdict although the wheel centre
      is more than one contact length past the patch's start. The contact length is the frame's
      true R sin(theta1): the front of the contact reaches the new soil that far ahead of the
      centre, so a frame within it still has the old soil under most of the wheel. The first
      patch's start is the run's first position (the probe starts on it).
    * ``decision_travel_m``: travel from the patch's start until the verdict is the true one and
      stays so to the end of the patch; None when it never does (``travel_in_patch_m`` says how far
      the probe got).
    * ``k_eq_err_at_15s``: k_eq / truth - 1 of the last estimate made on the patch within
      :data:`KEQ_DECISION_S` of its first frame; ``k_eq_within_5pct_by_15s``: within
      :data:`KEQ_DECISION_TOL` (None when the patch had no estimate by then).

    Per run: ``wrong_way_past_contact_frames``, their sum.
    """
    from planner.passability import Verdict, verdict_codes
    from terramech import load_soil

    patches = scenario["soil_bin"]["patches"]
    x = np.asarray(frames["x_m"], float)
    t = np.asarray(frames["time_s"], float)
    th1 = np.asarray(frames["true_theta1_rad"], float)
    code = verdict_codes(np.asarray(frames["p_go"], float))
    pidx = _patch_index(scenario, x)
    e_t = np.asarray(estimates.get("time_s", []), float)
    e_x = np.asarray(estimates.get("x_m", []), float)
    e_k = np.asarray(estimates.get("k_eq", []), float)
    e_pidx = _patch_index(scenario, e_x) if e_x.size else np.zeros(0, int)
    out, total = {}, 0
    for i, p in enumerate(patches):
        sel = np.flatnonzero(pidx == i)
        if not sel.size:
            continue
        pre = f"p{i}."
        soil = load_soil(p["soil"])
        truth = Verdict.GO if bool(model.predict(soil, 0.0).go) else Verdict.NO_GO
        start = float(x[sel[0]]) if i == 0 else float(p["from_m"])
        contact = radius_m * np.sin(np.clip(np.nan_to_num(th1[sel]), 0.0, np.pi / 2))
        opposite = Verdict.NO_GO if truth == Verdict.GO else Verdict.GO
        wrong_way = int(np.sum((x[sel] - start > contact) & (code[sel] == opposite)))
        out[pre + "wrong_way_past_contact_frames"] = wrong_way
        total += wrong_way
        out[pre + "travel_in_patch_m"] = round(float(x[sel[-1]]) - start, 5)
        k = lasting_start(code[sel] == truth)
        if k is not None:
            out[pre + "decision_travel_m"] = round(max(float(x[sel[k]]) - start, 0.0), 5)
        k_true = float(truth_by_patch.get(p["soil"], {}).get("k_eq", math.nan))
        by = np.flatnonzero((e_pidx == i) & (e_t <= float(t[sel[0]]) + KEQ_DECISION_S))
        if by.size and math.isfinite(k_true) and k_true > 0:
            err = float(e_k[by[-1]]) / k_true - 1.0
            out[pre + "k_eq_err_at_15s"] = float(f"{err:.6g}")
            out[pre + "k_eq_within_5pct_by_15s"] = abs(err) <= KEQ_DECISION_TOL
    out["wrong_way_past_contact_frames"] = total
    return out


def _seam_metrics(summary: dict, frames: dict, scenario: dict, model) -> dict:
    """Soil-change metrics of a closed-loop run, from its frames and the scenario's patches.

    A frame's patch is the one under the wheel centre (``x_m`` against the patches' ``from_m`` /
    ``to_m``, as :meth:`sim.scenario.Scenario.patch_index`). A seam is the start of a reached patch
    whose soil differs from the one before it. Per patch ``p<i>.``:

    * ``true_margin``: the rover's margin on the true soil (:meth:`planner.PassabilityModel.predict`),
      ``clear_case``: |margin| > 10 %;
    * ``seam_delay_frames``: first frame of the segment that covers most of the patch minus the
      patch's first frame (negative: the segment began before the centre crossed, e.g. as the
      front of the contact reached the new soil); None when that segment is the previous
      patch's (the change was not found), ``seam_found``: a new segment within 10 frames of it;
    * ``travel_to_verdict_m``: travel from the seam until the verdict from the frames' P(go)
      (:func:`planner.passability.verdict_codes`) is the patch's true verdict and stays so to the
      end of the patch; None when it never does (``travel_in_patch_m``: how far the probe got
      into the patch).

    Per run: ``seams`` crossed, ``seams_found`` and ``spurious_segments`` (segments beyond one
    per soil run reached).
    """
    from planner.passability import Verdict, verdict_codes
    from terramech import load_soil

    from .stream_study import CLEAR_MARGIN

    patches = scenario["soil_bin"]["patches"]
    x = np.asarray(frames["x_m"], float)
    seg = np.asarray(frames["segment"], int)
    p_go = np.asarray(frames["p_go"], float)
    pidx = _patch_index(scenario, x)
    code = verdict_codes(p_go)
    out, seams, found, runs_reached = {}, 0, 0, 0
    majority = {}
    for i, p in enumerate(patches):
        sel = np.flatnonzero(pidx == i)
        pre = f"p{i}."
        pred = model.predict(load_soil(p["soil"]), 0.0)
        margin = float(pred.margin)
        out[pre + "true_margin"] = round(margin, 6)
        out[pre + "clear_case"] = abs(margin) > CLEAR_MARGIN
        if not sel.size:
            continue
        segs, counts = np.unique(seg[sel], return_counts=True)
        majority[i] = int(segs[np.argmax(counts)])
        new_soil = i == 0 or p["soil"] != patches[i - 1]["soil"]
        runs_reached += new_soil
        if i == 0 or not new_soil or (i - 1) not in majority:
            continue
        seams += 1
        f0 = int(sel[0])
        if majority[i] == majority[i - 1]:
            out[pre + "seam_found"] = False
        else:
            delay = int(np.flatnonzero(seg == majority[i])[0]) - f0
            out[pre + "seam_delay_frames"] = delay
            out[pre + "seam_found"] = abs(delay) <= 10
            found += out[pre + "seam_found"]
        out[pre + "travel_in_patch_m"] = round(float(x[sel[-1]]) - float(p["from_m"]), 5)
        truth = Verdict.GO if bool(pred.go) else Verdict.NO_GO
        wrong = np.flatnonzero(code[sel] != truth)
        if not wrong.size:
            out[pre + "travel_to_verdict_m"] = 0.0
        elif wrong[-1] + 1 < sel.size:
            out[pre + "travel_to_verdict_m"] = round(float(x[sel[wrong[-1] + 1]] - float(p["from_m"])), 5)
    out.update({"seams": seams, "seams_found": found,
                "spurious_segments": max(0, int(summary["run"]["segments"]) - max(runs_reached, 1))})
    return out


def execute_run(spec: RunSpec) -> dict:
    """Run one closed loop (its own PyBullet client), or one stream (``spec.kind == "streams"``:
    :func:`sim.stream_study.execute_stream_run`), and return its flat metrics.

    An exception inside the run is returned as ``status=failed`` with its one-line reason (the
    run is deterministic: a retry would fail the same way); a dying process is the caller's
    business (see :func:`run_study`).
    """
    import socket

    t0 = time.perf_counter()
    base = {"worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        if spec.kind == "streams":
            from .stream_study import execute_stream_run

            stream = execute_stream_run(spec.scenario, spec.rover, spec.source)
            row = {"status": "ok", "reason": None, **{k: _cell(v) for k, v in stream.items()}}
        else:
            row = _run_closed_loop(spec)
    except Exception as exc:  # noqa: BLE001 - recorded with its reason; the study goes on
        msg = " ".join(f"{type(exc).__name__}: {exc}".split())
        row = {"status": "failed", "reason": msg[:500]}
    row.update(base)
    row["wall_s"] = round(time.perf_counter() - t0, 3)
    return row


def _run_closed_loop(spec: RunSpec) -> dict:
    import cv2

    cv2.setNumThreads(1)
    from planner import PassabilityModel, load_rover

    from .loop import run_loop
    from .scenario import scenario_from_dict

    sc = scenario_from_dict(spec.scenario, source=spec.source)
    _install_render_hook()
    _HOOK.perturb = _perturbation(spec.image, spec.seed)
    try:
        result = run_loop(sc, rover=spec.rover, n_overlays=0)
    finally:
        _HOOK.perturb = None
    model = PassabilityModel(load_rover(spec.rover))
    return {"status": "ok", "reason": None,
            **_flatten(result.summary, result.frames, spec.scenario, model, result.estimates,
                       float(sc.wheel.radius_m), result.truth_by_patch)}


# -- results table --------------------------------------------------------------------------------------

def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(int(v))
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    if isinstance(v, (dict, list, tuple)):
        return _canonical(v)
    return str(v)


def read_results(path) -> list[dict]:
    """All rows of a results CSV (strings; empty cells are ''); [] when there is no file."""
    path = Path(path)
    if not path.is_file() or path.stat().st_size == 0:
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def latest_rows(rows: Iterable[dict]) -> dict[str, dict]:
    """run_id -> its last row (a rerun appends; the last row of a run wins)."""
    out = {}
    for r in rows:
        out[r.get("run_id", "")] = r
    return out


class _Table:
    """The results CSV: appended and flushed row by row; a changed header rewrites it once.

    A row with metric columns the header lacks (a summary that carries a parameter the estimator
    did not have when the study was set up) widens the header, rewriting the file once, unless the
    study's ``metrics`` filter (``keep``, globs) leaves them out.
    """

    def __init__(self, path: Path, columns: list[str], keep: tuple[str, ...] | None = None):
        self.path, self.keep = path, keep
        old_cols = []
        if path.is_file() and path.stat().st_size:
            with open(path, newline="") as fh:
                old_cols = next(csv.reader(fh), [])
        self.columns = list(columns) + [c for c in old_cols if c not in columns]
        self.fh = None
        if old_cols != self.columns:
            self._rewrite()
        self._open()

    def _rewrite(self):
        old = read_results(self.path)
        tmp = self.path.with_suffix(self.path.suffix + ".tmp")
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, self.columns, restval="", extrasaction="ignore")
            w.writeheader()
            w.writerows(old)
        os.replace(tmp, self.path)

    def _open(self):
        self.fh = open(self.path, "a", newline="")
        self.writer = csv.DictWriter(self.fh, self.columns, restval="", extrasaction="ignore")

    def append(self, row: dict):
        new = [k for k in row if k not in self.columns and not k.startswith("param.")
               and (self.keep is None or any(fnmatch.fnmatch(k, m) for m in self.keep))]
        if new:
            self.fh.close()
            tail = [c for c in ("image", "scenario", "stream") if c in self.columns]
            self.columns = [c for c in self.columns if c not in tail] + new + tail
            self._rewrite()
            self._open()
        self.writer.writerow({k: _fmt(v) for k, v in row.items()})
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self):
        self.fh.close()


# -- a study --------------------------------------------------------------------------------------------

@dataclass
class StudyResult:
    """What a study run did: counts, the rows of this study's runs, where the files are."""

    results_csv: Path
    report_html: Path | None
    total: int
    skipped: int
    ran: int
    failed: int
    wall_s: float
    rows: list = field(default_factory=list)
    calibration: str = ""   #: the calibration in plain text (:func:`sim.study_report.calibration_text`)


def run_study(study: Study, out_dir, *, backend=None, progress: bool = True, run_fn: Callable = execute_run,
              report: bool = True, echo: bool = True) -> StudyResult:
    """Run the study's unfinished runs on ``backend`` (an entered backend, or None: a process pool
    of 2 workers); append each run's row to ``out_dir/results.csv`` as it finishes and write
    ``out_dir/report.html``. With ``report`` and ``echo``, the calibration table is printed to
    stdout at the end (coverage, verdicts, P(go) reliability; the closed loop's soil changes).

    Runs already in the table with ``status=ok`` (same run id) are skipped; failed ones are run
    again.
    """
    from tqdm import tqdm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "results.csv"
    finished = {rid for rid, r in latest_rows(read_results(path)).items() if r.get("status") == "ok"}
    todo = [s for s in study.runs if s.run_id not in finished]
    own = backend is None
    if own:
        backend = ProcessBackend(2).__enter__()
    table = _Table(path, result_columns(study), study.metrics)
    failed = 0
    t0 = time.perf_counter()
    bar = tqdm(total=len(study.runs), initial=len(study.runs) - len(todo), unit="run", disable=not progress,
               leave=False, desc=study.name)

    def on_done(spec: RunSpec, row: dict, attempt: int):
        nonlocal failed
        where = {"stream": spec.scenario} if spec.kind == "streams" else {"image": spec.image,
                                                                          "scenario": spec.scenario}
        full = {"run_id": spec.run_id, "index": spec.index, "attempts": attempt, "seed": spec.seed,
                "backend": backend.name, **{f"param.{k}": v for k, v in spec.params.items()},
                **where, "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S"), **row}
        failed += full.get("status") != "ok"
        table.append(full)
        bar.update(1)

    try:
        if todo:
            backend.run(todo, run_fn, on_done)
    finally:
        bar.close()
        table.close()
        if own:
            backend.__exit__(None, None, None)
    wall = time.perf_counter() - t0
    latest = latest_rows(read_results(path))
    rows = [latest[s.run_id] for s in study.runs if s.run_id in latest]
    html, text = None, ""
    if report:
        from .study_report import calibration_text, write_study_report

        html = write_study_report(out / "report.html", study, rows)
        text = calibration_text(rows, study.kind)
        if echo:
            print(text, flush=True)
    return StudyResult(results_csv=path, report_html=html, total=len(study.runs), skipped=len(study.runs) - len(todo),
                       ran=len(todo), failed=sum(r.get("status") != "ok" for r in rows), wall_s=wall, rows=rows,
                       calibration=text)
