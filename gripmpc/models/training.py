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


def train(config: TrainConfig, handovers: Sequence, out_dir: str | Path, *, progress: bool = True) -> dict:
    """Train the grip forecaster with the paper's recipe and write its outputs.

    Samples: input X = tared wrench (``Handover.tared_wrench``) from t_o to t_e, t_e in [-250, 0] ms and t_o
    in [-1250, -260] ms (whole samples, uniform), output Y = giver grip over the 70 samples from t_e; fresh
    windows every epoch (``windows_per_handover`` per training handover), drawn from
    ``numpy.random.default_rng(seed)``; torch is seeded with ``seed`` too, so the same config and data give
    the same weights (at the same thread count). Per-channel normalisation of the wrench and of the grip is
    fitted on the training pairs only.

    Writes into ``out_dir``: ``forecaster.pt`` (checkpoint), ``config.json`` (the resolved TrainConfig),
    ``metrics.json`` (the returned summary plus per-epoch ``history``), ``loss_curve.png`` (train/test MSE per
    epoch, the paper's Fig. 3) and ``predictions.png`` (predicted vs actual grip for typical test windows,
    Fig. 4).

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
    bar = Progress(config.epochs, "train", "epoch", enabled=progress)
    if config.test_pairs is None:
        message = f"test pairs (default: the two highest-numbered): {test_pairs}"
        log.info(message)
        bar.write(message)
    is_test = np.isin(segments.pairs, test_pairs)
    train_seg, test_seg = segments.select(~is_test), segments.select(is_test)

    # Normalisation from the training pairs only: wrench over the input region, grip over the output region.
    o0 = bounds.o_min
    norm = Normalizer.fit(
        train_seg.wrench[:, : bounds.e_max - o0 + 1].reshape(-1, 6),
        train_seg.grip[:, bounds.e_min - o0 :].ravel(),
        train_seg.masses if config.mass_input else None,
    )
    w_train = norm.wrench(train_seg.wrench).astype(np.float32)  # (N, S, 6)
    w_test = norm.wrench(test_seg.wrench).astype(np.float32)
    m_train = norm.mass(train_seg.masses) if config.mass_input else None  # (N,) normalised mass
    m_test = norm.mass(test_seg.masses) if config.mass_input else None
    g_std2 = norm.grip_std**2

    threads_before = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    try:
        torch.manual_seed(config.seed)
        rng = np.random.default_rng(config.seed)
        model = GripLSTM(model_config)
        optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
        mse = torch.nn.MSELoss()
        loss_fn = mse if config.loss == "mse" else torch.nn.L1Loss()
        # Fixed test windows for the per-epoch test loss (a separate stream, so they do not shift training
        # draws).
        t_index, t_e, t_o = draw_windows(
            len(test_seg), bounds, np.random.default_rng([config.seed, 1]), config.eval_windows_per_handover
        )
        tx, tlen, ty = gather(test_seg, t_index, t_e, t_o, wrench=w_test, mass=m_test)
        tx, tlen, ty = (
            torch.from_numpy(tx),
            torch.from_numpy(tlen),
            torch.from_numpy(norm.grip(ty).astype(np.float32)),
        )

        history = {"train_mse_n2": [], "test_mse_n2": []}
        start = time.perf_counter()
        for epoch in range(config.epochs):
            if config.lr_decay:  # cosine from lr to lr / 20
                cos = 0.5 * (1.0 + math.cos(math.pi * epoch / max(1, config.epochs - 1)))
                for group in optimizer.param_groups:
                    group["lr"] = config.lr * (0.05 + 0.95 * cos)
            model.train()
            index, e, o = draw_windows(len(train_seg), bounds, rng, config.windows_per_handover)
            order = rng.permutation(len(index))
            total, count = 0.0, 0
            for s in range(0, len(order), config.batch_size):
                b = order[s : s + config.batch_size]
                x, lengths, y = gather(train_seg, index[b], e[b], o[b], wrench=w_train, mass=m_train)
                pred = model(torch.from_numpy(x), torch.from_numpy(lengths))
                target = torch.from_numpy(norm.grip(y).astype(np.float32))
                loss = loss_fn(pred, target)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                total += mse(pred.detach(), target).item() * len(b)
                count += len(b)
            model.eval()
            with torch.no_grad():
                test_mse = mse(model(tx, tlen), ty).item() * g_std2
            history["train_mse_n2"].append(total / count * g_std2)
            history["test_mse_n2"].append(test_mse)
            bar.update(postfix=f"train MSE {history['train_mse_n2'][-1]:.3f} N², test MSE {test_mse:.3f} N²")
        wall = time.perf_counter() - start
    finally:
        bar.close()
        torch.set_num_threads(threads_before)

    window = {k: getattr(config, k) for k in WINDOW_FIELDS}
    meta = {
        "test_pairs": test_pairs,
        "train_pairs": train_pairs,
        "train_masses_kg": sorted({round(float(m), 6) for m in train_seg.masses}),
        "seed": config.seed,
        "window": window,
        "train_config": _jsonable(dc.asdict(config)),
        "data": _data_description(handovers, segments),
        "command": " ".join(sys.argv),
        "torch": str(torch.__version__),
    }
    ckpt = save_checkpoint(out_dir / "forecaster.pt", model, norm, meta)
    (out_dir / "config.json").write_text(json.dumps(_jsonable(dc.asdict(config)), indent=2) + "\n")
    metrics = {
        "train_pairs": train_pairs,
        "test_pairs": test_pairs,
        "n_train_handovers": len(train_seg),
        "n_test_handovers": len(test_seg),
        "n_skipped_too_short": len(segments.skipped),
        "epochs": config.epochs,
        "final_train_mse_n2": history["train_mse_n2"][-1],
        "final_test_mse_n2": history["test_mse_n2"][-1],
        "final_test_rmse_n": float(np.sqrt(history["test_mse_n2"][-1])),
        "train_time_s": wall,
        "threads": config.threads,
        "checkpoint": str(ckpt),
    }
    from gripmpc.models import plots

    pred = predict_segments(model, norm, test_seg, t_index, t_e, t_o)
    _, _, actual = gather(test_seg, t_index, t_e, t_o)
    metrics["loss_curve"] = str(plots.loss_curve(history, out_dir / "loss_curve.png"))
    metrics["predictions"] = str(
        plots.predictions(
            pred, actual, t_e, model_config.rate_hz, out_dir / "predictions.png", n=config.plot_samples
        )
    )
    (out_dir / "metrics.json").write_text(json.dumps({**metrics, "history": history}, indent=2) + "\n")
    return metrics


def _jsonable(d: dict) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}
