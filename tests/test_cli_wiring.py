"""What the handlers of ``gripmpc simulate``, ``train`` and ``evaluate`` hand on and print.

The simulation, the training, the live view and (in one case) the evaluation are replaced by recorders, so
each case checks the exact arguments the handler passes and the exact text it prints, in milliseconds; what
those functions do is tested with them (tests/systems, tests/models). The expected values are written out
here from the options given, never computed by the handlers' own code.
"""

import argparse
import io
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import gripmpc.cli.evaluate
import gripmpc.cli.simulate
import gripmpc.models
import gripmpc.sim.run
import gripmpc.sim.viewer
from gripmpc.cli import add_simulate_options, build_parser, main, simulate_command
from gripmpc.models import DEFAULT_CHECKPOINT

LCM_URL = "udpm://239.255.76.67:7667?ttl=0"


class FakeRun:
    """Stands in for gripmpc.sim.run.run: records its arguments, returns the given metrics."""

    def __init__(self, **metrics):
        self.metrics = metrics
        self.calls = []

    def __call__(self, scenario, out_dir, *, meshcat=None, save_signals=False):
        self.calls.append({"out_dir": out_dir, "meshcat": meshcat, "save_signals": save_signals})
        out = Path(out_dir)
        outputs = {"scenario": str(out / "scenario.yaml"), "plot": str(out / "handover.png")}
        if save_signals:
            outputs["signals"] = str(out / "signals.npz")
        if scenario.output.replay:
            outputs["replay"] = str(out / "replay.html")
        outputs["metrics"] = str(out / "metrics.json")
        return {**self.metrics, "outputs": outputs}


class FakeMeshcat:
    def __init__(self, port: int):
        self._port = port

    def web_url(self) -> str:
        return f"http://localhost:{self._port}"


class RecordingStderr(io.StringIO):
    """A stderr that remembers what had been written at each flush()."""

    def __init__(self):
        super().__init__()
        self.flushed = []

    def flush(self):
        self.flushed.append(self.getvalue())
        super().flush()


DROPPED = {
    "outcome": "dropped",
    "reason": "the baton fell 0.41 m",
    "ok": False,
    "expected_outcome": "transferred",
    "transfer_time": None,
}


@pytest.fixture
def fake_run(monkeypatch):
    fake = FakeRun(**DROPPED)
    monkeypatch.setattr(gripmpc.sim.run, "run", fake)
    return fake


@pytest.fixture
def fake_viewer(monkeypatch):
    """Replaces start_meshcat and linger; returns their calls: ("start", host, port), ("linger", ...)."""
    calls = []

    def start_meshcat(host, port):
        calls.append(("start", host, port))
        return FakeMeshcat(7000 if port is None else port)

    def linger(meshcat, seconds):
        calls.append(("linger", meshcat, seconds, list(getattr(sys.stderr, "flushed", []))))

    monkeypatch.setattr(gripmpc.sim.viewer, "start_meshcat", start_meshcat)
    monkeypatch.setattr(gripmpc.sim.viewer, "linger", linger)
    return calls


def test_a_run_that_misses_its_outcome_says_what_was_expected_and_where_the_files_went(
    fake_run, tmp_path, capsys
):
    """For people: the outcome with its reason, the recorded replay, the other files in one line; no JSON."""
    assert main(["simulate", "--out", str(tmp_path), "--save-signals"]) == 1
    ((call,),) = [fake_run.calls]
    assert call == {"out_dir": tmp_path, "meshcat": None, "save_signals": True}
    out, err = capsys.readouterr()
    assert out == (
        "outcome: dropped (expected transferred): the baton fell 0.41 m\n"
        f"recorded a replay → {tmp_path / 'replay.html'} (open it in a browser)\n"
        f"wrote {tmp_path}/: metrics.json, handover.png, scenario.yaml, signals.npz\n"
    )
    assert err == ""  # no server address: nothing listens after a headless run


def test_json_prints_the_whole_record_as_one_object_and_nothing_else(fake_run, tmp_path, capsys):
    assert main(["simulate", "--out", str(tmp_path), "--set", "output.replay=false", "--json"]) == 1
    out, err = capsys.readouterr()
    record = json.loads(out)  # exactly one JSON object: json.loads refuses anything after it
    assert record == {
        **DROPPED,
        "outputs": {
            "scenario": str(tmp_path / "scenario.yaml"),
            "plot": str(tmp_path / "handover.png"),
            "metrics": str(tmp_path / "metrics.json"),
        },
    }
    assert out.startswith('{\n  "outcome": "dropped",\n') and err == ""


def test_a_run_as_expected_says_so_and_without_a_replay_names_none(monkeypatch, tmp_path, capsys):
    fake = FakeRun(
        outcome="transferred", reason="the taker holds it", ok=True, expected_outcome="transferred"
    )
    monkeypatch.setattr(gripmpc.sim.run, "run", fake)
    assert main(["simulate", "--out", str(tmp_path), "--set", "output.replay=false"]) == 0
    assert capsys.readouterr().out == (
        "outcome: transferred (as expected): the taker holds it\n"
        f"wrote {tmp_path}/: metrics.json, handover.png, scenario.yaml\n"
    )


def test_the_live_view_goes_to_the_run_and_stays_up_until_ctrl_c_flushed_first(
    fake_run, fake_viewer, tmp_path, monkeypatch
):
    """--meshcat-port reaches the server, the server reaches the run, and the linger line (until Ctrl-C when
    no --linger is given) is on stderr and flushed before the command blocks in linger()."""
    stderr = RecordingStderr()
    monkeypatch.setattr(sys, "stderr", stderr)
    assert main(["simulate", "--meshcat", "--meshcat-port", "7123", "--out", str(tmp_path)]) == 1
    start, (what, live, seconds, flushed) = fake_viewer
    assert start == ("start", "localhost", 7123)
    assert what == "linger" and seconds is None
    assert fake_run.calls[0]["meshcat"] is live
    line = "Meshcat replays the run at http://localhost:7123 until Ctrl-C\n"
    assert flushed and flushed[-1].endswith(line)  # on stderr, flushed before lingering
    assert stderr.getvalue() == "Meshcat live view: http://localhost:7123 (open it to watch the run)\n" + line


def test_a_given_linger_and_host_reach_the_view(fake_run, fake_viewer, tmp_path, capsys):
    argv = ["simulate", "--meshcat", "--meshcat-host", "127.0.0.1", "--linger", "2.5", "--out", str(tmp_path)]
    assert main(argv) == 1
    start, (_, _, seconds, _) = fake_viewer
    assert start == ("start", "127.0.0.1", None) and seconds == 2.5
    assert "Meshcat replays the run at http://localhost:7000 until 2.5 s\n" in capsys.readouterr().err


def test_viewer_options_without_meshcat_are_named_together(fake_run, tmp_path, capsys):
    argv = ["simulate", "--linger", "1", "--meshcat-host", "0.0.0.0", "--meshcat-port", "7100"]
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == ["gripmpc: error: --linger, --meshcat-host, --meshcat-port: only with --meshcat"]
    assert fake_run.calls == []


def test_as_hardware_hands_the_whole_command_to_the_lcm_robot(fake_run, monkeypatch, tmp_path):
    seen = []

    def as_hardware(args):
        seen.append(args)
        return 0

    monkeypatch.setattr(gripmpc.cli.simulate, "simulate_as_hardware", as_hardware)
    assert main(["simulate", "--as-hardware", LCM_URL, "--out", str(tmp_path)]) == 0
    ((args,),) = [seen]
    assert args.as_hardware == LCM_URL and args.out == tmp_path
    assert fake_run.calls == []  # not simulated in-process


def test_the_example_script_s_options_have_no_as_hardware_and_still_simulate(monkeypatch, tmp_path):
    """examples/handover_diagram.py parses only add_simulate_options (no --as-hardware attribute)."""
    fake = FakeRun(**{**DROPPED, "ok": True, "outcome": "transferred"})
    monkeypatch.setattr(gripmpc.sim.run, "run", fake)
    parser = argparse.ArgumentParser()
    add_simulate_options(parser)
    args = parser.parse_args(["--out", str(tmp_path)])
    assert not hasattr(args, "as_hardware")
    assert simulate_command(args) == 0
    assert fake.calls == [{"out_dir": tmp_path, "meshcat": None, "save_signals": False}]


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    """3 pairs x 2 per set x 2 sets x 2 directions of setting 1 (24 handovers), written by the command."""
    out = tmp_path_factory.mktemp("synth")
    assert (
        main(["data", "synth", str(out), "--pairs", "3", "--per-set", "2", "--settings", "1", "--quiet"]) == 0
    )
    return out


TRAINED = {
    "test_pairs": [3],
    "n_train_handovers": 16,
    "n_test_handovers": 8,
    "epochs": 3,
    "final_test_rmse_n": 2.3456,
    "train_time_s": 12.4,
}


@pytest.mark.parametrize("quiet", [True, False])
def test_train_passes_the_options_and_ends_with_what_it_trained_and_wrote(
    quiet, synth, tmp_path, monkeypatch, capsys
):
    calls = []

    def train(config, handovers, out_dir, *, progress=True):
        calls.append((config, len(handovers), out_dir, progress))
        return dict(TRAINED)

    monkeypatch.setattr(gripmpc.models, "train", train)
    argv = ["train", str(synth), "--out", str(tmp_path), "--epochs", "3", "--hidden-size", "8"]
    assert main([*argv, *(["--quiet"] if quiet else [])]) == 0
    ((config, n, out_dir, progress),) = calls
    assert (config.epochs, config.hidden_size, n, out_dir) == (3, 8, 3 * 2 * 2 * 2, tmp_path)
    assert progress is (not quiet)
    assert capsys.readouterr().out == (
        "trained 3 epochs on 16 handovers in 12 s; test pairs 3 (8 handovers): RMSE 2.346 N\n"
        f"wrote {tmp_path}/: forecaster.npz, config.json, metrics.json, loss_curve.png, predictions.png\n"
    )
    assert main([*argv, "--quiet", "--json"]) == 0
    assert capsys.readouterr().out == json.dumps(TRAINED, indent=2) + "\n"


def test_evaluate_writes_json_into_new_folders_and_fits_baselines_on_the_other_pairs(synth, tmp_path, capsys):
    """Without --baselines-from the baselines are fitted on the untested pairs (1 and 2), not on all data."""
    out = tmp_path / "a" / "b" / "eval.json"
    assert (
        main(["evaluate", str(DEFAULT_CHECKPOINT), str(synth), "--test-pairs", "3", "--json", str(out)]) == 0
    )
    result = json.loads(out.read_text())
    assert result["baselines_fitted_on"] == "the other pairs of the data"
    assert result["test_pairs"] == [3]
    lines = capsys.readouterr().out.splitlines()
    assert lines[-2:] == [
        f"wrote {out}",
        f"reproduce: gripmpc evaluate {DEFAULT_CHECKPOINT} {synth} --test-pairs 3",
    ]


def test_evaluate_json_dash_prints_the_results_alone_on_stdout(synth, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(gripmpc.models, "evaluate", lambda *a, **k: {"models": {"lstm": {"rmse_n": 1.5}}})
    assert main(["evaluate", str(tmp_path / "m.pt"), str(synth), "--json", "-"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record == {
        "models": {"lstm": {"rmse_n": 1.5}},
        "command": f"gripmpc evaluate {tmp_path / 'm.pt'} {synth}",
    }
    assert not (tmp_path / "-").exists()


def test_evaluate_hands_seed_pairs_and_baseline_data_to_the_evaluation(synth, tmp_path, monkeypatch, capsys):
    calls = []

    def evaluate(model, handovers, *, test_pairs, seed, baseline_handovers):
        calls.append((model, len(handovers), test_pairs, seed, baseline_handovers))
        return {"models": {}}

    monkeypatch.setattr(gripmpc.models, "evaluate", evaluate)
    monkeypatch.setattr(gripmpc.models, "format_evaluation", lambda result: "TABLE")
    model = tmp_path / "m.pt"
    assert main(["evaluate", str(model), str(synth), "--test-pairs", "3", "--seed", "4"]) == 0
    assert calls == [(model, 3 * 2 * 2 * 2, [3], 4, None)]
    assert (
        capsys.readouterr().out
        == f"TABLE\nreproduce: gripmpc evaluate {model} {synth} --test-pairs 3 --seed 4\n"
    )


def test_the_reproduce_line_joins_several_settings_and_pairs_with_commas():
    args = build_parser().parse_args(["evaluate", "m.pt", "d", "--settings", "1,2", "--test-pairs", "2,3,5"])
    assert gripmpc.cli.evaluate.evaluate_argv(args) == [
        "evaluate",
        "m.pt",
        "d",
        "--settings",
        "1,2",
        "--test-pairs",
        "2,3,5",
    ]


def test_fit_constant_writes_a_forecaster_the_policy_can_load_and_names_a_bad_model(synth, tmp_path, capsys):
    from gripmpc.models.constant import ConstantMeanForecaster

    out = tmp_path / "c" / "constant.npz"
    argv = ["fit-constant", str(DEFAULT_CHECKPOINT), str(synth), "--test-pairs", "3", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out}" in printed and "(pairs [1, 2])" in printed
    constant = ConstantMeanForecaster.load(out)
    assert constant.horizon == 70 and np.isfinite(constant.forecast(0.8)).all()
    assert main(["fit-constant", str(tmp_path / "none.pt"), str(synth), "--out", str(out)]) == 2
    assert "none.pt" in capsys.readouterr().err
