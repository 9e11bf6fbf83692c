"""Hypothesis properties: any window inside the bounds reads exactly its samples; streaming = whole window."""

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from models_fixtures import make_handover

from gripmpc.models import Checkpoint, GripForecaster, GripLSTM, Normalizer, TrainConfig, window_bounds
from gripmpc.models.windows import cut_segments, gather

BOUNDS = window_bounds(TrainConfig())
HANDOVERS = [make_handover(1, k) for k in range(3)]
SEGMENTS = cut_segments(HANDOVERS, BOUNDS)
torch.manual_seed(11)
FORECASTER = GripForecaster(
    Checkpoint.from_module(GripLSTM(), Normalizer(np.zeros(6), np.full(6, 0.5), grip_mean=10.0, grip_std=5.0))
)


@settings(max_examples=60, deadline=None)
@given(
    windows=st.lists(
        st.tuples(st.integers(0, 2), st.integers(-30, 0), st.integers(-150, -32)), min_size=1, max_size=8
    )
)
def test_every_window_reads_exactly_its_samples(windows):
    index, e, o = (np.array(v) for v in zip(*windows, strict=True))
    x, lengths, y = gather(SEGMENTS, index, e, o)
    for k, (i, end, start) in enumerate(windows):
        h, z = HANDOVERS[i], HANDOVERS[i].zero_index
        assert lengths[k] == end - start + 1
        np.testing.assert_array_equal(x[k, : lengths[k]], h.tared_wrench[z + start : z + end + 1])
        np.testing.assert_array_equal(y[k], h.grip_giver[z + end : z + end + 70])


@settings(max_examples=15, deadline=None)
@given(window=arrays(float, st.tuples(st.integers(1, 60), st.just(6)), elements=st.floats(-20, 20)))
def test_streaming_equals_the_whole_window_for_any_window(window):
    FORECASTER.reset()
    for w in window:
        streamed = FORECASTER.update(w)
    np.testing.assert_allclose(streamed, FORECASTER.predict(window), rtol=0, atol=1e-5)
    assert np.isfinite(streamed).all()
