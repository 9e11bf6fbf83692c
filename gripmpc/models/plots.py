"""Training figures (matplotlib, Agg backend, imported lazily): the paper's Fig. 3 and Fig. 4."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def loss_curve(history: dict, path: str | Path) -> Path:
    """Train and test MSE [N²] per epoch (Fig. 3) to ``path`` (PNG)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.5))
    epochs = np.arange(1, len(history["train_mse_n2"]) + 1)
    ax.plot(epochs, history["train_mse_n2"], label="train")
    ax.plot(epochs, history["test_mse_n2"], label="test (held-out pairs)")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE of giver grip [N²]")
    ax.set_yscale("log")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def predictions(
    pred: np.ndarray, actual: np.ndarray, e: np.ndarray, rate_hz: float, path: str | Path, n: int = 4
) -> Path:
    """Predicted vs actual giver grip for ``n`` typical test windows (Fig. 4) to ``path`` (PNG).

    Typical = the windows whose RMSE lies closest to the median RMSE, at spread-out quantiles around it.

    Args:
        pred, actual: (B, horizon) grip [N].
        e: (B,) end offset of each window [samples from t = 0].
        rate_hz: sample rate [Hz].
        path: output file.
        n: windows to draw.
    """
    plt = _pyplot()
    rmse = np.sqrt(np.mean((pred - actual) ** 2, axis=1))
    order = np.argsort(rmse)
    picks = order[(np.linspace(0.3, 0.7, num=min(n, len(order))) * (len(order) - 1)).astype(int)]
    fig, axes = plt.subplots(1, len(picks), figsize=(3.2 * len(picks), 3), squeeze=False, sharey=True)
    for ax, i in zip(axes[0], picks, strict=True):
        t_ms = (e[i] + np.arange(actual.shape[1])) * 1000.0 / rate_hz
        ax.plot(t_ms, actual[i], label="actual", color="k")
        ax.plot(t_ms, pred[i], label="predicted", color="C1", ls="--")
        ax.set_title(f"t_e = {e[i] * 1000.0 / rate_hz:.0f} ms, RMSE {rmse[i]:.2f} N", fontsize=9)
        ax.set_xlabel("t [ms] (0 = grip crossing)")
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_ylabel("giver grip [N]")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
