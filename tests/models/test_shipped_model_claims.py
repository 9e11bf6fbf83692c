"""The shipped forecaster's published figures recomputed from scratch (the model card, docs/results).

Held-out synthetic pairs: the model card's data set is regenerated (``SynthConfig(pairs=13, per_set=6,
masses=(0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0), seed=0)``, read with ``--masses`` of all seven classes) and the
shipped checkpoint evaluated with ``gripmpc.models.evaluate`` on test pairs 12 and 13 (5 fixed windows per
handover, seed 0), overall and per weight class, 1.4 kg being the class held out of training. The run is
deterministic: its figures must equal ``metrics.json``'s and the generated results'
(``docs/results/forecaster.json``, which the docs and the model card quote) to 1e-5 N.

Real recording: the one Handovers@RPL sample (pair 0, 0.8 kg, never trained on), through ``gripmpc evaluate
... --test-pairs 0 --mass-kg 0.8 --baselines-from SYNTH`` (the model card's command), recomputed by hand
with the streaming forecaster's float64 path.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from gripmpc.cli import main
from gripmpc.data import SynthConfig, load_handovers, write_synthetic
from gripmpc.models import DEFAULT_CHECKPOINT, evaluate, load_checkpoint, load_forecaster, window_bounds
from gripmpc.models.config import TrainConfig
from gripmpc.models.windows import draw_windows

METRICS = json.loads((DEFAULT_CHECKPOINT.parent / "metrics.json").read_text())
RESULTS = Path(__file__).parents[2] / "docs" / "results"
ACCURACY = json.loads((RESULTS / "forecaster.json").read_text())["accuracy"]
SAMPLE = Path(__file__).parents[1] / "fixtures" / "handovers_rpl_sample"
MASSES = (0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0)
TRAIN_MASSES = [0.8, 1.0, 1.2, 1.6, 1.8, 2.0]
CARD_DATA = SynthConfig(pairs=13, per_set=6, masses=MASSES, seed=0)
MODELS = ("lstm", "loadshare", "constant")


@pytest.fixture(scope="module")
def held_out(tmp_path_factory):
    """(synthetic data folder, load report, evaluation) of the shipped checkpoint on the model card's data."""
    out = tmp_path_factory.mktemp("card_synth")
    write_synthetic(out, CARD_DATA, progress=False)
    report = load_handovers(out, settings=(1, 2), masses=MASSES)
    return out, report, evaluate(DEFAULT_CHECKPOINT, report.handovers, test_pairs=[12, 13])


def test_regenerated_data_is_the_model_cards(held_out):
    _, report, _ = held_out
    assert len(report.handovers) == 13 * 7 * 2 * 2 * 6 and not report.skipped
    data = METRICS["data"]
    trained = [h for h in report.handovers if h.mass_kg != 1.4]
    assert len(trained) == data["n_handovers"] == 1872
    assert sorted({h.mass_kg for h in trained}) == TRAIN_MASSES == data["masses_kg"]
    assert sum(h.pair in (12, 13) for h in trained) == METRICS["training"]["n_test_handovers"]
    assert Path(trained[0].source).parts[-5:] == Path(data["first_source"]).parts[-5:]


def test_the_checkpoint_is_the_extended_recipe_without_the_held_out_class():
    ckpt = load_checkpoint(DEFAULT_CHECKPOINT)
    assert ckpt.config.mass_input and ckpt.train["train_masses_kg"] == TRAIN_MASSES
    tc = ckpt.train["train_config"]
    settled = (tc["t_e_max_ms"], tc["loss"], tc["epochs"], tc["lr"], tc["mass_input"])
    assert settled == (300.0, "l1", 40, 2e-3, True)
    assert ckpt.train["test_pairs"] == [12, 13] and ckpt.train["train_pairs"] == list(range(1, 12))


def _assert_same_figures(got: dict, want: dict, where: str) -> None:
    """Two evaluations agree: RMSE and NRMSE to 1e-5, release-time errors (whole horizon steps) exactly."""
    assert got["test_pairs"] == want["test_pairs"] and got["n_test_samples"] == want["n_test_samples"], where
    groups = [(got["models"], want["models"], "all")]
    assert list(got["by_mass"]) == list(want["by_mass"]), where
    groups += [(got["by_mass"][k]["models"], want["by_mass"][k]["models"], k) for k in want["by_mass"]]
    for got_models, want_models, group in groups:
        assert list(got_models) == list(want_models), (where, group)
        for name in want_models:
            g, w = got_models[name], want_models[name]
            assert g["rmse_n"] == pytest.approx(w["rmse_n"], abs=1e-5), (where, group, name)
            assert g["nrmse"] == pytest.approx(w["nrmse"], abs=1e-5), (where, group, name)
            for key in ("median", "p90", "n"):  # whole horizon steps of 1000/120 ms: exact
                assert g["release_time_error_ms"][key] == pytest.approx(
                    w["release_time_error_ms"][key], abs=1e-9
                ), (where, group, name, key)


def test_figures_equal_the_model_cards_metrics_and_the_generated_results(held_out):
    result, card = held_out[2], METRICS["evaluation"]
    assert result["test_pairs"] == card["test_pairs"] == [12, 13]
    assert result["n_test_samples"] == card["n_test_samples"] == 2 * 7 * 2 * 2 * 6 * 5
    assert list(result["by_mass"]) == [f"{m:g}" for m in MASSES]
    assert [k for k, c in result["by_mass"].items() if c["held_out"]] == ["1.4"]
    _assert_same_figures(result, card, "metrics.json")
    _assert_same_figures(result, ACCURACY["held_out"], "docs/results/forecaster.json")


def test_the_generated_ratios_are_those_of_the_recomputed_rmse(held_out):
    result = held_out[2]
    groups = {"all": result["models"], **{k: c["models"] for k, c in result["by_mass"].items()}}
    assert set(ACCURACY["rmse_ratios"]) == set(groups)
    for group, models in groups.items():
        ratios = ACCURACY["rmse_ratios"][group]
        lstm = models["lstm"]["rmse_n"]
        assert ratios["to_constant"] == pytest.approx(lstm / models["constant"]["rmse_n"], rel=1e-5), group
        assert ratios["to_loadshare"] == pytest.approx(lstm / models["loadshare"]["rmse_n"], rel=1e-5), group


def test_the_model_card_figures_are_generated_from_the_results():
    """The model card's tables and figures are what ``benchmarks/run_all.py`` renders from the results and
    the checkpoint's metrics.json: rendering them again changes nothing (a hand edit or a stale card
    fails)."""
    import sys

    sys.path.insert(0, str(Path(__file__).parents[2] / "benchmarks"))
    import render

    card = (DEFAULT_CHECKPOINT.parent / "MODEL_CARD.md").read_text()
    bound = json.loads((RESULTS / "release_bound.json").read_text())
    blocks = render.model_card_blocks(json.loads((RESULTS / "forecaster.json").read_text()), bound, METRICS)
    assert set(blocks) == {"held-out", "targets", "real-sample", "training"}
    assert render.fill_blocks(card, blocks) == card
    lstm = ACCURACY["held_out"]["models"]["lstm"]
    assert f"| lstm (this checkpoint) | {lstm['rmse_n']:.3f} |" in card


def test_rmse_targets_hold_overall_and_in_every_weight_class(held_out):
    """The RMSE targets (<= 0.7 x constant, <= 0.8 x loadshare) overall and per class, the held-out 1.4 kg
    included. The release-time target (median <= 25 ms) is missed; the model card says by how much."""
    result = held_out[2]
    for models in [result["models"], *(c["models"] for c in result["by_mass"].values())]:
        rmse = {name: models[name]["rmse_n"] for name in MODELS}
        assert rmse["lstm"] <= 0.7 * rmse["constant"] and rmse["lstm"] <= 0.8 * rmse["loadshare"], rmse
        release = {name: models[name]["release_time_error_ms"]["median"] for name in MODELS}
        assert release["lstm"] < min(release["loadshare"], release["constant"]), release


def test_cli_evaluates_the_real_sample_with_baselines_from_the_synthetic_data(held_out, tmp_path, capsys):
    """The real-recording figures, by the command the model card prints; the LSTM's RMSE recomputed with
    GripForecaster.predict (numpy float64, not the padded torch batch) on the windows drawn here."""
    synth = held_out[0]
    out = tmp_path / "real.json"
    argv = ["evaluate", str(DEFAULT_CHECKPOINT.parent), str(SAMPLE), "--test-pairs", "0", "--mass-kg", "0.8"]
    argv += ["--baselines-from", str(synth), "--masses", *map(str, TRAIN_MASSES)]
    assert main([*argv, "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    result = json.loads(out.read_text())
    assert result["test_pairs"] == [0] and result["n_test_samples"] == 5
    assert list(result["models"]) == list(MODELS)
    assert printed.strip().splitlines()[-1].startswith("reproduce: gripmpc evaluate ")

    h = load_handovers(SAMPLE, unknown_mass_kg=0.8).handovers[0]
    f = load_forecaster()
    z, w = h.zero_index, h.tared_wrench
    bounds = window_bounds(TrainConfig(**METRICS["train_config_window"]))
    _, ends, starts = draw_windows(1, bounds, np.random.default_rng(0), 5)
    pred = np.array([f.predict(w[z + o : z + e + 1], 0.8) for e, o in zip(ends, starts, strict=True)])
    actual = np.array([h.grip_giver[z + e : z + e + 70] for e in ends])
    rmse = np.sqrt(np.mean((pred - actual) ** 2))
    lstm = result["models"]["lstm"]
    assert lstm["rmse_n"] == pytest.approx(rmse, abs=1e-4)
    for name in MODELS:
        card = METRICS["real_sample"]["models"][name]
        assert result["models"][name]["rmse_n"] == pytest.approx(card["rmse_n"], abs=1e-5), name
        assert result["models"][name]["release_time_error_ms"] == card["release_time_error_ms"], name
    _assert_same_figures(result, ACCURACY["real_sample"], "docs/results/forecaster.json, real sample")
    assert f"{lstm['rmse_n']:.3f}" in printed


def test_the_shipped_constant_mean_forecaster_is_fitted_on_the_checkpoints_training_data(held_out, tmp_path):
    """``gripmpc fit-constant`` (the model card's command) on the training classes gives the shipped file."""
    from gripmpc.models.constant import DEFAULT_CONSTANT, ConstantMeanForecaster

    out = tmp_path / "constant.npz"
    argv = ["fit-constant", str(DEFAULT_CHECKPOINT.parent), str(held_out[0]), "--out", str(out)]
    assert main([*argv, "--masses", *map(str, TRAIN_MASSES)]) == 0
    fitted, shipped = ConstantMeanForecaster.load(out), ConstantMeanForecaster.load(DEFAULT_CONSTANT)
    np.testing.assert_allclose(fitted.profile, shipped.profile, atol=1e-9)
    np.testing.assert_allclose(fitted.mass_slope, shipped.mass_slope, atol=1e-9)
    assert "1584 training handovers (pairs [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11])" in shipped.fitted_on
