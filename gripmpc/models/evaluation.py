"""Held-out evaluation of a forecaster checkpoint against the loadshare and constant baselines.

Fixed windows: ``windows_per_handover`` windows per test handover, drawn with
``numpy.random.default_rng(seed)`` inside the training bounds stored in the checkpoint (the paper's t_e, t_o
ranges by default). Figures:

- ``rmse_n``: root mean square error [N] over every horizon step of every test window.
- ``nrmse``: ``rmse_n`` divided by the mean actual giver grip at t_e.
- ``release_time_error_ms``: |predicted - actual| release time [ms], release = first horizon step with grip
  < 1 N (``GRIP_RELEASE_N``). Windows whose actual grip never drops below 1 N in the horizon are left out of
  this figure only (``n`` says how many were used); a forecast that never drops below 1 N counts as releasing
  at the end of the horizon (``horizon / rate_hz``).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from gripmpc.models.baselines import ConstantBaseline, LoadShareBaseline
from gripmpc.models.checkpoint import load_checkpoint
from gripmpc.models.config import TrainConfig, window_bounds
from gripmpc.models.lstm import GripLSTM
from gripmpc.models.normalizer import Normalizer
from gripmpc.models.windows import Segments, cut_segments, draw_windows, gather

log = logging.getLogger(__name__)

GRIP_RELEASE_N = 1.0
"""Grip [N] below which the giver counts as having released (the data set's 1 N threshold)."""

EVAL_WINDOWS_PER_HANDOVER = 5
"""Fixed evaluation windows per test handover."""


def release_steps(grip: np.ndarray, threshold: float = GRIP_RELEASE_N) -> np.ndarray:
    """(B,) first step k with ``grip[:, k] < threshold``, or ``grip.shape[1]`` where there is none."""
    below = np.asarray(grip) < threshold
    return np.where(below.any(axis=1), below.argmax(axis=1), below.shape[1])


def score(pred: np.ndarray, actual: np.ndarray, rate_hz: float) -> dict:
    """Figures of one model: ``rmse_n``, ``nrmse``, ``release_time_error_ms`` {median, p90, n}.

    Args:
        pred: (B, horizon) forecast giver grip [N].
        actual: (B, horizon) actual giver grip [N]; actual[:, 0] is the grip at t_e.
        rate_hz: sample rate [Hz] of the horizon steps.
    """
    pred, actual = np.asarray(pred, dtype=float), np.asarray(actual, dtype=float)
    rmse = float(np.sqrt(np.mean((pred - actual) ** 2)))
    horizon = actual.shape[1]
    k_actual, k_pred = release_steps(actual), release_steps(pred)
    used = k_actual < horizon
    err_ms = np.abs(k_pred[used] - k_actual[used]) * 1000.0 / rate_hz
    release = {
        "median": float(np.median(err_ms)) if used.any() else None,
        "p90": float(np.percentile(err_ms, 90)) if used.any() else None,
        "n": int(used.sum()),
    }
    return {"rmse_n": rmse, "nrmse": float(rmse / np.mean(actual[:, 0])), "release_time_error_ms": release}


@torch.no_grad()
def predict_segments(model: GripLSTM, norm: Normalizer, segments: Segments, index, e, o, chunk: int = 1024):
    """(B, horizon) LSTM forecasts [N] for windows (index, e, o) of ``segments``, in padded chunks."""
    model.eval()
    wrench = norm.wrench(segments.wrench).astype(np.float32)
    out = []
    for s in range(0, len(index), chunk):
        x, lengths, _ = gather(
            segments, index[s : s + chunk], e[s : s + chunk], o[s : s + chunk], wrench=wrench
        )
        y = model(torch.from_numpy(x), torch.from_numpy(lengths))
        out.append(norm.grip_to_newton(y.numpy().astype(np.float64)))
    return np.concatenate(out) if out else np.zeros((0, model.config.horizon))


def evaluate(
    model_path: str | Path,
    handovers: Sequence,
    *,
    test_pairs: Sequence[int] | None = None,
    seed: int = 0,
    windows_per_handover: int = EVAL_WINDOWS_PER_HANDOVER,
) -> dict:
    """Compare the checkpoint's LSTM with the loadshare and constant baselines on held-out pairs.

    The baselines are fitted on the handovers of every other pair in ``handovers`` (the training pairs):
    ``loadshare`` = :class:`LoadShareBaseline` (driven by the actual future f_y), ``constant`` =
    :class:`ConstantBaseline` (the plain mean training trajectory, not aligned on t_e: see its docstring).
    When the test pairs are all the data holds (a recording the checkpoint was never trained on, such as the
    real Handovers@RPL sample, pair 0), there is nothing to fit the baselines on and only the LSTM is scored.

    Args:
        model_path: forecaster checkpoint (.pt).
        handovers: :class:`gripmpc.data.Handover` records (all pairs; test pairs are selected here).
        test_pairs: held-out pairs; None = the checkpoint's ``test_pairs``.
        seed: seed of the fixed evaluation windows.
        windows_per_handover: windows per test handover.

    Returns:
        ``{"test_pairs": [...], "n_test_samples": int, "models": {"lstm" | "loadshare" | "constant":
        {"rmse_n", "nrmse", "release_time_error_ms": {"median", "p90", "n"}}}}`` (JSON-ready); ``models``
        holds only ``"lstm"`` when no training pair is left.

    Raises:
        ValueError: if the checkpoint is unusable (naming the file), no test pairs are known or a test pair
            has no usable handover.
    """
    ckpt = load_checkpoint(model_path)
    if test_pairs is None:
        test_pairs = ckpt.train.get("test_pairs")
        if not test_pairs:
            raise ValueError(f"test_pairs: {model_path} stores none; pass --test-pairs")
    test_pairs = sorted(int(p) for p in test_pairs)
    tc = TrainConfig(
        **{k: v for k, v in ckpt.train.get("window", {}).items() if k in TrainConfig.__dataclass_fields__}
    )
    tc.horizon = ckpt.model.config.horizon
    bounds = window_bounds(tc, ckpt.model.config.rate_hz)
    segments = cut_segments(handovers, bounds)
    is_test = np.isin(segments.pairs, test_pairs)
    missing = sorted(set(test_pairs) - set(segments.pairs[is_test].tolist()))
    if missing:
        raise ValueError(
            f"test_pairs: no usable handover of pair(s) {missing} in the data "
            f"(pairs present: {sorted(set(segments.pairs.tolist()))})"
        )
    train, test = segments.select(~is_test), segments.select(is_test)
    if len(train) == 0:
        log.info("test_pairs %s leave no training pair: the baselines are left out", test_pairs)
    index, e, o = draw_windows(len(test), bounds, np.random.default_rng(seed), windows_per_handover)
    _, _, actual = gather(test, index, e, o)
    preds = {"lstm": predict_segments(ckpt.model, ckpt.norm, test, index, e, o)}
    for baseline in (LoadShareBaseline(), ConstantBaseline()) if len(train) else ():
        preds[baseline.name] = baseline.fit(train).predict_windows(test, index, e, o)
    rate = ckpt.model.config.rate_hz
    return {
        "test_pairs": test_pairs,
        "n_test_samples": int(len(index)),
        "models": {name: score(p, actual, rate) for name, p in preds.items()},
    }


def format_evaluation(result: dict) -> str:
    """The result of :func:`evaluate` as a text table."""

    def fmt(v, spec):
        return "-" if v is None else format(v, spec)

    lines = [
        f"test pairs: {', '.join(map(str, result['test_pairs']))}; {result['n_test_samples']} windows",
        f"{'model':<11}{'RMSE [N]':>10}{'NRMSE':>8}{'release err median [ms]':>25}{'p90 [ms]':>10}{'n':>6}",
    ]
    for name, m in result["models"].items():
        r = m["release_time_error_ms"]
        lines.append(
            f"{name:<11}{m['rmse_n']:>10.3f}{m['nrmse']:>8.3f}{fmt(r['median'], '.1f'):>25}"
            f"{fmt(r['p90'], '.1f'):>10}{r['n']:>6}"
        )
    return "\n".join(lines)
