"""HumanTaker in the real scene: grip rise in human time, grip-load coupling, no knowledge of the weight,
a clean transfer with a well-timed release, a tug when the giver never lets go, a sinking or dropped baton
when the giver lets go too early, a weak taker, abort and come-back.

A small stand-in giver (test-only, :class:`StandInGiver`) drives the giver's fingers directly: it holds with
a constant grip and, depending on its mode, releases when the taker's grip passes a threshold, at once on the
taker's first touch, or never.
"""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import VectorLogSink

from gripmpc.systems.contact import TakerTouch
from gripmpc.systems.human_taker import (
    HumanTaker,
    HumanTakerConfig,
    TakerPhase,
    validate_human_taker,
)
from gripmpc.systems.scenario import _plant_config
from gripmpc.systems.scene import add_handover_scene, set_baton_mass_properties, set_default_poses

G = 9.81
DT = 1.0 / 120.0


class StandInGiver(LeafSystem):
    """Giver fingers for tests: squeeze ``hold`` [N] per finger, then release (linear ramp to 0 over
    ``release_duration`` s) once triggered: ``when`` = "grip" (the taker's grip_force >= ``at_grip``), "touch"
    (the taker's first touch) or "never". Below 1 N the fingers open with 2 N. Output: giver actuation (2)."""

    def __init__(self, hold=20.0, when="grip", at_grip=15.0, release_duration=0.3):
        super().__init__()
        self._hold, self._when, self._at, self._duration = hold, when, at_grip, release_duration
        self._grip = self.DeclareVectorInputPort("taker_grip", 1)
        self._touch = self.DeclareVectorInputPort("touch", 4)
        self._start = self.DeclareDiscreteState(np.array([np.inf]))  # release start [s]
        self._forces = self.DeclareDiscreteState(np.array([-hold, hold]))
        self.DeclarePeriodicDiscreteUpdateEvent(DT, 0.0, self._update)
        self.DeclareStateOutputPort("finger_forces", self._forces)

    def _update(self, context, state):
        t, start = context.get_time(), context.get_discrete_state(self._start).GetAtIndex(0)
        fire = (self._when == "grip" and self._grip.Eval(context)[0] >= self._at) or (
            self._when == "touch" and self._touch.Eval(context)[3] > 0
        )
        if np.isinf(start) and fire:
            start = t
            state.get_mutable_vector(self._start).SetAtIndex(0, t)
        s = 0.0 if t < start else (1.0 if self._duration == 0 else min(1.0, (t - start) / self._duration))
        g = self._hold * (1.0 - s)
        state.get_mutable_vector(self._forces).SetFromVector([-g, g] if g >= 1.0 else [2.0, -2.0])


def run(mass=0.8, config=None, giver=None, abort_time=None, duration=3.0):
    """Simulate the scene with a HumanTaker and a StandInGiver; return logged signals as a dict of arrays."""
    config = config or HumanTakerConfig()
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(_plant_config(), builder)
    taker = HumanTaker(config, hand_weight=0.5 * G, abort_time=abort_time)
    kp, kd = taker.pd_gains
    scene = add_handover_scene(plant, scene_graph, taker_kp=kp, taker_kd=kd)
    set_default_poses(
        plant,
        scene,
        baton_radius=0.02,
        baton_grip_offset=0.07,
        taker_start=(config.start_x, 0.0, config.grasp_height),
        taker_open=config.open_width,
    )
    plant.Finalize()
    builder.AddNamedSystem("human_taker", taker)
    touch = builder.AddNamedSystem("taker_touch", TakerTouch(plant, scene))
    giver = builder.AddNamedSystem("giver", giver or StandInGiver())
    builder.Connect(plant.get_contact_results_output_port(), touch.GetInputPort("contact_results"))
    builder.Connect(touch.GetOutputPort("touch"), taker.GetInputPort("touch"))
    builder.Connect(plant.get_state_output_port(scene.taker), taker.GetInputPort("hand_state"))
    builder.Connect(taker.GetOutputPort("actuation"), plant.get_actuation_input_port(scene.taker))
    builder.Connect(taker.GetOutputPort("desired_state"), plant.get_desired_state_input_port(scene.taker))
    builder.Connect(giver.GetOutputPort("finger_forces"), plant.get_actuation_input_port(scene.giver))
    builder.Connect(taker.GetOutputPort("grip_force"), giver.GetInputPort("taker_grip"))
    builder.Connect(touch.GetOutputPort("touch"), giver.GetInputPort("touch"))
    sources = {
        "touch": touch.GetOutputPort("touch"),
        "grip": taker.GetOutputPort("grip_force"),
        "phase": taker.GetOutputPort("phase"),
        "actuation": taker.GetOutputPort("actuation"),
        "hand": plant.get_state_output_port(scene.taker),
        "baton": plant.get_state_output_port(scene.baton),
        "giver": giver.GetOutputPort("finger_forces"),
    }
    sinks = {}
    for name, port in sources.items():
        sinks[name] = builder.AddSystem(VectorLogSink(port.size(), DT))
        builder.Connect(port, sinks[name].get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    set_baton_mass_properties(
        plant, plant.GetMyMutableContextFromRoot(root), scene, mass=mass, radius=0.02, length=0.30
    )
    simulator.AdvanceTo(duration)
    out = {name: sink.FindLog(root).data().T.copy() for name, sink in sinks.items()}
    out["t"] = sinks["touch"].FindLog(root).sample_times().copy()
    out["mass"] = mass
    # Derived: baton centre height, hand height, baton height relative to the hand (slip), first touch.
    out["baton_z"] = out["baton"][:, 6]
    out["baton_x"] = out["baton"][:, 4]
    out["hand_x"], out["hand_z"] = out["hand"][:, 0], out["hand"][:, 2]
    out["rel_z"] = out["baton_z"] - out["hand_z"]
    touching = out["touch"][:, 3] > 0
    out["t_touch"] = out["t"][np.argmax(touching)] if touching.any() else np.nan
    return out
