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


# -- the sender's clock restarts -----------------------------------------------------------------------------
OLD = (1.0, 2.0, 3.0, 0.1, 0.2, 0.3)  # the wrench the old clock's messages carry
NEW = (4.0, 5.0, 6.0, 0.4, 0.5, 0.6)  # and the new clock's


def _stream(s, p, ticks, stamp_ms, wrench=OLD):
    """Step ``s`` on one message a tick at ticks ``ticks`` (t = 100 s + k PERIOD), stamped ``stamp_ms(k)``;
    the states after each tick."""
    out = []
    for k in ticks:
        s = wrench_step(s, np.array([_row(stamp_ms(k), *wrench)]), 100.0 + k * PERIOD, p)
        out.append(s)
    return out


def _healthy(p, n=100):
    """n ticks of a healthy stream stamped on a sender clock 1e5 ms ahead of this one (offset -1e5 ms)."""
    return _stream(WrenchState.initial(), p, range(n), lambda k: 2e5 + k * PERIOD * 1e3)[-1]


def _bound(p, gap_ticks):
    """Ticks from the first message of the new clock to the one that restarts it, from the parameters (by
    hand, one message a tick): the run must hold check_samples messages over check_span s of arrivals, and
    the held wrench (the old clock's, taken ``gap_ticks`` ticks before the new clock's first) must be older
    than stale_after."""
    run = max(p.check_samples - 1, math.ceil(p.check_span / PERIOD - 1e-9))
    stale = math.floor(p.stale_after / PERIOD) + 1 - gap_ticks  # no tie: stale_after is not k PERIOD
    return max(run, stale)


def test_a_restart_from_zero_after_a_gap_recovers_within_the_bound_and_counts_one_restart():
    p = _params(stale_after=0.045)  # 5.4 ticks
    s = _healthy(p)  # ticks 0..99
    gap = 30  # the driver is away 30 ticks (250 ms), then stamps from 0 again
    s = wrench_step(s, np.zeros((0, 7)), 100.0 + 129 * PERIOD, p)  # silence: stale
    assert (s.stale, s.stale_events) == (1.0, 1.0)
    bound = _bound(p, gap)
    assert bound == 4  # the fifth message: 4 ticks = 33 ms >= 30 ms (and >= 4 messages)
    states = _stream(s, p, range(130, 130 + bound + 20), lambda k: (k - 130) * PERIOD * 1e3, NEW)
    for before in states[:bound]:
        assert (before.restarts, before.stale) == (0.0, 1.0)  # the output: NaN
    r = states[bound]
    assert r.restarts == 1.0 and r.stale == 0.0
    np.testing.assert_array_equal(r.held, NEW)
    assert r.utime == pytest.approx(bound * PERIOD * 1e3)
    assert r.offset == pytest.approx(100.0 + 130 * PERIOD)  # the new clock's 0 ms arrived then
    assert r.rate == pytest.approx(1.0) and r.mismatch == 0.0  # the stamp check ran on the run
    assert r.before == pytest.approx(2e5 + 134 * PERIOD * 1e3)  # the old clock at the restart (tick 134)
    assert r.out_of_order == bound  # the run's messages before the one that completed it
    last = states[-1]
    assert _counts(last) == {"accepted": 100 + 20, "out_of_order": bound, "stale_events": 1, "restarts": 1}
    assert last.stale == 0.0 and last.sample == pytest.approx(100.0 + (130 + bound + 19) * PERIOD)


def test_a_stamp_jump_back_without_a_gap_recovers_at_the_bound_and_the_old_wrench_is_never_aged_anew():
    p = _params(stale_after=0.045)
    s = _healthy(p)
    jump = 3.6e6  # [ms] back an hour
    bound = _bound(p, 1)  # the new clock's first message comes one tick after the old one's last
    assert bound == 5  # stale at the sixth tick after the last old sample: 50 ms > 45 ms
    states = _stream(s, p, range(100, 100 + bound + 10), lambda k: 2e5 - jump + k * PERIOD * 1e3, NEW)
    for k, before in enumerate(states[:bound]):
        assert before.restarts == 0.0 and before.stale == 0.0  # the old wrench, held as for any gap
        np.testing.assert_array_equal(before.held, OLD)
        assert before.out_of_order == k + 1
    assert states[bound].restarts == 1.0 and states[bound].stale == 0.0
    np.testing.assert_array_equal(states[bound].held, NEW)
    assert _counts(states[-1]) == {"accepted": 100 + 10, "out_of_order": bound, "restarts": 1}
    # A straggler of the old clock (sent after its newest sample taken, delayed) after the restart: out of
    # order, not used, the offset kept.
    r = states[-1]
    t = 100.0 + (100 + bound + 10) * PERIOD
    after = wrench_step(r, np.array([_row(2e5 + 99.5 * PERIOD * 1e3, *OLD)]), t, p)
    assert after.out_of_order == r.out_of_order + 1 and after.offset == r.offset + p.drift * PERIOD
    np.testing.assert_array_equal(after.held, NEW)
    assert after.utime == r.utime


def test_a_single_old_packet_and_old_bursts_while_stale_are_out_of_order_and_restart_nothing():
    p = _params(stale_after=0.045)
    s = _healthy(p)
    t0 = 100.0 + 100 * PERIOD
    s = wrench_step(s, np.zeros((0, 7)), t0 + 0.1, p)  # the stream stops: stale
    old = [2e5 + k * PERIOD * 1e3 for k in range(50, 90)]  # stamps the receiver has taken already
    one = wrench_step(s, np.array([_row(old[0] + 0.5)]), t0 + 0.2, p)  # a single late packet
    burst = wrench_step(s, np.array([_row(x) for x in old]), t0 + 0.2, p)  # 40 in order in one tick
    rng = np.random.default_rng(0)
    shuffled = wrench_step(s, np.array([_row(x) for x in rng.permutation(old)]), t0 + 0.2, p)
    trickle = s  # the same old stamps one a tick, in pairs swapped: 50 51 -> 51 50 ... never 3 rising
    for i, x in enumerate(np.array(old).reshape(-1, 2)[:, ::-1].ravel()):
        trickle = wrench_step(trickle, np.array([_row(x)]), t0 + 0.2 + i * PERIOD, p)
    for state, n in ((one, 1), (burst, 40), (shuffled, 40), (trickle, 40)):
        assert state.out_of_order == s.out_of_order + n and state.restarts == 0.0
        assert state.stale == 1.0 and state.utime == s.utime and state.offset >= s.offset


def test_a_rising_run_of_old_packets_restarts_nothing_while_fresh_or_off_the_unit_s_rate():
    p = _params(stale_after=0.045)
    s = _healthy(p)
    # Fresh: every tick a new sample and an old one; the old ones rise one a tick, for 40 ticks.
    fresh = s
    for k in range(100, 140):
        rows = [_row(2e5 + k * PERIOD * 1e3), _row(1e5 + k * PERIOD * 1e3)]
        fresh = wrench_step(fresh, np.array(rows), 100.0 + k * PERIOD, p)
    assert (fresh.out_of_order, fresh.restarts, fresh.accepted) == (40.0, 0.0, 140.0)
    # Stale, the old ones alone, rising one a tick but 0.05 ms apart: 0.006 s of stamps per s, off the unit.
    slow = wrench_step(s, np.zeros((0, 7)), 100.0 + 130 * PERIOD, p)
    for k in range(130, 170):
        slow = wrench_step(slow, np.array([_row(1e5 + k * 0.05)]), 100.0 + k * PERIOD, p)
    assert (slow.out_of_order, slow.restarts, slow.stale) == (40.0, 0.0, 1.0)
    # Stale, old ones at the unit's rate, but each run broken by a repeat of the newest stamp taken.
    broken = wrench_step(s, np.zeros((0, 7)), 100.0 + 130 * PERIOD, p)
    for k in range(130, 170):
        rows = [_row(1e5 + k * PERIOD * 1e3)] + ([_row(broken.utime)] if k % 3 == 2 else [])
        broken = wrench_step(broken, np.array(rows), 100.0 + k * PERIOD, p)
    assert (broken.restarts, broken.stale, broken.duplicated) == (0.0, 1.0, 13.0)


def test_a_restart_in_the_right_unit_ends_a_latched_unit_fault():
    p = _params()
    s = WrenchState.initial()
    for k in range(6):  # us read as ms: caught at the fifth
        s = wrench_step(s, np.array([_row((100.0 + k * PERIOD) * 1e6)]), 100.0 + k * PERIOD, p)
    assert s.mismatch == 1.0 and s.stale == 1.0
    states = _stream(s, p, range(6, 16), lambda k: (k - 6) * PERIOD * 1e3, NEW)  # restarted in ms
    assert [x.restarts for x in states[:5]] == [0.0, 0.0, 0.0, 0.0, 1.0]
    assert states[4].mismatch == 0.0 and states[4].rate == pytest.approx(1.0)
    assert states[-1].stale == 0.0 and states[-1].mismatch == 0.0
    np.testing.assert_array_equal(states[-1].held, NEW)
