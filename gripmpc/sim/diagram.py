"""build_handover_diagram: the simulated robot-to-human handover as one Drake Diagram.

The builder calls one function per part, each usable in a diagram of your own (in the manner of
``manipulation``'s ``MakeHardwareStation``); the two that add the robot's controller live with its systems
in :mod:`gripmpc.systems.builders`, so the controller behind LCM wires them the same way:

* :func:`add_handover_plant`: the MultibodyPlant with the giver gripper (welded at the wrist), the baton and
  the taker's hand;
* :func:`add_taker`: the taker (``scenario.taker.model``: a reacting ``human`` or the ``scripted`` one);
* :func:`add_wrist_sensing`: the wrist force/torque sensor and the release trigger;
* :func:`gripmpc.systems.builders.add_release_policy`: the grip reference
  (``scenario.controller.release_policy``: the learned ``lstm`` forecast, or ``threshold``, ``loadshare``,
  ``ramp``, ``hold``);
* :func:`gripmpc.systems.builders.add_grip_control`: the controller (``scenario.controller.grip_controller``:
  the ``mpc``, or ``direct``, the reference straight to the actuator) and the grip actuator driving the
  giver's fingers;
* :func:`gripmpc.sim.recording.add_recorder`: the ground-truth monitor and the loggers.

Signal flow (every port connected by name; every loop closes through state, so there is no algebraic loop)::

    plant.reaction_forces -> wrist_sensor -> wrench -+-> release_trigger -> release -+-> release_policy
                                                     +-> release_policy -> grip_force_reference -+
                                                     +-> grip_controller <-- reference, release
    grip_controller.grip_force_command -> grip_actuator -> finger_forces -> plant (giver actuation)
                                          grip_actuator.grip_force -> grip_controller.grip_force_measured
    plant (taker state, contact results) -> taker -> desired_state, actuation -> plant (taker)
    plant.contact_results, body_poses, body_spatial_velocities -> handover_monitor (ground truth, logged)

Rates: plant every ``plant_config.time_step``; sensor, trigger, policy, controller and actuator 1/120 s (the
actuator at the MPC's own dt, so both use the same discrete actuator model); the human taker 1/120 s, the
scripted taker every plant step; loggers ``scenario.output.log_period``.
"""

import dataclasses as dc

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem

from gripmpc.sim.recording import Recorder, add_recorder, taker_signals
from gripmpc.sim.scenario import HandoverScenario, validate_scenario
from gripmpc.sim.scene import (
    HandoverScene,
    add_handover_scene,
    set_baton_mass_properties,
    set_default_poses,
)
from gripmpc.sim.sensors import WristForceTorqueSensor
from gripmpc.systems.actuator import GripActuator
from gripmpc.systems.builders import add_grip_control, add_release_policy
from gripmpc.systems.release import ReleaseTrigger


@dc.dataclass
class HandoverDiagram:
    """Handles of a built handover diagram (see :func:`build_handover_diagram`).

    Attributes:
        diagram: the Diagram (named ``handover``).
        scenario: the scenario it was built from (a copy).
        plant, scene_graph: the MultibodyPlant (finalized) and its SceneGraph.
        scene: model handles (instances, wrist weld, joints, X_WG).
        sensor, trigger, policy, controller, actuator, taker: the named systems ``wrist_sensor``,
            ``release_trigger``, ``release_policy``, ``grip_controller`` (a GripController or a
            DirectGripCommand), ``grip_actuator``, ``taker``.
        recorder: the ground-truth monitor and the loggers (:class:`gripmpc.sim.recording.Recorder`).
        visualizer: the MeshcatVisualizer, or None without meshcat.
    """

    diagram: Diagram
    scenario: HandoverScenario
    plant: MultibodyPlant
    scene_graph: object
    scene: HandoverScene
    sensor: WristForceTorqueSensor
    trigger: ReleaseTrigger
    policy: LeafSystem
    controller: LeafSystem
    actuator: GripActuator
    taker: LeafSystem
    recorder: Recorder
    visualizer: MeshcatVisualizer | None = None

    def create_context(self):
        """A default diagram context with the scenario's baton mass and inertia applied to the plant.

        Use this (not ``diagram.CreateDefaultContext()``, which has the SDF's nominal 0.8 kg baton).
        """
        context = self.diagram.CreateDefaultContext()
        self.apply_scenario(context)
        return context

    def apply_scenario(self, context) -> None:
        """Apply the scenario's baton mass properties to a diagram context (e.g. after SetRandomContext)."""
        s = self.scenario
        plant_context = self.plant.GetMyMutableContextFromRoot(context)
        set_baton_mass_properties(
            self.plant,
            plant_context,
            self.scene,
            mass=s.baton.mass,
            radius=s.baton.radius,
            length=s.baton.length,
        )


def taker_gains(scenario: HandoverScenario) -> tuple[float, float]:
    """Stiffness [N/m] and damping [N s/m] of the taker hand's carriage (its arm impedance)."""
    if scenario.taker.model == "human":
        return scenario.taker.human.stiffness, scenario.taker.human.damping
    return scenario.taker.scripted.stiffness, scenario.taker.scripted.damping


def add_handover_plant(builder: DiagramBuilder, scenario: HandoverScenario):
    """Add the plant (giver gripper welded at the wrist, baton, taker hand), set its default poses, finalize.

    Returns:
        (plant, scene_graph, scene).

    Raises:
        ValueError: if the plant config is not discrete, or a size, mu or gain is out of range (named).
    """
    s = scenario
    plant, scene_graph = AddMultibodyPlant(config=s.plant_config, builder=builder)
    if not plant.time_step() > 0:
        raise ValueError("scenario.plant_config.time_step: must be > 0 (a discrete plant)")
    kp, kd = taker_gains(s)
    scene = add_handover_scene(
        plant,
        scene_graph,
        baton_radius=s.baton.radius,
        baton_length=s.baton.length,
        mu=s.baton.mu,
        taker_kp=kp,
        taker_kd=kd,
    )
    start_x, grasp_height, open_width = (
        (s.taker.human.start_x, s.taker.human.grasp_height, s.taker.human.open_width)
        if s.taker.model == "human"
        else (s.taker.scripted.start_x, s.taker.scripted.grasp_height, s.taker.scripted.open_width)
    )
    set_default_poses(
        plant,
        scene,
        baton_radius=s.baton.radius,
        baton_grip_offset=s.baton.grip_offset,
        taker_start=(start_x, 0.0, grasp_height),
        taker_open=open_width,
    )
    plant.Finalize()
    return plant, scene_graph, scene


_HAND_BODIES = ("palm", "left_finger", "right_finger")
"""The taker-hand bodies the z carriage carries (the x carriage also moves the carriages beneath)."""


def taker_hand_weight(plant: MultibodyPlant, scene: HandoverScene) -> float:
    """Weight [N] the taker's z carriage carries: its palm and fingers."""
    g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
    return g * taker_moving_mass(plant, scene)[1]


def taker_moving_mass(plant: MultibodyPlant, scene: HandoverScene) -> tuple[float, float]:
    """(x, z) masses [kg] the taker's x and z carriages accelerate: every body of the hand instance, and its
    palm and fingers."""
    context = plant.CreateDefaultContext()
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(scene.taker)]
    return (
        sum(b.get_mass(context) for b in bodies),
        sum(b.get_mass(context) for b in bodies if b.name() in _HAND_BODIES),
    )


def add_taker(
    builder: DiagramBuilder, plant: MultibodyPlant, scene: HandoverScene, scenario: HandoverScenario
):
    """Add the taker named ``taker`` and connect it to the plant's taker instance.

    ``human``: :class:`gripmpc.sim.human_taker.HumanTaker`, which feels the baton only through its own
    fingers' contacts and its hand's state. ``scripted``: :class:`gripmpc.sim.taker.ScriptedTaker`, an
    omniscient script that is told the baton's weight and, after an abort, feels through its fingers whether
    the giver has taken the load back. Both read ``touch`` (:class:`gripmpc.sim.contact.TakerTouch`,
    named ``taker_touch``, from the plant's contact results).
    """
    from gripmpc.sim.contact import TakerTouch

    s = scenario
    if s.taker.model == "human":
        from gripmpc.sim.human_taker import HumanTaker

        taker = builder.AddNamedSystem(
            "taker",
            HumanTaker(
                s.taker.human,
                hand_weight=taker_hand_weight(plant, scene),
                moving_mass=taker_moving_mass(plant, scene),
                abort_time=s.taker.abort_time,
            ),
        )
        builder.Connect(plant.get_state_output_port(scene.taker), taker.GetInputPort("hand_state"))
    else:
        from gripmpc.sim.taker import ScriptedTaker

        g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
        taker = builder.AddNamedSystem(
            "taker",
            ScriptedTaker(
                s.taker.scripted,
                baton_weight=s.baton.mass * g,
                hand_weight=taker_hand_weight(plant, scene),
                abort_time=s.taker.abort_time,
                period=plant.time_step(),
            ),
        )
    touch = builder.AddNamedSystem("taker_touch", TakerTouch(plant, scene))
    builder.Connect(plant.get_contact_results_output_port(), touch.GetInputPort("contact_results"))
    builder.Connect(touch.GetOutputPort("touch"), taker.GetInputPort("touch"))
    builder.Connect(taker.GetOutputPort("actuation"), plant.get_actuation_input_port(scene.taker))
    builder.Connect(taker.GetOutputPort("desired_state"), plant.get_desired_state_input_port(scene.taker))
    return taker


def add_wrist_sensing(
    builder: DiagramBuilder, plant: MultibodyPlant, scene: HandoverScene, scenario: HandoverScenario
) -> tuple[WristForceTorqueSensor, ReleaseTrigger]:
    """Add the wrist force/torque sensor (``wrist_sensor``) and the release trigger (``release_trigger``)."""
    s = scenario
    sensor = builder.AddNamedSystem(
        "wrist_sensor",
        WristForceTorqueSensor(
            plant,
            scene.wrist_weld,
            scene.giver,
            internal_period=plant.time_step() or None,  # a continuous plant: point samples
            noise_std=s.sensor.noise_std,
            bias=s.sensor.bias,
            drift_rate=s.sensor.drift_rate,
            quantization=s.sensor.quantization,
            dropout_probability=s.sensor.dropout_probability,
            torque_scale=s.sensor.torque_scale,
            seed=s.random_seed,
            step_sampled=plant.has_sampled_output_ports(),
        ),
    )
    builder.Connect(plant.get_reaction_forces_output_port(), sensor.GetInputPort("reaction_forces"))
    trigger = builder.AddNamedSystem("release_trigger", ReleaseTrigger(s.controller.trigger))
    builder.Connect(sensor.GetOutputPort("wrench"), trigger.GetInputPort("wrench"))
    return sensor, trigger


def _controller_signals(sensor, trigger, policy, controller, actuator, taker) -> dict:
    """The output ports the recorder logs beside the ground truth: what the controller saw and did, and the
    taker's signals, by their ``signals.npz`` names."""
    return {
        "wrench_G": sensor.GetOutputPort("wrench"),
        "release": trigger.GetOutputPort("release"),
        "grip_reference": policy.GetOutputPort("grip_force_reference"),
        "grip_command": controller.GetOutputPort("grip_force_command"),
        "grip_applied": actuator.GetOutputPort("grip_force"),
        **taker_signals(taker),
        **(
            {"controller_status": controller.GetOutputPort("status")}
            if controller.HasOutputPort("status")
            else {}
        ),
    }


def build_handover_diagram(
    scenario: HandoverScenario, *, meshcat: Meshcat | None = None, forecaster=None
) -> HandoverDiagram:
    """Build the handover: plant, taker, wrist sensing, release policy, grip control, recorder.

    Args:
        scenario: the handover (see :class:`HandoverScenario`); not modified.
        meshcat: if given, a MeshcatVisualizer publishing every ``scenario.output.replay_period`` s is added.
        forecaster: for the ``lstm`` policy, an already loaded forecaster (None:
        ``scenario.controller.predictor``'s).

    Returns:
        The diagram and its handles. Make contexts with :meth:`HandoverDiagram.create_context`.

    Raises:
        ValueError: naming the scenario field that is out of range (here or in the systems it configures).
    """
    s = scenario
    validate_scenario(s)
    builder = DiagramBuilder()
    plant, scene_graph, scene = add_handover_plant(builder, s)
    taker = add_taker(builder, plant, scene, s)
    sensor, trigger = add_wrist_sensing(builder, plant, scene, s)
    policy = add_release_policy(builder, s.controller, sensor, trigger, forecaster=forecaster)
    controller, actuator = add_grip_control(
        builder,
        plant.get_actuation_input_port(scene.giver),
        s.controller,
        sensor=sensor,
        trigger=trigger,
        policy=policy,
        true_mu=s.baton.mu,
    )
    signals = _controller_signals(sensor, trigger, policy, controller, actuator, taker)
    recorder = add_recorder(builder, plant, scene_graph, scene, signals=signals, period=s.output.log_period)
    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=s.output.replay_period)
        )
    diagram = builder.Build()
    diagram.set_name("handover")
    return HandoverDiagram(
        diagram=diagram,
        scenario=dc.replace(s),
        plant=plant,
        scene_graph=scene_graph,
        scene=scene,
        sensor=sensor,
        trigger=trigger,
        policy=policy,
        controller=controller,
        actuator=actuator,
        taker=taker,
        recorder=recorder,
        visualizer=visualizer,
    )
