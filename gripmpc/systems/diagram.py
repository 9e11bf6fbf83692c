"""build_handover_diagram: the simulated robot-to-human handover as one Drake Diagram.

Signal flow (every port connected by name; every loop closes through state, so there is no algebraic loop)::

    plant.reaction_forces -> wrist_sensor -> wrench -+-> release_trigger -> release -> grip_force_predictor
                                                     +-> grip_force_predictor -> grip_force_reference -+
                                                     +-> grip_controller <-----------------------------+
    grip_controller.grip_force_command -> grip_actuator -> finger_forces -> plant (giver actuation)
                                          grip_actuator.grip_force -> grip_controller.grip_force_measured
    scripted_taker -> actuation, desired_state -> plant (taker)
    plant.contact_results, body_poses -> handover_monitor (ground truth for metrics)

Rates: plant and taker script every ``plant_config.time_step`` (default 1/120 s, SAP); sensor, trigger,
predictor, controller and actuator 1/120 s (the actuator at the MPC's own dt, so both use the same discrete
actuator model); loggers ``scenario.log_period``.
"""

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, ContactResults, MultibodyPlant
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import VectorLogSink

from gripmpc.systems.actuator import GripActuator
from gripmpc.systems.controller import GripController
from gripmpc.systems.predictor import GripForcePredictor
from gripmpc.systems.release import ReleaseTrigger
from gripmpc.systems.scenario import HandoverScenario
from gripmpc.systems.scene import (
    HandoverScene,
    add_handover_scene,
    set_baton_mass_properties,
    set_default_poses,
)
from gripmpc.systems.sensors import WristForceTorqueSensor
from gripmpc.systems.taker import ScriptedTaker, validate_taker

MONITOR_NAMES = (
    "p_GB_x",
    "p_GB_y",
    "p_GB_z",  # baton centre in G [m]
    *(f"R_GB_{i}{j}" for i in range(3) for j in range(3)),  # baton orientation in G (row-major)
    "F_giver_x",
    "F_giver_y",
    "F_giver_z",  # net contact force of the giver's fingers on the baton, in G [N]
    "F_taker_x",
    "F_taker_y",
    "F_taker_z",  # net contact force of the taker's fingers on the baton, in G [N]
    "n_giver",
    "n_taker",  # number of contact points baton-giver fingers, baton-taker fingers
    "squeeze_giver",  # mean |y_G| normal force of the giver's two fingers on the baton [N]
    "p_WB_z",  # baton centre height in W [m]
)
"""Entries of the ``handover_monitor`` output, in order."""


class HandoverMonitor(LeafSystem):
    """Ground truth of the handover from the plant, for metrics and plots (never fed back).

    Input ports:
        contact_results: abstract ContactResults of the plant (point contact).
        body_poses: abstract std::vector<RigidTransform>, the plant's body poses in W.
    Output ports:
        truth: (len(MONITOR_NAMES),) see :data:`MONITOR_NAMES` (forces the fingers apply to the baton, in G).
    """

    def __init__(self, plant: MultibodyPlant, scene: HandoverScene):
        super().__init__()
        self._baton = int(scene.baton_body.index())
        finger = {
            (m, n): int(plant.GetBodyByName(n, m).index())
            for m in (scene.giver, scene.taker)
            for n in ("left_finger", "right_finger")
        }
        # body index -> (0: giver left, 1: giver right, 2: taker)
        self._role = {
            finger[(scene.giver, "left_finger")]: 0,
            finger[(scene.giver, "right_finger")]: 1,
            finger[(scene.taker, "left_finger")]: 2,
            finger[(scene.taker, "right_finger")]: 2,
        }
        self._R_GW = scene.X_WG.rotation().inverse().matrix()
        self._X_GW = scene.X_WG.inverse()
        self._contacts = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults())
        )
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()] * plant.num_bodies())
        )
        self.DeclareVectorOutputPort("truth", len(MONITOR_NAMES), self._calc)

    def _calc(self, context, output: BasicVector):
        results = self._contacts.Eval(context)
        X_WB = self._poses.Eval(context)[self._baton]
        X_GB = self._X_GW @ X_WB
        # Per contact only the binding calls; the sums are one numpy expression over all contacts.
        baton, role_of = self._baton, self._role.get
        roles, signs, forces = [], [], []
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            a, b = int(info.bodyA_index()), int(info.bodyB_index())
            if b == baton:  # contact_force() is the force on B, in W
                role, sign = role_of(a), 1.0
            elif a == baton:
                role, sign = role_of(b), -1.0
            else:
                continue
            if role is None:
                continue
            roles.append(role)
            signs.append(sign)
            forces.append(info.contact_force())
        f_giver_G, f_taker_G = np.zeros(3), np.zeros(3)
        n_giver = n_taker = 0
        squeeze = 0.0
        if roles:
            roles_array = np.array(roles)
            F_G = (
                np.array(forces) * np.array(signs)[:, None]
            ) @ self._R_GW.T  # (k, 3) forces on the baton, in G
            giver = roles_array < 2
            n_giver = int(giver.sum())
            n_taker = len(roles) - n_giver
            f_giver_G = F_G[giver].sum(axis=0)
            f_taker_G = F_G[~giver].sum(axis=0)
            squeeze = 0.5 * float(np.abs(F_G[giver, 1]).sum())  # mean of the two fingers' |y_G| sums
        output.SetFromVector(
            np.concatenate(
                [
                    X_GB.translation(),
                    X_GB.rotation().matrix().ravel(),
                    f_giver_G,
                    f_taker_G,
                    [n_giver, n_taker, squeeze, X_WB.translation()[2]],
                ]
            )
        )


@dc.dataclass
class HandoverDiagram:
    """Handles of a built handover diagram (see :func:`build_handover_diagram`).

    Attributes:
        diagram: the Diagram (named ``handover``).
        scenario: the scenario it was built from (a copy).
        plant, scene_graph: the MultibodyPlant (finalized) and its SceneGraph.
        scene: model handles (instances, wrist weld, joints, X_WG).
        sensor, trigger, predictor, controller, actuator, taker, monitor: the named systems
            ``wrist_sensor``, ``release_trigger``, ``grip_force_predictor``, ``grip_controller``,
            ``grip_actuator``, ``scripted_taker``, ``handover_monitor``.
        loggers: VectorLogSinks by signal name: ``wrench`` (6), ``release`` (1), ``grip_force_reference``
            (70), ``grip_force_command`` (1), ``grip_force`` (1, applied), ``controller_status``,
            ``taker_grip`` (1), ``truth`` (MONITOR_NAMES), all every ``scenario.log_period`` s.
        visualizer: the MeshcatVisualizer, or None without meshcat.
    """

    diagram: Diagram
    scenario: HandoverScenario
    plant: MultibodyPlant
    scene_graph: object
    scene: HandoverScene
    sensor: WristForceTorqueSensor
    trigger: ReleaseTrigger
    predictor: GripForcePredictor
    controller: GripController
    actuator: GripActuator
    taker: ScriptedTaker
    monitor: HandoverMonitor
    loggers: dict[str, VectorLogSink]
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
            mass=s.baton_mass,
            radius=s.baton_radius,
            length=s.baton_length,
        )


def controller_config(scenario: HandoverScenario):
    """The MPC config the giver's controller uses: ``scenario.mpc`` with the true mu if it knows it."""
    return (
        dc.replace(scenario.mpc, mu=scenario.mu) if scenario.controller_knows_mu else dc.replace(scenario.mpc)
    )


def build_handover_diagram(scenario: HandoverScenario, *, meshcat: Meshcat | None = None) -> HandoverDiagram:
    """Build the handover: plant (giver, baton, taker), wrist sensor, release trigger, LSTM predictor, MPC
    controller, grip actuator, scripted taker, ground-truth monitor and loggers.

    Args:
        scenario: the handover (see :class:`HandoverScenario`); not modified.
        meshcat: if given, a MeshcatVisualizer publishing every ``scenario.replay_period`` s is added.

    Returns:
        The diagram and its handles. Make contexts with :meth:`HandoverDiagram.create_context`.

    Raises:
        ValueError: naming the scenario field that is out of range (here or in the systems it configures).
    """
    s = scenario
    for name in ("duration", "baton_mass", "log_period", "replay_period", "hold_grip"):
        value = getattr(s, name)
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"scenario.{name}: expected a finite value > 0, got {value}")
    if not (0.0 <= s.baton_grip_offset < s.baton_length / 2):
        raise ValueError(
            f"scenario.baton_grip_offset: expected 0 <= offset < baton_length/2, got {s.baton_grip_offset}"
        )
    validate_taker(s.taker, s.taker_abort_time)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(config=s.plant_config, builder=builder)
    if not plant.time_step() > 0:
        raise ValueError("scenario.plant_config.time_step: must be > 0 (a discrete plant)")
    scene = add_handover_scene(
        plant,
        scene_graph,
        baton_radius=s.baton_radius,
        baton_length=s.baton_length,
        mu=s.mu,
        taker_kp=s.taker_kp,
        taker_kd=s.taker_kd,
    )
    set_default_poses(
        plant,
        scene,
        baton_radius=s.baton_radius,
        baton_grip_offset=s.baton_grip_offset,
        taker_start=(s.taker.start_x, 0.0, s.taker.grasp_height),
        taker_open=s.taker.open_width,
    )
    plant.Finalize()
    g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
    default_context = plant.CreateDefaultContext()
    hand_mass = sum(
        plant.GetBodyByName(n, scene.taker).get_mass(default_context)
        for n in ("palm", "left_finger", "right_finger")
    )

    sensor = builder.AddNamedSystem(
        "wrist_sensor",
        WristForceTorqueSensor(
            plant,
            scene.wrist_weld,
            scene.giver,
            noise_std=s.sensor_noise_std,
            bias=s.sensor_bias,
            quantization=s.sensor_quantization,
            dropout_probability=s.sensor_dropout_probability,
            torque_scale=s.sensor_torque_scale,
            seed=s.seed,
        ),
    )
    trigger = builder.AddNamedSystem("release_trigger", ReleaseTrigger(s.trigger))
    predictor = builder.AddNamedSystem(
        "grip_force_predictor", GripForcePredictor(dc.replace(s.predictor, hold_grip=s.hold_grip))
    )
    mpc = controller_config(s)
    controller = builder.AddNamedSystem("grip_controller", GripController(mpc, initial_grip=s.hold_grip))
    actuator = builder.AddNamedSystem(
        "grip_actuator",
        GripActuator(
            dt=mpc.dt,
            bandwidth_hz=mpc.actuator_bandwidth_hz,
            damping=mpc.actuator_damping,
            initial_grip=s.hold_grip,
            open_delay=s.finger_open_delay,
            regrip_threshold=s.finger_regrip_threshold,
            open_force=s.finger_open_force,
        ),
    )
    taker = builder.AddNamedSystem(
        "scripted_taker",
        ScriptedTaker(
            s.taker,
            baton_weight=s.baton_mass * g,
            hand_weight=hand_mass * g,
            abort_time=s.taker_abort_time,
            period=plant.time_step(),
        ),
    )
    monitor = builder.AddNamedSystem("handover_monitor", HandoverMonitor(plant, scene))

    def connect(src, src_port, dst, dst_port):
        builder.Connect(src.GetOutputPort(src_port), dst.GetInputPort(dst_port))

    builder.Connect(plant.get_reaction_forces_output_port(), sensor.GetInputPort("reaction_forces"))
    for dst in (trigger, predictor, controller):
        connect(sensor, "wrench", dst, "wrench")
    for dst in (predictor, controller):
        connect(trigger, "release", dst, "release")
    connect(predictor, "grip_force_reference", controller, "grip_force_reference")
    connect(actuator, "grip_force", controller, "grip_force_measured")
    connect(controller, "grip_force_command", actuator, "grip_force_command")
    builder.Connect(actuator.GetOutputPort("finger_forces"), plant.get_actuation_input_port(scene.giver))
    builder.Connect(taker.GetOutputPort("actuation"), plant.get_actuation_input_port(scene.taker))
    builder.Connect(taker.GetOutputPort("desired_state"), plant.get_desired_state_input_port(scene.taker))
    builder.Connect(plant.get_contact_results_output_port(), monitor.GetInputPort("contact_results"))
    builder.Connect(plant.get_body_poses_output_port(), monitor.GetInputPort("body_poses"))

    loggers = {}
    for name, system, port in (
        ("wrench", sensor, "wrench"),
        ("release", trigger, "release"),
        ("grip_force_reference", predictor, "grip_force_reference"),
        ("grip_force_command", controller, "grip_force_command"),
        ("grip_force", actuator, "grip_force"),
        ("controller_status", controller, "status"),
        ("taker_grip", taker, "grip_force"),
        ("truth", monitor, "truth"),
    ):
        out = system.GetOutputPort(port)
        sink = builder.AddNamedSystem(f"log_{name}", VectorLogSink(out.size(), s.log_period))
        builder.Connect(out, sink.get_input_port())
        loggers[name] = sink

    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=s.replay_period)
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
        predictor=predictor,
        controller=controller,
        actuator=actuator,
        taker=taker,
        monitor=monitor,
        loggers=loggers,
        visualizer=visualizer,
    )
