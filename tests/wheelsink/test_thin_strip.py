"""The thin-strip sinkage bias a hard-edged frame reports (wheelsink.uncertainty.thin_strip_bias_m).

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
    with open(DATA, newline="") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    a = {k: np.array([float(r[k]) for r in rows]) for k in
         ("g", "radius_px", "view_sinkage_m", "meas_sinkage_m", "meas_theta1_rad", "meas_theta2_rad")}
    bias = np.array([thin_strip_bias_m(radius_px=a["radius_px"][i], entry_angle_rad=a["meas_theta1_rad"][i],
                                       departure_angle_rad=a["meas_theta2_rad"][i], wheel_radius_m=R,
                                       view_px_per_camera_px=a["g"][i]) for i in range(len(rows))])
    strip_px = a["view_sinkage_m"] * a["radius_px"] / R / a["g"]
    return strip_px, a["meas_sinkage_m"] - a["view_sinkage_m"], bias


def test_held_out_frames_bias_is_within_the_considered_amplitude():
    """Where the strip is under 3 camera px the measured sinkage is too deep on average, by
    less than twice the reported 1-sigma amplitude (measured: 1.0, 0.59 and 0.68 of it in the
    bands below 1.5, 1.5-2 and 2-3 px); deeper, the mean error is under 0.05 mm and the
    reported amplitude under 0.04 mm."""
    strip, err, bias = _held_out()
    for lo, hi in ((0.0, 1.5), (1.5, 2.0), (2.0, 3.0)):
        sel = (strip >= lo) & (strip < hi)
        assert sel.sum() >= 10
        assert 0.0 < err[sel].mean() < 2.0 * bias[sel].mean(), (lo, hi, err[sel].mean(), bias[sel].mean())
    deep = strip >= 3.0
    assert abs(err[deep].mean()) < 0.05e-3
    assert bias[deep].mean() < 0.04e-3
