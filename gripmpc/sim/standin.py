"""The simulation as a stand-in for the robot: plant, baton and taker speaking the WSG and F/T messages.

:func:`build_standin_diagram` builds the simulation's plant, taker and wrist sensor
(:func:`gripmpc.sim.diagram.add_handover_plant`, ``add_taker``, ``add_wrist_sensing``) and the recorder,
and replaces the controller by the WSG's command intake::

    command_messages -> wsg_command_receiver -> grip_force_command -> grip_actuator -> plant (giver fingers)
    wrist_sensor.wrench -> wrench_sender -> force_torque                  (every tick; dropped samples: none)
    grip_actuator.grip_force, plant (giver finger state) -> wsg_status_sender -> wsg_status  (every
                                                                           ``stand_in.status_period`` s)

:class:`StandIn` owns its LCM handle like :class:`gripmpc.hardware.station.ControllerStation`: it takes the
commands that arrived since its last tick, advances one tick (1/120 s of plant time), and publishes. Its
clock (the scenario's) starts at the first command; messages are stamped with it, or, in real time, with
the wall time since the first command (as a real sensor stamps its samples: a stand-in that falls behind
real time then sends fresh samples less often, not old ones). At the end it judges the run from the
plant's ground truth exactly as ``gripmpc simulate`` does and writes the same ``metrics.json``. The
``release`` signal it records is that of a release trigger with the scenario's settings on the sensor's
own samples (the robot does not see the controller's flag; the controller records its own).
"""

import dataclasses as dc
import json
import logging
import math
import struct
import time
from pathlib import Path

import numpy as np
from drake import lcmt_schunk_wsg_command
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder

from gripmpc.hardware.config import HardwareConfig, validate_hardware_config
from gripmpc.hardware.lcm_interface import WrenchSender, WsgCommandReceiver, WsgStatusSender, command_rows

log = logging.getLogger(__name__)


@dc.dataclass
class StandInDiagram:
    """Handles of :func:`build_standin_diagram`'s diagram (named ``handover_stand_in``)."""

    diagram: object
    period: float
    plant: object
    scene_graph: object
    scene: object
    sensor: object
    trigger: object
    actuator: object
    receiver: WsgCommandReceiver
    taker: object
    recorder: object


def _add_command_receiver(builder: DiagramBuilder, s, c: HardwareConfig, period: float) -> WsgCommandReceiver:
    """The WSG command receiver: commands -> grip command [N], holding ``hold_grip`` before the first."""
    return builder.AddNamedSystem(
        "wsg_command_receiver",
        WsgCommandReceiver(
            period=period,
            force_per_grip=c.force_per_grip,
            open_position_mm=c.open_position_mm,
            force_scale=c.stand_in.force_scale,
            initial_grip=s.controller.hold_grip,
        ),
    )


def _add_senders(builder: DiagramBuilder, c: HardwareConfig, sensor, actuator, plant, scene):
    """The wrench sender (the wrist sensor's wrench as messages) and the WSG status sender (the actuator's
    grip and the giver's finger state); returns (wrench sender, status sender)."""
    wrench_tx = builder.AddNamedSystem("wrench_sender", WrenchSender(stamp_unit=c.wrench_stamp_unit))
    builder.Connect(sensor.GetOutputPort("wrench"), wrench_tx.GetInputPort("wrench"))
    status_tx = builder.AddNamedSystem("wsg_status_sender", WsgStatusSender(force_per_grip=c.force_per_grip))
    builder.Connect(actuator.GetOutputPort("grip_force"), status_tx.GetInputPort("grip_force"))
    builder.Connect(plant.get_state_output_port(scene.giver), status_tx.GetInputPort("finger_state"))
    return wrench_tx, status_tx


def build_standin_diagram(scenario, config: HardwareConfig) -> StandInDiagram:
    """The robot half of a handover: plant, taker, sensor and a simulated WSG, with message ports.

    Args:
        scenario: the handover (:class:`gripmpc.sim.scenario.HandoverScenario`); its controller settings
            are the controller's business, except ``hold_grip`` (the grip held before the first command) and
            the finger open logic (the WSG model, see :mod:`gripmpc.hardware.lcm_interface`).
        config: channels, the wrench stamps' unit (``wrench_stamp_unit``) and the WSG mapping
            (``force_per_grip``, ``open_position_mm``, ``stand_in.force_scale``).

    Returns:
        The diagram and handles. Exported: input ``command_messages``; outputs ``force_torque``,
        ``wsg_status``, ``wrench`` (the sensor's, NaN for a dropped sample).

    Raises:
        ValueError: naming the scenario or hardware field that is out of range.
    """
    from gripmpc.sim.diagram import add_handover_plant, add_taker, add_wrist_sensing
    from gripmpc.sim.recording import add_recorder, taker_signals
    from gripmpc.sim.scenario import validate_scenario
    from gripmpc.systems.builders import controller_config, make_grip_actuator

    s, c = scenario, config
    validate_scenario(s)
    validate_hardware_config(c)
    mpc = controller_config(s.controller, s.baton.mu)
    builder = DiagramBuilder()
    plant, scene_graph, scene = add_handover_plant(builder, s)
    taker = add_taker(builder, plant, scene, s)
    sensor, trigger = add_wrist_sensing(builder, plant, scene, s)
    # The simulated WSG: commands in, the simulation's own grip actuator on the giver's fingers.
    receiver = _add_command_receiver(builder, s, c, mpc.dt)
    actuator = builder.AddNamedSystem(
        "grip_actuator", make_grip_actuator(s.controller)
    )  # the simulation's own
    builder.Connect(receiver.GetOutputPort("grip_force_command"), actuator.GetInputPort("grip_force_command"))
    builder.Connect(actuator.GetOutputPort("finger_forces"), plant.get_actuation_input_port(scene.giver))
    # The messages out: the wrist wrench and the WSG's status.
    wrench_tx, status_tx = _add_senders(builder, c, sensor, actuator, plant, scene)
    # The ground truth and what the stand-in saw and did.
    recorder = add_recorder(
        builder,
        plant,
        scene_graph,
        scene,
        signals={
            "wrench_G": sensor.GetOutputPort("wrench"),
            "release": trigger.GetOutputPort("release"),
            "grip_command": receiver.GetOutputPort("grip_force_command"),
            "grip_applied": actuator.GetOutputPort("grip_force"),
            **taker_signals(taker),
        },
        period=s.output.log_period,
    )
    # The boundary.
    builder.ExportInput(receiver.GetInputPort("command_messages"), "command_messages")
    builder.ExportOutput(wrench_tx.GetOutputPort("force_torque"), "force_torque")
    builder.ExportOutput(status_tx.GetOutputPort("wsg_status"), "wsg_status")
    builder.ExportOutput(sensor.GetOutputPort("wrench"), "wrench")
    diagram = builder.Build()
    diagram.set_name("handover_stand_in")
    return StandInDiagram(
        diagram=diagram,
        period=float(mpc.dt),
        plant=plant,
        scene_graph=scene_graph,
        scene=scene,
        sensor=sensor,
        trigger=trigger,
        actuator=actuator,
        receiver=receiver,
        taker=taker,
        recorder=recorder,
    )


class StandIn:
    """The stand-in robot at the LCM boundary: takes commands, advances one tick, publishes.

    Args:
        scenario: the handover.
        config: channels, WSG mapping and ``stand_in`` options.
        lcm: a ``DrakeLcmInterface``; subscriptions are handled by whoever drives :meth:`tick`.
    """

    def __init__(self, scenario, config: HardwareConfig, lcm):
        from gripmpc.sim.scene import set_baton_mass_properties

        self.handles = h = build_standin_diagram(scenario, config)
        self.scenario, self.config, self.period = scenario, config, h.period
        self._lcm = lcm
        self.simulator = Simulator(h.diagram)
        ApplySimulatorConfig(scenario.simulator_config, self.simulator)
        self.context = self.simulator.get_mutable_context()
        set_baton_mass_properties(
            h.plant,
            h.plant.GetMyMutableContextFromRoot(self.context),
            h.scene,
            mass=scenario.baton.mass,
            radius=scenario.baton.radius,
            length=scenario.baton.length,
        )
        self.simulator.Initialize()
        self._input = h.diagram.GetInputPort("command_messages")
        self._input.FixValue(self.context, command_rows([]))
        self._outputs = {n: h.diagram.GetOutputPort(n) for n in ("force_torque", "wsg_status", "wrench")}
        self._pending: list[bytes] = []
        lcm.Subscribe(config.command_channel, self._pending.append)
        self._status_every = max(1, round(config.stand_in.status_period / self.period))
        self.ticks = 0
        self.commands = 0
        self.started = False
        self.wall_time = 0.0
        self.n_ticks = math.ceil(scenario.simulation_duration / self.period - 1e-9)
        self.clock = None  # set (e.g. time.perf_counter): stamp messages with wall time since the start

    def has_command(self) -> bool:
        """Whether a command arrived since the last tick (the scenario clock waits for the first)."""
        return bool(self._pending)

    def done(self) -> bool:
        """Whether the scenario's duration has been simulated."""
        return self.ticks >= self.n_ticks

    def tick(self) -> bool:
        """Take the commands since the last tick, advance one tick, publish the wrench (and the status).

        Returns:
            False (and nothing happens) while no command has ever arrived; True after a tick.
        """
        messages = []
        for data in self._pending:
            try:
                messages.append(lcmt_schunk_wsg_command.decode(data))
            except (ValueError, RuntimeError, IndexError, struct.error) as e:  # cut short: struct.error
                log.warning("%s: malformed command ignored: %s", self.config.command_channel, e)
        self._pending.clear()
        if not self.started and not messages:
            return False
        if not self.started:
            self.started = True
            self._start_wall = (self.clock or time.perf_counter)()
        self.commands += len(messages)
        self._input.FixValue(self.context, command_rows(messages))
        self.simulator.AdvanceTo((self.ticks + 1) * self.period)
        self._input.FixValue(self.context, command_rows([]))
        self.ticks += 1
        if np.isfinite(self._outputs["wrench"].Eval(self.context)).all():  # a dropped sample sends nothing
            self._lcm.Publish(
                self.config.wrench_channel, self._outputs["force_torque"].Eval(self.context).encode()
            )
        if self.ticks % self._status_every == 0:
            self._lcm.Publish(
                self.config.status_channel, self._outputs["wsg_status"].Eval(self.context).encode()
            )
        self.wall_time = (self.clock or time.perf_counter)() - self._start_wall
        return True

    def result(self) -> dict:
        """Judge the run from the plant's ground truth.

        Returns:
            ``{"metrics": ..., "signals": ..., "verdict": ...}``.
        """
        from gripmpc.outcome import judge
        from gripmpc.sim.recording import recorded_signals
        from gripmpc.sim.scenario import expected_outcome

        s, h = self.scenario, self.handles
        h.diagram.ForcedPublish(self.context)
        g = float(np.linalg.norm(h.plant.gravity_field().gravity_vector()))
        signals = recorded_signals(
            h.recorder, self.context, baton_mass=s.baton.mass, mu=s.baton.mu, gravity=g
        )
        verdict = judge(signals)
        expected = expected_outcome(s, signals)
        sim_time = float(self.context.get_time())
        metrics = {
            **verdict.metrics,
            "reason": verdict.reason,
            "expected_outcome": expected,
            "ok": verdict.outcome == expected,
            "release_policy": s.controller.release_policy,
            "controller": "lcm",
            "taker_model": s.taker.model,
            "taker_abort_time": s.taker.abort_time,
            "plant_time_step": float(h.plant.time_step()),
            "sim_time_s": sim_time,
            "wall_time_s": self.wall_time,
            "real_time_factor": sim_time / self.wall_time if self.wall_time > 0 else math.inf,
            "commands_received": int(self.commands),
        }
        return {"metrics": metrics, "signals": signals, "verdict": verdict}

    def write(self, out_dir: str | Path) -> dict:
        """Write metrics.json, signals.npz and scenario.yaml under ``out_dir``; return the metrics."""
        from gripmpc.sim.scenario import dump_scenario

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        result = self.result()
        metrics = dict(result["metrics"])
        written = {"scenario": str(dump_scenario(self.scenario, out / "scenario.yaml"))}
        np.savez_compressed(out / "signals.npz", **result["signals"])
        written["signals"] = str(out / "signals.npz")
        written["metrics"] = str(out / "metrics.json")
        metrics["outputs"] = written
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
        return metrics
