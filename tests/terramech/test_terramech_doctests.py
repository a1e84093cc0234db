"""The examples in the docstrings run and give the numbers they show."""
import doctest

import pytest

import terramech.forces
import terramech.solve
import terramech.symbolic


@pytest.mark.parametrize("module", [terramech.forces, terramech.solve, terramech.symbolic])
def test_docstring_examples(module):
    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0
