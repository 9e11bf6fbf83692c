"""The simulated handover around the robot's systems (pydrake): the scene and its model files, the scenario,
the diagram, the wrist sensor, the takers, the recording and its judge's inputs, plots, the viewer, and the
stand-in robot speaking LCM.

It uses :mod:`gripmpc.systems` (what runs on the robot); neither that nor :mod:`gripmpc.hardware` imports
this package. Names are imported on first use, so ``import gripmpc.sim`` stays cheap and each module loads
alone.
"""

import importlib

_EXPORTS = {
    "WristForceTorqueSensor": "sensors",
    "ScriptedTaker": "taker",
    "TakerConfig": "taker",
    "HumanTaker": "human_taker",
    "HumanTakerConfig": "human_taker",
    "TakerTouch": "contact",
    "HandoverScenario": "scenario",
    "load_scenario": "scenario",
    "build_handover_diagram": "diagram",
    "HandoverDiagram": "diagram",
    "configure_parser": "scene",
    "simulate": "run",
    "HandoverResult": "run",
    "StandIn": "standin",
    "build_standin_diagram": "standin",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
