"""The thin-strip sinkage bias of a hard-edged frame: the detector's correction
(wheelsink.uncertainty.thin_strip_px) and the residual amplitude it reports (thin_strip_bias_m).

Truth: the rendered PyBullet frames of pose seed 2 (tests/wheelsink/data, held out of every fit of
the raster model), their view sinkage against the measured one, and the closed form of the
mean curve."""

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from wheelsink.uncertainty import (
    THIN_STRIP_BIAS_GAIN,
    THIN_STRIP_CAMERA_PX,
    THIN_STRIP_SCALE_CAMERA_PX,
    thin_strip_bias_m,
    thin_strip_px,
)

DATA = Path(__file__).parent / "data" / "rendered_frames_held_out.csv"
R = 0.08


def test_closed_form_of_the_mean_curve():
    """At a strip z_px camera px deep the bias is gain * THIN px * g * exp(-z_px / scale), in
    metres through R / r."""
    r, g = 300.0, 2.0
    for z_px in (0.5, 1.0, 3.0):
        half = math.acos(1.0 - z_px * g / r)
        got = thin_strip_bias_m(radius_px=r, entry_angle_rad=half, departure_angle_rad=half, wheel_radius_m=R,
                                view_px_per_camera_px=g)
        want = THIN_STRIP_BIAS_GAIN * THIN_STRIP_CAMERA_PX * g * math.exp(-z_px / THIN_STRIP_SCALE_CAMERA_PX) * R / r
        assert got == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("bad", [{"radius_px": math.nan}, {"radius_px": 0.0}, {"view_px_per_camera_px": -1.0},
                                 {"entry_angle_rad": math.inf}])
def test_bad_inputs_give_nan(bad):
    args = dict(radius_px=300.0, entry_angle_rad=0.3, departure_angle_rad=0.1, wheel_radius_m=R,
                view_px_per_camera_px=2.0)
    args.update(bad)
    assert math.isnan(thin_strip_bias_m(**args))


def _held_out():
    """Strip depth (camera px), the raw sinkage error, the error after the detector's correction
    (the stored frames were measured before it: the line moved down by thin_strip_px here), and
    the reported residual amplitude, per ok frame."""
    with open(DATA, newline="") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    a = {k: np.array([float(r[k]) for r in rows]) for k in
         ("g", "radius_px", "view_sinkage_m", "meas_sinkage_m", "meas_theta1_rad", "meas_theta2_rad")}
    n = len(rows)
    shift = np.array([thin_strip_px(a["radius_px"][i], a["meas_theta1_rad"][i], a["meas_theta2_rad"][i], a["g"][i])
                      * R / a["radius_px"][i] for i in range(n)])
    bias = np.array([thin_strip_bias_m(radius_px=a["radius_px"][i], entry_angle_rad=a["meas_theta1_rad"][i],
                                       departure_angle_rad=a["meas_theta2_rad"][i], wheel_radius_m=R,
                                       view_px_per_camera_px=a["g"][i]) for i in range(n)])
    strip_px = a["view_sinkage_m"] * a["radius_px"] / R / a["g"]
    raw = a["meas_sinkage_m"] - a["view_sinkage_m"]
    return strip_px, raw, raw - shift, bias


def test_held_out_frames_thin_strip_bias_is_removed_and_the_rest_within_its_amplitude():
    """Where the strip is under 3 camera px the raw sinkage is too deep on average (+0.23 /
    +0.10 / +0.065 mm in the bands below 1.5, 1.5-2 and 2-3 px); after the correction the mean
    error is under the reported residual amplitude in each band (measured +0.08 / -0.01 / 0.00
    mm against 0.15 / 0.12 / 0.06), and deeper it stays under 0.05 mm with an amplitude under
    0.03 mm."""
    strip, raw, corrected, bias = _held_out()
    for lo, hi in ((0.0, 1.5), (1.5, 2.0), (2.0, 3.0)):
        sel = (strip >= lo) & (strip < hi)
        assert sel.sum() >= 10
        assert raw[sel].mean() > 0.04e-3, (lo, hi, raw[sel].mean())
        assert abs(corrected[sel].mean()) < bias[sel].mean(), (lo, hi, corrected[sel].mean(), bias[sel].mean())
        assert abs(corrected[sel].mean()) < 0.5 * raw[sel].mean()
    deep = strip >= 3.0
    assert abs(corrected[deep].mean()) < 0.05e-3
    assert bias[deep].mean() < 0.03e-3


@pytest.mark.parametrize("soil", ["wong2008_north_gower_clayey_loam", "shibly2005_clayey_soil"])
def test_rendered_shallow_frames_are_corrected(soil, monkeypatch):
    """PyBullet frames of a held-out pose (pose seed 3, the fifth: elevation 20.7 deg) of a clayey
    soil under a 27-63 N ramp, the soil strip 1.6-3 camera px deep: the mean sinkage error with
    the detector's correction is under 0.06 mm (measured +0.03 / +0.05 mm); with the correction
    taken out of the same detector, over 0.08 mm (+0.10 / +0.14 mm)."""
    import wheelsink.detector as detector
    from sim.vision_error_study import COLOURS_RGB, draw_poses, run_frames

    pose = draw_poses(6, 3)[4]

    def mean_error_mm():
        rows = [r for r in run_frames(soil, pose, 45.0, 0.2, 11, frames=16, colour_rgb=COLOURS_RGB[0])
                if r["status"] == "ok"]
        strip = np.array([r["view_sinkage_m"] * r["radius_px"] / R / r["g"] for r in rows])
        err = np.array([r["meas_sinkage_m"] - r["view_sinkage_m"] for r in rows])
        assert (strip < 3.0).sum() >= 8
        return 1e3 * err[strip < 3.0].mean()

    corrected = mean_error_mm()
    monkeypatch.setattr(detector, "thin_strip_px", lambda *args: 0.0)
    raw = mean_error_mm()
    assert abs(corrected) < 0.06, (corrected, raw)
    assert raw > 0.08, (corrected, raw)
