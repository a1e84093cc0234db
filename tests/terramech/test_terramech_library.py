"""Every soil and wheel config loads; bad files fail with one line naming file and key."""
import math

import numpy as np
import pytest
import yaml

import terramech as tm

GOOD = {
    "citation": "test", "form": "bekker", "category": "sand",
    "units": {"kc": "kN/m^(n+1)", "kphi": "kN/m^(n+2)", "c": "kPa", "phi": "deg", "K": "m"},
    "n": 1.1, "kc": 0.99, "kphi": 1528.43, "c": 1.04, "phi": 28, "K": 0.025, "K_source": "published",
    "c1": 0.43, "c2": 0.32, "c1_c2_source": "default: test",
}


def _write(tmp_path, data, name="soil.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("name", tm.list_soils())
def test_every_soil_file_loads(name):
    soil = tm.load_soil(name)
    assert soil.name == name and soil.citation
    raw = yaml.safe_load((tm.soil_config_dir() / f"{name}.yaml").read_text())
    assert raw["form"] == soil.form
    # The file's own words decide which values are defaults.
    assert ("K" in soil.defaulted) == raw["K_source"].startswith("default")
    assert ("c1" in soil.defaulted) == raw["c1_c2_source"].startswith("default")


def test_library_covers_every_set_in_soils_md():
    assert len(tm.list_soils()) == 15 + 3 + 4 + 3


def test_si_conversion_of_published_units():
    dry = tm.load_soil("wong2008_dry_sand_lll")  # kN/m^(n+1), kN/m^(n+2), kPa, deg
    assert (dry.kc, dry.kphi, dry.c) == pytest.approx((990.0, 1528430.0, 1040.0))
    assert dry.phi_rad == pytest.approx(math.radians(28.0))
    loose = tm.load_soil("wong_reece1967_loose_sand")  # psi, lbf/in^3, in
    assert loose.c == pytest.approx(0.12 * 6894.757293168361)
    assert loose.k2 == pytest.approx(2.0 * 4.4482216152605 / 0.0254**3)
    assert loose.K == pytest.approx(1.5 * 0.0254)
    mars = tm.load_soil("mars_simulant_zhou2023")
    assert (mars.n0, mars.n1) == (0.92, 0.5)


def test_wheels_load():
    probe = tm.load_wheel("probe_wheel")
    assert probe.radius_m == pytest.approx(0.080)
    assert probe.width_m == pytest.approx(0.0533)
    azimi = tm.load_wheel("azimi2013_wheel")
    assert (azimi.radius_m, azimi.width_m) == pytest.approx((0.15, 0.10))


def test_good_file_by_path(tmp_path):
    soil = tm.load_soil(_write(tmp_path, GOOD))
    assert soil.defaulted == ("c1", "c2")
    assert soil.kc == pytest.approx(990.0)


@pytest.mark.parametrize(
    "change, key, what",
    [
        ({"n": 0.0}, "n", "outside the allowed range"),
        ({"n": -0.5}, "n", "outside the allowed range"),
        ({"phi": 90}, "phi", "outside the allowed range"),
        ({"phi": 0}, "phi", "outside the allowed range"),
        ({"kc": -1.0}, "kc", "outside the allowed range"),
        ({"kphi": -3.0}, "kphi", "outside the allowed range"),
        ({"c": -1.0}, "c", "outside the allowed range"),
        ({"K": 0.0}, "K", "outside the allowed range"),
        ({"kphi": "soft"}, "kphi", "expected a number"),
        ({"colour": "red"}, "colour", "unknown key"),
        ({"form": "wong"}, "form", "expected one of"),
        ({"k1": 5.0}, "k1", "not a parameter of the bekker form"),
        ({"units": {**GOOD["units"], "c": "bar"}}, "units.c", "expected one of"),
        ({"K_source": "guess"}, "K_source", "expected 'published' or 'default"),
        ({"n0": 1.0}, "n", "give exactly one of n"),
        ({"category": "rock"}, "category", "expected one of"),
    ],
)
def test_bad_file_names_file_and_key(tmp_path, change, key, what):
    path = _write(tmp_path, {**GOOD, **change})
    with pytest.raises(tm.SoilConfigError) as info:
        tm.load_soil(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: key '{key}'")
    assert what in message


@pytest.mark.parametrize("missing", ["citation", "n", "kc", "c", "phi", "K", "c1", "c2", "K_source"])
def test_missing_key_is_an_error(tmp_path, missing):
    data = {k: v for k, v in GOOD.items() if k != missing}
    with pytest.raises(tm.SoilConfigError, match=f"key '{missing}': (missing|give exactly one of n )"):
        tm.load_soil(_write(tmp_path, data))


def test_soil_level_check_is_wrapped_with_the_file(tmp_path):
    path = _write(tmp_path, {**GOOD, "c1": 0.8, "c2": 0.5})
    with pytest.raises(tm.SoilConfigError, match=rf"{path}: c1 \+ c2 = 1\.3"):
        tm.load_soil(path)


def test_bad_wheel_file(tmp_path):
    path = _write(tmp_path, {"citation": "x", "radius_mm": -80, "width_mm": 50, "width_source": "published"},
                  "wheel.yaml")
    with pytest.raises(tm.SoilConfigError, match=rf"{path}: key 'radius_mm'"):
        tm.load_wheel(path)


def test_missing_path_is_an_error(tmp_path):
    with pytest.raises(tm.SoilConfigError, match="soil file not found"):
        tm.load_soil(tmp_path / "absent.yaml")


def test_library_soils_evaluate(probe_wheel):
    """Every library soil gives finite, positive forces on the probe wheel."""
    for name in tm.list_soils():
        f = tm.wheel_forces(theta1_rad=0.4, slip=0.2, soil=tm.load_soil(name), wheel=probe_wheel)
        assert np.isfinite(f.drawbar_pull_n) and f.load_n > 0.0 and f.torque_nm > 0.0, name
