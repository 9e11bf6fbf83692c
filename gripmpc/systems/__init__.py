"""Drake systems for grip-force control, the handover scene and its diagram (pydrake).

Names are imported on first use, so ``import gripmpc.systems`` stays cheap and each module loads alone.
"""

import importlib

_EXPORTS = {
    "GripForcePredictor": "predictor",
    "PredictorConfig": "predictor",
    "ReleaseTrigger": "release",
    "ReleaseTriggerConfig": "release",
    "GripController": "controller",
    "DirectGripCommand": "direct_command",
    "POLICIES": "policies",
    "ReleasePolicyConfig": "policies",
    "HoldRelease": "policies",
    "ThresholdRelease": "policies",
    "RampRelease": "policies",
    "LoadShareRelease": "policies",
    "make_release_policy": "policies",
    "WristForceTorqueSensor": "sensors",
    "GripActuator": "actuator",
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
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
