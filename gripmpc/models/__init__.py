"""Learned grip-force forecasters (the paper's LSTM), baselines, training and evaluation (torch + numpy).

Public API:
    ForecasterConfig, GripLSTM                   the network (2 x 40 LSTM, linear head to 70 steps)
    TrainConfig, recipe, train, split_pairs      the paper's and the extended recipe (``gripmpc train``)
    Normalizer                                   per-channel normalisation stored with the weights
    save_checkpoint, load_checkpoint, Checkpoint safe checkpoints (weights_only, strict, atomic)
    GripForecaster, load_forecaster              O(1) streaming inference for control
    LoadShareBaseline, ConstantBaseline          baselines fitted on the training pairs
    evaluate, format_evaluation                  held-out comparison (``gripmpc evaluate``)
"""

from gripmpc.models.baselines import Baseline, ConstantBaseline, LoadShareBaseline
from gripmpc.models.checkpoint import FORMAT, Checkpoint, load_checkpoint, save_checkpoint
from gripmpc.models.config import RECIPES, ForecasterConfig, TrainConfig, WindowBounds, recipe, window_bounds
from gripmpc.models.evaluation import evaluate, format_evaluation, resolve_checkpoint
from gripmpc.models.forecaster import DEFAULT_CHECKPOINT, GripForecaster, load_forecaster
from gripmpc.models.lstm import GripLSTM
from gripmpc.models.normalizer import Normalizer
from gripmpc.models.training import split_pairs, train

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
