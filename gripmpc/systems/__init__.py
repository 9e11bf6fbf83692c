"""Drake systems that run on the robot: the grip-force predictor, release trigger and policies, the grip
controller, the direct command, the actuator model, frames, and the builders that wire them (pydrake).

The simulation around them (scene, scenario, diagram, takers) is :mod:`gripmpc.sim`; nothing here imports it.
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
    "GripActuator": "actuator",
    "add_release_policy": "builders",
    "add_grip_control": "builders",
    "make_grip_actuator": "builders",
    "controller_config": "builders",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
