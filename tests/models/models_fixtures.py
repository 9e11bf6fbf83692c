"""Deterministic, physically plausible handovers for the models tests (no files, no gripmpc.data loader), and
a writer of format-1 checkpoints as gripmpc wrote them before format 2.

Each handover: the giver holds the baton alone (grip G0 per pair), the taker's grip and load share rise around
t = 0, and the giver's grip falls ``lag`` after the load share rises. The wrench shows the load share first:
tared f_y (vertical load taken over by the taker) rises with the share, f_z dips as the hands meet.
"""

import dataclasses as dc

import numpy as np

from gripmpc.data.handover import GRIP_THRESHOLD, RATE_HZ, Handover

N_SAMPLES, ZERO = 801, 400


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def make_handover(pair: int, k: int, *, mass: float = 0.8, n: int = N_SAMPLES, zero: int = ZERO) -> Handover:
    """Handover ``k`` of ``pair``: deterministic in (pair, k)."""
    rng = np.random.default_rng([pair, k, 7])
    t = (np.arange(n) - zero) / RATE_HZ
    g0 = 15.0 + 1.5 * (pair % 5) + rng.normal(0, 0.5)  # giver's grip margin per pair [N]
    tau = 0.05 + 0.01 * (pair % 3)  # how fast the load passes [s]
    t_share = rng.uniform(-0.12, 0.05)  # when the taker takes half the load [s]
    lag = 0.06 + 0.02 * (pair % 4)  # giver reacts to the share after lag [s]
    share = _sigmoid((t - t_share) / tau)
    weight = 9.81 * mass
    grip_giver = g0 * (1.0 - _sigmoid((t - t_share - lag) / tau)) + rng.normal(0, 0.15, n)
    grip_taker = 30.0 * _sigmoid((t - t_share + 0.02) / tau) + rng.normal(0, 0.15, n)
    # zero_index is set by construction (the models read only zero_index, never detect the crossing).
    wrench = np.zeros((n, 6))
    wrench[:, 0] = rng.normal(0, 0.05, n)
    wrench[:, 1] = (
        -0.28 * weight + 0.83 * weight * share + rng.normal(0, 0.05, n)
    )  # raw f_y offset as real data
    wrench[:, 2] = -2.0 * np.exp(-(((t - t_share + 0.05) / 0.08) ** 2)) + rng.normal(0, 0.05, n)
    wrench[:, 3:] = rng.normal(0, 0.002, (n, 3)) + 0.05 * share[:, None] * np.array([1.0, -0.5, 0.2])
    above = np.flatnonzero(grip_taker > GRIP_THRESHOLD)
    hold_end = int(above[0]) if above.size else zero
    hold_end = max(hold_end, 20)
    return Handover(
        pair=pair,
        source=f"fixture/Pair{pair}/h{k}",
        t=t - t[zero],
        wrench=wrench,
        grip_giver=np.clip(grip_giver, 0, None),
        grip_taker=np.clip(grip_taker, 0, None),
        zero_index=zero,
        hold_end_index=hold_end,
        setting=1,
        reverse=bool(k % 2),
    )


def make_handovers(pairs=range(1, 6), per_pair: int = 8) -> list[Handover]:
    return [make_handover(p, k) for p in pairs for k in range(per_pair)]


def save_format_1(path, model, norm, train=None):
    """A format-1 checkpoint (``gripmpc-forecaster/1``) of ``model`` (a GripLSTM) and ``norm``, written as
    gripmpc's save_checkpoint wrote them before format 2: ``torch.save`` of one dict of tensors."""
    import torch

    blob = {
        "format": "gripmpc-forecaster/1",
        "config": dc.asdict(model.config),
        "model": {k: v.detach().clone() for k, v in model.state_dict().items()},
        "norm": {
            "mean": torch.as_tensor(np.asarray(norm.mean, dtype=np.float64)),
            "std": torch.as_tensor(np.asarray(norm.std, dtype=np.float64)),
            **{
                k: torch.tensor(float(getattr(norm, k)), dtype=torch.float64)
                for k in ("grip_mean", "grip_std", "mass_mean", "mass_std")
            },
        },
        "train": dict(train or {}),
    }
    torch.save(blob, path)
    return path
