"""Shared helpers for the PyBullet scene tests."""
import copy

import pytest
import yaml

from sim.scenario import default_scenario_path, scenario_from_dict


@pytest.fixture(scope="session")
def default_data():
    return yaml.safe_load(default_scenario_path().read_text())


@pytest.fixture
def data(default_data):
    """A fresh copy of the default scenario dict to modify."""
    return copy.deepcopy(default_data)


def make_scenario(d, source="<test>"):
    return scenario_from_dict(d, source=source)
