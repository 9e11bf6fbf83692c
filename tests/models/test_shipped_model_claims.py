"""The shipped forecaster's published figures recomputed from scratch (README "Measured figures", model card).

Held-out synthetic pairs: the model card's data set is regenerated (``SynthConfig(pairs=13, per_set=25,
settings=(1, 2), seed=0)``, read with the loader's defaults: setting 1) and the shipped checkpoint evaluated
with ``gripmpc.models.evaluate`` on test pairs 12 and 13 (1000 fixed windows, seed 0). Only setting 1 is
written: every handover is a function of (seed, pair, set, direction, index) alone, so the setting-1 files
are byte-identical with and without setting 2 (checked below on a small set), and the full evaluation's
figures must equal ``metrics.json``'s (checked to 1e-5 N: the run is deterministic).

Real recording: the one Handovers@RPL sample (pair 0, never trained on), first with the model card's
windows (t_o = -1250 ms, t_e = -250 / -125 / 0 ms), then through ``gripmpc evaluate ... --test-pairs 0``
(5 fixed windows, LSTM only: no training pair is left for the baselines), recomputed by hand with the
streaming forecaster's float64 path.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from gripmpc.cli import main
from gripmpc.data import SynthConfig, load_handovers, write_synthetic
from gripmpc.models import DEFAULT_CHECKPOINT, TrainConfig, evaluate, load_forecaster, window_bounds
from gripmpc.models.windows import draw_windows

METRICS = json.loads((DEFAULT_CHECKPOINT.parent / "metrics.json").read_text())
SAMPLE = Path(__file__).parents[1] / "fixtures" / "handovers_rpl_sample"
CARD_DATA = SynthConfig(pairs=13, per_set=25, settings=(1,), seed=0)  # the card's, setting 1 only
MODELS = ("lstm", "loadshare", "constant")
# README "Measured figures", Forecaster table, as printed: RMSE [N], NRMSE, release error median, p90 [ms].
README_TABLE = {
    "lstm": (2.06, 0.138, 50, 150),
    "loadshare": (2.80, 0.188, 117, 233),
    "constant": (2.74, 0.183, 92, 200),
}
README_DECIMALS = (2, 3, 0, 0)


@pytest.fixture(scope="module")
def held_out(tmp_path_factory):
    """(load report, evaluation) of the shipped checkpoint on the regenerated model-card data."""
    out = tmp_path_factory.mktemp("card_synth")
    write_synthetic(out, CARD_DATA, progress=False)
    report = load_handovers(out)
    return report, evaluate(DEFAULT_CHECKPOINT, report.handovers, test_pairs=[12, 13])


def test_setting_1_files_do_not_depend_on_generating_setting_2(tmp_path):
    small = {"pairs": 2, "per_set": 2, "seed": 0}
    write_synthetic(tmp_path / "one", SynthConfig(settings=(1,), **small), progress=False)
    write_synthetic(tmp_path / "both", SynthConfig(settings=(1, 2), **small), progress=False)
    root_one, root_both = tmp_path / "one" / "dataset_pairwise", tmp_path / "both" / "dataset_pairwise"
    files = sorted(p.relative_to(root_one) for p in root_one.rglob("*") if p.is_file())
    assert len(files) == 2 * (2 * 2 * 2 * 4 + 1)  # pairs x (sets x directions x per_set x 4 CSVs + metadata)
    for rel in files:
        assert (root_one / rel).read_bytes() == (root_both / rel).read_bytes(), rel
    assert any("Setting2" in str(p) for p in root_both.rglob("*.csv"))


def test_regenerated_data_is_the_model_cards(held_out):
    report, _ = held_out
    data = METRICS["data"]
    assert len(report.handovers) == data["n_handovers"] == 1300 and not report.skipped
    assert sum(h.reverse for h in report.handovers) == data["reverse"]
    assert {h.pair for h in report.handovers} == set(range(1, 14))
    assert sum(h.pair in (12, 13) for h in report.handovers) == METRICS["training"]["n_test_handovers"]
    first = Path(report.handovers[0].source)
    assert first.parts[-5:] == Path(data["first_source"]).parts[-5:]


def test_lstm_beats_both_baselines_on_the_held_out_pairs(held_out):
    models = held_out[1]["models"]
    assert list(models) == list(MODELS)
    for figure in ("rmse_n", "nrmse"):
        assert models["lstm"][figure] < min(models["loadshare"][figure], models["constant"][figure]), figure
    release = {name: m["release_time_error_ms"]["median"] for name, m in models.items()}
    assert release["lstm"] < min(release["loadshare"], release["constant"])


def test_figures_equal_the_model_cards_metrics(held_out):
    result, card = held_out[1], METRICS["evaluation"]
    assert result["test_pairs"] == card["test_pairs"] == [12, 13]
    assert result["n_test_samples"] == card["n_test_samples"] == 1000
    for name in MODELS:
        got, want = result["models"][name], card["models"][name]
        assert got["rmse_n"] == pytest.approx(want["rmse_n"], abs=1e-5), name
        assert got["nrmse"] == pytest.approx(want["nrmse"], abs=1e-6), name
        for key in ("median", "p90", "n"):  # whole horizon steps of 1000/120 ms: exact
            assert got["release_time_error_ms"][key] == pytest.approx(
                want["release_time_error_ms"][key], abs=1e-9
            ), (name, key)


def test_figures_round_to_the_readme_table(held_out):
    for name, stated in README_TABLE.items():
        m = held_out[1]["models"][name]
        r = m["release_time_error_ms"]
        measured = (m["rmse_n"], m["nrmse"], r["median"], r["p90"])
        for value, shown, decimals in zip(measured, stated, README_DECIMALS, strict=True):
            assert round(value, decimals) == pytest.approx(shown, abs=1e-12), (name, value, shown)


def _sample():
    report = load_handovers(SAMPLE)
    assert len(report.handovers) == 1 and report.handovers[0].pair == 0
    return report.handovers[0]


def test_model_card_windows_on_the_real_sample():
    """t_o = -1250 ms (150 samples) fixed, t_e = -250, -125, 0 ms: RMSE 1.36 / 1.36 / 0.88 N, predicted
    release 25-42 ms from the recorded one (first step < 1 N), as the model card states."""
    h, f = _sample(), load_forecaster()
    z, w = h.zero_index, h.tared_wrench
    rmse, release_ms = [], []
    for t_e in (-30, -15, 0):  # samples at 120 Hz
        pred = f.predict(w[z - 150 : z + t_e + 1])
        actual = h.grip_giver[z + t_e : z + t_e + 70]
        rmse.append(np.sqrt(np.mean((pred - actual) ** 2)))
        assert (pred < 1.0).any() and (actual < 1.0).any()
        release_ms.append(abs(int(np.argmax(pred < 1.0)) - int(np.argmax(actual < 1.0))) * 1000 / 120)
    np.testing.assert_allclose(rmse, [1.3602, 1.3641, 0.8836], atol=5e-4)
    assert (round(min(rmse), 2), round(max(rmse), 2)) == (0.88, 1.36)  # the README's "0.88-1.36 N"
    assert 25.0 - 1e-9 <= min(release_ms) and max(release_ms) <= 42.0


def test_cli_evaluates_the_real_sample_without_baselines(tmp_path, capsys):
    """``gripmpc evaluate MODEL tests/fixtures/handovers_rpl_sample --test-pairs 0``: the LSTM alone on the
    5 seeded windows; its RMSE recomputed with GripForecaster.predict (numpy float64, not the padded torch
    batch) on the windows drawn here (measured: 1.128 N, release error median 25 ms)."""
    out = tmp_path / "real.json"
    argv = ["evaluate", str(DEFAULT_CHECKPOINT), str(SAMPLE), "--test-pairs", "0", "--json", str(out)]
    assert main(argv) == 0
    table = capsys.readouterr().out
    result = json.loads(out.read_text())
    assert result["test_pairs"] == [0] and result["n_test_samples"] == 5
    assert list(result["models"]) == ["lstm"] and "loadshare" not in table

    h, f = _sample(), load_forecaster()
    z, w = h.zero_index, h.tared_wrench
    _, ends, starts = draw_windows(1, window_bounds(TrainConfig()), np.random.default_rng(0), 5)
    pred = np.array([f.predict(w[z + o : z + e + 1]) for e, o in zip(ends, starts, strict=True)])
    actual = np.array([h.grip_giver[z + e : z + e + 70] for e in ends])
    rmse = np.sqrt(np.mean((pred - actual) ** 2))
    lstm = result["models"]["lstm"]
    assert lstm["rmse_n"] == pytest.approx(rmse, abs=1e-4)
    assert lstm["nrmse"] == pytest.approx(rmse / actual[:, 0].mean(), abs=1e-5)
    assert lstm["rmse_n"] == pytest.approx(1.128, abs=5e-4)
    assert f"{lstm['rmse_n']:.3f}" in table
