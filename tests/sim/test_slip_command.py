"""The limb's slip command reaches the scene only where drive.slip_control is limb (the schedule
stays the default policy), and the scenario key is validated."""
import math

import pytest

from sim import ProbeScene
from sim.scenario import ScenarioError
from sim.scenario import scenario_from_dict as make_scenario


def _commanded_slip(sc, limb_slip, steps=3):
    with ProbeScene(sc) as scene:
        for _ in range(steps):
            scene.step(sc.normal_load_n, limb_slip=limb_slip)
        return scene.truth().slip_command, scene.time_s


def test_default_scenario_follows_the_schedule(data):
    sc = make_scenario(data)
    assert sc.slip_control == "schedule"
    slip, t = _commanded_slip(sc, 0.42)  # the limb's command is ignored under the schedule
    assert slip == pytest.approx(sc.slip_at(t - sc.dt_s))


def test_limb_slip_control_takes_the_command(data):
    data["drive"]["slip_control"] = "limb"
    sc = make_scenario(data)
    slip, _ = _commanded_slip(sc, 0.42)
    assert slip == pytest.approx(0.42)
    slip, t = _commanded_slip(sc, math.nan)  # no command (NaN): the schedule
    assert slip == pytest.approx(sc.slip_at(t - sc.dt_s))


def test_slip_control_key_is_validated(data):
    data["drive"]["slip_control"] = "wheel"
    with pytest.raises(ScenarioError, match=r"drive\.slip_control.*schedule, limb"):
        make_scenario(data)
