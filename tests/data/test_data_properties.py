"""Hypothesis properties: crossing detection against brute force; every synthetic handover loads validly."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gripmpc.data import (
    GRIP_THRESHOLD,
    RATE_HZ,
    SynthConfig,
    crossing_position,
    find_crossing,
    make_handover,
    synthesize_handover,
)


def _brute_force_crossing(g, k, threshold=GRIP_THRESHOLD, half=6):
    """The definition, one candidate at a time, from the end backwards."""
    n = len(g)
    for i in range(n - 2, -1, -1):
        if not (g[i] - k[i] > 0 and g[i + 1] - k[i + 1] <= 0):
            continue
        f = (g[i] - k[i]) / ((g[i] - k[i]) - (g[i + 1] - k[i + 1]))
        level = g[i] + f * (g[i + 1] - g[i])
        lo, hi = max(i - half, 0), min(i + 1 + half, n - 1)
        if level > threshold and g[hi] < g[lo] and k[hi] > k[lo]:
            return i + f
    return None


grips = arrays(float, st.integers(2, 60), elements=st.floats(0.0, 30.0, allow_nan=False, width=32))


@settings(max_examples=300, deadline=None)
@given(g=grips, data=st.data())
def test_crossing_matches_brute_force(g, data):
    k = data.draw(arrays(float, len(g), elements=st.floats(0.0, 30.0, allow_nan=False, width=32)))
    expected = _brute_force_crossing(g, k)
    got = crossing_position(g, k)
    if expected is None:
        assert got is None and find_crossing(g, k) is None
    else:
        assert got is not None and math.isclose(got, expected, abs_tol=1e-9)
        i = find_crossing(g, k)
        assert g[i - 1] > k[i - 1] and g[i] <= k[i]


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    pair=st.integers(1, 13),
    set_number=st.integers(1, 6),
    reverse=st.booleans(),
    index=st.integers(0, 20),
)
def test_every_synthetic_handover_is_valid_and_centred_at_row_400(seed, pair, set_number, reverse, index):
    tables = synthesize_handover(SynthConfig(seed=seed), pair, set_number, reverse, index)
    giver = -tables["Wrench_giver_saved.csv"][:, 2]
    taker = -tables["Wrench_taker_saved.csv"][:, 2]
    assert all(t.shape[0] == 801 and np.isfinite(t).all() for t in tables.values())
    assert abs(find_crossing(giver, taker) - 400) <= 3
    h = make_handover(tables["Wrench_interaction_saved.csv"], giver, taker, rate_hz=RATE_HZ)
    assert h.t[h.zero_index] == 0 and h.zero_index >= 150 and len(h.t) - 1 - h.zero_index >= 70
    assert 1 <= h.hold_end_index < h.zero_index
    assert np.all(giver > -0.5) and np.all(taker > -0.5)  # grip readings are never meaningfully negative
