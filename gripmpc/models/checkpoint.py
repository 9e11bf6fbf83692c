"""Forecaster checkpoints: one plain dict of builtins and tensors, written atomically, loaded without pickle
code.

Layout (``FORMAT``)::

    {"format": "gripmpc-forecaster/1",
     "config": dataclasses.asdict(ForecasterConfig),          # the architecture: rebuilt from here on load
     "model": GripLSTM.state_dict(),                          # loaded strictly
     "norm": {"mean": (6,), "std": (6,), "grip_mean": (), "grip_std": (),   # float64 tensors
              "mass_mean": (), "mass_std": ()},                # held-mass normalisation [kg]
     "train": {...}}                                          # metadata: test_pairs, data, command, ...

Checkpoints written before the held-mass input existed (no ``config.mass_input``, no ``norm.mass_*``) load as
models without it.
"""

from __future__ import annotations

import dataclasses as dc
import os
import pickle
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gripmpc.models.config import ForecasterConfig
from gripmpc.models.lstm import GripLSTM
from gripmpc.models.normalizer import Normalizer

FORMAT = "gripmpc-forecaster/1"

_LATER_FIELDS = {"mass_input": False}  # ForecasterConfig fields added after format 1: value of older files


@dc.dataclass
class Checkpoint:
    """A loaded checkpoint.

    Attributes:
        model: the network, in eval mode.
        norm: its normalisation.
        train: training metadata (``test_pairs``, ``data``, ``command``, ...), plain types.
        path: the file it came from.
    """

    model: GripLSTM
    norm: Normalizer
    train: dict[str, Any]
    path: Path | None = None


def save_checkpoint(
    path: str | Path, model: GripLSTM, norm: Normalizer, train: dict[str, Any] | None = None
) -> Path:
    """Write ``model`` + ``norm`` + ``train`` metadata to ``path`` atomically (temp file in the same folder,
    then rename), so a reader never sees a half-written checkpoint.

    Args:
        path: destination (.pt); its folder is created.
        model: the trained network.
        norm: the normalisation fitted on the training pairs.
        train: metadata of plain types (str, int, float, bool, None, lists, dicts).

    Returns:
        The path written.

    Raises:
        ValueError: naming the entry if ``train`` holds anything but plain types (it could not be loaded with
            ``weights_only=True``).
    """
    path = Path(path)
    _check_plain(dict(train or {}), "train")
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {
        "format": FORMAT,
        "config": dc.asdict(model.config),
        "model": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "norm": {
            "mean": torch.as_tensor(np.asarray(norm.mean, dtype=np.float64)),
            "std": torch.as_tensor(np.asarray(norm.std, dtype=np.float64)),
            "grip_mean": torch.tensor(float(norm.grip_mean), dtype=torch.float64),
            "grip_std": torch.tensor(float(norm.grip_std), dtype=torch.float64),
            "mass_mean": torch.tensor(float(norm.mass_mean), dtype=torch.float64),
            "mass_std": torch.tensor(float(norm.mass_std), dtype=torch.float64),
        },
        "train": dict(train or {}),
    }
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(blob, f)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private; give it the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _vector(norm: dict, key: str, shape: tuple[int, ...]) -> np.ndarray:
    value = norm[key]
    if not isinstance(value, torch.Tensor):
        raise TypeError(f"norm.{key}: expected a tensor, got {type(value).__name__}")
    array = value.detach().cpu().numpy().astype(np.float64)
    if array.shape != shape:
        raise ValueError(f"norm.{key}: expected shape {shape}, got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"norm.{key}: non-finite values")
    return array


def _short(error: BaseException) -> str:
    """The informative line of an error (torch's weights-only refusal spans a page)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    for line in lines:
        if "WeightsUnpickler error" in line:
            return "refused to unpickle anything but tensors and builtins (weights_only): " + line
    text = " ".join(lines) or type(error).__name__
    return text if len(text) <= 600 else text[:600] + " ..."


def _check_plain(value: Any, where: str) -> None:
    """Raise ValueError unless ``value`` is made of None, bool, int, float, str, list, tuple, dict only."""
    if value is None or type(value) in (bool, int, float, str):
        return
    if type(value) in (list, tuple):
        for i, v in enumerate(value):
            _check_plain(v, f"{where}[{i}]")
        return
    if type(value) is dict:
        for k, v in value.items():
            if type(k) is not str:
                raise ValueError(f"{where}: key {k!r} is not a str")
            _check_plain(v, f"{where}.{k}")
        return
    raise ValueError(
        f"{where}: {type(value).__name__} is not a plain type (None, bool, int, float, str, list, dict)"
    )


def _read_config(config: Any) -> dict:
    """A checkpoint's ``config``, checked field by field, with the fields added since format 1 filled in.

    Raises:
        TypeError, ValueError: naming the field that is missing, extra or of the wrong type or range.
    """
    if not isinstance(config, dict):
        raise TypeError("config: expected a dict")
    fields = {f.name: f.type for f in dc.fields(ForecasterConfig)}
    config = {**_LATER_FIELDS, **config}  # written before these fields existed: their old meaning
    if set(config) != set(fields):
        raise ValueError(f"config: expected keys {sorted(fields)}, got {sorted(config)}")
    if not isinstance(config["mass_input"], bool):
        raise TypeError(f"config.mass_input: expected a bool, got {config['mass_input']!r}")
    for key in ("input_size", "hidden_size", "num_layers", "horizon"):
        if not isinstance(config[key], int) or isinstance(config[key], bool):
            raise TypeError(f"config.{key}: expected an int, got {config[key]!r}")
    if not isinstance(config["rate_hz"], (int, float)) or not config["rate_hz"] > 0:
        raise ValueError(f"config.rate_hz: expected a positive number, got {config['rate_hz']!r}")
    return config


def _read_normalizer(norm: Any, config: ForecasterConfig) -> Normalizer:
    """A checkpoint's ``norm``: input and grip means and standard deviations (and the mass's, if the model
    reads it), of the model's input size.

    Raises:
        KeyError, TypeError, ValueError: naming the entry that is missing or of the wrong shape or sign.
    """
    if not isinstance(norm, dict):
        raise TypeError("norm: expected a dict")
    n_in = config.input_size
    mass = {k: float(_vector(norm, k, ())) for k in ("mass_mean", "mass_std") if k in norm}
    if config.mass_input and len(mass) != 2:
        raise KeyError("norm.mass_mean/mass_std (the model reads the held mass)")
    normalizer = Normalizer(
        mean=_vector(norm, "mean", (n_in,)),
        std=_vector(norm, "std", (n_in,)),
        grip_mean=float(_vector(norm, "grip_mean", ())),
        grip_std=float(_vector(norm, "grip_std", ())),
        **mass,
    )
    if not (normalizer.std > 0).all() or not normalizer.grip_std > 0 or not normalizer.mass_std > 0:
        raise ValueError("norm: standard deviations must be > 0")
    return normalizer


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Load a checkpoint written by :func:`save_checkpoint`.

    Uses ``torch.load(..., weights_only=True)``, which unpickles only tensors and builtins: a file that would
    run code on load is rejected, never executed. The architecture comes from the file; the state dict loads
    strictly.

    Args:
        path: a ``.pt`` file.

    Raises:
        ValueError: naming ``path`` if it is missing, truncated, corrupted, not a gripmpc checkpoint, of
            another format version, or if its config, weights or normalisation do not fit together.
    """
    path = Path(path)
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
        if not isinstance(blob, dict):
            raise ValueError(f"expected a dict, got {type(blob).__name__}")
        if blob.get("format") != FORMAT:
            raise ValueError(f"format: expected {FORMAT!r}, got {blob.get('format')!r}")
        model = GripLSTM(ForecasterConfig(**_read_config(blob["config"])))
        model.load_state_dict(blob["model"], strict=True)
        normalizer = _read_normalizer(blob["norm"], model.config)
        for name, p in model.state_dict().items():
            if not torch.isfinite(p).all():
                raise ValueError(f"model.{name}: non-finite weights")
        train = blob.get("train", {})
        if not isinstance(train, dict):
            raise TypeError("train: expected a dict")
    except (
        OSError,
        RuntimeError,
        EOFError,
        pickle.UnpicklingError,
        zipfile.BadZipFile,
        KeyError,
        TypeError,
        ValueError,
        AttributeError,
        IndexError,
    ) as e:
        raise ValueError(f"{path}: not a usable gripmpc forecaster checkpoint: {_short(e)}") from e
    model.eval()
    return Checkpoint(model=model, norm=normalizer, train=train, path=path)
