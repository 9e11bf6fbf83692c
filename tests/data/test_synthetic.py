"""The synthetic generator: layout, determinism, and physics/statistics checked against the human study."""

import json

import numpy as np
import pytest
from data_helpers import SAMPLE

from gripmpc.cli import main
from gripmpc.data import (
    SynthConfig,
    find_crossing,
    load_handovers,
    make_handover,
    synthesize_handover,
    write_synthetic,
)
from gripmpc.data.synthetic import GRAVITY

CONFIG = SynthConfig(pairs=4, per_set=2, settings=(1, 2), seed=5)


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    n = write_synthetic(out, CONFIG, progress=False)
    return out, n, load_handovers(out, settings=(1, 2))


def test_layout_is_handovers_rpl(synth):
    out, n, report = synth
    assert n == 4 * 2 * 2 * 2 * 2
    d = out / "dataset_pairwise"
    assert (d / "Pair1/metadata.txt").is_file()
    assert (d / "Pair1/Setting1/Set1/handovers_P1_S1_new/handover_001/Wrench_interaction_saved.csv").is_file()
    assert (d / "Pair3/Setting2/Set4/handovers_reverse_P3_S4/handover_002/baton_pose_saved.csv").is_file()
    f = d / "Pair2/Setting1/Set2/handovers_P2_S2/handover_001"
    for name in ("Wrench_giver_saved.csv", "Wrench_taker_saved.csv", "Wrench_interaction_saved.csv"):
        lines = (f / name).read_text().splitlines()
        assert lines[0] == "Fx,Fy,Fz,Tx,Ty,Tz" and len(lines) == 802
    assert (f / "baton_pose_saved.csv").read_text().splitlines()[0] == "x,y,z,q0,q1,q2,q3"
    assert json.loads((out / "config.json").read_text())["seed"] == 5
    assert report.summary()["handovers"] == n and report.skipped == []
    assert report.summary()["pairs"] == [1, 2, 3, 4]


def test_pair_13_is_split_like_the_data_set_and_read_as_one_pair(tmp_path):
    n = write_synthetic(tmp_path, SynthConfig(pairs=13, per_set=1, settings=(1,)), progress=False)
    d = tmp_path / "dataset_pairwise"
    assert (d / "Pair13_part1/Setting1/Set1").is_dir() and (d / "Pair13_part2/Setting1/Set2").is_dir()
    report = load_handovers(tmp_path, exclude=["Pair[1-9]", "Pair1[0-2]"])
    assert report.summary()["pairs"] == [13] and len(report.handovers) == 4 and n == 52


def test_deterministic_for_a_seed_and_different_across_seeds():
    a = synthesize_handover(CONFIG, 2, 3, True, 1)
    b = synthesize_handover(CONFIG, 2, 3, True, 1)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])
    c = synthesize_handover(SynthConfig(seed=6), 2, 3, True, 1)
    assert not np.allclose(a["Wrench_interaction_saved.csv"], c["Wrench_interaction_saved.csv"])


def test_zipped_equals_extracted(tmp_path):
    cfg = SynthConfig(pairs=1, per_set=2, settings=(2,), seed=1)
    write_synthetic(tmp_path / "z", cfg, zipped=True, progress=False)
    write_synthetic(tmp_path / "f", cfg, zipped=False, progress=False)
    assert list((tmp_path / "z/dataset_pairwise/Pair1/Setting2/Set3").glob("*.zip"))
    z = load_handovers(tmp_path / "z", settings=(2,)).handovers
    f = load_handovers(tmp_path / "f", settings=(2,)).handovers
    assert len(z) == len(f) == 8
    for hz, hf in zip(z, f, strict=True):
        np.testing.assert_array_equal(hz.wrench, hf.wrench)


def test_crossing_is_found_near_row_400_of_the_raw_files():
    for pair, set_number, reverse, i in [
        (1, 1, False, 0),
        (2, 3, True, 1),
        (3, 2, False, 4),
        (4, 4, True, 2),
    ]:
        tables = synthesize_handover(CONFIG, pair, set_number, reverse, i)
        giver = -tables["Wrench_giver_saved.csv"][:, 2]
        taker = -tables["Wrench_taker_saved.csv"][:, 2]
        assert abs(find_crossing(giver, taker) - 400) <= 3


def _by_setting(report, setting):
    return [h for h in report.handovers if h.setting == setting]


def _first_after(h, mask):
    idx = np.flatnonzero(mask[h.zero_index :])
    return h.t[h.zero_index + idx[0]] if len(idx) else np.nan


def test_grip_levels_follow_the_sample_and_grow_with_mass(synth):
    report = synth[2]
    hold = {
        s: [np.mean(h.grip_giver[h.hold_end_index - 12 : h.hold_end_index]) for h in _by_setting(report, s)]
        for s in (1, 2)
    }
    assert 15 < np.median(hold[1]) < 23  # sample: 18–20 N carrying 0.8 kg
    assert np.median(hold[2]) > np.median(hold[1]) + 8  # 1.8 kg: larger grip
    taker = [np.mean(h.grip_taker[h.zero_index + 60 : h.zero_index + 70]) for h in _by_setting(report, 1)]
    assert 25 < np.median(taker) < 42  # sample: 32–38 N after the handover
    at_zero = [h.grip_giver[h.zero_index] for h in _by_setting(report, 1)]
    assert 5 < np.median(at_zero) < 13  # sample: ≈8.3 N at the crossing


def test_release_timing_matches_the_study(synth):
    report = synth[2]
    ones = _by_setting(report, 1)
    released = [_first_after(h, h.grip_giver < 0.5) for h in ones]
    assert 0.15 < np.nanmedian(released) < 0.35  # sample: < 0.5 N about 250 ms after the crossing
    start = []
    for h in ones:
        hold = np.mean(h.grip_giver[h.hold_end_index - 12 : h.hold_end_index])
        above = np.flatnonzero(h.grip_giver[: h.zero_index] >= 0.9 * hold)
        start.append(h.t[above[-1]])
    assert -0.35 < np.median(start) < -0.1  # sample: starts falling about 250 ms before
    taker_on = [h.t[h.hold_end_index] for h in ones]
    assert -0.45 < np.median(taker_on) < -0.1  # sample: taker > 1 N at -0.21 s
    # Heavier baton: longer transfer (taker on -> giver off).
    dur = {
        s: np.median(
            [_first_after(h, h.grip_giver < 0.5) - h.t[h.hold_end_index] for h in _by_setting(report, s)]
        )
        for s in (1, 2)
    }
    assert dur[2] > dur[1] + 0.05


def test_tared_fy_rises_by_the_weight_share_and_raw_offsets_scale_with_mass(synth):
    report = synth[2]
    cfg = CONFIG
    for setting, mass in ((1, 0.8), (2, 1.8)):
        hs = _by_setting(report, setting)
        weight = mass * GRAVITY
        rise = [h.tared_wrench[h.zero_index + 80 : h.zero_index + 90, 1].mean() for h in hs]
        expected = (cfg.shear_giver + cfg.shear_taker) * weight  # sample: ≈6.3 N of 7.85 N
        assert np.median(rise) == pytest.approx(expected, rel=0.15)
        forward = [h.tare[1] for h in hs if not h.reverse]  # sample: -2.2 N giver-only, +4.3 N taker-only
        assert np.median(forward) == pytest.approx(-cfg.shear_giver * weight, rel=0.25)
        reverse = [h.tare[1] for h in hs if h.reverse]  # sign-transformed: the other half's shear
        assert np.median(reverse) == pytest.approx(-cfg.shear_taker * weight, rel=0.25)
    # Frame convention: tared f_y ≈ 0 in the giver-only hold, then rising in the mean as the taker takes over.
    hs = _by_setting(report, 1)
    mean_fy = np.mean([h.tared_wrench[h.zero_index - 40 : h.zero_index + 60, 1] for h in hs], axis=0)
    assert abs(mean_fy[0]) < 0.5 and np.all(np.diff(mean_fy[20::10]) > 0.2)


def test_giver_grip_falls_as_the_load_share_rises(synth):
    """Giver grip ≈ a − b·share during the transfer (sample: 16.0 − 23.5·s N): strongly anti-correlated."""
    report = synth[2]
    r = []
    for h in _by_setting(report, 1):
        sl = slice(h.zero_index - 12, h.zero_index + 18)  # -100 ms .. +150 ms
        r.append(np.corrcoef(h.grip_giver[sl], h.tared_wrench[sl, 1])[0, 1])
    assert np.median(r) < -0.9


def test_sensor_floor_noise_and_quantisation(synth):
    report = synth[2]
    h = report.handovers[0]
    tables = synthesize_handover(CONFIG, 1, 1, False, 0)
    grip = -tables["Wrench_taker_saved.csv"][:100, 2]  # taker idle before the handover
    steps = np.diff(np.unique(grip))
    np.testing.assert_allclose(steps / 0.13624, np.round(steps / 0.13624), atol=1e-3)  # 0.136 N quantum
    assert 0.05 < grip.std() < 0.25 and 0.05 < grip.mean() < 0.6  # idle 0.1–0.4 N, ≈0.15 N noise
    tail = h.grip_giver[h.zero_index + 150 :]  # giver has let go
    assert tail.max() < 1.0


def test_cli_synth_writes_and_info_reads(tmp_path, capsys):
    assert (
        main(["data", "synth", str(tmp_path), "--pairs", "1", "--per-set", "1", "--settings", "1", "--quiet"])
        == 0
    )
    assert "wrote 4 handovers" in capsys.readouterr().out
    assert main(["data", "info", str(tmp_path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["handovers"] == 4


def test_bad_config_names_the_field(tmp_path):
    with pytest.raises(ValueError, match="pairs"):
        write_synthetic(tmp_path, SynthConfig(pairs=0), progress=False)
    with pytest.raises(ValueError, match="settings"):
        write_synthetic(tmp_path, SynthConfig(settings=(4,)), progress=False)
    with pytest.raises(ValueError, match="release_share"):
        write_synthetic(tmp_path, SynthConfig(release_share=(0.9, 0.5)), progress=False)
    # numpy's "expected non-negative integer", naming neither the field nor --seed
    with pytest.raises(ValueError, match=r"^seed: expected an integer >= 0, got -1$"):
        write_synthetic(tmp_path, SynthConfig(seed=-1), progress=False)


def test_future_giver_grip_is_learnable_from_the_wrench_but_not_trivially():
    """A ridge regression on the tared wrench before t_e (the paper's windows, t_e in [-250, 0] ms) predicts
    the next 70 grip samples of held-out pairs clearly better than the mean trajectory — and not perfectly."""
    cfg = SynthConfig(seed=11)
    rng = np.random.default_rng(0)
    x, y, pair = [], [], []
    for p in range(1, 14):
        for set_number, reverse, i in [(1, False, 0), (1, True, 0), (2, False, 1), (2, True, 1)]:
            tables = synthesize_handover(cfg, p, set_number, reverse, i)
            h = make_handover(
                tables["Wrench_interaction_saved.csv"],
                -tables["Wrench_giver_saved.csv"][:, 2],
                -tables["Wrench_taker_saved.csv"][:, 2],
                rate_hz=cfg.rate_hz,
                pair=p,
            )
            w = h.tared_wrench
            for te in h.zero_index - rng.integers(0, 31, size=4):
                x.append(w[te - 60 : te + 1 : 10].ravel())
                y.append(h.grip_giver[te : te + 70])
                pair.append(p)
    x, y, test = np.array(x), np.array(y), np.array(pair) >= 12
    mu, sd, y_mean = x[~test].mean(0), x[~test].std(0) + 1e-9, y[~test].mean(0)
    a = (x - mu) / sd
    coef = np.linalg.solve(
        a[~test].T @ a[~test] + 100.0 * np.eye(a.shape[1]), a[~test].T @ (y[~test] - y_mean)
    )
    rmse_ridge = np.sqrt(np.mean((a[test] @ coef + y_mean - y[test]) ** 2))
    rmse_const = np.sqrt(np.mean((y_mean - y[test]) ** 2))
    assert rmse_ridge < 0.8 * rmse_const
    assert rmse_ridge > 0.5  # not a deterministic function of W: noise, styles, unobserved grip margins


def _lead_of_release_over_load(h, mass):
    """Time [s] from the giver's grip falling below 90 % of the hold to tared f_y passing 10 % of weight."""
    hold = np.mean(h.grip_giver[h.hold_end_index - 12 : h.hold_end_index])
    above = np.flatnonzero(h.grip_giver[: h.zero_index] >= 0.9 * hold)
    release = h.t[above[-1] + 1]
    loaded = h.t[
        h.hold_end_index + np.flatnonzero(h.tared_wrench[h.hold_end_index :, 1] > 0.1 * mass * GRAVITY)[0]
    ]
    return loaded - release


def test_giver_release_anticipates_the_load_transfer_as_in_the_sample(synth):
    real = load_handovers(SAMPLE).handovers[0]
    lead_real = _lead_of_release_over_load(real, 0.8)
    assert 0.05 < lead_real < 0.25  # the sample: the giver lets go ≈130 ms before f_y shows the taker's load
    leads = [_lead_of_release_over_load(h, 0.8) for h in _by_setting(synth[2], 1)]
    assert 0.05 < np.median(leads) < 0.25
