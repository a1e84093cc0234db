"""Passability for the rover's path planner and the limb's force setpoint.

Public surface (SI units inside; slopes in rad, ``*_deg`` only at the CLI)::

    from planner import (RoverConfig, load_rover, PassabilityModel, SoilBelief, Verdict,
                         Thresholds, PassabilityMap, ForceSetpoint, ForceMPC, baseline_load)
    from planner import OnboardChain, LimbSample   # the rover's per-frame chain (no PyBullet)

Submodules load on first access so ``import planner`` stays light (no casadi, no terramech
until used): ``planner.rover``, ``planner.passability``, ``planner.map``, ``planner.setpoint``,
``planner.estimate_file``, ``planner.bench``, ``planner.onboard``, ``planner.excitation``. The ``wheelsink`` commands
over these (``assess``, ``passability``) are in :mod:`wheelsink.cli`.
"""
from __future__ import annotations

import importlib

from .errors import PlannerError, RoverConfigError

_EXPORTS = {
    "RoverConfig": "rover", "load_rover": "rover", "list_rovers": "rover", "rover_config_dir": "rover",
    "PassabilityModel": "passability", "SoilBelief": "passability", "belief_at_width": "passability",
    "Verdict": "passability",
    "Thresholds": "passability", "WidthTransfer": "passability", "Assessment": "passability",
    "WheelPrediction": "passability", "assess": "passability", "verdict_codes": "passability",
    "PassabilityMap": "map", "FusionConfig": "map", "MapQuery": "map", "PathCheck": "map",
    "ForceSetpoint": "setpoint", "SetpointConfig": "setpoint", "SetpointCommand": "setpoint",
    "baseline_load": "setpoint", "ForceMPC": "setpoint", "AdmittanceController": "setpoint",
    "ControllerLimits": "setpoint", "simulate_force_tracking": "setpoint",
    "time_queries": "bench", "time_controller_step": "bench",
    "ExcitationDesign": "excitation", "DesignChoice": "excitation",
    "belief_from_json": "estimate_file", "mixture_from_json": "estimate_file",
    "OnboardChain": "onboard", "LimbSample": "onboard", "ChainStep": "onboard",
}
_SUBMODULES = ("rover", "passability", "map", "setpoint", "estimate_file", "bench", "errors", "onboard",
               "excitation")

__all__ = ["PlannerError", "RoverConfigError", *_EXPORTS]


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
