"""The in-memory form of one recorded handover, and the preprocessing every consumer shares.

Every reader (Handovers@RPL tree, long-form CSV, synthetic generator) produces :class:`Handover` records;
training, evaluation, the streaming forecaster and the Drake systems all read them. Keeping the tare in one
function here means training and deployment see the same signal.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

RATE_HZ = 120.0
"""Sample rate of the data set and of the learned models [Hz]."""

WRENCH_NAMES = ("fx", "fy", "fz", "tx", "ty", "tz")
"""Order of a wrench vector everywhere in gripmpc: force [N] then torque [N·m]."""

GRIP_THRESHOLD = 1.0
"""Grip force [N] above which a hand counts as holding the baton."""

TARE_WINDOW_S = 0.1
"""Length [s] of the giver-only hold averaged by :func:`giver_hold_tare`."""


class DataError(ValueError):
    """A data file or record is unusable; the message names the file, line, column or field."""


@dc.dataclass(frozen=True)
class Handover:
    """One handover, sampled at :data:`RATE_HZ` and centred on the giver/taker grip crossing.

    Attributes:
        pair: participant pair number (Handovers@RPL ``PairN``; ``Pair13_part1`` and ``_part2`` are pair 13).
        source: where it came from (file or folder, plus the handover's name), for messages.
        t: (T,) time [s], uniform at 1/RATE_HZ, with t = 0 at the grip crossing (``t[zero_index] == 0``).
        wrench: (T, 6) interaction wrench [N, N·m], order :data:`WRENCH_NAMES`, in the interaction
            frame I (see below), as recorded: not tared.
        grip_giver: (T,) giver's grip force [N].
        grip_taker: (T,) taker's grip force [N].
        zero_index: index of t = 0.
        hold_end_index: start of the run of taker grip above GRIP_THRESHOLD that ends at the crossing (earlier
            noise spikes do not count); the giver-only hold ends here and the tare is taken just before it.
        setting: Handovers@RPL setting (1: 0.8 kg, 2: 1.8 kg, 3: 0.8 kg with the giver's vision impaired);
            0 if unknown.
        reverse: True for the data set's ``handovers_reverse_*`` (participant 2 gives).
        mass_kg: mass of the handed-over object [kg] (setting 1 and 3: 0.8, setting 2: 1.8; a synthetic
            weight-class folder ``Mass1.4kg`` says its own); 0 if unknown.

    The interaction frame I is that of the data set's middle sensor, read in the giver -> taker sense (the
    data set sign-transforms its ``handovers_reverse`` recordings to the same sense):
        y: vertical, up. Tared f_y is the vertical load [N] the taker has taken over from the giver: about 0
           in the giver-only hold, rising towards the baton's weight as the taker takes it.
        z: horizontal, along the handover, from giver to taker. Tared f_z > 0 when the taker pulls the baton
           away from the giver (or the giver pushes it back), < 0 when the two hands push together.
        x: completes the right-handed frame (horizontal, across the handover).
        Torques are about the sensor's centre, in I.
    A robot reads the same quantities from its wrist force/torque sensor, rotated into I (gripmpc.systems).
    """

    pair: int
    source: str
    t: np.ndarray
    wrench: np.ndarray
    grip_giver: np.ndarray
    grip_taker: np.ndarray
    zero_index: int
    hold_end_index: int
    setting: int = 0
    reverse: bool = False
    mass_kg: float = 0.0

    @property
    def tare(self) -> np.ndarray:
        """(6,) wrench offset [N, N·m] of the giver-only hold (see :func:`giver_hold_tare`)."""
        return giver_hold_tare(self.wrench, self.hold_end_index)

    @property
    def tared_wrench(self) -> np.ndarray:
        """(T, 6) the wrench minus :attr:`tare`: what the models read."""
        return self.wrench - self.tare


def giver_hold_tare(wrench: np.ndarray, hold_end: int | None = None, rate_hz: float = RATE_HZ) -> np.ndarray:
    """Wrench offset of the giver-only hold: the mean over the last TARE_WINDOW_S before ``hold_end``.

    This is the one tare used by training, the forecaster and the Drake systems: a robot zeroes its wrist
    sensor the same way while it holds the object alone, so training and deployment see the same signal.

    Args:
        wrench: (T, 6) wrench samples [N, N·m] at ``rate_hz``.
        hold_end: index (exclusive) where the giver-only hold ends; None = len(wrench), i.e. the whole
            trailing window (the online form: pass the most recent samples).
        rate_hz: sample rate [Hz].

    Returns:
        (6,) mean wrench over samples ``[hold_end - n, hold_end)`` with n = round(TARE_WINDOW_S * rate_hz),
        or fewer samples when the hold started less than n samples into ``wrench``.

    Raises:
        ValueError: if ``wrench`` is not (T, 6), or the window is empty.
    """
    wrench = np.asarray(wrench, dtype=float)
    if wrench.ndim != 2 or wrench.shape[1] != 6:
        raise ValueError(f"wrench: expected shape (T, 6), got {wrench.shape}")
    end = len(wrench) if hold_end is None else int(hold_end)
    n = max(1, round(TARE_WINDOW_S * rate_hz))
    start = max(0, end - n)
    if end <= start or end > len(wrench):
        raise ValueError(
            f"hold_end: {hold_end} leaves no samples to tare on in a wrench of {len(wrench)} rows"
        )
    return wrench[start:end].mean(axis=0)
