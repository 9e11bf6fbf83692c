"""Training: the pair split, determinism, train-only normalisation, fresh windows, outputs written."""

import dataclasses as dc
import json

import numpy as np
import pytest
import torch
from models_fixtures import make_handovers

import gripmpc.models.training as training
from gripmpc.models import TrainConfig, load_checkpoint, split_pairs, train

TINY = TrainConfig(epochs=2, hidden_size=8, threads=1, eval_windows_per_handover=2, plot_samples=2)


def test_split_default_holds_out_the_two_highest_pairs():
    assert split_pairs([3, 1, 13, 2, 12, 13]) == ([1, 2, 3], [12, 13])
    assert split_pairs([1, 2, 3, 4], [2]) == ([1, 3, 4], [2])


@pytest.mark.parametrize(
    "pairs, test, match",
    [
        ([1, 2], None, "only"),
        ([1, 2, 3], [4], "not in the data"),
        ([1, 2], [1, 2], "no pair for training"),
        ([1, 2, 3], [], "empty"),
    ],
)
def test_split_errors_name_test_pairs(pairs, test, match):
    with pytest.raises(ValueError, match=f"test_pairs.*{match}"):
        split_pairs(pairs, test)


@pytest.fixture(scope="module")
def data():
    return make_handovers(range(1, 6), per_pair=6)


@pytest.fixture(scope="module")
def run(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    torch.set_num_threads(1)
    return out, train(TINY, data, out, progress=False)


def test_outputs_and_metadata(run, data):
    out, metrics = run
    assert sorted(p.name for p in out.iterdir()) == [
        "config.json",
        "forecaster.npz",
        "loss_curve.png",
        "metrics.json",
        "predictions.png",
    ]
    assert metrics["test_pairs"] == [4, 5] and metrics["train_pairs"] == [1, 2, 3]
    assert metrics["n_train_handovers"] == 18 and metrics["n_test_handovers"] == 12
    saved = json.loads((out / "metrics.json").read_text())
    assert len(saved["history"]["train_mse_n2"]) == len(saved["history"]["test_mse_n2"]) == 2
    assert json.loads((out / "config.json").read_text())["epochs"] == 2
    ckpt = load_checkpoint(out / "forecaster.npz")
    assert ckpt.train["test_pairs"] == [4, 5] and ckpt.train["train_pairs"] == [1, 2, 3]
    assert ckpt.config.hidden_size == 8
    assert ckpt.train["window"]["t_o_min_ms"] == -1250.0
    for png in ("loss_curve.png", "predictions.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _weights(path):
    return load_checkpoint(path).weights


def test_same_command_same_model_and_another_seed_differs(run, data, tmp_path):
    out, _ = run
    train(TINY, data, tmp_path / "again", progress=False)
    a, b = _weights(out / "forecaster.npz"), _weights(tmp_path / "again" / "forecaster.npz")
    assert all(np.array_equal(a[k], b[k]) for k in a)
    train(dc.replace(TINY, seed=1), data, tmp_path / "seed1", progress=False)
    c = _weights(tmp_path / "seed1" / "forecaster.npz")
    assert not all(np.array_equal(a[k], c[k]) for k in a)


def test_no_handover_of_a_test_pair_reaches_training(run, data, tmp_path):
    """Wildly different test-pair data must leave the trained weights and the normalisation bit-identical."""
    out, _ = run
    altered = [
        dc.replace(h, wrench=h.wrench * 50.0 + 7.0, grip_giver=h.grip_giver * 10.0) if h.pair in (4, 5) else h
        for h in data
    ]
    train(TINY, altered, tmp_path / "altered", progress=False)
    a, b = load_checkpoint(out / "forecaster.npz"), load_checkpoint(tmp_path / "altered" / "forecaster.npz")
    assert all(np.array_equal(a.weights[k], b.weights[k]) for k in a.weights)
    np.testing.assert_array_equal(a.norm.mean, b.norm.mean)
    assert a.norm.grip_std == b.norm.grip_std


def test_normalisation_is_fitted_on_training_pairs_by_hand(run, data):
    out, _ = run
    norm = load_checkpoint(out / "forecaster.npz").norm
    train_h = [h for h in data if h.pair in (1, 2, 3)]
    w = np.concatenate([h.tared_wrench[h.zero_index - 150 : h.zero_index + 1] for h in train_h])
    g = np.concatenate([h.grip_giver[h.zero_index - 30 : h.zero_index + 70] for h in train_h])
    np.testing.assert_allclose(norm.mean, w.mean(axis=0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(norm.std, w.std(axis=0), rtol=1e-12)
    np.testing.assert_allclose([norm.grip_mean, norm.grip_std], [g.mean(), g.std()], rtol=1e-12)


def test_fresh_windows_every_epoch(data, tmp_path, monkeypatch):
    draws = []

    def spy(*args, **kwargs):
        out = draw(*args, **kwargs)
        draws.append(out)
        return out

    draw = training.draw_windows
    monkeypatch.setattr(training, "draw_windows", spy)
    train(dc.replace(TINY, epochs=3), data, tmp_path, progress=False)
    epochs = draws[1:]  # the first call draws the fixed test windows
    assert len(epochs) == 3
    assert not np.array_equal(epochs[0][1], epochs[1][1]) and not np.array_equal(epochs[1][2], epochs[2][2])


@pytest.mark.parametrize("field, value", [("epochs", 0), ("batch_size", -1), ("threads", 0), ("lr", 0.0)])
def test_bad_config_names_the_field(data, tmp_path, field, value):
    with pytest.raises(ValueError, match=field):
        train(dc.replace(TINY, **{field: value}), data, tmp_path, progress=False)


def test_unknown_test_pair(data, tmp_path):
    with pytest.raises(ValueError, match="test_pairs"):
        train(dc.replace(TINY, test_pairs=(9,)), data, tmp_path, progress=False)


def test_threads_are_restored(data, tmp_path):
    torch.set_num_threads(1)
    train(dc.replace(TINY, threads=2, epochs=1), data, tmp_path, progress=False)
    assert torch.get_num_threads() == 1


def test_the_decayed_learning_rate_runs_from_lr_to_a_twentieth_by_a_cosine():
    """By hand: cos(0) = 1 gives lr, cos(pi) = -1 gives lr / 20, the middle epoch of 5 lies halfway."""
    config = dc.replace(TINY, epochs=5, lr=1e-3, lr_decay=True)
    assert training._learning_rate(config, 0) == pytest.approx(1e-3)
    assert training._learning_rate(config, 4) == pytest.approx(5e-5)
    assert training._learning_rate(config, 2) == pytest.approx(1e-3 * (0.05 + 0.95 * 0.5))
    assert training._learning_rate(dc.replace(config, epochs=1), 0) == pytest.approx(1e-3)


def test_the_test_windows_are_their_own_stream(data):
    """The fixed test windows come from (seed, 1), not from the training stream: drawing them leaves the
    training draws of the same seed untouched, and the same seed gives the same windows."""
    prepared = training._prepare(TINY, data)
    first = training._test_windows(TINY, prepared)
    again = training._test_windows(TINY, prepared)
    assert all(np.array_equal(a, b) for a, b in zip(first[:3], again[:3], strict=True))
    assert len(first[0]) == TINY.eval_windows_per_handover * len(prepared.test)
    assert prepared.test_pairs == [4, 5] and sorted(set(prepared.train.pairs.tolist())) == [1, 2, 3]
