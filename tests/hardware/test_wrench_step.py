"""The wrench receiver's step without a diagram: accepted, duplicated, out of order, late, rejected, stale,
and the stamp unit's check, by hand."""

import math

import numpy as np
import pytest

from gripmpc.hardware.lcm_interface import WRENCH_COUNTS
from gripmpc.hardware.wrench_step import COUNT_FIELDS, SIZE, WrenchParams, WrenchState, wrench_step

PERIOD = 1.0 / 120.0


def _params(**overrides) -> WrenchParams:
    values = dict(
        period=PERIOD,
        stale_after=0.05,
        max_force=200.0,
        max_torque=20.0,
        drift=0.0,
        stamp_s=1e-3,  # stamps in ms
        X=np.eye(6),
        tare=np.zeros(6),
        check_samples=4,
        check_span=0.03,
        misfits=lambda rate: not (0.1 <= rate <= 10.0),
    )
    values.update(overrides)
    return WrenchParams(**values)


def _row(stamp_ms: float, *wrench) -> list[float]:
    return [stamp_ms, *(wrench or (1.0, 2.0, 3.0, 0.1, 0.2, 0.3))]


def _counts(s: WrenchState) -> dict[str, float]:
    return {name: c for name, c in zip(COUNT_FIELDS, s.counts, strict=True) if c}


def test_a_fresh_message_is_held_and_repeats_old_ones_and_absurd_ones_are_counted():
    p = _params()
    s = wrench_step(WrenchState.initial(), np.array([_row(1000.0)]), 1.0, p)
    np.testing.assert_array_equal(s.held, [1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    assert (s.utime, s.sample, s.offset, s.stale) == (1000.0, 1.0, 0.0, 0.0)  # offset: 1.0 s - 1000 ms
    rows = [
        _row(1000.0, 9, 9, 9, 0, 0, 0),  # the same stamp: duplicated
        _row(990.0, 9, 9, 9, 0, 0, 0),  # older: out of order
        _row(1001.0, np.nan, 0, 0, 0, 0, 0),  # non-finite: rejected
        _row(1002.0, 201.0, 0, 0, 0, 0, 0),  # |f| = 201 N > 200 N: rejected
        _row(1003.0, 0, 0, 0, 0, 0, 20.5),  # |tau| = 20.5 N·m > 20 N·m: rejected
    ]
    s = wrench_step(s, np.array(rows), 1.005, p)
    assert _counts(s) == {"accepted": 1, "duplicated": 1, "out_of_order": 1, "rejected": 3}
    np.testing.assert_array_equal(s.held, [1.0, 2.0, 3.0, 0.1, 0.2, 0.3])  # still the first
    assert s.stale == 0.0


def test_the_sensor_frame_sign_and_tare_map_the_wrench():
    X = -np.eye(6)
    X[3:, :3] = -np.array([[0.0, -0.1, 0.0], [0.1, 0.0, 0.0], [0.0, 0.0, 0.0]])  # p_GS = (0, 0, 0.1) m
    p = _params(X=X, tare=np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
    s = wrench_step(WrenchState.initial(), np.array([_row(1000.0, 0, 0, -5.0, 0, 0, 0)]), 1.0, p)
    np.testing.assert_array_equal(s.held, [0.0, 0.0, 4.0, 0.0, 0.0, 0.0])  # -(-5) - 1; no moment: f ∥ p
    s = wrench_step(WrenchState.initial(), np.array([_row(1000.0, 2.0, 0, 0, 0, 0, 0)]), 1.0, p)
    np.testing.assert_allclose(s.held, [-2.0, 0.0, -1.0, 0.0, -0.2, 0.0], atol=1e-15)  # -(p × f)


def test_a_late_message_and_a_stale_event_by_hand():
    p = _params()
    s = wrench_step(WrenchState.initial(), np.array([_row(1000.0)]), 1.0, p)  # offset 0
    s = wrench_step(s, np.array([_row(1040.0)]), 1.1, p)  # taken 1.04 s, 60 ms old > 50 ms: late
    assert _counts(s) == {"accepted": 1, "late": 1, "stale_events": 1}
    assert s.utime == 1040.0 and s.sample == 1.0
    assert s.stale == 1.0 and s.stale_events == 1.0  # the held one is 100 ms old: stale, once
    s = wrench_step(s, np.zeros((0, 7)), 1.11, p)
    assert s.stale_events == 1.0  # still stale: no new event
    s = wrench_step(s, np.array([_row(1110.0)]), 1.11, p)  # fresh again
    assert (s.stale, s.sample) == (0.0, 1.11)
    stale_first = wrench_step(WrenchState.initial(), np.zeros((0, 7)), 1.0, p)
    assert (stale_first.stale, stale_first.stale_events) == (1.0, 0.0)  # nothing accepted yet: no event


def test_the_clock_offset_relaxes_by_the_drift():
    p = _params(drift=1e-2)
    s = wrench_step(WrenchState.initial(), np.array([_row(1000.0)]), 1.0, p)
    s = wrench_step(s, np.zeros((0, 7)), 1.0 + PERIOD, p)
    assert s.offset == pytest.approx(1e-2 * PERIOD, abs=1e-18)


def test_stamps_in_the_wrong_unit_are_caught_after_the_check_and_hold_nothing():
    p = _params()
    s = WrenchState.initial()
    for k in range(4):  # stamps in us read as ms: they advance 1000x faster than they arrive
        t = 1.0 + k * 0.01
        s = wrench_step(s, np.array([_row(t * 1e6)]), t, p)
        if k < 3:
            assert math.isnan(s.rate) and s.mismatch == 0.0 and s.accepted == k + 1
    assert s.rate == pytest.approx(1000.0, rel=1e-9)  # (3e4 counts × 1e-3 s) / 0.03 s
    assert s.mismatch == 1.0 and s.taken == 4.0 and s.accepted == 3.0
    assert np.isnan(s.held).all() and s.sample == -math.inf
    assert (s.stale, s.stale_events) == (1.0, 0.0)  # stale, but not a stale event


def test_the_state_packs_in_its_layout_and_the_step_leaves_it_alone():
    assert COUNT_FIELDS == WRENCH_COUNTS
    p = _params()
    s0 = WrenchState.initial()
    s = wrench_step(s0, np.array([_row(1000.0), _row(1000.0)]), 1.0, p)
    counted = WrenchState(np.zeros(6), *range(1, SIZE - 5))  # every scalar a different number
    assert dict(zip(COUNT_FIELDS, counted.counts, strict=True)) == {
        n: getattr(counted, n) for n in COUNT_FIELDS
    }
    np.testing.assert_array_equal(WrenchState.unpack(counted.pack()).pack(), counted.pack())
    assert s0.utime == -math.inf and np.isnan(s0.held).all()
    v = s.pack()
    assert v.shape == (SIZE,)
    np.testing.assert_array_equal(v[:10], [1.0, 2.0, 3.0, 0.1, 0.2, 0.3, 1000.0, 1.0, 0.0, 0.0])
    np.testing.assert_array_equal(v[10:17], [1, 1, 0, 0, 0, 0, 0])  # accepted, duplicated, ..., restarts
    np.testing.assert_array_equal(v[17:22], [1000.0, 1.0, 1.0, np.nan, 0.0])  # the stamp check
    np.testing.assert_array_equal(v[22:], [0.0, 0.0, 0.0, 0.0, -math.inf])  # no run, no restart
    np.testing.assert_array_equal(WrenchState.unpack(v).pack(), v)
    with pytest.raises(ValueError, match="wrench receiver state: expected 27 values, got 26"):
        WrenchState.unpack(v[:-1])


def test_every_count_accumulates_and_the_limits_are_inclusive_and_on_their_own_parts():
    p = _params()
    s = wrench_step(WrenchState.initial(), np.array([_row(1000.0)]), 1.0, p)
    rows = [
        _row(1000.0),  # duplicated, twice
        _row(1000.0),
        _row(990.0),  # out of order, twice
        _row(980.0),
        _row(1001.0, 200.0, 0, 0, 0, 0, 0),  # |f| = 200 N exactly: plausible
        _row(1002.0, 0, 0, 0, 0, 0, 20.0),  # |tau| = 20 N·m exactly: plausible
        _row(1003.0, 190.0, 0, 0, 60.0, 0, 0),  # |f| 190 N, |tau| 60 N·m: the torque is out, not the force
        _row(1004.0, 199.5, 0, 0, 19.0, 0, 0),  # each within its own limit (together 200.4): plausible
    ]
    s = wrench_step(s, np.array(rows), 1.005, p)
    assert _counts(s) == {"accepted": 4, "duplicated": 2, "out_of_order": 2, "rejected": 1}
    np.testing.assert_array_equal(s.held, [199.5, 0, 0, 19.0, 0, 0])


def test_stale_events_accumulate_and_the_offset_relaxes_every_tick():
    p = _params(drift=0.5)  # 0.5 s/s: 4.17 ms of relaxation per 8.33 ms tick
    s = wrench_step(WrenchState.initial(), np.array([_row(1000.0)]), 1.0, _params())
    s = wrench_step(s, np.zeros((0, 7)), 1.1, p)  # 100 ms old: stale, event 1
    offset = s.offset
    s = wrench_step(s, np.zeros((0, 7)), 1.1 + PERIOD, p)
    assert s.offset == pytest.approx(offset + 0.5 * PERIOD)  # relaxes on, tick by tick
    s = wrench_step(s, np.array([_row(1110.0)]), 1.11, _params())  # fresh again
    s = wrench_step(s, np.zeros((0, 7)), 1.2, _params())  # stale again: event 2
    assert s.stale_events == 2.0


def test_a_message_exactly_stale_after_old_is_used():
    p = _params(stale_after=0.0625, stamp_s=1.0, misfits=lambda rate: False)  # stamps in s, exact in binary
    s = wrench_step(WrenchState.initial(), np.array([_row(1.0)]), 1.0, p)  # offset 0
    s = wrench_step(s, np.array([_row(1.0625)]), 1.125, p)  # 62.5 ms old: exactly the limit, used
    assert _counts(s) == {"accepted": 2} and s.sample == 1.0625
