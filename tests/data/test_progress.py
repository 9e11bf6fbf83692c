"""One progress rule: a tqdm bar on a terminal, a plain line every few seconds otherwise, nothing if quiet."""

import io

import pytest

from gripmpc.cli import main
from gripmpc.progress import Progress


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_gets_a_line_every_interval_and_one_at_the_end():
    stream, clock = io.StringIO(), FakeClock()
    bar = Progress(10, "train", "epoch", stream=stream, interval_s=5.0, clock=clock)
    for k in range(10):
        clock.now += 2.0  # one step every 2 s: a line at 6 s (step 3), 12 s (6), 18 s (9), then the end
        bar.update(postfix=f"train MSE {k:.3f} N²")
    bar.close()
    lines = stream.getvalue().splitlines()
    assert lines == [
        "train: 3/10 epochs (30 %), 6 s, train MSE 2.000 N²",
        "train: 6/10 epochs (60 %), 12 s, train MSE 5.000 N²",
        "train: 9/10 epochs (90 %), 18 s, train MSE 8.000 N²",
        "train: 10/10 epochs (100 %), 20 s, train MSE 9.000 N²",
    ]
    assert "\r" not in stream.getvalue()


def test_a_terminal_gets_a_bar_and_quiet_gets_nothing():
    tty = Terminal()
    with Progress(4, "synth", "handover", stream=tty) as bar:
        for _ in range(4):
            bar.update()
    assert "\r" in tty.getvalue() and "4/4" in tty.getvalue()  # tqdm redraws in place
    quiet = io.StringIO()
    with Progress(4, "synth", "handover", stream=quiet, enabled=False, interval_s=0.0) as bar:
        bar.update(4)
        bar.write("a message")
    assert quiet.getvalue() == ""
    with pytest.raises(ValueError, match="interval_s"):
        Progress(1, "x", "y", interval_s=-1.0)


def test_data_synth_writes_lines_not_redraws_into_a_log(tmp_path, capsys):
    assert main(["data", "synth", str(tmp_path), "--pairs", "1", "--per-set", "1", "--settings", "1"]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    assert err.strip().splitlines()[-1].startswith("synth: 4/4 handovers (100 %)")
