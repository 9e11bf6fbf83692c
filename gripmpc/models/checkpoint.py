"""Forecaster checkpoints: plain numpy arrays in one ``.npz`` file, written atomically, read without pickle
and without torch.

Layout (``FORMAT``, ``gripmpc-forecaster/2``): one array per entry of a numpy ``.npz`` archive (read with
``np.load(path, allow_pickle=False)``)::

    meta                          () str: JSON {"format": FORMAT,
                                                "config": dataclasses.asdict(ForecasterConfig),
                                                "train": {...}}        # metadata: test_pairs, data, ...
    model/lstm.weight_ih_l0       (4H, I) float32   I = input_size (+ 1 with mass_input), H = hidden_size
    model/lstm.weight_hh_l0       (4H, H) float32
    model/lstm.bias_ih_l0         (4H,)   float32
    model/lstm.bias_hh_l0         (4H,)   float32   ... the same four for every layer (weight_ih: (4H, H))
    model/head.weight             (horizon, H) float32
    model/head.bias               (horizon,)   float32
    norm/mean, norm/std           (input_size,) float64   wrench normalisation [N, N·m]
    norm/grip_mean, norm/grip_std ()   float64             giver grip normalisation [N]
    norm/mass_mean, norm/mass_std ()   float64             held-mass normalisation [kg]

The ``model/`` entries are :class:`~gripmpc.models.lstm.GripLSTM`'s state dict as torch holds it (float32
bits unchanged); the architecture comes from ``config``, and the entries must be exactly the weights it
implies (:func:`weight_shapes`), as ``load_state_dict(strict=True)`` would demand.

Format 1 (``gripmpc-forecaster/1``: a ``torch.save`` file of one dict, ``.pt``) still loads: only such a
file makes :func:`load_checkpoint` import torch, and it is read with ``torch.load(..., weights_only=True)``.
Format-1 files written before the held-mass input existed (no ``config.mass_input``, no ``norm.mass_*``)
load as models without it. :func:`save_checkpoint` always writes format 2; convert an old file with
``load_checkpoint("old.pt").save("new.npz")``.
"""

from __future__ import annotations

import dataclasses as dc
import json
import os
import pickle
import tempfile
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gripmpc.models.config import ForecasterConfig
from gripmpc.models.normalizer import Normalizer

if TYPE_CHECKING:
    from gripmpc.models.lstm import GripLSTM

FORMAT = "gripmpc-forecaster/2"
FORMAT_1 = "gripmpc-forecaster/1"  # torch .pt files, read only

_LATER_FIELDS = {"mass_input": False}  # ForecasterConfig fields added after format 1: value of older files
_NORM_KEYS = ("mean", "std", "grip_mean", "grip_std", "mass_mean", "mass_std")
_ZIP_MAGIC = b"PK\x03\x04"  # a zip's first local file header: .npz, and torch's .pt
_MAX_ENTRIES = 1024  # a forecaster has 4 per layer + 2 + 6 + 1 entries
_MAX_META_BYTES = 16 * 2**20  # the JSON entry (config + training metadata: a few kB in practice)
_MAX_NPY_HEADER = 10_000 + 16  # numpy's largest accepted .npy header (np.load's max_header_size) + preamble


@dc.dataclass
class Checkpoint:
    """A forecaster checkpoint as plain data (no torch).

    Attributes:
        config: the architecture.
        weights: the network's state dict, ``{"lstm.weight_ih_l0": (4H, I) float32 array, ...}``
            (names and shapes: :func:`weight_shapes`).
        norm: the normalisation fitted on the training pairs.
        train: training metadata (``test_pairs``, ``data``, ``command``, ...), plain types.
        path: the file it came from, if any.
    """

    config: ForecasterConfig
    weights: dict[str, np.ndarray]
    norm: Normalizer
    train: dict[str, Any] = dc.field(default_factory=dict)
    path: Path | None = None

    @classmethod
    def from_module(
        cls, model: GripLSTM, norm: Normalizer, train: dict[str, Any] | None = None
    ) -> Checkpoint:
        """The checkpoint of a torch network (its weights copied as float32 arrays, the dtype it holds)."""
        weights = {
            k: np.array(v.detach().cpu().numpy(), dtype=np.float32) for k, v in model.state_dict().items()
        }
        return cls(config=dc.replace(model.config), weights=weights, norm=norm, train=dict(train or {}))

    def module(self) -> GripLSTM:
        """A new :class:`~gripmpc.models.lstm.GripLSTM` holding these weights, in eval mode (imports torch:
        for training and evaluation; the streaming forecaster does not need it)."""
        import torch

        from gripmpc.models.lstm import GripLSTM

        model = GripLSTM(self.config)
        model.load_state_dict(
            {k: torch.from_numpy(np.array(v)) for k, v in self.weights.items()}, strict=True
        )
        return model.eval()

    def save(self, path: str | Path) -> Path:
        """Write this checkpoint to ``path`` (``*.npz``) in format 2, atomically (as :func:`save_checkpoint`);
        ``load_checkpoint("old.pt").save("new.npz")`` converts a format-1 file.

        Raises:
            ValueError: naming ``path`` if it does not end in ``.npz``, or the entry if ``train`` is not plain
                or a weight does not fit the config.
        """
        return _write(Path(path), self)


def weight_shapes(config: ForecasterConfig) -> dict[str, tuple[int, ...]]:
    """Every weight of the :class:`~gripmpc.models.lstm.GripLSTM` that ``config`` describes, with its shape:
    torch's ``nn.LSTM`` (gates i, f, g, o stacked: 4H rows) and the ``Linear`` head."""
    H, n_in = config.hidden_size, config.input_size + int(config.mass_input)
    shapes: dict[str, tuple[int, ...]] = {}
    for k in range(config.num_layers):
        shapes[f"lstm.weight_ih_l{k}"] = (4 * H, n_in if k == 0 else H)
        shapes[f"lstm.weight_hh_l{k}"] = (4 * H, H)
        shapes[f"lstm.bias_ih_l{k}"] = (4 * H,)
        shapes[f"lstm.bias_hh_l{k}"] = (4 * H,)
    shapes["head.weight"] = (config.horizon, H)
    shapes["head.bias"] = (config.horizon,)
    return shapes


def save_checkpoint(
    path: str | Path, model: GripLSTM, norm: Normalizer, train: dict[str, Any] | None = None
) -> Path:
    """Write ``model`` + ``norm`` + ``train`` metadata to ``path`` in format 2, atomically (temp file in the
    same folder, flushed to disk, then renamed), so a reader never sees a half-written checkpoint.

    Args:
        path: destination, ``*.npz``; its folder is created.
        model: the trained network.
        norm: the normalisation fitted on the training pairs.
        train: metadata of plain types (str, int, float, bool, None, lists, dicts), stored as JSON.

    Returns:
        The path written.

    Raises:
        ValueError: naming ``path`` if it does not end in ``.npz``, or the entry if ``train`` holds anything
            but plain types.
    """
    return Checkpoint.from_module(model, norm, train).save(path)


def _write(path: Path, checkpoint: Checkpoint) -> Path:
    if path.suffix != ".npz":
        raise ValueError(f"{path}: a checkpoint is written as {FORMAT}, a numpy .npz file: name it *.npz")
    train = dict(checkpoint.train or {})
    _check_plain(train, "train")
    _check_weights(checkpoint.config, checkpoint.weights, "model/")
    norm = checkpoint.norm
    arrays = {
        "meta": np.array(
            json.dumps({"format": FORMAT, "config": dc.asdict(checkpoint.config), "train": train})
        ),
        **{f"model/{k}": np.asarray(v) for k, v in checkpoint.weights.items()},
        "norm/mean": np.asarray(norm.mean, dtype=np.float64),
        "norm/std": np.asarray(norm.std, dtype=np.float64),
        **{f"norm/{k}": np.array(float(getattr(norm, k))) for k in _NORM_KEYS[2:]},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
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


def _read_config(config: Any) -> ForecasterConfig:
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
        if config[key] < 1:
            raise ValueError(f"config.{key}: expected an int >= 1, got {config[key]!r}")
    if not isinstance(config["rate_hz"], (int, float)) or not config["rate_hz"] > 0:
        raise ValueError(f"config.rate_hz: expected a positive number, got {config['rate_hz']!r}")
    return ForecasterConfig(**config)


def _check_weights(config: ForecasterConfig, weights: Any, prefix: str) -> None:
    """Strict, as ``load_state_dict(strict=True)``: exactly the weights ``config`` implies, each a finite
    float32 array of its shape.

    Raises:
        ValueError: naming the entry (``prefix`` + weight name) missing, extra or wrong.
    """
    if not isinstance(weights, dict):
        raise ValueError(f"{prefix.rstrip('./')}: expected a dict of arrays")
    shapes = weight_shapes(config)
    missing = [k for k in shapes if k not in weights]
    if missing:
        raise ValueError(
            f"{prefix}{missing[0]}: missing (the config's architecture has it; missing: "
            f"{', '.join(prefix + k for k in missing)})"
        )
    extra = [k for k in weights if k not in shapes]
    if extra:
        raise ValueError(
            f"{prefix}{extra[0]}: unexpected (not a weight of the config's architecture; unexpected: "
            f"{', '.join(prefix + str(k) for k in extra)})"
        )
    for name, shape in shapes.items():
        w = weights[name]
        if not isinstance(w, np.ndarray) or w.dtype != np.float32:
            got = w.dtype if isinstance(w, np.ndarray) else type(w).__name__
            raise ValueError(f"{prefix}{name}: expected a float32 array, got {got}")
        if w.shape != shape:
            raise ValueError(f"{prefix}{name}: expected shape {shape} (from the config), got {w.shape}")
        if not np.isfinite(w).all():
            raise ValueError(f"{prefix}{name}: non-finite weights")


def _read_normalizer(norm: dict[str, np.ndarray], config: ForecasterConfig, prefix: str) -> Normalizer:
    """A checkpoint's normalisation from its arrays: input and grip means and standard deviations (and the
    mass's, if present; required if the model reads it), of the model's input size.

    Raises:
        KeyError, TypeError, ValueError: naming the entry that is missing or of the wrong shape or sign.
    """
    n_in = config.input_size

    def value(key: str, shape: tuple[int, ...]) -> np.ndarray:
        array = norm[key]
        if array.dtype != np.float64:
            raise TypeError(f"{prefix}{key}: expected float64, got {array.dtype}")
        if array.shape != shape:
            raise ValueError(f"{prefix}{key}: expected shape {shape}, got {array.shape}")
        if not np.isfinite(array).all():
            raise ValueError(f"{prefix}{key}: non-finite values")
        return array

    for key in _NORM_KEYS[:4]:
        if key not in norm:
            raise KeyError(f"{prefix}{key}")
    mass = {k: float(value(k, ())) for k in ("mass_mean", "mass_std") if k in norm}
    if config.mass_input and len(mass) != 2:
        raise KeyError(f"{prefix}mass_mean/mass_std (the model reads the held mass)")
    normalizer = Normalizer(
        mean=value("mean", (n_in,)),
        std=value("std", (n_in,)),
        grip_mean=float(value("grip_mean", ())),
        grip_std=float(value("grip_std", ())),
        **mass,
    )
    if not (normalizer.std > 0).all() or not normalizer.grip_std > 0 or not normalizer.mass_std > 0:
        raise ValueError("norm: standard deviations must be > 0")
    return normalizer


def _is_torch_file(path: Path) -> bool:
    """True for a format-1 file: torch's zip layout (a ``data.pkl`` member), or a non-zip ``.pt`` file
    (torch's legacy pickle layout, which torch then reads or refuses)."""
    with open(path, "rb") as f:
        head = f.read(4)
    if head == _ZIP_MAGIC:
        try:
            with zipfile.ZipFile(path) as z:
                return any(n == "data.pkl" or n.endswith("/data.pkl") for n in z.namelist())
        except zipfile.BadZipFile:
            pass  # truncated or corrupted: let the suffix decide whose error the user reads
    return path.suffix == ".pt"


def _entry(z: np.lib.npyio.NpzFile, name: str) -> np.ndarray:
    """One array of the archive; its read errors (a pickled object array refused, a bad CRC, a truncated
    member) name the entry."""
    try:
        value = z[name]
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as e:
        raise ValueError(f"{name}: {_short(e)}") from e
    if not isinstance(value, np.ndarray):
        raise ValueError(f"{name}: not a numpy array (.npy) entry")
    return value


def _read_format_2(path: Path) -> Checkpoint:
    with open(path, "rb") as f:
        head = f.read(4)
    if head != _ZIP_MAGIC:  # np.load would read a lone .npy array whole, or try pickle
        what = "an empty file" if not head else f"a file starting {head!r}"
        raise ValueError(f"expected an .npz archive (a zip of .npy arrays), got {what}")
    with np.load(path, allow_pickle=False) as z:
        infos = z.zip.infolist()
        if len(infos) > _MAX_ENTRIES:
            raise ValueError(f"{len(infos)} entries: more than a forecaster's {_MAX_ENTRIES} at most")
        declared = {i.filename.removesuffix(".npy"): i.file_size for i in infos}
        if "meta" not in declared:
            raise KeyError("meta (the JSON entry with format, config and train)")
        if declared["meta"] > _MAX_META_BYTES:
            raise ValueError(f"meta: {declared['meta']} bytes, more than {_MAX_META_BYTES}")
        meta = _entry(z, "meta")
        if meta.dtype.kind != "U" or meta.shape != ():
            raise TypeError(f"meta: expected a JSON string, got a {meta.dtype} array of shape {meta.shape}")
        meta = json.loads(str(meta[()]))
        if not isinstance(meta, dict):
            raise TypeError(f"meta: expected a JSON object, got {type(meta).__name__}")
        if meta.get("format") != FORMAT:
            raise ValueError(f"format: expected {FORMAT!r}, got {meta.get('format')!r}")
        unknown = sorted(set(meta) - {"format", "config", "train"})
        if unknown:
            raise ValueError(f"meta: unexpected key(s) {unknown}")
        config = _read_config(meta.get("config"))
        train = meta.get("train", {})
        if not isinstance(train, dict):
            raise TypeError("train: expected a dict")
        shapes = {f"model/{k}": (s, 4) for k, s in weight_shapes(config).items()}
        for k in _NORM_KEYS:
            shapes[f"norm/{k}"] = ((config.input_size,) if k in ("mean", "std") else (), 8)
        for name in declared:
            if name != "meta" and name not in shapes:
                raise ValueError(
                    f"{name}: unexpected entry (neither a weight of the config's architecture nor a "
                    "normalisation)"
                )
        for name, (shape, itemsize) in shapes.items():
            if name in declared and declared[name] > int(np.prod(shape)) * itemsize + _MAX_NPY_HEADER:
                raise ValueError(f"{name}: {declared[name]} bytes, more than a {shape} array takes")
        weights = {n.removeprefix("model/"): _entry(z, n) for n in declared if n.startswith("model/")}
        norm = {n.removeprefix("norm/"): _entry(z, n) for n in declared if n.startswith("norm/")}
    _check_weights(config, weights, "model/")
    missing = [f"norm/{k}" for k in _NORM_KEYS if k not in norm]
    if missing:
        raise KeyError(f"{', '.join(missing)} (format 2 stores all six normalisation entries)")
    normalizer = _read_normalizer(norm, config, "norm/")
    return Checkpoint(config=config, weights=weights, norm=normalizer, train=train, path=path)


def _read_format_1(path: Path) -> Checkpoint:
    import torch

    blob = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(blob, dict):
        raise ValueError(f"expected a dict, got {type(blob).__name__}")
    if blob.get("format") != FORMAT_1:
        raise ValueError(f"format: expected {FORMAT_1!r}, got {blob.get('format')!r}")
    config = _read_config(blob["config"])

    def arrays(entry: str, dtype) -> dict[str, np.ndarray]:
        value = blob[entry]
        if not isinstance(value, dict):
            raise TypeError(f"{entry}: expected a dict")
        out = {}
        for k, t in value.items():
            if not isinstance(t, torch.Tensor):
                raise TypeError(f"{entry}.{k}: expected a tensor, got {type(t).__name__}")
            out[k] = t.detach().cpu().to(dtype).numpy().copy()
        return out

    # float32: what load_state_dict made of the stored tensors (GripLSTM holds float32)
    weights = arrays("model", torch.float32)
    _check_weights(config, weights, "model.")
    normalizer = _read_normalizer(arrays("norm", torch.float64), config, "norm.")
    train = blob.get("train", {})
    if not isinstance(train, dict):
        raise TypeError("train: expected a dict")
    return Checkpoint(config=config, weights=weights, norm=normalizer, train=train, path=path)


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Load a checkpoint written by :func:`save_checkpoint` (format 2), or a format-1 ``.pt`` file.

    Format 2 is read with ``np.load(..., allow_pickle=False)``: plain arrays and one JSON string, no code.
    Format 1 (recognised by torch's ``data.pkl`` member, or a ``.pt`` suffix) imports torch and is read with
    ``torch.load(..., weights_only=True)``, which unpickles only tensors and builtins: a file that would run
    code on load is rejected, never executed. Either way the architecture comes from the file and the weights
    must be exactly those it implies (names, shapes, float32, finite).

    Args:
        path: a ``.npz`` (format 2) or ``.pt`` (format 1) file.

    Raises:
        ValueError: naming ``path`` and the entry if the file is missing, truncated, corrupted, not a gripmpc
            checkpoint, of another format version, or if its config, weights or normalisation do not fit
            together.
    """
    path = Path(path)
    try:
        checkpoint = _read_format_1(path) if _is_torch_file(path) else _read_format_2(path)
    except (
        OSError,
        RuntimeError,
        EOFError,
        pickle.UnpicklingError,
        zipfile.BadZipFile,
        json.JSONDecodeError,
        KeyError,
        TypeError,
        ValueError,
        AttributeError,
        IndexError,
    ) as e:
        raise ValueError(f"{path}: not a usable gripmpc forecaster checkpoint: {_short(e)}") from e
    return checkpoint
