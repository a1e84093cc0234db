"""Shared fixtures of the terramech tests."""
import pytest

import terramech as tm


@pytest.fixture(scope="session")
def probe_wheel():
    return tm.load_wheel("probe_wheel")


@pytest.fixture(scope="session")
def azimi():
    return tm.load_soil("azimi2013_sand"), tm.load_wheel("azimi2013_wheel")
