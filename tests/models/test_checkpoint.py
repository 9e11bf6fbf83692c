"""Checkpoints: format 2 (.npz) round trip bit for bit, format 1 (.pt) still loads to the same arrays, atomic
write, and a ValueError naming the file and the entry for every unusable file."""

import dataclasses as dc
import json
import os
import pickle
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from models_fixtures import save_format_1

from gripmpc.models import (
    DEFAULT_CHECKPOINT,
    FORMAT,
    Checkpoint,
    ForecasterConfig,
    GripLSTM,
    Normalizer,
    load_checkpoint,
    save_checkpoint,
)
from gripmpc.models.checkpoint import FORMAT_1, weight_shapes

SHIPPED_FORMAT_1 = Path(__file__).parents[1] / "fixtures" / "forecaster_format1.pt"


def _norm():
    return Normalizer(mean=np.arange(6.0), std=np.linspace(1, 2, 6), grip_mean=8.0, grip_std=6.0)


def _model(**config):
    torch.manual_seed(1)
    return GripLSTM(ForecasterConfig(**{"hidden_size": 8, "num_layers": 2, "horizon": 5, **config}))


@pytest.fixture
def saved(tmp_path):
    model = _model()
    path = save_checkpoint(tmp_path / "m.npz", model, _norm(), {"test_pairs": [4, 5], "command": "x"})
    return path, model


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_round_trip_is_bit_for_bit(saved):
    path, model = saved
    ckpt = load_checkpoint(path)
    assert ckpt.config == model.config  # architecture from the file, not from defaults
    expected = {k: v.numpy() for k, v in model.state_dict().items()}
    assert list(ckpt.weights) == list(expected)
    assert all(_same_bits(ckpt.weights[k], v) for k, v in expected.items())
    np.testing.assert_array_equal(ckpt.norm.mean, np.arange(6.0))
    assert _same_bits(ckpt.norm.std, np.linspace(1, 2, 6))
    assert (ckpt.norm.grip_mean, ckpt.norm.grip_std, ckpt.norm.mass_mean, ckpt.norm.mass_std) == (8, 6, 0, 1)
    assert ckpt.train == {"test_pairs": [4, 5], "command": "x"} and ckpt.path == path
    module = ckpt.module()
    assert not module.training and module.config == model.config
    assert all(torch.equal(module.state_dict()[k], v) for k, v in model.state_dict().items())
    assert [p.name for p in path.parent.iterdir()] == ["m.npz"]  # no temp file left behind


def test_the_file_is_plain_arrays_and_one_json_string(saved):
    """What the module docstring documents: the entry names, float32 weights, float64 normalisation, the
    JSON meta entry; readable with allow_pickle=False."""
    path, model = saved
    with np.load(path, allow_pickle=False) as z:
        entries = {k: z[k] for k in z.files}
    meta = json.loads(str(entries.pop("meta")))
    assert meta == {
        "format": "gripmpc-forecaster/2",
        "config": dc.asdict(model.config),
        "train": meta["train"],
    }
    names = [f"model/{k}" for k in model.state_dict()]
    names += [f"norm/{k}" for k in ("mean", "std", "grip_mean", "grip_std", "mass_mean", "mass_std")]
    assert sorted(entries) == sorted(names)
    assert all(entries[n].dtype == np.float32 for n in names if n.startswith("model/"))
    assert all(entries[n].dtype == np.float64 for n in names if n.startswith("norm/"))
    assert entries["norm/grip_std"].shape == () and float(entries["norm/grip_std"]) == 6.0


@pytest.mark.parametrize(
    "config",
    [{}, {"num_layers": 1, "hidden_size": 3, "horizon": 2}, {"num_layers": 3, "mass_input": True}],
    ids=["2x8", "1x3", "3x8-mass"],
)
def test_weight_shapes_are_those_of_the_torch_network(config):
    model = _model(**config)
    assert weight_shapes(model.config) == {k: tuple(v.shape) for k, v in model.state_dict().items()}


def test_format_1_still_loads_to_the_same_arrays(tmp_path):
    model = _model(mass_input=True)
    norm = dc.replace(_norm(), mass_mean=1.2345678901234567, mass_std=0.4321098765432109)
    old = load_checkpoint(save_format_1(tmp_path / "old.pt", model, norm, {"test_pairs": [3]}))
    new = load_checkpoint(save_checkpoint(tmp_path / "new.npz", model, norm, {"test_pairs": [3]}))
    assert old.config == new.config and old.train == new.train == {"test_pairs": [3]}
    assert list(old.weights) == list(new.weights)
    assert all(_same_bits(old.weights[k], new.weights[k]) for k in new.weights)
    assert dc.asdict(old.norm).keys() == dc.asdict(new.norm).keys()
    for k in ("mean", "std", "grip_mean", "grip_std", "mass_mean", "mass_std"):
        assert _same_bits(np.asarray(getattr(old.norm, k)), np.asarray(getattr(new.norm, k))), k
    # converted: the .pt's checkpoint saved again is the format-2 file, entry for entry
    converted = old.save(tmp_path / "converted.npz")
    with np.load(converted) as a, np.load(tmp_path / "new.npz") as b:
        assert a.files == b.files and all(_same_bits(a[k], b[k]) for k in a.files)


def test_format_1_float64_tensors_load_as_the_float32_network_held_them(tmp_path):
    """A format-1 file of a ``.double()`` network: load_state_dict used to cast its tensors into GripLSTM's
    float32 parameters; the loader does the same."""
    model = _model()
    old = save_format_1(tmp_path / "old64.pt", _model().double(), _norm())
    weights = load_checkpoint(old).weights
    assert all(_same_bits(weights[k], v.numpy()) for k, v in model.state_dict().items())


def test_the_shipped_checkpoint_is_the_format_1_file_converted_bit_for_bit():
    """forecaster.npz holds exactly the weights, normalisation, config and metadata of the forecaster.pt it
    replaced (kept as a test fixture), read here with torch directly, not with the loader."""
    assert DEFAULT_CHECKPOINT.name == "forecaster.npz" and DEFAULT_CHECKPOINT.is_file()
    assert not DEFAULT_CHECKPOINT.with_suffix(".pt").exists()
    blob = torch.load(SHIPPED_FORMAT_1, map_location="cpu", weights_only=True)
    assert blob["format"] == FORMAT_1
    with np.load(DEFAULT_CHECKPOINT, allow_pickle=False) as z:
        entries = {k: z[k] for k in z.files}
    meta = json.loads(str(entries.pop("meta")))
    assert (meta["format"], meta["config"], meta["train"]) == (FORMAT, blob["config"], blob["train"])
    expected = {f"model/{k}": v.numpy() for k, v in blob["model"].items()}
    expected |= {f"norm/{k}": v.numpy() for k, v in blob["norm"].items()}
    assert sorted(entries) == sorted(expected) and len(expected) == 8 + 2 + 6
    for name, value in expected.items():
        assert _same_bits(entries[name], value), name


def _expect_error(path, entry=None):
    with pytest.raises(ValueError, match=re.escape(str(path))) as info:
        load_checkpoint(path)
    if entry is not None:
        assert entry in str(info.value)
    return str(info.value)


def test_missing_file(tmp_path):
    _expect_error(tmp_path / "nope.npz")
    _expect_error(tmp_path / "nope.pt")


@pytest.mark.parametrize("suffix", [".npz", ".pt"])
def test_truncated(saved, tmp_path, suffix):
    data = saved[0].read_bytes()
    bad = tmp_path / f"truncated{suffix}"
    bad.write_bytes(data[: len(data) // 2])
    _expect_error(bad)


def test_corrupted(saved, tmp_path):
    data = bytearray(saved[0].read_bytes())
    for i in range(200, len(data), 97):  # flip bytes all over the zip, data and directory alike
        data[i] ^= 0xFF
    bad = tmp_path / "corrupted.npz"
    bad.write_bytes(bytes(data))
    _expect_error(bad)


def test_one_flipped_weight_byte_fails_the_crc_and_names_the_entry(saved, tmp_path):
    data = bytearray(saved[0].read_bytes())
    with zipfile.ZipFile(saved[0]) as z:
        info = z.getinfo("model/head.weight.npy")
    local = info.header_offset  # local file header: 30 bytes, then the name and an extra field
    start = local + 30 + int.from_bytes(data[local + 26 : local + 28], "little")
    start += int.from_bytes(data[local + 28 : local + 30], "little")
    assert data[start : start + 6] == b"\x93NUMPY"  # the entry's .npy header: the flip goes past it
    data[start + info.file_size - 3] ^= 0x01
    bad = tmp_path / "flipped.npz"
    bad.write_bytes(bytes(data))
    _expect_error(bad, "model/head.weight: Bad CRC-32")


def test_not_a_checkpoint(tmp_path):
    for name, content in [("text.npz", b"hello"), ("empty.npz", b""), ("text.pt", b"hello"), ("e.pt", b"")]:
        bad = tmp_path / name
        bad.write_bytes(content)
        _expect_error(bad)
    one = tmp_path / "one.npz"
    with open(one, "wb") as f:
        np.save(f, np.zeros(3))  # a single .npy array, not an archive
    assert (
        "expected an .npz archive (a zip of .npy arrays), got a file starting b'\\x93NUM'"
        in _expect_error(one)
    )
    assert _expect_error(tmp_path / "empty.npz").endswith("got an empty file")


def _why(reason: str) -> str:
    """Regex for the loader's message ending in exactly ``reason``."""
    return re.compile("checkpoint: " + re.escape(reason) + "$")


_SD = _why("norm: standard deviations must be > 0")


def _rate(got: str) -> str:
    return _why(f"config.rate_hz: expected a positive number, got {got}")


def _resave_npz(source, tmp_path, edit):
    """``source``'s entries and meta, edited by ``edit(entries, meta)``, written as a new .npz."""
    with np.load(source, allow_pickle=False) as z:
        entries = {k: z[k] for k in z.files}
    meta = json.loads(str(entries.pop("meta")))
    edit(entries, meta)
    entries.setdefault("meta", np.array(json.dumps(meta)))
    path = tmp_path / "edited.npz"
    np.savez(path, **entries)
    return path


def _set(name, value):
    return lambda e, m: e.__setitem__(name, value)


@pytest.mark.parametrize(
    "edit, why",
    [
        (
            lambda e, m: m.update(format="gripmpc-forecaster/1"),
            _why(f"format: expected {FORMAT!r}, got 'gripmpc-forecaster/1'"),
        ),
        (lambda e, m: m.pop("format"), _why(f"format: expected {FORMAT!r}, got None")),
        (lambda e, m: m.update(extra=1), _why("meta: unexpected key(s) ['extra']")),
        (lambda e, m: m.update(train=["x"]), _why("train: expected a dict")),
        (lambda e, m: m.update(config=[6, 40]), _why("config: expected a dict")),
        (lambda e, m: m["config"].update(dropout=0.1), "config: expected keys"),
        (lambda e, m: m["config"].update(horizon="5"), _why("config.horizon: expected an int, got '5'")),
        (
            lambda e, m: m["config"].update(hidden_size=0),
            _why("config.hidden_size: expected an int >= 1, got 0"),
        ),
        (lambda e, m: m["config"].update(rate_hz=-120.0), _rate("-120.0")),
        (lambda e, m: m["config"].update(mass_input=1), _why("config.mass_input: expected a bool, got 1")),
        # weights of another architecture: every weight is checked against the config's shapes
        (lambda e, m: m["config"].update(hidden_size=9), "model/lstm.weight_ih_l0: expected shape (36, 6)"),
        (lambda e, m: m["config"].update(mass_input=True), "model/lstm.weight_ih_l0: expected shape (32, 7)"),
        (lambda e, m: m["config"].update(num_layers=3), "model/lstm.weight_ih_l2: missing"),
        (lambda e, m: m["config"].update(num_layers=1), "model/lstm.weight_ih_l1: unexpected entry"),
        (lambda e, m: e.pop("model/head.bias"), "model/head.bias: missing"),
        (_set("model/extra", np.zeros(1, np.float32)), "model/extra: unexpected entry"),
        (_set("other", np.zeros(1)), "other: unexpected entry"),
        (
            _set("model/head.bias", np.zeros(4, np.float32)),
            "model/head.bias: expected shape (5,) (from the c",
        ),
        (_set("model/head.bias", np.zeros(5)), "model/head.bias: expected a float32 array, got float64"),
        (_set("model/head.weight", np.full((5, 8), np.inf, np.float32)), "model/head.weight: non-finite"),
        (_set("model/lstm.bias_hh_l1", np.full(32, np.nan, np.float32)), "model/lstm.bias_hh_l1: non-finite"),
        (lambda e, m: e.pop("norm/mass_std"), "norm/mass_std (format 2 stores all six"),
        (_set("norm/mean", np.zeros(5)), _why("norm/mean: expected shape (6,), got (5,)")),
        (_set("norm/mean", np.zeros(6, np.float32)), _why("norm/mean: expected float64, got float32")),
        (_set("norm/std", np.full(6, np.nan)), _why("norm/std: non-finite values")),
        (_set("norm/grip_std", np.array(0.0)), _SD),
        (_set("norm/grip_std", np.array(-6.0)), _SD),
        (_set("norm/std", np.r_[1.0, 1.0, 0.0, 1.0, 1.0, 1.0]), _SD),  # one channel's std zero
        (_set("norm/mass_std", np.array(0.0)), _SD),
        (_set("norm/grip_mean", np.zeros(1)), _why("norm/grip_mean: expected shape (), got (1,)")),
        (_set("meta", np.array(3.0)), "meta: expected a JSON string, got a float64 array of shape ()"),
        (_set("meta", np.array("{not json")), "Expecting property name"),
        (_set("meta", np.array("[1]")), _why("meta: expected a JSON object, got list")),
    ],
)
def test_format_2_refusals_name_the_entry(saved, tmp_path, edit, why):
    path = _resave_npz(saved[0], tmp_path, edit)
    with pytest.raises(ValueError, match=why if isinstance(why, re.Pattern) else re.escape(why)) as info:
        load_checkpoint(path)
    assert str(info.value).startswith(f"{path}: not a usable gripmpc forecaster checkpoint: ")


def test_no_meta_entry(saved, tmp_path):
    path = tmp_path / "no_meta.npz"
    with np.load(saved[0]) as z:
        np.savez(path, **{k: z[k] for k in z.files if k != "meta"})
    assert "'meta (the JSON entry with format, config and train)'" in _expect_error(path)


class _Exploit:
    """Unpickling this would create a file (what a malicious checkpoint would do instead)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.mark.parametrize("entry", ["meta", "model/head.bias", "norm/mean"])
def test_a_pickled_object_array_is_refused_not_run(saved, tmp_path, entry):
    marker = tmp_path / "pwned"
    payload = np.array([_Exploit(marker)], dtype=object)
    path = _resave_npz(saved[0], tmp_path, _set(entry, payload))
    with zipfile.ZipFile(path) as z:  # the payload really is in the file, pickled
        assert b"system" in z.read(entry + ".npy")
    message = _expect_error(path, f"{entry}: Object arrays cannot be loaded when allow_pickle=False")
    assert "\n" not in message
    assert not marker.exists()


def test_zip_bomb_entries_are_refused_before_they_are_read(saved, tmp_path):
    """A few-kB compressed entry that would inflate to 40 MB, where the config implies 20 bytes: refused
    from the size the archive declares, before anything is decompressed (numpy would read it otherwise)."""
    bomb = tmp_path / "bomb.npz"
    with np.load(saved[0]) as z:
        entries = {k: z[k] for k in z.files}
    entries["model/head.bias"] = np.zeros(10_000_000, np.float32)
    np.savez_compressed(bomb, **entries)
    assert bomb.stat().st_size < 200_000
    _expect_error(bomb, "model/head.bias: 40000128 bytes, more than a (5,) array takes")
    entries["model/head.bias"] = np.zeros(5, np.float32)
    np.savez_compressed(bomb, **entries)  # compressed but of the right size: loads
    assert load_checkpoint(bomb).weights["head.bias"].shape == (5,)
    many = tmp_path / "many.npz"
    np.savez(many, **{f"x{i}": np.zeros(1) for i in range(1025)})
    _expect_error(many, "1025 entries: more than a forecaster's 1024 at most")
    big_meta = tmp_path / "big_meta.npz"
    np.savez(big_meta, meta=np.array("x" * (4 * 2**20 + 1)))  # 4 bytes per character
    assert re.search(r"meta: \d+ bytes, more than 16777216$", _expect_error(big_meta))


# -- format 1: the torch files, read with weights_only -------------------------------------------------------


def _resave_pt(source, tmp_path, edit):
    blob = torch.load(source, weights_only=True)
    edit(blob)
    path = tmp_path / "edited.pt"
    torch.save(blob, path)
    return path


@pytest.fixture
def saved_1(tmp_path):
    return save_format_1(tmp_path / "m1.pt", _model(), _norm(), {"test_pairs": [4, 5]})


@pytest.mark.parametrize(
    "edit, why",
    [
        (
            lambda b: b.update(format="gripmpc-forecaster/0"),
            _why(f"format: expected {FORMAT_1!r}, got 'gripmpc-forecaster/0'"),
        ),
        (lambda b: b.update(format=FORMAT), "format"),  # a format-2 tag inside a torch file
        (lambda b: b.pop("format"), "format"),
        (lambda b: b["config"].update(hidden_size=9), "model.lstm.weight_ih_l0: expected shape (36, 6)"),
        (lambda b: b["config"].update(num_layers=3), "model.lstm.weight_ih_l2: missing"),
        (lambda b: b["config"].update(dropout=0.1), "config"),
        (lambda b: b["config"].update(horizon="70"), "horizon"),
        (lambda b: b["model"].pop("head.bias"), "model.head.bias: missing"),
        (lambda b: b["model"].update(extra=torch.zeros(1)), "model.extra: unexpected"),
        (lambda b: b["model"].update(extra=[1.0]), _why("model.extra: expected a tensor, got list")),
        (lambda b: b["model"]["head.weight"].fill_(float("inf")), "model.head.weight: non-finite"),
        (lambda b: b["norm"].update(mean=torch.zeros(5, dtype=torch.float64)), "norm.mean"),
        (lambda b: b["norm"].update(std=torch.full((6,), float("nan"), dtype=torch.float64)), "norm.std"),
        (lambda b: b["norm"].update(grip_std=torch.tensor(0.0, dtype=torch.float64)), _SD),
        (lambda b: b["norm"]["std"].__setitem__(5, -1.5), _SD),  # one negative
        (lambda b: b["config"].update(rate_hz=0.0), _rate("0.0")),
        (lambda b: b["config"].update(rate_hz=float("nan")), _rate("nan")),
        (lambda b: b["config"].update(rate_hz="120"), _rate("'120'")),
        (lambda b: b.update(config=[6, 40]), _why("config: expected a dict")),
        (lambda b: b.update(norm=[0.0]), _why("norm: expected a dict")),
        (lambda b: b.update(train=["x"]), _why("train: expected a dict")),
        (lambda b: b["norm"].update(mean=[0.0] * 6), _why("norm.mean: expected a tensor, got list")),
        (lambda b: b["norm"].pop("grip_mean"), "grip_mean"),
    ],
)
def test_format_1_refusals_name_the_entry(saved_1, tmp_path, edit, why):
    path = _resave_pt(saved_1, tmp_path, edit)
    with pytest.raises(ValueError, match=why if isinstance(why, re.Pattern) else re.escape(why)) as info:
        load_checkpoint(path)
    assert str(path) in str(info.value)


def test_a_format_1_held_mass_model_needs_the_mass_normalisation(tmp_path):
    model = _model(mass_input=True)
    path = _resave_pt(
        save_format_1(tmp_path / "m.pt", model, _norm()), tmp_path, lambda b: b["norm"].pop("mass_std")
    )
    with pytest.raises(ValueError) as info:
        load_checkpoint(path)
    reason = "'norm.mass_mean/mass_std (the model reads the held mass)'"
    assert str(info.value) == f"{path}: not a usable gripmpc forecaster checkpoint: {reason}"


def test_format_1_not_a_dict_says_what_it_got(tmp_path):
    path = tmp_path / "list.pt"
    torch.save([1, 2, 3], path)
    with pytest.raises(ValueError, match=_why("expected a dict, got list")):
        load_checkpoint(path)


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_pickle_that_runs_code_is_rejected_not_run(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.pt"
    torch.save({"format": FORMAT_1, "payload": _Exploit(marker)}, path)
    with zipfile.ZipFile(path) as z:  # the payload really is in the file
        assert any(b"system" in z.read(n) for n in z.namelist() if n.endswith(".pkl"))
    _expect_error(path)
    assert not marker.exists()
    renamed = tmp_path / "evil.npz"  # torch's zip layout is recognised whatever the file is called
    renamed.write_bytes(path.read_bytes())
    assert "unsupported GLOBAL posix.system" in _expect_error(renamed)  # torch's refusal
    assert not marker.exists()
    raw = tmp_path / "evil_raw.pt"  # plain pickle (legacy torch format), too
    raw.write_bytes(pickle.dumps(_Exploit(marker)))
    _expect_error(raw)
    raw_npz = tmp_path / "evil_raw.npz"  # and refused by numpy without torch
    raw_npz.write_bytes(pickle.dumps(_Exploit(marker)))
    assert "expected an .npz archive" in _expect_error(raw_npz)
    assert not marker.exists()


def test_a_pickled_object_is_refused_with_one_short_line(tmp_path):
    """A format-1 file holding an object (here the Normalizer itself, not its tensors): torch's page-long
    refusal is cut to its informative line."""
    path = tmp_path / "object.pt"
    torch.save({"format": FORMAT_1, "norm": _norm()}, path)
    with pytest.raises(ValueError) as info:
        load_checkpoint(path)
    message = str(info.value)
    prefix = f"{path}: not a usable gripmpc forecaster checkpoint: "
    assert message.startswith(
        prefix + "refused to unpickle anything but tensors and builtins (weights_only): "
    )
    assert "WeightsUnpickler error" in message and "Normalizer" in message and "\n" not in message


def test_format_1_without_the_mass_input_loads_as_a_model_without_it(saved_1, tmp_path):
    def edit(blob):
        del blob["config"]["mass_input"], blob["norm"]["mass_mean"], blob["norm"]["mass_std"]
        blob.pop("train")
        blob["config"]["rate_hz"] = 0.5

    path = _resave_pt(saved_1, tmp_path, edit)
    ckpt = load_checkpoint(path)
    assert ckpt.config.mass_input is False and ckpt.config.rate_hz == 0.5
    assert ckpt.train == {} and ckpt.path == path
    assert (ckpt.norm.mass_mean, ckpt.norm.mass_std) == (0.0, 1.0)


def test_loading_format_2_imports_no_torch_and_format_1_does():
    code = (
        "import sys\n"
        "from gripmpc.models import load_checkpoint, load_forecaster\n"
        f"c = load_checkpoint({str(DEFAULT_CHECKPOINT)!r}); load_forecaster()\n"
        "print('torch' in sys.modules, c.config.hidden_size)\n"
        f"load_checkpoint({str(SHIPPED_FORMAT_1)!r})\n"
        "print('torch' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "40", "True"]


def test_error_text_is_one_line_cut_at_600_characters():
    from gripmpc.models.checkpoint import _short

    assert _short(ValueError("first line\n\n  second line  ")) == "first line second line"
    assert _short(KeyError()) == "KeyError"  # no text: the error's type
    assert _short(ValueError("x" * 600)) == "x" * 600
    assert _short(ValueError("x" * 601)) == "x" * 600 + " ..."


# -- saving -------------------------------------------------------------------------------------------------


def test_atomic_write_keeps_the_old_file_when_saving_fails(saved, monkeypatch):
    path, model = saved
    before = path.read_bytes()

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(OSError):
        save_checkpoint(path, model, _norm())
    assert path.read_bytes() == before
    assert [p.name for p in path.parent.iterdir()] == ["m.npz"]


def test_save_writes_format_2_only_under_npz(tmp_path):
    with pytest.raises(
        ValueError, match=re.escape(f"{tmp_path / 'm.pt'}: a checkpoint is written as {FORMAT}")
    ):
        save_checkpoint(tmp_path / "m.pt", _model(), _norm())
    assert not any(tmp_path.iterdir())


def test_metadata_must_be_plain(tmp_path):
    with pytest.raises(ValueError, match=r"train\.version"):
        save_checkpoint(tmp_path / "m.npz", GripLSTM(), _norm(), {"version": torch.__version__})
    assert not (tmp_path / "m.npz").exists()


def test_a_checkpoint_that_does_not_fit_its_config_is_not_written(tmp_path):
    ckpt = Checkpoint.from_module(_model(), _norm())
    ckpt.weights["head.bias"] = ckpt.weights["head.bias"][:4]
    with pytest.raises(ValueError, match=re.escape("model/head.bias: expected shape (5,)")):
        ckpt.save(tmp_path / "m.npz")
    assert not any(tmp_path.iterdir())


def test_saved_normalisation_is_float64_whatever_came_in(tmp_path):
    """The format stores float64 arrays: a float32 normaliser and a grip mean of 8.1 N survive exactly."""
    norm = Normalizer(
        mean=np.arange(6, dtype=np.float32),
        std=np.linspace(1, 2, 6, dtype=np.float32),
        grip_mean=8.1,
        grip_std=6.3,
    )
    path = save_checkpoint(tmp_path / "m.npz", GripLSTM(ForecasterConfig(hidden_size=4, horizon=3)), norm)
    with np.load(path) as z:
        assert all(z[f"norm/{k}"].dtype == np.float64 for k in ("mean", "std", "grip_mean", "grip_std"))
    ckpt = load_checkpoint(path)
    assert (ckpt.norm.grip_mean, ckpt.norm.grip_std) == (8.1, 6.3)
    np.testing.assert_array_equal(ckpt.norm.std, np.linspace(1, 2, 6, dtype=np.float32))


def test_save_creates_folders_writes_beside_the_target_with_the_usual_permissions(tmp_path, monkeypatch):
    """Atomic: the temp file lives in the destination folder (``m.npz.<random>.tmp``), is flushed to disk
    before the rename (which therefore cannot cross file systems); the result has mode 0o666 minus the umask,
    like any new file."""
    renamed, synced = [], []
    replace, fsync = os.replace, os.fsync

    def spy(src, dst):
        renamed.append((os.fspath(src), os.fspath(dst)))
        replace(src, dst)

    def fsync_spy(fd):
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        fsync(fd)

    monkeypatch.setattr(os, "replace", spy)
    monkeypatch.setattr(os, "fsync", fsync_spy)
    target = tmp_path / "a" / "b" / "m.npz"
    umask = os.umask(0o022)
    try:
        save_checkpoint(target, GripLSTM(ForecasterConfig(hidden_size=4, horizon=3)), _norm())
    finally:
        os.umask(umask)
    assert target.is_file() and len(renamed) == 1
    src, dst = renamed[0]
    assert dst == str(target) and synced == [src]
    assert os.path.dirname(src) == str(target.parent)
    assert os.path.basename(src).startswith("m.npz.") and src.endswith(".tmp")
    assert (target.stat().st_mode & 0o777) == 0o644


@pytest.mark.parametrize(
    ("train", "where"),
    [
        ({"a": [1, torch.zeros(1)]}, r"^train\.a\[1\]: Tensor is not a plain type"),
        ({"a": {"b": (1, {2: 3})}}, r"^train\.a\.b\[1\]: key 2 is not a str$"),
    ],
)
def test_metadata_errors_name_the_entry(tmp_path, train, where):
    with pytest.raises(ValueError, match=where):
        save_checkpoint(
            tmp_path / "m.npz", GripLSTM(ForecasterConfig(hidden_size=4, horizon=3)), _norm(), train
        )


def test_the_held_mass_normalisation_round_trips_exactly_as_float64(tmp_path):
    model = _model(num_layers=1, hidden_size=4, horizon=3, mass_input=True)
    norm = dc.replace(_norm(), mass_mean=1.2345678901234567, mass_std=0.4321098765432109)
    ckpt = load_checkpoint(save_checkpoint(tmp_path / "mass.npz", model, norm))
    assert ckpt.config.mass_input is True and ckpt.weights["lstm.weight_ih_l0"].shape == (16, 7)
    assert (ckpt.norm.mass_mean, ckpt.norm.mass_std) == (1.2345678901234567, 0.4321098765432109)
