"""The paper's training recipe in one loop: fresh windows every epoch, Adam, MSE, split by participant pair.

Speed: each batch is right-padded to its longest window and run through one ``nn.LSTM`` call; the head reads
each window's top-layer hidden state at its own last valid step (:meth:`GripLSTM.forward`). A causal LSTM's
output at step k ignores later steps, so this is exact and avoids the cost of packed sequences.
"""

from __future__ import annotations

import dataclasses as dc
import json
import logging
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from gripmpc.models.checkpoint import save_checkpoint
from gripmpc.models.config import ForecasterConfig, TrainConfig, window_bounds
from gripmpc.models.evaluation import predict_segments
from gripmpc.models.lstm import GripLSTM
from gripmpc.models.normalizer import Normalizer
from gripmpc.models.windows import Segments, cut_segments, draw_windows, gather

log = logging.getLogger(__name__)

WINDOW_FIELDS = ("t_e_min_ms", "t_e_max_ms", "t_o_min_ms", "t_o_max_ms", "horizon")


def split_pairs(pairs: Sequence[int], test_pairs: Sequence[int] | None = None) -> tuple[list[int], list[int]]:
    """Split participant pairs into training and test pairs.

    Args:
        pairs: pair numbers present in the data (repeats allowed).
        test_pairs: held-out pairs; None = the two highest-numbered pairs present.

    Returns:
        (train_pairs, test_pairs), each sorted.

    Raises:
        ValueError: naming ``test_pairs`` if one is not in the data, or no pair is left for training (fewer
            than three pairs with the default).
    """
    present = sorted(set(int(p) for p in pairs))
    if test_pairs is None:
        if len(present) < 3:
            raise ValueError(
                f"test_pairs: the default holds out the two highest-numbered pairs, but the data has "
                f"only {present}; pass test_pairs"
            )
        test = present[-2:]
    else:
        test = sorted(set(int(p) for p in test_pairs))
        unknown = sorted(set(test) - set(present))
        if unknown:
            raise ValueError(f"test_pairs: pair(s) {unknown} not in the data (pairs present: {present})")
        if not test:
            raise ValueError("test_pairs: empty")
    train = [p for p in present if p not in test]
    if not train:
        raise ValueError(f"test_pairs: {test} leave no pair for training (pairs present: {present})")
    return train, test


def _validate(config: TrainConfig) -> None:
    for name in ("mass_input", "lr_decay"):
        if not isinstance(getattr(config, name), bool):
            raise ValueError(f"{name}: expected a bool, got {getattr(config, name)!r}")
    for name in (
        "epochs",
        "batch_size",
        "hidden_size",
        "num_layers",
        "threads",
        "windows_per_handover",
        "eval_windows_per_handover",
    ):
        value = getattr(config, name)
        if not isinstance(value, int) or value < 1:
            raise ValueError(f"{name}: expected an integer >= 1, got {value!r}")
    if config.loss not in ("mse", "l1"):
        raise ValueError(f"loss: expected 'mse' or 'l1', got {config.loss!r}")
    if not config.lr > 0:
        raise ValueError(f"lr: expected > 0, got {config.lr}")


def _data_description(handovers: Sequence, segments: Segments) -> dict:
    sources = [str(h.source) for h in handovers]
    settings = sorted({int(getattr(h, "setting", 0)) for h in handovers})
    masses = sorted({round(float(m), 6) for m in segments.masses})
    return {
        "masses_kg": masses,
        "n_handovers": len(handovers),
        "n_usable": len(segments),
        "skipped_too_short": len(segments.skipped),
        "settings": settings,
        "reverse": sum(bool(getattr(h, "reverse", False)) for h in handovers),
        "first_source": sources[0] if sources else None,
    }


@dc.dataclass
class _Data:
    """The training data of one run, cut, split by pair and normalised (see :func:`_prepare`)."""

    model_config: ForecasterConfig
    bounds: object  # WindowBounds [samples]
    segments: Segments  # every usable handover, cut to its window region
    train_pairs: list[int]
    test_pairs: list[int]
    train: Segments
    test: Segments
    norm: Normalizer  # fitted on the training pairs only
    w_train: np.ndarray  # (N, S, 6) normalised wrench of the training segments
    w_test: np.ndarray
    m_train: np.ndarray | None  # (N,) normalised mass, with mass_input
    m_test: np.ndarray | None


def _prepare(config: TrainConfig, handovers: Sequence) -> _Data:
    """Cut the handovers into window regions, split them by pair, fit the normalisation on the training pairs
    (wrench over the input region, grip over the output region) and normalise.

    Raises:
        ValueError: if no handover is long enough, a mass is unknown with ``mass_input``, or the split fails.
    """
    model_config = ForecasterConfig(
        hidden_size=config.hidden_size,
        num_layers=config.num_layers,
        horizon=config.horizon,
        mass_input=config.mass_input,
    )
    bounds = window_bounds(config, model_config.rate_hz)
    segments = cut_segments(handovers, bounds)
    if len(segments) == 0:
        raise ValueError(f"handovers: none of {len(handovers)} is long enough for the windows")
    if config.mass_input and not (segments.masses > 0).all():
        unknown = [s for s, m in zip(segments.sources, segments.masses, strict=True) if not m > 0]
        raise ValueError(
            f"mass_input: {len(unknown)} handover(s) of unknown mass (e.g. {unknown[0]}); give the mass of "
            "data whose path names no setting or weight class (gripmpc: --mass-kg)"
        )
    train_pairs, test_pairs = split_pairs(segments.pairs.tolist(), config.test_pairs)
    is_test = np.isin(segments.pairs, test_pairs)
    train_seg, test_seg = segments.select(~is_test), segments.select(is_test)
    o0 = bounds.o_min
    norm = Normalizer.fit(
        train_seg.wrench[:, : bounds.e_max - o0 + 1].reshape(-1, 6),
        train_seg.grip[:, bounds.e_min - o0 :].ravel(),
        train_seg.masses if config.mass_input else None,
    )
    return _Data(
        model_config=model_config,
        bounds=bounds,
        segments=segments,
        train_pairs=train_pairs,
        test_pairs=test_pairs,
        train=train_seg,
        test=test_seg,
        norm=norm,
        w_train=norm.wrench(train_seg.wrench).astype(np.float32),
        w_test=norm.wrench(test_seg.wrench).astype(np.float32),
        m_train=norm.mass(train_seg.masses) if config.mass_input else None,
        m_test=norm.mass(test_seg.masses) if config.mass_input else None,
    )


def _test_windows(config: TrainConfig, data: _Data) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple]:
    """The fixed test windows of the per-epoch test loss, from their own stream (so they do not shift the
    training draws): (index, t_e, t_o) and the batch (x (N, T, C), lengths (N,), normalised y (N, H)) as
    tensors."""
    t_index, t_e, t_o = draw_windows(
        len(data.test), data.bounds, np.random.default_rng([config.seed, 1]), config.eval_windows_per_handover
    )
    tx, tlen, ty = gather(data.test, t_index, t_e, t_o, wrench=data.w_test, mass=data.m_test)
    batch = (
        torch.from_numpy(tx),
        torch.from_numpy(tlen),
        torch.from_numpy(data.norm.grip(ty).astype(np.float32)),
    )
    return t_index, t_e, t_o, batch


def _learning_rate(config: TrainConfig, epoch: int) -> float:
    """The epoch's learning rate: ``lr``, or with ``lr_decay`` a cosine from ``lr`` to ``lr / 20``."""
    cos = 0.5 * (1.0 + math.cos(math.pi * epoch / max(1, config.epochs - 1)))
    return config.lr * (0.05 + 0.95 * cos)


def _train_epoch(model, optimizer, loss_fn, config: TrainConfig, data: _Data, rng) -> float:
    """One epoch on fresh training windows (drawn from ``rng``, in a shuffled order): the mean training MSE
    over its windows, in normalised units."""
    mse = torch.nn.MSELoss()
    model.train()
    index, e, o = draw_windows(len(data.train), data.bounds, rng, config.windows_per_handover)
    order = rng.permutation(len(index))
    total, count = 0.0, 0
    for s in range(0, len(order), config.batch_size):
        b = order[s : s + config.batch_size]
        x, lengths, y = gather(data.train, index[b], e[b], o[b], wrench=data.w_train, mass=data.m_train)
        pred = model(torch.from_numpy(x), torch.from_numpy(lengths))
        target = torch.from_numpy(data.norm.grip(y).astype(np.float32))
        loss = loss_fn(pred, target)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        total += mse(pred.detach(), target).item() * len(b)
        count += len(b)
    return total / count


@torch.no_grad()
def _test_mse(model, batch: tuple) -> float:
    """The MSE of ``model`` on the fixed test batch, in normalised units (``eval()`` mode)."""
    tx, tlen, ty = batch
    model.eval()
    return torch.nn.MSELoss()(model(tx, tlen), ty).item()


def _fit(config: TrainConfig, data: _Data, batch: tuple, bar) -> tuple[GripLSTM, dict, float]:
    """Seed torch and the window stream, build the model and Adam, and train ``config.epochs`` epochs.

    Returns:
        (model, history {train_mse_n2, test_mse_n2} per epoch [N²], wall time [s] of the epochs).
    """
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    model = GripLSTM(data.model_config)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    loss_fn = torch.nn.MSELoss() if config.loss == "mse" else torch.nn.L1Loss()
    g_std2 = data.norm.grip_std**2
    history = {"train_mse_n2": [], "test_mse_n2": []}
    start = time.perf_counter()
    for epoch in range(config.epochs):
        if config.lr_decay:
            for group in optimizer.param_groups:
                group["lr"] = _learning_rate(config, epoch)
        train_mse = _train_epoch(model, optimizer, loss_fn, config, data, rng)
        test_mse = _test_mse(model, batch) * g_std2
        history["train_mse_n2"].append(train_mse * g_std2)
        history["test_mse_n2"].append(test_mse)
        bar.update(postfix=f"train MSE {history['train_mse_n2'][-1]:.3f} N², test MSE {test_mse:.3f} N²")
    return model, history, time.perf_counter() - start


def _write_outputs(config, data: _Data, model, history: dict, wall: float, windows, handovers, out_dir):
    """Write forecaster.npz, config.json, the plots and metrics.json into ``out_dir``; return the metrics."""
    window = {k: getattr(config, k) for k in WINDOW_FIELDS}
    meta = {
        "test_pairs": data.test_pairs,
        "train_pairs": data.train_pairs,
        "train_masses_kg": sorted({round(float(m), 6) for m in data.train.masses}),
        "seed": config.seed,
        "window": window,
        "train_config": _jsonable(dc.asdict(config)),
        "data": _data_description(handovers, data.segments),
        "command": " ".join(sys.argv),
        "torch": str(torch.__version__),
    }
    ckpt = save_checkpoint(out_dir / "forecaster.npz", model, data.norm, meta)
    (out_dir / "config.json").write_text(json.dumps(_jsonable(dc.asdict(config)), indent=2) + "\n")
    metrics = {
        "train_pairs": data.train_pairs,
        "test_pairs": data.test_pairs,
        "n_train_handovers": len(data.train),
        "n_test_handovers": len(data.test),
        "n_skipped_too_short": len(data.segments.skipped),
        "epochs": config.epochs,
        "final_train_mse_n2": history["train_mse_n2"][-1],
        "final_test_mse_n2": history["test_mse_n2"][-1],
        "final_test_rmse_n": float(np.sqrt(history["test_mse_n2"][-1])),
        "train_time_s": wall,
        "threads": config.threads,
        "checkpoint": str(ckpt),
    }
    from gripmpc.models import plots

    t_index, t_e, t_o = windows
    pred = predict_segments(model, data.norm, data.test, t_index, t_e, t_o)
    _, _, actual = gather(data.test, t_index, t_e, t_o)
    metrics["loss_curve"] = str(plots.loss_curve(history, out_dir / "loss_curve.png"))
    metrics["predictions"] = str(
        plots.predictions(
            pred, actual, t_e, data.model_config.rate_hz, out_dir / "predictions.png", n=config.plot_samples
        )
    )
    (out_dir / "metrics.json").write_text(json.dumps({**metrics, "history": history}, indent=2) + "\n")
    return metrics


def train(config: TrainConfig, handovers: Sequence, out_dir: str | Path, *, progress: bool = True) -> dict:
    """Train the grip forecaster with the paper's recipe and write its outputs.

    Samples: input X = tared wrench (``Handover.tared_wrench``) from t_o to t_e, t_e in [-250, 0] ms and t_o
    in [-1250, -260] ms (whole samples, uniform), output Y = giver grip over the 70 samples from t_e; fresh
    windows every epoch (``windows_per_handover`` per training handover), drawn from
    ``numpy.random.default_rng(seed)``; torch is seeded with ``seed`` too, so the same config and data give
    the same weights (at the same thread count). Per-channel normalisation of the wrench and of the grip is
    fitted on the training pairs only.

    Writes into ``out_dir``: ``forecaster.npz`` (checkpoint, format 2), ``config.json`` (the resolved
    TrainConfig), ``metrics.json`` (the returned summary plus per-epoch ``history``), ``loss_curve.png``
    (train/test MSE per epoch, the paper's Fig. 3) and ``predictions.png`` (predicted vs actual grip for
    typical test windows, Fig. 4).

    Args:
        config: the recipe.
        handovers: :class:`gripmpc.data.Handover` records at 120 Hz, all pairs.
        out_dir: output folder (created).
        progress: report progress on stderr (:class:`gripmpc.progress.Progress`: a bar on a terminal,
            a line every few seconds otherwise, with the epoch's train and test MSE [N²]).

    Returns:
        Summary metrics: pairs, handover counts, final train/test MSE [N²], test RMSE [N], wall time [s],
        paths.

    Raises:
        ValueError: naming the field for a bad config or split, or if no usable training/test handover is
            left.
    """
    from gripmpc.progress import Progress

    _validate(config)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    data = _prepare(config, handovers)
    bar = Progress(config.epochs, "train", "epoch", enabled=progress)
    if config.test_pairs is None:
        message = f"test pairs (default: the two highest-numbered): {data.test_pairs}"
        log.info(message)
        bar.write(message)
    threads_before = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    try:
        t_index, t_e, t_o, batch = _test_windows(config, data)
        model, history, wall = _fit(config, data, batch, bar)
    finally:
        bar.close()
        torch.set_num_threads(threads_before)
    return _write_outputs(config, data, model, history, wall, (t_index, t_e, t_o), handovers, out_dir)


def _jsonable(d: dict) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}
