"""Baselines (fitted on training pairs only) and the evaluation: JSON keys, RMSE and release times by hand."""

import dataclasses as dc
import json

import numpy as np
import pytest
import torch
from models_fixtures import make_handovers

from gripmpc.models import (
    ConstantBaseline,
    LoadShareBaseline,
    TrainConfig,
    evaluate,
    format_evaluation,
    load_forecaster,
    train,
    window_bounds,
)
from gripmpc.models.evaluation import release_steps, score
from gripmpc.models.windows import cut_segments, draw_windows

BOUNDS = window_bounds(TrainConfig())


def test_loadshare_recovers_a_linear_law_and_reads_the_actual_future_fy():
    hs = [dc.replace(h, grip_giver=20.0 - 2.5 * h.tared_wrench[:, 1]) for h in make_handovers(range(1, 3), 3)]
    seg = cut_segments(hs, BOUNDS)
    base = LoadShareBaseline().fit(seg)
    assert base.a == pytest.approx(20.0, abs=1e-9) and base.b == pytest.approx(2.5, abs=1e-9)
    index, e = np.array([0, 4]), np.array([-30, -3])
    pred = base.predict_windows(seg, index, e, np.array([-100, -60]))
    for row, i, end in zip(pred, index, e, strict=True):
        h = hs[i]
        fy = h.tared_wrench[h.zero_index + end : h.zero_index + end + 70, 1]
        np.testing.assert_allclose(row, np.maximum(0.0, 20.0 - 2.5 * fy), atol=1e-9)
    assert base.predict_load(np.array([100.0])) == 0.0  # clamped: no negative grip


def test_constant_is_the_mean_training_trajectory(handovers):
    seg = cut_segments(handovers, BOUNDS)
    base = ConstantBaseline(aligned=True).fit(seg)
    for end in (-30, -11, 0):
        by_hand = np.mean(
            [h.grip_giver[h.zero_index + end : h.zero_index + end + 70] for h in handovers], axis=0
        )
        np.testing.assert_allclose(
            base.predict_windows(seg, np.array([3]), np.array([end]), np.array([-90]))[0], by_hand, atol=1e-12
        )
    plain = ConstantBaseline().fit(seg)  # the default: one trajectory for every window end
    by_hand = np.mean(
        [h.grip_giver[h.zero_index + e : h.zero_index + e + 70] for h in handovers for e in range(-30, 1)],
        axis=0,
    )
    for end in (-30, 0):
        np.testing.assert_allclose(
            plain.predict_windows(seg, np.array([0]), np.array([end]), np.array([-90]))[0],
            by_hand,
            atol=1e-12,
        )


def test_baselines_need_fit_and_data(handovers):
    seg = cut_segments(handovers, BOUNDS)
    with pytest.raises(ValueError, match="fit"):
        LoadShareBaseline().predict_windows(seg, np.array([0]), np.array([0]), np.array([-40]))
    with pytest.raises(ValueError, match="no training"):
        ConstantBaseline().fit(seg.select(np.zeros(len(seg), bool)))


def test_score_by_hand():
    actual = np.array([[10.0, 5.0, 0.5, 0.0], [8.0, 8.0, 8.0, 8.0], [6.0, 3.0, 2.0, 0.2]])
    pred = np.array([[10.0, 0.9, 0.0, 0.0], [8.0, 8.0, 8.0, 6.0], [6.0, 3.0, 2.0, 1.5]])
    s = score(pred, actual, rate_hz=100.0)
    rmse = np.sqrt(((pred - actual) ** 2).sum() / 12)  # 12 horizon steps in all
    assert s["rmse_n"] == pytest.approx(rmse) and s["nrmse"] == pytest.approx(rmse / 8.0)
    # releases: actual steps 2, never, 3; predicted 1, -, never (counted at the horizon end, step 4)
    assert release_steps(actual).tolist() == [2, 4, 3] and release_steps(pred).tolist() == [1, 4, 4]
    r = s["release_time_error_ms"]
    assert r["n"] == 2 and r["median"] == pytest.approx(10.0) and r["p90"] == pytest.approx(10.0)


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    torch.set_num_threads(1)
    data = make_handovers(range(1, 6), per_pair=6)
    out = tmp_path_factory.mktemp("model")
    train(TrainConfig(epochs=3, hidden_size=8, threads=1, plot_samples=1), data, out, progress=False)
    return out / "forecaster.npz", data


def test_evaluation_json_and_hand_computed_rmse(model):
    path, data = model
    result = evaluate(path, data, seed=5)
    assert list(result) == [
        "checkpoint",
        "test_pairs",
        "n_test_samples",
        "baselines_fitted_on",
        "train_masses_kg",
        "window",
        "models",
        "by_mass",
    ]
    assert result["test_pairs"] == [4, 5] and result["n_test_samples"] == 12 * 5
    assert list(result["models"]) == ["lstm", "loadshare", "constant"]
    for m in result["models"].values():
        assert set(m) == {"rmse_n", "nrmse", "release_time_error_ms"}
        assert set(m["release_time_error_ms"]) == {"median", "p90", "n"}
    json.dumps(result)  # JSON-ready

    # By hand: the same seeded windows, the LSTM through the float64 predict(), baselines refitted here on
    # the training pairs only with numpy least squares / means.
    test = [h for h in data if h.pair in (4, 5)]
    train_h = [h for h in data if h.pair not in (4, 5)]
    index, e, o = draw_windows(len(test), BOUNDS, np.random.default_rng(5), 5)
    f = load_forecaster(path)
    actual, lstm, load, const = [], [], [], []
    fy = np.concatenate([h.tared_wrench[h.zero_index - 30 : h.zero_index + 70, 1] for h in train_h])
    g = np.concatenate([h.grip_giver[h.zero_index - 30 : h.zero_index + 70] for h in train_h])
    b, a = np.polyfit(-fy, g, 1)
    for i, end, start in zip(index, e, o, strict=True):
        h, z = test[i], test[i].zero_index
        actual.append(h.grip_giver[z + end : z + end + 70])
        lstm.append(f.predict(h.tared_wrench[z + start : z + end + 1]))
        load.append(np.maximum(0, a + b * -h.tared_wrench[z + end : z + end + 70, 1]))
        const.append(
            np.mean(
                [
                    t.grip_giver[t.zero_index + k : t.zero_index + k + 70]
                    for t in train_h
                    for k in range(-30, 1)
                ],
                axis=0,
            )
        )  # the plain mean over every window end
    actual = np.array(actual)
    for name, pred, tol in (("lstm", lstm, 1e-4), ("loadshare", load, 1e-9), ("constant", const, 1e-9)):
        rmse = np.sqrt(np.mean((np.array(pred) - actual) ** 2))
        assert result["models"][name]["rmse_n"] == pytest.approx(rmse, abs=tol), name
        assert result["models"][name]["nrmse"] == pytest.approx(rmse / actual[:, 0].mean(), abs=tol)


def test_evaluation_is_seeded_and_takes_other_test_pairs(model):
    path, data = model
    assert evaluate(path, data, seed=2) == evaluate(path, data, seed=2)
    assert evaluate(path, data, seed=2) != evaluate(path, data, seed=3)
    other = evaluate(path, data, test_pairs=[1])
    assert other["test_pairs"] == [1] and other["n_test_samples"] == 6 * 5


def test_evaluation_errors(model, tmp_path):
    path, data = model
    with pytest.raises(ValueError, match="test_pairs.*9"):
        evaluate(path, data, test_pairs=[9])
    with pytest.raises(ValueError, match="nothing.npz"):
        evaluate(tmp_path / "nothing.npz", data)


def test_with_no_training_pair_left_only_the_lstm_is_scored_and_its_figures_do_not_change(model):
    path, data = model
    alone = evaluate(path, data, test_pairs=[1, 2, 3, 4, 5])
    assert list(alone["models"]) == ["lstm"] and alone["n_test_samples"] == 5 * 6 * 5
    with_baselines = evaluate(
        path, data + make_handovers(range(6, 7), per_pair=6), test_pairs=[1, 2, 3, 4, 5]
    )
    assert list(with_baselines["models"]) == ["lstm", "loadshare", "constant"]
    assert alone["models"]["lstm"] == with_baselines["models"]["lstm"]  # same windows, same forecasts
    assert "lstm" in format_evaluation(alone)


def test_format_evaluation_prints_every_model(model):
    path, data = model
    result = evaluate(path, data)
    table = format_evaluation(result)
    for name, m in result["models"].items():
        line = next(line for line in table.splitlines() if line.startswith(name))
        assert f"{m['rmse_n']:.3f}" in line
    assert "4, 5" in table


def test_the_constant_mean_forecaster_streams_the_constant_baselines_forecast(model):
    """Fitted on the training pairs with the checkpoint's windows, it forecasts the constant baseline's mean
    trajectory at every step, whatever the wrench (the closed-loop ablation of the learned model)."""
    from gripmpc.models.constant import fit_constant_forecaster
    from gripmpc.models.evaluation import training_split

    path, data = model
    split = training_split(path, data)
    assert split.test_pairs == [4, 5] and set(split.train.pairs.tolist()) == {1, 2, 3}
    baseline = ConstantBaseline().fit(split.train)
    constant = fit_constant_forecaster(path, data)
    expected = baseline.table[0] + (0.0 if baseline.mass_slope is None else 0.8 * baseline.mass_slope[0])
    assert constant.horizon == baseline.table.shape[1] and constant.state_size == 0
    for wrench in (np.zeros(6), np.full(6, 50.0)):
        state, forecast = constant.step(constant.initial_state(), wrench, held_mass_kg=0.8)
        assert state.size == 0
        np.testing.assert_allclose(forecast, expected)
    assert not np.allclose(fit_constant_forecaster(path, data, test_pairs=[1]).profile, constant.profile)
