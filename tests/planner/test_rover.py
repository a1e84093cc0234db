"""Rover config loader: library file, one-line errors naming file and key."""
import pytest

from planner import RoverConfigError
from planner.rover import RoverConfig, list_rovers, load_rover

GOOD = """wheel_radius_m: 0.125
wheel_width_m: 0.16
wheel_load_n: 170
n_wheels: 6
sinkage_limit_frac: 0.3
torque_limit_nm: 12
"""


def test_reference_rover():
    assert "reference_rover" in list_rovers()
    r = load_rover("reference_rover")
    assert r.n_driven_wheels == 6 and r.slip_limit == 0.4
    assert r.sinkage_limit_m == pytest.approx(0.3 * 0.125)


def test_defaults(tmp_path):
    p = tmp_path / "r.yaml"
    p.write_text(GOOD)
    r = load_rover(p)
    assert r.slip_limit == 0.4 and r.n_driven_wheels == 6 and r.drawbar_pull_margin_frac == 0.0
    assert r.ground_clearance_m is None and r.name == "r"


@pytest.mark.parametrize("edit, key", [
    (lambda t: t.replace("torque_limit_nm: 12\n", ""), "torque_limit_nm"),
    (lambda t: t.replace("wheel_load_n: 170", "wheel_load_n: -170"), "wheel_load_n"),
    (lambda t: t.replace("wheel_width_m: 0.16", "wheel_width_m: fast"), "wheel_width_m"),
    (lambda t: t + "slip_limit: 0.95\n", "slip_limit"),
    (lambda t: t + "n_driven_wheels: 7\n", "n_driven_wheels"),
    (lambda t: t + "colour: red\n", "colour"),
    (lambda t: t.replace("n_wheels: 6", "n_wheels: 2.5"), "n_wheels"),
])
def test_errors_name_file_and_key(tmp_path, edit, key):
    p = tmp_path / "bad.yaml"
    p.write_text(edit(GOOD))
    with pytest.raises(RoverConfigError) as info:
        load_rover(p)
    msg = str(info.value)
    assert str(p) in msg and key in msg and "\n" not in msg


def test_direct_constructor_validates():
    with pytest.raises(RoverConfigError, match="torque_limit_nm"):
        RoverConfig(wheel_radius_m=0.1, wheel_width_m=0.1, wheel_load_n=10, n_wheels=4, sinkage_limit_frac=0.3,
                    torque_limit_nm=-1.0)
