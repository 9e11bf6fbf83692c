"""Crossing detection, centring and window-length skipping, on the real sample and on hand-made signals."""

import numpy as np
import pytest
from data_helpers import SAMPLE, sample_grips, sample_table

from gripmpc.data import RATE_HZ, crossing_position, find_crossing, load_handovers, make_handover
from gripmpc.data.crossing import NO_CROSSING, TOO_SHORT_AFTER, TOO_SHORT_BEFORE, SkipHandover


def test_real_sample_crossing_is_row_400_with_both_grips_near_8_3_n():
    giver, taker = sample_grips()
    i = find_crossing(giver, taker)
    assert i == 400  # the data set centres its recordings there
    assert giver[i - 1] > taker[i - 1] and giver[i] <= taker[i]
    p = crossing_position(giver, taker)
    level = np.interp(p, np.arange(len(giver)), giver)
    assert level == pytest.approx(8.3, abs=0.3)  # README: both ≈ 8.3 N at the crossing


def test_noise_crossing_near_zero_is_never_taken_even_when_it_is_the_last_one():
    giver, taker = sample_grips()
    idle = slice(100, 220)  # baton on the table: both grips are sensor noise (0.0–0.6 N)
    d = giver[idle] - taker[idle]
    assert np.any((d[:-1] > 0) & (d[1:] <= 0)), "the sample should contain a near-zero noise crossing"
    # Append the idle stretch after the handover, so that the last sign change of giver - taker is noise.
    g2, k2 = np.concatenate([giver, giver[idle]]), np.concatenate([taker, taker[idle]])
    assert find_crossing(g2, k2) == 400
    # And the idle stretch alone has no valid crossing.
    assert find_crossing(giver[idle], taker[idle]) is None


def test_the_last_of_two_real_crossings_wins():
    """A first, aborted exchange followed by the real one: t = 0 is the second crossing."""
    giver, taker = sample_grips()
    first = slice(300, 420)  # the handover up to +0.17 s (both still holding)
    g2, k2 = np.concatenate([giver[first], giver[300:]]), np.concatenate([taker[first], taker[300:]])
    assert find_crossing(g2[:120], k2[:120]) == 100
    assert find_crossing(g2, k2) == 120 + 100


def test_taker_noise_spike_long_before_the_grasp_does_not_end_the_giver_hold():
    h = load_handovers(SAMPLE).handovers[0]
    w, g, k = _raw()
    k = k.copy()
    k[200] = 1.5  # one spike above 1 N, 1.7 s before the crossing
    spiked = make_handover(w, g, k, rate_hz=RATE_HZ)
    assert spiked.hold_end_index == h.hold_end_index
    np.testing.assert_allclose(spiked.tare, h.tare)


def test_crossing_is_interpolated_between_samples():
    i = np.arange(20, dtype=float)
    giver = 20.0 - 2.0 * i  # crosses the taker at i = 5.3: 20 - 2i = 2i - 1.2
    taker = 2.0 * i - 1.2
    assert crossing_position(giver, taker) == pytest.approx(5.3)
    assert find_crossing(giver, taker) == 6


def test_crossing_needs_giver_falling_and_taker_rising():
    i = np.arange(60, dtype=float)
    taker = np.clip(i - 20, 0, 20)  # rises through a giver that keeps holding at 10 N
    giver = np.full(60, 10.0)
    assert find_crossing(giver, taker) is None
    giver_releasing = np.clip(10 - 0.5 * np.clip(i - 25, 0, None), 0, None)
    assert find_crossing(giver_releasing, taker) is not None


def test_centred_handover_has_a_sample_at_t_0_and_the_crossing_there():
    h = load_handovers(SAMPLE).handovers[0]
    assert h.t[h.zero_index] == 0.0
    np.testing.assert_allclose(np.diff(h.t), 1 / RATE_HZ, rtol=0, atol=1e-12)
    assert h.grip_giver[h.zero_index] == pytest.approx(h.grip_taker[h.zero_index])
    assert h.grip_giver[h.zero_index - 1] > h.grip_taker[h.zero_index - 1]
    assert h.grip_giver[h.zero_index + 1] < h.grip_taker[h.zero_index + 1]
    # The README: the taker's grip passes 1 N at -0.21 s.
    assert h.t[h.hold_end_index] == pytest.approx(-0.21, abs=0.01)


def test_tare_on_real_sample_matches_a_hand_computed_giver_hold_mean():
    h = load_handovers(SAMPLE).handovers[0]
    _, taker = sample_grips()
    w = sample_table("Wrench_interaction_saved.csv")
    j = 399  # walk back from the crossing while the taker holds, by hand
    while taker[j - 1] > 1.0:
        j -= 1
    expected = w[j - 12 : j].mean(axis=0)  # 100 ms = 12 samples at 120 Hz
    np.testing.assert_allclose(h.tare, expected, atol=0.05)
    assert h.tare[1] == pytest.approx(-2.0, abs=0.25)  # README: Fy ≈ −2.2 N in the giver-only hold
    # After the handover the tared f_y carries most of the weight of the 0.8 kg baton (7.85 N).
    after = h.tared_wrench[h.zero_index + 60 : h.zero_index + 70, 1].mean()
    assert 0.6 * 7.85 < after < 1.0 * 7.85


def _raw():
    w = sample_table("Wrench_interaction_saved.csv")
    giver, taker = sample_grips()
    return w, giver, taker


def test_window_length_bounds_exactly():
    """1.25 s (150 samples) before and 583.33 ms (70 samples) after t = 0 must exist, not one less."""
    w, g, k = _raw()
    p = crossing_position(g, k)
    first_ok = int(np.floor(p)) - 150  # the output grid starts at p - floor(p): needs floor(p - a) >= 150
    h = make_handover(w[first_ok:], g[first_ok:], k[first_ok:], rate_hz=RATE_HZ)
    assert h.zero_index == 150
    with pytest.raises(SkipHandover) as e:
        make_handover(w[first_ok + 1 :], g[first_ok + 1 :], k[first_ok + 1 :], rate_hz=RATE_HZ)
    assert e.value.reason == TOO_SHORT_BEFORE
    last_ok = int(np.ceil(p)) + 70  # needs the input to reach p + 70
    h = make_handover(w[: last_ok + 1], g[: last_ok + 1], k[: last_ok + 1], rate_hz=RATE_HZ)
    assert len(h.t) - 1 - h.zero_index == 70
    with pytest.raises(SkipHandover) as e:
        make_handover(w[: last_ok - 1], g[: last_ok - 1], k[: last_ok - 1], rate_hz=RATE_HZ)
    assert e.value.reason == TOO_SHORT_AFTER


def test_no_crossing_is_a_skip_reason():
    w, g, _ = _raw()
    with pytest.raises(SkipHandover) as e:
        make_handover(w, g, np.zeros_like(g), rate_hz=RATE_HZ)
    assert e.value.reason == NO_CROSSING


def test_faster_recording_is_resampled_to_120_hz_around_the_same_crossing():
    w, g, k = _raw()
    t120 = np.arange(len(g)) / RATE_HZ
    t480 = np.arange(0, t120[-1], 1 / 480)
    up = [np.interp(t480, t120, x) for x in (g, k)]
    w480 = np.stack([np.interp(t480, t120, w[:, c]) for c in range(6)], axis=1)
    h = make_handover(w480, up[0], up[1], rate_hz=480.0)
    ref = make_handover(w, g, k, rate_hz=RATE_HZ)
    np.testing.assert_allclose(np.diff(h.t), 1 / RATE_HZ, atol=1e-12)
    n = min(len(h.t) - h.zero_index, len(ref.t) - ref.zero_index, 300)
    # Box-averaging over 4 samples smooths a little; the traces agree within a fraction of a newton.
    np.testing.assert_allclose(
        h.grip_giver[h.zero_index : h.zero_index + n],
        ref.grip_giver[ref.zero_index : ref.zero_index + n],
        atol=1.0,
    )
