"""handover.png: one run's grips, load shares (the paper's key variable) and slip, from its signals."""

import textwrap
from pathlib import Path

import numpy as np

from gripmpc.control import no_slip_floor, parallel_jaw
from gripmpc.outcome import JudgeConfig, Verdict, giver_load_share, taker_load_share


def giver_slip_mm(signals: dict, config: JudgeConfig | None = None) -> np.ndarray:
    """(n,) tangential displacement [mm] of the baton's centre in G while the giver holds it; NaN elsewhere.

    Tangential: along x_G and z_G (motion along the squeeze axis y_G is pad compression). Measured from the
    centre's position at the first sample from ``config.settle_time`` on at which the giver holds: its contact
    flag set and ``giver_squeeze >= config.slip_min_squeeze`` (the samples :func:`gripmpc.outcome.judge`
    counts for ``max_slip_mm``, which follows the material points at the pads instead of the centre).
    ``config`` None: the judge's defaults.
    """
    s, config = signals, config or JudgeConfig()
    t = s["t"]
    R_WG = s["gripper_rotation_W"]
    p_GB = np.einsum("kji,kj->ki", R_WG, s["baton_position_W"] - s["gripper_position_W"])  # R_GW p_W
    holding = s["giver_in_contact"] & (s["giver_squeeze"] >= config.slip_min_squeeze)
    judged = holding & (t >= t[0] + config.settle_time - 1e-9)  # rounding of t
    slip = np.full(len(t), np.nan)
    if judged.any():
        moved = p_GB - p_GB[np.argmax(judged)]
        slip[judged] = np.linalg.norm(moved[judged][:, [0, 2]], axis=1) * 1e3
    return slip


def _grip_panel(ax, s: dict, abort_s: float | None) -> None:
    """Grips per finger [N]: reference, command, applied, the plant's squeeze and no-slip grip, taker's."""
    t = s["t"]
    R_WG = s["gripper_rotation_W"]
    F_giver_G = np.einsum("kji,kj->ki", R_WG, s["giver_force_on_baton_W"])  # R_GW F_W
    floor_true = no_slip_floor(F_giver_G, parallel_jaw(mu=float(s["mu"])), 1.0)
    ax.plot(t, s["grip_reference"], label="reference (release policy)", lw=1.5)
    ax.plot(t, s["grip_command"], label="command", lw=1.2)
    ax.plot(t, s["grip_applied"], label="applied grip (actuator)", lw=1.2)
    ax.plot(t, s["giver_squeeze"], label="giver squeeze (plant contacts)", lw=1.0, color="k", alpha=0.6)
    ax.plot(t, floor_true, label="true no-slip grip (plant contacts)", lw=1, color="k", ls=":")
    ax.plot(t, s["taker_grip"], label="taker grip", lw=1.2, ls="--", color="tab:red")
    if abort_s is not None:
        k = min(int(np.searchsorted(t, abort_s)), len(t) - 1)
        ax.plot(
            [abort_s],
            [s["taker_grip"][k]],
            marker="X",
            ms=10,
            color="tab:red",
            ls="none",
            label="taker aborts",
        )
    ax.set_ylabel("grip per finger [N]")


def _share_panel(ax, s: dict) -> None:
    """The giver's and the taker's load shares (of m g)."""
    t = s["t"]
    ax.plot(t, giver_load_share(s), label="giver's load share (plant)", lw=1.5)
    ax.plot(t, taker_load_share(s), label="taker's load share (plant)", lw=1.5)
    ax.set_ylabel("share of m g")
    ax.legend(fontsize=7)


def _slip_panel(ax, s: dict) -> None:
    """The slip in the giver's fingers [mm] and the judge's yank threshold."""
    ax.plot(
        s["t"], giver_slip_mm(s), label="baton centre in G, along x_G and z_G, while the giver holds", lw=1.2
    )
    ax.axhline(JudgeConfig().yank_slip_mm, color="tab:red", lw=0.9, ls=":", label="yanked above this")
    ax.set_ylabel("slip in the giver's fingers [mm]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=7)


def _mark_events(axes, m: dict, abort_s: float | None) -> None:
    """A grid and a dashed line at the release start, the abort and the last giver contact [s] on every panel;
    the top panel's legend names them."""
    events = (
        ("release starts", m.get("release_start_s"), "tab:green"),
        ("taker aborts", abort_s, "tab:red"),
        ("last giver contact", m.get("last_giver_contact_s"), "tab:gray"),
    )
    for a in axes:
        a.grid(alpha=0.3)
        for label, when, color in events:
            if when is not None:
                a.axvline(
                    when,
                    color=color,
                    lw=0.9,
                    ls="--",
                    label=f"{label} ({when:.2f} s)" if a is axes[0] else None,
                )
    axes[0].legend(fontsize=7, ncol=2)


def handover_figure(signals: dict, verdict: Verdict, *, title: str = "", abort_s: float | None = None):
    """The figure of :func:`plot_handover` (a matplotlib Figure; the caller closes it).

    Panels: grips [N] per finger; the giver's and taker's load shares (``gripmpc.outcome.giver_load_share``,
    ``taker_load_share``: the vertical force of each hand's fingers on the baton over its weight m g); the
    slip in the giver's fingers [mm] (:func:`giver_slip_mm`) with the judge's yank threshold. Every panel
    marks the release start, the abort and the giver's last contact; the legend of the top panel names
    them, and an abort also gets a marker on the taker's grip.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, m = signals, verdict.metrics
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    _grip_panel(axes[0], s, abort_s)
    _share_panel(axes[1], s)
    _slip_panel(axes[2], s)
    _mark_events(axes, m, abort_s)
    slip = m.get("max_slip_mm")
    reason = "\n".join(textwrap.wrap(f"outcome: {verdict.outcome} — {verdict.reason}", 110))
    fig.suptitle(
        f"{title}\n{reason}\n"
        f"max slip in the giver's fingers {_fmt(slip)} mm, "
        f"taker pull peak {_fmt(m.get('taker_pull_peak_n'))} N, "
        f"baton jerk peak {_fmt(m.get('baton_jerk_peak'))} m/s³",
        fontsize=9,
    )
    fig.tight_layout()
    return fig


def plot_handover(
    signals: dict, verdict: Verdict, path: Path, *, title: str = "", abort_s: float | None = None
) -> Path:
    """Write handover.png (:func:`handover_figure`).

    Args:
        signals: the run's signals (the ``signals.npz`` schema, :mod:`gripmpc.sim.recording`, plus
            ``grip_reference``).
        verdict: its verdict (:func:`gripmpc.outcome.judge`).
        path: the PNG to write.
        title: first line of the figure title.
        abort_s: time [s] at which the taker aborted, if it did.
    """
    fig = handover_figure(signals, verdict, title=title, abort_s=abort_s)
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt  # loaded (with the Agg backend) by handover_figure

    plt.close(fig)
    return Path(path)


def _fmt(value) -> str:
    return "—" if value is None else f"{value:.3g}"
