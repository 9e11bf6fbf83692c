"""taker_step without a diagram: the human taker's phase transitions, with the values computed by hand
(minimum-jerk blend, critically damped grip rise, first-order felt-load filter)."""

import dataclasses as dc
import math
import subprocess
import sys

import numpy as np
import pytest

from gripmpc.sim.taker_step import (
    MEMORY_FIELDS,
    MEMORY_SIZE,
    HumanTakerConfig,
    Segment,
    TakerInputs,
    TakerPhase,
    TakerState,
    clip,
    min_jerk,
    min_jerk_acceleration,
    taker_params,
    taker_step,
)

DT = 1.0 / 120.0
C = HumanTakerConfig()
HAND = np.array([-0.002, C.grasp_height])  # where the default hand touches the baton (x, z of H in W) [m]


def inputs(t, hand=HAND, v_hand=(0.0, 0.0), load=0.0, touching=True) -> TakerInputs:
    """The step's inputs at time t [s]: the hand at ``hand``, a downward ``load`` [N] on touching fingers."""
    return TakerInputs(
        time=t,
        hand_position=np.array(hand, dtype=float),
        hand_velocity=np.array(v_hand, dtype=float),
        touch_force=np.array([0.0, 0.0, -load]),
        touch_points=2.0 if touching else 0.0,
    )


def grasping(phase=TakerPhase.TAKING, **fields) -> TakerState:
    """A taker that touched at 1 s and holds still at HAND with its lift over (a plan that ended at HAND)."""
    base = dict(
        phase=phase,
        grip=30.0,
        plan=Segment.of(1.0, 0.3, HAND, HAND),
        t_first=1.0,
        t_touch=1.0,
        grip_own=C.grip_base,
        felt=5.0,
        feed_forward=6.0,
    )
    base.update(fields)
    return dc.replace(TakerState.initial(C), **base)


def blend(tau: float) -> float:
    """Minimum-jerk blend at the fraction tau of its duration, by hand."""
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def test_the_step_module_loads_no_drake():
    code = "import sys, gripmpc.sim.taker_step; print([m for m in ('pydrake', 'torch') if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_state_packs_and_unpacks_and_the_step_leaves_its_input_alone():
    s = grasping(steady_since=2.0, v_at_abort=np.array([0.1, -0.2]), a_at_abort=np.array([3.0, 4.0]))
    v = s.pack_memory()
    assert v.shape == (MEMORY_SIZE,)
    np.testing.assert_array_equal(v[:6], [1.0, 0.3, *HAND, *HAND])  # the plan's segment first
    assert (v[6], v[8], v[9], v[24]) == (5.0, 2.0, 6.0, C.grip_base)  # felt, steady_since, ff, grip_own
    back = TakerState.unpack(float(s.phase), s.grip, v)
    np.testing.assert_array_equal(back.pack_memory(), v)
    assert (back.phase, back.grip) == (TakerPhase.TAKING, 30.0)
    taker_step(s, inputs(2.0, load=5.0), taker_params())
    np.testing.assert_array_equal(s.pack_memory(), v)  # the step returns a new state
    with pytest.raises(ValueError, match="human taker memory: expected 25 values, got 24"):
        TakerState.unpack(0.0, 0.0, v[:-1])


def test_it_waits_then_reaches_to_bump_the_baton_then_closes_its_fingers():
    p, start = taker_params(), np.array([C.start_x, C.grasp_height])
    s = TakerState.initial(C)
    s, out = taker_step(s, inputs(0.49, hand=start, touching=False), p)
    assert s.phase == TakerPhase.WAITING
    np.testing.assert_array_equal(out.actuation, [0.0, 0.0, p.hand_weight, C.open_force, -C.open_force])
    s, out = taker_step(s, inputs(0.5, hand=start, touching=False), p)
    assert s.phase == TakerPhase.REACHING
    aim = np.array([-C.contact_push / C.stiffness, C.grasp_height])  # 2 mm past the baton's axis
    np.testing.assert_array_equal(s.plan.p1, aim)
    delta = aim - start
    s, out = taker_step(s, inputs(0.6, hand=start, touching=False), p)  # 20 % into the 0.5 s reach
    np.testing.assert_allclose(out.desired_state[[0, 2]], start + delta * blend(0.2), atol=1e-12)
    np.testing.assert_allclose(out.desired_state[5], delta[0] * 30 * 0.04 * 0.64 / 0.5, atol=1e-12)
    a = 60 * 0.2 * 0.8 * 0.6 / 0.25  # d²s/dt² [1/s²] at tau = 0.2
    np.testing.assert_allclose(out.actuation[[0, 2]], [0.9 * delta[0] * a, p.hand_weight], atol=1e-12)
    s, _ = taker_step(s, inputs(0.849, hand=start, touching=False), p)
    assert s.phase == TakerPhase.REACHING
    s, out = taker_step(s, inputs(0.85, hand=start, touching=False), p)  # close_lead 0.15 s before its end
    assert s.phase == TakerPhase.CLOSING and s.grip == C.close_force
    np.testing.assert_array_equal(out.actuation[3:], [-C.close_force, C.close_force])


def test_a_fast_reach_closes_only_over_its_last_30_percent():
    p = taker_params(dc.replace(C, reach_duration=0.3))
    s = dc.replace(TakerState.initial(C), phase=TakerPhase.REACHING, plan=Segment.of(0.5, 0.3, HAND, HAND))
    s, _ = taker_step(s, inputs(0.8 - 0.09 - 1e-6, touching=False), p)
    assert s.phase == TakerPhase.REACHING  # not 0.15 s before its end, 0.3 * 0.3 s
    s, _ = taker_step(s, inputs(0.8 - 0.09 + 1e-6, touching=False), p)
    assert s.phase == TakerPhase.CLOSING


def test_the_grip_rises_after_first_touch_s_shaped_and_it_takes_once_firm():
    p = taker_params()
    w = 3.8897 / C.rise_time
    s = dc.replace(TakerState.initial(C), phase=TakerPhase.CLOSING, grip=C.close_force)
    s = dc.replace(s, plan=Segment.of(0.5, 0.5, HAND + [0.01, 0.0], HAND + [-0.001, 0.0]))
    grips, phases = [], []
    for k in range(49):
        s, _ = taker_step(s, inputs(1.0 + k * DT), p)
        grips.append(s.grip)
        phases.append(s.phase)
    assert s.t_touch == 1.0 and s.t_first == 1.0
    # From the closing squeeze, the error to grip_base decays as (1 + w t) exp(-w t): exact at the ticks.
    for k in (0, 10, 47):
        t = (k + 1) * DT
        expected = C.grip_base - (C.grip_base - C.close_force) * (1 + w * t) * math.exp(-w * t)
        assert grips[k] == pytest.approx(expected, abs=1e-9)
    assert grips[0] - C.close_force < 0.07  # S-shaped: it starts with no slope (19.2 N (w dt)^2 / 2)
    assert grips[47] == pytest.approx(C.grip_base - 0.1 * (C.grip_base - C.close_force), abs=1e-3)  # 90 %
    firm = next(k for k, g in enumerate(grips) if g >= C.firm_fraction * C.grip_base)  # 16 N, no load felt
    assert phases[firm] == TakerPhase.CLOSING and phases[firm + 1] == TakerPhase.TAKING  # the tick after
    assert all(ph == TakerPhase.CLOSING for ph in phases[:firm])
    # once firm it lifts: lift_height over lift_duration from where the plan was
    lifted = taker_step(dc.replace(s, phase=TakerPhase.CLOSING), inputs(2.0), p)[0]
    assert lifted.plan.t0 == 2.0 and lifted.plan.duration == C.lift_duration
    np.testing.assert_allclose(lifted.plan.p1 - lifted.plan.p0, [0.0, C.lift_height], atol=1e-15)


def test_the_felt_load_is_a_first_order_filter_of_the_touch():
    p = taker_params()
    s, _ = taker_step(grasping(felt=0.0), inputs(2.0, load=5.0), p)
    a = 1.0 - math.exp(-DT / C.felt_time_constant)
    assert s.felt == pytest.approx(5.0 * a, rel=1e-12)
    assert s.rate == pytest.approx(a * 5.0 * a / DT, rel=1e-12)


@pytest.mark.parametrize("load, withdraws", [(5.0, True), (0.9 * C.carry_min, False)])
def test_it_withdraws_once_it_feels_it_carries_the_load_steadily_for_dwell(load, withdraws):
    p = taker_params()
    s = grasping(felt=load)
    phases = []
    for k in range(40):
        s, _ = taker_step(s, inputs(2.0 + k / 120.0, load=load), p)
        phases.append(s.phase)
        if s.phase != TakerPhase.TAKING:
            break
    if not withdraws:  # below carry_min it never feels that it carries the baton
        assert phases == [TakerPhase.TAKING] * 40 and math.isnan(s.steady_since)
        return
    assert phases == [TakerPhase.TAKING] * 24 + [TakerPhase.WITHDRAWING]  # steady from 2 s, dwell 0.2 s
    assert s.pull == C.pull_start and s.plan.t0 == 2.2
    np.testing.assert_array_equal(s.plan.p1 - s.plan.p0, [C.withdraw_distance, 0.0])


def test_a_withdrawal_that_is_held_back_tugs_and_one_that_is_free_is_done():
    p = taker_params()
    s = grasping(phase=TakerPhase.WITHDRAWING, plan=Segment.of(2.0, 0.6, HAND, HAND + [0.15, 0.0]), pull=2.0)
    held, out = taker_step(s, inputs(2.3, load=5.0), p)  # the hand stalls where it started
    assert held.phase == TakerPhase.TUGGING
    assert held.pull == pytest.approx(2.0 + C.tug_rate * DT, rel=1e-12)
    lead = held.pull / C.stiffness  # the plan waits for the hand: it leads it by the pull's spring lead
    assert held.plan.at(2.3)[0][0] == pytest.approx(HAND[0] + lead, abs=1e-9)
    # the spring pulls with the pull force exactly (the damper follows the hand), nothing fed forward
    assert out.desired_state[0] == pytest.approx(HAND[0] + lead, rel=1e-12) and out.desired_state[5] == 0.0
    assert out.actuation[0] == 0.0
    end = HAND + [0.15, 0.0]
    free, _ = taker_step(s, inputs(2.6, hand=end, load=5.0), p)
    assert free.phase == TakerPhase.DONE and free.pull == 2.0
    moving, _ = taker_step(s, inputs(2.3, hand=s.plan.at(2.3)[0], v_hand=(0.3, 0.0), load=5.0), p)
    assert moving.phase == TakerPhase.WITHDRAWING


def test_an_abort_at_abort_time_hands_the_load_back_then_lets_go():
    p = taker_params(abort_time=0.5)
    s, _ = taker_step(grasping(), inputs(1.5 - 1e-6, load=5.0), p)
    assert s.phase == TakerPhase.TAKING
    s, _ = taker_step(grasping(), inputs(1.5, load=5.0), p)  # 0.5 s after the first contact at 1 s
    assert s.phase == TakerPhase.ABORTING and s.t_abort == 1.5
    assert s.feed_forward_at_abort == 6.0 and s.feed_forward == 6.0  # the support falls from here
    s, _ = taker_step(s, inputs(1.5 + 0.5 * C.abort_release, load=5.0), p)
    assert s.feed_forward == pytest.approx(3.0, rel=1e-12)  # half-way through its minimum-jerk fall
    assert s.grip == pytest.approx(C.grip_base + C.grip_gain * 5.0, rel=1e-12)  # it follows the load
    # The giver takes the load back: the felt load decays by exp(-dt / tau) a tick, below carry_min / 2
    # (1 N) after ceil(ln 5 / (dt / tau)) = 10 ticks.
    t0 = 1.56
    ticks = []
    for k in range(12):
        before = s.grip
        s, _ = taker_step(s, inputs(t0 + k * DT, load=0.0), p)
        ticks.append(not math.isnan(s.t_given))
        if ticks[-1] and not any(ticks[:-1]):
            assert s.grip_at_given == before  # the grip it lets go from
    assert ticks.index(True) == math.ceil(math.log(5.0) * C.felt_time_constant / DT) - 1
    given, grip0 = s.t_given, s.grip_at_given
    s, out = taker_step(s, inputs(given + 0.5 * C.abort_release, load=0.0), p)
    assert s.grip == pytest.approx(0.5 * grip0, rel=1e-9)
    s, out = taker_step(s, inputs(given + C.abort_release + DT, load=0.0), p)
    assert s.grip == 0.0 and s.phase == TakerPhase.ABORTING
    np.testing.assert_array_equal(out.actuation[3:], [C.open_force, -C.open_force])  # fingers open
    assert s.plan.t0 == pytest.approx(given + C.abort_release) and s.plan.p1[0] == C.start_x  # then back


def test_an_abort_nobody_takes_the_load_from_holds_on_and_takes_it():
    p = taker_params(abort_time=0.5)
    s, _ = taker_step(grasping(), inputs(1.5, load=5.0), p)
    settle = 1.5 + C.abort_release + 3.0 * C.felt_time_constant  # support gone, felt load settled
    s, _ = taker_step(s, inputs(settle - 1e-6, load=5.0), p)
    assert s.phase == TakerPhase.ABORTING
    s, _ = taker_step(s, inputs(settle, load=5.0), p)
    assert s.phase == TakerPhase.TAKING and math.isnan(s.t_given)
    np.testing.assert_array_equal(s.plan.p0, s.plan.p1)  # it holds on where the hand is
    s, _ = taker_step(s, inputs(settle + DT, load=5.0), p)
    assert s.phase == TakerPhase.TAKING  # its abort is spent


@pytest.mark.parametrize("given, returns_at", [(1.6, 1.8), (1.75, 1.85)])
def test_after_an_abort_it_returns_and_closes_again(given, returns_at):
    """It returns return_after (0.3 s) after the abort at 1.5 s, but no sooner than abort_release after the
    giver took the load back."""
    p = taker_params(dc.replace(C, return_after=0.3), abort_time=0.5)
    s = grasping(
        phase=TakerPhase.ABORTING,
        t_abort=1.5,
        t_given=given,
        grip=0.0,
        felt=0.0,
        feed_forward=0.0,
        grip_rate=1.0,
    )
    start = np.array([C.start_x, C.grasp_height])
    s, _ = taker_step(s, inputs(returns_at - 1e-6, hand=start, touching=False), p)
    assert s.phase == TakerPhase.ABORTING
    s, out = taker_step(s, inputs(returns_at, hand=start, touching=False), p)
    assert s.phase == TakerPhase.RETURNING and s.grip == 0.0
    assert math.isnan(s.t_touch) and (s.feed_forward, s.grip_rate) == (0.0, 0.0)
    np.testing.assert_array_equal(s.plan.p0, start)
    np.testing.assert_array_equal(s.plan.p1, [-C.contact_push / C.stiffness, C.grasp_height])
    np.testing.assert_array_equal(out.actuation[3:], [C.open_force, -C.open_force])
    s, _ = taker_step(s, inputs(returns_at + C.reach_duration - C.close_lead, hand=start, touching=False), p)
    assert s.phase == TakerPhase.CLOSING


@pytest.mark.parametrize(
    "case, rate",
    [("lifting", 0.0), ("lifted", 0.0), ("came", C.stall_speed)],
)
def test_after_its_lift_it_takes_the_load_at_load_rate_until_the_baton_comes(case, rate):
    """The feed-forward follows the felt load (1 N) with load_time_constant; after the lift, until the baton
    comes up with the hand (here: rising at stall_speed), it rises at least at load_rate."""
    plan = Segment.of(1.9, 0.3, HAND, HAND) if case == "lifting" else Segment.of(1.0, 0.3, HAND, HAND)
    s = grasping(felt=1.0, feed_forward=0.0, plan=plan)
    s, out = taker_step(s, inputs(2.0, v_hand=(0.0, rate), load=1.0), taker_params())
    filtered = 1.0 - math.exp(-DT / C.load_time_constant)  # 0.054 N
    expected = C.load_rate * DT if case == "lifted" else filtered  # 0.125 N
    assert s.feed_forward == pytest.approx(expected, rel=1e-12)
    assert out.actuation[2] == pytest.approx(taker_params().hand_weight + expected, rel=1e-12)


def test_the_state_unpacks_positionally_in_the_order_of_its_fields_and_refuses_unknown_phases():
    names = [f.name for f in dc.fields(TakerState)]
    assert names == ["phase", "grip", "plan", *MEMORY_FIELDS, "v_at_abort", "a_at_abort", "grip_own"]
    v = np.arange(MEMORY_SIZE, dtype=float)  # every entry its own index: a misplaced field shows
    back = TakerState.unpack(3.0, 7.5, v)
    assert back.phase is TakerPhase.TAKING and back.grip == 7.5
    assert [getattr(back, name) for name in MEMORY_FIELDS] == list(range(6, 20))
    assert (back.plan.t0, back.plan.duration, *back.plan.p0, *back.plan.p1) == (0, 1, 2, 3, 4, 5)
    assert (*back.v_at_abort, *back.a_at_abort, back.grip_own) == (20, 21, 22, 23, 24)
    with pytest.raises(ValueError, match="human taker phase: 9 is not a TakerPhase code"):
        TakerState.unpack(9.0, 0.0, v)


SPECIAL = [-math.inf, -1.5, -0.0, 0.0, 5e-324, 1.5, 20.0, math.inf, math.nan]


@pytest.mark.parametrize("hi", [-0.0, 0.0, 20.0, math.inf])
@pytest.mark.parametrize("x", SPECIAL)
def test_clip_is_np_clip_of_a_scalar_bit_for_bit(x, hi):
    """NaN kept, the sign of a zero kept, the bounds where np.clip puts them."""
    assert np.float64(clip(x, 0.0, hi)).tobytes() == np.float64(np.clip(x, 0.0, hi)).tobytes()


@pytest.mark.parametrize("t", [0.9, 1.0, 1.05, 1.1337, 1.2999, 1.3, 2.0])
def test_the_plan_on_python_floats_is_numpys_arithmetic_bit_for_bit(t):
    """Segment.at and inertial_force against the (2,) numpy expressions they replace, entry for entry."""
    p0, p1 = np.array([0.2537, -0.1493]), np.array([-0.0021, -0.1387])
    segment, mass = Segment.of(1.0, 0.3, p0, p1), np.array([0.9, 0.5])
    s, ds = min_jerk(t, 1.0, 0.3)
    delta = p1 - p0
    position, velocity = segment.at(t)
    assert position.tobytes() == (p0 + delta * s).tobytes()
    assert velocity.tobytes() == (delta * ds).tobytes()
    expected = mass * delta * min_jerk_acceleration(t, 1.0, 0.3)
    assert segment.inertial_force(t, mass).tobytes() == expected.tobytes()
