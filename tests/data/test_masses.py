"""Weight classes: the synthetic generator's 0.8-2.0 kg batons, the reader's masses, and what ``data info``
says it left out.

Expected values come from the generator's physics (hold grip = (8.6 + 1.33 m g) x margin, the middle sensor's
tared f_y at the full transfer = (0.28 + 0.55) m g) or from counting the layout by hand.
"""

import json

import numpy as np
import pytest

from gripmpc.cli import main
from gripmpc.data import SynthConfig, load_handovers, write_synthetic
from gripmpc.data.synthetic import GRAVITY

MASSES = (0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0)
CONFIG = SynthConfig(pairs=3, per_set=1, masses=MASSES, seed=3)


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    out = tmp_path_factory.mktemp("weights")
    n = write_synthetic(out, CONFIG, progress=False)
    return out, n


def test_every_weight_class_is_written_and_read_with_its_mass(weights):
    out, n = weights
    assert n == 3 * 7 * 2 * 2  # pairs x classes x sets x directions x per_set
    root = out / "dataset_pairwise" / "Pair1"
    assert sorted(p.name for p in root.iterdir() if p.is_dir()) == [
        "Mass1.0kg",
        "Mass1.2kg",
        "Mass1.4kg",
        "Mass1.6kg",
        "Mass2.0kg",
        "Setting1",
        "Setting2",
    ]
    report = load_handovers(out, settings=(1, 2), masses=MASSES)
    assert not report.skipped and len(report.handovers) == n
    per_mass = {m: sum(abs(h.mass_kg - m) < 1e-9 for h in report.handovers) for m in MASSES}
    assert per_mass == dict.fromkeys(MASSES, 12)
    assert {h.setting for h in report.handovers if h.mass_kg == 1.8} == {2}
    assert {h.setting for h in report.handovers if h.mass_kg == 1.4} == {0}


def test_heavier_batons_need_more_grip_and_load_the_sensor_in_proportion(weights):
    """Median giver hold grip grows with m (the generator's 8.6 + 1.33 m g N, times the givers' margins), and
    the middle sensor's tared f_y two seconds after the crossing (taker holds alone, still) is
    (0.28 + 0.55) m g = 0.83 m g within the sensor noise, bias and trial spread."""
    report = load_handovers(weights[0], settings=(1, 2), masses=MASSES)
    grip, rise = {}, {}
    for m in MASSES:
        hs = [h for h in report.handovers if abs(h.mass_kg - m) < 1e-9]
        grip[m] = np.median([h.grip_giver[h.hold_end_index - 12 : h.hold_end_index].mean() for h in hs])
        rise[m] = np.median([h.tared_wrench[h.zero_index + 150 : h.zero_index + 170, 1].mean() for h in hs])
    for m in MASSES:
        assert rise[m] == pytest.approx(0.83 * m * GRAVITY, rel=0.15), m
        assert grip[m] == pytest.approx(8.6 + 1.33 * m * GRAVITY, rel=0.3), m
    assert grip[2.0] > grip[1.4] > grip[0.8]
    assert rise[2.0] > rise[1.4] > rise[0.8]


def test_weight_class_files_differ_from_the_published_settings_files(weights):
    """A weight class draws its own stream: the 1.4 kg trials are not the 0.8 kg ones rescaled."""
    out = weights[0] / "dataset_pairwise" / "Pair1"
    a = out / "Setting1" / "Set1" / "handovers_P1_S1_new" / "handover_001" / "Wrench_interaction_saved.csv"
    b = out / "Mass1.4kg" / "Set1" / "handovers_P1_S1" / "handover_001" / "Wrench_interaction_saved.csv"
    wa, wb = np.loadtxt(a, delimiter=",", skiprows=1), np.loadtxt(b, delimiter=",", skiprows=1)
    assert wa.shape == wb.shape == (801, 6)
    assert not np.allclose(wa * 1.4 / 0.8, wb, atol=0.5)


def test_default_read_says_what_it_left_out_and_how_to_include_it(weights, capsys):
    assert main(["data", "info", str(weights[0])]) == 0
    text = capsys.readouterr().out
    assert "12 loaded" in text
    assert "not read      12  setting 2 (1.8 kg)" in text
    assert "not read      12  weight class 1.4 kg" in text
    assert "to read them as well: --settings 1,2 --masses 0.8,1,1.2,1.4,1.6,1.8,2" in text
    assert main(["data", "info", str(weights[0]), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["not_selected"]["weight class 2 kg"] == 12 and summary["handovers"] == 12
    # the hint, applied, reads everything
    assert main(["data", "info", str(weights[0]), "--masses", *map(str, MASSES), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["handovers"] == 84 and summary["not_selected"] == {} and summary["include_hint"] == ""
    assert summary["masses_kg"] == {f"{m:g}": 12 for m in MASSES}


def test_masses_filter_keeps_only_the_listed_classes(weights):
    report = load_handovers(weights[0], masses=(1.4, 1.8), settings=(1, 2))
    assert sorted({h.mass_kg for h in report.handovers}) == [1.4, 1.8]
    assert report.not_selected["setting 1 (0.8 kg)"] == 12
    with pytest.raises(ValueError, match="masses"):
        load_handovers(weights[0], masses=(-1.0,))


def test_real_sample_reads_as_one_handover_without_a_pair_number(capsys):
    """The real sample's path names no pair: the summary must say so, not look like "nothing found"."""
    assert main(["data", "info", "tests/fixtures/handovers_rpl_sample"]) == 0
    text = capsys.readouterr().out
    assert "1 handover(s) whose path names no pair (a lone folder or file; pair 0)" in text
    assert "0 (unknown)" not in text
    assert "1 loaded" in text


def test_unknown_mass_is_given_on_request():
    h = load_handovers("tests/fixtures/handovers_rpl_sample").handovers[0]
    assert h.mass_kg == 0.0
    h = load_handovers("tests/fixtures/handovers_rpl_sample", unknown_mass_kg=0.8).handovers[0]
    assert h.mass_kg == 0.8


def test_synth_rejects_bad_masses(tmp_path):
    with pytest.raises(ValueError, match="masses"):
        write_synthetic(tmp_path, SynthConfig(masses=(0.0,)), progress=False)
    with pytest.raises(ValueError, match="masses"):
        write_synthetic(tmp_path, SynthConfig(masses=(1.0, 1.0)), progress=False)
