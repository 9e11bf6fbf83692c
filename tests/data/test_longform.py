"""The long-form CSV: round trip, other sample rates, bad cells and times, skipping one bad handover."""

import numpy as np
import pytest
from data_helpers import SAMPLE

from gripmpc.data import CSV_COLUMNS, DataError, load_handovers, read_csv, write_csv


@pytest.fixture(scope="module")
def sample():
    return load_handovers(SAMPLE).handovers[0]


def test_round_trip_keeps_signals_crossing_and_tare(tmp_path, sample):
    f = tmp_path / "out" / "data.csv"
    rows = write_csv(f, [sample, sample])
    assert rows == 2 * len(sample.t)
    assert f.read_text().splitlines()[0] == ",".join(CSV_COLUMNS)
    back = read_csv(f)
    assert len(back) == 2
    h = back[0]
    assert h.zero_index == sample.zero_index and h.hold_end_index == sample.hold_end_index
    np.testing.assert_allclose(h.wrench, sample.wrench, atol=1e-6)
    np.testing.assert_allclose(h.grip_giver, sample.grip_giver, atol=1e-6)
    np.testing.assert_allclose(h.tare, sample.tare, atol=1e-6)
    report = load_handovers(f)  # the same file through the one entry point
    assert report.summary()["handovers"] == 2


def _write_rows(t, h, pair=7, name="a"):
    wrench = np.stack([np.interp(t, h.t, h.wrench[:, c]) for c in range(6)], axis=1)
    g, k = np.interp(t, h.t, h.grip_giver), np.interp(t, h.t, h.grip_taker)
    lines = [
        f"{pair},{name},{float(ti)!r},{','.join(repr(float(x)) for x in w)},{float(gi)!r},{float(ki)!r}"
        for ti, w, gi, ki in zip(t, wrench, g, k, strict=True)
    ]
    return lines


@pytest.mark.parametrize("rate_hz", [100.0, 240.0, 1000.0])
def test_any_uniform_rate_is_resampled_to_120_hz(tmp_path, sample, rate_hz):
    t = np.arange(sample.t[0] + 0.013, sample.t[-1], 1 / rate_hz)  # offset: no sample at the crossing
    f = tmp_path / "r.csv"
    f.write_text(",".join(CSV_COLUMNS) + "\n" + "\n".join(_write_rows(t, sample)) + "\n")
    (h,) = read_csv(f)
    np.testing.assert_allclose(np.diff(h.t), 1 / 120, atol=1e-12)
    assert h.pair == 7 and h.t[h.zero_index] == 0
    assert h.grip_giver[h.zero_index] == pytest.approx(sample.grip_giver[sample.zero_index], abs=0.6)
    lo = max(-h.zero_index, -sample.zero_index)
    idx = np.arange(lo, 200)
    err = np.abs(h.grip_giver[h.zero_index + idx] - sample.grip_giver[sample.zero_index + idx])
    assert np.median(err) < 0.3  # 100 Hz loses some detail of a 120 Hz original; no shift though


def _csv(tmp_path, sample, mutate):
    t = sample.t[::1]
    lines = [",".join(CSV_COLUMNS), *_write_rows(t, sample, name="good")]
    lines += _write_rows(t, sample, name="bad")
    mutate(lines, len(t))
    f = tmp_path / "m.csv"
    f.write_text("\n".join(lines) + "\n")
    return f


def _set_cell(lines, line_no, column, value):
    i = line_no - 1
    cells = lines[i].split(",")
    cells[CSV_COLUMNS.index(column)] = value
    lines[i] = ",".join(cells)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda L, n: _set_cell(L, n + 20, "fz", "x1"), "column 'fz': 'x1' is not a number"),
        (lambda L, n: _set_cell(L, n + 20, "grip_giver", "nan"), "column 'grip_giver': nan is not finite"),
        (lambda L, n: _set_cell(L, n + 20, "tx", "inf"), "column 'tx': inf is not finite"),
        (lambda L, n: _set_cell(L, n + 20, "t", "-9"), "column 't': time goes backwards"),
        (
            lambda L, n: _set_cell(L, n + 20, "t", L[n + 18].split(",")[2]),
            "column 't': time does not increase",
        ),
        (lambda L, n: _set_cell(L, n + 20, "t", str(float(L[n + 19].split(",")[2]) + 0.0001)), "non-uniform"),
        (lambda L, n: L.__setitem__(n + 19, L[n + 19] + ",9"), "expected 11 cells"),
        (
            lambda L, n: [_set_cell(L, j, "pair", "seven") for j in range(n + 2, 2 * n + 2)],
            "column 'pair': 'seven' is not an integer",
        ),
    ],
)
def test_one_bad_handover_is_skipped_with_file_line_and_column(tmp_path, sample, mutate, message):
    f = _csv(tmp_path, sample, mutate)
    skipped = []
    good = read_csv(f, skipped=skipped)
    assert [h.source.endswith("handover=good") for h in good] == [True]
    assert len(skipped) == 1 and message in skipped[0][1] and str(f) in skipped[0][1]
    if "pair" not in message:
        assert f"line {len(sample.t) + 20}" in skipped[0][1]
    report = load_handovers(f)
    assert report.skipped_reasons == {"unreadable file": 1} and len(report.handovers) == 1
    with pytest.raises(DataError, match=message.split(":")[0]):
        read_csv(f, strict=True)


def test_file_level_errors(tmp_path):
    f = tmp_path / "e.csv"
    f.write_text("")
    with pytest.raises(DataError, match="empty file"):
        read_csv(f)
    f.write_text(",".join(c for c in CSV_COLUMNS if c != "fy") + "\n1,a,0,0,0,0,0,0,0,0\n")
    with pytest.raises(DataError, match="line 1: missing column 'fy'"):
        read_csv(f)
    f.write_text(",".join(CSV_COLUMNS) + "\n")
    with pytest.raises(DataError, match="header only"):
        load_handovers(f)


def test_handover_without_crossing_is_skipped(tmp_path, sample):
    f = _csv(tmp_path, sample, lambda L, n: None)
    lines = f.read_text().splitlines()
    k = CSV_COLUMNS.index("grip_taker")
    lines = [lines[0]] + [
        ",".join(
            c if i != k or not line.split(",")[1] == "bad" else "0.2" for i, c in enumerate(line.split(","))
        )
        for line in lines[1:]
    ]
    f.write_text("\n".join(lines) + "\n")
    report = load_handovers(f)
    assert report.skipped_reasons == {"no valid grip crossing": 1} and len(report.handovers) == 1
