"""Study files: loading, expanding and validating a study YAML (``configs/studies/*.yaml``) into
its runs, and the columns of its results table. Everything is checked before any run starts;
errors are one line naming the study file and the key or axis (:class:`StudyError`). The package
overview is :mod:`sim.sweep`.
"""
from __future__ import annotations

import copy
import fnmatch
import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from configs import config_path
from configs.schema import check_keys, check_number

__all__ = ["StudyError", "Axis", "RunSpec", "Study", "load_study", "study_from_dict", "default_study_path",
           "run_id_of", "result_columns", "metric_columns", "IMAGE_OPTIONS", "TIMING_COLUMNS", "IDENTITY_COLUMNS",
           "PARAMETERS", "parameters", "STUDY_KINDS"]  # noqa: F822 (module __getattr__)

#: post-render image options (sweep level; sim/scene.py renders with fixed lighting and no noise):
#: name -> (default, low, high, meaning)
IMAGE_OPTIONS = {
    "noise_std_dn": (0.0, 0.0, 64.0, "Gaussian pixel noise, 1-sigma in digital numbers (0-255), per channel"),
    "gain": (1.0, 0.05, 4.0, "exposure / lighting level: the frame is multiplied by this (clipped to 0-255)"),
}

#: parameters with a tolerance (terramech.estimate.TOLERANCES, and n1's in sim.stream_study)
_TOLERANCED = ("k_eq", "n", "n1", "c", "phi_deg")

#: always written, never filtered by ``metrics``
IDENTITY_COLUMNS = ("run_id", "index", "status", "reason", "attempts", "seed")
#: columns that depend on the wall clock or on where a run ran (left out when backends are compared)
TIMING_COLUMNS = ("attempts", "backend", "worker", "wall_s", "loop_wall_s", "real_time_factor", "physics_s",
                  "render_s", "vision_s", "estimation_s", "planner_s", "finished_at", "estimate_s", "bound_s")
_STREAM_TIMING = ("estimate_s", "bound_s")

_RUN_COLUMNS = ("frames", "frames_ok", "simulated_s", "segments", "mean_abs_dz_mm", "max_abs_dz_mm",
                "mean_angle_err_deg", "max_angle_err_deg")
_PATCH_COLUMNS = ("soil", "frames", "frames_ok", "true_sinkage_mm", "mean_abs_dz_mm", "max_abs_dz_mm",
                  "mean_angle_err_deg", "verdict_estimate", "verdict_truth", "verdict_match", "p_go", "samples_used")
_PARAM_SUFFIXES = ("est", "true", "err", "covered", "identified")
#: closed loop, per patch: the true margin and the soil-change metrics (see :func:`_seam_metrics`)
_SEAM_COLUMNS = ("true_margin", "clear_case", "seam_delay_frames", "seam_found", "travel_in_patch_m",
                 "travel_to_verdict_m")
_RUN_SEAM_COLUMNS = ("seams", "seams_found", "spurious_segments")


class StudyError(ValueError):
    """A study cannot run (bad file, bad axis, unreachable scheduler); one line naming the file / key."""


STUDY_KINDS = ("closed_loop", "streams")


def __getattr__(name: str):
    if name == "PARAMETERS":
        return parameters()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def parameters() -> tuple[str, ...]:
    """The soil parameters reported per patch or stream: the estimator's own
    (:data:`terramech.estimate.PARAMETER_NAMES`, phi as ``phi_deg`` in degrees), whatever they are.
    A run whose summary carries more adds its columns to the results table (:class:`_Table`)."""
    from terramech.estimate import PARAMETER_NAMES

    return tuple("phi_deg" if n == "phi" else n for n in PARAMETER_NAMES)


def default_study_path() -> Path:
    """The shipped default study (``configs/studies/default.yaml``)."""
    return config_path("studies", "default.yaml")


# -- study files ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Axis:
    """One swept parameter: a dotted path and its grid values, or a random distribution."""

    path: str
    values: tuple = ()          # grid values, or the choices of a random 'choice'
    distribution: str = "grid"  # grid | choice | uniform | loguniform | integers
    low: float | None = None
    high: float | None = None


@dataclass(frozen=True)
class RunSpec:
    """Everything one run needs (picklable; sent to the worker)."""

    index: int
    run_id: str
    seed: int
    params: dict            # axis path -> value
    scenario: dict          # the full scenario dict of this run
    image: dict             # post-render options
    rover: str
    source: str             # for error messages: study file and run index
    kind: str = "closed_loop"  # or "streams": then ``scenario`` holds the stream spec


@dataclass(frozen=True)
class Study:
    """A validated study: its runs are generated and every scenario checked."""

    source: str
    name: str
    seed: int
    mode: str
    rover: str
    axes: tuple[Axis, ...]
    runs: tuple[RunSpec, ...]
    metrics: tuple[str, ...] | None
    max_patches: int
    base_scenario: str
    kind: str = "closed_loop"

    @property
    def columns(self) -> list[str]:
        return result_columns(self)


def load_study(path: str | Path | None = None, settings: dict | None = None) -> Study:
    """Load, expand and validate a study YAML (None: ``configs/studies/default.yaml``).

    ``settings`` (dotted path -> value, ``wheelsink sweep --set``) are applied over the file's own:
    to its ``overrides`` for a closed-loop study (scenario paths such as ``drive.excitation``), to
    its ``stream`` mapping for a stream study; the axes still apply on top of them, so a study can
    be re-run with one choice changed and every drawn run otherwise the same.

    Raises
    ------
    StudyError
        One line naming the file and the key or axis.
    """
    path = Path(path) if path is not None else default_study_path()
    if not path.is_file():
        raise StudyError(f"{path}: study file not found")
    from terramech.library import read_yaml_mapping

    data = read_yaml_mapping(path, error=StudyError)
    if settings:
        key = "stream" if data.get("kind") == "streams" else "overrides"
        own = data.get(key) or {}
        if not isinstance(own, dict):
            _fail(str(path), key, f"expected a mapping, got {own!r}")
        data = {**data, key: {**own, **settings}}
    return study_from_dict(data, source=str(path), base_dir=path.parent)


def parse_setting(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` of ``wheelsink sweep --set`` as (key, value), the value read as YAML (numbers,
    booleans, lists); raises :class:`StudyError` naming the argument when it has no ``=`` or key."""
    import yaml

    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise StudyError(f"--set {text!r}: expected KEY=VALUE, e.g. drive.excitation=optimal_until_resolved")
    try:
        return key.strip(), yaml.safe_load(value)
    except yaml.YAMLError:
        raise StudyError(f"--set {text!r}: the value is not valid YAML") from None


def _fail(source: str, key: str, what: str):
    raise StudyError(f"{source}: key '{key}': {what}")


def _split(path: str) -> list:
    return [int(s) if s.lstrip("-").isdigit() else s for s in path.split(".")]


def _lookup(data: Any, path: str):
    """Value at a dotted path; KeyError with the first missing part."""
    node = data
    for part in _split(path):
        if isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            node = node[part]
        elif isinstance(node, dict) and str(part) in node:
            node = node[str(part)]
        else:
            raise KeyError(part)
    return node


def _assign(data: Any, path: str, value):
    parts = _split(path)
    node = data
    for part in parts[:-1]:
        node = node[part] if isinstance(node, list) else node[str(part)]
    last = parts[-1]
    if isinstance(node, list):
        node[last] = value
    else:
        node[str(last)] = value


def _number(source, key, v, *, low=None, high=None):
    """A study number (:func:`configs.schema.check_number`), as written (an int stays an int)."""
    check_number(v, where=source, key=key, error=StudyError, low=low, high=high)
    return v


def _parse_axis(source: str, mode: str, path: str, spec) -> Axis:
    key = f"sweep.axes.{path}"
    if isinstance(spec, list):
        if not spec:
            _fail(source, key, "empty sweep: expected at least one value")
        return Axis(path, tuple(spec), "grid" if mode == "grid" else "choice")
    if not isinstance(spec, dict) or len(spec) != 1:
        _fail(source, key, "expected a list of values, or one of {linspace: [lo, hi, n]} (grid), "
                           "{choice: [...]}, {uniform: [lo, hi]}, {loguniform: [lo, hi]}, {integers: [lo, hi]} "
                           "(random)")
    (kind, arg), = spec.items()
    if kind == "linspace":
        if mode != "grid":
            _fail(source, key, "linspace is for grid sweeps; random sweeps take uniform / loguniform / integers / "
                               "choice")
        if not isinstance(arg, list) or len(arg) != 3:
            _fail(source, key, f"linspace: expected [lo, hi, n], got {arg!r}")
        lo, hi = (_number(source, key, a) for a in arg[:2])
        n = arg[2]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            _fail(source, key, f"linspace: expected a whole number of points >= 1, got {n!r}")
        return Axis(path, tuple(float(v) for v in np.linspace(lo, hi, n)), "grid")
    if mode != "random":
        _fail(source, key, f"'{kind}' draws values at random: set sweep.mode: random, or give a list")
    if kind == "choice":
        if not isinstance(arg, list) or not arg:
            _fail(source, key, "empty sweep: choice needs at least one value")
        return Axis(path, tuple(arg), "choice")
    if kind in ("uniform", "loguniform", "integers"):
        if not isinstance(arg, list) or len(arg) != 2:
            _fail(source, key, f"{kind}: expected [lo, hi], got {arg!r}")
        lo, hi = (_number(source, key, a) for a in arg)
        if hi < lo:
            _fail(source, key, f"{kind}: expected lo <= hi, got {arg!r}")
        if kind == "loguniform" and lo <= 0:
            _fail(source, key, f"loguniform: expected 0 < lo, got {lo!r}")
        if kind == "integers" and (int(lo) != lo or int(hi) != hi):
            _fail(source, key, f"integers: expected whole numbers, got {arg!r}")
        return Axis(path, (), kind, float(lo), float(hi))
    _fail(source, key, f"unknown distribution {kind!r}; expected linspace, choice, uniform, loguniform or integers")


def _draw(axis: Axis, rng: np.random.Generator, n: int) -> list:
    if axis.distribution == "choice":
        return [axis.values[i] for i in rng.integers(0, len(axis.values), size=n)]
    if axis.distribution == "uniform":
        return [float(v) for v in rng.uniform(axis.low, axis.high, size=n)]
    if axis.distribution == "loguniform":
        return [float(v) for v in np.exp(rng.uniform(math.log(axis.low), math.log(axis.high), size=n))]
    return [int(v) for v in rng.integers(int(axis.low), int(axis.high), size=n, endpoint=True)]


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def run_id_of(scenario: dict, image: dict, rover: str, study_seed: int, kind: str = "closed_loop") -> str:
    """A stable id of a run's full parameters and the study seed (16 hex digits)."""
    body = {"scenario": scenario, "image": image, "rover": rover, "study_seed": study_seed,
            "runner": {"n_overlays": 0}}
    if kind != "closed_loop":  # closed-loop ids stay those of earlier results tables
        body["kind"] = kind
    payload = _canonical(body)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def _closed_loop_base(data: dict, source: str, base_dir) -> tuple[dict, Path, dict]:
    """A closed-loop study's base scenario dict, its path and the study's image defaults."""
    import yaml

    from .scenario import default_scenario_path

    scen = data.get("scenario")
    if scen is None or scen == "default":
        scen_path = default_scenario_path()
    elif isinstance(scen, str):
        scen_path = Path(scen)
        if not scen_path.is_absolute() and base_dir is not None:
            scen_path = Path(base_dir) / scen_path
    else:
        _fail(source, "scenario", f"expected a scenario file path or 'default', got {scen!r}")
    if not scen_path.is_file():
        _fail(source, "scenario", f"scenario file not found: {scen_path}")
    try:
        base = yaml.safe_load(scen_path.read_text())
    except yaml.YAMLError as exc:
        _fail(source, "scenario", f"{scen_path}: not valid YAML ({str(exc).splitlines()[0]})")
    except UnicodeDecodeError as exc:
        _fail(source, "scenario", f"{scen_path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset "
                                  f"{exc.start})")
    if not isinstance(base, dict):
        _fail(source, "scenario", f"{scen_path}: expected a mapping")

    # image defaults
    image = {k: v[0] for k, v in IMAGE_OPTIONS.items()}
    img = data.get("image", {}) or {}
    if not isinstance(img, dict):
        _fail(source, "image", f"expected a mapping of {', '.join(IMAGE_OPTIONS)}, got {img!r}")
    check_keys(img, IMAGE_OPTIONS, where=source, key="image", error=StudyError, noun="image option")
    for k, v in img.items():
        _, lo, hi, _ = IMAGE_OPTIONS[k]
        image[k] = float(_number(source, f"image.{k}", v, low=lo, high=hi))

    return base, scen_path, image


def study_from_dict(data: Any, source: str = "<dict>", base_dir: str | Path | None = None) -> Study:
    """Expand and validate a study given as a dict (as parsed from YAML); see :func:`load_study`."""
    from planner import PlannerError, load_rover

    from .scenario import ScenarioError, scenario_from_dict
    from .stream_study import StreamSpecError, stream_from_dict

    if not isinstance(data, dict):
        raise StudyError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    kind = data.get("kind", "closed_loop")
    if kind not in STUDY_KINDS:
        _fail(source, "kind", f"expected one of {', '.join(STUDY_KINDS)}, got {kind!r}")
    own = {"closed_loop": {"scenario", "overrides", "image"}, "streams": {"stream"}}
    known = {"kind", "name", "seed", "rover", "sweep", "metrics"} | own[kind]
    for key in sorted(set(map(str, data)) - known):
        other = [k for k, keys in own.items() if key in keys]
        if other:
            _fail(source, key, f"is a key of {other[0]} studies, not of kind {kind}")
    check_keys(data, known, where=source, error=StudyError)
    name = data.get("name", Path(source).stem if source != "<dict>" else "study")
    if not isinstance(name, str) or not name or any(c in name for c in "/\\"):
        _fail(source, "name", f"expected a file-name-safe string, got {name!r}")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        _fail(source, "seed", f"expected a whole number >= 0, got {seed!r}")
    rover = data.get("rover", "probe_rover")
    try:
        load_rover(rover)
    except (PlannerError, OSError, ValueError) as exc:
        _fail(source, "rover", str(exc).splitlines()[0])

    if kind == "streams":
        from .stream_study import STREAM_DEFAULTS

        raw = data.get("stream", {}) or {}
        if not isinstance(raw, dict):
            _fail(source, "stream", f"expected a mapping of stream keys ({', '.join(STREAM_DEFAULTS)}), got {raw!r}")
        check_keys(raw, STREAM_DEFAULTS, where=source, key="stream", error=StudyError, noun="stream key",
                   hint=f"expected {', '.join(STREAM_DEFAULTS)}")
        base = {**STREAM_DEFAULTS, **raw}
        scen_path = "stream"
        image = {}
    else:
        base, scen_path, image = _closed_loop_base(data, source, base_dir)

    def check_path(key: str, path: str):
        if not isinstance(path, str) or not path:
            _fail(source, key, f"expected a dotted path, got {path!r}")
        if kind == "streams":
            if path not in base:
                _fail(source, key, f"unknown axis: '{path}' is not a stream key; expected one of "
                                   f"{', '.join(base)}")
            return
        if path.startswith("image."):
            opt = path[len("image."):]
            if opt not in IMAGE_OPTIONS:
                _fail(source, key, f"unknown image option {opt!r}; expected one of {', '.join(IMAGE_OPTIONS)}")
            return
        try:
            _lookup(base, path)
        except KeyError as exc:
            _fail(source, key, f"unknown axis: '{path}' is not in the base scenario {scen_path} (no '{exc.args[0]}'); "
                               "axes are dotted paths to keys the scenario file sets, or image.<option>")

    if kind == "closed_loop":
        # overrides shared by every run
        overrides = data.get("overrides", {}) or {}
        if not isinstance(overrides, dict):
            _fail(source, "overrides", f"expected a mapping of dotted path -> value, got {overrides!r}")
        base = copy.deepcopy(base)
        for path, value in overrides.items():
            check_path(f"overrides.{path}", path)
            if str(path).startswith("image."):
                _fail(source, f"overrides.{path}", "image options go in the 'image' section")
            _assign(base, path, value)

    # the sweep
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        _fail(source, "sweep", "missing or not a mapping: expected {mode: grid|random, axes: {path: values}}")
    check_keys(sw, ("mode", "axes", "runs", "repeats"), where=source, key="sweep", error=StudyError,
               hint="expected mode, axes, runs (random), repeats (grid)")
    mode = sw.get("mode", "grid")
    if mode not in ("grid", "random"):
        _fail(source, "sweep.mode", f"expected grid or random, got {mode!r}")
    raw_axes = sw.get("axes")
    if not isinstance(raw_axes, dict) or not raw_axes:
        _fail(source, "sweep.axes", "empty sweep: expected a mapping of at least one dotted path -> values")
    axes = []
    for path, spec in raw_axes.items():
        check_path(f"sweep.axes.{path}", path)
        axes.append(_parse_axis(source, mode, str(path), spec))
    if mode == "grid":
        if "runs" in sw:
            _fail(source, "sweep.runs", "runs is for random sweeps (a grid has one run per point; see repeats)")
        repeats = sw.get("repeats", 1)
        if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
            _fail(source, "sweep.repeats", f"expected a whole number >= 1, got {repeats!r}")
        points = [dict(zip([a.path for a in axes], combo)) for combo in itertools.product(*[a.values for a in axes])]
        points = [p for p in points for _ in range(repeats)]
    else:
        if "repeats" in sw:
            _fail(source, "sweep.repeats", "repeats is for grid sweeps (random sweeps draw 'runs' points)")
        n = sw.get("runs")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            _fail(source, "sweep.runs", f"empty sweep: expected a whole number of runs >= 1, got {n!r}")
        axis_ss = np.random.SeedSequence(seed).spawn(2)[1].spawn(len(axes))
        draws = [_draw(a, np.random.default_rng(ss), n) for a, ss in zip(axes, axis_ss)]
        points = [dict(zip([a.path for a in axes], vals)) for vals in zip(*draws)]
    if not points:
        _fail(source, "sweep.axes", "empty sweep: no runs")

    metrics = data.get("metrics")
    if metrics is not None and (not isinstance(metrics, list) or not metrics
                                or not all(isinstance(m, str) and m for m in metrics)):
        _fail(source, "metrics", f"expected a non-empty list of column names or globs (p*.verdict_*), got {metrics!r}")

    # expand and validate every run before any runs
    run_ss = np.random.SeedSequence(seed).spawn(2)[0].spawn(len(points))
    runs, cache, max_patches, ids = [], {}, 0, {}
    for i, point in enumerate(points):
        scenario = copy.deepcopy(base)
        run_image = dict(image)
        for path, value in point.items():
            if path.startswith("image."):
                opt = path[len("image."):]
                _, lo, hi, _ = IMAGE_OPTIONS[opt]
                run_image[opt] = float(_number(source, f"sweep.axes.{path}", value, low=lo, high=hi))
            else:
                _assign(scenario, path, value)
        if "seed" not in point:
            scenario["seed"] = int(run_ss[i].generate_state(1, dtype=np.uint32)[0])
        where = ", ".join(f"{k}={v!r}" for k, v in point.items())
        key = _canonical({k: v for k, v in scenario.items() if k != "seed"})
        if key not in cache:
            try:
                if kind == "streams":
                    scenario = stream_from_dict(scenario, source=f"{source} run {i} ({where})")
                    cache[key] = (None, 0, scenario)
                else:
                    sc = scenario_from_dict(scenario, source=f"{source} run {i} ({where})")
                    cache[key] = (None, len(sc.patches), None)
            except (ScenarioError, StreamSpecError) as exc:
                cache[key] = (str(exc), 0, None)
        err, n_patches, checked = cache[key]
        if err is not None:
            what = "stream" if kind == "streams" else "scenario"
            raise StudyError(f"{source}: axes {where}: the {what} of run {i} is not valid: "
                             f"{err.split(': ', 1)[-1]}")
        if checked is not None:  # the stream with its numbers normalised (ints, floats), this run's seed
            scenario = {**checked, "seed": scenario["seed"]}
        s = scenario.get("seed", 0)
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            _fail(source, "sweep.axes.seed", f"expected whole numbers >= 0, got {s!r} (run {i})")
        max_patches = max(max_patches, n_patches)
        rid = run_id_of(scenario, run_image, rover, seed, kind)
        if rid in ids:  # the same parameters twice (a seed axis with repeats): keep them apart
            rid = run_id_of({**scenario, "_repeat": i}, run_image, rover, seed, kind)
        ids[rid] = i
        runs.append(RunSpec(index=i, run_id=rid, seed=int(scenario.get("seed", 0)), params=dict(point),
                            scenario=scenario, image=run_image, rover=rover, source=f"{source} run {i}", kind=kind))

    study = Study(source=source, name=name, seed=seed, mode=mode, rover=rover, axes=tuple(axes), runs=tuple(runs),
                  metrics=tuple(metrics) if metrics else None, max_patches=max_patches, base_scenario=str(scen_path),
                  kind=kind)
    if metrics:
        available = metric_columns(study)
        for m in metrics:
            if not fnmatch.filter(available, m):
                _fail(source, "metrics", f"{m!r} matches no metric; metrics are e.g. {', '.join(available[:6])}, "
                                         "p0.verdict_estimate, p*.k_eq_err")
    return study


# -- columns --------------------------------------------------------------------------------------------

def metric_columns(study: Study) -> list[str]:
    """Every metric column a run of this study can have (before the ``metrics`` filter)."""
    if study.kind == "streams":
        from .stream_study import stream_metric_columns

        return stream_metric_columns(parameters()) + ["backend", "worker", "wall_s", "finished_at"]
    cols = list(_RUN_COLUMNS) + list(_RUN_SEAM_COLUMNS)
    for i in range(study.max_patches):
        cols += [f"p{i}.{c}" for c in _PATCH_COLUMNS + _SEAM_COLUMNS]
        for name in parameters():
            cols += [f"p{i}.{name}_{s}" for s in _PARAM_SUFFIXES]
            if name in _TOLERANCED:
                cols.append(f"p{i}.{name}_within_tol")
    return cols + [c for c in TIMING_COLUMNS if c not in ("attempts",) + _STREAM_TIMING]


def result_columns(study: Study) -> list[str]:
    """The results table's header: identity, parameters, metrics (filtered), the full scenario."""
    metrics = metric_columns(study)
    if study.metrics:
        keep = set()
        for m in study.metrics:
            keep.update(fnmatch.filter(metrics, m))
        metrics = [c for c in metrics if c in keep or c in TIMING_COLUMNS]
    params = [f"param.{a.path}" for a in study.axes]
    tail = ["stream"] if study.kind == "streams" else ["image", "scenario"]
    return list(IDENTITY_COLUMNS) + params + metrics + tail
