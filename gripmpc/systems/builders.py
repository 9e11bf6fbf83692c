"""Builders of the giver's controller: they add and wire the systems that run on the robot.

Both the simulated handover (:func:`gripmpc.sim.diagram.build_handover_diagram`) and the controller behind
LCM (:func:`gripmpc.hardware.station.build_controller_diagram`) call them, so the robot runs exactly the
controller the simulation ran:

* :func:`add_release_policy`: the grip reference (``release_policy``: the learned ``lstm`` forecast, or
  ``threshold``, ``loadshare``, ``ramp``, ``hold``), fed by the wrench and the release flag;
* :func:`add_grip_control`: the grip controller (``controller``: the ``mpc``, or ``direct``) and the grip
  actuator model whose finger forces drive the gripper (the plant, or the LCM command sender);
* :func:`make_grip_actuator`: that actuator model alone; :func:`controller_config`: the MPC config it uses.

The ``scenario`` argument is a :class:`gripmpc.sim.scenario.HandoverScenario`; only its controller settings
are read (``release_policy``, ``policy``, ``predictor``, ``controller``, ``mpc``, ``mu`` with
``controller_knows_mu``, ``hold_grip``, ``let_go``, ``load_lead`` and the ``finger_*`` open logic).
"""

import dataclasses as dc

from pydrake.systems.framework import DiagramBuilder, InputPort, LeafSystem

from gripmpc.systems.actuator import PAD_TORSION_RADIUS, GripActuator
from gripmpc.systems.controller import GripController


def controller_config(scenario):
    """The MPC config the giver's controller uses: ``scenario.mpc`` with the true mu if it knows it."""
    return (
        dc.replace(scenario.mpc, mu=scenario.mu) if scenario.controller_knows_mu else dc.replace(scenario.mpc)
    )


def add_release_policy(
    builder: DiagramBuilder,
    scenario,
    sensor: LeafSystem,
    trigger: LeafSystem,
    *,
    forecaster=None,
) -> LeafSystem:
    """Add the release policy named ``release_policy`` (``scenario.release_policy``), fed by the wrench and
    the release flag; its ``grip_force_reference`` output is the grip the giver should follow.

    ``forecaster``: for ``lstm``, a loaded forecaster to use instead of ``scenario.predictor.checkpoint``."""
    from gripmpc.systems.policies import make_release_policy

    s = scenario
    policy = builder.AddNamedSystem(
        "release_policy",
        make_release_policy(
            s.release_policy,
            dc.replace(s.policy, hold_grip=s.hold_grip),
            predictor_config=dc.replace(s.predictor, hold_grip=s.hold_grip),
            forecaster=forecaster,
        ),
    )
    builder.Connect(sensor.GetOutputPort("wrench"), policy.GetInputPort("wrench"))
    builder.Connect(trigger.GetOutputPort("release"), policy.GetInputPort("release"))
    return policy


def make_grip_actuator(scenario) -> GripActuator:
    """The giver's grip actuator (the MPC's own actuator model, the scenario's finger settings), unconnected:
    the one the simulated gripper uses, wherever its command comes from (the controller, or LCM)."""
    s = scenario
    mpc = controller_config(s)
    return GripActuator(
        dt=mpc.dt,
        bandwidth_hz=mpc.actuator_bandwidth_hz,
        damping=mpc.actuator_damping,
        initial_grip=s.hold_grip,
        open_delay=s.finger_open_delay,
        regrip_threshold=s.finger_regrip_threshold,
        open_force=s.finger_open_force,
    )


def add_grip_control(
    builder: DiagramBuilder,
    actuation: InputPort,
    scenario,
    *,
    sensor: LeafSystem,
    trigger: LeafSystem,
    policy: LeafSystem,
) -> tuple[LeafSystem, GripActuator]:
    """Add the grip controller (``grip_controller``: the MPC, or ``direct``) and the actuator
    (``grip_actuator``) whose finger forces drive ``actuation`` (the plant's giver actuation input, or what
    stands for the gripper: the LCM command sender)."""
    s = scenario
    mpc = controller_config(s)
    if s.controller == "mpc":
        controller = builder.AddNamedSystem(
            "grip_controller",
            GripController(
                mpc,
                initial_grip=s.hold_grip,
                let_go=s.let_go,
                torsion_radius=PAD_TORSION_RADIUS,
                load_lead=s.load_lead,
            ),
        )
        builder.Connect(sensor.GetOutputPort("wrench"), controller.GetInputPort("wrench"))
        builder.Connect(trigger.GetOutputPort("release"), controller.GetInputPort("release"))
    else:
        from gripmpc.systems.direct_command import DirectGripCommand

        controller = builder.AddNamedSystem(
            "grip_controller", DirectGripCommand(mpc, initial_grip=s.hold_grip)
        )
    actuator = builder.AddNamedSystem("grip_actuator", make_grip_actuator(s))
    builder.Connect(
        policy.GetOutputPort("grip_force_reference"), controller.GetInputPort("grip_force_reference")
    )
    if controller.HasInputPort("grip_force_measured"):
        builder.Connect(actuator.GetOutputPort("grip_force"), controller.GetInputPort("grip_force_measured"))
    builder.Connect(
        controller.GetOutputPort("grip_force_command"), actuator.GetInputPort("grip_force_command")
    )
    builder.Connect(actuator.GetOutputPort("finger_forces"), actuation)
    return controller, actuator
