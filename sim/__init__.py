"""sim: the PyBullet probe scene (soil bin, limb, probe wheel, camera) with ground truth.

Public surface (pybullet loads only when a scene is built, so ``import sim`` stays cheap)::

    from sim import load_scenario, ProbeScene
    scene = ProbeScene(load_scenario(None))      # configs/scenarios/default.yaml
    scene.step(normal_force_n, slip)             # one physics step (terramech forces applied)
    frame = scene.render()                       # BGR uint8, ER_TINY_RENDERER, rut refreshed
    truth = scene.truth()                        # FrameTruth: sinkage, angles, centre, patch, forces, slip
    det = wheelsink.Detector(scene.vision_config())

    from sim import run_loop, write_outputs      # the closed loop (frames -> estimate -> setpoint)
    result = run_loop(None); write_outputs(result, "out")

The wheel-soil physics is :mod:`terramech` only; sim holds no soil model of its own.
"""
from __future__ import annotations

import importlib

__all__ = ["Scenario", "ScenarioError", "Patch", "load_scenario", "scenario_from_dict", "default_scenario_path",
           "ProbeScene", "FrameTruth", "time_split", "CameraPose", "LimbCamera", "TINY_RENDERER_OFFSET_PX",
           "run_loop", "write_outputs", "LoopResult"]

_WHERE = {
    "Scenario": "scenario", "ScenarioError": "scenario", "Patch": "scenario", "load_scenario": "scenario",
    "scenario_from_dict": "scenario", "default_scenario_path": "scenario",
    "ProbeScene": "scene", "FrameTruth": "scene", "time_split": "scene",
    "CameraPose": "camera", "LimbCamera": "camera", "TINY_RENDERER_OFFSET_PX": "camera",
    "run_loop": "loop", "write_outputs": "loop", "LoopResult": "loop",
}


def __getattr__(name):
    if name in _WHERE:
        value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'sim' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
