"""GripController: ports and rate, no-slip grip by hand, tracking, observer, NaN faults, a small Diagram."""

import logging

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem

from gripmpc.control import GripMPC, GripMPCConfig, GripPlan
from gripmpc.control.let_go import LetGoState
from gripmpc.systems.controller import (
    FAULT_REASONS,
    STATUS_CODES,
    ControllerStatus,
    GripController,
    LetGoConfig,
    anticipated_load,
    with_torsion,
    yield_to_taker,
)

G = 9.81
CFG = GripMPCConfig()
HOLD = np.array([0.0, 0.0, 0.8 * G, 0.0, 0.0, 0.0])  # wrist wrench of a static 0.8 kg hold, in G
FLOOR_08 = CFG.safety_factor * 0.8 * G / (2 * CFG.mu)  # 2 mu f_n >= s m g, by hand: 10.2 N
NAN6 = np.full(6, np.nan)


@pytest.fixture(scope="module")
def controller() -> GripController:
    return GripController(initial_grip=20.0)


class Loop:
    """The controller closed with the MPC's own actuator model, simulated here in numpy."""

    def __init__(self, controller, context=None, grip0=20.0):
        self.c = controller
        self.ctx = context or controller.CreateDefaultContext()
        act = controller.mpc.actuator
        self.A, self.B = np.asarray(act.A), np.asarray(act.B)[:, 0]
        self.C = np.asarray(act.C)[0]
        self.x = controller.mpc.state_from_grip(grip0)

    @property
    def grip(self) -> float:
        return float(self.C @ self.x)

    def tick(self, reference, wrench, measured=None) -> float:
        c, ctx = self.c, self.ctx
        c.GetInputPort("grip_force_reference").FixValue(ctx, np.broadcast_to(reference, (70,)).astype(float))
        c.GetInputPort("wrench").FixValue(ctx, np.asarray(wrench, float))
        c.GetInputPort("grip_force_measured").FixValue(ctx, [self.grip if measured is None else measured])
        ctx.SetDiscreteState(c.EvalUniquePeriodicDiscreteUpdate(ctx))
        u = float(c.GetOutputPort("grip_force_command").Eval(ctx)[0])
        self.x = self.A @ self.x + self.B * u
        return u

    def status(self) -> np.ndarray:
        return self.c.GetOutputPort("status").Eval(self.ctx)


def test_ports_sizes_rate_and_no_feedthrough(controller):
    names = [controller.get_input_port(i).get_name() for i in range(controller.num_input_ports())]
    assert names == ["grip_force_reference", "wrench", "grip_force_measured", "release"]
    assert [controller.GetInputPort(n).size() for n in names] == [70, 6, 1, 1]
    assert controller.GetOutputPort("grip_force_command").size() == 1
    assert controller.GetOutputPort("status").size() == 8
    for name in ("grip_force_command", "plan", "status"):
        port = controller.GetOutputPort(name)
        assert not controller.HasDirectFeedthrough(output_port=port.get_index()), name
    event = controller.GetUniquePeriodicDiscreteUpdateAttribute()
    assert event.period_sec() == CFG.dt == 1 / 120 and event.offset_sec() == 0.0
    context = controller.CreateDefaultContext()
    assert controller.GetOutputPort("grip_force_command").Eval(context)[0] == 20.0


def test_constructs_with_no_arguments_and_holds_the_no_slip_grip():
    """STYLE.md §2.9: defaults just work; zero reference, static 0.8 kg load -> at least s m g / (2 mu)."""
    controller = GripController()
    context = controller.CreateDefaultContext()
    controller.GetInputPort("grip_force_reference").FixValue(context, np.zeros(CFG.horizon))
    controller.GetInputPort("wrench").FixValue(context, HOLD)
    controller.GetInputPort("grip_force_measured").FixValue(context, [0.0])
    command = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).GetAtIndex(0)
    assert command >= FLOOR_08 - 1e-6


def test_zero_reference_settles_on_the_no_slip_floor_and_never_below(controller):
    loop = Loop(controller)
    commands = [loop.tick(0.0, HOLD) for _ in range(60)]
    assert min(commands) >= FLOOR_08 - 1e-6
    assert commands[-1] == pytest.approx(FLOOR_08, abs=0.05)  # the cheapest safe grip
    assert loop.grip >= FLOOR_08 - 0.05
    plan = controller.GetOutputPort("plan").Eval(loop.ctx).plan
    assert plan.no_slip_floor[0] == pytest.approx(FLOOR_08, rel=0.05)  # the MPC's pyramid floor >= the cone's


def test_it_tracks_a_reference_above_the_floor(controller):
    loop = Loop(controller, grip0=12.0)
    for _ in range(60):
        loop.tick(18.0, HOLD)
    assert loop.grip == pytest.approx(18.0, abs=0.1)
    assert controller.GetOutputPort("status").Eval(loop.ctx)[0] == STATUS_CODES["optimal"]


@settings(max_examples=15, deadline=None)
@given(
    load=st.tuples(st.floats(-8, 8), st.floats(-5, 5), st.floats(0, 18)),
    reference=st.floats(0, 40),
)
def test_the_command_never_drops_below_the_no_slip_grip_of_the_load(controller, load, reference):
    wrench = np.array([*load, 0.0, 0.0, 0.0])
    floor = CFG.safety_factor * np.hypot(load[0], load[2]) / (2 * CFG.mu)  # y (squeeze) is not friction
    loop = Loop(controller, grip0=20.0)
    for _ in range(3):
        u = loop.tick(reference, wrench)
        assert np.isfinite(u)
        assert u >= min(floor, CFG.grip_max) - 1e-6
        assert u <= CFG.grip_max + 1e-9


def test_the_first_command_is_gripmpc_on_the_advanced_reference():
    """One tick from rest: the controller's command equals a fresh GripMPC fed the reference advanced by 2."""
    controller = GripController(initial_grip=15.0)
    reference = 15.0 + 3.0 * np.sin(np.arange(70) / 5.0)
    loop = Loop(controller, grip0=15.0)
    u = loop.tick(reference, HOLD)
    plan = controller.GetOutputPort("plan").Eval(loop.ctx).plan
    advanced = np.concatenate([reference[2:], [reference[-1]] * 2])
    x0 = controller.mpc.steady_state(15.0)
    expected = GripMPC(CFG).solve(advanced, HOLD[:3], x0, last_command=15.0).command
    assert u == pytest.approx(expected[0], abs=1e-9)
    np.testing.assert_allclose(plan.command, expected, atol=1e-9)
    unshifted = GripMPC(CFG).solve(reference, HOLD[:3], x0, last_command=15.0).command
    assert np.abs(unshifted - expected).max() > 0.1  # the test can tell a missing shift


def test_the_observer_corrects_the_actuator_state_from_the_measured_grip():
    """Estimate starts at rest at 0 N while the real actuator sits at 18 N: the filter must find it.

    The actuator is fast and stable, so even a pure prediction forgets its initial error within ~0.2 s; what
    only a correction does is match the measured grip on the first tick (C M ~ 1 when R << Q).
    """
    controller = GripController(initial_grip=0.0)
    loop = Loop(controller, grip0=18.0)
    errors, grip_errors = [], []
    for _ in range(40):
        x_true = loop.x.copy()  # the state whose output this tick measures
        loop.tick(18.0, HOLD)
        estimate = controller.GetOutputPort("plan").Eval(loop.ctx).state_estimate
        errors.append(np.linalg.norm(estimate - x_true) / np.linalg.norm(x_true))
        grip_errors.append(abs(loop.C @ estimate - loop.C @ x_true))
    assert grip_errors[0] < 1.0  # corrected at once (C M ~ 0.97): within 1 N of the measured 18 N
    assert errors[-1] < 1e-6


@pytest.mark.parametrize(
    "bad, fault",
    [("wrench", 2), ("reference", 1), ("measured", 3)],
)
def test_a_nan_input_falls_back_safely_logs_once_and_recovers(bad, fault, caplog):
    controller = GripController(initial_grip=20.0)
    loop = Loop(controller)
    for _ in range(20):
        last = loop.tick(14.0, HOLD)
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="gripmpc"):
        for k in range(5):
            args = dict(reference=14.0, wrench=HOLD, measured=None)
            if bad == "wrench":
                args["wrench"] = NAN6
            elif bad == "reference":
                args["reference"] = np.nan
            else:
                args["measured"] = np.nan
            u = loop.tick(**args)
            if k == 0:
                first = u
            assert np.isfinite(u) and u >= max(last, FLOOR_08) - 1e-9  # max(last command, no-slip floor)
            status = loop.status()
            assert status[0] == STATUS_CODES["fallback"] and status[3] == fault
            assert np.isfinite(controller.GetOutputPort("status").Eval(loop.ctx)).all()
            out = controller.GetOutputPort("plan").Eval(loop.ctx)
            assert out.fault == FAULT_REASONS[fault] and out.plan.status == "fallback"
            assert np.isfinite(out.plan.command).all() and np.isfinite(out.state_estimate).all()
        faults = [
            r
            for r in caplog.records
            if r.name == "gripmpc.systems.controller" and r.levelno == logging.WARNING
        ]
        assert len(faults) == 1 and faults[0].getMessage() == (
            f"grip controller fault: {FAULT_REASONS[fault]}; fallback command {first:.3f} N "
            "(GripMPC fallback: non-finite input (NaN or inf))"
        )
        mpc_warnings = [r for r in caplog.records if r.name == "gripmpc.control.mpc"]
        assert len(mpc_warnings) == 1  # GripMPC's own warning on the first tick of the fault only
        assert not any("recovered" in r.getMessage() for r in caplog.records)
        loop.tick(14.0, HOLD)
        loop.tick(14.0, HOLD)
        assert loop.status()[3] == 0 and loop.status()[0] == STATUS_CODES["optimal"]
        recovered = [r.getMessage() for r in caplog.records if "recovered" in r.getMessage()]
        assert recovered == [f"grip controller recovered from {FAULT_REASONS[fault]!r}"]
        loop.tick(**args)  # a second fault: GripMPC warns again (the first fault's filter is gone)
        mpc_warnings = [r for r in caplog.records if r.name == "gripmpc.control.mpc"]
        assert len(mpc_warnings) == 2


def test_a_nan_wrench_keeps_the_floor_of_the_last_valid_load_in_this_context():
    """The fallback floor comes from the context's state, not from what the solver saw last."""
    controller = GripController(initial_grip=25.0)
    heavy = np.array([0.0, 0.0, 1.8 * G, 0.0, 0.0, 0.0])
    loop = Loop(controller, grip0=25.0)
    for _ in range(10):
        loop.tick(0.0, heavy)  # holds 1.8 kg: floor 23 N
    saved = loop.ctx.Clone()
    other = Loop(controller, grip0=25.0)
    for _ in range(60):
        other.tick(0.0, HOLD)  # another context teaches the shared GripMPC a light load and a low command
    replay = Loop(controller, context=saved, grip0=25.0)
    u = replay.tick(0.0, NAN6)
    assert u >= CFG.safety_factor * 1.8 * G / (2 * CFG.mu) - 1e-9


def test_plan_port_holds_the_last_gripplan(controller):
    loop = Loop(controller)
    u = loop.tick(16.0, HOLD)
    out = controller.GetOutputPort("plan").Eval(loop.ctx)
    assert isinstance(out, ControllerStatus) and isinstance(out.plan, GripPlan)
    assert out.plan.command[0] == u and out.plan.command.shape == (70,)
    assert out.plan.contact_forces.shape == (70, 2, 3)
    np.testing.assert_allclose(out.load, HOLD[:3])
    # the contact forces balance the load (computed from the plan, checked by hand)
    np.testing.assert_allclose(
        out.plan.contact_forces.sum(axis=1), np.broadcast_to(HOLD[:3], (70, 3)), atol=1e-5
    )


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(initial_grip=-1.0), "initial_grip"),
        (dict(initial_grip=float("nan")), "initial_grip"),
        (dict(reference_lead=70), "reference_lead"),
        (dict(config="x"), "config"),
        (dict(config=GripMPCConfig(mu=-0.5)), "mu"),
        (dict(measurement_noise=0.0), "measurement_noise"),
        (dict(pull_axis=(0.0, 0.0, 0.0)), "pull_axis"),
        (dict(load_lead=-0.01), "load_lead"),
        (dict(load_lead=0.6), "load_lead"),  # not under the 70-tick horizon (0.583 s)
        (dict(load_lead=float("nan")), "load_lead"),
    ],
)
def test_bad_arguments_are_value_errors_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name):
        GripController(**kwargs)


def test_in_a_diagram_with_a_drake_actuator_it_holds_and_tracks():
    """Controller -> LinearSystem (the MPC's actuator matrices, period dt) -> back: no algebraic loop."""
    controller = GripController(initial_grip=15.0)
    act = controller.mpc.actuator
    builder = DiagramBuilder()
    ctrl = builder.AddNamedSystem("grip_controller", controller)
    actuator = builder.AddNamedSystem(
        "actuator",
        LinearSystem(np.asarray(act.A), np.asarray(act.B), np.asarray(act.C), np.asarray(act.D), CFG.dt),
    )
    reference = builder.AddSystem(ConstantVectorSource(np.full(70, 17.0)))
    wrench = builder.AddSystem(ConstantVectorSource(HOLD))
    builder.Connect(reference.get_output_port(), ctrl.GetInputPort("grip_force_reference"))
    builder.Connect(wrench.get_output_port(), ctrl.GetInputPort("wrench"))
    builder.Connect(ctrl.GetOutputPort("grip_force_command"), actuator.get_input_port())
    builder.Connect(actuator.get_output_port(), ctrl.GetInputPort("grip_force_measured"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    actuator_context = actuator.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    actuator_context.SetDiscreteState(controller.mpc.state_from_grip(15.0))
    simulator.AdvanceTo(0.5)
    grip = actuator.get_output_port().Eval(actuator_context)[0]
    assert grip == pytest.approx(17.0, abs=0.1)


def first_command(wrench, release=None) -> float:
    controller = GripController(initial_grip=0.0)
    context = controller.CreateDefaultContext()
    controller.GetInputPort("grip_force_reference").FixValue(context, np.zeros(CFG.horizon))
    controller.GetInputPort("wrench").FixValue(context, wrench)
    controller.GetInputPort("grip_force_measured").FixValue(context, [0.0])
    if release is not None:
        controller.GetInputPort("release").FixValue(context, [release])
    return controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).GetAtIndex(0)


def test_yield_to_taker_drops_only_what_the_taker_pulls_or_lifts():
    x, z = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(yield_to_taker(np.array([-3.0, 0.5, 7.85]), x, z), [0.0, 0.5, 7.85])
    np.testing.assert_allclose(yield_to_taker(np.array([2.0, 0.0, 7.85]), x, z), [2.0, 0.0, 7.85])  # a push
    # The taker lifts beyond the weight: the jaws would hold the object down (L_z < 0): not any more.
    np.testing.assert_allclose(yield_to_taker(np.array([-1.0, 0.0, -2.0]), x, z), [0.0, 0.0, 0.0])
    np.testing.assert_allclose(yield_to_taker(np.array([0.0, 3.0, -2.0]), x, z), [0.0, 3.0, 0.0])


def run_wrenches(wrenches, releases, *, reference=0.0, let_go=None, torsion_radius=None, load_lead=0.0):
    """Drive a default controller tick by tick with wrist wrenches (n, 6) and ``releases`` (n,); returns the
    commands (n,) and the status vectors (n, 8)."""
    controller = GripController(
        initial_grip=20.0, let_go=let_go, torsion_radius=torsion_radius, load_lead=load_lead
    )
    context = controller.CreateDefaultContext()
    controller.GetInputPort("grip_force_reference").FixValue(context, np.full(CFG.horizon, reference))
    controller.GetInputPort("grip_force_measured").FixValue(context, [20.0])
    commands, statuses = [], []
    for wrench, release in zip(wrenches, releases, strict=True):
        controller.GetInputPort("wrench").FixValue(context, np.asarray(wrench, float))
        controller.GetInputPort("release").FixValue(context, [release])
        context.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(context))
        commands.append(controller.GetOutputPort("grip_force_command").Eval(context)[0])
        statuses.append(controller.GetOutputPort("status").Eval(context).copy())
    return np.array(commands), np.array(statuses)


def run_ticks(loads, releases, *, reference=0.0, let_go=None, load_lead=0.0):
    """:func:`run_wrenches` with wrench forces ``loads`` (n, 3) and no torque."""
    wrenches = np.hstack([np.asarray(loads, float), np.zeros((len(loads), 3))])
    return run_wrenches(wrenches, releases, reference=reference, let_go=let_go, load_lead=load_lead)


def test_anticipated_load_leads_a_rising_load_up_to_the_held_one_and_leaves_a_falling_one():
    held = np.array([0.0, 0.0, 7.85])
    up = anticipated_load(
        np.array([0.0, 0.0, 4.0]), np.array([0.0, 0.0, 4.0]), np.array([0.0, 0.0, 3.0]), held, 3
    )
    np.testing.assert_allclose(up, [0.0, 0.0, 7.0])  # 4 N rising 1 N a tick, 3 ticks ahead
    near = anticipated_load(
        np.array([1.0, 0.0, 6.0]), np.array([0.0, 0.0, 6.0]), np.array([0.0, 0.0, 5.0]), held, 3
    )
    np.testing.assert_allclose(near, np.array([1.0, 0.0, 6.0]) * 7.85 / 6.0)  # capped at the held load
    down = np.array([0.0, 0.0, 3.0])
    np.testing.assert_array_equal(anticipated_load(down, down, np.array([0.0, 0.0, 4.0]), held, 3), down)
    unknown = anticipated_load(down, down, np.zeros(3), np.zeros(3), 3)  # no held load yet: as measured
    np.testing.assert_array_equal(unknown, down)


def test_the_floor_of_a_load_handed_back_leads_its_rise_by_load_lead():
    """After release the giver's grip sits on the floor of the 30 % it still carries; the taker then hands
    the load back (30 % to 100 % of 0.8 kg in 0.1 s). With a 25 ms lead (three ticks) each rising tick's
    command holds the load extrapolated three ticks on its last rise (at most the held load), and so the
    next tick's load; without it the command holds only the load it has sensed, below the next tick's."""
    w = 0.8 * G
    rise = 0.3 + 0.7 * (1 - np.cos(np.linspace(0.0, np.pi, 13))) / 2  # over 12 ticks, smooth
    share = np.r_[np.ones(30), np.full(40, 0.3), rise, np.ones(20)]
    loads = np.c_[np.zeros((share.size, 2)), share * w]
    releases = np.r_[np.zeros(30), np.ones(share.size - 30)]
    floor_of = lambda s: CFG.safety_factor * s * w / (2 * CFG.mu)  # noqa: E731
    rising = np.arange(71, 82)  # the ticks whose load rose since the last one
    extrapolated = np.minimum(share[rising] + 3 * (share[rising] - share[rising - 1]), 1.0)
    led, _ = run_ticks(loads, releases, load_lead=0.025)
    sensed, _ = run_ticks(loads, releases, load_lead=0.0)
    np.testing.assert_allclose(led[rising], np.maximum(floor_of(extrapolated), sensed[rising]), atol=1e-6)
    assert (led[rising] >= floor_of(share[rising + 1]) - 1e-6).all()
    assert (sensed[rising] < floor_of(share[rising + 1]) - 0.05).all()
    np.testing.assert_allclose(led[:71], sensed[:71])  # no rise, no lead: the same commands


def test_the_giver_lets_go_of_a_residual_load_once_the_taker_carries_the_object():
    """A taker carrying 90 % of a 0.8 kg baton leaves 0.785 N on the giver: its no-slip floor (1.02 N) would
    keep the fingers on the baton for ever. Once the filtered share stays <= 0.2 for 0.1 s the floor goes."""
    w = 0.8 * G
    n_hold, n_after = 30, 60
    loads = np.array([[0.0, 0.0, w]] * n_hold + [[0.0, 0.0, 0.1 * w]] * n_after)
    releases = np.r_[np.zeros(n_hold), np.ones(n_after)]
    commands, status = run_ticks(loads, releases)
    floor_residual = CFG.safety_factor * 0.1 * w / (2 * CFG.mu)
    assert commands[n_hold + 2] >= floor_residual - 1e-6  # just after release: the floor still holds
    # The share filter (tau 30 ms) falls below 0.2 after a few ticks, then 12 ticks of dwell (0.1 s).
    share_below = int(np.argmax(status[n_hold:, 6] <= 0.2))
    gain = 1 - np.exp(-(1 / 120) / LetGoConfig().share_time_constant)
    assert share_below == int(np.ceil(np.log((0.2 - 0.1) / 0.9) / np.log(1 - gain))) - 1
    let_go = int(np.argmax(status[:, 7] > 0.5))
    assert let_go - n_hold - share_below == 11  # 12 ticks at or below, the first one included
    assert np.all(commands[let_go:] < 1e-3)  # reference 0, no floor: the fingers open
    assert np.all(commands[:let_go] >= floor_residual - 1e-6)
    # From the let-go on the plan is that of an opening gripper (no QP); before it, every tick was solved.
    assert (status[let_go:, 0] == STATUS_CODES["open"]).all() and (status[let_go:, 5] == 0).all()
    assert (status[:let_go, 0] == STATUS_CODES["optimal"]).all()


def test_the_held_load_is_the_load_before_the_trigger_not_at_it():
    """A taker who lifts the 0.8 kg baton beyond its weight while the trigger waits (the wrench goes from
    +7.85 N to -1 N over the 6 ticks before release starts) must be let go at once, its lift seen as one: the
    held load is the mean load 0.2-0.1 s before release (+7.85 N), so the share reads -0.13, a lift. Taken at
    the release tick (-1 N) the share of the -12 N the giver then holds the baton down with would read +12:
    a load the giver must keep."""
    w = 0.8 * G
    n_hold = 40
    ramp = np.linspace(w, -1.0, 7)[1:]  # the last 6 ticks before release
    loads = np.array(
        [[0.0, 0.0, w]] * (n_hold - 6) + [[0.0, 0.0, z] for z in ramp] + [[0.0, 0.0, -12.0]] * 30
    )
    releases = np.r_[np.zeros(n_hold), np.ones(30)]
    commands, status = run_ticks(loads, releases)
    held = w  # 0.2 .. 0.1 s before release: all samples at the hold
    assert status[n_hold + 3, 6] < 0  # the filtered share heads from 1 towards -12 / held (tau 30 ms)
    # Let go after release starts, by the lift's ticks at the latest (here sooner: the command had already
    # fallen below the fingers' open threshold while the wrench fell, so the release has run its course).
    lifted = LetGoConfig().lifted_samples
    first = int(np.argmax(status[:, 7] > 0.5))
    assert status[first, 7] == 1.0 and n_hold <= first <= n_hold + lifted - 1
    assert np.all(commands[n_hold + lifted + 1 :] < 1e-3)  # let go: no floor, the fingers open
    assert -12.0 / held <= LetGoConfig().lifted_share


def test_the_giver_never_lets_go_of_a_load_the_taker_does_not_carry():
    """A weak taker takes 60 % of the weight at most: the giver keeps its floor for 40 % for good."""
    w = 0.8 * G
    loads = np.array([[0.0, 0.0, w]] * 30 + [[0.0, 0.0, 0.4 * w]] * 120)
    commands, status = run_ticks(loads, np.r_[np.zeros(30), np.ones(120)])
    assert not status[:, 7].any()
    assert commands[-1] >= CFG.safety_factor * 0.4 * w / (2 * CFG.mu) - 1e-6


def test_a_biased_wrist_sensor_does_not_keep_the_fingers_on_the_baton():
    """A 0.8 N bias on every force axis reads as a 1.39 N load after the transfer (floor 1.8 N > 1 N, the
    fingers would never open); its share of the held weight (along the lift axis) is 0.8 / (m g + 0.8) =
    0.09, so the giver lets go."""
    w, b = 0.8 * G, np.full(3, 0.8)
    loads = np.array([np.array([0.0, 0.0, w]) + b] * 30 + [b] * 60)
    commands, status = run_ticks(loads, np.r_[np.zeros(30), np.ones(60)])
    assert status[-1, 6] == pytest.approx(b[2] / (w + b[2]), rel=1e-3)
    assert status[-1, 7] == 1.0 and commands[-1] < 1e-3


def test_a_release_that_has_run_its_course_is_not_undone_by_a_biased_sensor():
    """The taker lifts the 0.8 kg baton out of the fingers for 5 ticks (fewer than the 6 lift samples set
    here, so that the lift rule does not let go first): its lift is yielded, the command falls to 0. Then
    the fingers lose contact and a 0.8 N bias on every force axis reads as a last bit of load (share 0.1 <=
    0.2) whose floor, 1.04 N, would close the fingers again for the rest of the dwell onto a baton being
    lifted away. Below the open threshold the giver lets go at once
    instead; with the rule off (``opened_grip=0``) the command rises back for 9 ticks."""
    w, b = 0.8 * G, np.full(3, 0.8)
    n = 30
    loads = np.array([np.array([0.0, 0.0, w]) + b] * n + [b + [0.0, 0.0, -3.0]] * 5 + [b] * 30)
    releases = np.r_[np.zeros(n), np.ones(len(loads) - n)]
    commands, status = run_ticks(loads, releases, let_go=LetGoConfig(lifted_samples=6))
    opened = n + int(np.argmax(commands[n:] < LetGoConfig().opened_grip))
    assert status[opened + 1, 7] == 1.0 and not status[:opened, 7].any()
    assert np.all(commands[opened:] < 1e-3)  # the fingers stay open
    ablated, _ = run_ticks(loads, releases, let_go=LetGoConfig(lifted_samples=6, opened_grip=0.0))
    assert np.count_nonzero(ablated[opened:] > LetGoConfig().opened_grip) == 9


def test_the_floor_returns_as_soon_as_the_taker_lets_go_again():
    w = 0.8 * G
    loads = np.array([[0.0, 0.0, w]] * 30 + [[0.0, 0.0, 0.0]] * 60 + [[0.0, 0.0, w]] * 30)
    commands, status = run_ticks(loads, np.r_[np.zeros(30), np.ones(90)])
    assert status[89, 7] == 1.0 and commands[89] < 1e-3
    # Hysteresis: once let go, the floor returns when the share passes 0.5 (not at 0.2: noise, last touches).
    assert status[90 + int(np.argmax(status[90:, 6] > 0.2)), 7] == 1.0
    back = 90 + int(np.argmax(status[90:, 6] > LetGoConfig().regrip_share))
    assert status[back, 7] == 0.0
    assert commands[back] >= CFG.safety_factor * status[back, 6] * w / (2 * CFG.mu) - 1e-6
    assert commands[-1] >= CFG.safety_factor * w / (2 * CFG.mu) - 1e-6


def test_a_hold_reference_is_still_tracked_after_letting_go():
    """Letting go drops the floor, not the policy: a giver told to hold (reference 20 N) keeps 20 N."""
    w = 0.8 * G
    loads = np.array([[0.0, 0.0, w]] * 30 + [[0.0, 0.0, 0.0]] * 90)
    commands, status = run_ticks(loads, np.r_[np.zeros(30), np.ones(90)], reference=20.0)
    assert status[-1, 7] == 1.0
    assert commands[-1] == pytest.approx(20.0, abs=0.05)
    assert status[-1, 0] == STATUS_CODES["optimal"]  # still solved: the policy holds


def test_a_pull_is_held_against_until_the_taker_carries_the_object_then_yielded():
    """Before release, and after it while the giver still carries most of the weight, the jaws resist a
    6 N pull too: floor s·‖(P, m g)‖/(2μ), by hand. Once the taker carries 90 % of the weight the pull is
    yielded — from the first sample that says so, before the filtered share follows: the command falls at the
    rate limit at once — to the floor of the weight left on the giver, s·0.1 m g/(2μ), and never below it."""
    w = 0.8 * G
    pull = np.array([-6.0, 0.0, w, 0.0, 0.0, 0.0])  # the taker pulls with 6 N towards +x_G
    with_pull = CFG.safety_factor * np.hypot(6.0, w) / (2 * CFG.mu)
    assert first_command(pull) >= with_pull - 1e-6  # release port unconnected: no yield
    assert first_command(pull, release=0.0) >= with_pull - 1e-6
    assert first_command(pull, release=1.0) >= with_pull - 1e-6  # the giver still carries it all
    loads = np.array([[0.0, 0.0, w]] * 30 + [[-6.0, 0.0, 0.1 * w]] * 20)
    commands, status = run_ticks(loads, np.r_[np.zeros(30), np.ones(20)], reference=0.0)
    step = CFG.grip_rate_max * CFG.dt - CFG.margin
    assert commands[30] == pytest.approx(commands[29] - step, abs=1e-4)  # the sample's 10 %: yielded at once
    assert commands[30] < CFG.safety_factor * np.hypot(6.0, 0.1 * w) / (2 * CFG.mu)  # not held against
    yielding = int(np.argmax(status[:, 6] <= LetGoConfig().share))
    assert 30 < yielding < 45 and status[yielding, 7] == 0.0  # yielding, not yet let go
    floor_weight = CFG.safety_factor * 0.1 * w / (2 * CFG.mu)
    let_go = int(np.argmax(status[:, 7] > 0.5))
    assert let_go - yielding == 11  # 12 ticks (0.1 s) of dwell, then the floor goes
    assert np.all(commands[yielding:let_go] >= floor_weight - 1e-6)  # the MPC's rate limit brings it down
    np.testing.assert_allclose(commands[yielding + 2 : let_go], floor_weight, atol=1e-3)


@pytest.mark.parametrize("pull, let_go", [(10.0, True), (8.0, False)])
def test_a_taker_who_pulls_harder_than_the_jaws_can_hold_is_let_go_if_it_carries_the_weight(pull, let_go):
    """After release starts the taker carries half of the 0.8 kg baton and pulls it away, twisting it with
    0.8 N·m about the squeeze axis: the floor s·hypot(‖(P, m g / 2)‖, 0.8 / 0.0166) / (2 μ) ≈ 64 N is beyond
    grip_max (40 N), so holding on cannot keep it from sliding. With a 10 N pull the taker already supplies
    ‖(10, 0, 3.92)‖ = 10.7 N >= s m g = 10.2 N: let go on the third tick, and the fingers stay open while the
    share, 0.72 at the let-go, falls towards 0.5 (it has not risen again). With an 8 N pull it supplies
    8.9 N < s m g: not enough margin to carry the weight alone, so the giver holds on at grip_max."""
    w = 0.8 * G
    pulled = [-pull, 0.0, 0.5 * w, 0.0, 0.8, 0.0]
    floor = CFG.safety_factor * np.hypot(np.hypot(pull, 0.5 * w), 0.8 / 0.0166) / (2 * CFG.mu)
    assert floor > CFG.grip_max
    wrenches = np.array([[0.0, 0.0, w, 0.0, 0.0, 0.0]] * 30 + [pulled] * 30)
    commands, status = run_wrenches(wrenches, np.r_[np.zeros(30), np.ones(30)], torsion_radius=0.0166)
    samples = LetGoConfig().overpowered_samples
    if let_go:
        assert not status[: 30 + samples - 1, 7].any() and status[30 + samples - 1 :, 7].all()
        assert status[30 + samples - 1, 6] > LetGoConfig().regrip_share  # the old hysteresis would re-close
        assert np.all(commands[30 + samples - 1 :] < 1e-3)
    else:
        assert not status[:, 7].any()
        np.testing.assert_allclose(commands[32:], CFG.grip_max)


def test_after_letting_go_of_a_pulling_taker_the_floor_returns_once_the_share_rises_again():
    """Let go of a 10 N pull with half the weight on the taker (above); then the taker lets go: the share
    climbs from its lowest since the let-go (about 0.5) and the floor returns once it has risen by
    regrip_share - share (0.3), with the whole weight's floor soon after."""
    w = 0.8 * G
    wrenches = np.array(
        [[0.0, 0.0, w, 0.0, 0.0, 0.0]] * 30
        + [[-10.0, 0.0, 0.5 * w, 0.0, 0.8, 0.0]] * 30
        + [[0.0, 0.0, w, 0.0, 0.0, 0.0]] * 30
    )
    commands, status = run_wrenches(wrenches, np.r_[np.zeros(30), np.ones(60)], torsion_radius=0.0166)
    assert status[59, 7] == 1.0 and status[59, 6] == pytest.approx(0.5, abs=0.01)
    back = 60 + int(np.argmax(status[60:, 7] < 0.5))
    rise = LetGoConfig().regrip_share - LetGoConfig().share
    assert status[back, 6] > status[59, 6] + rise and status[back - 1, 6] <= status[59, 6] + rise
    assert not status[back:, 7].any()
    assert commands[-1] >= CFG.safety_factor * w / (2 * CFG.mu) - 1e-6


def test_a_twist_about_the_squeeze_axis_raises_the_floor_by_hand():
    """A 0.3 N·m twist about y_G on pads 16.6 mm out adds 0.3/0.0166 N in quadrature to the load."""
    controller = GripController(initial_grip=0.0, torsion_radius=0.0166)
    context = controller.CreateDefaultContext()
    controller.GetInputPort("grip_force_reference").FixValue(context, np.zeros(CFG.horizon))
    controller.GetInputPort("wrench").FixValue(context, [0.0, 0.0, 0.8 * G, 0.0, 0.3, 0.0])
    controller.GetInputPort("grip_force_measured").FixValue(context, [0.0])
    command = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).GetAtIndex(0)
    expected = CFG.safety_factor * np.hypot(0.8 * G, 0.3 / 0.0166) / (2 * CFG.mu)
    assert command == pytest.approx(expected, rel=1e-4)
    assert first_command([0.0, 0.0, 0.8 * G, 0.0, 0.3, 0.0]) == pytest.approx(FLOOR_08, rel=1e-4)  # ignored
    alone = with_torsion(np.array([0.0, 2.0, 0.0]), 0.1, 0.02, np.array([0.0, 1.0, 0.0]))
    assert alone[1] == 2.0 and np.hypot(alone[0], alone[2]) == pytest.approx(5.0)  # the twist alone, in x-z


def test_once_release_started_a_lift_is_never_held_down():
    """The tick release starts, the taker lifts 3 N beyond the weight (the jaws would hold the baton down,
    L_z = -3 N) while the filtered share is still high: the floor is 0, not s * 3 / (2 mu) = 3.6 N; before
    release the same load keeps that floor."""
    w = 0.8 * G
    lifted = [0.0, 0.0, -3.0]
    _, status = run_ticks(np.array([[0.0, 0.0, w]] * 30 + [lifted]), np.r_[np.zeros(30), 1.0])
    assert status[-1, 6] > LetGoConfig().share  # not yet carried by the share's measure
    assert status[-1, 1] == pytest.approx(0.0, abs=1e-9)
    _, held = run_ticks(np.array([[0.0, 0.0, w]] * 30 + [lifted]), np.zeros(31))
    assert held[-1, 1] == pytest.approx(CFG.safety_factor * 3.0 / (2 * CFG.mu), rel=1e-6)


def test_the_held_load_is_the_hold_before_a_take_that_began_long_before_release():
    """A late trigger: the taker took half of the 0.8 kg baton over the 0.6 s before release starts (a slow
    take that the trigger saw late). The held load is the giver-only hold before the take (m g), so the half
    left reads as a share of 0.50; a window inside the take (0.2-0.1 s before release, where the load was
    already down to 0.58-0.67 m g) would read 0.5 / 0.62 = 0.8 and hold the baton for good."""
    w = 0.8 * G
    take = w * (1.0 - 0.5 * np.linspace(0.0, 1.0, 72))  # 0.6 s, ending at release
    z = np.r_[np.full(60, w), take, np.full(40, 0.5 * w)]
    releases = np.r_[np.zeros(60 + 72), np.ones(40)]
    _, status = run_ticks(np.c_[np.zeros((z.size, 2)), z], releases)
    assert status[-1, 6] == pytest.approx(0.5, abs=1e-3)


def test_once_let_go_a_taker_handing_back_40_percent_is_not_gripped_again():
    """After the let-go the taker hands back 40 % of the 0.8 kg baton (3.1 N): below regrip_share (0.5), so
    the fingers stay open (the hysteresis); at 60 % they close on the floor of what the giver then carries.
    Tested at ``share`` (0.2) instead, the hysteresis would close them at once on the 40 % (4 N)."""
    w = 0.8 * G
    for back, regripped in ((0.4, False), (0.6, True)):
        z = np.r_[np.full(30, w), np.zeros(40), np.full(60, back * w)]
        commands, status = run_ticks(np.c_[np.zeros((z.size, 2)), z], np.r_[np.zeros(30), np.ones(100)])
        assert status[69, 7] == 1.0 and commands[69] == 0.0  # let go, the fingers open
        if regripped:
            assert status[-1, 7] == 0.0
            assert commands[-1] >= CFG.safety_factor * back * w / (2 * CFG.mu) - 1e-6
        else:
            assert status[70:, 7].all() and np.all(commands[70:] == 0.0)


def test_anticipated_load_leads_a_rise_below_one_newton_too():
    """0.4 N -> 0.6 N in one tick, three ticks of lead: 0.6 + 3 x 0.2 = 1.2 N, twice the load (well under
    the held 7.85 N); a load that holds still (no rise) is left as it is."""
    held = np.array([0.0, 0.0, 7.85])
    now, before = np.array([0.0, 0.0, 0.6]), np.array([0.0, 0.0, 0.4])
    np.testing.assert_allclose(anticipated_load(now, now, before, held, 3), [0.0, 0.0, 1.2], rtol=1e-12)
    np.testing.assert_array_equal(anticipated_load(now, now, now, held, 3), now)


def test_with_torsion_at_one_newton_metre_along_an_x_squeeze_axis_and_with_a_small_pull():
    """By hand: a 1 N·m twist on pads 0.25 m out adds 4 N in quadrature to a 3 N load across the squeeze
    axis (5 N, same direction); a twist on a load that lies along an x squeeze axis puts its 5 N along z
    (x × y, y being the axis' smallest component); a 0.5 N pull keeps its direction (0.5 ⊕ 1.2 = 1.3 N
    along it)."""
    y, x = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(with_torsion(np.array([0.0, 0.0, 3.0]), 1.0, 0.25, y), [0.0, 0.0, 5.0])
    np.testing.assert_allclose(with_torsion(np.array([2.0, 0.0, 0.0]), 0.1, 0.02, x), [2.0, 0.0, 5.0])
    np.testing.assert_allclose(with_torsion(np.array([0.5, 0.0, 0.0]), 0.012, 0.01, y), [1.3, 0.0, 0.0])


def test_a_taker_pressing_the_baton_down_harder_than_the_jaws_can_hold_is_not_let_go():
    """After release the taker presses the 0.8 kg baton down with 40 N: its floor, s (m g + 40) / (2 μ) =
    62 N, is beyond grip_max and the taker supplies 40 N >= s m g, but it pulls nothing out of the giver's
    hand (no force along the pull axis): the giver holds at grip_max and never lets go."""
    w = 0.8 * G
    assert CFG.safety_factor * (w + 40.0) / (2 * CFG.mu) > CFG.grip_max and 40.0 >= CFG.safety_factor * w
    loads = np.array([[0.0, 0.0, w]] * 30 + [[0.0, 0.0, w + 40.0]] * 20)
    commands, status = run_ticks(loads, np.r_[np.zeros(30), np.ones(20)])
    assert not status[:, 7].any()
    np.testing.assert_allclose(commands[35:], CFG.grip_max)


def test_a_pull_harder_than_the_jaws_can_hold_for_fewer_ticks_than_overpowered_samples_is_held():
    """Five ticks after release started, the 10 N pull of the let-go case above for two ticks only
    (overpowered_samples is 3), then the whole weight again: the giver never lets go, and the floor of the
    whole weight returns (the ticks before the pull count no pull)."""
    w = 0.8 * G
    samples = LetGoConfig().overpowered_samples
    pulled = [-10.0, 0.0, 0.5 * w, 0.0, 0.8, 0.0]
    wrenches = np.array([HOLD] * 35 + [pulled] * (samples - 1) + [HOLD] * 20)
    commands, status = run_wrenches(
        wrenches, np.r_[np.zeros(30), np.ones(samples + 24)], torsion_radius=0.0166
    )
    assert not status[:, 7].any()
    assert commands[-1] >= FLOOR_08 - 1e-6


def test_the_overpowered_count_restarts_at_the_let_go_and_at_a_tick_that_is_not_overpowered():
    """``_count_overpowered`` by hand: a 60 N pull on a 0.8 kg hold (floor 1.3 x 60.1 N > grip_max, the taker
    supplies 60.1 N >= s m g) counts up; at overpowered_samples it lets go (dwell served) and the count
    restarts at 0; a tick without the pull resets the count to 0."""
    c = GripController(initial_grip=20.0)
    w = 0.8 * G
    hold, pull = np.array([0.0, 0.0, w]), np.array([-60.0, 0.0, 0.5 * w])
    samples = LetGoConfig().overpowered_samples
    counted = c._count_overpowered(pull, pull, hold, LetGoState(overpowered=samples - 2))
    assert counted.overpowered == samples - 1 and counted.dwell == 0.0
    at = c._count_overpowered(pull, pull, hold, LetGoState(overpowered=samples - 1))
    assert at.overpowered == 0 and at.dwell == LetGoConfig().dwell
    calm = c._count_overpowered(hold, hold, hold, LetGoState(overpowered=samples - 1))
    assert calm.overpowered == 0 and calm.dwell == 0.0


def _broken_plans(mpc, first):
    """``mpc.solve`` made to break GripMPC's promise of finite plans (first command ``first()``, then NaN;
    an inf grip, a NaN floor and contact force; an unknown status; 17 iterations): what the state guard is
    for."""
    solve = mpc.solve

    def broken(reference, load, state, last_command=None):
        plan = solve(reference, load, state, last_command=last_command)
        n = len(plan.command)
        command = np.full(n, first())
        command[1] = np.nan
        grip = np.full(n, 5.0)
        grip[2] = np.inf
        floor = np.array(plan.no_slip_floor, dtype=float)
        floor[3] = np.nan
        contacts = np.array(plan.contact_forces, dtype=float)
        contacts[0, 0, 0] = np.nan
        return GripPlan(
            command=command,
            grip=grip,
            contact_forces=contacts,
            no_slip_floor=floor,
            status="odd",
            reason="made up",
            solve_time_s=0.0,
            iterations=17,
        )

    return broken


def test_a_plan_with_non_finite_entries_never_reaches_the_state(monkeypatch):
    """GripMPC promises finite plans; should one break it, the controller's state holds none of its NaN or
    inf: plan commands and grips read the applied command, floors the tick's floor, contact forces 0; a
    status it does not know reads 3, its iterations are reported as given; a non-finite first command reads
    as the floor (never as the gripper's maximum)."""
    first = [6.0]
    controller = GripController(initial_grip=20.0)
    monkeypatch.setattr(controller.mpc, "solve", _broken_plans(controller.mpc, lambda: first[0]))
    context = controller.CreateDefaultContext()
    controller.GetInputPort("grip_force_reference").FixValue(context, np.full(CFG.horizon, 0.0))
    controller.GetInputPort("wrench").FixValue(context, HOLD)
    controller.GetInputPort("grip_force_measured").FixValue(context, [20.0])
    context.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(context))
    assert np.isfinite(context.get_discrete_state().get_vector(2).get_value()).all()
    status = controller.GetOutputPort("status").Eval(context)
    assert status[0] == 3 and status[5] == 17.0
    floor = status[1]
    assert floor == pytest.approx(FLOOR_08, rel=1e-6)
    plan = controller.GetOutputPort("plan").Eval(context).plan
    assert plan.command[0] == max(6.0, floor) and plan.command[1] == plan.command[0]
    np.testing.assert_array_equal(plan.grip[[0, 1, 3]], 5.0)
    assert plan.grip[2] == plan.command[0]
    assert plan.no_slip_floor[3] == floor and np.isfinite(plan.no_slip_floor).all()
    assert plan.contact_forces[0, 0, 0] == 0.0 and np.isfinite(plan.contact_forces).all()
    first[0] = np.nan  # a non-finite first command: the floor, not grip_max
    context.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(context))
    assert controller.GetOutputPort("grip_force_command").Eval(context)[0] == pytest.approx(floor, rel=1e-9)


def test_a_release_input_of_exactly_one_half_starts_the_release():
    """``release >= 0.5`` starts it: a residual 20 % load is let go after the dwell with 0.5 as with 1."""
    w = 0.8 * G
    loads = np.array([[0.0, 0.0, w]] * 30 + [[0.0, 0.0, 0.1 * w]] * 40)
    _, status = run_ticks(loads, np.r_[np.zeros(30), np.full(40, 0.5)])
    assert status[-1, 7] == 1.0


def test_after_the_let_go_a_nan_wrench_keeps_the_fingers_open_and_before_it_the_floor_is_reported():
    """Let go of a 10 % residual (no floor): a dropped sample then keeps the command at 0, floor 0, not the
    residual's 1 N floor. Before release, a dropped sample reports the floor of the last valid load (the
    0.8 kg hold's)."""
    w = 0.8 * G
    wrenches = np.array([HOLD] * 30 + [[0.0, 0.0, 0.1 * w, 0.0, 0.0, 0.0]] * 30 + [NAN6] * 3)
    commands, status = run_wrenches(wrenches, np.r_[np.zeros(30), np.ones(33)])
    assert status[59, 7] == 1.0 and status[-1, 3] == 2
    np.testing.assert_array_equal(commands[-3:], 0.0)
    np.testing.assert_array_equal(status[-3:, 1], 0.0)
    _, held = run_wrenches(np.array([HOLD] * 30 + [NAN6]), np.zeros(31))
    assert held[-1, 3] == 2 and held[-1, 1] == pytest.approx(CFG.safety_factor * w / (2 * CFG.mu), rel=1e-6)


def test_a_lift_at_the_first_tick_of_a_release_with_no_held_load_is_not_held_down():
    """Release from the very first tick: no held weight is known (share 1: not carried), yet a load that
    holds the baton down against a 3 N lift is not held against: floor 0."""
    _, status = run_ticks(np.array([[0.0, 0.0, -3.0]] * 2), np.ones(2))
    assert status[-1, 6] == 1.0 and status[-1, 7] == 0.0
    np.testing.assert_allclose(status[:, 1], 0.0, atol=1e-9)


def test_with_the_pads_torsion_radius_a_nan_torque_is_a_dropped_wrench_not_a_nan_status():
    """The controller as the builders make it (the pads' torsion radius: the twist raises the floor) gets
    a wrench with a finite force and a NaN torque: fault 2, reported on the status port, which stays finite;
    the command holds max(last command, the baton's floor) and the next full wrench recovers."""
    from gripmpc.systems.actuator import PAD_TORSION_RADIUS

    controller = GripController(initial_grip=20.0, torsion_radius=PAD_TORSION_RADIUS)
    loop = Loop(controller)
    for _ in range(20):
        last = loop.tick(0.0, HOLD)
    u = loop.tick(0.0, [0.0, 0.0, 0.8 * G, 0.0, np.nan, 0.0])
    status = loop.status()
    assert status[3] == 2 and np.isfinite(status).all()
    assert np.isfinite(u) and u >= max(last, FLOOR_08) - 1e-9
    out = controller.GetOutputPort("plan").Eval(loop.ctx)
    assert out.fault == FAULT_REASONS[2] and np.isfinite(out.load).all()
    loop.tick(0.0, HOLD)
    assert loop.status()[3] == 0
