"""Safety rules of GripMPC: saturation, fallback, recovery, never NaN, never below the no-slip minimum."""

import logging
import math
import re
import time
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from control_checks import LAYOUTS, TOL, cone_excess, examples, jaw_floor, simulate_grip
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gripmpc.control import Contact, GripMPC, GripMPCConfig

JAW_NORMALS = np.array([[0, -1, 0], [0, 1, 0]], float)
BATON = np.array([0.0, 0.0, 7.848])  # 0.8 kg baton's weight [N] in G, carried by friction


@settings(max_examples=examples(20))
@given(
    mu=st.floats(0.3, 1.0),
    s=st.floats(1.0, 2.0),
    direction=arrays(float, 3, elements=st.floats(-1.0, 1.0)),
    excess=st.floats(1.2, 5.0),
    start=st.floats(0.0, 40.0),
)
def test_too_heavy_a_load_commands_grip_max_and_the_plan_does_not_lie(mu, s, direction, excess, start):
    cfg = GripMPCConfig(mu=mu, safety_factor=s)
    mpc = GripMPC(cfg)
    norm = math.hypot(direction[0], direction[2])
    if norm < 1e-3:
        direction = np.array([0.0, 0.0, 1.0])
        norm = 1.0
    # A load whose no-slip floor is `excess` times grip_max.
    load = direction * excess * cfg.grip_max * 2 * mu / (s * norm)
    state = mpc.steady_state(start)
    plan = mpc.solve(np.full(cfg.horizon, 10.0), load, state, last_command=start)
    assert plan.status == "saturated"
    assert "too heavy" in plan.reason
    np.testing.assert_array_equal(plan.command, cfg.grip_max)
    np.testing.assert_allclose(plan.grip, simulate_grip(mpc.actuator, state, plan.command), atol=1e-9)
    np.testing.assert_allclose(plan.no_slip_floor, jaw_floor(load, mu, s), rtol=1e-12)
    # The contact forces are the ones this load needs; they leave the cones, and the plan says so.
    np.testing.assert_allclose(plan.contact_forces.sum(axis=1), np.broadcast_to(load, (70, 3)), atol=TOL)
    assert cone_excess(plan.contact_forces, JAW_NORMALS, [mu, mu], s).max() > 0.0


@pytest.mark.parametrize("dt", [1 / 120, 1e-3])
def test_a_sudden_load_jumps_to_the_floor_then_holds_it(dt):
    """From an open gripper, the baton's floor is out of reach for a few ticks: 'saturated', every command
    at least the grip that holds the floor (the first jumps over the rate limit to it, not to grip_max),
    then 'optimal' on the floor."""
    cfg = GripMPCConfig(dt=dt)
    mpc = GripMPC(cfg)
    floor = float(jaw_floor(BATON, cfg.mu, cfg.safety_factor))
    a, b = np.asarray(mpc.actuator.A), np.asarray(mpc.actuator.B)[:, 0]
    c = np.asarray(mpc.actuator.C)[0]
    x, command, statuses = mpc.steady_state(0.0), 0.0, []
    for _ in range(round(0.25 / dt)):
        plan = mpc.solve(np.zeros(cfg.horizon), BATON, x, last_command=command)
        statuses.append(plan.status)
        assert plan.status in ("saturated", "optimal"), plan.reason
        if plan.status == "saturated":
            assert "unreachable in time" in plan.reason
            assert plan.command.min() >= floor - TOL  # never below the floor's holding grip (DC gain 1)
            assert plan.command[0] < 0.5 * cfg.grip_max  # no jump to grip_max
            np.testing.assert_allclose(plan.grip, simulate_grip(mpc.actuator, x, plan.command), atol=1e-9)
        else:
            assert plan.grip.min() >= floor - TOL
        command = float(plan.command[0])
        x = a @ x + b * command
    assert statuses[0] == "saturated" and statuses[-1] == "optimal"
    assert c @ x >= floor - TOL and c @ x <= floor + 0.01  # then holds the floor (reference 0 is below it)


@pytest.mark.parametrize("bad", ["reference", "load", "load_forecast", "state", "last_command"])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_inputs_fall_back_to_the_safe_command_and_recover(bad, value):
    cfg = GripMPCConfig()
    mpc = GripMPC(cfg)
    floor = float(jaw_floor(BATON, cfg.mu, cfg.safety_factor))
    state = mpc.steady_state(12.0)
    first = mpc.solve(np.full(70, 12.0), BATON, state, last_command=12.0)  # the last valid load: the baton
    assert first.status == "optimal"
    args = {
        "reference": np.full(70, 5.0),
        "load": np.array([0.0, 0.0, 2.0]),  # a lighter load, so a fallback that used it would be visible
        "state": mpc.steady_state(5.0),
        "last_command": 5.0,
    }
    if bad == "load_forecast":
        forecast = np.tile(args["load"], (70, 1))
        forecast[33, 2] = value
        args["load"] = forecast
    elif bad in ("reference", "load", "state"):
        broken = np.array(args[bad], dtype=float)
        broken.flat[broken.size // 2] = value
        args[bad] = broken
    else:
        args[bad] = float(value)
    plan = mpc.solve(args["reference"], args["load"], args["state"], last_command=args["last_command"])
    assert plan.status == "fallback"
    assert "non-finite" in plan.reason
    for name in ("command", "grip", "contact_forces", "no_slip_floor"):
        assert np.isfinite(getattr(plan, name)).all(), name
    # max(last command, floor of the last valid load): last command 5 N (or 12 N when it is the bad one).
    last = 5.0 if bad != "last_command" else first.command[0]
    np.testing.assert_allclose(plan.command, max(last, floor), rtol=1e-12)
    # The next valid tick recovers.
    again = mpc.solve(
        np.full(70, 12.0), BATON, mpc.steady_state(plan.command[0]), last_command=plan.command[0]
    )
    assert again.status == "optimal"
    assert again.grip.min() >= floor - TOL


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.parametrize("bad", ["NaN reference", "reference of 1e200 N", "inf state", "NaN last command"])
def test_a_heavier_load_that_comes_with_a_bad_input_raises_the_fallback_to_its_floor(bad):
    """A 3 kg load arrives on a tick whose reference, state or last command GripMPC cannot use (a 1e200 N
    reference is finite, but its square sum overflows): the fallback holds that load's floor, s 3 g / (2 mu)
    = 38.26 N by hand, not the floor of the lighter baton held the tick before; a lighter load then keeps
    the heavier floor."""
    cfg = GripMPCConfig()
    mpc = GripMPC(cfg)
    held = mpc.solve(np.full(70, 12.0), BATON, mpc.steady_state(12.0), last_command=12.0)
    assert held.status == "optimal"
    heavy = np.array([0.0, 0.0, 3.0 * 9.81])
    floor = cfg.safety_factor * 3.0 * 9.81 / (2 * cfg.mu)  # under grip_max: no saturation to hide behind
    args = {"reference": np.full(70, 12.0), "state": mpc.steady_state(12.0), "last_command": 12.0}
    if bad == "NaN reference":
        args["reference"] = np.full(70, np.nan)
    elif bad == "reference of 1e200 N":
        args["reference"] = np.full(70, 1e200)
    elif bad == "inf state":
        args["state"] = np.array([np.inf, 0.0])
    else:
        args["last_command"] = np.nan
    plan = mpc.solve(args["reference"], heavy, args["state"], last_command=args["last_command"])
    assert plan.status == "fallback" and "non-finite" in plan.reason
    for name in ("command", "grip", "contact_forces", "no_slip_floor"):
        assert np.isfinite(getattr(plan, name)).all(), name
    np.testing.assert_allclose(plan.command, floor, rtol=1e-12)
    np.testing.assert_allclose(plan.no_slip_floor, floor, rtol=1e-12)
    lighter = mpc.solve(np.full(70, np.nan), BATON, None, last_command=5.0)
    np.testing.assert_allclose(lighter.command, floor, rtol=1e-12)


def test_solver_failure_falls_back_and_the_next_tick_recovers():
    """A tick whose solve fails commands max(last command, floor); the next tick, once OSQP converges again,
    is the plan a fresh controller makes from the same state: nothing of the failed tick leaks into it."""
    cfg = GripMPCConfig(solver="osqp", max_iter=1)  # OSQP cannot converge in one iteration from a cold start
    mpc = GripMPC(cfg)
    floor = float(jaw_floor(BATON, cfg.mu, cfg.safety_factor))
    state = mpc.steady_state(11.0)
    plan = mpc.solve(np.full(70, 15.0), BATON, state, last_command=11.0)
    assert plan.status == "fallback"
    assert plan.reason == "OSQP status 'maximum iterations reached'" and plan.iterations == 1
    np.testing.assert_allclose(plan.command, max(11.0, floor))
    np.testing.assert_allclose(plan.grip, simulate_grip(mpc.actuator, state, plan.command), atol=1e-9)
    # The next tick: the actuator has applied the fallback command for one period; OSQP may iterate again.
    a, b = np.asarray(mpc.actuator.A), np.asarray(mpc.actuator.B)[:, 0]
    state = a @ state + b * plan.command[0]
    mpc._solver.update_settings(max_iter=GripMPCConfig(solver="osqp").max_iter)  # noqa: SLF001 - the solver recovers
    again = mpc.solve(np.full(70, 15.0), BATON, state, last_command=plan.command[0])
    assert again.status == "optimal", again.reason
    assert again.grip.min() >= floor - TOL
    np.testing.assert_allclose(again.grip, simulate_grip(mpc.actuator, state, again.command), atol=1e-9)
    assert abs(again.command[0] - plan.command[0]) <= cfg.grip_rate_max * cfg.dt + TOL
    fresh = GripMPC(GripMPCConfig(solver="osqp")).solve(
        np.full(70, 15.0), BATON, state, last_command=plan.command[0]
    )
    np.testing.assert_allclose(again.command, fresh.command, atol=1e-3)
    np.testing.assert_allclose(again.grip[-10:], 15.0, atol=0.05)  # and it tracks the reference again


def test_non_finite_solver_output_falls_back(monkeypatch):
    """A solution with a NaN must never reach the plan."""
    mpc = GripMPC(GripMPCConfig(solver="osqp"))
    ext = mpc._ext if mpc._ext is not None else pytest.skip("osqp without the extension object")

    class Poisoned:
        """The real solver, whose solution gets a NaN."""

        def __getattr__(self, name):
            return getattr(ext, name)

        @property
        def solution(self):
            sol = ext.solution
            x = np.array(sol.x)
            x[3] = np.nan
            return type("S", (), {"x": x, "y": sol.y})()

    monkeypatch.setattr(mpc, "_ext", Poisoned())
    plan = mpc.solve(np.full(70, 15.0), BATON, mpc.steady_state(12.0), last_command=12.0)
    assert plan.status == "fallback"
    assert np.isfinite(plan.command).all() and plan.command[0] >= 12.0


@settings(max_examples=examples(30))
@given(
    reference=arrays(float, 70, elements=st.floats(allow_nan=True, allow_infinity=True, width=32)),
    load=arrays(float, 3, elements=st.floats(allow_nan=True, allow_infinity=True, width=32)),
    last=st.one_of(st.none(), st.floats(allow_nan=True, allow_infinity=True)),
)
def test_never_nan_never_below_the_floor_whatever_comes_in(reference, load, last):
    """Garbage in (NaN, inf, huge numbers): the plan is finite and, unless 'saturated', holds the floor of
    the last valid load."""
    mpc = GripMPC(GripMPCConfig())
    held = mpc.solve(np.full(70, 12.0), BATON, mpc.steady_state(12.0), last_command=12.0)  # last valid load
    assert held.status == "optimal"
    plan = mpc.solve(reference, load, None, last_command=last)
    for name in ("command", "grip", "contact_forces", "no_slip_floor"):
        assert np.isfinite(getattr(plan, name)).all(), name
    assert plan.status in ("optimal", "saturated", "fallback")
    if plan.status == "optimal":
        assert plan.grip.min() >= float(jaw_floor(load, 0.5, 1.3)) - TOL
    if plan.status == "fallback":
        # max(last command, no-slip floor of the last valid load), at most grip_max. By hand: with all inputs
        # finite the last valid load is this one (the solve failed), otherwise the baton of the tick before.
        # A finite load with a non-finite reference or last command is valid too, and counts if heavier.
        finite = (
            np.isfinite(reference).all() and np.isfinite(load).all() and (last is None or math.isfinite(last))
        )
        floor = float(jaw_floor(load if finite else BATON, 0.5, 1.3))
        if not finite and np.isfinite(load).all():
            floor = max(floor, float(jaw_floor(load, 0.5, 1.3)))
        previous = last if last is not None and math.isfinite(last) else float(held.command[0])
        np.testing.assert_allclose(plan.command, min(max(previous, floor), 40.0), rtol=1e-12)
        assert plan.command.min() >= min(floor, 40.0)
        np.testing.assert_allclose(plan.no_slip_floor, floor, rtol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"reference": np.zeros(69)}, "reference: expected shape (70,), got (69,)"),
        ({"reference": np.zeros((70, 1))}, "reference: expected shape (70,), got (70, 1)"),
        ({"reference": "fast"}, "reference: expected numbers, got str"),
        ({"reference": None}, "reference: is required"),
        ({"load": np.zeros(2)}, "load: expected shape (3,) or (70, 3), got (2,)"),
        ({"load": np.zeros((69, 3))}, "load: expected shape (3,) or (70, 3), got (69, 3)"),
        ({"load": np.zeros((70, 6))}, "load: expected shape (3,) or (70, 3), got (70, 6)"),
        ({"state": np.zeros(3)}, "state: expected shape (2,), got (3,)"),
        ({"last_command": "12"}, "last_command: expected a number [N] or None, got str"),
        ({"last_command": np.zeros(2)}, "last_command: expected a number [N] or None, got ndarray"),
        ({"last_command": True}, "last_command: expected a number [N] or None, got bool"),
    ],
)
def test_wrong_shapes_raise_value_error_naming_the_argument(kwargs, message):
    mpc = GripMPC(GripMPCConfig())
    args = {"reference": np.zeros(70), "load": np.zeros(3), "state": None, "last_command": None} | kwargs
    with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
        mpc.solve(args["reference"], args["load"], args["state"], last_command=args["last_command"])


def test_saturated_and_fallback_plans_report_no_iterations_their_time_and_a_log_line(caplog):
    """OSQP did not run: 0 iterations; solve_time_s is the call's own duration; one log line each."""
    mpc = GripMPC(GripMPCConfig())
    before = time.perf_counter()
    optimal = mpc.solve(np.full(70, 12.0), BATON, mpc.steady_state(12.0), last_command=12.0)
    assert optimal.status == "optimal" and 0.0 < optimal.solve_time_s <= time.perf_counter() - before
    mpc = GripMPC(GripMPCConfig())
    caplog.set_level(logging.DEBUG, logger="gripmpc.control.mpc")
    before = time.perf_counter()
    heavy = mpc.solve(np.full(70, 10.0), [0.0, 0.0, 60.0], mpc.steady_state(10.0), last_command=10.0)
    elapsed = time.perf_counter() - before
    assert heavy.status == "saturated" and heavy.iterations == 0
    assert 0.0 < heavy.solve_time_s <= elapsed
    assert [r.getMessage() for r in caplog.records] == [f"GripMPC saturated: {heavy.reason}"]
    caplog.clear()
    before = time.perf_counter()
    fallback = mpc.solve(np.full(70, np.nan), BATON, None, last_command=-5.0)
    elapsed = time.perf_counter() - before
    # max(last command, floor of the last valid load (60 N along z: 78 N, beyond grip_max), 0) -> grip_max.
    np.testing.assert_array_equal(fallback.command, 40.0)
    assert fallback.status == "fallback" and fallback.iterations == 0
    assert 0.0 < fallback.solve_time_s <= elapsed
    assert [(r.levelname, r.getMessage()) for r in caplog.records] == [
        ("WARNING", "GripMPC fallback: non-finite input (NaN or inf); commanding 40.000 N")
    ]


def test_a_fallback_never_commands_a_negative_grip_and_remembers_what_it_commanded():
    mpc = GripMPC(GripMPCConfig())  # no valid load yet, and none in this tick: floor 0
    first = mpc.solve(np.full(70, np.nan), np.zeros(3), None, last_command=-5.0)
    np.testing.assert_array_equal(first.command, 0.0)  # max(-5 N, floor 0 N, 0 N)
    second = mpc.solve(np.full(70, np.nan), BATON, None, last_command=15.0)
    np.testing.assert_array_equal(second.command, 15.0)
    third = mpc.solve(np.full(70, np.nan), BATON, None, last_command=None)  # no last command: the last plan's
    np.testing.assert_array_equal(third.command, 15.0)


@pytest.mark.parametrize("formulation", ["auto", "general"])
def test_after_a_saturated_tick_the_fallback_holds_its_first_command_and_the_next_tick_is_fresh(formulation):
    """A saturated plan is applied too: a following fallback without a last command holds its command[0]
    (not command[1]), and the next valid tick is the plan a fresh controller makes (no stale warm start)."""
    cfg = GripMPCConfig(formulation=formulation, horizon=20)
    mpc = GripMPC(cfg)
    if formulation == "auto":  # too heavy: grip_max throughout
        plan = mpc.solve(np.full(20, 10.0), [0.0, 0.0, 60.0], mpc.steady_state(10.0), last_command=10.0)
        expected = 40.0
    else:  # the general form, at rest at 8 N under the baton (floor 10.2 N): a rate-limited rise
        plan = mpc.solve(np.zeros(20), BATON, mpc.steady_state(8.0), last_command=8.0)
        assert plan.command[0] < plan.command[1]
        expected = max(float(plan.command[0]), float(plan.no_slip_floor.max()))
    assert plan.status == "saturated", plan.reason
    fallback = mpc.solve(np.full(20, np.nan), BATON, None, last_command=None)
    np.testing.assert_allclose(fallback.command, expected, rtol=1e-12)
    state = mpc.steady_state(20.0)
    again = mpc.solve(np.full(20, 15.0), BATON, state, last_command=20.0)
    fresh = GripMPC(cfg).solve(np.full(20, 15.0), BATON, state, last_command=20.0)
    assert again.status == fresh.status == "optimal", again.reason
    np.testing.assert_allclose(again.command, fresh.command, atol=1e-6)


def test_the_too_heavy_reason_names_the_worst_step_and_what_grip_max_holds():
    """Actuator with DC gain 2: grip_max 40 N of command holds 80 N. The forecast's floor peaks at step 37."""
    import control as ct

    mpc = GripMPC(GripMPCConfig(), actuator=ct.tf([2.0], [0.02, 1.0]))
    load = np.tile([0.0, 0.0, 10.0], (70, 1))
    load[37, 2] = 70.0
    load[50, 0] = 60.0  # the second largest
    floor = float(jaw_floor(load[37], 0.5, 1.3))  # 91 N > 80 N
    plan = mpc.solve(np.zeros(70), load, mpc.steady_state(5.0), last_command=5.0)
    assert plan.status == "saturated"
    assert plan.reason == (
        f"load too heavy: no-slip floor {floor:.3f} N at step 37 exceeds the 80.000 N that grip_max 40.0 N "
        "holds"
    )
    one_finger = GripMPC(GripMPCConfig(horizon=10, contacts=[Contact(normal=[0, 1, 0])]))
    plan = one_finger.solve(np.zeros(10), [0.0, -1.0, 0.0])
    assert plan.reason == "no-slip floor is infinite: the contacts cannot balance this load"


@pytest.mark.parametrize("lead", [False, True])
def test_the_too_fast_reason_names_the_steps_the_fastest_rise_cannot_reach(lead):
    """From an open gripper the baton's floor is out of reach at first. The fastest admissible rise, by hand:
    the rate limit (less the margin) from 0 N, never below the floor's holding grip (DC gain 1); its grip
    from python-control's simulation. A lead actuator (instant gain 3) reaches the floor at once with that
    first jump: then no step is short and the reason says the jump did it."""
    import control as ct

    cfg = GripMPCConfig()
    mpc = GripMPC(cfg, actuator=ct.tf([0.03, 1.0], [0.01, 1.0]) if lead else None)
    floor = float(jaw_floor(BATON, cfg.mu, cfg.safety_factor))
    x0 = mpc.steady_state(0.0)
    plan = mpc.solve(np.zeros(70), BATON, x0, last_command=0.0)
    rate = cfg.grip_rate_max * cfg.dt - cfg.margin
    rise = np.minimum(np.maximum(rate * np.arange(1, 71), floor), cfg.grip_max)
    short = np.flatnonzero(simulate_grip(mpc.actuator, x0, rise) < floor + cfg.margin)
    assert (short.size == 0) == lead
    if lead:
        expected = (
            "no-slip floor unreachable in time at the rate limit: the first command jumps to the grip that "
            "holds the floor (rate limit overridden)"
        )
    else:
        expected = (
            f"no-slip floor unreachable in time at {short.size} step(s) (first {short[0]}, last {short[-1]}) "
            "even with the first command at the floor's holding grip: the plan rises as fast as the rate "
            "limit and the actuator allow"
        )
    assert plan.status == "saturated" and plan.reason == expected


def test_verification_names_the_first_broken_limit_and_by_how_much():
    """The last line of defence before a plan is called 'optimal', fed plans broken on purpose. Amounts by
    hand: rate limit 300 N/s * (1/120) s = 2.5 N per step, tolerance 1e-6 N."""
    mpc = GripMPC(GripMPCConfig(horizon=10))
    state = mpc.steady_state(12.0)
    floor = np.full(10, float(jaw_floor(BATON, 0.5, 1.3)))
    forces = mpc.solve(np.full(10, 12.0), BATON, state, last_command=12.0).contact_forces

    def verify(command, u_prev=12.0, floor=floor):
        grip = simulate_grip(mpc.actuator, state, command)
        return mpc._verify(command, grip, forces, BATON, floor, u_prev)  # noqa: SLF001

    hold = np.full(10, 12.0)
    assert verify(hold) == ""
    assert verify(np.where(np.arange(10) < 5, 12.0, 15.0)) == "rate limit exceeded by 5.00e-01 N"  # +3 N
    assert verify(np.where(np.arange(10) < 5, 12.0, 9.0)) == "rate limit exceeded by 5.00e-01 N"  # -3 N
    assert verify(np.where(np.arange(10) < 5, 12.0, 14.5 + 0.5e-6)) == ""  # within the tolerance
    assert verify(np.where(np.arange(10) < 5, 12.0, 14.5 + 3e-6)) == "rate limit exceeded by 3.00e-06 N"
    assert verify(hold, u_prev=8.0) == "rate limit exceeded by 1.50e+00 N"  # the first step, from 8 N
    assert verify(hold, u_prev=None) == ""
    assert verify(hold, floor=np.full(10, 12.5)) == "grip below the no-slip floor by 5.00e-01 N"
    assert verify(hold, floor=np.full(10, 12.0 + 0.5e-6)) == ""
    single = GripMPC(GripMPCConfig(horizon=1))
    one = single.steady_state(12.0)
    assert single._verify(np.array([12.0]), np.array([12.0]), forces[:1], BATON, floor[:1], None) == ""  # noqa: SLF001
    assert single._verify(np.array([12.0]), np.array([12.0]), forces[:1], BATON, floor[:1], 20.0) == (  # noqa: SLF001
        "rate limit exceeded by 5.50e+00 N"
    )
    assert one.shape == (2,)
    two = GripMPC(GripMPCConfig(horizon=2))
    assert two._verify(np.array([12.0, 15.0]), np.full(2, 12.0), forces[:2], BATON, floor[:2], None) == (  # noqa: SLF001
        "rate limit exceeded by 5.00e-01 N"
    )
    slow = GripMPC(GripMPCConfig(horizon=1, grip_rate_max=60.0))  # 0.5 N a step; no previous command
    assert slow._verify(np.array([12.0]), np.array([12.0]), forces[:1], BATON, floor[:1], None) == ""  # noqa: SLF001


def test_verification_of_the_general_form_checks_every_cone_and_the_balance():
    contacts = [Contact(normal=[0, -1, 0]), Contact(normal=[0, 1, 0])]
    mpc = GripMPC(GripMPCConfig(horizon=10, contacts=contacts, formulation="general"))
    state = mpc.steady_state(14.0)
    plan = mpc.solve(np.full(10, 14.0), BATON, state, last_command=14.0)
    assert plan.status == "optimal", plan.reason

    def verify(forces):
        return mpc._verify(plan.command, plan.grip, forces, BATON, plan.no_slip_floor, 14.0)  # noqa: SLF001

    assert verify(plan.contact_forces) == ""
    shifted = plan.contact_forces.copy()
    shifted[:, 0, 0] += (
        4.0  # 4 N of tangential force moved from contact 1 to contact 0: balanced, out of cone
    )
    shifted[:, 1, 0] -= 4.0
    excess = cone_excess(shifted, JAW_NORMALS, [0.5, 0.5], 1.3).max()
    assert excess > 0.1
    assert verify(shifted) == f"friction cone exceeded by {excess:.2e} N"
    unbalanced = plan.contact_forces.copy()
    unbalanced[:, 0, 1] -= 0.01  # 10 mN more push along contact 0's normal: inside its cone, not balanced
    assert verify(unbalanced) == "contact forces do not balance the load"
    unbalanced[:, 0, 1] += 0.01 - 0.5e-6
    assert verify(unbalanced) == ""


def _poison(mpc, monkeypatch, commands, *, refined):
    """OSQP's solution with its commands replaced. The tighter re-solve: 'sound' (OSQP's own), 'broken' (its
    commands replaced too) or 'unsolved' (OSQP's own solution, but reported as not converged).
    Returns the iteration counts seen: [first solve, re-solve]."""
    import osqp

    ext = mpc._ext if mpc._ext is not None else pytest.skip("osqp without the extension object")  # noqa: SLF001
    n, seen = mpc.horizon, []

    def poisoned(solution):
        x = np.array(solution.x)
        x[:n] = commands
        return SimpleNamespace(x=x, y=solution.y, info=getattr(solution, "info", None))  # info: re-solve only

    class Poisoned:
        def __getattr__(self, name):
            return getattr(ext, name)

        @property
        def solution(self):
            seen.append(int(ext.info.iter))
            return poisoned(ext.solution)

    def resolve(**kwargs):
        result = solve(**kwargs)
        seen.append(int(result.info.iter))
        if refined == "broken":
            return poisoned(result)
        if refined == "unsolved":
            info = SimpleNamespace(status_val=osqp.SolverStatus.OSQP_MAX_ITER_REACHED, iter=result.info.iter)
            return SimpleNamespace(x=result.x, y=result.y, info=info)
        return result

    solve = mpc._solver.solve  # noqa: SLF001
    monkeypatch.setattr(mpc, "_ext", Poisoned())
    monkeypatch.setattr(mpc._solver, "solve", resolve)  # noqa: SLF001
    return seen


_SINKING = np.maximum(12.0 - 2.0 * np.arange(1, 11), 0.0)  # 12 N down 2 N a step: within the rate limit
_JUMP = np.full(10, 16.0)  # from 12 N: a 4 N first step, 1.5 N over the 2.5 N rate limit


@pytest.mark.parametrize(
    ("commands", "refined"),
    [(_SINKING, "sound"), (_SINKING, "broken"), (_SINKING, "unsolved"), (_JUMP, "sound"), (_JUMP, "broken")],
)
def test_a_plan_that_fails_verification_is_refined_once_and_never_returned(
    monkeypatch, caplog, commands, refined
):
    """OSQP's commands replaced by ones that break a limit: sinking below the floor, or jumping over the rate
    limit at the first step. If the one tighter re-solve is sound, the plan is its plan ('optimal'); if it is
    broken too or did not converge, a fallback holding the last command that says what failed and by how
    much (the grip from python-control's simulation, the rate limit by hand)."""
    cfg = GripMPCConfig(solver="osqp", horizon=10)
    mpc = GripMPC(cfg)
    state = mpc.steady_state(12.0)
    floor = float(jaw_floor(BATON, 0.5, 1.3))
    seen = _poison(mpc, monkeypatch, commands, refined=refined)
    settings, warm = [], []
    update_settings, warm_start = mpc._solver.update_settings, mpc._solver.warm_start  # noqa: SLF001
    monkeypatch.setattr(
        mpc._solver, "update_settings", lambda **k: settings.append(k) or update_settings(**k)
    )  # noqa: SLF001
    monkeypatch.setattr(mpc._solver, "warm_start", lambda **k: warm.append(k) or warm_start(**k))  # noqa: SLF001
    plan = mpc.solve(np.zeros(10), BATON, state, last_command=12.0)
    # One re-solve at 100x tighter tolerances, warm-started from the rejected solution, then back to eps.
    tight = cfg.eps * 1e-2
    assert settings == [{"eps_abs": tight, "eps_rel": tight}, {"eps_abs": cfg.eps, "eps_rel": cfg.eps}]
    assert mpc._solver.settings.eps_abs == mpc._solver.settings.eps_rel == cfg.eps  # noqa: SLF001
    assert len(warm) == 1 and warm[0]["x"].shape == (mpc._qp.n,) and warm[0]["y"].shape == (mpc._qp.m,)  # noqa: SLF001
    np.testing.assert_array_equal(warm[0]["x"][:10], commands)
    assert len(seen) == 2 and plan.iterations == seen[0] + seen[1]
    if refined == "sound":
        assert plan.status == "optimal", plan.reason
        assert plan.grip.min() >= floor - TOL
        np.testing.assert_allclose(plan.grip, simulate_grip(mpc.actuator, state, plan.command), atol=1e-9)
        assert abs(plan.command[0] - 12.0) <= 2.5 + TOL
        np.testing.assert_allclose(plan.contact_forces.sum(axis=1), np.broadcast_to(BATON, (10, 3)), atol=TOL)
        return
    if commands is _JUMP:
        problem = "rate limit exceeded by 1.50e+00 N"
    else:
        below = float((floor - simulate_grip(mpc.actuator, state, commands)).max())
        problem = f"grip below the no-slip floor by {below:.2e} N"
    assert plan.status == "fallback"
    assert plan.reason == f"plan failed verification: {problem}"
    np.testing.assert_array_equal(plan.command, 12.0)
    assert mpc._warm_x is None  # noqa: SLF001 - nothing of the broken plan is reused
    assert [r.getMessage() for r in caplog.records if r.levelname == "WARNING"] == [
        f"GripMPC: plan rejected by verification: {problem}",
        f"GripMPC fallback: plan failed verification: {problem}; commanding 12.000 N",
    ]


def test_a_re_solve_that_osqp_stops_unconverged_falls_back_without_raising_or_warning(monkeypatch):
    """OSQP itself stops the tighter re-solve unconverged (a 1 ns time limit for it here: status 'run time
    limit reached'): the plan is the fallback holding the last command, and osqp is asked not to raise on
    that (nor to warn that its default for raise_error will change)."""
    cfg = GripMPCConfig(solver="osqp", horizon=10)
    mpc = GripMPC(cfg)
    seen = _poison(mpc, monkeypatch, _JUMP, refined="sound")
    update_settings = mpc._solver.update_settings  # noqa: SLF001

    def tight_and_short(**changes):
        update_settings(**changes, **({"time_limit": 1e-9} if changes["eps_abs"] < cfg.eps else {}))

    monkeypatch.setattr(mpc._solver, "update_settings", tight_and_short)  # noqa: SLF001
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plan = mpc.solve(np.zeros(10), BATON, mpc.steady_state(12.0), last_command=12.0)
    assert seen == [seen[0], 0]  # the re-solve was called, and stopped before its first iteration
    assert plan.status == "fallback"
    assert plan.reason == "plan failed verification: rate limit exceeded by 1.50e+00 N"
    np.testing.assert_array_equal(plan.command, 12.0)


def test_a_solver_that_calls_the_qp_infeasible_makes_the_plan_rise_at_the_rate_limit(monkeypatch):
    """Not expected (the ramp is a feasible plan), guarded anyway: the plan is the fastest admissible rise,
    by hand from 12 N at 2.5 N a step less the 1 mN margin, up to grip_max; OSQP's iterations are reported."""
    import osqp

    mpc = GripMPC(GripMPCConfig(solver="osqp", horizon=20))
    ext = mpc._ext if mpc._ext is not None else pytest.skip("osqp without the extension object")  # noqa: SLF001
    infeasible = SimpleNamespace(
        status_val=osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE, status="primal infeasible", iter=17
    )

    class Infeasible:
        info = infeasible

        def __getattr__(self, name):
            return getattr(ext, name)

    monkeypatch.setattr(mpc, "_ext", Infeasible())
    plan = mpc.solve(np.full(20, 15.0), BATON, mpc.steady_state(12.0), last_command=12.0)
    assert plan.status == "saturated" and plan.iterations == 17
    assert plan.reason == "OSQP reports the QP infeasible ('primal infeasible'); rising at the rate limit"
    np.testing.assert_allclose(plan.no_slip_floor, float(jaw_floor(BATON, 0.5, 1.3)), rtol=1e-12)
    np.testing.assert_allclose(plan.command, np.minimum(12.0 + 2.499 * np.arange(1, 21), 40.0), rtol=1e-12)
    assert mpc._warm_x is None  # noqa: SLF001


def test_after_a_transient_the_next_ticks_are_the_plans_of_a_fresh_controller():
    """A transient tick raises the commands' lower bounds for that tick only. Later: the baton gone and the
    reference 0, the plan falls to 0 N at the rate limit exactly as a fresh controller's would (w_rate = 0, so
    the history of commands does not enter the cost); likewise a tick without a last command."""
    cfg = GripMPCConfig(w_rate=0.0)
    mpc = GripMPC(cfg)
    first = mpc.solve(np.zeros(70), BATON, mpc.steady_state(0.0), last_command=0.0)
    assert first.status == "saturated" and "unreachable in time" in first.reason
    state = mpc.steady_state(12.0)
    empty = np.zeros(3)
    for last in (12.0, None, 12.0):
        plan = mpc.solve(np.zeros(70), empty, state, last_command=last)
        fresh = GripMPC(cfg).solve(np.zeros(70), empty, state, last_command=last)
        assert plan.status == fresh.status == "optimal", plan.reason
        np.testing.assert_allclose(plan.command, fresh.command, atol=1e-4)
        assert plan.command[-1] < 0.01  # down to 0 N, below the transient's 10.2 N lower bound
    rate = cfg.grip_rate_max * cfg.dt
    assert plan.command[0] >= 12.0 - rate - TOL  # with a last command, the first step is rate-limited


def test_a_transient_first_command_jumps_only_to_the_floor_of_its_own_step():
    """Forecast: the floor is the baton's (10.2 N) at step 0 and twice that from step 1 on; the reference asks
    for grip_max. The first command may jump over the rate limit to what holds step 0's floor, no further."""
    cfg = GripMPCConfig()
    mpc = GripMPC(cfg)
    load = np.tile(2 * BATON, (70, 1))
    load[0] = BATON
    floor0 = float(jaw_floor(BATON, cfg.mu, cfg.safety_factor))
    plan = mpc.solve(np.full(70, 40.0), load, mpc.steady_state(0.0), last_command=0.0)
    assert plan.status == "saturated", plan.reason
    assert floor0 - TOL <= plan.command[0] <= floor0 + TOL  # DC gain 1: the command that holds floor0
    import control as ct

    doubled = GripMPC(cfg, actuator=ct.tf([2.0], [0.02, 1.0]))  # DC gain 2: half the command holds it
    plan = doubled.solve(np.full(70, 40.0), load, doubled.steady_state(0.0), last_command=0.0)
    assert plan.status == "saturated", plan.reason
    assert floor0 / 2 - TOL <= plan.command[0] <= floor0 / 2 + TOL


def test_the_general_forms_transient_plan_is_the_fastest_admissible_rise_by_hand():
    """From an open gripper (0 N): rise at 2.5 N a step less the 1 mN margin, never below the command that
    holds the pyramid floor at rest (DC gain 1), at most grip_max."""
    cfg = GripMPCConfig(formulation="general", horizon=20)
    mpc = GripMPC(cfg)
    floor = float(mpc.no_slip_floor(BATON))
    plan = mpc.solve(np.zeros(20), BATON, mpc.steady_state(0.0), last_command=0.0)
    assert plan.status == "saturated", plan.reason
    rise = np.minimum(np.maximum((2.5 - cfg.margin) * np.arange(1, 21), floor), cfg.grip_max)
    np.testing.assert_allclose(plan.command, rise, rtol=1e-12)
    assert plan.reason.startswith("no-slip floor unreachable in time at ")
    np.testing.assert_allclose(plan.no_slip_floor, floor, rtol=1e-12)
    # The plan does not lie: the forces the load needs (they sum to it), from the grip really applied.
    np.testing.assert_allclose(plan.contact_forces.sum(axis=1), np.broadcast_to(BATON, (20, 3)), atol=1e-9)
    np.testing.assert_allclose(plan.grip, simulate_grip(mpc.actuator, mpc.steady_state(0.0), rise), atol=1e-9)


def test_without_the_extension_object_the_public_osqp_api_gives_the_same_plans(monkeypatch):
    """Older osqp versions lack the extension object; the public API path must plan the same closed loop, in
    the same iterations (its warm start carries the duals too: a 5 Hz actuator needs them to converge by the
    first check), without a warning from osqp."""
    plans, iterations = [], []
    for public in (False, True):
        mpc = GripMPC(GripMPCConfig(actuator_bandwidth_hz=5.0))
        if public:
            monkeypatch.setattr(mpc, "_ext", None)
        a, b = np.asarray(mpc.actuator.A), np.asarray(mpc.actuator.B)[:, 0]
        x, u, run, counts = mpc.steady_state(12.0), 12.0, [], []
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            for t in range(15):
                load = [0.2, 0.0, 7.848 + 0.5 * np.sin(0.03 * t)]
                plan = mpc.solve(13 + 4 * np.sin(0.05 * (t + np.arange(70))), load, x, last_command=u)
                assert plan.status == "optimal", plan.reason
                run.append(plan.command)
                counts.append(plan.iterations)
                u = float(plan.command[0])
                x = a @ x + b * u
        plans.append(np.array(run))
        iterations.append(counts)
    np.testing.assert_allclose(plans[1], plans[0], atol=1e-6)
    assert iterations[1] == iterations[0]


def test_without_the_extension_object_a_solve_that_does_not_converge_falls_back(monkeypatch):
    """The public API path with OSQP stopped at max_iter = 1: the fallback, as on the extension path; osqp
    is asked not to raise (nor to warn about its default)."""
    mpc = GripMPC(GripMPCConfig(solver="osqp", max_iter=1))
    monkeypatch.setattr(mpc, "_ext", None)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plan = mpc.solve(np.full(70, 15.0), BATON, mpc.steady_state(11.0), last_command=11.0)
    assert plan.status == "fallback"
    assert plan.reason == "OSQP status 'maximum iterations reached'" and plan.iterations == 1
    np.testing.assert_allclose(plan.command, max(11.0, float(jaw_floor(BATON, 0.5, 1.3))))


def test_the_plans_grip_starts_from_the_state_it_was_given_or_from_rest():
    """A fallback with a finite state predicts from that state; no state and no last command: from rest at
    0 N (python-control's simulation of the actuator either way)."""
    mpc = GripMPC(GripMPCConfig())
    state = mpc.steady_state(7.0)
    plan = mpc.solve(np.full(70, np.nan), BATON, state, last_command=9.0)
    assert plan.status == "fallback"
    np.testing.assert_allclose(plan.grip, simulate_grip(mpc.actuator, state, plan.command), atol=1e-9)
    plan = mpc.solve(np.full(70, 3.0), [0.0, 0.0, 1.0], None, last_command=None)
    assert plan.status == "optimal", plan.reason
    np.testing.assert_allclose(plan.grip, simulate_grip(mpc.actuator, np.zeros(2), plan.command), atol=1e-9)


def test_too_heavy_means_beyond_what_grip_max_holds_at_rest_less_the_margin():
    """DC gain 2: grip_max 40 N of command holds 80 N. A 50 N floor is not too heavy (it rises to it); a floor
    within the 1 mN margin of 80 N is."""
    import control as ct

    cfg = GripMPCConfig()
    mpc = GripMPC(cfg, actuator=ct.tf([2.0], [0.02, 1.0]))

    def load_with_floor(floor):
        return np.array([0.0, 0.0, floor * 2 * cfg.mu / cfg.safety_factor])

    plan = mpc.solve(np.zeros(70), load_with_floor(50.0), mpc.steady_state(25.0), last_command=25.0)
    assert plan.status == "optimal", plan.reason
    assert plan.grip.min() >= 50.0 - TOL
    plan = mpc.solve(
        np.zeros(70), load_with_floor(80.0 - cfg.margin / 2), mpc.steady_state(39.0), last_command=39.0
    )
    assert plan.status == "saturated" and plan.reason.startswith("load too heavy"), plan.reason


def test_a_solved_inaccurate_plan_is_used_only_verified_and_says_so(monkeypatch):
    import osqp

    mpc = GripMPC(GripMPCConfig(solver="osqp"))
    ext = mpc._ext if mpc._ext is not None else pytest.skip("osqp without the extension object")  # noqa: SLF001

    class Inaccurate:
        def __getattr__(self, name):
            return getattr(ext, name)

        @property
        def info(self):
            real = ext.info
            return SimpleNamespace(
                status_val=osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
                status="solved inaccurate",
                iter=real.iter,
            )

    monkeypatch.setattr(mpc, "_ext", Inaccurate())
    floor = float(jaw_floor(BATON, 0.5, 1.3))
    plan = mpc.solve(np.full(70, 12.0), BATON, mpc.steady_state(12.0), last_command=12.0)
    assert plan.status == "optimal" and plan.reason == "OSQP solved inaccurate (plan verified)"
    assert plan.grip.min() >= floor - TOL
    transient = mpc.solve(np.zeros(70), BATON, mpc.steady_state(0.0), last_command=0.0)
    assert transient.status == "saturated"
    assert transient.reason.startswith("no-slip floor unreachable in time at ")
    assert transient.reason.endswith("the actuator allow; OSQP solved inaccurate (plan verified)")


def test_the_plan_tracks_the_floor_of_each_step_plus_the_cushion_where_the_reference_is_lower():
    """Reference 0: the tracked reference is the floor + CUSHION (2 mN) at each step of the forecast, so the
    grip follows the floor down (5.1 N for the first 40 steps, then 10.2 N), not the forecast's largest."""
    from gripmpc.control.mpc import CUSHION

    mpc = GripMPC(GripMPCConfig())
    load = np.tile(BATON, (70, 1))
    load[:40] = BATON / 2
    low, high = (float(jaw_floor(BATON / k, 0.5, 1.3)) for k in (2, 1))
    plan = mpc.solve(np.zeros(70), load, mpc.steady_state(high), last_command=high)
    assert plan.status == "optimal", plan.reason
    np.testing.assert_allclose(plan.grip[15:30], low + CUSHION, atol=3e-4)  # before it rises for step 40
    np.testing.assert_allclose(plan.grip[55:], high + CUSHION, atol=3e-4)
    held = mpc.solve(np.zeros(70), BATON, mpc.steady_state(high), last_command=high)
    np.testing.assert_allclose(held.grip[5:], high + CUSHION, atol=3e-4)
    assert held.reason == ""


def test_after_an_infinite_floor_a_fallback_holds_grip_max_and_reports_it_as_the_floor():
    mpc = GripMPC(GripMPCConfig(horizon=10, contacts=[Contact(normal=[0, 1, 0])]))
    assert mpc.solve(np.zeros(10), [0.0, -1.0, 0.0]).status == "saturated"  # a pull one finger cannot resist
    plan = mpc.solve(np.full(10, np.nan), [0.0, -1.0, 0.0], None, last_command=5.0)
    assert plan.status == "fallback"
    np.testing.assert_array_equal(plan.command, 40.0)
    np.testing.assert_array_equal(plan.no_slip_floor, 40.0)


def test_the_general_forms_re_solve_is_verified_with_its_own_contact_forces(monkeypatch):
    """Pads with μ 0.4 and 0.9 (an even split of the load would leave the weaker cone near the floor): after
    a rejected first solution, the re-solve's plan sits near the floor with every force in its true cone."""
    contacts = LAYOUTS["jaw_x_unequal_mu"]
    cfg = GripMPCConfig(horizon=10, contacts=contacts, formulation="general")
    mpc = GripMPC(cfg)
    floor = float(mpc.no_slip_floor(BATON))
    start = floor + 0.5
    seen = _poison(mpc, monkeypatch, np.maximum(start - 2.0 * np.arange(1, 11), 0.0), refined="sound")
    state = mpc.steady_state(start)
    plan = mpc.solve(np.zeros(10), BATON, state, last_command=start)
    assert plan.status == "optimal", plan.reason
    assert len(seen) == 2  # the first solution was rejected, the re-solve accepted
    normals = np.array([c.normal for c in contacts], float)
    assert cone_excess(plan.contact_forces, normals, [0.4, 0.9], cfg.safety_factor).max() <= TOL
    np.testing.assert_allclose(plan.contact_forces.sum(axis=1), np.broadcast_to(BATON, (10, 3)), atol=TOL)
    assert plan.grip[-1] < floor + 0.05


@pytest.mark.parametrize("solver", ["osqp", "daqp"])
def test_an_open_plan_commands_zero_from_the_actuators_state_and_the_next_solve_is_fresh(solver):
    """open_plan: the plan of a gripper that opens (command 0, no load, no QP); a fallback after it holds 0 N,
    and a solve after it plans what a fresh GripMPC plans."""
    mpc, fresh = GripMPC(GripMPCConfig(solver=solver)), GripMPC(GripMPCConfig(solver=solver))
    reference = np.full(mpc.config.horizon, 12.0)
    mpc.solve(reference, BATON, mpc.steady_state(20.0), last_command=20.0)  # a solve before it
    state = mpc.steady_state(6.0)
    plan = mpc.open_plan(state)
    assert plan.status == "open" and plan.iterations == 0
    np.testing.assert_array_equal(plan.command, 0.0)
    np.testing.assert_array_equal(plan.no_slip_floor, 0.0)
    np.testing.assert_allclose(plan.grip, simulate_grip(mpc.actuator, state, plan.command), atol=1e-9)
    assert plan.grip[0] < 6.0 and plan.grip[-1] < 0.1  # the fingers open along the actuator's response
    np.testing.assert_allclose(plan.contact_forces.sum(axis=1), 0.0, atol=1e-9)  # no load to hold
    assert mpc.solve(reference, np.full(3, np.nan), state).command[0] == 0.0  # a fallback holds 0 N
    state = mpc.steady_state(0.0)
    np.testing.assert_allclose(
        mpc.solve(reference, BATON, state, last_command=0.0).command,
        fresh.solve(reference, BATON, state, last_command=0.0).command,
        atol=1e-6,
    )
    with pytest.raises(ValueError, match="state"):
        mpc.open_plan(np.full(state.shape, np.nan))
    with pytest.raises(ValueError, match="state"):
        mpc.open_plan(np.zeros(state.size + 1))
