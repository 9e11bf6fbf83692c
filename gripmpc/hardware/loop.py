"""Driving the two halves: in real time (two commands, two processes) or in lock step (one process, memq).

* :func:`run_controller`: the controller in real time. Tick k is due at a nominal wall time; it runs as
  soon as a fresh wrench message has arrived within ``tick_slack`` periods before that time (so the command
  follows the sensor sample by the tick's compute time, not by up to a period), or ``tick_grace`` periods
  after it without one (the watchdog keeps ticking when the wrench stops). The grid locks onto the wrench
  stream's phase: the first message moves it at once, later ones by ``phase_gain`` of their offset from the
  nearest tick, and it stays within half a period of the first lock. A command published more than one
  period after its nominal time is a deadline miss; ticks whose time has passed entirely are run at once,
  without new messages, each counted as a miss. Real time rate 1: controller time advances one period per
  tick, and ticks follow the wall clock (within half a period, so the watchdog's ages stay true).
* :func:`run_standin`: the stand-in in real time (the Simulator's ``target_realtime_rate`` 1), its clock
  started by the first command.
* :func:`run_lockstep`: both in one process, one tick each in turn, joined by :class:`Link` (two ``memq://``
  handles; the link is the network, where a test injects faults). Deterministic and as fast as the CPU.
"""

import logging
import math
import sys
import time
from collections.abc import Callable

log = logging.getLogger(__name__)


class Link:
    """Relays messages between two LCM handles, through an optional fault.

    Args:
        source, target: ``DrakeLcmInterface`` handles (e.g. two ``DrakeLcm("memq://")``).
        channels: the channels to carry from ``source`` to ``target``.
        fault: called as ``fault(channel, data)`` for each message; returns the list of messages (bytes) to
            deliver now (``[data]`` for a perfect link; ``[]`` drops; it may hold messages back and release
            them later, or repeat them). None = a perfect link.
    """

    def __init__(self, source, target, channels, fault: Callable[[str, bytes], list] | None = None):
        self._target = target
        self._queue: list[tuple[str, bytes]] = []
        self.fault = fault
        for channel in channels:
            source.Subscribe(channel, lambda data, channel=channel: self._queue.append((channel, data)))

    def relay(self) -> None:
        """Deliver what arrived on ``source`` since the last call (after the fault) to ``target``."""
        queue, self._queue = self._queue, []
        for channel, data in queue:
            for out in self.fault(channel, data) if self.fault else [data]:
                self._target.Publish(channel, out)


def run_lockstep(station, standin, *, up: Link, down: Link, lcm_controller, lcm_robot) -> None:
    """Run the controller and the stand-in in turn, one tick each, until the scenario's duration.

    Args:
        station: a :class:`gripmpc.hardware.station.ControllerStation` on ``lcm_controller``.
        standin: a :class:`gripmpc.hardware.standin.StandIn` on ``lcm_robot``.
        up: the link robot -> controller (wrench, status). down: controller -> robot (commands).
        lcm_controller, lcm_robot: the two handles (their subscriptions are handled here).
    """
    while not standin.done():
        lcm_controller.HandleSubscriptions(0)
        station.tick()
        lcm_controller.HandleSubscriptions(0)
        down.relay()
        lcm_robot.HandleSubscriptions(0)
        standin.tick()
        lcm_robot.HandleSubscriptions(0)
        up.relay()


def run_controller(
    station,
    lcm,
    *,
    duration: float | None = None,
    should_stop: Callable[[], bool] = lambda: False,
    status_stream=sys.stderr,
    clock: Callable[[], float] = time.perf_counter,
) -> None:
    """Run ``station`` in real time until ``duration`` s of ticks, ``should_stop()``, or Ctrl-C.

    On return the last command has been published once more (the gripper keeps holding as it was) and the
    station's log is closed. KeyboardInterrupt is a clean stop, not an error.

    Args:
        station: the controller station.
        lcm: its LCM handle.
        duration: controller time [s] to run (None: until stopped).
        should_stop: polled every tick.
        status_stream: where the status line goes (None: nowhere).
        clock: wall clock [s] (the station's).
    """
    c = station.config
    dt = station.period
    slack, grace = c.tick_slack * dt, c.tick_grace * dt
    start = clock()
    phase = 0.0  # [s] offset of the tick grid from start + k dt: set by the first wrench, then tracked
    phase0 = None  # the first lock; the phase stays within half a period of it (no drift from the wall)
    slot = 0  # ticks scheduled so far (the station's, catch-ups included)
    next_status = start

    def wrap(x: float) -> float:  # to [-dt/2, dt/2): the offset from the nearest tick
        return (x + dt / 2) % dt - dt / 2

    try:
        while not should_stop() and (duration is None or station.ticks * dt < duration - 1e-9):
            nominal = start + slot * dt + phase
            while True:
                now = clock()
                arrival = station.newest_wrench_arrival()
                if arrival is not None:
                    error = wrap(arrival - nominal)  # the sensor stream's phase error
                    if phase0 is None:
                        phase, nominal, phase0 = phase + error, nominal + error, phase + error  # lock at once
                    if now >= nominal - slack:
                        phase = phase0 + wrap(phase + c.phase_gain * error - phase0)
                        break
                if now >= nominal + grace:
                    break
                wake = nominal - slack if arrival is not None else nominal + grace
                lcm.HandleSubscriptions(max(0, math.ceil((wake - now) * 1e3)))
            behind = max(0, math.floor((clock() - nominal) / dt))  # whole periods already past
            station.tick(deadline=nominal + dt, catch_up=behind)
            slot += 1 + behind
            if status_stream is not None and c.status_line_period > 0 and clock() >= next_status:
                print(station.status_line(), file=status_stream, flush=True)
                next_status += c.status_line_period
    except KeyboardInterrupt:
        log.info("stopped by Ctrl-C")
    finally:
        station.hold_and_close()


def run_standin(standin, lcm, *, should_stop: Callable[[], bool] = lambda: False) -> None:
    """Wait for the first command, then run the stand-in in real time for the scenario's duration.

    Raises:
        ValueError: if no command arrives within ``stand_in.start_timeout`` s (names the channel).
    """
    timeout = standin.config.stand_in.start_timeout
    start = time.perf_counter()
    while not standin.has_command():
        if time.perf_counter() - start > timeout or should_stop():
            raise ValueError(
                f"hardware.command_channel {standin.config.command_channel!r}: no command within {timeout} s"
            )
        lcm.HandleSubscriptions(10)
    standin.clock = time.perf_counter  # stamps: wall time since the first command, as a real sensor's
    standin.simulator.set_target_realtime_rate(1.0)
    standin.simulator.ResetStatistics()  # real time from now: the scenario clock starts with the command
    while not standin.done() and not should_stop():
        lcm.HandleSubscriptions(0)
        standin.tick()
