"""Exit statuses of ``gripmpc data info``, ``data synth``, ``train`` and ``evaluate``: 0 on success, 2 on bad
usage or bad input, with an error on stderr that names the offending path or option.

``train`` and ``evaluate`` succeeding (and a non-checkpoint byte file given to evaluate) are covered by
tests/models/test_cli.py; this file covers the rest of the contract.
"""

import contextlib
import io
import json
import re
import sys
from pathlib import Path

import pytest

from gripmpc.cli import main
from gripmpc.models import DEFAULT_CHECKPOINT

PAIRS, PER_SET, SETS, DIRECTIONS = 3, 2, 2, 2  # data synth writes 2 sets per setting, both directions
BAD_CSV = (  # a long-form CSV whose second data row (line 3) has a non-numeric time
    "pair,handover,t,fx,fy,fz,tx,ty,tz,grip_giver,grip_taker\n1,1,0.0,1,2,3,4,5,6,7,8\n1,1,abc,1,2,3,4,5,6,7,8\n"
)


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    """A tiny data set written by the command itself: (folder, exit status, what it printed)."""
    out = tmp_path_factory.mktemp("synth")
    argv = ["data", "synth", str(out), "--pairs", str(PAIRS), "--per-set", str(PER_SET), "--settings", "1"]
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):  # capsys is per test; this fixture is per module
        status = main([*argv, "--quiet"])
    return out, status, printed.getvalue()


@pytest.fixture
def bad_csv(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text(BAD_CSV)
    return path


def error_line(capsys) -> str:
    """The ``gripmpc: error: ...`` line main() printed on stderr (logging's warnings are not counted)."""
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("gripmpc: error:")]
    assert len(lines) == 1, lines
    return lines[0]


def test_data_synth_exits_0_and_writes_the_handovers_it_counts(synth):
    out, status, printed = synth
    assert status == 0
    assert printed == f"wrote {PAIRS * SETS * DIRECTIONS * PER_SET} handovers under {out}\n"
    folders = sorted(out.glob("dataset_pairwise/Pair*/Setting1/Set*/handovers*/handover_*"))
    assert len(folders) == PAIRS * SETS * DIRECTIONS * PER_SET  # 24, by hand
    assert all((f / "Wrench_interaction_saved.csv").is_file() for f in folders)


def test_data_info_exits_0_and_reads_every_synthetic_handover(synth, capsys):
    out = synth[0]
    assert main(["data", "info", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["handovers"] == PAIRS * SETS * DIRECTIONS * PER_SET and summary["skipped"] == 0
    assert summary["pairs"] == [1, 2, 3]
    assert summary["directions"] == {"forward": 12, "reverse": 12}


@pytest.mark.parametrize(
    "argv",
    [
        ["data", "info", "{data}", "--bogus"],
        ["data", "synth", "{tmp}/s", "--bogus"],
        ["train", "{data}", "--out", "{tmp}/m", "--bogus"],
        ["evaluate", "{model}", "{data}", "--bogus"],
    ],
    ids=["data-info", "data-synth", "train", "evaluate"],
)
def test_an_unknown_option_exits_2_naming_it(argv, synth, tmp_path, capsys):
    argv = [a.format(data=synth[0], tmp=tmp_path, model=DEFAULT_CHECKPOINT) for a in argv]
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert "unrecognized arguments: --bogus" in capsys.readouterr().err
    assert not (tmp_path / "s").exists() and not (tmp_path / "m").exists()  # nothing was run


def test_a_missing_required_option_exits_2_naming_it(synth, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["train", str(synth[0])])
    assert exit_info.value.code == 2 and "--out" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv",
    [
        ["data", "info", "{missing}"],
        ["train", "{missing}", "--out", "{tmp}/m", "--epochs", "1", "--quiet"],
        ["evaluate", "{model}", "{missing}"],
        ["evaluate", "{missing}", "{data}"],
    ],
    ids=["data-info", "train", "evaluate-data", "evaluate-model"],
)
def test_a_missing_path_exits_2_naming_it(argv, synth, tmp_path, capsys):
    missing = tmp_path / "no_such_data"
    argv = [a.format(missing=missing, data=synth[0], tmp=tmp_path, model=DEFAULT_CHECKPOINT) for a in argv]
    assert main(argv) == 2
    assert str(missing) in error_line(capsys)


@pytest.mark.parametrize("kind", ["folder", "csv"])
def test_evaluate_refuses_a_model_that_is_no_checkpoint(kind, synth, bad_csv, tmp_path, capsys):
    model = tmp_path if kind == "folder" else bad_csv
    assert main(["evaluate", str(model), str(synth[0])]) == 2
    line = error_line(capsys)
    assert str(model) in line and "checkpoint" in line


def test_a_corrupt_csv_is_skipped_and_counted_by_data_info(bad_csv, capsys):
    assert main(["data", "info", str(bad_csv), "--json"]) == 0  # a summary, not a failure
    summary = json.loads(capsys.readouterr().out)
    assert (summary["handovers"], summary["skipped"]) == (0, 1)
    assert summary["skipped_reasons"] == {"unreadable file": 1}


def test_a_corrupt_csv_with_strict_exits_2_naming_file_line_and_column(bad_csv, capsys):
    assert main(["data", "info", str(bad_csv), "--strict"]) == 2
    assert error_line(capsys) == f"gripmpc: error: {bad_csv}: line 3, column 't': 'abc' is not a number"


@pytest.mark.parametrize(
    "argv",
    [["train", "{csv}", "--out", "{tmp}/m", "--epochs", "1", "--quiet"], ["evaluate", "{model}", "{csv}"]],
    ids=["train", "evaluate"],
)
def test_train_and_evaluate_on_a_corrupt_csv_exit_2_naming_it(argv, bad_csv, tmp_path, capsys):
    argv = [a.format(csv=bad_csv, tmp=tmp_path, model=DEFAULT_CHECKPOINT) for a in argv]
    assert main(argv) == 2
    line = error_line(capsys)
    assert str(bad_csv) in line and "no usable handover" in line and "unreadable file" in line
    assert not (tmp_path / "m" / "forecaster.npz").exists()


def test_data_synth_into_a_file_exits_2_naming_it(tmp_path, capsys):
    target = tmp_path / "afile"
    target.write_text("")
    assert main(["data", "synth", str(target), "--pairs", "1", "--per-set", "1", "--quiet"]) == 2
    assert str(target) in error_line(capsys)


@pytest.mark.parametrize(("option", "value"), [("--pairs", "0"), ("--settings", "5")])
def test_data_synth_bad_values_exit_2_naming_the_field(option, value, tmp_path, capsys):
    assert main(["data", "synth", str(tmp_path / "s"), option, value, "--quiet"]) == 2
    assert option.lstrip("-") in error_line(capsys)


class _ClosedPipe(io.StringIO):
    """stdout of ``gripmpc ... | head`` once head has exited."""

    def write(self, text):
        raise BrokenPipeError


def test_a_closed_stdout_pipe_is_not_an_error(synth, monkeypatch):
    """``gripmpc data info DATA | head``: the reader went away; exit 0, and stdout is dropped (None) so the
    interpreter's final flush cannot raise again."""
    monkeypatch.setattr("sys.stdout", _ClosedPipe())
    assert main(["data", "info", str(synth[0])]) == 0
    assert sys.stdout is None


@pytest.mark.parametrize(
    "command",
    [["simulate"], ["campaign", "robustness", "--runs", "1"], ["data", "synth"]],
    ids=["simulate", "campaign", "data-synth"],
)
@pytest.mark.parametrize("inside", [False, True], ids=["the-folder", "a-parent"])
def test_an_output_folder_where_a_file_stands_is_named_with_what_is_wrong(command, inside, tmp_path, capsys):
    """The output folder (or one of its parents) is a file: exit 2, one line naming the path, no errno."""
    stands = tmp_path / "results"
    stands.write_text("not a folder")
    out = stands / "run" if inside else stands
    argv = [*command, str(out)] if command[0] == "data" else [*command, "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    # the path it tried to make: the folder, or one inside it (data synth makes its sets' folders first)
    line = re.fullmatch(
        r"gripmpc: error: (\S+): (File exists|Not a directory): a file stands where a folder must go\n", err
    )
    assert line and Path(line.group(1)).is_relative_to(out), err
    assert stands.read_text() == "not a folder"


def test_evaluate_prints_the_command_that_reproduces_it_with_every_option(synth, tmp_path, capsys):
    """Every option that changes the figures is in the printed ``reproduce:`` line, spelled as given (the
    masses last: they take every value that follows); re-running that line gives the same JSON."""
    data = synth[0]
    argv = [
        "evaluate", str(DEFAULT_CHECKPOINT), str(data), "--settings", "1", "--mass-kg", "0.8",
        "--directions", "forward", "--exclude", "*nothing*", "--exclude", "*none*", "--test-pairs", "3",
        "--baselines-from", str(data), "--seed", "4", "--masses", "0.8",
    ]  # fmt: skip
    first, second = tmp_path / "a.json", tmp_path / "b.json"
    assert main([*argv, "--json", str(first)]) == 0
    printed = capsys.readouterr().out.strip().splitlines()[-1]
    assert printed == "reproduce: gripmpc " + " ".join(argv)
    assert main([*printed.split()[2:], "--json", str(second)]) == 0
    assert json.loads(first.read_text()) == json.loads(second.read_text())
    assert first.read_text().splitlines()[1].startswith('  "')  # indented JSON
