"""Training across object weights: the held-mass input, the extended recipe, per-weight evaluation with a
held-out class, the mass-aware baselines and the evaluate command's loose ends (a train folder,
--baselines-from).

Handovers come from ``models_fixtures`` with a mass per pair; training runs are tiny (a few epochs, 8 units).
"""

import dataclasses as dc
import json

import numpy as np
import pytest
import torch
from models_fixtures import make_handover, save_format_1

from gripmpc.cli import main
from gripmpc.models import (
    Checkpoint,
    ConstantBaseline,
    GripForecaster,
    TrainConfig,
    evaluate,
    load_checkpoint,
    load_forecaster,
    recipe,
    train,
    window_bounds,
)
from gripmpc.models.evaluation import predict_segments, score
from gripmpc.models.windows import cut_segments, draw_windows, gather

MASS_OF_PAIR = {1: 0.8, 2: 2.0, 3: 0.8, 4: 2.0, 5: 1.4, 6: 0.8, 7: 1.4}


def weighted(pairs, per_pair=4):
    """Handovers whose wrench and grip scale with the pair's mass, ``mass_kg`` set."""
    out = []
    for p in pairs:
        m = MASS_OF_PAIR[p]
        for k in range(per_pair):
            h = make_handover(p, k, mass=m)
            out.append(dc.replace(h, grip_giver=h.grip_giver * (0.6 + 0.5 * m), mass_kg=m))
    return out


TINY = recipe("extended", epochs=3, hidden_size=8, threads=1, test_pairs=(6, 7), batch_size=8)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A mass-conditioned model trained on pairs 1-4 (0.8 and 2.0 kg only), tested on 6 (0.8) and 7 (1.4)."""
    out = tmp_path_factory.mktemp("mass_model")
    data = weighted([1, 2, 3, 4, 6, 7])
    metrics = train(TINY, data, out, progress=False)
    return out, data, metrics


def test_recipes():
    assert recipe("paper") == TrainConfig()
    ext = recipe("extended")
    assert (ext.t_e_max_ms, ext.mass_input, ext.loss, ext.lr_decay) == (300.0, True, "l1", True)
    assert (ext.epochs, ext.lr, ext.windows_per_handover) == (40, 2e-3, 1)
    b = window_bounds(ext)
    assert (b.e_min, b.e_max, b.after) == (-30, 36, 36 + 70)  # +300 ms = 36 samples at 120 Hz
    with pytest.raises(ValueError, match="recipe"):
        recipe("fast")
    with pytest.raises(ValueError, match="nonsense"):
        recipe("paper", nonsense=1)


def test_checkpoint_records_the_masses_as_plain_arrays(run):
    out, _, _ = run
    with np.load(out / "forecaster.npz", allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        mass_mean, mass_std = float(z["norm/mass_mean"]), float(z["norm/mass_std"])
    assert meta["config"]["mass_input"] is True
    assert meta["train"]["train_masses_kg"] == [0.8, 2.0]
    assert mass_mean == pytest.approx(1.4)  # 8 handovers of 0.8 and 8 of 2.0 kg
    assert mass_std == pytest.approx(0.6)
    ckpt = load_checkpoint(out / "forecaster.npz")
    assert ckpt.module().lstm.input_size == 7 and ckpt.weights["lstm.weight_ih_l0"].shape == (32, 7)


def test_streaming_whole_window_and_batch_agree_and_the_mass_matters(run):
    """update() sample by sample, predict() on the window and the padded float32 torch batch give one forecast
    for the same mass; another mass gives another forecast (the input is used, not ignored)."""
    out, data, _ = run
    f = load_forecaster(out / "forecaster.npz")
    assert f.mass_input
    h = dc.replace(data[-1], mass_kg=1.1)  # pair 7, as if 1.1 kg: away from the mean 1.4 kg (normalised 0)
    z, w = h.zero_index, h.tared_wrench
    window = w[z - 120 : z + 21]  # offsets -120 .. +20 inclusive
    f.reset()
    for x in window:
        streamed = f.update(x, held_mass_kg=1.1)
    whole = f.predict(window, held_mass_kg=1.1)
    np.testing.assert_allclose(streamed, whole, atol=1e-9)
    state = f.initial_state()
    for x in window:
        state, stepped = f.step(state, x, held_mass_kg=1.1)
    np.testing.assert_allclose(stepped, whole, atol=1e-9)
    ckpt = load_checkpoint(out / "forecaster.npz")
    seg = cut_segments([h], window_bounds(TINY))
    batch = predict_segments(ckpt.module(), ckpt.norm, seg, np.array([0]), np.array([20]), np.array([-120]))
    np.testing.assert_allclose(batch[0], whole, atol=1e-3)
    other = f.predict(window, held_mass_kg=2.0)
    assert np.abs(other - whole).max() > 1e-3
    np.testing.assert_allclose(f.predict(window), f.predict(window, held_mass_kg=0.8))  # None = 0.8 kg
    with pytest.raises(ValueError, match="held_mass_kg"):
        f.predict(window, held_mass_kg=-1.0)


def test_checkpoints_written_before_the_mass_input_still_load(run, tmp_path):
    out, data, _ = run
    tiny = dc.replace(TINY, mass_input=False)
    train(tiny, data, tmp_path / "plain", progress=False)
    plain = load_checkpoint(tmp_path / "plain" / "forecaster.npz")
    save_format_1(tmp_path / "old.pt", plain.module(), plain.norm, plain.train)
    blob = torch.load(tmp_path / "old.pt", weights_only=True)
    del blob["config"]["mass_input"], blob["norm"]["mass_mean"], blob["norm"]["mass_std"]
    torch.save(blob, tmp_path / "old.pt")
    old, new = load_forecaster(tmp_path / "old.pt"), load_forecaster(tmp_path / "plain" / "forecaster.npz")
    assert not old.mass_input
    w = data[0].tared_wrench[200:400]
    np.testing.assert_allclose(old.predict(w), new.predict(w), atol=1e-12)
    np.testing.assert_allclose(old.predict(w, held_mass_kg=2.0), old.predict(w), atol=1e-12)  # ignored
    del blob["norm"]["mean"]
    torch.save(blob, tmp_path / "broken.pt")
    with pytest.raises(ValueError, match="broken.pt"):
        load_forecaster(tmp_path / "broken.pt")


def test_evaluation_by_mass_marks_the_class_held_out_of_training(run):
    out, data, _ = run
    result = evaluate(out, data, seed=2)
    assert result["checkpoint"] == str(out / "forecaster.npz")  # the folder train --out wrote
    assert result["train_masses_kg"] == [0.8, 2.0]
    by_mass = result["by_mass"]
    assert list(by_mass) == ["0.8", "1.4"]
    assert [c["held_out"] for c in by_mass.values()] == [False, True]
    assert sum(c["n_test_samples"] for c in by_mass.values()) == result["n_test_samples"] == 8 * 5
    # per class figures by hand: the windows of pair 7 (1.4 kg) scored alone
    ckpt = load_checkpoint(out / "forecaster.npz")
    b = window_bounds(TINY)
    test = cut_segments([h for h in data if h.pair in (6, 7)], b)
    index, e, o = draw_windows(len(test), b, np.random.default_rng(2), 5)
    pred = predict_segments(ckpt.module(), ckpt.norm, test, index, e, o)
    actual = gather(test, index, e, o)[2]
    heavy = test.masses[index] == 1.4
    expected = score(pred[heavy], actual[heavy], 120.0)
    assert by_mass["1.4"]["models"]["lstm"]["rmse_n"] == pytest.approx(expected["rmse_n"], abs=1e-9)
    mse = [c["models"]["constant"]["rmse_n"] ** 2 * c["n_test_samples"] for c in by_mass.values()]
    assert np.sqrt(sum(mse) / 40) == pytest.approx(result["models"]["constant"]["rmse_n"], rel=1e-9)


def test_a_folder_of_an_older_run_holding_forecaster_pt_still_evaluates(run, tmp_path):
    """``gripmpc train --out`` folders written before format 2 hold forecaster.pt: evaluate finds it and
    scores the same model the same; a folder with both files uses forecaster.npz."""
    from gripmpc.models import resolve_checkpoint

    out, data, _ = run
    ckpt = load_checkpoint(out / "forecaster.npz")
    old = tmp_path / "old_run"
    old.mkdir()
    save_format_1(old / "forecaster.pt", ckpt.module(), ckpt.norm, ckpt.train)
    result = evaluate(old, data, seed=2)
    assert result["checkpoint"] == str(old / "forecaster.pt")
    assert result["models"] == evaluate(out, data, seed=2)["models"]
    ckpt.save(old / "forecaster.npz")
    assert resolve_checkpoint(old) == old / "forecaster.npz"


def test_constant_baseline_is_linear_in_the_mass():
    """Grip = 10 + 5 m everywhere: the baseline fitted on 0.8 and 2.0 kg must forecast 17 N for 1.4 kg."""
    hs = [dc.replace(h, grip_giver=np.full_like(h.grip_giver, 10 + 5 * h.mass_kg)) for h in weighted([1, 2])]
    seg = cut_segments(hs, window_bounds(TrainConfig()))
    base = ConstantBaseline().fit(seg)
    probe = cut_segments(weighted([5], per_pair=1), window_bounds(TrainConfig()))
    pred = base.predict_windows(probe, np.array([0]), np.array([-5]), np.array([-100]))
    np.testing.assert_allclose(pred, 17.0, atol=1e-9)


def test_a_mass_model_asks_for_the_mass_of_a_recording_that_names_none(run, capsys):
    out, _, _ = run
    sample = "tests/fixtures/handovers_rpl_sample"
    assert main(["evaluate", str(out), sample, "--test-pairs", "0"]) == 2
    assert "--mass-kg" in capsys.readouterr().err
    assert main(["evaluate", str(out), sample, "--test-pairs", "0", "--mass-kg", "0.8"]) == 0
    assert "test pairs: 0; 5 windows" in capsys.readouterr().out


def test_evaluate_folder_baselines_from_and_the_printed_command(tmp_path, capsys):
    """A real-sample-like evaluation: the test data (one pair) holds nothing to fit the baselines on, so they
    come from --baselines-from; the printed command, run again, gives the same JSON."""
    from gripmpc.data import SynthConfig, write_synthetic

    synth = tmp_path / "synth"
    write_synthetic(synth, SynthConfig(pairs=3, per_set=1, settings=(1,), seed=1), progress=False)
    model = tmp_path / "model"
    argv = ["train", str(synth), "--out", str(model), "--epochs", "1", "--hidden-size", "8", "--threads", "1"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "train: 1/1 epochs (100 %)" in err and "N²" in err and "\r" not in err
    sample = "tests/fixtures/handovers_rpl_sample"
    first = tmp_path / "a.json"
    argv = ["evaluate", str(model), sample, "--test-pairs", "0", "--baselines-from", str(synth)]
    assert main([*argv, "--json", str(first)]) == 0
    out = capsys.readouterr().out
    result = json.loads(first.read_text())
    assert set(result["models"]) == {"lstm", "loadshare", "constant"}
    assert result["baselines_fitted_on"] == "12 handovers of another data set"
    command = out.strip().splitlines()[-1]
    assert command == "reproduce: gripmpc " + " ".join(argv)
    second = tmp_path / "b.json"
    assert main([*command.split()[2:], "--json", str(second)]) == 0
    again = json.loads(second.read_text())
    assert again["models"] == result["models"]
    assert main(["evaluate", str(tmp_path), sample]) == 2  # a folder without forecaster.npz
    assert "a folder without forecaster.npz (or an older forecaster.pt)" in capsys.readouterr().err


def test_forecaster_type_still_constructs_from_a_model_without_mass():
    from gripmpc.models import ForecasterConfig, GripLSTM, Normalizer

    model = GripLSTM(ForecasterConfig(hidden_size=4))
    f = GripForecaster(Checkpoint.from_module(model, Normalizer(np.zeros(6), np.ones(6))))
    assert not f.mass_input and f.predict(np.zeros((3, 6))).shape == (70,)
