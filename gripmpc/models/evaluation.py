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

The figures are given over all test windows (``models``) and per weight class (``by_mass``: the same figures
over the windows of each held mass, keys like ``"1.4"`` [kg], with ``held_out`` true for a class the
checkpoint was never trained on).
"""

from __future__ import annotations

import dataclasses as dc
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gripmpc.models.baselines import ConstantBaseline, LoadShareBaseline
from gripmpc.models.checkpoint import Checkpoint, load_checkpoint
from gripmpc.models.config import TrainConfig, WindowBounds, window_bounds
from gripmpc.models.normalizer import Normalizer
from gripmpc.models.windows import Segments, cut_segments, draw_windows, gather

if TYPE_CHECKING:
    from gripmpc.models.lstm import GripLSTM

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


def predict_segments(model: GripLSTM, norm: Normalizer, segments: Segments, index, e, o, chunk: int = 1024):
    """(B, horizon) LSTM forecasts [N] for windows (index, e, o) of ``segments``, in padded float32 chunks
    through the torch network (``Checkpoint.module()``; imports torch).

    Raises:
        ValueError: if the model reads the held mass and a handover's mass is unknown.
    """
    import torch

    model.eval()
    wrench = norm.wrench(segments.wrench).astype(np.float32)
    mass = None
    if model.config.mass_input:
        if not (segments.masses > 0).all():
            unknown = [s for s, m in zip(segments.sources, segments.masses, strict=True) if not m > 0]
            raise ValueError(
                f"handovers: the model reads the held mass, and {len(unknown)} handover(s) have none (e.g. "
                f"{unknown[0]}); give it (gripmpc: --mass-kg, e.g. 0.8 for the real sample)"
            )
        mass = norm.mass(segments.masses)
    out = []
    for s in range(0, len(index), chunk):
        x, lengths, _ = gather(
            segments, index[s : s + chunk], e[s : s + chunk], o[s : s + chunk], wrench=wrench, mass=mass
        )
        with torch.no_grad():
            y = model(torch.from_numpy(x), torch.from_numpy(lengths))
        out.append(norm.grip_to_newton(y.numpy().astype(np.float64)))
    return np.concatenate(out) if out else np.zeros((0, model.config.horizon))


@dc.dataclass(frozen=True)
class TrainingSplit:
    """A trained model's data cut into its windows and split by pair (:func:`training_split`)."""

    checkpoint: Path  # the checkpoint file
    ckpt: Checkpoint
    test_pairs: list[int]
    bounds: WindowBounds  # the checkpoint's windows
    train: Segments  # the handovers of every other pair
    test: Segments  # the handovers of the test pairs

    @property
    def rate_hz(self) -> float:
        return float(self.ckpt.config.rate_hz)


def training_split(
    model_path: str | Path, handovers: Sequence, *, test_pairs: Sequence[int] | None = None
) -> TrainingSplit:
    """Cut ``handovers`` into the checkpoint's windows and split them into test pairs and the rest.

    Raises:
        ValueError: if the checkpoint is unusable (naming the file), no test pairs are known or a test pair
            has no usable handover.
    """
    model_path = resolve_checkpoint(model_path)
    ckpt = load_checkpoint(model_path)
    if test_pairs is None:
        test_pairs = ckpt.train.get("test_pairs")
        if not test_pairs:
            raise ValueError(f"test_pairs: {model_path} stores none; pass --test-pairs")
    test_pairs = sorted(int(p) for p in test_pairs)
    tc = TrainConfig(
        **{k: v for k, v in ckpt.train.get("window", {}).items() if k in TrainConfig.__dataclass_fields__}
    )
    tc.horizon = ckpt.config.horizon
    bounds = window_bounds(tc, ckpt.config.rate_hz)
    segments = cut_segments(handovers, bounds)
    is_test = np.isin(segments.pairs, test_pairs)
    missing = sorted(set(test_pairs) - set(segments.pairs[is_test].tolist()))
    if missing:
        raise ValueError(
            f"test_pairs: no usable handover of pair(s) {missing} in the data "
            f"(pairs present: {sorted(set(segments.pairs.tolist()))})"
        )
    return TrainingSplit(
        checkpoint=model_path,
        ckpt=ckpt,
        test_pairs=test_pairs,
        bounds=bounds,
        train=segments.select(~is_test),
        test=segments.select(is_test),
    )


def evaluate(
    model_path: str | Path,
    handovers: Sequence,
    *,
    test_pairs: Sequence[int] | None = None,
    seed: int = 0,
    windows_per_handover: int = EVAL_WINDOWS_PER_HANDOVER,
    baseline_handovers: Sequence | None = None,
) -> dict:
    """Compare the checkpoint's LSTM with the loadshare and constant baselines on held-out pairs.

    The baselines are fitted on the handovers of every other pair in ``handovers`` (the training pairs), or
    on ``baseline_handovers`` when given (a training data set, e.g. the synthetic one the checkpoint was
    trained on, for a test recording that holds nothing else, such as the real Handovers@RPL sample):
    ``loadshare`` = :class:`LoadShareBaseline` (driven by the actual future f_y), ``constant`` =
    :class:`ConstantBaseline` (the plain mean training trajectory, not aligned on t_e: see its docstring).
    When there is nothing to fit the baselines on, only the LSTM is scored.

    Args:
        model_path: forecaster checkpoint (.npz, or an older .pt), or the folder ``gripmpc train --out``
            wrote.
        handovers: :class:`gripmpc.data.Handover` records (all pairs; test pairs are selected here).
        test_pairs: held-out pairs; None = the checkpoint's ``test_pairs``.
        seed: seed of the fixed evaluation windows.
        windows_per_handover: windows per test handover.
        baseline_handovers: handovers to fit the baselines on (all of them) instead of the non-test pairs
            of ``handovers``.

    Returns:
        ``{"checkpoint", "test_pairs": [...], "n_test_samples": int, "baselines_fitted_on": str,
        "models": {"lstm" | "loadshare" | "constant": {"rmse_n", "nrmse", "release_time_error_ms":
        {"median", "p90", "n"}}}, "by_mass": {"0.8": {"n_test_samples", "held_out", "models": {...}}},
        "train_masses_kg": [...]}`` (JSON-ready); ``models`` holds only ``"lstm"`` when there is no
        baseline data.

    Raises:
        ValueError: if the checkpoint is unusable (naming the file), no test pairs are known or a test pair
            has no usable handover.
    """
    split = training_split(model_path, handovers, test_pairs=test_pairs)
    model_path, ckpt, test_pairs, bounds = split.checkpoint, split.ckpt, split.test_pairs, split.bounds
    train, test = split.train, split.test
    fitted_on = "the other pairs of the data"
    if baseline_handovers is not None:
        train = cut_segments(baseline_handovers, bounds)
        fitted_on = f"{len(train)} handovers of another data set"
    if len(train) == 0:
        log.info("no handover to fit the baselines on (test_pairs %s): they are left out", test_pairs)
        fitted_on = ""
    index, e, o = draw_windows(len(test), bounds, np.random.default_rng(seed), windows_per_handover)
    _, _, actual = gather(test, index, e, o)
    preds = {"lstm": predict_segments(ckpt.module(), ckpt.norm, test, index, e, o)}
    for baseline in (LoadShareBaseline(), ConstantBaseline()) if len(train) else ():
        preds[baseline.name] = baseline.fit(train).predict_windows(test, index, e, o)
    rate = ckpt.config.rate_hz
    train_masses = ckpt.train.get("train_masses_kg") or ckpt.train.get("data", {}).get("masses_kg")
    window_mass = np.round(test.masses[index], 6)
    by_mass = {}
    for m in sorted(set(window_mass.tolist())):
        sel = window_mass == m
        by_mass[f"{m:g}"] = {
            "n_test_samples": int(sel.sum()),
            "held_out": bool(train_masses is not None and m not in train_masses),
            "models": {name: score(p[sel], actual[sel], rate) for name, p in preds.items()},
        }
    return {
        "checkpoint": str(model_path),
        "test_pairs": test_pairs,
        "n_test_samples": int(len(index)),
        "baselines_fitted_on": fitted_on,
        "train_masses_kg": train_masses,
        "window": {k: v for k, v in ckpt.train.get("window", {}).items()},
        "models": {name: score(p, actual, rate) for name, p in preds.items()},
        "by_mass": by_mass,
    }


CHECKPOINT_NAMES = ("forecaster.npz", "forecaster.pt")
"""The checkpoint inside a folder ``gripmpc train --out`` wrote: format 2, or format 1 in older folders."""


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file, or the ``forecaster.npz`` inside a folder ``gripmpc train --out`` wrote (the
    ``forecaster.pt`` of a folder written before format 2, if it holds no ``forecaster.npz``).

    Raises:
        ValueError: naming ``path`` if it is a folder with neither file.
    """
    path = Path(path)
    if path.is_dir():
        for name in CHECKPOINT_NAMES:
            if (path / name).is_file():
                return path / name
        raise ValueError(
            f"{path}: not a checkpoint: a folder without forecaster.npz (or an older forecaster.pt) "
            "(expected a checkpoint file or the folder gripmpc train --out writes)"
        )
    return path


def format_evaluation(result: dict) -> str:
    """The result of :func:`evaluate` as a text table."""

    def fmt(v, spec):
        return "-" if v is None else format(v, spec)

    def rows(models: dict, prefix: str = "") -> list[str]:
        out = []
        for name, m in models.items():
            r = m["release_time_error_ms"]
            out.append(
                f"{prefix + name:<17}{m['rmse_n']:>10.3f}{m['nrmse']:>8.3f}{fmt(r['median'], '.1f'):>25}"
                f"{fmt(r['p90'], '.1f'):>10}{r['n']:>6}"
            )
        return out

    header = (
        f"{'model':<17}{'RMSE [N]':>10}{'NRMSE':>8}{'release err median [ms]':>25}{'p90 [ms]':>10}{'n':>6}"
    )
    lines = [
        f"test pairs: {', '.join(map(str, result['test_pairs']))}; {result['n_test_samples']} windows",
        header,
        *rows(result["models"]),
    ]
    if result.get("baselines_fitted_on"):
        lines.append(f"baselines fitted on {result['baselines_fitted_on']}")
    by_mass = result.get("by_mass", {})
    if len(by_mass) > 1 or any(c["held_out"] for c in by_mass.values()):
        lines += ["", "per weight class", header]
        for kg, c in by_mass.items():
            tag = " (held out of training)" if c["held_out"] else ""
            lines.append(f"{kg} kg{tag}: {c['n_test_samples']} windows")
            lines += rows(c["models"], "  ")
    return "\n".join(lines)
