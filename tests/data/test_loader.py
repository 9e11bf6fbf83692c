"""load_handovers on Handovers@RPL trees, zips and folders: layout, options, skipping and errors."""

import json
import logging
import shutil
import zipfile

import numpy as np
import pytest
from data_helpers import SAMPLE, copy_sample, zip_folder

from gripmpc.cli import main
from gripmpc.data import DataError, load_handovers


def _tree(root):
    """A small dataset_pairwise/ tree from the real sample, in every layout variant the data set uses."""
    d = root / "dataset_pairwise"
    copy_sample(d / "Pair1/Setting1/Set1/handovers_P1_S1_new/h1")
    copy_sample(d / "Pair1/Setting1/Set1/handovers_reverse_P1_S1/h1")
    copy_sample(d / "Pair1/Setting2/Set3/handovers_P1_S3/h1")
    tmp = copy_sample(root / "staging")
    (d / "Pair2/Setting1/Set2").mkdir(parents=True)
    zip_folder(tmp, d / "Pair2/Setting1/Set2/handovers_P2_S2.zip", "handovers_P2_S2/h1")
    copy_sample(d / "Pair13_part1/Setting1/Set1/handovers_P13_S1/h1")
    copy_sample(d / "Pair13_part2/Setting1/Set2/handovers_reverse_P13_S2/h1")
    (d / "Pair1/metadata.txt").write_text("pair 1\n")
    shutil.rmtree(tmp)
    return d


def test_tree_default_is_setting_1_both_directions(tmp_path):
    report = load_handovers(_tree(tmp_path))
    assert report.skipped == []
    got = sorted((h.pair, h.setting, h.reverse) for h in report.handovers)
    assert got == [(1, 1, False), (1, 1, True), (2, 1, False), (13, 1, False), (13, 1, True)]
    s = report.summary()
    assert s["pairs"] == [1, 2, 13]  # Pair13_part1 and _part2 are one pair
    assert s["handovers"] == 5 and s["skipped"] == 0 and s["rate_hz"] == 120.0
    json.dumps(s)  # JSON-ready


def test_settings_directions_and_exclude(tmp_path):
    d = _tree(tmp_path)
    assert len(load_handovers(d, settings=(1, 2)).handovers) == 6
    assert [h.setting for h in load_handovers(d, settings=(2,)).handovers] == [2]
    assert all(h.reverse for h in load_handovers(d, directions="reverse").handovers)
    assert len(load_handovers(d, directions="forward").handovers) == 3
    assert {h.pair for h in load_handovers(d, exclude=["Pair13*"]).handovers} == {1, 2}
    assert {h.pair for h in load_handovers(d, exclude=["*.zip"]).handovers} == {1, 13}
    with pytest.raises(ValueError, match="directions"):
        load_handovers(d, directions="sideways")


@pytest.mark.parametrize(
    ("parts", "expected"),
    [
        (("dataset_pairwise", "Pair3", "Setting2", "Set3", "handovers_P3_S3.zip", "h"), (3, 2, False)),
        (("Pair13_part2", "Setting1", "Set2", "handovers_reverse_P13_S2", "h"), (13, 1, True)),
        (("handovers_P1_S1_new.zip", "h"), (1, 1, False)),
        (("handovers_reverse_P7_S5.zip", "h"), (7, 3, True)),  # set 5 -> setting 3
        (("Pair2", "Set4", "take"), (2, 2, False)),
        (("somewhere", "handover_sample"), (0, 0, False)),
    ],
)
def test_path_names_give_pair_setting_and_direction(parts, expected):
    from gripmpc.data.rpl import path_info

    assert path_info(parts) == expected


def test_zip_and_extracted_folder_give_the_same_handover(tmp_path):
    folder = load_handovers(SAMPLE).handovers[0]
    z = zip_folder(SAMPLE, tmp_path / "handovers_P4_S1.zip", "handovers_P4_S1/take_07")
    (h,) = load_handovers(z).handovers
    assert h.pair == 4 and not h.reverse
    np.testing.assert_array_equal(h.wrench, folder.wrench)
    np.testing.assert_array_equal(h.grip_giver, folder.grip_giver)
    assert "take_07" in h.source


def test_corrupt_member_of_a_zip_is_skipped_and_the_rest_loads(tmp_path):
    z = tmp_path / "handovers_P4_S1.zip"
    with zipfile.ZipFile(z, "w") as zf:  # stored, so that a flipped byte is a CRC error
        for name in ("a", "b"):
            for f in sorted(SAMPLE.iterdir()):
                zf.write(f, f"handovers_P4_S1/{name}/{f.name}")
    data = bytearray(z.read_bytes())
    with zipfile.ZipFile(z) as zf:
        info = zf.getinfo("handovers_P4_S1/b/Wrench_taker_saved.csv")
    at = info.header_offset + 30 + len(info.filename) + 1000
    data[at] = ord("7") if data[at] != ord("7") else ord("8")
    z.write_bytes(bytes(data))
    report = load_handovers(z)
    assert len(report.handovers) == 1 and report.skipped_reasons == {"unreadable file": 1}
    assert "Wrench_taker_saved.csv: cannot read" in report.skipped[0][1]


def test_extracted_folder_beside_its_zip_is_read_once(tmp_path):
    s = tmp_path / "Pair3/Setting1/Set1"
    copy_sample(s / "handovers_P3_S1/h1")
    zip_folder(s / "handovers_P3_S1/h1", s / "handovers_P3_S1.zip", "handovers_P3_S1/h1")
    assert len(load_handovers(tmp_path).handovers) == 1


def test_bad_handovers_are_skipped_with_reasons_and_loading_goes_on(tmp_path, caplog):
    d = _tree(tmp_path)
    copy_sample(d / "Pair5/Setting1/Set1/handovers_P5_S1/short", rows=slice(300, 801))  # 100 rows before t=0
    copy_sample(d / "Pair5/Setting1/Set1/handovers_P5_S1/idle", rows=slice(100, 220))  # noise only
    bad = copy_sample(d / "Pair5/Setting1/Set1/handovers_P5_S1/bad")
    text = (bad / "Wrench_taker_saved.csv").read_text().splitlines()
    text[10] = "0.1,0.2,oops,0,0,0"
    (bad / "Wrench_taker_saved.csv").write_text("\n".join(text) + "\n")
    (d / "Pair5/Setting1/Set2").mkdir(parents=True)
    (d / "Pair5/Setting1/Set2/handovers_P5_S2.zip").write_text("not a zip")
    with caplog.at_level(logging.WARNING):
        report = load_handovers(d)
    assert len(report.handovers) == 5
    assert report.skipped_reasons == {
        "too short before t = 0 (needs 1.25 s)": 1,
        "no valid grip crossing": 1,
        "unreadable file": 2,
    }
    reasons = dict(report.skipped)
    bad_reason = next(r for s, r in reasons.items() if s.endswith("bad"))
    assert "Wrench_taker_saved.csv: line 11, column 'Fz'" in bad_reason and "'oops'" in bad_reason
    assert any("not a readable zip" in r for r in reasons.values())
    assert len([r for r in caplog.records if r.levelno == logging.WARNING]) == 4
    assert report.summary()["skipped"] == 4
    assert "unreadable file" in report.format_summary()
    with pytest.raises(DataError):
        load_handovers(d, strict=True)


def test_strict_raises_on_an_unusable_but_readable_handover(tmp_path):
    d = tmp_path / "Pair1/Setting1/Set1/handovers_P1_S1"
    copy_sample(d / "ok")
    copy_sample(d / "short", rows=slice(0, 440))  # 40 rows after the crossing
    assert load_handovers(tmp_path).skipped_reasons == {"too short after t = 0 (needs 583.33 ms)": 1}
    with pytest.raises(DataError, match=r"short: too short after t = 0"):
        load_handovers(tmp_path, strict=True)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda lines: lines[:1], "header only, no data rows"),
        (lambda lines: [], "empty file"),
        (lambda lines: ["Fx,Fy,Tx,Ty,Tz", *lines[1:]], "line 1: missing column 'Fz'"),
        (lambda lines: [*lines[:5], "1,2,3", *lines[6:]], "line 6: expected 6 cells"),
        (
            lambda lines: [*lines[:7], "1,2,abc,4,5,6", *lines[8:]],
            "line 8, column 'Fz': 'abc' is not a number",
        ),
        (lambda lines: [*lines[:7], "1,nan,3,4,5,6", *lines[8:]], "line 8, column 'Fy': nan is not finite"),
        (
            lambda lines: [*lines[:9], "1,2,3,4,5,-inf", *lines[10:]],
            "line 10, column 'Tz': -inf is not finite",
        ),
    ],
)
def test_each_bad_file_is_a_data_error_naming_file_line_and_column(tmp_path, edit, message):
    folder = copy_sample(tmp_path / "h")
    f = folder / "Wrench_interaction_saved.csv"
    lines = f.read_text().splitlines()
    f.write_text("\n".join(edit(lines)) + "\n")
    report = load_handovers(folder)
    assert report.handovers == [] and report.skipped_reasons == {"unreadable file": 1}
    with pytest.raises(DataError, match="Wrench_interaction_saved.csv") as e:
        load_handovers(folder, strict=True)
    assert message in str(e.value)


def test_files_of_different_lengths_are_cut_to_the_shortest_with_a_warning(tmp_path, caplog):
    folder = copy_sample(tmp_path / "h")
    f = folder / "Wrench_giver_saved.csv"
    f.write_text("\n".join(f.read_text().splitlines()[:-10]) + "\n")
    with caplog.at_level(logging.WARNING):
        (h,) = load_handovers(folder).handovers
    assert "files differ in length" in caplog.text
    assert len(h.t) == 790


def test_missing_file_and_missing_path_and_not_a_zip(tmp_path):
    folder = copy_sample(tmp_path / "h")
    (folder / "Wrench_giver_saved.csv").unlink()
    with pytest.raises(DataError, match="missing file Wrench_giver_saved.csv"):
        load_handovers(folder, strict=True)
    with pytest.raises(DataError, match="no such file"):
        load_handovers(tmp_path / "nope")
    z = tmp_path / "handovers_P1_S1.zip"
    z.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(DataError, match="not a readable zip"):
        load_handovers(z)
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="no handover data found"):
        load_handovers(tmp_path / "empty")


def test_cli_data_info_json_and_table(tmp_path, capsys):
    d = _tree(tmp_path)
    assert main(["data", "info", str(d), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["pairs"] == [1, 2, 13] and s["handovers"] == 5 and s["skipped"] == 0
    assert s["skipped_reasons"] == {} and s["rate_hz"] == 120.0
    assert s["duration_s"]["median"] == pytest.approx(800 / 120, abs=0.02)
    assert main(["data", "info", str(d), "--settings", "1,2", "--directions", "forward"]) == 0
    out = capsys.readouterr().out
    assert "4 loaded" in out and "1 (0.8 kg)" in out and "2 (1.8 kg)" in out
    assert main(["data", "info", str(tmp_path / "missing")]) == 2
    assert "no such file" in capsys.readouterr().err
