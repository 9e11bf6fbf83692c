"""Checkpoints: round trip, atomic write, and a ValueError naming the file for every unusable file."""

import os
import pickle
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
        (lambda b: b["norm"].update(grip_std=torch.tensor(-6.0, dtype=torch.float64)), "standard deviation"),
        (lambda b: b["norm"]["std"].__setitem__(2, 0.0), "standard deviation"),  # one channel's std zero
        (lambda b: b["norm"]["std"].__setitem__(5, -1.5), "standard deviation"),  # one negative
        (lambda b: b["config"].update(rate_hz=0.0), "rate_hz"),
        (lambda b: b["config"].update(rate_hz=-120.0), "rate_hz"),
        (lambda b: b["config"].update(rate_hz=float("nan")), "rate_hz"),
        (lambda b: b["config"].update(rate_hz="120"), "rate_hz"),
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
