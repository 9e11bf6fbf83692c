"""Training/evaluation windows: the paper's X = W[t_o..t_e], Y = giver grip over ``horizon`` samples from t_e.

Each handover is cut once into a fixed segment around its crossing (offsets ``o_min`` .. ``e_max + horizon -
1`` relative to ``zero_index``); a window is then two offsets (o, e) and costs only an index gather. Batches
are right-padded to their longest window (see :meth:`GripLSTM.forward`).
"""

from __future__ import annotations

import dataclasses as dc
import logging
from collections.abc import Sequence

import numpy as np

from gripmpc.models.config import WindowBounds

log = logging.getLogger(__name__)


@dc.dataclass
class Segments:
    """Fixed segments of a list of handovers around their crossings.

    Attributes:
        wrench: (N, S, 6) tared interaction wrench [N, N·m] (``Handover.tared_wrench``) at offsets
            ``bounds.o_min + j``, j = 0 .. S-1, with S = ``bounds.after - bounds.o_min``.
        grip: (N, S) giver grip [N] at the same offsets.
        pairs: (N,) participant pair of each handover.
        sources: N source names, for messages.
        bounds: the window bounds the segments were cut for.
        skipped: (source, reason) of handovers too short for the windows.
        masses: (N,) held object mass [kg] of each handover (``Handover.mass_kg``; 0 = unknown).
    """

    wrench: np.ndarray
    grip: np.ndarray
    pairs: np.ndarray
    sources: list[str]
    bounds: WindowBounds
    skipped: list[tuple[str, str]] = dc.field(default_factory=list)
    masses: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return len(self.pairs)

    def select(self, mask: np.ndarray) -> Segments:
        """The handovers where ``mask`` (N,) is True."""
        mask = np.asarray(mask, dtype=bool)
        return Segments(
            self.wrench[mask],
            self.grip[mask],
            self.pairs[mask],
            [s for s, m in zip(self.sources, mask, strict=True) if m],
            self.bounds,
            list(self.skipped),
            self.masses[mask],
        )


def cut_segments(handovers: Sequence, bounds: WindowBounds) -> Segments:
    """Cut every handover to the fixed segment the windows need; skip (and log) those too short.

    Args:
        handovers: :class:`gripmpc.data.Handover` records at the model rate.
        bounds: window bounds in samples (:func:`gripmpc.models.config.window_bounds`).

    Returns:
        The segments; ``skipped`` lists handovers without ``bounds.before`` samples before t = 0 or
        ``bounds.after`` samples from t = 0 on.
    """
    size = bounds.after - bounds.o_min
    wrench, grip, pairs, sources, skipped, masses = [], [], [], [], [], []
    for h in handovers:
        start, stop = h.zero_index + bounds.o_min, h.zero_index + bounds.after
        if start < 0 or stop > len(h.t):
            reason = (
                f"too short for the windows: needs samples {bounds.o_min}..{bounds.after - 1} around t = 0, "
                f"has {-h.zero_index}..{len(h.t) - h.zero_index - 1}"
            )
            log.warning("%s: %s", h.source, reason)
            skipped.append((h.source, reason))
            continue
        wrench.append(np.asarray(h.tared_wrench[start:stop], dtype=float))
        grip.append(np.asarray(h.grip_giver[start:stop], dtype=float))
        pairs.append(int(h.pair))
        sources.append(str(h.source))
        masses.append(float(getattr(h, "mass_kg", 0.0)))
    if wrench:
        w, g = np.stack(wrench), np.stack(grip)
    else:
        w, g = np.zeros((0, size, 6)), np.zeros((0, size))
    return Segments(
        w, g, np.asarray(pairs, dtype=int), sources, bounds, skipped, np.asarray(masses, dtype=float)
    )


def draw_windows(n_handovers: int, bounds: WindowBounds, rng: np.random.Generator, per_handover: int = 1):
    """Draw window offsets uniformly over whole samples inside the bounds.

    Args:
        n_handovers: handovers to draw for.
        bounds: window bounds in samples.
        rng: the generator to draw from (seeded by the caller).
        per_handover: windows per handover.

    Returns:
        (index (M,), e (M,), o (M,)) with M = n_handovers * per_handover: handover index, end offset in
        [e_min, e_max] and start offset in [o_min, o_max], both relative to t = 0, in handover order.
    """
    index = np.repeat(np.arange(n_handovers), per_handover)
    e = rng.integers(bounds.e_min, bounds.e_max + 1, size=index.size)
    o = rng.integers(bounds.o_min, bounds.o_max + 1, size=index.size)
    return index, e, o


def gather(
    segments: Segments,
    index: np.ndarray,
    e: np.ndarray,
    o: np.ndarray,
    wrench: np.ndarray | None = None,
    mass: np.ndarray | None = None,
):
    """Build one right-padded batch.

    Args:
        segments: the handover segments.
        index, e, o: (B,) handover index and end/start offsets of each window.
        wrench: optional (N, S, 6) array to read inputs from instead of ``segments.wrench`` (e.g. the
            normalised float32 copy used in training).
        mass: optional (N,) per-handover value (the normalised held mass) appended to every step as a 7th
            input channel.

    Returns:
        (x (B, L, 6 or 7), lengths (B,), y (B, horizon)): inputs from o to e inclusive, padded after each
        window's end by repeating its last sample (ignored by a causal model read at ``lengths - 1``), L = max
        length; y = giver grip [N] at offsets e .. e + horizon - 1.
    """
    b = segments.bounds
    source = segments.wrench if wrench is None else wrench
    lengths = e - o + 1
    first, last = o - b.o_min, e - b.o_min  # segment columns of t_o and t_e
    cols = np.minimum(first[:, None] + np.arange(int(lengths.max())), last[:, None])  # (B, L)
    x = source[index[:, None], cols]  # (B, L, 6)
    if mass is not None:
        m = np.broadcast_to(np.asarray(mass, dtype=x.dtype)[index][:, None, None], (*x.shape[:2], 1))
        x = np.concatenate([x, m], axis=2)  # (B, L, 7)
    y = segments.grip[index[:, None], last[:, None] + np.arange(b.horizon)]  # (B, horizon)
    return x, lengths, y


def horizon_wrench(segments: Segments, index: np.ndarray, e: np.ndarray) -> np.ndarray:
    """(B, horizon, 6) the actual tared wrench over each window's horizon (offsets e .. e + horizon - 1)."""
    cols = (e - segments.bounds.o_min)[:, None] + np.arange(segments.bounds.horizon)
    return segments.wrench[index[:, None], cols]
