"""Checkpoints: round trip, atomic write, and a ValueError naming the file for every unusable file."""

import os
import pickle
import re
import zipfile

import numpy as np
import pytest
import torch

from gripmpc.models import FORMAT, ForecasterConfig, GripLSTM, Normalizer, load_checkpoint, save_checkpoint


def _norm():
    return Normalizer(mean=np.arange(6.0), std=np.linspace(1, 2, 6), grip_mean=8.0, grip_std=6.0)


@pytest.fixture
def saved(tmp_path):
    torch.manual_seed(1)
    model = GripLSTM(ForecasterConfig(hidden_size=8, num_layers=2, horizon=5))
    path = save_checkpoint(tmp_path / "m.pt", model, _norm(), {"test_pairs": [4, 5], "command": "x"})
    return path, model


def test_round_trip(saved):
    path, model = saved
    ckpt = load_checkpoint(path)
    assert ckpt.model.config == model.config  # architecture from the file, not from defaults
    for k, v in model.state_dict().items():
        torch.testing.assert_close(ckpt.model.state_dict()[k], v, rtol=0, atol=0)
    np.testing.assert_array_equal(ckpt.norm.mean, np.arange(6.0))
    assert ckpt.norm.grip_std == 6.0 and ckpt.train["test_pairs"] == [4, 5]
    assert not ckpt.model.training
    assert [p.name for p in path.parent.iterdir()] == ["m.pt"]  # no temp file left behind


def test_loads_with_weights_only(saved):
    blob = torch.load(saved[0], weights_only=True)  # raises if anything but tensors and builtins is inside
    assert blob["format"] == FORMAT


def _expect_error(path):
    with pytest.raises(ValueError, match=str(path)):
        load_checkpoint(path)


def test_missing_file(tmp_path):
    _expect_error(tmp_path / "nope.pt")


def test_truncated(saved, tmp_path):
    data = saved[0].read_bytes()
    bad = tmp_path / "truncated.pt"
    bad.write_bytes(data[: len(data) // 2])
    _expect_error(bad)


def test_corrupted(saved, tmp_path):
    data = bytearray(saved[0].read_bytes())
    for i in range(200, len(data), 97):  # flip bytes all over the zip, data and directory alike
        data[i] ^= 0xFF
    bad = tmp_path / "corrupted.pt"
    bad.write_bytes(bytes(data))
    _expect_error(bad)


def test_not_a_checkpoint(tmp_path):
    bad = tmp_path / "text.pt"
    bad.write_text("hello")
    _expect_error(bad)
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    _expect_error(empty)


def _why(reason: str) -> str:
    """Regex for the loader's message ending in exactly ``reason``."""
    return "checkpoint: " + re.escape(reason) + "$"


_SD = _why("norm: standard deviations must be > 0")


def _rate(got: str) -> str:
    return _why(f"config.rate_hz: expected a positive number, got {got}")


def _resave(saved, tmp_path, edit):
    blob = torch.load(saved[0], weights_only=True)
    edit(blob)
    path = tmp_path / "edited.pt"
    torch.save(blob, path)
    return path


@pytest.mark.parametrize(
    "edit, why",
    [
        (lambda b: b.update(format="gripmpc-forecaster/0"), "format"),
        (lambda b: b.pop("format"), "format"),
        (lambda b: b["config"].update(hidden_size=9), "size mismatch"),  # weights of another architecture
        (lambda b: b["config"].update(num_layers=3), "Missing key"),
        (lambda b: b["config"].update(dropout=0.1), "config"),
        (lambda b: b["config"].update(horizon="70"), "horizon"),
        (lambda b: b["model"].pop("head.bias"), "Missing key"),
        (lambda b: b["model"].update(extra=torch.zeros(1)), "Unexpected key"),
        (lambda b: b["norm"].update(mean=torch.zeros(5, dtype=torch.float64)), "norm.mean"),
        (lambda b: b["norm"].update(std=torch.full((6,), float("nan"), dtype=torch.float64)), "norm.std"),
        (lambda b: b["norm"].update(grip_std=torch.tensor(0.0, dtype=torch.float64)), "standard deviation"),
        # The reason after the file name, whole (the loader's message is what a user reads).
        (lambda b: b["norm"].update(grip_std=torch.tensor(-6.0, dtype=torch.float64)), _SD),
        (lambda b: b["norm"]["std"].__setitem__(2, 0.0), _SD),  # one channel's std zero
        (lambda b: b["norm"]["std"].__setitem__(5, -1.5), _SD),  # one negative
        (lambda b: b["config"].update(rate_hz=0.0), _rate("0.0")),
        (lambda b: b["config"].update(rate_hz=-120.0), _rate("-120.0")),
        (lambda b: b["config"].update(rate_hz=float("nan")), _rate("nan")),
        (lambda b: b["config"].update(rate_hz="120"), _rate("'120'")),
        (
            lambda b: b.update(format="gripmpc-forecaster/0"),
            _why("format: expected 'gripmpc-forecaster/1', got 'gripmpc-forecaster/0'"),
        ),
        (lambda b: b.update(config=[6, 40]), _why("config: expected a dict")),
        (lambda b: b.update(norm=[0.0]), _why("norm: expected a dict")),
        (lambda b: b.update(train=["x"]), _why("train: expected a dict")),
        (lambda b: b["norm"].update(mean=[0.0] * 6), _why("norm.mean: expected a tensor, got list")),
        (lambda b: b["norm"].pop("grip_mean"), "grip_mean"),
        (lambda b: b["model"]["head.weight"].fill_(float("inf")), "non-finite"),
    ],
)
def test_mismatched_contents(saved, tmp_path, edit, why):
    path = _resave(saved, tmp_path, edit)
    with pytest.raises(ValueError, match=why) as info:
        load_checkpoint(path)
    assert str(path) in str(info.value)


def test_not_a_dict(tmp_path):
    path = tmp_path / "list.pt"
    torch.save([1, 2, 3], path)
    _expect_error(path)


class _Exploit:
    """Unpickling this would create a file (what a malicious checkpoint would do instead)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_pickle_that_runs_code_is_rejected_not_run(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.pt"
    torch.save({"format": FORMAT, "payload": _Exploit(marker)}, path)
    with zipfile.ZipFile(path) as z:  # the payload really is in the file
        assert any(b"system" in z.read(n) for n in z.namelist() if n.endswith(".pkl"))
    _expect_error(path)
    assert not marker.exists()
    raw = tmp_path / "evil_raw.pt"  # plain pickle (legacy torch format), too
    raw.write_bytes(pickle.dumps(_Exploit(marker)))
    _expect_error(raw)
    assert not marker.exists()


def test_atomic_write_keeps_the_old_file_when_saving_fails(saved, monkeypatch):
    path, model = saved
    before = path.read_bytes()

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", boom)
    with pytest.raises(OSError):
        save_checkpoint(path, model, _norm())
    assert path.read_bytes() == before
    assert [p.name for p in path.parent.iterdir()] == ["m.pt"]


def test_metadata_must_be_plain(tmp_path):
    with pytest.raises(ValueError, match=r"train\.version"):
        save_checkpoint(tmp_path / "m.pt", GripLSTM(), _norm(), {"version": torch.__version__})
    assert not (tmp_path / "m.pt").exists()


def test_not_a_dict_says_what_it_got(tmp_path):
    path = tmp_path / "list.pt"
    torch.save([1, 2, 3], path)
    with pytest.raises(ValueError, match=_why("expected a dict, got list")):
        load_checkpoint(path)


def test_a_pickled_object_is_refused_with_one_short_line(tmp_path):
    """A checkpoint holding an object (here the Normalizer itself, not its tensors): torch's page-long
    refusal is cut to its informative line."""
    path = tmp_path / "object.pt"
    torch.save({"format": FORMAT, "norm": _norm()}, path)
    with pytest.raises(ValueError) as info:
        load_checkpoint(path)
    message = str(info.value)
    prefix = f"{path}: not a usable gripmpc forecaster checkpoint: "
    assert message.startswith(
        prefix + "refused to unpickle anything but tensors and builtins (weights_only): "
    )
    assert "WeightsUnpickler error" in message and "Normalizer" in message and "\n" not in message


def test_error_text_is_one_line_cut_at_600_characters():
    from gripmpc.models.checkpoint import _short

    assert _short(ValueError("first line\n\n  second line  ")) == "first line second line"
    assert _short(KeyError()) == "KeyError"  # no text: the error's type
    assert _short(ValueError("x" * 600)) == "x" * 600
    assert _short(ValueError("x" * 601)) == "x" * 600 + " ..."


def test_optional_train_metadata_positive_rates_and_small_stds_load(saved, tmp_path):
    """What the checks must let through: no train entry, any rate > 0, a grip std below 1 N, the path."""

    def edit(blob):
        blob.pop("train")
        blob["config"]["rate_hz"] = 0.5
        blob["norm"]["grip_std"] = torch.tensor(0.25, dtype=torch.float64)
        blob["norm"]["std"][0] = 0.01

    path = _resave(saved, tmp_path, edit)
    ckpt = load_checkpoint(path)
    assert ckpt.train == {} and ckpt.model.config.rate_hz == 0.5 and ckpt.path == path
    assert ckpt.norm.grip_std == 0.25 and ckpt.norm.std[0] == 0.01


def test_saved_normalisation_is_float64_whatever_came_in(tmp_path):
    """The format stores float64 tensors: a float32 normaliser and a grip mean of 8.1 N survive exactly."""
    norm = Normalizer(
        mean=np.arange(6, dtype=np.float32),
        std=np.linspace(1, 2, 6, dtype=np.float32),
        grip_mean=8.1,
        grip_std=6.3,
    )
    path = save_checkpoint(tmp_path / "m.pt", GripLSTM(ForecasterConfig(hidden_size=4, horizon=3)), norm)
    blob = torch.load(path, weights_only=True)
    assert all(blob["norm"][k].dtype == torch.float64 for k in ("mean", "std", "grip_mean", "grip_std"))
    ckpt = load_checkpoint(path)
    assert (ckpt.norm.grip_mean, ckpt.norm.grip_std) == (8.1, 6.3)
    np.testing.assert_array_equal(ckpt.norm.std, np.linspace(1, 2, 6, dtype=np.float32))


def test_save_creates_folders_writes_beside_the_target_with_the_usual_permissions(tmp_path, monkeypatch):
    """Atomic: the temp file lives in the destination folder (``m.pt.<random>.tmp``), so the rename cannot
    cross file systems; the result has mode 0o666 minus the umask, like any new file."""
    renamed = []
    replace = os.replace

    def spy(src, dst):
        renamed.append((os.fspath(src), os.fspath(dst)))
        replace(src, dst)

    monkeypatch.setattr(os, "replace", spy)
    target = tmp_path / "a" / "b" / "m.pt"
    umask = os.umask(0o022)
    try:
        save_checkpoint(target, GripLSTM(ForecasterConfig(hidden_size=4, horizon=3)), _norm())
    finally:
        os.umask(umask)
    assert target.is_file() and len(renamed) == 1
    src, dst = renamed[0]
    assert dst == str(target)
    assert os.path.dirname(src) == str(target.parent)
    assert os.path.basename(src).startswith("m.pt.") and src.endswith(".tmp")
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
            tmp_path / "m.pt", GripLSTM(ForecasterConfig(hidden_size=4, horizon=3)), _norm(), train
        )


def _mass_model_saved(tmp_path, mass_mean=1.2345678901234567, mass_std=0.4321098765432109):
    """A model that reads the held mass, saved with a held-mass normalisation that float32 cannot hold."""
    torch.manual_seed(2)
    model = GripLSTM(ForecasterConfig(hidden_size=4, num_layers=1, horizon=3, mass_input=True))
    norm = Normalizer(
        mean=np.arange(6.0),
        std=np.ones(6),
        grip_mean=8.0,
        grip_std=6.0,
        mass_mean=mass_mean,
        mass_std=mass_std,
    )
    return save_checkpoint(tmp_path / "mass.pt", model, norm), model


def test_the_held_mass_normalisation_round_trips_exactly_as_float64(tmp_path):
    path, model = _mass_model_saved(tmp_path)
    blob = torch.load(path, weights_only=True)
    assert blob["norm"]["mass_mean"].dtype == blob["norm"]["mass_std"].dtype == torch.float64
    ckpt = load_checkpoint(path)
    assert ckpt.model.config.mass_input is True
    assert (ckpt.norm.mass_mean, ckpt.norm.mass_std) == (1.2345678901234567, 0.4321098765432109)


@pytest.mark.parametrize(
    "edit, reason",
    [
        (lambda b: b["config"].update(mass_input="yes"), "config.mass_input: expected a bool, got 'yes'"),
        (lambda b: b["config"].update(mass_input=1), "config.mass_input: expected a bool, got 1"),
        (lambda b: b["norm"].pop("mass_std"), "'norm.mass_mean/mass_std (the model reads the held mass)'"),
        (
            lambda b: b["norm"].update(mass_std=torch.tensor(0.0, dtype=torch.float64)),
            "norm: standard deviations must be > 0",
        ),
    ],
    ids=["mass_input-str", "mass_input-int", "no-mass-std", "mass-std-zero"],
)
def test_a_held_mass_model_s_refusals_name_the_field(tmp_path, edit, reason):
    """The whole message: file, then the reason (KeyError's text is quoted by Python)."""
    path = _resave((_mass_model_saved(tmp_path)[0],), tmp_path, edit)
    with pytest.raises(ValueError) as info:
        load_checkpoint(path)
    assert str(info.value) == f"{path}: not a usable gripmpc forecaster checkpoint: {reason}"
