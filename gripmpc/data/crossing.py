"""Finding t = 0 of a handover (the giver/taker grip crossing) and turning raw signals into a Handover.

The Handovers@RPL recordings are centred on the crossing of the two grip forces. A robust detector takes
the *last* crossing at which the giver's grip falls below the taker's rising grip while both hands really hold
the baton (both above :data:`GRIP_THRESHOLD`). Crossings of the two idle readings near zero (the real sample
has one, while the baton rests on the table before the giver picks it up again) are never taken.
"""

from __future__ import annotations

import math

import numpy as np

from gripmpc.data.handover import GRIP_THRESHOLD, RATE_HZ, Handover

WINDOW_BEFORE_S = 1.25
"""Wrench history [s] the learning windows need before t = 0 (t_o >= -1250 ms)."""

WINDOW_AFTER_S = 70 / RATE_HZ
"""Grip horizon [s] the learning windows need after t = 0 (70 steps = 583.33 ms at 120 Hz)."""

TREND_WINDOW_S = 0.05
"""Half-width [s] over which the giver's grip must fall and the taker's rise across a crossing."""

# Skip reasons (the keys of LoadReport.skipped_reasons).
NO_CROSSING = "no valid grip crossing"
NO_GIVER_HOLD = "no giver-only hold before the taker's grasp"
TOO_SHORT_BEFORE = "too short before t = 0 (needs 1.25 s)"
TOO_SHORT_AFTER = "too short after t = 0 (needs 583.33 ms)"


class SkipHandover(Exception):
    """A handover that is readable but unusable; ``reason`` is one of the module's skip reasons."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason
        self.detail = detail


def _as_grip(name: str, grip: np.ndarray) -> np.ndarray:
    grip = np.asarray(grip, dtype=float)
    if grip.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array, got shape {grip.shape}")
    return grip


def crossing_position(
    grip_giver: np.ndarray,
    grip_taker: np.ndarray,
    threshold: float = GRIP_THRESHOLD,
    rate_hz: float = RATE_HZ,
) -> float | None:
    """Fractional sample index of the handover's grip crossing, or None if there is none.

    A candidate lies between samples i and i + 1 where giver - taker changes from > 0 to <= 0. It is valid
    when the grip at the (linearly interpolated) crossing is above ``threshold`` and, over
    :data:`TREND_WINDOW_S` either side, the giver's grip falls and the taker's rises. The last valid
    candidate wins.

    Args:
        grip_giver: (T,) giver's grip force [N].
        grip_taker: (T,) taker's grip force [N], same sampling.
        threshold: grip [N] both hands must exceed at the crossing.
        rate_hz: sample rate [Hz] (sets the trend window in samples).

    Returns:
        i + f with f in (0, 1], the crossing between samples i and i + 1; None if no valid crossing.

    Raises:
        ValueError: if the grips are not 1-D arrays of the same length.
    """
    g = _as_grip("grip_giver", grip_giver)
    k = _as_grip("grip_taker", grip_taker)
    if len(g) != len(k):
        raise ValueError(f"grip_taker: length {len(k)} differs from grip_giver's {len(g)}")
    if len(g) < 2:
        return None
    d = g - k
    cand = np.flatnonzero((d[:-1] > 0) & (d[1:] <= 0))
    if len(cand) == 0:
        return None
    frac = d[cand] / (d[cand] - d[cand + 1])  # in (0, 1]
    level = g[cand] + frac * (g[cand + 1] - g[cand])
    n = max(1, round(TREND_WINDOW_S * rate_hz))
    before = np.maximum(cand - n, 0)
    after = np.minimum(cand + 1 + n, len(g) - 1)
    ok = (level > threshold) & (g[after] < g[before]) & (k[after] > k[before])
    valid = np.flatnonzero(ok)
    if len(valid) == 0:
        return None
    j = valid[-1]
    return float(cand[j] + frac[j])


def find_crossing(
    grip_giver: np.ndarray, grip_taker: np.ndarray, threshold: float = GRIP_THRESHOLD
) -> int | None:
    """Index of the handover's grip crossing: the first sample at which the taker's grip reaches the giver's.

    The crossing is the last one where the giver's grip falls and the taker's rises with both above
    ``threshold``; see :func:`crossing_position` (this is its sample-resolution form, at 120 Hz trend
    windows). On the real Handovers@RPL sample it is row 400 of the CSVs (both grips ≈ 8.3 N).

    Args:
        grip_giver: (T,) giver's grip force [N].
        grip_taker: (T,) taker's grip force [N].
        threshold: grip [N] both hands must exceed at the crossing.

    Returns:
        The index, or None when there is no valid crossing.

    Raises:
        ValueError: if the grips are not 1-D arrays of the same length.
    """
    p = crossing_position(grip_giver, grip_taker, threshold)
    return None if p is None else math.ceil(p)


def taker_grasp_start(grip_taker: np.ndarray, zero_index: int, threshold: float = GRIP_THRESHOLD) -> int:
    """First index of the run of taker grip above ``threshold`` that contains ``zero_index``.

    This is where the giver-only hold ends (``Handover.hold_end_index``). Earlier noise spikes of the taker's
    idle reading above the threshold do not count, because they are not connected to the handover's grasp.

    Args:
        grip_taker: (T,) taker's grip force [N].
        zero_index: index of the grip crossing (t = 0).
        threshold: grip [N] above which the taker holds.

    Returns:
        The index; 0 when the taker holds from the first sample.
    """
    above = np.asarray(grip_taker, dtype=float)[: zero_index + 1] > threshold
    below = np.flatnonzero(~above[:zero_index])
    return int(below[-1] + 1) if len(below) else 0


def _anti_alias(x: np.ndarray, factor: int) -> np.ndarray:
    """Moving average over ``factor`` samples along axis 0 (before linear resampling to a lower rate)."""
    if factor <= 1:
        return x
    kernel = np.ones(factor) / factor
    pad = factor // 2
    xp = np.pad(x, [(pad, factor - 1 - pad)] + [(0, 0)] * (x.ndim - 1), mode="edge")
    if x.ndim == 1:
        return np.convolve(xp, kernel, mode="valid")
    return np.stack([np.convolve(xp[:, c], kernel, mode="valid") for c in range(x.shape[1])], axis=1)


def _resample_on_crossing(
    wrench: np.ndarray, g: np.ndarray, k: np.ndarray, p: float, rate_hz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Signals at ``rate_hz`` [Hz], crossing at index ``p`` -> (steps, wrench, giver, taker, zero) at RATE_HZ.

    ``steps`` are the output samples' indices relative to the crossing (t = steps / RATE_HZ) and ``zero`` the
    index of t = 0, where both grips are set to their mean (the crossing level).
    """
    factor = round(rate_hz / RATE_HZ) if rate_hz > 1.5 * RATE_HZ else 1
    if factor > 1:
        wrench, g, k = _anti_alias(wrench, factor), _anti_alias(g, factor), _anti_alias(k, factor)
    n = len(g)
    # Output sample times relative to the crossing, covering the input span; input index = p + t * rate_hz.
    ratio = rate_hz / RATE_HZ
    k_min = math.ceil(-p / ratio - 1e-6)  # tolerate rates known to ~1e-9 (times printed with 9 digits)
    k_max = math.floor((n - 1 - p) / ratio + 1e-6)
    steps = np.arange(k_min, k_max + 1)
    pos = np.clip(p + steps * ratio, 0.0, n - 1.0)
    src = np.arange(n, dtype=float)
    wrench_r = np.stack([np.interp(pos, src, wrench[:, c]) for c in range(6)], axis=1)
    g_r, k_r = np.interp(pos, src, g), np.interp(pos, src, k)
    zero = int(-k_min)
    # At t = 0 both interpolated grips equal the crossing level (> threshold); make that exact.
    g_r[zero] = k_r[zero] = 0.5 * (g_r[zero] + k_r[zero])
    return steps, wrench_r, g_r, k_r, zero


def make_handover(
    wrench: np.ndarray,
    grip_giver: np.ndarray,
    grip_taker: np.ndarray,
    *,
    rate_hz: float,
    pair: int = 0,
    source: str = "",
    setting: int = 0,
    reverse: bool = False,
    mass_kg: float = 0.0,
    threshold: float = GRIP_THRESHOLD,
) -> Handover:
    """Centre raw uniformly sampled signals on the grip crossing and resample them to :data:`RATE_HZ`.

    The crossing is located to a fraction of a sample (:func:`crossing_position`), and the signals are
    linearly interpolated onto t = k / RATE_HZ relative to it, so that a sample lies exactly at t = 0.
    Recordings faster than 1.5 x RATE_HZ are box-averaged over one output period first.

    Args:
        wrench: (T, 6) interaction wrench [N, N·m] in the interaction frame I (see handover.py).
        grip_giver: (T,) giver's grip force [N].
        grip_taker: (T,) taker's grip force [N].
        rate_hz: sample rate [Hz] of the inputs.
        pair, source, setting, reverse, mass_kg: copied into the Handover.
        threshold: grip [N] both hands must exceed at the crossing.

    Returns:
        The Handover, with zero_index and hold_end_index filled.

    Raises:
        SkipHandover: no valid crossing, no giver-only hold before the taker's grasp, or fewer than
            WINDOW_BEFORE_S before / WINDOW_AFTER_S after t = 0.
        ValueError: if the shapes disagree or rate_hz <= 0.
    """
    wrench = np.asarray(wrench, dtype=float)
    g = np.asarray(grip_giver, dtype=float)
    k = np.asarray(grip_taker, dtype=float)
    if wrench.ndim != 2 or wrench.shape[1] != 6:
        raise ValueError(f"wrench: expected shape (T, 6), got {wrench.shape}")
    if g.shape != (len(wrench),) or k.shape != (len(wrench),):
        raise ValueError(f"grips: expected shape ({len(wrench)},), got {g.shape} and {k.shape}")
    if not rate_hz > 0:
        raise ValueError(f"rate_hz: must be > 0, got {rate_hz}")
    p = crossing_position(g, k, threshold, rate_hz)
    if p is None:
        raise SkipHandover(NO_CROSSING)
    steps, wrench_r, g_r, k_r, zero = _resample_on_crossing(wrench, g, k, p, rate_hz)
    n_before = round(WINDOW_BEFORE_S * RATE_HZ)
    n_after = round(WINDOW_AFTER_S * RATE_HZ)
    if zero < n_before:
        raise SkipHandover(TOO_SHORT_BEFORE, f"{zero / RATE_HZ:.3f} s before t = 0")
    if len(steps) - 1 - zero < n_after:
        raise SkipHandover(TOO_SHORT_AFTER, f"{(len(steps) - 1 - zero) / RATE_HZ * 1e3:.1f} ms after t = 0")
    hold_end = taker_grasp_start(k_r, zero, threshold)
    if hold_end < 1:
        raise SkipHandover(NO_GIVER_HOLD, "the taker holds from the first sample")
    return Handover(
        pair=int(pair),
        source=source,
        t=steps / RATE_HZ,
        wrench=wrench_r,
        grip_giver=g_r,
        grip_taker=k_r,
        zero_index=zero,
        hold_end_index=hold_end,
        setting=int(setting),
        reverse=bool(reverse),
        mass_kg=float(mass_kg),
    )
