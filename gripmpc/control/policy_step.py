"""The release policies' step: the release latch, the clock since release and the load share's calibration,
as plain functions of a named state (numpy; no Drake).

The policies of :mod:`gripmpc.systems.policies` are 120 Hz Drake adapters of :func:`policy_step`: every tick
they unpack :class:`PolicyState` (:class:`LoadShareState` for the load share) from their memory vector, step,
and pack it back (:meth:`PolicyState.pack`); the reference is then the policy's profile of the new state.
That module's docstring gives the design (the interface, the laws, dropped samples).
"""

from __future__ import annotations

import dataclasses as dc
import logging
from collections.abc import Callable
from typing import ClassVar

import numpy as np

from gripmpc.data.handover import giver_hold_tare

log = logging.getLogger(__name__)

HELD_LOAD_MIN = 1e-6
"""[N] below this |L_hold| there is no held load to share (the share reads 1)."""


@dc.dataclass
class PolicyState:
    """The memory every release policy keeps between ticks, named (packed for Drake by :meth:`pack`, in this
    order).

    Attributes:
        released: release has started (latched, 0/1).
        elapsed: ticks since release started (0 on the release tick; dropped samples count for a clocked
            policy).
    """

    released: float = 0.0
    elapsed: float = 0.0

    SIZE: ClassVar[int] = 2
    """Length of the packed common part (a subclass appends its own after it)."""

    def pack(self) -> np.ndarray:
        """(SIZE,) the state as one vector: released, elapsed."""
        return np.array([self.released, self.elapsed])

    @classmethod
    def unpack(cls, memory) -> PolicyState:
        """The inverse of :meth:`pack`.

        Raises:
            ValueError: if ``memory`` does not hold :attr:`SIZE` values.
        """
        v = np.asarray(memory, dtype=float)
        if v.shape != (cls.SIZE,):
            raise ValueError(f"release policy memory: expected {cls.SIZE} values, got {v.size}")
        released, elapsed = v.tolist()
        return cls(released=released, elapsed=elapsed)

    def copy(self) -> PolicyState:
        """A copy (one constructor call: this runs every tick)."""
        return PolicyState(self.released, self.elapsed)


@dc.dataclass
class LoadShareState(PolicyState):
    """The load share's memory: the common part, then its own (packed in this order).

    Attributes:
        n_valid: valid samples seen.
        calibrated: the held load is known (0/1).
        share: the load share of the last valid sample after release (1 before).
        held: (3,) the held load L_hold [N] in G (zeros until calibrated).
        buffer: (n, 6) the trailing buffer of valid wrench samples [N, N·m] in G, oldest first.
    """

    n_valid: float = 0.0
    calibrated: float = 0.0
    share: float = 1.0
    held: np.ndarray = dc.field(default_factory=lambda: np.zeros(3))
    buffer: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 6)))

    @classmethod
    def initial(cls, n_buf: int) -> LoadShareState:
        """Nothing seen yet, with an ``n_buf``-sample buffer."""
        return cls(buffer=np.zeros((n_buf, 6)))

    def pack(self) -> np.ndarray:
        """(2 + 6 + 6 n,) the state as one vector: released, elapsed, n_valid, calibrated, share, held (3),
        the buffer (row by row, oldest first)."""
        head = [self.released, self.elapsed, self.n_valid, self.calibrated, self.share]
        return np.concatenate([head, self.held, self.buffer.ravel()])

    @classmethod
    def unpack(cls, memory, n_buf: int) -> LoadShareState:
        """The inverse of :meth:`pack` (copies: the result shares nothing with ``memory``).

        Raises:
            ValueError: if ``memory``'s length is not the packed length for ``n_buf``.
        """
        v = np.array(memory, dtype=float)
        size = PolicyState.SIZE + 6 + 6 * n_buf
        if v.shape != (size,):
            raise ValueError(f"load share memory: expected {size} values, got {v.size}")
        released, elapsed, n_valid, calibrated, share = v[:5].tolist()
        return cls(
            released=released,
            elapsed=elapsed,
            n_valid=n_valid,
            calibrated=calibrated,
            share=share,
            held=v[5:8],
            buffer=v[8:].reshape(n_buf, 6),
        )

    def copy(self) -> LoadShareState:
        """A deep copy (the arrays too; one constructor call: this runs every tick)."""
        return LoadShareState(
            self.released,
            self.elapsed,
            self.n_valid,
            self.calibrated,
            self.share,
            self.held.copy(),
            self.buffer.copy(),
        )


def policy_step(
    state: PolicyState,
    wrench: np.ndarray,
    release: float,
    *,
    clocked: bool = False,
    observe: Callable[[PolicyState, np.ndarray, bool], None] | None = None,
    logger: logging.Logger = log,
    name: str = "release policy",
) -> PolicyState | None:
    """One 120 Hz tick of a release policy's memory.

    Args:
        state: the memory after the last tick (not modified).
        wrench: (6,) wrist wrench [N, N·m] in G; a non-finite entry marks a dropped sample.
        release: the release flag (>= 0.5 set, NaN reads 0); read only for a valid sample.
        clocked: a time-based profile, whose clock (``elapsed``) advances on a dropped sample too.
        observe: the policy's intake of a valid sample, ``observe(state, wrench, release_now)`` (in place on
            the copy, before the latch is updated), or None.
        logger, name: where and under which name the start of release is logged.

    Returns:
        The memory after this tick, or None when a dropped sample holds every state (the reference too).
    """
    w = np.asarray(wrench, dtype=float)
    if np.isfinite(w).all():
        release_now = float(release) >= 0.5  # NaN >= 0.5 is False
        s = state.copy()
        if observe is not None:
            observe(s, w, release_now)
        if s.released:
            s.elapsed += 1
        elif release_now:
            s.released = 1.0
            s.elapsed = 0.0
            logger.info("%s: release starts", name)
        return s
    if clocked and state.released:
        s = state.copy()
        s.elapsed += 1  # dropped sample: only the clock of a time-based profile moves
        return s
    return None  # dropped sample: every state held


@dc.dataclass(frozen=True)
class LoadShareParams:
    """The load share's calibration window (fixed for a policy; rates are 120 Hz samples).

    Attributes:
        skip: valid samples skipped before calibrating; n_cal: samples in the calibration window.
    """

    skip: int
    n_cal: int


def observe_load_share(
    s: LoadShareState,
    wrench: np.ndarray,
    release_now: bool,
    params: LoadShareParams,
    *,
    logger: logging.Logger = log,
) -> None:
    """Take a valid wrench sample into the load share's memory (in place): the trailing buffer, the held load
    once the calibration window is complete (or at once, on the samples seen, when release starts before),
    and the share ``(L · L_hold) / |L_hold|²`` from release on (1 while ``|L_hold|`` is under
    :data:`HELD_LOAD_MIN`).

    Args:
        s: the memory (the common part not yet updated for this tick).
        wrench: (6,) the valid wrist wrench [N, N·m] in G.
        release_now: the release flag is set this tick.
        params: the calibration window.
        logger: where the calibration is logged.
    """
    s.n_valid += 1
    buf = s.buffer
    buf[:-1] = buf[1:]
    buf[-1] = wrench
    if not s.calibrated:
        on_time = s.n_valid - params.skip >= params.n_cal  # the calibration window is complete
        if on_time or release_now:
            n = min(params.n_cal if on_time else int(s.n_valid), len(buf))
            s.held = giver_hold_tare(buf[-n:])[:3]
            s.calibrated = 1.0
            logger.info(
                "load share calibrated%s: held load %s N",
                "" if on_time else " early, at release",
                np.round(s.held, 3).tolist(),
            )
    if s.released or release_now:
        held = s.held
        norm2 = float(held @ held)
        s.share = float(wrench[:3] @ held) / norm2 if norm2 >= HELD_LOAD_MIN**2 else 1.0


__all__ = [
    "HELD_LOAD_MIN",
    "LoadShareParams",
    "LoadShareState",
    "PolicyState",
    "observe_load_share",
    "policy_step",
]
