"""The hardware-facing controller: the simulation's trigger, release policy and MPC behind LCM messages.

:func:`build_controller_diagram` builds, from the same functions and Systems as
:func:`gripmpc.sim.diagram.build_handover_diagram`, a diagram without a plant::

    wrench_messages -> wrench_receiver -> wrench -+-> release_trigger -> release -+-> release_policy
                                                  +-> release_policy -> grip_force_reference -+
                                                  +-> grip_controller <-- reference, release -+
    grip_controller.grip_force_command -> grip_actuator (the MPC's actuator model) -> grip_force_measured
    grip_controller.grip_force_command, grip_actuator.finger_forces -> wsg_command_sender -> wsg_command
    status_messages -> wsg_status_monitor <- grip_actuator.grip_force, finger_forces   (reports only)

Every system ticks every ``controller.mpc.dt`` s (1/120 s) at offset 0. The controller's settings are a
:class:`gripmpc.systems.builders.ControllerConfig` (a scenario's ``controller`` part): the robot's process
imports nothing of the simulation. :class:`ControllerStation` owns the LCM handle: it collects the messages
that arrive between ticks, hands them to the diagram as the tick's input lists, advances the diagram by one
tick, publishes the command that tick computed, and records what the controller saw and sent. Its
:meth:`ControllerStation.tick` is driven by :func:`gripmpc.hardware.loop.run_controller` (real time, locked
onto the wrench stream) or by :func:`gripmpc.hardware.loop.run_lockstep` (with the stand-in, one tick each in
turn).

The grip the MPC's observer measures is the actuator model's (as in the simulation): a WSG reports its force
at ~20 Hz only, so the status is checked against the model (:class:`WsgStatusMonitor`) instead.
"""

import dataclasses as dc
import logging
import math
import struct
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from drake import lcmt_force_torque, lcmt_schunk_wsg_command, lcmt_schunk_wsg_status
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem

from gripmpc.hardware.config import HardwareConfig, validate_hardware_config
from gripmpc.hardware.lcm_interface import (
    WRENCH_COUNTS,
    WrenchReceiver,
    WsgCommandSender,
    WsgStatusMonitor,
    force_torque_rows,
    status_rows,
)
from gripmpc.hardware.lcmlog import LcmLogWriter
from gripmpc.systems.builders import ControllerConfig

log = logging.getLogger(__name__)

_DECODERS = {"wrench": lcmt_force_torque, "status": lcmt_schunk_wsg_status}
_ROWS = {"wrench": force_torque_rows, "status": status_rows}


@dc.dataclass
class ControllerDiagram:
    """Handles of :func:`build_controller_diagram`'s diagram (named ``grip_controller_station``)."""

    diagram: Diagram
    period: float
    wrench_receiver: WrenchReceiver
    status_monitor: WsgStatusMonitor
    trigger: LeafSystem
    policy: LeafSystem
    controller: LeafSystem
    actuator: LeafSystem
    sender: WsgCommandSender


def _add_wrench_receiver(builder: DiagramBuilder, c: HardwareConfig, period: float) -> WrenchReceiver:
    """The wrench receiver: LCM force/torque messages -> tared wrench in G, ticking every ``period`` s."""
    return builder.AddNamedSystem(
        "wrench_receiver",
        WrenchReceiver(
            period=period,
            stale_after=c.stale_after,
            max_force=c.max_force,
            max_torque=c.max_torque,
            clock_drift=c.clock_drift,
            R_GS=c.sensor_rotation,
            p_GS=c.sensor_position,
            sign=c.sensor_sign,
            tare=c.tare,
            stamp_unit=c.wrench_stamp_unit,
        ),
    )


def _add_command_sender(builder: DiagramBuilder, s: ControllerConfig, c: HardwareConfig) -> WsgCommandSender:
    """The WSG command sender: grip command and finger forces [N] -> WSG position [mm] and force [N]."""
    return builder.AddNamedSystem(
        "wsg_command_sender",
        WsgCommandSender(
            force_per_grip=c.force_per_grip,
            closed_position_mm=c.closed_position_mm,
            open_position_mm=c.open_position_mm,
            open_force=s.fingers.open_force,
        ),
    )


def _add_status_monitor(builder: DiagramBuilder, c: HardwareConfig, period: float) -> WsgStatusMonitor:
    """The WSG status monitor: checks the gripper's reported force against the actuator model's."""
    return builder.AddNamedSystem(
        "wsg_status_monitor",
        WsgStatusMonitor(
            period=period,
            stale_after=c.status_stale_after,
            force_per_grip=c.force_per_grip,
            force_tolerance=c.force_tolerance,
            settle_time=c.force_settle_time,
            slip_speed=c.slip_speed,
        ),
    )


def _export_ports(
    builder: DiagramBuilder, receiver, monitor, sender, trigger, policy, controller, actuator
) -> None:
    """Export the message inputs, the WSG command and the signals a run records, under their names."""
    builder.ExportInput(receiver.GetInputPort("wrench_messages"), "wrench_messages")
    builder.ExportInput(monitor.GetInputPort("status_messages"), "status_messages")
    for name, port in {
        "wsg_command": sender.GetOutputPort("wsg_command"),
        "wrench": receiver.GetOutputPort("wrench"),
        "wrench_valid": receiver.GetOutputPort("wrench_valid"),
        "wrench_counts": receiver.GetOutputPort("counts"),
        "release": trigger.GetOutputPort("release"),
        "grip_force_reference": policy.GetOutputPort("grip_force_reference"),
        "grip_force_command": controller.GetOutputPort("grip_force_command"),
        "grip_force_expected": actuator.GetOutputPort("grip_force"),
        "controller_status": controller.GetOutputPort("status"),
        "gripper": monitor.GetOutputPort("gripper"),
        "monitor": monitor.GetOutputPort("monitor"),
    }.items():
        builder.ExportOutput(port, name)


def build_controller_diagram(
    controller: ControllerConfig, config: HardwareConfig, *, forecaster=None
) -> ControllerDiagram:
    """The controller half of a handover as a diagram with LCM message inputs and a WSG command output.

    Args:
        controller: the controller's settings (release policy, trigger, MPC, hold grip, let-go, finger open
            logic): a scenario's ``controller`` part. Its MPC uses ``controller.mpc.mu`` (a scenario's loader
            has set it to ``baton.mu`` if ``controller.knows_mu``).
        config: the LCM boundary (watchdog, frames, WSG mapping).
        forecaster: for the ``lstm`` policy, an already loaded forecaster (None: the controller's checkpoint).

    Returns:
        The diagram and its handles. Exported ports: inputs ``wrench_messages``, ``status_messages``;
        outputs ``wsg_command`` and, for recording, ``wrench``, ``wrench_valid``, ``wrench_counts``,
        ``release``, ``grip_force_reference``, ``grip_force_command``, ``grip_force_expected``,
        ``controller_status``, ``gripper``, ``monitor``.

    Raises:
        ValueError: naming the controller or hardware field that is out of range.
    """
    from gripmpc.systems.builders import (
        add_grip_control,
        add_release_policy,
        controller_config,
        validate_controller,
    )
    from gripmpc.systems.release import ReleaseTrigger

    s, c = controller, config
    validate_controller(s)
    validate_hardware_config(c)
    if s.grip_controller != "mpc":
        raise ValueError(
            f"controller.grip_controller: the hardware station runs the MPC, got {s.grip_controller!r}"
        )
    period = float(controller_config(s).dt)
    builder = DiagramBuilder()
    # The wrench, from LCM messages.
    receiver = _add_wrench_receiver(builder, c, period)
    # The release trigger and the release policy, on that wrench.
    trigger = builder.AddNamedSystem("release_trigger", ReleaseTrigger(s.trigger))
    builder.Connect(receiver.GetOutputPort("wrench"), trigger.GetInputPort("wrench"))
    policy = add_release_policy(builder, s, receiver, trigger, forecaster=forecaster)
    # The MPC and its actuator model, commanding the WSG.
    sender = _add_command_sender(builder, s, c)
    controller, actuator = add_grip_control(
        builder, sender.GetInputPort("finger_forces"), s, sensor=receiver, trigger=trigger, policy=policy
    )
    builder.Connect(controller.GetOutputPort("grip_force_command"), sender.GetInputPort("grip_force_command"))
    # The WSG's status, checked against the actuator model.
    monitor = _add_status_monitor(builder, c, period)
    builder.Connect(actuator.GetOutputPort("grip_force"), monitor.GetInputPort("expected_grip"))
    builder.Connect(actuator.GetOutputPort("finger_forces"), monitor.GetInputPort("finger_forces"))
    # The boundary.
    _export_ports(builder, receiver, monitor, sender, trigger, policy, controller, actuator)
    diagram = builder.Build()
    diagram.set_name("grip_controller_station")
    return ControllerDiagram(
        diagram=diagram,
        period=period,
        wrench_receiver=receiver,
        status_monitor=monitor,
        trigger=trigger,
        policy=policy,
        controller=controller,
        actuator=actuator,
        sender=sender,
    )


_SEEN = ("wrench_G", "wrench_valid", "release", "grip_reference", "grip_applied")
# Of these, the outputs of state alone: what a tick sees of them is what the last tick left, so they are read
# after the last tick's publish, off the sample-to-command path (the others read this tick's messages).
_SEEN_STATE = ("release", "grip_reference", "grip_applied")
_SEEN_MESSAGES = tuple(name for name in _SEEN if name not in _SEEN_STATE)
_SENT = ("grip_command", "controller_status", "gripper", "monitor")


class ControllerStation:
    """The controller diagram at the LCM boundary: collects messages, ticks, publishes, records.

    Args:
        controller: the controller's settings (see :func:`build_controller_diagram`).
        config: the LCM boundary.
        lcm: a ``DrakeLcmInterface`` (``DrakeLcm(config.lcm_url)``; ``memq://`` in one process). Its
            subscriptions are handled by whoever drives :meth:`tick` (``lcm.HandleSubscriptions``).
        forecaster: for the ``lstm`` policy, an already loaded forecaster.
        log_path: if given, an LCM log of every message the controller used and sent, stamped with the
            tick's time [us] (replayable with :func:`gripmpc.hardware.replay_log`).
        clock: wall clock [s] for arrival and publish times (``time.perf_counter``).
    """

    def __init__(
        self,
        controller: ControllerConfig,
        config: HardwareConfig,
        lcm,
        *,
        forecaster=None,
        log_path: str | Path | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ):
        self.handles = build_controller_diagram(controller, config, forecaster=forecaster)
        self.config = config
        self.controller = controller
        self.period = self.handles.period
        self._lcm = lcm
        self._clock = clock
        d = self.handles.diagram
        self.simulator = Simulator(d)
        self.context = self.simulator.get_mutable_context()
        self.simulator.Initialize()
        self._ports = {name: d.GetOutputPort(name) for name in (*_SEEN_PORTS.values(), *_SENT_PORTS.values())}
        self._inputs = {
            "wrench": d.GetInputPort("wrench_messages"),
            "status": d.GetInputPort("status_messages"),
        }
        self._channels = {"wrench": config.wrench_channel, "status": config.status_channel}
        self._pending: dict[str, list] = {"wrench": [], "status": []}
        for kind, channel in self._channels.items():
            lcm.Subscribe(channel, lambda data, kind=kind: self._receive(kind, data))
        self._receiver_context = self.handles.wrench_receiver.GetMyContextFromRoot(self.context)
        self._log = LcmLogWriter(log_path) if log_path is not None else None
        self.ticks = 0
        self.deadline_misses = 0
        self.malformed = 0
        self.new_wrench_message = False  # whether the last tick received a wrench message
        self._records: dict[str, list] = {
            k: []
            for k in (
                "t",
                *_SEEN,
                *_SENT,
                "wrench_timestamp_us",
                "stamp_fault",
                "tick_us",
                "latency_us",
                "late",
            )
        }
        self._empty: dict[str, bool] = {}  # input port kind -> its fixed value is an empty list
        self._set_inputs({"wrench": [], "status": []})
        self._seen_state = self._eval_seen(_SEEN_STATE)
        self._accepted = 0.0  # wrench messages accepted up to the last tick
        self._counts = np.zeros(len(WRENCH_COUNTS))  # the receiver's counts after the last tick
        self.last_command: lcmt_schunk_wsg_command | None = None

    # -- one tick ----------------------------------------------------------------------------------------
    def pending_wrench_samples(self) -> list[tuple[float, float]]:
        """``(arrival, stamp)`` [s] of the wrench messages since the last tick, oldest first: the wall time
        each arrived and its sender's ``timestamp`` in s (``hardware.wrench_stamp_unit``; malformed messages
        are left out)."""
        seconds = self.handles.wrench_receiver.stamp_seconds
        return [
            (arrival, message.timestamp * seconds)
            for arrival, _, message in self._pending["wrench"]
            if not isinstance(message, Exception)  # counted and reported by the tick that takes it
        ]

    def _receive(self, kind: str, data: bytes) -> None:
        """The LCM handler: stamp the arrival, decode once (a malformed message keeps its error: the wrong
        type's fingerprint is a ValueError, a message cut short a ``struct.error``; either raised here would
        leave ``HandleSubscriptions`` and stop the loop)."""
        arrival = self._clock()
        try:
            message = _DECODERS[kind].decode(data)
        except (ValueError, RuntimeError, OSError, IndexError, struct.error) as e:
            message = e
        self._pending[kind].append((arrival, data, message))

    def tick(self, *, deadline: float | None = None, catch_up: int = 0) -> lcmt_schunk_wsg_command:
        """Run one control tick on the messages that arrived since the last one; publish its command.

        Args:
            deadline: wall time [s] by which the command must be out; a later publish counts a deadline miss.
            catch_up: further ticks (without new messages) to run at once because their time has passed (each
                counts a deadline miss; the controller still enforces its no-slip floor on every one).

        Returns:
            The command published.
        """
        k = self.ticks
        start = self._clock()
        taken = {kind: self._pending[kind] for kind in self._pending}
        self._pending = {"wrench": [], "status": []}
        decoded = {kind: self._decode(kind, items) for kind, items in taken.items()}
        self._set_inputs({kind: [m for _, m in items] for kind, items in decoded.items()})
        seen = self._eval_seen(_SEEN_MESSAGES)
        seen_counts = np.array(self._ports["wrench_counts"].Eval(self.context))  # after this tick's messages
        # The inputs keep this tick's messages until the next tick replaces them: only the wrench receiver's
        # direct outputs would read them again (as repeats), and nothing reads those between ticks.
        self.simulator.AdvanceTo((k + 1) * self.period)
        msg = self._ports["wsg_command"].Eval(self.context)
        data = msg.encode()
        self._lcm.Publish(self.config.command_channel, data)
        published = self._clock()
        # The command is out: the bookkeeping below is off the sample-to-command path.
        if self._log is not None:
            stamp = round(k * self.period * 1e6)
            for kind, items in taken.items():
                for _, data_in, _ in items:
                    self._log.write(stamp, self._channels[kind], data_in)
            self._log.write(stamp, self.config.command_channel, data)
        seen.update(self._seen_state)
        self._seen_state = self._eval_seen(_SEEN_STATE)  # what the next tick sees of them
        self.new_wrench_message = bool(decoded["wrench"])
        late = deadline is not None and published > deadline
        self.deadline_misses += int(late)
        latency = math.nan
        newest = self.handles.wrench_receiver.newest_timestamp(self._receiver_context)
        self._records["wrench_timestamp_us"].append(newest * self.handles.wrench_receiver.stamp_seconds * 1e6)
        self._records["stamp_fault"].append(self.stamp_check()[1])
        self._records["tick_us"].append((published - start) * 1e6)
        if seen_counts[0] > self._accepted:  # this tick took a new wrench: the newest one it received
            arrivals = [t for t, m in decoded["wrench"] if m.timestamp == newest]
            latency = (published - arrivals[-1]) * 1e6 if arrivals else math.nan
        self._accepted = seen_counts[0]
        self._counts = seen_counts
        self._record(k, seen, latency=latency, late=late)
        self.ticks = k + 1
        self.last_command = msg
        for _ in range(catch_up):
            self.tick(deadline=-math.inf)
        return msg

    def _eval_seen(self, names) -> dict[str, np.ndarray]:
        """The named ``_SEEN`` outputs as they are now."""
        ports, context = self._ports, self.context
        return {name: np.array(ports[_SEEN_PORTS[name]].Eval(context), dtype=float) for name in names}

    def _decode(self, kind: str, items: list) -> list:
        """``(arrival, message)`` of the well-formed items; each malformed one is counted and logged."""
        out = []
        for arrival, _, message in items:
            if isinstance(message, Exception):
                self.malformed += 1
                log.warning("%s: malformed %s message ignored: %s", self._channels[kind], kind, message)
            else:
                out.append((arrival, message))
        return out

    def _set_inputs(self, messages: dict[str, list]) -> None:
        """Fix each input port to this tick's messages; a port whose last messages and these are none is
        left as it is (the same empty list: the gripper's status comes on one tick in six)."""
        for kind, port in self._inputs.items():
            if not messages[kind] and self._empty.get(kind):
                continue
            port.FixValue(self.context, _ROWS[kind](messages[kind]))
            self._empty[kind] = not messages[kind]

    def _record(self, k: int, seen: dict, *, latency: float, late: bool) -> None:
        r = self._records
        r["t"].append(k * self.period)
        for name in _SEEN:
            value = seen[name]
            r[name].append(
                value[0] if name in ("wrench_valid", "release", "grip_reference", "grip_applied") else value
            )
        for name in _SENT:
            value = np.array(self._ports[_SENT_PORTS[name]].Eval(self.context), dtype=float)
            r[name].append(value[0] if name == "grip_command" else value)
        r["latency_us"].append(latency)
        r["late"].append(late)

    # -- results -----------------------------------------------------------------------------------------
    def counts(self) -> dict[str, int]:
        """The wrench receiver's running counts (:data:`WRENCH_COUNTS`) after the last tick."""
        return {name: int(v) for name, v in zip(WRENCH_COUNTS, self._counts, strict=True)}

    def signals(self) -> dict[str, np.ndarray]:
        """What the controller saw and sent, one row per tick (``signals.npz`` of a hardware run).

        Keys: ``t`` (n,) tick time [s]; ``wrench_G`` (n, 6) the wrench the tick used (NaN: stale or none);
        ``wrench_valid``, ``release``, ``grip_reference`` (the policy's current element), ``grip_applied``
        (the actuator model's grip), ``grip_command`` (n,) [N]; ``controller_status`` (n, 8) (see
        :class:`gripmpc.systems.controller.GripController`); ``gripper`` (n, 3) the WSG status [m, N, m/s];
        ``monitor`` (n, 5) (:data:`gripmpc.hardware.lcm_interface.MONITOR_FLAGS`); ``latency_us`` (n,) from
        the arrival of the wrench message the tick used to the publish of its command (NaN: no new one);
        ``wrench_timestamp_us`` (n,) the newest wrench timestamp taken up to this tick, in µs whatever
        ``hardware.wrench_stamp_unit`` (-inf: none); ``stamp_fault`` (n,) bool, the stamps' unit found wrong
        (by this tick or before: :class:`~gripmpc.hardware.lcm_interface.WrenchReceiver`);
        ``tick_us`` (n,) wall time of the tick, from taking its messages to publishing its command;
        ``late`` (n,) bool, a missed deadline.
        """
        return {k: np.asarray(v) for k, v in self._records.items()}

    def metrics(self) -> dict:
        """Summary of the run (``metrics.json`` of ``gripmpc hardware``)."""
        s = self.signals()
        latency = s["latency_us"][np.isfinite(s["latency_us"])] if self.ticks else np.array([])
        status = s["controller_status"] if self.ticks else np.zeros((0, 8))
        before = (s["release"] < 0.5) if self.ticks else np.zeros(0, bool)
        margin = (s["grip_command"] - status[:, 1])[before] if self.ticks else np.array([])
        fired = np.flatnonzero(s["release"] >= 0.5) if self.ticks else np.array([], int)
        monitor = s["monitor"][-1] if self.ticks else np.zeros(5)
        counts = self.counts()
        return {
            "ticks": self.ticks,
            "duration_s": self.ticks * self.period,
            "wrench_to_command_latency_us": {
                "median": float(np.median(latency)) if latency.size else None,
                "p99": float(np.percentile(latency, 99)) if latency.size else None,
                "samples": int(latency.size),
            },
            "deadline_misses": int(self.deadline_misses),
            "stale_wrench_events": counts["stale_events"],
            "wrench_clock_restarts": counts["restarts"],
            "wrench_messages": counts,
            "malformed_messages": int(self.malformed),
            "stale_ticks": int(np.sum(s["wrench_valid"] < 0.5)) if self.ticks else 0,
            "force_not_reached_events": int(monitor[3]),
            "slip_events": int(monitor[4]),
            "release_start_s": float(s["t"][fired[0]]) if fired.size else None,
            "min_grip_over_floor_before_release_n": float(margin.min()) if margin.size else None,
            "final_grip_command_n": float(s["grip_command"][-1]) if self.ticks else None,
            "wrench_stamp_unit": self.config.wrench_stamp_unit,
            "wrench_stamp_rate": _finite_or_none(self.stamp_check()[0]),
            "wrench_stamp_fault": self.stamp_report(),
            "faulted": self.faulted(),
        }

    def stamp_check(self) -> tuple[float, bool]:
        """The wrench stamps' rate [s per s of arrivals] (NaN until estimated) and whether it misfits
        ``hardware.wrench_stamp_unit`` (see :class:`~gripmpc.hardware.lcm_interface.WrenchReceiver`)."""
        return self.handles.wrench_receiver.stamp_check(self._receiver_context)

    def stamp_report(self) -> str | None:
        """The stamp-unit fault's one-line report (naming ``hardware.wrench_stamp_unit``), None if none."""
        return self.handles.wrench_receiver.stamp_report(self._receiver_context)

    def faulted(self) -> bool:
        """Whether the run ends in a fault: the wrench is stale (the stamps' unit wrong included) or the
        controller reports a fault."""
        if not self.ticks:
            return True
        r = self._records
        return bool(r["stamp_fault"][-1] or r["wrench_valid"][-1] < 0.5 or r["controller_status"][-1][3] != 0)

    def status_line(self) -> str:
        """One line: time, state, grip, load share, deadline misses, stale events (the status line)."""
        if not self.ticks:
            return "t=0.00 s waiting"
        r = self._records
        status = r["controller_status"][-1]
        state = (
            "STAMPS"
            if self.stamp_check()[1]
            else "STALE"
            if r["wrench_valid"][-1] < 0.5
            else ("let go" if status[7] else ("release" if r["release"][-1] else "hold"))
        )
        return (
            f"t={r['t'][-1]:7.2f} s  {state:<8} grip {r['grip_command'][-1]:6.2f} N  "
            f"floor {status[1]:5.2f} N  share {status[6]:4.2f}  misses {self.deadline_misses}  "
            f"stale {self.counts()['stale_events']}"
        )

    def hold_and_close(self) -> lcmt_schunk_wsg_command | None:
        """Publish the last command once more (the gripper keeps holding as it did) and close the log."""
        msg = self.last_command
        if msg is not None:
            self._lcm.Publish(self.config.command_channel, msg.encode())
        if self._log is not None:
            self._log.close()
            self._log = None
        return msg


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


_SEEN_PORTS = {
    "wrench_G": "wrench",
    "wrench_valid": "wrench_valid",
    "release": "release",
    "grip_reference": "grip_force_reference",
    "grip_applied": "grip_force_expected",
}
_SENT_PORTS = {
    "grip_command": "grip_force_command",
    "controller_status": "controller_status",
    "gripper": "gripper",
    "monitor": "monitor",
    "wsg_command": "wsg_command",
    "wrench_counts": "wrench_counts",
}
