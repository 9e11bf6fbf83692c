"""Streaming forecaster: O(1) updates agree with whole-window predictions; pure step; state; bad inputs; the
old float64 torch predict() as reference."""

import json

import numpy as np
import pytest
import torch
from models_fixtures import make_handover

from gripmpc.models import (
    DEFAULT_CHECKPOINT,
    Checkpoint,
    ForecasterConfig,
    GripForecaster,
    GripLSTM,
    Normalizer,
    load_forecaster,
    save_checkpoint,
)


@pytest.fixture(scope="module")
def checkpoint() -> Checkpoint:
    torch.manual_seed(3)
    model = GripLSTM()
    with torch.no_grad():
        for p in model.parameters():  # larger than the init so that every gate saturates sometimes
            p.mul_(4.0)
    norm = Normalizer(
        mean=np.array([0.0, 2.0, -0.5, 0.01, 0.0, 0.02]),
        std=np.array([0.1, 2.5, 0.8, 0.03, 0.02, 0.04]),
        grip_mean=9.0,
        grip_std=7.0,
    )
    return Checkpoint.from_module(model, norm)


@pytest.fixture(scope="module")
def forecaster(checkpoint) -> GripForecaster:
    return GripForecaster(checkpoint)


def torch_float64_predict(
    checkpoint: Checkpoint, window: np.ndarray, held_mass_kg: float = 0.8
) -> np.ndarray:
    """What predict() computed before it streamed in numpy: the whole window normalised, through a float64
    copy of the torch network, the grip de-normalised."""
    model, norm = checkpoint.module().double(), checkpoint.norm
    x = (window - norm.mean) / norm.std
    if checkpoint.config.mass_input:
        x = np.column_stack((x, np.full(len(x), (held_mass_kg - norm.mass_mean) / norm.mass_std)))
    with torch.no_grad():
        y = model(torch.from_numpy(x)[None])[0].numpy()
    return y * norm.grip_std + norm.grip_mean


@pytest.fixture(scope="module")
def window():
    h = make_handover(2, 3)
    return h.tared_wrench[h.zero_index - 150 : h.zero_index + 1]  # 151 samples, t_o = -1250 ms .. t_e = 0


def test_streaming_equals_whole_window(forecaster, window):
    forecaster.reset()
    for k, w in enumerate(window):
        streamed = forecaster.update(w)
        if k in (0, 30, len(window) - 1):
            whole = forecaster.predict(window[: k + 1])
            np.testing.assert_array_equal(streamed, whole)  # the same numpy steps: bit for bit
    assert streamed.shape == (70,) and np.ptp(streamed) > 1.0  # a real forecast, not a constant


def test_predict_matches_the_old_float64_torch_predict(forecaster, checkpoint, window):
    """predict() in numpy = the float64 torch network on the normalised window, to 1e-12 relative (the folded
    normalisation and the tanh form of the sigmoid round differently, nothing more)."""
    for k in (1, 31, len(window)):
        expected = torch_float64_predict(checkpoint, window[:k])
        np.testing.assert_allclose(forecaster.predict(window[:k]), expected, rtol=1e-12, atol=0)
    assert np.ptp(expected) > 1.0


def test_predict_matches_the_float32_network_with_the_normalisation(forecaster, checkpoint, window):
    """predict() = GripLSTM(normalised window) * grip_std + grip_mean, computed here by hand in float32."""
    model = checkpoint.module()
    x = torch.from_numpy(((window - forecaster.norm.mean) / forecaster.norm.std).astype(np.float32))
    with torch.no_grad():
        expected = model(x[None])[0].numpy() * 7.0 + 9.0
    np.testing.assert_allclose(forecaster.predict(window), expected, rtol=0, atol=2e-3)


def test_state_layout_is_torch_h_then_c(forecaster, checkpoint, window):
    forecaster.reset()
    for w in window[:20]:
        forecaster.update(w)
    x = torch.from_numpy((window[:20] - forecaster.norm.mean) / forecaster.norm.std)
    model = checkpoint.module().double()
    with torch.no_grad():
        _, (h, c) = model.lstm(x[None])
    expected = np.concatenate([h.numpy().ravel(), c.numpy().ravel()])  # [h_0, h_1, c_0, c_1]
    assert forecaster.state_size == 2 * 2 * 40 == forecaster.state.size
    np.testing.assert_allclose(forecaster.state, expected, rtol=0, atol=1e-10)


def test_step_is_pure_and_update_uses_it(forecaster, window):
    forecaster.reset()
    s0 = forecaster.initial_state()
    assert s0.shape == (160,) and not s0.any()
    s1, f1 = forecaster.step(s0, window[0])
    s1b, f1b = forecaster.step(s0, window[0])
    np.testing.assert_array_equal(s1, s1b)
    np.testing.assert_array_equal(f1, f1b)
    assert not forecaster.state.any() and not s0.any()  # neither the forecaster nor the argument changed
    np.testing.assert_array_equal(forecaster.update(window[0]), f1)
    np.testing.assert_array_equal(forecaster.state, s1)
    forecaster.set_state(s0)
    np.testing.assert_array_equal(forecaster.update(window[0]), f1)


def test_reset_forgets(forecaster, window):
    forecaster.reset()
    first = forecaster.update(window[-1])
    forecaster.update(window[0])
    forecaster.reset()
    np.testing.assert_array_equal(forecaster.update(window[-1]), first)


def test_properties_for_the_drake_system(forecaster):
    assert (forecaster.horizon, forecaster.hidden_size, forecaster.num_layers, forecaster.rate_hz) == (
        70,
        40,
        2,
        120.0,
    )


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((1, 6)), np.zeros(7), [1.0, 2.0]])
def test_bad_wrench_shape(forecaster, bad):
    with pytest.raises(ValueError, match="wrench"):
        forecaster.update(bad)
    with pytest.raises(ValueError, match="wrench"):
        forecaster.step(forecaster.initial_state(), bad)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_wrench_leaves_the_state_unchanged(forecaster, window, value):
    forecaster.reset()
    forecaster.update(window[0])
    before = forecaster.state
    bad = window[1].copy()
    bad[2] = value
    with pytest.raises(ValueError, match="wrench"):
        forecaster.update(bad)
    np.testing.assert_array_equal(forecaster.state, before)


@pytest.mark.parametrize("bad", [np.zeros(159), np.full(160, np.nan), np.zeros((2, 80))])
def test_bad_state(forecaster, bad):
    with pytest.raises(ValueError, match="state"):
        forecaster.step(bad, np.zeros(6))
    with pytest.raises(ValueError, match="state"):
        forecaster.set_state(bad)


@pytest.mark.parametrize("bad", [np.zeros((0, 6)), np.zeros((10, 5)), np.zeros(6), np.full((3, 6), np.nan)])
def test_bad_window(forecaster, bad):
    with pytest.raises(ValueError, match="window"):
        forecaster.predict(bad)


def test_predict_takes_torch_tensors(forecaster, window):
    np.testing.assert_array_equal(forecaster.predict(torch.from_numpy(window)), forecaster.predict(window))


def test_load_forecaster_from_a_file(tmp_path, window):
    torch.manual_seed(0)
    model = GripLSTM(ForecasterConfig(hidden_size=12, num_layers=3, horizon=10))
    norm = Normalizer(mean=np.zeros(6), std=np.ones(6), grip_mean=1.0, grip_std=2.0)
    f = load_forecaster(save_checkpoint(tmp_path / "f.npz", model, norm, {"test_pairs": [9]}))
    assert (f.hidden_size, f.num_layers, f.horizon, f.state_size) == (12, 3, 10, 72)
    assert f.info["test_pairs"] == [9]
    f.reset()
    for w in window[:-1]:
        f.update(w)
    np.testing.assert_array_equal(f.update(window[-1]), f.predict(window))
    ckpt = Checkpoint.from_module(model, norm)
    np.testing.assert_allclose(f.predict(window), torch_float64_predict(ckpt, window), rtol=1e-12, atol=0)


def test_load_forecaster_missing_file_names_it(tmp_path):
    with pytest.raises(ValueError, match="missing.npz"):
        load_forecaster(tmp_path / "missing.npz")


def test_shipped_default_checkpoint_is_the_documented_model_and_forecasts_like_plain_torch():
    """The shipped file is the model card's recipe (2 layers x 40 units, horizon 70 at 120 Hz, the held mass
    as a 7th input; the extended recipe on pairs 1-11), and the loaded forecaster gives what a plain
    ``torch.nn.LSTM`` + ``Linear`` built from the file's raw arrays gives, with the stored normalisation
    (wrench, grip and mass) applied by hand."""
    assert DEFAULT_CHECKPOINT.is_file(), f"{DEFAULT_CHECKPOINT} is not shipped"
    assert DEFAULT_CHECKPOINT.stat().st_size < 1_000_000
    with np.load(DEFAULT_CHECKPOINT, allow_pickle=False) as z:
        entries = {k: z[k] for k in z.files}
    blob = json.loads(str(entries["meta"]))
    recipe = {
        "input_size": 6,
        "hidden_size": 40,
        "num_layers": 2,
        "horizon": 70,
        "rate_hz": 120.0,
        "mass_input": True,
    }
    assert blob["config"] == recipe
    train = blob["train"]
    assert (train["test_pairs"], train["train_pairs"], train["seed"]) == ([12, 13], list(range(1, 12)), 0)
    assert {
        k: train["train_config"][k] for k in ("epochs", "batch_size", "lr", "hidden_size", "num_layers")
    } == {
        "epochs": 40,
        "batch_size": 30,
        "lr": 2e-3,
        "hidden_size": 40,
        "num_layers": 2,
    }
    f = load_forecaster()
    assert f.config == ForecasterConfig(**recipe)

    lstm = torch.nn.LSTM(7, 40, num_layers=2, batch_first=True, dtype=torch.float64)
    head = torch.nn.Linear(40, 70, dtype=torch.float64)
    weights = {
        k.removeprefix("model/"): torch.from_numpy(v) for k, v in entries.items() if k.startswith("model/")
    }
    lstm.load_state_dict({k.removeprefix("lstm."): v for k, v in weights.items() if k.startswith("lstm.")})
    head.load_state_dict({"weight": weights["head.weight"], "bias": weights["head.bias"]})
    norm = {k.removeprefix("norm/"): v for k, v in entries.items() if k.startswith("norm/")}
    h = make_handover(1, 0)
    window = h.tared_wrench[h.zero_index - 150 : h.zero_index - 29]  # t_o = -1250 ms .. t_e = -250 ms
    mass = np.full((len(window), 1), (1.2 - norm["mass_mean"]) / norm["mass_std"])  # a 1.2 kg object
    with torch.no_grad():
        out, _ = lstm(torch.from_numpy(np.hstack([(window - norm["mean"]) / norm["std"], mass]))[None])
        expected = head(out[0, -1]).numpy() * norm["grip_std"] + norm["grip_mean"]
    forecast = f.predict(window, held_mass_kg=1.2)
    np.testing.assert_allclose(forecast, expected, rtol=0, atol=1e-6)
    assert np.ptp(expected) > 1.0  # a real forecast, not a constant: the comparison can fail


def test_shipped_forecaster_on_the_real_sample():
    """The shipped model, trained on synthetic data only, on the one real Handovers@RPL recording."""
    from pathlib import Path

    from gripmpc.data import load_handovers

    sample = Path(__file__).parents[1] / "fixtures" / "handovers_rpl_sample" / "handover_sample"
    h = load_handovers(sample).handovers[0]
    z, w = h.zero_index, h.tared_wrench
    f = load_forecaster()
    f.reset()
    for x in w[z - 150 : z + 1]:  # stream t_o = -1250 ms .. t_e = 0
        streamed = f.update(x)
    np.testing.assert_allclose(streamed, f.predict(w[z - 150 : z + 1]), rtol=0, atol=1e-5)
    actual = h.grip_giver[z : z + 70]
    assert np.sqrt(np.mean((streamed - actual) ** 2)) < 2.5  # measured 0.88 N; untrained weights: 5.2 N
    # release (first step < 1 N) within 100 ms of the recorded one (measured: 42 ms)
    assert abs(int(np.argmax(streamed < 1.0)) - int(np.argmax(actual < 1.0))) <= 12
