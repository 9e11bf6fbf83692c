"""handover.png: one run's grips, load shares (the paper's key variable) and slip, from its signals."""

import textwrap
from pathlib import Path

import numpy as np

from gripmpc.control import no_slip_floor, parallel_jaw
from gripmpc.outcome import Verdict, taker_load_share


def plot_handover(
    signals: dict, verdict: Verdict, path: Path, *, title: str = "", abort_s: float | None = None
) -> Path:
    """Write handover.png: grips (reference, command, applied, the plant's squeeze, taker, true no-slip grip),
    the giver's and taker's load shares from the plant, and the baton's displacement in G and height, with
    the release, abort and last-giver-contact instants marked.

    Args:
        signals: the run's signals (the ``signals.npz`` schema, :mod:`gripmpc.systems.recording`).
        verdict: its verdict (:func:`gripmpc.outcome.judge`).
        path: the PNG to write.
        title: first line of the figure title.
        abort_s: time [s] at which the taker aborted, if it did.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, m = signals, verdict.metrics
    t = s["t"]
    R_WG = s["gripper_rotation_W"]
    F_giver_G = np.einsum("kji,kj->ki", R_WG, s["giver_force_on_baton_W"])  # R_GW F_W
    floor_true = no_slip_floor(F_giver_G, parallel_jaw(mu=float(s["mu"])), 1.0)
    p_GB = np.einsum("kji,kj->ki", R_WG, s["baton_position_W"] - s["gripper_position_W"])

    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    ax = axes[0]
    ax.plot(t, s["grip_reference"], label="reference (release policy)", lw=1.5)
    ax.plot(t, s["grip_command"], label="command", lw=1.2)
    ax.plot(t, s["grip_applied"], label="applied grip (actuator)", lw=1.2)
    ax.plot(t, s["giver_squeeze"], label="giver squeeze (plant contacts)", lw=1.0, color="k", alpha=0.6)
    ax.plot(t, floor_true, label="true no-slip grip (plant contacts)", lw=1, color="k", ls=":")
    ax.plot(t, s["taker_grip"], label="taker grip", lw=1.2, ls="--")
    ax.set_ylabel("grip per finger [N]")
    ax.legend(fontsize=7, ncol=2)
    ax = axes[1]
    ax.plot(t, s["giver_load_share"], label="giver's load share (plant)", lw=1.5)
    ax.plot(t, taker_load_share(s), label="taker's load share (plant)", lw=1.5)
    ax.set_ylabel("share of m g")
    ax.legend(fontsize=7)
    ax = axes[2]
    for i, name in ((0, "x_G (towards the taker)"), (2, "z_G (up)")):
        ax.plot(t, (p_GB[:, i] - p_GB[0, i]) * 1e3, label=f"baton centre displacement along {name}", lw=1.2)
    ax.set_ylabel("displacement in G [mm]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=7)
    events = (
        ("release", m.get("release_start_s"), "tab:green"),
        ("abort", abort_s, "tab:red"),
        ("last giver contact", m.get("last_giver_contact_s"), "tab:gray"),
    )
    for a in axes:
        a.grid(alpha=0.3)
        for label, when, color in events:
            if when is not None:
                a.axvline(when, color=color, lw=0.9, ls="--", label=label if a is axes[0] else None)
    axes[0].legend(fontsize=7, ncol=2)
    slip = m.get("max_slip_mm")
    reason = "\n".join(textwrap.wrap(f"outcome: {verdict.outcome} — {verdict.reason}", 110))
    fig.suptitle(
        f"{title}\n{reason}\n"
        f"max slip in the giver's fingers {slip if slip is None else round(slip, 2)} mm, "
        f"taker pull peak {_fmt(m.get('taker_pull_peak_n'))} N, "
        f"baton jerk peak {_fmt(m.get('baton_jerk_peak'))} m/s³",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def _fmt(value) -> str:
    return "—" if value is None else f"{value:.3g}"
