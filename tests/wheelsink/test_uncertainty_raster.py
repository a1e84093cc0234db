"""The per-frame 1-sigma on rendered PyBullet frames (a hard-edged raster), against the scene's
ground truth: 292 frames of 8 camera poses from the closed-loop study's ranges and 4 soils
sinking 1.6-18 mm, held out of the fit of the raster constants (``sim.vision_error_study``,
pose seed 2; the constants were fitted on pose seed 1). The truth is the scene's: z against the
view line's eq. (16) sinkage, theta1 and theta2 against the terramech contact the estimator
models. With the smooth-edge pose floors (the detector today) the same frames give RMS e/sigma
up to 2.2 / 3.5 / 4.5 by pose and 81-90 % within 2 sigma."""
import csv
from pathlib import Path

import numpy as np

from wheelsink.uncertainty import measurement_std

DATA = Path(__file__).parent / "data" / "rendered_frames_held_out.csv"


def _frames():
    with DATA.open(newline="") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    return [{k: (v if k == "soil" else float(v)) for k, v in r.items()} for r in rows]


def _normalised(rows, raster):
    u = []
    for r in rows:
        s = measurement_std(radius_px=r["radius_px"], line_residual_px=r["line_residual_px"],
                            boundary_points=int(r["boundary_points"]), rim_residual_px=r["rim_residual_px"],
                            rim_points=r["rim_inlier_fraction"] * 192, entry_angle_rad=r["meas_theta1_rad"],
                            departure_angle_rad=r["meas_theta2_rad"], wheel_radius_m=0.08,
                            view_px_per_camera_px=r["g"], raster_steps=r["raster_steps"] if raster else None,
                            chord_camera_px=r["chord_camera_px"] if raster else None)
        e = (r["meas_sinkage_m"] - r["view_sinkage_m"], r["meas_theta1_rad"] - r["true_theta1_rad"],
             r["meas_theta2_rad"] - r["true_theta2_rad"])
        u.append([a / b for a, b in zip(e, s)])
    return np.array(u)


def test_raster_sigma_is_honest_on_held_out_poses():
    rows = _frames()
    pose = np.array([r["pose"] for r in rows])
    assert len(set(pose)) == 8 and len(rows) >= 280
    u = _normalised(rows, raster=True)
    for p in sorted(set(pose)):
        rms = np.sqrt(np.mean(u[pose == p] ** 2, axis=0))
        print(f"pose {int(p)}: RMS e/sigma z / theta1 / theta2 " + " / ".join(f"{x:.2f}" for x in rms))
        assert np.all((rms >= 0.45) & (rms <= 1.5)), (p, rms)
    assert np.all(np.mean(np.abs(u) < 2.0, axis=0) >= 0.94)
    # the shallowest frames (terramech sinkage < 3 mm), where the closed loop lost coverage
    shallow = np.array([r["true_sinkage_m"] < 3e-3 for r in rows])
    assert shallow.sum() >= 60
    assert np.all(np.sqrt(np.mean(u[shallow] ** 2, axis=0)) <= 1.3)


def test_smooth_edge_floors_are_too_tight_there():
    # the point of the raster model: without it the angles' sigma is several times too small
    rows = _frames()
    pose = np.array([r["pose"] for r in rows])
    u = _normalised(rows, raster=False)
    worst = max(float(np.sqrt(np.mean(u[pose == p, 2] ** 2))) for p in set(pose))
    assert worst > 3.0
