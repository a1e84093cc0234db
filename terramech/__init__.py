"""Wheel-soil physics: Bekker / Wong-Reece rigid-wheel model, vectorised, with a soil library.

Public surface (SI units throughout: m, rad, N, Pa, N m)::

    from terramech import Soil, Wheel, solve_load, wheel_forces, load_soil, bekker_static_sinkage

``terramech.symbolic`` (casadi expressions from the same equations) and ``terramech.bench``
(speed against a scipy reference) load on first access, so ``import terramech`` stays light.
"""
from __future__ import annotations

import importlib

from .equations import DEFAULT_NODES
from .errors import SoilConfigError, TerramechError
from .forces import (
    ForceResult,
    bekker_static_sinkage,
    sinkage_from_theta1,
    stress_profile,
    theta1_from_sinkage,
    theta2_from_rebound,
    wheel_forces,
)
from .library import list_soils, list_wheels, load_soil, load_wheel, soil_config_dir, wheel_config_dir
from .params import Soil, Wheel
from .solve import STATUS_REASONS, LoadSolution, LoadStatus, solve_load

__all__ = [
    "Soil",
    "Wheel",
    "wheel_forces",
    "ForceResult",
    "stress_profile",
    "solve_load",
    "LoadSolution",
    "LoadStatus",
    "STATUS_REASONS",
    "bekker_static_sinkage",
    "theta2_from_rebound",
    "sinkage_from_theta1",
    "theta1_from_sinkage",
    "load_soil",
    "list_soils",
    "load_wheel",
    "list_wheels",
    "soil_config_dir",
    "wheel_config_dir",
    "TerramechError",
    "SoilConfigError",
    "DEFAULT_NODES",
]

_LAZY_SUBMODULES = ("symbolic", "bench", "reference")


def __getattr__(name: str):
    if name in _LAZY_SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
