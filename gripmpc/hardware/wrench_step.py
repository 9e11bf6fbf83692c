"""The wrench receiver's step: the messages of one tick -> the held wrench, its age, the counts and the
stamp check, as a plain function of a named state (numpy; no Drake).

:class:`gripmpc.hardware.lcm_interface.WrenchReceiver` is the Drake adapter of :func:`wrench_step`: every
tick it unpacks :class:`WrenchState` from its discrete state (:meth:`WrenchState.unpack`), steps on the
message rows that arrived (:func:`gripmpc.hardware.lcm_interface.force_torque_rows`), and packs the result
back (:meth:`WrenchState.pack`); its docstring gives the rules (what is rejected, late or stale, the stamp
unit's check, the sender clock's restart).
"""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Callable

import numpy as np

SIZE = 27
"""Length of :meth:`WrenchState.pack`."""

COUNT_FIELDS = ("accepted", "duplicated", "out_of_order", "late", "rejected", "stale_events", "restarts")
"""The running counts of :class:`WrenchState`, in the order of :meth:`WrenchState.counts` (the receiver's
``counts`` output)."""


@dc.dataclass(frozen=True)
class WrenchParams:
    """What :func:`wrench_step` needs besides its state and inputs (fixed for a receiver; the arguments of
    :class:`gripmpc.hardware.lcm_interface.WrenchReceiver`, which documents them).

    Attributes:
        period: the tick [s]; stale_after: [s] the age beyond which a wrench is not used.
        max_force, max_torque: the largest plausible |force| [N] and |torque| [N·m] in S.
        drift: [s/s] by which the clock offset estimate relaxes.
        stamp_s: seconds per count of ``timestamp``.
        X: (6, 6) sensor wrench in S -> the wrench the gripper applies, in G about G (the sign included);
            tare: (6,) [N, N·m] subtracted in G.
        check_samples, check_span: the stamps taken and the span [s] of their arrivals the stamp check waits
            for; a run of older stamps must be as long and span as much to be taken as the sender clock's
            restart (> 0).
        misfits: ``misfits(rate)``: whether stamps that advance ``rate`` s per s of arrivals are in the
            wrong unit.
    """

    period: float
    stale_after: float
    max_force: float
    max_torque: float
    drift: float
    stamp_s: float
    X: np.ndarray
    tare: np.ndarray
    check_samples: int
    check_span: float
    misfits: Callable[[float], bool]

    def to_gripper_frame(self, w_S: np.ndarray) -> np.ndarray:
        """(6,) sensor wrench [N, N·m] in S -> the wrench the gripper applies, in G about G, tared."""
        return self.X @ w_S - self.tare


@dc.dataclass
class WrenchState:
    """The receiver's memory between ticks, named (packed for Drake by :meth:`pack`, in this order).

    Attributes:
        held: (6,) the held wrench [N, N·m] in G, tared (NaN before the first).
        utime: the newest timestamp taken [counts] (-inf: none).
        sample: [s] when the held wrench was taken, on this clock (-inf: none).
        offset: [s] the clock offset estimate (inf: none yet).
        stale: the held wrench is stale (0/1).
        accepted, duplicated, out_of_order, late, rejected, stale_events, restarts: the running counts.
        first_stamp: the stamp check's first stamp [counts]; first_arrival: its arrival [s].
        taken: the stamps taken (newer ones, accepted or late).
        rate: [s/s] the stamps' rate (NaN until estimated); mismatch: it does not fit the unit (0/1).
        run: the consecutive out-of-order messages whose stamps strictly increase (0: none);
            run_first_stamp [counts], run_first_arrival [s]: its first; run_stamp [counts]: its newest.
        before: [counts] the sender's old clock at its last restart, by the offset estimate then (the newest
            stamp it can have sent; -inf: none).
    All numbers are float64, as in the packed vector (the counters hold whole numbers).
    """

    held: np.ndarray
    utime: float
    sample: float
    offset: float
    stale: float
    accepted: float
    duplicated: float
    out_of_order: float
    late: float
    rejected: float
    stale_events: float
    restarts: float
    first_stamp: float
    first_arrival: float
    taken: float
    rate: float
    mismatch: float
    run: float
    run_first_stamp: float
    run_first_arrival: float
    run_stamp: float
    before: float

    @classmethod
    def initial(cls) -> WrenchState:
        """Nothing taken yet: no wrench held (stale), no clock offset, no stamp rate."""
        return cls(
            held=np.full(6, np.nan),
            utime=-math.inf,
            sample=-math.inf,
            offset=math.inf,
            stale=1.0,
            accepted=0.0,
            duplicated=0.0,
            out_of_order=0.0,
            late=0.0,
            rejected=0.0,
            stale_events=0.0,
            restarts=0.0,
            first_stamp=0.0,
            first_arrival=0.0,
            taken=0.0,
            rate=math.nan,
            mismatch=0.0,
            run=0.0,
            run_first_stamp=0.0,
            run_first_arrival=0.0,
            run_stamp=0.0,
            before=-math.inf,
        )

    @property
    def counts(self) -> np.ndarray:
        """(7,) the running counts in the order of :data:`COUNT_FIELDS`."""
        c = self
        return np.array(
            [c.accepted, c.duplicated, c.out_of_order, c.late, c.rejected, c.stale_events, c.restarts]
        )

    def pack(self) -> np.ndarray:
        """(SIZE,) the state as one vector: held (6), utime, sample, offset, stale, the counts (7), then
        first_stamp, first_arrival, taken, rate, mismatch, then run, run_first_stamp, run_first_arrival,
        run_stamp, before."""
        return np.concatenate([self.held, self._scalars()])

    @classmethod
    def unpack(cls, vector) -> WrenchState:
        """The inverse of :meth:`pack` (copies: the result shares nothing with ``vector``).

        Raises:
            ValueError: if ``vector`` does not hold :data:`SIZE` values.
        """
        v = np.array(vector, dtype=float)
        if v.shape != (SIZE,):
            raise ValueError(f"wrench receiver state: expected {SIZE} values, got {v.size}")
        return cls(v[:6], *v[6:].tolist())  # the fields in their packed order

    def copy(self) -> WrenchState:
        """A deep copy (the array too; one constructor call: this runs every tick)."""
        return WrenchState(self.held.copy(), *self._scalars())

    def _scalars(self) -> list[float]:
        """The scalars in their packed order (everything after ``held``)."""
        return [
            self.utime,
            self.sample,
            self.offset,
            self.stale,
            self.accepted,
            self.duplicated,
            self.out_of_order,
            self.late,
            self.rejected,
            self.stale_events,
            self.restarts,
            self.first_stamp,
            self.first_arrival,
            self.taken,
            self.rate,
            self.mismatch,
            self.run,
            self.run_first_stamp,
            self.run_first_arrival,
            self.run_stamp,
            self.before,
        ]


def wrench_step(state: WrenchState, rows: np.ndarray, t: float, params: WrenchParams) -> WrenchState:
    """One tick of the wrench receiver.

    Args:
        state: the memory after the last tick (not modified).
        rows: (n, 7) the messages that arrived since the last tick, ``[timestamp, fx, fy, fz, tx, ty, tz]``
            (the stamp in counts, the wrench [N, N·m] in S), in arrival order.
        t: this clock's time [s] of the tick.
        params: the fixed settings (:class:`WrenchParams`).

    Returns:
        The memory after this tick (the wrench output is its ``held`` unless ``stale``).
    """
    s = state.copy()
    s.offset += params.drift * params.period  # relax the offset estimate (see the receiver's docstring)
    for row in rows:
        _take(s, row[0], row[1:], t, params)
    if s.mismatch:
        s.held, s.sample = np.full(6, np.nan), -math.inf  # nothing held: stale, but not a stale event
    stale = not (t - s.sample <= params.stale_after)
    if stale and not s.stale and s.accepted > 0 and not s.mismatch:
        s.stale_events += 1
    s.stale = float(stale)
    return s


def _take(s: WrenchState, stamp: float, w_S: np.ndarray, t: float, params: WrenchParams) -> None:
    """Take one message (its stamp [counts] and wrench (6,) in S) arriving at ``t`` [s] into ``s``, in place:
    rejected, duplicated, out of order, late, or accepted (then held); an older stamp that completes a run
    showing the sender's clock restarted (:func:`_run_shows_a_restart`) restarts the receiver's view of that
    clock (:func:`_restart`) and is then taken as the new clock's first; after a restart, a straggler of the
    old clock is out of order."""
    if not (
        np.isfinite(w_S).all()
        and math.isfinite(stamp)
        and np.linalg.norm(w_S[:3]) <= params.max_force
        and np.linalg.norm(w_S[3:]) <= params.max_torque
    ):
        s.rejected += 1
        return
    if stamp <= s.utime:
        if stamp == s.utime:
            s.duplicated += 1
            s.run = 0.0  # the old clock's stamp again: no run of a new one
            return
        if not _run_shows_a_restart(s, stamp, t, params):
            s.out_of_order += 1
            return
        _restart(s, t, params)
    elif stamp <= s.before and t + params.stale_after < stamp * params.stamp_s + s.offset < math.inf:
        s.out_of_order += 1  # a straggler of the clock before the restart, far ahead of the new one
        return
    s.run = 0.0  # a newer stamp ends any run of older ones
    s.utime = stamp
    check_stamps(s, stamp, t, params)
    if s.mismatch:
        return  # the unit is wrong: no sample is used
    s.offset = min(s.offset, t - stamp * params.stamp_s)
    sample_time = stamp * params.stamp_s + s.offset  # when it was taken, on this clock
    if t - sample_time > params.stale_after:
        s.late += 1
        return
    s.accepted += 1
    s.held = params.to_gripper_frame(w_S)
    s.sample = sample_time


def _run_shows_a_restart(s: WrenchState, stamp: float, t: float, params: WrenchParams) -> bool:
    """Add an older stamp [counts] arriving at ``t`` [s] to the run of older stamps in ``s`` (in place; one
    not above the run's newest starts a new run); whether the run now shows the sender's clock restarted.

    It does when, while the held wrench is stale at ``t`` (older than ``stale_after``, or none), the run holds
    at least ``check_samples`` stamps, strictly increasing, whose arrivals span at least ``check_span`` s, and
    the stamps advance as fast as they arrive (their rate, first to newest, does not ``misfit`` the unit). A
    single late packet is a run of one; a burst of old packets, sorted or shuffled, arrives within one tick
    (no span) or does not increase; a fresh stream interleaved with old packets breaks the run.
    """
    if s.run > 0 and stamp > s.run_stamp:
        s.run += 1
    else:
        s.run, s.run_first_stamp, s.run_first_arrival = 1.0, stamp, t
    s.run_stamp = stamp
    span = t - s.run_first_arrival
    return (
        not (t - s.sample <= params.stale_after)
        and s.run >= params.check_samples
        and span >= params.check_span - 1e-9
        and span > 0.0
        and not params.misfits((stamp - s.run_first_stamp) * params.stamp_s / span)
    )


def _restart(s: WrenchState, t: float, params: WrenchParams) -> None:
    """The sender's clock restarted at ``t`` [s] (in place): count it, and forget all of its old clock, the
    held wrench, the newest stamp and the clock offset estimate, keeping as ``before`` the old clock's time
    then (by that estimate; at least the newest stamp). The stamp check starts again from the run's first
    stamp and arrival (the new clock's first messages; the run's newest, taken next, completes it). A later
    message stamped at or before ``before`` and more than ``stale_after`` ahead of the new clock is a
    straggler of the old one, sent before the restart: out of order."""
    s.restarts += 1
    s.before = max(s.utime, (t - s.offset) / params.stamp_s)  # the old clock's now (offset inf: -inf)
    s.held, s.sample = np.full(6, np.nan), -math.inf
    s.utime, s.offset = -math.inf, math.inf
    s.first_stamp, s.first_arrival, s.taken = s.run_first_stamp, s.run_first_arrival, s.run - 1.0
    s.rate, s.mismatch = math.nan, 0.0


def check_stamps(s: WrenchState, stamp: float, t: float, params: WrenchParams) -> None:
    """Count a newer stamp [counts] taken at ``t`` [s] into the stamp check of ``s`` (in place): once
    ``check_samples`` stamps span at least ``check_span`` s of arrivals, estimate their rate (first to newest)
    and set ``mismatch`` if it misfits the unit."""
    if s.taken == 0:
        s.first_stamp, s.first_arrival = stamp, t
    s.taken += 1
    span = t - s.first_arrival
    if math.isnan(s.rate) and s.taken >= params.check_samples and span >= params.check_span - 1e-9:
        s.rate = (stamp - s.first_stamp) * params.stamp_s / span
        s.mismatch = float(params.misfits(float(s.rate)))


__all__ = ["COUNT_FIELDS", "SIZE", "WrenchParams", "WrenchState", "check_stamps", "wrench_step"]
