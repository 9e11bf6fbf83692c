"""``gripmpc train`` and ``gripmpc evaluate`` through main([...]) on a tiny synthetic data set."""

import json

import pytest

from gripmpc.cli import main


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    from gripmpc.data import SynthConfig, write_synthetic

    out = tmp_path_factory.mktemp("synth")
    write_synthetic(out, SynthConfig(pairs=4, per_set=1, settings=(1,), seed=0), progress=False)
    return out


def test_train_then_evaluate(data, tmp_path, capsys):
    model = tmp_path / "model"
    argv = [
        "train",
        str(data),
        "--out",
        str(model),
        "--epochs",
        "2",
        "--hidden-size",
        "8",
        "--threads",
        "1",
        "--quiet",
    ]
    assert main([*argv, "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["test_pairs"] == [3, 4] and metrics["epochs"] == 2 and metrics["n_train_handovers"] > 0
    for name in ("forecaster.npz", "config.json", "metrics.json", "loss_curve.png", "predictions.png"):
        assert (model / name).is_file(), name

    out_json = tmp_path / "eval" / "eval.json"
    assert main(["evaluate", str(model / "forecaster.npz"), str(data), "--json", str(out_json)]) == 0
    table = capsys.readouterr().out
    result = json.loads(out_json.read_text())
    assert result["test_pairs"] == [3, 4] and set(result["models"]) == {"lstm", "loadshare", "constant"}
    assert "loadshare" in table and f"{result['models']['lstm']['rmse_n']:.3f}" in table

    assert main(["evaluate", str(model / "forecaster.npz"), str(data), "--test-pairs", "2"]) == 0
    assert "test pairs: 2;" in capsys.readouterr().out


def test_bad_input_exits_2_with_the_file_named(data, tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    assert main(["evaluate", str(bad), str(data)]) == 2
    assert "bad.pt" in capsys.readouterr().err
    assert (
        main(
            [
                "train",
                str(data),
                "--out",
                str(tmp_path / "m"),
                "--epochs",
                "1",
                "--test-pairs",
                "9",
                "--quiet",
            ]
        )
        == 2
    )
    assert "test_pairs" in capsys.readouterr().err
