"""Windowing: the paper's bounds in samples, exact indices of X and Y, padding, skipping short handovers."""

import dataclasses as dc

import numpy as np
import pytest
from models_fixtures import make_handover

from gripmpc.models import TrainConfig, window_bounds
from gripmpc.models.windows import cut_segments, draw_windows, gather, horizon_wrench


def test_paper_bounds_in_samples_at_120_hz():
    b = window_bounds(TrainConfig())
    # t_e in [-250, 0] ms -> samples [-30, 0]; t_o in [-1250, -260] ms -> [-150, -31.2] -> [-150, -32].
    assert (b.e_min, b.e_max, b.o_min, b.o_max, b.horizon) == (-30, 0, -150, -32, 70)
    assert b.max_length == 151  # t_o = -1250 ms .. t_e = 0 inclusive
    assert b.after == 70  # the last output sample is 69 samples after t = 0 (575 ms)


@pytest.mark.parametrize(
    "field, value",
    [("t_e_min_ms", 10.0), ("t_o_min_ms", -200.0), ("t_o_max_ms", -100.0), ("horizon", 0)],
)
def test_bad_bounds_name_the_field(field, value):
    config = dc.replace(TrainConfig(), **{field: value})
    with pytest.raises(ValueError, match=field):
        window_bounds(config)


def test_drawn_offsets_cover_exactly_the_bounds():
    b = window_bounds(TrainConfig())
    index, e, o = draw_windows(3000, b, np.random.default_rng(0), per_handover=2)
    assert index.tolist() == np.repeat(np.arange(3000), 2).tolist()
    assert e.min() == -30 and e.max() == 0
    assert o.min() == -150 and o.max() == -32
    # the times they stand for lie inside the paper's ms ranges
    assert np.all((e * 1000 / 120 >= -250) & (e * 1000 / 120 <= 0))
    assert np.all((o * 1000 / 120 >= -1250) & (o * 1000 / 120 <= -260))


def test_gather_reads_exact_samples_and_pads_after_the_end():
    b = window_bounds(TrainConfig())
    h = make_handover(1, 0)
    seg = cut_segments([h, make_handover(2, 0)], b)
    index, e, o = np.array([0, 1, 0]), np.array([0, -30, -7]), np.array([-150, -32, -100])
    x, lengths, y = gather(seg, index, e, o)
    z = h.zero_index
    assert lengths.tolist() == [151, 3, 94]
    assert x.shape == (3, 151, 6) and y.shape == (3, 70)
    np.testing.assert_array_equal(x[0], h.tared_wrench[z - 150 : z + 1])  # X = W from t_o to t_e inclusive
    np.testing.assert_array_equal(y[0], h.grip_giver[z : z + 70])  # Y = grip over 70 steps from t_e
    np.testing.assert_array_equal(x[2, :94], h.tared_wrench[z - 100 : z - 6])
    np.testing.assert_array_equal(y[2], h.grip_giver[z - 7 : z + 63])
    np.testing.assert_array_equal(
        x[2, 94:], np.repeat(x[2, 93:94], 151 - 94, axis=0)
    )  # padding after the end
    h2 = make_handover(2, 0)
    np.testing.assert_array_equal(x[1, :3], h2.tared_wrench[z - 32 : z - 29])
    np.testing.assert_array_equal(horizon_wrench(seg, index, e)[1], h2.tared_wrench[z - 30 : z + 40])


def test_models_read_the_tared_wrench():
    """The tare is the shared giver_hold_tare: the giver-only hold reads about zero in every segment."""
    b = window_bounds(TrainConfig())
    h = make_handover(3, 1)
    seg = cut_segments([h], b)
    hold = seg.wrench[
        0, h.hold_end_index - 12 - (h.zero_index - 150) : h.hold_end_index - (h.zero_index - 150)
    ]
    np.testing.assert_allclose(hold.mean(axis=0), 0.0, atol=1e-12)
    assert abs(h.wrench[:, 1].mean()) > 0.5  # the raw signal has an offset, so this is not trivially true


def test_short_handovers_are_skipped_with_a_reason():
    b = window_bounds(TrainConfig())
    good = make_handover(1, 0)
    early = make_handover(1, 1, n=400, zero=149)  # one sample short before t = 0
    late = make_handover(1, 2, n=469, zero=400)  # one sample short after (needs zero + 70 <= n)
    just = make_handover(1, 3, n=470, zero=150)  # exactly long enough on both sides
    seg = cut_segments([good, early, late, just], b)
    assert seg.sources == [good.source, just.source]
    assert [s for s, _ in seg.skipped] == [early.source, late.source]
    assert all("too short" in reason for _, reason in seg.skipped)
