"""The release policies' Drake-free step: latch, clock, dropped samples and the load share, by hand."""

import numpy as np
import pytest

from gripmpc.control.policy_step import (
    LoadShareParams,
    LoadShareState,
    PolicyState,
    observe_load_share,
    policy_step,
)

NAN = np.full(6, np.nan)


def _force(fz: float, fx: float = 0.0) -> np.ndarray:
    return np.array([fx, 0.0, fz, 0.0, 0.0, 0.0])


def test_the_latch_and_the_clock_by_hand():
    s = PolicyState()
    s = policy_step(s, _force(7.0), 0.0)
    assert (s.released, s.elapsed) == (0.0, 0.0)
    s = policy_step(s, _force(7.0), np.nan)  # NaN reads 0
    assert s.released == 0.0
    s = policy_step(s, _force(7.0), 0.5)  # >= 0.5 is set: release starts, elapsed 0 on the release tick
    assert (s.released, s.elapsed) == (1.0, 0.0)
    s = policy_step(s, _force(7.0), 0.0)  # latched
    assert (s.released, s.elapsed) == (1.0, 1.0)
    assert policy_step(s, NAN, 1.0) is None  # dropped sample: every state held
    s = policy_step(s, NAN, 1.0, clocked=True)  # only a time-based profile's clock moves
    assert (s.released, s.elapsed) == (1.0, 2.0)
    assert policy_step(PolicyState(), NAN, 1.0, clocked=True) is None  # no clock before release


def test_the_step_leaves_its_state_alone_and_logs_the_start_once(caplog):
    caplog.set_level("INFO", logger="gripmpc.control.policy_step")
    s0 = PolicyState()
    s1 = policy_step(s0, _force(7.0), 1.0, name="Mine")
    policy_step(s1, _force(7.0), 1.0, name="Mine")
    assert (s0.released, s0.elapsed) == (0.0, 0.0)
    assert caplog.messages == ["Mine: release starts"]
    np.testing.assert_array_equal(s1.pack(), [1.0, 0.0])
    with pytest.raises(ValueError, match="release policy memory: expected 2 values, got 3"):
        PolicyState.unpack(np.zeros(3))


PARAMS = LoadShareParams(skip=1, n_cal=2)


def _load_share(*samples, release_at=None, params=PARAMS):
    s = LoadShareState.initial(3)
    observe = lambda state, w, now: observe_load_share(state, w, now, params)  # noqa: E731
    for i, w in enumerate(samples):
        new = policy_step(s, w, 1.0 if release_at is not None and i >= release_at else 0.0, observe=observe)
        s = s if new is None else new  # None: a dropped sample held every state
    return s


def test_the_load_share_calibrates_on_its_window_and_projects_the_load():
    s = _load_share(_force(5.0), _force(8.0), _force(10.0))  # skip 1, then 2 samples: mean of 8 and 10 N
    np.testing.assert_array_equal(s.held, [0.0, 0.0, 9.0])
    np.testing.assert_array_equal(s.buffer[:, 2], [5.0, 8.0, 10.0])  # oldest first
    assert (s.n_valid, s.calibrated, s.share) == (3.0, 1.0, 1.0)  # no share before release
    s = _load_share(_force(5.0), _force(8.0), _force(10.0), _force(4.5, fx=3.0), release_at=3)
    assert s.share == pytest.approx(4.5 * 9.0 / 81.0, abs=1e-15)  # (L · L_hold) / |L_hold|²: the pull is ⟂
    np.testing.assert_array_equal(s.buffer[:, 2], [8.0, 10.0, 4.5])
    dropped = _load_share(_force(5.0), NAN, _force(8.0), NAN, _force(10.0))  # dropouts count for nothing
    np.testing.assert_array_equal(dropped.held, [0.0, 0.0, 9.0])


def test_an_early_release_calibrates_on_the_samples_seen_and_nothing_held_shares_one():
    s = _load_share(_force(6.0), release_at=0)
    np.testing.assert_array_equal(s.held, [0.0, 0.0, 6.0])
    assert (s.released, s.share) == (1.0, 1.0)  # 6 · 6 / 36
    empty = _load_share(_force(0.0), _force(0.0), _force(0.0), _force(3.0), release_at=3)
    assert (empty.calibrated, empty.share) == (1.0, 1.0)  # |L_hold| = 0: the giver keeps holding
    packed = empty.pack()
    assert packed.shape == (2 + 6 + 18,)
    back = LoadShareState.unpack(packed, 3)
    np.testing.assert_array_equal(back.pack(), packed)
    with pytest.raises(ValueError, match="load share memory: expected 26 values, got 25"):
        LoadShareState.unpack(packed[:-1], 3)


def test_every_field_of_the_load_shares_memory_survives_a_round_trip():
    """A dropped sample after release keeps the last share (the policy reads it from memory), and a ramp
    reads its clock: no field may fall back to its default on the way through the state vector."""
    s = LoadShareState.initial(2)
    s.released, s.elapsed, s.n_valid, s.calibrated, s.share = 1.0, 7.0, 40.0, 1.0, 0.37
    s.held = np.array([0.1, 0.2, 7.8])
    s.buffer = np.arange(12.0).reshape(2, 6)
    back = LoadShareState.unpack(s.pack(), 2)
    assert (back.released, back.elapsed, back.n_valid, back.calibrated, back.share) == (
        1.0,
        7.0,
        40.0,
        1.0,
        0.37,
    )
    np.testing.assert_array_equal(back.held, s.held)
    np.testing.assert_array_equal(back.buffer, s.buffer)
    assert PolicyState.unpack(PolicyState(released=1.0, elapsed=7.0).pack()) == PolicyState(1.0, 7.0)
