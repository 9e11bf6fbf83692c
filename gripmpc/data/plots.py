"""Figures of handovers (matplotlib, Agg backend, imported lazily so gripmpc.data stays numpy-only)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from gripmpc.data.handover import WRENCH_NAMES, Handover

_UNITS = {"fx": "N", "fy": "N", "fz": "N", "tx": "N·m", "ty": "N·m", "tz": "N·m"}


def plot_synthetic_vs_real(
    real: Sequence[Handover],
    synthetic: Sequence[Handover],
    out: str | Path,
    *,
    window_s: tuple[float, float] = (-1.5, 1.5),
    tared: bool = False,
    title: str = "Handovers@RPL sample (black) vs. synthetic handovers (colour), 0.8 kg baton",
) -> Path:
    """Plot grip forces and the six interaction-wrench channels of real and synthetic handovers vs. t.

    Args:
        real: recorded handovers (drawn in black).
        synthetic: synthetic handovers (drawn in colour, thinner).
        out: PNG file to write (parent folders are created).
        window_s: (start, end) of the time axis [s], relative to the grip crossing.
        tared: plot the tared wrench (:attr:`Handover.tared_wrench`) instead of the raw one.
        title: figure title.

    Returns:
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 4, figsize=(16, 7), sharex=True)
    ax_g, ax_t = axes[0, 0], axes[1, 0]
    chans = [axes[0, 1], axes[0, 2], axes[0, 3], axes[1, 1], axes[1, 2], axes[1, 3]]
    colours = plt.get_cmap("tab10")

    def draw(h: Handover, colour, width: float, alpha: float, label: str | None) -> None:
        m = (h.t >= window_s[0]) & (h.t <= window_s[1])
        t = h.t[m]
        ax_g.plot(t, h.grip_giver[m], color=colour, lw=width, alpha=alpha, label=label)
        ax_t.plot(t, h.grip_taker[m], color=colour, lw=width, alpha=alpha)
        w = h.tared_wrench if tared else h.wrench
        for c, ax in enumerate(chans):
            ax.plot(t, w[m, c], color=colour, lw=width, alpha=alpha)

    for i, h in enumerate(synthetic):
        draw(h, colours(i % 10), 1.0, 0.8, f"synthetic: pair {h.pair}{' reverse' if h.reverse else ''}")
    for i, h in enumerate(real):
        draw(h, "black", 2.2, 1.0, "real sample" if i == 0 else None)
    ax_g.set_title("giver grip [N]")
    ax_t.set_title("taker grip [N]")
    for c, ax in enumerate(chans):
        name = WRENCH_NAMES[c]
        ax.set_title(f"{'tared ' if tared else ''}interaction {name} [{_UNITS[name]}]")
    for ax in axes.ravel():
        ax.axvline(0.0, color="grey", lw=0.6, ls="--")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t [s] (0 = grip crossing)")
    ax_g.legend(fontsize=7, loc="upper right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
