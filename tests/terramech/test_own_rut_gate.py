"""OwnRutGate: which frames ride on the probe's own deeper rut, against the contact geometry."""
import math

import numpy as np
import pytest

from terramech import OwnRutGate, TerramechError

R = 0.08
DX = 0.003  # carriage travel per frame, m (3 cm/s at 10 Hz)


def _theta1(z):
    return math.acos(1.0 - z / R)


def _run(gate, sinkages, theta2_rad=math.radians(20.0)):
    return [gate.update(k * DX, _theta1(z), theta2_rad) for k, z in enumerate(sinkages)]


def test_steady_and_rising_runs_are_never_flagged():
    gate = OwnRutGate(R)
    assert not any(_run(gate, [0.02] * 40))
    gate = OwnRutGate(R)
    assert not any(_run(gate, 0.02 + 1e-4 * np.arange(60)))  # deeper every frame: fresh soil ahead
    gate = OwnRutGate(R)
    assert not any(_run(gate, 0.02 * (1 + 0.005 * np.sin(np.arange(60)))))  # within the tolerance


def test_a_load_drop_is_flagged_for_one_departure_length():
    """After the sinkage falls from 25 to 18 mm, frames are flagged while a position passed at
    25 mm lies inside [x - R sin theta2, x]: ceil(R sin theta2 / dx) - 1 frames, here 9."""
    th2 = math.radians(20.0)
    gate = OwnRutGate(R)
    flags = _run(gate, [0.025] * 20 + [0.018] * 30, th2)
    assert not any(flags[:20])
    n_expected = math.ceil(R * math.sin(th2) / DX) - 1
    assert flags[20:20 + n_expected] == [True] * n_expected
    assert not any(flags[20 + n_expected:])


def test_missing_values_are_neither_recorded_nor_flagged():
    gate = OwnRutGate(R)
    for k in range(5):
        gate.update(k * DX, _theta1(0.025), math.radians(20.0))
    assert not gate.update(math.nan, _theta1(0.01), math.radians(20.0))
    assert not gate.update(6 * DX, math.nan, math.radians(20.0))
    assert gate.update(7 * DX, _theta1(0.018), math.nan)  # theta2 unknown: theta1 bounds the region


def test_bad_arguments():
    with pytest.raises(TerramechError, match="radius_m"):
        OwnRutGate(0.0)
    with pytest.raises(TerramechError, match="tolerance_m"):
        OwnRutGate(R, tolerance_m=-1.0)
