"""Learned grip-force forecasters (the paper's LSTM), baselines, training and evaluation (torch + numpy).

Public API:
    ForecasterConfig, GripLSTM                   the network (2 x 40 LSTM, linear head to 70 steps)
    TrainConfig, recipe, train, split_pairs      the paper's and the extended recipe (``gripmpc train``)
    Normalizer                                   per-channel normalisation stored with the weights
    save_checkpoint, load_checkpoint, Checkpoint safe checkpoints (plain arrays, strict, atomic)
    GripForecaster, load_forecaster              O(1) streaming inference for control (numpy)
    LoadShareBaseline, ConstantBaseline          baselines fitted on the training pairs
    evaluate, format_evaluation                  held-out comparison (``gripmpc evaluate``)

Importing this package loads no torch: ``GripLSTM``, ``train`` and ``split_pairs`` (the torch side) are
imported on first use, so the streaming forecaster and the checkpoint loader stay torch-free.
"""

import importlib

from gripmpc.models.baselines import Baseline, ConstantBaseline, LoadShareBaseline
from gripmpc.models.checkpoint import FORMAT, Checkpoint, load_checkpoint, save_checkpoint
from gripmpc.models.config import RECIPES, ForecasterConfig, TrainConfig, WindowBounds, recipe, window_bounds
from gripmpc.models.evaluation import evaluate, format_evaluation, resolve_checkpoint
from gripmpc.models.forecaster import DEFAULT_CHECKPOINT, GripForecaster, load_forecaster
from gripmpc.models.normalizer import Normalizer

_TORCH_SIDE = {
    "GripLSTM": "gripmpc.models.lstm",
    "split_pairs": "gripmpc.models.training",
    "train": "gripmpc.models.training",
}


def __getattr__(name: str):
    """The torch side of the API, imported when first asked for (PEP 562)."""
    if name in _TORCH_SIDE:
        value = getattr(importlib.import_module(_TORCH_SIDE[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_TORCH_SIDE))


__all__ = [
    "DEFAULT_CHECKPOINT",
    "RECIPES",
    "FORMAT",
    "Baseline",
    "Checkpoint",
    "ConstantBaseline",
    "ForecasterConfig",
    "GripForecaster",
    "GripLSTM",
    "LoadShareBaseline",
    "Normalizer",
    "TrainConfig",
    "WindowBounds",
    "evaluate",
    "format_evaluation",
    "load_checkpoint",
    "load_forecaster",
    "recipe",
    "resolve_checkpoint",
    "save_checkpoint",
    "split_pairs",
    "train",
    "window_bounds",
]
