"""Driving the two halves: in real time (two commands, two processes) or in lock step (one process, memq).

* :func:`run_controller`: the controller in real time, its ticks on a :class:`TickGrid` locked onto the
  wrench stream (a tick runs on its sample's arrival; without one, ``tick_grace`` periods late while the
  stream is live, on time when it is not).
  Real time rate 1: controller time advances one period per tick, one tick per period of the wall clock.
* :func:`run_standin`: the stand-in in real time (the Simulator's ``target_realtime_rate`` 1), its clock
  started by the first command.
* :func:`run_lockstep`: both in one process, one tick each in turn, joined by :class:`Link` (two ``memq://``
  handles; the link is the network, where a test injects faults). Deterministic and as fast as the CPU.
"""

import contextlib
import gc
import logging
import math
import os
import sys
import time
from collections.abc import Callable, Iterator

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
        standin: a :class:`gripmpc.sim.standin.StandIn` on ``lcm_robot``.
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


class TickGrid:
    """When the real-time controller ticks: a grid of nominal wall times one period apart, locked onto the
    wrench stream by the sender's timestamps, so that each command follows its sensor sample by the tick's
    compute time.

    Each wrench sample's *expected* arrival is its sender timestamp plus the smallest (arrival - timestamp)
    seen (the clocks' offset plus the shortest transport delay; relaxed by ``clock_drift`` s per s, so a
    drifting sender clock is followed). A sample that comes later than expected was delayed on its way; the
    grid is set by the expected arrivals, so a delayed sample does not move it.

    Tick k is due at :attr:`nominal`. It runs as soon as a sample *for it* is pending (expected at most half
    a period before ``nominal``; an older, delayed sample is used, but does not start the tick) and the time
    is at most ``slack`` s before ``nominal``; without one it waits until ``nominal + grace`` while the
    stream is live (a sample was expected within the last 2.5 periods: this one may be late), and at
    ``nominal`` when it is not (no sample yet, or the wrench has stopped: the watchdog keeps ticking, on
    time, with nothing to wait for). The first sample puts the grid on the stream; later ones move it by
    ``gain`` of their expected arrival's offset from the nearest tick, or at once when that offset exceeds
    ``slack`` (the stream's phase stepped). A sender faster than the tick (samples under half a period
    apart) says nothing about the phase: the grid then stays on the wall clock.

    Args:
        start: wall time [s] of tick 0 before the first sample.
        period: the tick period [s].
        slack, grace: [s], as above (each under a period).
        gain: in [0, 1): how fast the phase follows the stream.
        clock_drift: [s/s] relaxation of the offset estimate.
    """

    def __init__(
        self, start: float, period: float, *, slack: float, grace: float, gain: float, clock_drift: float
    ):
        self.period, self.slack, self.grace = period, slack, grace
        self.gain, self.clock_drift = gain, clock_drift
        self._origin = start
        self._slot = 0  # ticks scheduled so far (catch-ups included)
        self.phase = 0.0  # [s] offset of the grid from start + k period
        self.delay: float | None = None  # [s] smallest arrival - stamp seen (relaxed)
        self._last: tuple[float, float] | None = None  # (arrival, stamp) of the newest sample observed

    @property
    def nominal(self) -> float:
        """Wall time [s] at which the next tick is due."""
        return self._origin + self._slot * self.period + self.phase

    def expected_arrival(self, stamp: float) -> float:
        """Wall time [s] at which a sample stamped ``stamp`` [s] arrives when nothing delays it."""
        return stamp + self.delay

    def _observe(self, arrival: float, stamp: float) -> None:
        last = self._last
        if last is not None and stamp <= last[1]:
            return  # seen already, a duplicate, or out of order: says nothing new about the stream
        relaxed = self.delay + self.clock_drift * (arrival - last[0]) if last is not None else math.inf
        self.delay = min(relaxed, arrival - stamp)
        self._last = (arrival, stamp)
        if last is not None and stamp - last[1] < self.period / 2:
            return  # a sender faster than the tick: the grid stays on the wall
        offset = self.expected_arrival(stamp) - self.nominal
        if last is None:
            self.phase += offset  # the next tick is this first sample's
            return
        p = self.period
        offset = (offset + p / 2) % p - p / 2  # from the nearest tick
        self.phase += offset if abs(offset) > self.slack else self.gain * offset

    def ready(self, now: float, samples: list[tuple[float, float]]) -> bool:
        """Whether the next tick runs at wall time ``now``, given the ``(arrival, stamp)`` [s] of the wrench
        samples pending since the last tick (which also move the grid)."""
        for arrival, stamp in samples:
            self._observe(arrival, stamp)
        if self._fresh(samples) and now >= self.nominal - self.slack:
            return True
        return now >= self._deadline_without_sample()

    def wake_time(self, samples: list[tuple[float, float]]) -> float:
        """Wall time [s] at which :meth:`ready` can next turn true without a new message."""
        return self.nominal - self.slack if self._fresh(samples) else self._deadline_without_sample()

    def _fresh(self, samples: list[tuple[float, float]]) -> bool:
        """Whether a pending sample is this tick's (expected at most half a period before it)."""
        return any(self.expected_arrival(stamp) >= self.nominal - self.period / 2 for _, stamp in samples)

    def _deadline_without_sample(self) -> float:
        """When the tick runs if its sample does not come: after the grace while the stream is live."""
        last = self._last
        live = last is not None and self.nominal - self.expected_arrival(last[1]) < 2.5 * self.period
        return self.nominal + (self.grace if live else 0.0)

    def restart_stream(self) -> None:
        """Forget the stream (its offset estimate and newest sample): the sender's clock restarted, as the
        wrench receiver found (its ``restarts`` count); the next sample puts the grid on the new clock's
        stream, as the first one did. Until then the watchdog ticks on time."""
        self.delay, self._last = None, None

    def periods_past(self, now: float) -> int:
        """Whole periods since the next tick's nominal time (ticks whose time has passed entirely)."""
        return max(0, math.floor((now - self.nominal) / self.period))

    def advance(self, ticks: int = 1) -> None:
        """Move past ``ticks`` ticks."""
        self._slot += ticks


@contextlib.contextmanager
def frozen_heap() -> Iterator[None]:
    """Keep the garbage collector's full passes off the real-time path.

    A process that has loaded Drake and torch holds about 300 000 objects the collector tracks; a full
    (generation 2) pass over them takes about 100 ms here, and one falls due every so often as a loop
    allocates, stalling a 120 Hz loop for a dozen periods. ``gc.freeze()`` moves everything alive at the
    start into a permanent generation that the passes skip, so they only scan what the loop made since.
    """
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


_MCL_CURRENT, _MCL_FUTURE = 1, 2  # <sys/mman.h> on Linux


@contextlib.contextmanager
def locked_memory(enabled: bool = True) -> Iterator[None]:
    """Keep this process's pages in RAM while inside (``mlockall``; ``hardware.lock_memory``).

    Drake's and torch's shared libraries are file-backed: a kernel that reclaims cold pages (here a DAMON
    ``pageout`` scheme) drops the code of rarely taken paths, and the next tick that runs one waits for the
    disk (ticks of 10-70 ms were seen). Locked pages stay. Pages mapped later are locked too when the process
    may lock without limit (root, or an unlimited ``ulimit -l``); otherwise only those mapped now. Where
    locking is not permitted the loop runs unlocked and says so.
    """
    if not enabled or not sys.platform.startswith("linux"):
        yield
        return
    import ctypes
    import resource

    libc = ctypes.CDLL(None, use_errno=True)
    soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    flags = _MCL_CURRENT | (_MCL_FUTURE if os.geteuid() == 0 or soft == resource.RLIM_INFINITY else 0)
    if libc.mlockall(flags) != 0:
        log.warning(
            "memory not locked (mlockall: %s; needs CAP_IPC_LOCK or a larger `ulimit -l`): a tick may wait "
            "for pages the kernel reclaimed",
            os.strerror(ctypes.get_errno()),
        )
        yield
        return
    try:
        yield
    finally:
        libc.munlockall()


@contextlib.contextmanager
def pinned(cpus: list[int]) -> Iterator[None]:
    """Run this process on ``cpus`` only (``hardware.cpus``) while inside; an empty list leaves it be."""
    if not cpus:
        yield
        return
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, cpus)
    log.info("real-time loop pinned to CPUs %s", cpus)
    try:
        yield
    finally:
        os.sched_setaffinity(0, before)


@contextlib.contextmanager
def real_time_process(config) -> Iterator[None]:
    """A real-time loop's process set-up (``hardware.cpus``, ``hardware.lock_memory``): :func:`pinned`,
    :func:`locked_memory` and :func:`frozen_heap`, entered before the loop's clock starts (locking takes about
    0.2 s, the first collection about 0.1 s)."""
    with pinned(config.cpus), locked_memory(config.lock_memory), frozen_heap():
        yield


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

    The ticks follow a :class:`TickGrid`. A command published more than one period after its nominal time
    is a deadline miss; ticks whose time has passed entirely are run at once, without new messages, each
    counted as a miss. On return the last command has been published once more (the gripper keeps holding
    as it was) and the station's log is closed. KeyboardInterrupt is a clean stop, not an error.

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
    with real_time_process(c):
        grid = TickGrid(
            clock(),
            dt,
            slack=c.tick_slack * dt,
            grace=c.tick_grace * dt,
            gain=c.phase_gain,
            clock_drift=c.clock_drift,
        )
        next_status = clock()
        restarts = 0  # the wrench receiver's sender clock restarts, as the grid has followed them
        try:
            while not should_stop() and (duration is None or station.ticks * dt < duration - 1e-9):
                while not grid.ready(now := clock(), samples := station.pending_wrench_samples()):
                    lcm.HandleSubscriptions(max(0, math.ceil((grid.wake_time(samples) - now) * 1e3)))
                behind = grid.periods_past(clock())
                station.tick(deadline=grid.nominal + dt, catch_up=behind)
                grid.advance(1 + behind)
                if (
                    station.counts()["restarts"] > restarts
                ):  # the sensor's clock restarted: follow the new one
                    restarts = station.counts()["restarts"]
                    grid.restart_stream()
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
    c = standin.config
    with real_time_process(c):  # before the first command
        timeout = c.stand_in.start_timeout
        start = time.perf_counter()
        while not standin.has_command():
            if time.perf_counter() - start > timeout or should_stop():
                raise ValueError(
                    f"hardware.command_channel {c.command_channel!r}: no command within {timeout} s"
                )
            lcm.HandleSubscriptions(10)
        standin.clock = time.perf_counter  # stamps: wall time since the first command, as a real sensor's
        standin.simulator.set_target_realtime_rate(1.0)
        standin.simulator.ResetStatistics()  # real time from now: the scenario clock starts with the command
        while not standin.done() and not should_stop():
            lcm.HandleSubscriptions(0)
            standin.tick()
