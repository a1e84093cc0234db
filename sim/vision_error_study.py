"""Where the vision's error comes from in the PyBullet scene, by pose and sinkage (issue 13).

Each run is one soil over the whole bin, one camera pose from the closed-loop study's ranges
(``configs/studies/closed_loop.yaml``: elevation 15-35 deg, azimuth +-10 deg, distance
0.25-0.40 m, roll +-3 deg), a constant load and slip; every ``every``-th frame is rendered and
measured by the real :class:`wheelsink.Detector` (tracking on, as in the loop). Per frame it
records the measurement with its 1-sigma and quality figures and three truths:

- the *terramech* contact (``true_theta1_rad`` ...), what the forces were computed with and what
  the estimator models;
- the *view* contact (``view_*``), the least-squares line of the rendered soil profile against
  the wheel face: what the frame shows;

so that the error splits into boundary localisation (measured - view) and the rendered surface
against the contact (view - terramech).

Run: ``python -m sim.vision_error_study OUT.csv [--poses N] [--pose-seed S] [--frames F]``
(about 10 s per run on one core).
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

__all__ = ["POSE_RANGES", "SOILS", "COLOURS_RGB", "draw_poses", "run_frames", "main"]

#: the closed-loop study's camera ranges (configs/studies/closed_loop.yaml)
POSE_RANGES = {"elevation_deg": (15.0, 35.0), "azimuth_deg": (-10.0, 10.0), "distance_m": (0.25, 0.40),
               "roll_deg": (-3.0, 3.0)}
#: shallow (about 1.5-4 mm at 30-60 N) to deep (8-13 mm)
SOILS = ("shibly2005_clayey_soil", "wong2008_north_gower_clayey_loam", "shibly2005_sandy_loam",
         "wong2008_grenville_loam", "hit_lss1_ding2015", "shibly2005_dry_sand")


def draw_poses(n: int, seed: int) -> list[dict]:
    """``n`` camera poses drawn uniformly from :data:`POSE_RANGES` with ``seed``."""
    rng = np.random.default_rng(seed)
    return [{k: float(rng.uniform(*lim)) for k, lim in POSE_RANGES.items()} for _ in range(n)]


#: the soil colours of the closed-loop patches (configs/scenarios/default.yaml), dark to light
COLOURS_RGB = ((84, 64, 47), (178, 150, 104), (168, 86, 54))


def _scenario(soil: str, pose: dict, load_n: float, slip: float, seed: int, colour_rgb=COLOURS_RGB[0]):
    from terramech.library import read_yaml_mapping

    from .scenario import ScenarioError, default_scenario_path, scenario_from_dict

    data = read_yaml_mapping(default_scenario_path(), error=ScenarioError)
    data["seed"] = int(seed)
    data["soil_bin"]["patches"] = [{"soil": soil, "from_m": -0.40, "to_m": 1.80, "colour_rgb": list(colour_rgb)}]
    data["drive"].update({"normal_load_n": float(load_n), "slip_schedule": [[0, float(slip)]],
                          "duration_s": 20.0})
    data["camera"].update(pose)
    return scenario_from_dict(data, source=f"<vision study {soil}>")


def run_frames(soil: str, pose: dict, load_n: float, slip: float, seed: int, frames: int = 40,
               every: int = 2, ramp: float = 0.4, colour_rgb=COLOURS_RGB[0]) -> list[dict]:
    """Rows (one per measured frame) of one run; see the module docstring for the columns.

    The load ramps linearly from ``load_n (1 - ramp)`` to ``load_n (1 + ramp)`` over the run, so
    the boundary sweeps over camera pixels as it does under the loop's load steps (at a constant
    load the frame's error is nearly constant: one sample per run, not per frame).
    """
    from wheelsink import Detector
    from wheelsink.uncertainty import view_px_per_camera_px

    from .scene import ProbeScene

    sc = _scenario(soil, pose, load_n * (1.0 - ramp), slip, seed, colour_rgb)  # settled at the ramp's start
    rows = []
    with ProbeScene(sc) as scene, Detector(scene.vision_config(parallel=False)) as det:
        n = frames * every
        for k in range(n):
            force = load_n * (1.0 - ramp + 2.0 * ramp * k / max(n - 1, 1))
            for _ in range(scene.steps_per_frame):
                scene.step(force)
            scene.frame_index += 1
            if (k + 1) % every:
                scene.refresh_rut()
                continue
            m = det.measure(scene.render())
            t = scene.truth()
            g = math.nan
            if m.ok:
                pe, pd = m.entry_point_px, m.departure_point_px
                g = view_px_per_camera_px(det.mapping, ((pe[0] + pd[0]) / 2, (pe[1] + pd[1]) / 2), m.line[0])
            rows.append(dict(soil=soil, colour=int(COLOURS_RGB.index(tuple(colour_rgb))) if tuple(colour_rgb) in COLOURS_RGB else -1, seed=seed, load_n=force, slip=slip, **pose, frame=k,
                             status=m.status, tracking=int(bool(getattr(m, "tracking", False))),
                             true_sinkage_m=t.sinkage_m, true_theta1_rad=t.theta1_rad, true_theta2_rad=t.theta2_rad,
                             view_sinkage_m=t.view_sinkage_m, view_theta1_rad=t.entry_angle_rad,
                             view_theta2_rad=t.departure_angle_rad, view_line_a=t.line[0], view_line_b=t.line[1],
                             meas_sinkage_m=m.sinkage_m, meas_theta1_rad=m.entry_angle_rad,
                             meas_theta2_rad=m.departure_angle_rad, meas_line_a=m.line[0], meas_line_b=m.line[1],
                             sinkage_std_m=m.sinkage_std_m, theta1_std_rad=m.entry_angle_std_rad,
                             theta2_std_rad=m.departure_angle_std_rad, line_residual_px=m.line_residual_px,
                             boundary_points=m.boundary_points, rim_residual_px=m.rim_residual_px,
                             rim_inlier_fraction=m.rim_inlier_fraction, radius_px=m.radius_px,
                             center_x_px=m.center_px[0], center_y_px=m.center_px[1],
                             true_center_x_px=t.center_px[0], true_center_y_px=t.center_px[1],
                             true_radius_px=t.radius_px, g=g))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.vision_error_study", description=__doc__.split("\n")[0])
    ap.add_argument("out", help="CSV to write (appended run by run)")
    ap.add_argument("--poses", type=int, default=8)
    ap.add_argument("--pose-seed", type=int, default=1)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--every", type=int, default=2)
    ap.add_argument("--soils", default=",".join(SOILS))
    ap.add_argument("--colours", action="store_true", help="draw each run's soil colour from COLOURS_RGB")
    a = ap.parse_args(argv)
    rng = np.random.default_rng(a.pose_seed + 1000)
    out = Path(a.out)
    writer, fh = None, None
    try:
        for i, pose in enumerate(draw_poses(a.poses, a.pose_seed)):
            for soil in a.soils.split(","):
                load, slip = float(rng.uniform(30.0, 60.0)), float(rng.uniform(0.05, 0.4))
                seed = int(rng.integers(1 << 30))
                colour = COLOURS_RGB[int(rng.integers(len(COLOURS_RGB)))] if a.colours else COLOURS_RGB[0]
                try:
                    rows = run_frames(soil, pose, load, slip, seed, frames=a.frames, every=a.every, colour_rgb=colour)
                except Exception as exc:  # a pose/load the scenario refuses: say so, go on
                    print(f"pose {i} {soil}: skipped ({str(exc).splitlines()[0]})", file=sys.stderr)
                    continue
                for r in rows:
                    r["pose"] = i
                if writer is None:
                    fh = out.open("w", newline="")
                    writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
                    writer.writeheader()
                writer.writerows(rows)
                fh.flush()
                ok = [r for r in rows if r["status"] == "ok"]
                print(f"pose {i} {soil}: {len(ok)}/{len(rows)} ok", file=sys.stderr)
    finally:
        if fh is not None:
            fh.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
