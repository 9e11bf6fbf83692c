"""LeafSystems at the LCM boundary: Drake's gripper and force/torque messages <-> gripmpc's signals.

Controller side (:func:`gripmpc.hardware.build_controller_diagram`):

* :class:`WrenchReceiver`: ``lcmt_force_torque`` messages -> ``wrench`` (6) in G, with a staleness watchdog,
  the rejection of old, repeated, non-finite and absurd samples, and a check of the stamps' unit;
* :class:`WsgStatusMonitor`: ``lcmt_schunk_wsg_status`` messages -> the gripper's state, checked against the
  grip the actuator model expects (force not reached, fingers moving while they hold);
* :class:`WsgCommandSender`: grip command -> ``lcmt_schunk_wsg_command`` (:ref:`the WSG mapping <wsg>`).

Robot side (the simulated stand-in, :func:`gripmpc.sim.standin.build_standin_diagram`):

* :class:`WsgCommandReceiver`: ``lcmt_schunk_wsg_command`` messages -> grip command for the stand-in's
  :class:`gripmpc.systems.actuator.GripActuator`;
* :class:`WrenchSender` and :class:`WsgStatusSender`: the simulated sensor and gripper as messages.

Message inputs are abstract ports holding the messages that arrived since the last tick, one row per message
in arrival order (:func:`force_torque_rows`, :func:`status_rows`, :func:`command_rows` make the rows from
decoded messages; the runner that owns the LCM handle fills the ports), so every message is seen, duplicates
and reordering included, and a recorded log fed tick by tick reproduces a run exactly. (Rows, not message
objects: an abstract input value is deep-copied when it is fixed, and a float array copies in microseconds.)

**Frames and signs of the wrench.** ``lcmt_force_torque`` carries ``(fx, fy, fz, tx, ty, tz)`` of the sensor
in its own frame S. The ``wrench`` output is the wrench the gripper applies to what it holds, in G, about
G's origin (a static hold of mass m reads ``(0, 0, +m g, 0, 0, 0)``, z_G up)::

    f_G = sign · R_GS f_S,    tau_G = sign · (R_GS tau_S + p_GS × R_GS f_S),    wrench = [f_G, tau_G] − tare

``R_GS`` (row-major 9 list), ``p_GS`` [m] (S's origin in G), ``sign`` (+1: the sensor reports the wrench the
tool side applies to what it holds; −1: the wrench applied to the sensor by the tool, the usual F/T
convention) and ``tare`` (6) [N, N·m] (the empty gripper's reading, in G) are
:class:`gripmpc.hardware.HardwareConfig` fields. The stand-in publishes G directly (identity, sign +1).

.. _stamps:

**Time stamps.** ``lcmt_force_torque.timestamp`` is documented by Drake's message definition as "The
timestamp in milliseconds"; some drivers copy a microsecond ``utime`` into it instead. Its unit is therefore
a setting (``hardware.wrench_stamp_unit``, :data:`STAMP_UNITS`; default ``ms``, as documented), spoken by the
stand-in and read by the receiver, which checks it against the stream: over the first samples (at least
:data:`STAMP_CHECK_SAMPLES` of them, arriving over at least :data:`STAMP_CHECK_SPAN` s) the stamps must
advance as fast as their arrivals, within a factor :data:`STAMP_RATE_TOLERANCE`. A stream stamped in another
unit (a factor 1000 for ms against us) fails that at once, and the receiver reports it (naming the field and
the unit that fits) and holds the grip, instead of taking the stamps' ages at face value and going stale.
The WSG messages' ``utime`` is microseconds, always (its name, and its comment in Drake's message definitions,
"The timestamp in microseconds", which the generated Python shows under the field after it).

.. _wsg:

**Grip force <-> WSG position-with-force-limit.** A Schunk WSG 50 takes a target finger separation and a
force limit and moves its fingers towards the target until the force limit stops them (Drake's
``SchunkWsgPositionController``: ``grip_force = force_limit``, i.e. the sum of the two fingers' normal
forces, twice gripmpc's per-finger grip). gripmpc therefore commands a force-limited squeeze:

* fingers closed (the actuator model holds or squeezes): ``target_position_mm = closed_position_mm`` (by
  default 0 mm, beyond any held object, so the fingers stop on the object and press with the limit) and
  ``force = force_per_grip × grip command`` (default 2: the sum of both fingers' forces);
* fingers open (the model has opened them: the command stayed below ``GRIP_THRESHOLD`` for the open delay):
  ``target_position_mm = open_position_mm`` and ``force = force_per_grip × open_force`` (the force that
  drives them open).

The MPC's actuator model (the second-order lag of :func:`gripmpc.control.actuator.grip_actuator`, with the
:class:`~gripmpc.systems.actuator.GripActuator`'s open/regrip logic) is then what the gripper does with that
command: the force limit reached through the gripper's force loop, and the opening. The stand-in applies
exactly that model to the commands it receives; on a real WSG, fit ``controller.mpc.actuator_bandwidth_hz``
and ``controller.mpc.actuator_damping`` to a force step, and :class:`WsgStatusMonitor` reports when the status
disagrees.
"""

import logging
import math

import numpy as np
from drake import (
    lcmt_force_torque,
    lcmt_schunk_wsg_command,
    lcmt_schunk_wsg_status,
)
from pydrake.common.containers import namedview
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from gripmpc.data.handover import GRIP_THRESHOLD, RATE_HZ
from gripmpc.hardware.wrench_step import COUNT_FIELDS, WrenchParams, WrenchState, wrench_step

log = logging.getLogger(__name__)

WRENCH_COUNTS = COUNT_FIELDS
"""Entries of :class:`WrenchReceiver`'s ``counts`` output, in order."""

STAMP_UNITS = {"ms": 1e-3, "us": 1e-6}
"""The units of ``lcmt_force_torque.timestamp`` (``hardware.wrench_stamp_unit``) -> seconds per count."""

STAMP_CHECK_SAMPLES = 4
"""Samples (with newer stamps, late ones included) that the stamp-unit check waits for."""

STAMP_CHECK_SPAN = 0.03
"""[s] of arrivals, first to last, that the stamp-unit check waits for (at 120 Hz: the fifth sample, 33 ms
after the first)."""

STAMP_RATE_TOLERANCE = 10**1.5
"""The stamps may advance this factor (≈ 32, halfway to 1000 on a log scale) faster or slower than their
arrivals before the unit is reported wrong. Measured from the first sample to the newest over at least
:data:`STAMP_CHECK_SPAN`, the rate is off by a factor (span + error) / span for an error in one endpoint's
arrival (a delayed sample, a burst after a stall; a dropout is none, it lengthens both differences alike):
a factor 32 needs an error of about 1 s."""

MONITOR_FLAGS = ("status_fresh", "force_short", "fingers_moving", "force_short_events", "slip_events")
"""Entries of :class:`WsgStatusMonitor`'s ``monitor`` output, in order."""


def _rows(port, context, width: int) -> np.ndarray:
    """The (n, width) message rows on an abstract ``*_messages`` input (an unfixed port = none)."""
    if not port.HasValue(context):
        return np.zeros((0, width))
    return np.asarray(port.Eval(context), dtype=float).reshape(-1, width)


def force_torque_rows(messages) -> np.ndarray:
    """(n, 7) rows ``[timestamp, fx, fy, fz, tx, ty, tz]`` of ``lcmt_force_torque`` messages (the stamp in
    its counts, as sent)."""
    return np.array([[m.timestamp, m.fx, m.fy, m.fz, m.tx, m.ty, m.tz] for m in messages], float).reshape(
        -1, 7
    )


def status_rows(messages) -> np.ndarray:
    """(n, 4) rows ``[utime, actual_position_mm, actual_force, actual_speed_mm_per_s]`` of WSG statuses."""
    return np.array(
        [[m.utime, m.actual_position_mm, m.actual_force, m.actual_speed_mm_per_s] for m in messages], float
    ).reshape(-1, 4)


def command_rows(messages) -> np.ndarray:
    """(n, 3) rows ``[utime, target_position_mm, force]`` of ``lcmt_schunk_wsg_command`` messages."""
    return np.array([[m.utime, m.target_position_mm, m.force] for m in messages], float).reshape(-1, 3)


def stamp_unit_seconds(unit, name: str = "stamp_unit") -> float:
    """Seconds per count of a ``timestamp`` in ``unit`` (a key of :data:`STAMP_UNITS`).

    Raises:
        ValueError: naming ``name`` when ``unit`` is not one of them.
    """
    if not isinstance(unit, str) or unit not in STAMP_UNITS:
        raise ValueError(
            f"{name}: expected one of {', '.join(repr(u) for u in STAMP_UNITS)} (the unit of "
            f"lcmt_force_torque.timestamp), got {unit!r}"
        )
    return STAMP_UNITS[unit]


def stamp_unit_report(rate: float, unit: str) -> str | None:
    """What to tell the operator about wrench stamps in ``unit`` that advance ``rate`` s per s of arrivals.

    Returns:
        None when the rate fits (within :data:`STAMP_RATE_TOLERANCE` of 1) or is not known yet (NaN); else
        one line naming ``hardware.wrench_stamp_unit``, how far off the stamps are, and the unit that fits
        (or that none of :data:`STAMP_UNITS` does).
    """
    if not math.isfinite(rate) or 1.0 / STAMP_RATE_TOLERANCE <= rate <= STAMP_RATE_TOLERANCE:
        return None
    factor = rate if rate > 1.0 else (1.0 / rate if rate > 0.0 else math.inf)
    how = f"{factor:.0f}x {'faster' if rate > 1.0 else 'slower'}" if math.isfinite(factor) else "not at all"
    head = (
        f"hardware.wrench_stamp_unit is {unit!r}, but the wrist wrench stamps advance {how} than the "
        f"messages arrive ({rate:.4g} s of stamps per s)"
    )
    fits = [
        u
        for u, seconds in STAMP_UNITS.items()
        if rate > 0.0
        and 1.0 / STAMP_RATE_TOLERANCE <= rate * seconds / STAMP_UNITS[unit] <= STAMP_RATE_TOLERANCE
    ]
    advice = (
        f"the sensor stamps in {fits[0]!r}: set hardware.wrench_stamp_unit={fits[0]}"
        if fits
        else f"no unit of hardware.wrench_stamp_unit ({', '.join(STAMP_UNITS)}) fits them"
    )
    return f"{head}: {advice}. Holding the grip, no release, until restarted with the right unit."


def _positive(name: str, value) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not (math.isfinite(value) and value > 0)
    ):
        raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
    return float(value)


class WrenchReceiver(LeafSystem):
    """``lcmt_force_torque`` messages -> the wrist ``wrench`` in G, never from old or broken data.

    Every ``period`` s the messages that arrived since the last tick are taken in arrival order; a
    ``timestamp`` counts ``stamp_unit`` (:ref:`time stamps <stamps>`). A message
    is ignored and counted when its ``timestamp`` is not newer than the newest one taken
    (``duplicated`` if equal, ``out_of_order`` if older), when it is ``late`` (its age on arrival exceeds
    ``stale_after``; the age is this clock's time minus the timestamp minus the smallest such difference seen,
    which estimates the clocks' offset plus the shortest transport delay, relaxed by ``clock_drift`` s per s
    so that drifting clocks do not age every message), or ``rejected`` when it is non-finite or absurd (a
    force beyond ``max_force`` N or a torque beyond ``max_torque`` N·m). The newest message taken is held
    until it is ``stale_after`` s old; after that the output is NaN (the simulation's dropped-sample
    convention: the release trigger skips it, the controller holds the grip of the last valid load) and
    ``wrench_valid`` reads 0. Each fresh->stale transition counts a ``stale_events`` and logs a warning; the
    return of fresh data logs once.

    **Stamp unit.** Once :data:`STAMP_CHECK_SAMPLES` stamps have been taken (newer ones, accepted or late)
    over at least :data:`STAMP_CHECK_SPAN` s of arrivals, the stamps' rate is estimated once, from the first
    to the newest: (stamp difference × ``stamp_unit``) / (arrival difference). Outside
    :data:`STAMP_RATE_TOLERANCE` of 1 the unit is wrong: the receiver logs :func:`stamp_unit_report` as an
    error at that tick and from then on uses no sample (latched until a sender clock restart: output NaN,
    ``wrench_valid`` 0, no ``stale_events``; the controller holds the grip of the last valid load, no
    release). Samples are used before the check as usual (their values are right; only their ages are not).

    **Sender clock restart.** A sensor driver that restarts stamps from 0 (or whose clock steps far back)
    sends messages that are all older than the newest taken. The receiver takes that as a restart when, while
    the held wrench is stale (older than ``stale_after``, or none), a run of consecutive older messages has
    stamps that strictly increase, at least :data:`STAMP_CHECK_SAMPLES` of them, arriving over at least
    :data:`STAMP_CHECK_SPAN` s, and advancing as fast as they arrive (within :data:`STAMP_RATE_TOLERANCE`).
    The receiver then counts one ``restarts`` and logs a warning, drops the held wrench, the newest stamp and
    the clock offset estimate, starts the stamp check again from the run's first message, and takes the run's
    newest message and everything after it on the new clock. The messages of the run before it stay
    ``out_of_order``, and so does every older message that forms no such run: a single late packet, a burst
    (it arrives within one tick, so its arrivals span nothing), a shuffled burst, old packets between fresh
    ones (a newer or repeated stamp ends the run), or any run while the held wrench is still fresh. The
    restarted clock's wrench is thus used from the later of the tick the held wrench goes stale and the tick
    its run is complete (:data:`STAMP_CHECK_SAMPLES` messages, the newest :data:`STAMP_CHECK_SPAN` s or more
    after the first: at 120 Hz, one a tick, the fifth). After a restart, a message stamped no later than the
    old clock's time at the restart (by its offset estimate) and more than ``stale_after`` s ahead of the new
    clock is a straggler of the old one, sent before the restart: ``out_of_order``. So a wrench of the old
    clock is never aged with the new clock's offset. A restart also ends a latched stamp-unit fault (the
    sender was restarted, perhaps with the right unit); a sender restarted in a wrong unit forms no run (its
    rate does not fit), so it stays stale.

    Ports:
        input ``wrench_messages``: abstract (n, 7) :func:`force_torque_rows` that arrived since the last tick.
        output ``wrench``: (6,) [N, N·m] in G (see the module docstring for R_GS, p_GS, sign and tare), or
            NaN while stale. Computed from the input and the state, so the tick that receives a message
            acts on it (the controller's ticks at the same time read it); it does not depend on any output
            of the controller, so no loop is closed through it.
        output ``wrench_valid``: (1,) 1 while the held wrench is fresh, else 0.
        output ``wrench_age``: (1,) [s] the held wrench's age on this clock (NaN before the first).
        output ``counts``: (7,) :data:`WRENCH_COUNTS`, running totals.
        output ``stamp_check``: (2,) [the stamps' rate [s/s] (NaN until estimated), 1 if it does not fit
            ``stamp_unit`` else 0].

    State (one discrete group, updated every ``period`` s at offset 0): the held wrench (6), the newest
    timestamp [counts], the held sample's time [s], the clock offset [s], the stale flag, the counts (7),
    the stamp check (first stamp [counts] and its arrival [s], stamps taken, rate, mismatch flag), then the
    run of older stamps (length, first stamp [counts] and its arrival [s], newest stamp [counts]) and the
    newest stamp before the last restart [counts]:
    :class:`gripmpc.hardware.wrench_step.WrenchState`, stepped by
    :func:`gripmpc.hardware.wrench_step.wrench_step`.
    """

    def __init__(
        self,
        *,
        period: float = 1.0 / RATE_HZ,
        stale_after: float = 0.05,
        max_force: float = 200.0,
        max_torque: float = 20.0,
        clock_drift: float = 1e-4,
        R_GS=(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        p_GS=(0.0, 0.0, 0.0),
        sign: float = 1.0,
        tare=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        stamp_unit: str = "ms",
    ):
        """Make the receiver.

        Args:
            period: tick period [s] (the controller's).
            stale_after: age [s] beyond which a wrench is not used (> 0).
            max_force, max_torque: largest plausible |force| [N] and |torque| [N·m] in S (> 0).
            clock_drift: [s/s] by which the clock offset estimate relaxes (>= 0).
            R_GS: 9 floats, row-major rotation from S to G (v_G = R_GS v_S).
            p_GS: (3,) [m] the sensor origin in G.
            sign: +1 or -1 (see the module docstring).
            tare: (6,) [N, N·m] subtracted in G.
            stamp_unit: the unit of ``timestamp``, a key of :data:`STAMP_UNITS` (default ``"ms"``, as
                Drake's message definition documents).

        Raises:
            ValueError: naming the argument that is out of range.
        """
        super().__init__()
        self._period = _positive("period", period)
        self._stale_after = _positive("stale_after", stale_after)
        self._unit = stamp_unit
        self._stamp_s = stamp_unit_seconds(stamp_unit)
        self._max_force = _positive("max_force", max_force)
        self._max_torque = _positive("max_torque", max_torque)
        if not (math.isfinite(clock_drift) and clock_drift >= 0):
            raise ValueError(f"clock_drift: expected a finite number >= 0, got {clock_drift!r}")
        self._drift = float(clock_drift)
        self._set_sensor_frame(R_GS, p_GS, sign, tare)
        self._params = WrenchParams(
            period=self._period,
            stale_after=self._stale_after,
            max_force=self._max_force,
            max_torque=self._max_torque,
            drift=self._drift,
            stamp_s=self._stamp_s,
            X=self._X,
            tare=self._tare,
            check_samples=STAMP_CHECK_SAMPLES,
            check_span=STAMP_CHECK_SPAN,
            misfits=lambda rate: stamp_unit_report(rate, stamp_unit) is not None,
        )
        self._declare_state_and_ports()

    def _set_sensor_frame(self, R_GS, p_GS, sign, tare) -> None:
        """Check the sensor's pose in G, sign and tare; build the (6, 6) map of S wrenches to G."""
        from gripmpc.systems.frames import as_rotation

        self._R = as_rotation(np.reshape(np.asarray(R_GS, dtype=float), (3, 3)), "R_GS")
        self._p = np.asarray(p_GS, dtype=float)
        if self._p.shape != (3,) or not np.isfinite(self._p).all():
            raise ValueError(f"p_GS: expected a finite (3,) position [m], got {p_GS!r}")
        if sign not in (1, -1, 1.0, -1.0):
            raise ValueError(f"sign: expected +1 or -1, got {sign!r}")
        self._sign = float(sign)
        px, py, pz = self._p
        p_cross = np.array([[0.0, -pz, py], [pz, 0.0, -px], [-py, px, 0.0]])
        self._X = self._sign * np.block([[self._R, np.zeros((3, 3))], [p_cross @ self._R, self._R]])  # (6, 6)
        self._tare = np.asarray(tare, dtype=float)
        if self._tare.shape != (6,) or not np.isfinite(self._tare).all():
            raise ValueError(f"tare: expected a finite (6,) wrench [N, N·m], got {tare!r}")

    def _declare_state_and_ports(self) -> None:
        """The messages input, the state (see the class docstring), its next-state cache, and the outputs."""
        self._input = self.DeclareAbstractInputPort("wrench_messages", AbstractValue.Make(np.zeros((0, 7))))
        self._state = self.DeclareDiscreteState(WrenchState.initial().pack())
        self._next = self.DeclareCacheEntry(
            "next_state",
            ValueProducer(allocate=lambda: AbstractValue.Make(WrenchState.initial()), calc=self._calc_next),
            prerequisites_of_calc={self.time_ticket(), self.xd_ticket(), self.all_input_ports_ticket()},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        after = {self._next.ticket()}
        self.DeclareVectorOutputPort("wrench", 6, self._calc_wrench, prerequisites_of_calc=after)
        self.DeclareVectorOutputPort("wrench_valid", 1, self._calc_valid, prerequisites_of_calc=after)
        self.DeclareVectorOutputPort("wrench_age", 1, self._calc_age, prerequisites_of_calc=after)
        self.DeclareVectorOutputPort(
            "counts", len(WRENCH_COUNTS), self._calc_counts, prerequisites_of_calc=after
        )
        self.DeclareVectorOutputPort("stamp_check", 2, self._calc_stamp_check, prerequisites_of_calc=after)

    @property
    def stale_after(self) -> float:
        """Age [s] beyond which a wrench is not used."""
        return self._stale_after

    @property
    def stamp_unit(self) -> str:
        """The unit of ``timestamp`` (a key of :data:`STAMP_UNITS`)."""
        return self._unit

    @property
    def stamp_seconds(self) -> float:
        """Seconds per count of ``timestamp``."""
        return self._stamp_s

    def newest_timestamp(self, context) -> float:
        """The newest ``timestamp`` [counts of ``stamp_unit``] taken (accepted or late) in this system's
        context; -inf: none."""
        return float(self._state_of(context).utime)

    def stamp_check(self, context) -> tuple[float, bool]:
        """The stamps' rate [s/s] (NaN until estimated) and whether it misfits ``stamp_unit``, in this
        system's context (its state: what the last update decided)."""
        s = self._state_of(context)
        return float(s.rate), bool(s.mismatch)

    def stamp_report(self, context) -> str | None:
        """:func:`stamp_unit_report` of the stamps' rate in this system's context (None: fits, or unknown)."""
        rate, mismatch = self.stamp_check(context)
        return stamp_unit_report(rate, self._unit) if mismatch else None

    def to_gripper_frame(self, w_S: np.ndarray) -> np.ndarray:
        """(6,) sensor wrench [N, N·m] in S -> the wrench the gripper applies, in G about G, tared."""
        return self._params.to_gripper_frame(w_S)

    def _state_of(self, context) -> WrenchState:
        """The named state in ``context`` (a copy)."""
        return WrenchState.unpack(context.get_discrete_state(self._state).get_value())

    def _calc_next(self, context, value) -> None:
        """The state after this tick (pure: the update stores it, the outputs read it)."""
        rows = _rows(self._input, context, 7)
        value.set_value(wrench_step(self._state_of(context), rows, context.get_time(), self._params))

    def _update(self, context, discrete_state) -> None:
        old = self._state_of(context)
        new = self._next.Eval(context)
        if new.restarts > old.restarts:
            log.warning(
                "wrist wrench sensor's clock restarted: its stamps went back from %.0f to %.0f %s and run "
                "on; clock offset and stamp check started again, its messages taken from now on",
                old.utime,
                new.utime,
                self._unit,
            )
        if new.mismatch and not old.mismatch:
            log.error("%s", stamp_unit_report(float(new.rate), self._unit))
        elif new.stale and not old.stale and not new.mismatch:
            log.warning(
                "wrist wrench stale (no usable message for more than %.0f ms): holding the grip, no release",
                self._stale_after * 1e3,
            )
        elif old.stale and not new.stale and old.accepted > 0:
            log.info("wrist wrench fresh again after %.0f ms", (context.get_time() - old.sample) * 1e3)
        discrete_state.get_mutable_vector(self._state).SetFromVector(new.pack())

    def _calc_wrench(self, context, output) -> None:
        s = self._next.Eval(context)
        output.SetFromVector(np.full(6, np.nan) if s.stale else s.held)

    def _calc_valid(self, context, output) -> None:
        output.SetAtIndex(0, 0.0 if self._next.Eval(context).stale else 1.0)

    def _calc_age(self, context, output) -> None:
        age = context.get_time() - self._next.Eval(context).sample
        output.SetAtIndex(0, age if math.isfinite(age) else math.nan)

    def _calc_counts(self, context, output) -> None:
        output.SetFromVector(self._next.Eval(context).counts)

    def _calc_stamp_check(self, context, output) -> None:
        s = self._next.Eval(context)
        output.SetFromVector([s.rate, s.mismatch])


WsgMonitorState = namedview(
    "WsgMonitorState",
    [
        "width",  # [m] finger separation of the newest status (NaN before the first)
        "force",  # [N] its actual force (the WSG's sum of both fingers)
        "speed",  # [m/s] its finger speed
        "utime",  # [us] its utime (-inf: none)
        "arrival",  # [s] its arrival on this clock (-inf: none)
        "short_time",  # [s] how long the force has been short
        "short",  # force-short flag (0/1)
        "moving",  # fingers-moving flag (0/1)
        "short_events",  # force-short events
        "slip_events",  # slip events
        "closed",  # [s] when the model's fingers closed (inf while open)
    ],
)
"""The named view of :class:`WsgStatusMonitor`'s state vector (one discrete group, in this order)."""


class WsgStatusMonitor(LeafSystem):
    """``lcmt_schunk_wsg_status`` messages -> the gripper's state, checked against the expected grip.

    The newest status (by ``utime``; older or repeated ones are ignored) is held. Once the actuator model's
    fingers have been closed for ``settle_time`` s, and for a status that is fresh (arrived less than
    ``stale_after`` s ago; a WSG reporting at 20 Hz is fresh for 0.25 s by default) and arrived after that
    (so the fingers' own closing and opening are not taken for a slip):

    * **force not reached**: ``actual_force`` stays below ``(1 - force_tolerance) × force_per_grip ×
      expected_grip`` for longer than ``settle_time`` s (the gripper does not squeeze as the model says);
    * **fingers moving**: ``|actual_speed_mm_per_s|`` exceeds ``slip_speed`` mm/s while the gripper holds (the
      model expects at least :data:`~gripmpc.data.handover.GRIP_THRESHOLD` per finger and the status reports
      a positive force): fingers that hold still on an object do not move, so the object slips, deforms, or
      is being pulled out.

    Each start of either condition counts an event and logs a warning. Nothing here changes the grip: the
    report is for the operator (status line, metrics). The monitor is not in the control loop.

    Ports:
        input ``status_messages``: abstract (n, 4) :func:`status_rows` since the last tick.
        input ``expected_grip``: (1,) [N] per-finger grip of the actuator model.
        input ``finger_forces``: (2,) the actuator model's finger forces; ``finger_forces[0] > 0`` = open.
        output ``gripper``: (3,) [finger separation [m], actual force [N] (the WSG's sum), speed [m/s]] of
            the newest status (NaN before the first).
        output ``monitor``: (5,) :data:`MONITOR_FLAGS` (0/1 flags, then running event counts).

    State: one discrete group of 11, updated every ``period`` s at offset 0, read and written through the
    ``WsgMonitorState`` named view of this module (width, force, speed, utime, arrival, short_time, short,
    moving, short_events, slip_events, closed).
    """

    def __init__(
        self,
        *,
        period: float = 1.0 / RATE_HZ,
        stale_after: float = 0.25,
        force_per_grip: float = 2.0,
        force_tolerance: float = 0.2,
        settle_time: float = 0.15,
        slip_speed: float = 5.0,
    ):
        """Make the monitor (arguments: see the class docstring; all > 0, force_tolerance < 1).

        Raises:
            ValueError: naming the argument that is out of range.
        """
        super().__init__()
        self._period = _positive("period", period)
        self._stale_after = _positive("stale_after", stale_after)
        self._ratio = _positive("force_per_grip", force_per_grip)
        self._tolerance = _positive("force_tolerance", force_tolerance)
        if self._tolerance >= 1:
            raise ValueError(f"force_tolerance: expected a fraction in (0, 1), got {force_tolerance!r}")
        self._settle = _positive("settle_time", settle_time)
        self._slip_speed = _positive("slip_speed", slip_speed)
        self._input = self.DeclareAbstractInputPort("status_messages", AbstractValue.Make(np.zeros((0, 4))))
        self._expected = self.DeclareVectorInputPort("expected_grip", 1)
        self._fingers = self.DeclareVectorInputPort("finger_forces", 2)
        state0 = WsgMonitorState.Zero()
        state0.width = state0.force = state0.speed = np.nan
        state0.utime = state0.arrival = -math.inf
        state0.closed = math.inf
        self._state = self.DeclareDiscreteState(state0[:])
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        state_only = {self.xd_ticket()}
        self.DeclareVectorOutputPort("gripper", 3, self._calc_gripper, prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort(
            "monitor", len(MONITOR_FLAGS), self._calc_monitor, prerequisites_of_calc=state_only
        )

    def _update(self, context, discrete_state) -> None:
        s = WsgMonitorState(context.get_discrete_state(self._state).get_value().copy())
        t = context.get_time()
        for utime, position_mm, force, speed_mm_per_s in _rows(self._input, context, 4):
            if not utime > s.utime:
                continue
            s.utime = utime
            s.arrival = t
            s.width = 1e-3 * position_mm
            s.force = force
            s.speed = 1e-3 * speed_mm_per_s
        if self._fingers.Eval(context)[0] > 0.0:
            s.closed = math.inf  # open
        elif s.closed == math.inf:
            s.closed = t
        checked = (
            s.arrival >= s.closed + self._settle - 1e-9
            and t - s.arrival <= self._stale_after
            and math.isfinite(s.force)
            and math.isfinite(s.speed)
        )
        want = self._ratio * float(self._expected.Eval(context)[0])
        short_now = bool(checked and s.force < (1.0 - self._tolerance) * want)
        s.short_time = s.short_time + self._period if short_now else 0.0
        short = s.short_time > self._settle + 1e-9
        # Holding: the model expects a grip (at least the data set's 1 N contact threshold) and the gripper
        # reports a squeeze; fingers that open after a release, or pads that relax as the grip falls to 0,
        # move without anything slipping.
        holding = want >= self._ratio * GRIP_THRESHOLD and s.force > 0.0
        moving = bool(checked and holding and abs(s.speed) * 1e3 > self._slip_speed)
        if short and not s.short:
            s.short_events += 1
            log.warning("gripper force not reached: %.2f N of %.2f N for %.2f s", s.force, want, self._settle)
        if moving and not s.moving:
            s.slip_events += 1
            log.warning(
                "gripper fingers moving at %.1f mm/s while holding: the object may slip", s.speed * 1e3
            )
        s.short, s.moving = float(short), float(moving)
        discrete_state.get_mutable_vector(self._state).SetFromVector(s[:])

    def _calc_gripper(self, context, output) -> None:
        s = WsgMonitorState(context.get_discrete_state(self._state).get_value())
        output.SetFromVector([s.width, s.force, s.speed])

    def _calc_monitor(self, context, output) -> None:
        s = WsgMonitorState(context.get_discrete_state(self._state).get_value())
        fresh = context.get_time() - s.arrival <= self._stale_after
        output.SetFromVector([float(fresh), s.short, s.moving, s.short_events, s.slip_events])


class WsgCommandSender(LeafSystem):
    """Grip command -> ``lcmt_schunk_wsg_command`` (position with force limit; module docstring).

    Ports:
        input ``grip_force_command``: (1,) per-finger grip command [N] (the controller's).
        input ``finger_forces``: (2,) the actuator model's finger forces: ``[0] > 0`` means the model has
            opened the fingers.
        output ``wsg_command``: abstract ``lcmt_schunk_wsg_command``; ``utime`` is this clock's time [us].
            Both inputs come from state, so this output changes only at ticks.
    """

    def __init__(
        self,
        *,
        force_per_grip: float = 2.0,
        closed_position_mm: float = 0.0,
        open_position_mm: float = 110.0,
        open_force: float = 2.0,
    ):
        """Make the sender.

        Args:
            force_per_grip: WSG ``force`` [N] per N of per-finger grip (> 0; 2 = the sum of both fingers).
            closed_position_mm: target separation [mm] while holding (below the object's width).
            open_position_mm: target separation [mm] when open (above closed_position_mm).
            open_force: per-finger force [N] that drives the fingers open (> 0).

        Raises:
            ValueError: naming the argument that is out of range.
        """
        super().__init__()
        self._ratio = _positive("force_per_grip", force_per_grip)
        self._open_force = _positive("open_force", open_force)
        if not (math.isfinite(closed_position_mm) and math.isfinite(open_position_mm)) or (
            open_position_mm <= closed_position_mm
        ):
            raise ValueError(
                f"open_position_mm: expected a finite target above closed_position_mm = "
                f"{closed_position_mm}, "
                f"got {open_position_mm!r}"
            )
        self._closed, self._open = float(closed_position_mm), float(open_position_mm)
        self._command = self.DeclareVectorInputPort("grip_force_command", 1)
        self._fingers = self.DeclareVectorInputPort("finger_forces", 2)
        self.DeclareAbstractOutputPort(
            "wsg_command", lambda: AbstractValue.Make(lcmt_schunk_wsg_command()), self._calc
        )

    def _calc(self, context, value) -> None:
        msg = lcmt_schunk_wsg_command()
        msg.utime = round(context.get_time() * 1e6)
        if self._fingers.Eval(context)[0] > 0.0:
            msg.target_position_mm, msg.force = self._open, self._ratio * self._open_force
        else:
            msg.target_position_mm = self._closed
            msg.force = self._ratio * max(float(self._command.Eval(context)[0]), 0.0)
        value.set_value(msg)


class WsgCommandReceiver(LeafSystem):
    """The simulated WSG's command intake: ``lcmt_schunk_wsg_command`` -> per-finger grip command.

    The newest command (by ``utime``) is held. A closing target (below ``open_position_mm``) asks for a
    squeeze limited by ``force``: grip command ``force_scale × force / force_per_grip``; an opening target
    asks for 0 (the stand-in's GripActuator then opens the fingers after its open delay, as the controller's
    actuator model did). Before the first command the output is ``initial_grip``.

    Ports:
        input ``command_messages``: abstract (n, 3) :func:`command_rows` since the last tick.
        output ``grip_force_command``: (1,) [N], from state.
        output ``commands_received``: (1,) running count of commands taken, from state.

    Args:
        period: tick period [s].
        force_per_grip: as :class:`WsgCommandSender`.
        open_position_mm: targets at or above this open.
        force_scale: fraction of the commanded force the gripper achieves (1 = all; a fault to inject).
        initial_grip: [N] held before the first command.
    """

    def __init__(
        self,
        *,
        period: float = 1.0 / RATE_HZ,
        force_per_grip: float = 2.0,
        open_position_mm: float = 110.0,
        force_scale: float = 1.0,
        initial_grip: float = 0.0,
    ):
        super().__init__()
        self._period = _positive("period", period)
        self._ratio = _positive("force_per_grip", force_per_grip)
        self._scale = _positive("force_scale", force_scale)
        self._open = float(open_position_mm)
        self._input = self.DeclareAbstractInputPort("command_messages", AbstractValue.Make(np.zeros((0, 3))))
        self._state = self.DeclareDiscreteState(np.array([float(initial_grip), -math.inf, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "grip_force_command",
            1,
            lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._state).GetAtIndex(0)),
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.DeclareVectorOutputPort(
            "commands_received",
            1,
            lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._state).GetAtIndex(2)),
            prerequisites_of_calc={self.xd_ticket()},
        )

    def _update(self, context, discrete_state) -> None:
        grip, utime, count = context.get_discrete_state(self._state).get_value()
        for stamp, target_mm, force in _rows(self._input, context, 3):
            if not stamp > utime or not (math.isfinite(force) and math.isfinite(target_mm)):
                continue
            utime, count = stamp, count + 1
            grip = self._scale * max(force, 0.0) / self._ratio if target_mm < self._open else 0.0
        discrete_state.get_mutable_vector(self._state).SetFromVector([grip, utime, count])


class WrenchSender(LeafSystem):
    """The simulated wrist sensor's ``wrench`` (6, in G) -> ``lcmt_force_torque`` stamped with this clock.

    Ports:
        input ``wrench``: (6,) [fx, fy, fz, tx, ty, tz] [N, N·m].
        output ``force_torque``: abstract ``lcmt_force_torque``, ``timestamp`` = time in ``stamp_unit``
            (rounded to a whole count).

    Args:
        stamp_unit: a key of :data:`STAMP_UNITS` (default ``"ms"``: as the message documents).

    Raises:
        ValueError: naming ``stamp_unit`` when it is not one.
    """

    def __init__(self, *, stamp_unit: str = "ms"):
        super().__init__()
        self._stamp_s = stamp_unit_seconds(stamp_unit)
        self._wrench = self.DeclareVectorInputPort("wrench", 6)
        self.DeclareAbstractOutputPort(
            "force_torque", lambda: AbstractValue.Make(lcmt_force_torque()), self._calc
        )

    def _calc(self, context, value) -> None:
        msg = lcmt_force_torque()
        msg.timestamp = round(context.get_time() / self._stamp_s)
        msg.fx, msg.fy, msg.fz, msg.tx, msg.ty, msg.tz = (float(x) for x in self._wrench.Eval(context))
        value.set_value(msg)


class WsgStatusSender(LeafSystem):
    """The simulated gripper's state -> ``lcmt_schunk_wsg_status``.

    Ports:
        input ``grip_force``: (1,) applied per-finger grip [N] (the stand-in's actuator).
        input ``finger_state``: (4,) the giver's finger joints [q_left, q_right, v_left, v_right] [m, m/s]
            (q = y_G of each pad face: the separation is q_left - q_right).
        output ``wsg_status``: abstract ``lcmt_schunk_wsg_status``: ``actual_position_mm`` the separation,
            ``actual_force`` = force_per_grip × grip, ``actual_speed_mm_per_s`` its rate, ``utime`` time [us].

    Args:
        force_per_grip: as :class:`WsgCommandSender`.
    """

    def __init__(self, *, force_per_grip: float = 2.0):
        super().__init__()
        self._ratio = _positive("force_per_grip", force_per_grip)
        self._grip = self.DeclareVectorInputPort("grip_force", 1)
        self._fingers = self.DeclareVectorInputPort("finger_state", 4)
        self.DeclareAbstractOutputPort(
            "wsg_status", lambda: AbstractValue.Make(lcmt_schunk_wsg_status()), self._calc
        )

    def _calc(self, context, value) -> None:
        q_left, q_right, v_left, v_right = self._fingers.Eval(context)
        msg = lcmt_schunk_wsg_status()
        msg.utime = round(context.get_time() * 1e6)
        msg.actual_position_mm = 1e3 * (q_left - q_right)
        msg.actual_speed_mm_per_s = 1e3 * (v_left - v_right)
        msg.actual_force = self._ratio * float(self._grip.Eval(context)[0])
        value.set_value(msg)


__all__ = [
    "MONITOR_FLAGS",
    "STAMP_CHECK_SAMPLES",
    "STAMP_CHECK_SPAN",
    "STAMP_RATE_TOLERANCE",
    "STAMP_UNITS",
    "WRENCH_COUNTS",
    "WrenchReceiver",
    "WrenchSender",
    "WsgCommandReceiver",
    "WsgCommandSender",
    "WsgStatusMonitor",
    "WsgStatusSender",
    "command_rows",
    "force_torque_rows",
    "stamp_unit_report",
    "stamp_unit_seconds",
    "status_rows",
]
