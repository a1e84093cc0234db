"""Scenario of a simulated probe run: soil bin, drive schedule, physics and camera (YAML).

Loaded and validated before anything runs: every error is one line naming the file and the key
(:class:`ScenarioError`). Unknown keys, unknown soil names, overlapping or gapped patches,
non-positive sizes, a camera that cannot see the wheel and a load the soil cannot carry are all
caught here. See ``configs/scenarios/default.yaml`` for the keys.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from configs import config_path
from configs.schema import Section

__all__ = ["ScenarioError", "Patch", "Scenario", "load_scenario", "scenario_from_dict", "default_scenario_path"]


class ScenarioError(ValueError):
    """A scenario file is not valid; the message is one line naming the file and the key."""


@dataclass(frozen=True)
class Patch:
    """One soil patch of the bin, x in [from_m, to_m)."""

    soil_name: str
    from_m: float
    to_m: float
    colour_rgb: tuple[int, int, int]
    soil: Any  # terramech.Soil


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (SI units)."""

    source: str
    seed: int
    wheel: Any  # terramech.Wheel
    bin_start_x_m: float
    bin_width_m: float
    grid_m: float
    lateral_grid_m: float
    tile_length_m: float
    patches: tuple[Patch, ...]
    duration_s: float
    carriage_speed_m_s: float
    normal_load_n: float
    excitation: str  # planner.SetpointConfig.excitation
    load_step_fraction: float  # planner.SetpointConfig.step_fraction
    sinkage_floor_frac: float  # planner.SetpointConfig.sinkage_floor_m over the wheel radius
    prior: str  # the onboard estimator's prior: generic (the sand prior) or a class of terramech.priors
    slip_schedule: tuple[tuple[float, float], ...]
    rate_hz: int
    rebound_ratio: float
    moving_mass_kg: float
    damping_ratio: float
    camera_rate_hz: float
    camera: Any  # sim.camera.CameraPose
    view_size_px: tuple[int, int]
    view_px_per_m: float
    radius_window_frac: float
    slip_control: str = "schedule"  # planner.SetpointConfig.slip_control: schedule | limb (sim.scene.ProbeScene.step)

    @property
    def dt_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def bin_end_x_m(self) -> float:
        return self.patches[-1].to_m

    @property
    def steps_per_frame(self) -> int:
        return int(round(self.rate_hz / self.camera_rate_hz))

    @property
    def n_frames(self) -> int:
        return int(math.floor(self.duration_s * self.camera_rate_hz + 1e-9))

    def slip_at(self, time_s: float) -> float:
        """Commanded slip at a time (linear between the schedule's points, held outside)."""
        t, s = zip(*self.slip_schedule)
        return float(np.interp(time_s, t, s))

    def patch_index(self, x_m: float) -> int:
        """Index of the patch holding x (the last patch beyond the bin end, the first before it)."""
        for i, p in enumerate(self.patches):
            if x_m < p.to_m:
                return i
        return len(self.patches) - 1

    def make_camera(self):
        from .camera import LimbCamera

        return LimbCamera(self.camera, wheel_radius_m=self.wheel.radius_m, wheel_width_m=self.wheel.width_m,
                          view_size_px=self.view_size_px, view_px_per_m=self.view_px_per_m)


def default_scenario_path() -> Path:
    """The shipped default scenario (``configs/scenarios/default.yaml``)."""
    return config_path("scenarios", "default.yaml")


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load and validate a scenario YAML (None: ``configs/scenarios/default.yaml``).

    Raises
    ------
    ScenarioError
        One line naming the file and the key.
    """
    path = Path(path) if path is not None else default_scenario_path()
    if not path.is_file():
        raise ScenarioError(f"{path}: scenario file not found")
    from terramech.library import read_yaml_mapping

    return scenario_from_dict(read_yaml_mapping(path, error=ScenarioError), source=str(path))


class _Sec(Section):
    """A mapping of a scenario file (:class:`configs.schema.Section`)."""

    error = ScenarioError
    hint = "see configs/scenarios/default.yaml"


def scenario_from_dict(data: Any, source: str = "<dict>") -> Scenario:
    """Validate a scenario given as a dict (as parsed from YAML); see :func:`load_scenario`."""
    import terramech as tm

    from .camera import CameraPose, LimbCamera

    top = _Sec(data, source, "")
    seed = top.number("seed", 0, integer=True, low=0)
    wheel_name = top.raw("wheel", "probe_wheel")
    try:
        wheel = tm.load_wheel(wheel_name)
    except (tm.TerramechError, OSError, ValueError) as exc:
        top.fail("wheel", f"{exc}".splitlines()[0])

    b = top.section("soil_bin")
    start = b.number("start_x_m")
    width = b.number("width_m", positive=True, high=5.0)
    grid = b.number("grid_m", 0.002, positive=True, high=0.05)
    lat = b.number("lateral_grid_m", 0.01, positive=True, high=0.1)
    tile = b.number("tile_length_m", 0.1, positive=True)
    if tile < 4 * grid:
        b.fail("tile_length_m", f"expected at least 4 grid cells ({4 * grid:g} m), got {tile!r}")
    if width < 4 * wheel.width_m + 0.1:
        b.fail("width_m", f"expected at least {4 * wheel.width_m + 0.1:.3g} m (the wheel, its rut and the "
               f"camera-side soil), got {width!r}")
    raw_patches = b.raw("patches")
    if not isinstance(raw_patches, list) or not raw_patches:
        b.fail("patches", "expected a non-empty list of {soil, from_m, to_m, colour_rgb}")
    known = tm.list_soils()
    patches = []
    for i, item in enumerate(raw_patches):
        ps = _Sec(item, source, b.path(f"patches[{i}]"))
        name = ps.raw("soil")
        if not isinstance(name, str) or name not in known:
            ps.fail("soil", f"unknown soil {name!r}; known: {', '.join(known)}")
        lo, hi = ps.number("from_m"), ps.number("to_m")
        if hi <= lo:
            ps.fail("to_m", f"expected to_m > from_m ({lo!r}), got {hi!r}")
        for key, v in (("from_m", lo), ("to_m", hi)):
            cells = (v - start) / grid
            if abs(cells - round(cells)) > 1e-6:
                ps.fail(key, f"{v!r} is not on the heightfield grid (start_x_m + k * grid_m)")
        colour = ps.raw("colour_rgb", [150, 120, 90])
        try:
            col = np.asarray(colour, dtype=float)
        except (TypeError, ValueError):
            col = np.zeros(0)
        if col.shape != (3,) or not np.all((col >= 0) & (col <= 255)):
            ps.fail("colour_rgb", f"expected three numbers 0-255, got {colour!r}")
        ps.finish()
        if i == 0 and abs(lo - start) > 1e-9:
            ps.fail("from_m", f"the first patch must start at soil_bin.start_x_m = {start!r}, got {lo!r}")
        if i > 0:
            prev = patches[-1].to_m
            if lo < prev - 1e-9:
                ps.fail("from_m", f"overlaps patches[{i - 1}] (which ends at {prev!r}), got {lo!r}")
            if lo > prev + 1e-9:
                ps.fail("from_m", f"leaves a gap after patches[{i - 1}] (which ends at {prev!r}), got {lo!r}")
        patches.append(Patch(name, lo, hi, tuple(int(round(c)) for c in col), tm.load_soil(name)))
    b.finish()

    d = top.section("drive")
    duration = d.number("duration_s", positive=True, high=3600.0)
    speed = d.number("carriage_speed_m_s", positive=True, high=1.0)
    load = d.number("normal_load_n", positive=True, high=1e4)
    from planner.setpoint import EXCITATION_MODES

    excitation = d.raw("excitation", "until_resolved")
    if excitation not in EXCITATION_MODES:
        d.fail("excitation", f"expected one of {', '.join(EXCITATION_MODES)}, got {excitation!r}")
    step = d.number("load_step_fraction", 0.5, positive=True, high=0.9)
    from planner.onboard import SINKAGE_FLOOR_FRAC

    floor = d.number("sinkage_floor_frac", SINKAGE_FLOOR_FRAC, low=0.0, high=0.3)
    from terramech.priors import PRIOR_CLASSES

    prior = d.raw("prior", "generic")
    if prior != "generic" and prior not in PRIOR_CLASSES:
        d.fail("prior", f"expected generic or one of {', '.join(PRIOR_CLASSES)}, got {prior!r}")
    sched = d.raw("slip_schedule", [[0.0, 0.2]])
    try:
        arr = np.asarray(sched, dtype=float)
    except (TypeError, ValueError):
        arr = np.zeros((0, 0))
    if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < 1 or not np.all(np.isfinite(arr)):
        d.fail("slip_schedule", f"expected a list of [time_s, slip] pairs, got {sched!r}")
    if np.any(np.diff(arr[:, 0]) <= 0):
        d.fail("slip_schedule", "expected increasing times")
    if np.any((arr[:, 1] < 0) | (arr[:, 1] >= 0.9)):
        d.fail("slip_schedule", "expected slips in [0, 0.9) (driving branch; skid is not modelled)")
    from planner.setpoint import SLIP_CONTROLS, SetpointConfig

    slip_control = d.raw("slip_control", "schedule")
    if slip_control not in SLIP_CONTROLS:
        d.fail("slip_control", f"expected one of {', '.join(SLIP_CONTROLS)}, got {slip_control!r}")
    d.finish()
    end_x = speed * duration
    wheel_r = wheel.radius_m
    if end_x + wheel_r > patches[-1].to_m - 0.05:
        d.fail("duration_s", f"the wheel would reach x = {end_x:.3g} m, past the bin end "
               f"{patches[-1].to_m:g} m minus R and 5 cm (shorten the run or lengthen the last patch)")
    if start > -0.2:
        b.fail("start_x_m", f"expected <= -0.2 (soil behind the start for the camera view), got {start!r}")

    ph = top.section("physics", {})
    rate = ph.number("rate_hz", 240, integer=True, low=60, high=5000)
    rebound = ph.number("rebound_ratio", 0.2, low=0.0, high=1.0)
    mass = ph.number("moving_mass_kg", 2.0, positive=True, high=1000.0)
    zeta = ph.number("damping_ratio", 0.8, positive=True, high=10.0)
    ph.finish()

    c = top.section("camera", {})
    cam_rate = c.number("rate_hz", 10.0, positive=True, high=240.0)
    r = rate / cam_rate
    if abs(r - round(r)) > 1e-9:
        c.fail("rate_hz", f"expected a divisor of physics.rate_hz = {rate} (whole steps per frame), got {cam_rate!r}")
    pose = CameraPose(
        width_px=c.number("width_px", 640, integer=True, low=64, high=4096),
        height_px=c.number("height_px", 480, integer=True, low=48, high=4096),
        fov_deg=c.number("fov_deg", 45.0, low=5.0, high=150.0),
        distance_m=c.number("distance_m", 0.30, positive=True, high=10.0),
        elevation_deg=c.number("elevation_deg", 25.0, low=-89.0, high=89.0),
        azimuth_deg=c.number("azimuth_deg", 8.0, low=-89.0, high=89.0),
        roll_deg=c.number("roll_deg", 0.0, low=-180.0, high=180.0),
    )
    c.finish()
    v = top.section("view", {})
    vs = v.raw("size_px", [860, 860])
    if (not isinstance(vs, list) or len(vs) != 2 or not all(isinstance(q, int) and not isinstance(q, bool)
                                                            and 16 <= q <= 20000 for q in vs)):
        v.fail("size_px", f"expected two whole numbers 16-20000, got {vs!r}")
    scale = v.number("px_per_m", 4750.0, positive=True, high=1e6)
    win = v.number("radius_window_frac", 0.05, positive=True, high=0.5)
    v.finish()
    top.finish()

    cam = LimbCamera(pose, wheel_radius_m=wheel_r, wheel_width_m=wheel.width_m, view_size_px=tuple(vs),
                     view_px_per_m=scale)
    problem = cam.visibility_problem()
    if problem:
        c.fail("", f"the camera cannot see the wheel: {problem}")

    # loads the soils cannot carry, checked at the scheduled slips (largest sinkage at the largest slip)
    # (with the limb setting the slip, up to the setpoint's slip limit too)
    limb_slips = [SetpointConfig().slip_max] if slip_control == "limb" else []
    slips = np.unique(np.concatenate([arr[:, 1], [arr[:, 1].max()], limb_slips]))
    for i, p in enumerate(patches):
        sol = tm.solve_load(load_n=load, slip=slips, soil=p.soil, wheel=wheel, theta2_rad=None,
                            rebound_height_ratio=rebound)
        bad = np.flatnonzero(np.asarray(sol.status) != "ok")
        if bad.size:
            d.fail("normal_load_n", f"{load:g} N exceeds what soil_bin.patches[{i}] ({p.soil_name}) carries "
                   f"at slip {slips[bad[0]]:g}: capacity {float(np.atleast_1d(sol.capacity_n)[bad[0]]):.0f} N "
                   f"(solve_load status {np.atleast_1d(sol.status)[bad[0]]})")
        if float(np.max(sol.sinkage_m)) > 0.6 * wheel_r:
            d.fail("normal_load_n", f"{load:g} N sinks the wheel {1e3 * float(np.max(sol.sinkage_m)):.1f} mm into "
                   f"soil_bin.patches[{i}] ({p.soil_name}), beyond 0.6 R: the camera would lose the wheel")

    return Scenario(
        source=source, seed=seed, wheel=wheel, bin_start_x_m=start, bin_width_m=width, grid_m=grid,
        lateral_grid_m=lat, tile_length_m=tile, patches=tuple(patches), duration_s=duration,
        carriage_speed_m_s=speed, normal_load_n=load, excitation=excitation, load_step_fraction=step,
        sinkage_floor_frac=floor, prior=prior,
        slip_schedule=tuple(map(tuple, arr.tolist())),
        rate_hz=rate, rebound_ratio=rebound, moving_mass_kg=mass, damping_ratio=zeta, camera_rate_hz=cam_rate,
        camera=pose, view_size_px=(int(vs[0]), int(vs[1])), view_px_per_m=scale, radius_window_frac=win,
        slip_control=slip_control)
