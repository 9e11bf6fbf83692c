"""GripMPC with ``solver='daqp'``: the parallel jaw's QP condensed to the commands, solved by an active set.

The plans are checked as the OSQP plans are (control_checks.py: python-control's simulation, the physics
floor, the cones from the geometry chosen here), against a second solver (Clarabel via Drake) to 1e-4 N,
and every failure DAQP can report is shown to end in the documented saturated or fallback plan.
"""

from types import SimpleNamespace

import numpy as np
import pytest
from control_checks import TOL, clarabel_plan, cone_excess, examples, jaw_floor, simulate_grip
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gripmpc.control import Contact, GripMPC, GripMPCConfig
from gripmpc.control.mpc import CUSHION

BATON = np.array([0.0, 0.0, 7.848])  # 0.8 kg held, in G [N]
JAW_NORMALS = np.array([[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]])  # the default jaw's inward normals in G


def _daqp(**fields) -> GripMPC:
    return GripMPC(GripMPCConfig(solver="daqp", **fields))


@settings(max_examples=examples(40))
@given(
    mu=st.floats(0.3, 1.2),
    s=st.floats(1.0, 2.0),
    load=arrays(float, 3, elements=st.floats(-8.0, 8.0)),
    forecast_scale=st.one_of(st.none(), st.floats(0.0, 2.0)),
    reference=arrays(float, 70, elements=st.floats(0.0, 40.0)),
    extra=st.floats(0.0, 10.0),
    rate=st.sampled_from([24.0, 300.0]),
)
@example(
    mu=0.6,
    s=1.2,
    load=np.array([0.0, 0.0, 4.9]),
    forecast_scale=0.0,
    reference=np.zeros(70),
    extra=5.1,
    rate=24.0,
)  # noqa: E501 - the binding-rate hand-over: the whole load leaves within the horizon
def test_daqp_plans_meet_bounds_rates_floor_and_cones(mu, s, load, forecast_scale, reference, extra, rate):
    mpc = _daqp(mu=mu, safety_factor=s, grip_rate_max=rate)
    cfg = mpc.config
    if forecast_scale is None:
        given_load = load
        rows = np.broadcast_to(load, (70, 3))
    else:  # the load fades (or grows) linearly to forecast_scale times itself over the horizon
        rows = load[None, :] * np.linspace(1.0, forecast_scale, 70)[:, None]
        given_load = rows
    floor = jaw_floor(rows, mu, s)
    start = min(float(floor.max()) + extra, cfg.grip_max)
    state = mpc.steady_state(start)
    plan = mpc.solve(reference, given_load, state, last_command=start)
    if float(floor.max()) + cfg.margin > cfg.grip_max:
        assert plan.status == "saturated"
        return
    assert plan.status == "optimal", plan.reason
    assert plan.command.min() >= 0.0 and plan.command.max() <= cfg.grip_max
    steps = np.diff(np.concatenate([[start], plan.command]))
    assert np.abs(steps).max() <= rate * cfg.dt + TOL
    np.testing.assert_allclose(plan.grip, simulate_grip(mpc.actuator, state, plan.command), atol=1e-9)
    assert np.all(plan.grip >= floor - TOL)
    assert cone_excess(plan.contact_forces, JAW_NORMALS, [mu, mu], s).max() <= TOL
    np.testing.assert_allclose(plan.contact_forces.sum(axis=1), rows, atol=TOL, rtol=0)


@settings(max_examples=examples(12))
@given(
    reference=arrays(float, 70, elements=st.floats(0.0, 30.0)),
    load_z=st.floats(0.0, 12.0),
    extra=st.floats(0.0, 8.0),
)
def test_daqp_finds_the_optimum_of_a_second_solver_to_a_tenth_of_a_millinewton(reference, load_z, extra):
    """The binding-rate settings (24 N/s, μ 0.6, s 1.2): the optimum is unique (w_rate > 0), so the
    commands themselves must agree, not only the cost."""
    mpc = _daqp(grip_rate_max=24.0, mu=0.6, safety_factor=1.2)
    load = np.array([0.0, 0.0, load_z])
    floor = float(jaw_floor(load, 0.6, 1.2))
    start = floor + extra
    state = mpc.steady_state(start)
    plan = mpc.solve(reference, load, state, last_command=start)
    assert plan.status == "optimal", plan.reason
    tracked = np.maximum(reference, floor + CUSHION)
    best, _, _ = clarabel_plan(mpc, state, tracked, floor, start, margin=mpc.config.margin, tol=1e-10)
    np.testing.assert_allclose(plan.command, best, atol=1e-4, rtol=0)


def test_the_binding_rate_hand_over_closed_loop_agrees_with_osqp_at_a_tight_tolerance():
    """A 10 N hold falling (half cosine, peak 31 N/s) over 0.5 s against a 24 N/s rate limit while the 4.9 N
    load leaves in 0.6 s: every tick's plan equals OSQP's polished plan of the same QP to 1e-5 N."""
    fields = dict(grip_rate_max=24.0, mu=0.6, safety_factor=1.2)
    ours, theirs = _daqp(**fields), GripMPC(GripMPCConfig(eps=1e-9, polish=True, max_iter=100000, **fields))
    a, b = np.asarray(ours.actuator.A), np.asarray(ours.actuator.B)[:, 0]
    x, u, bound = ours.steady_state(10.0), 10.0, 0
    for t in np.arange(-0.1, 0.9, 1 / 120):
        times = t + np.arange(1, 71) / 120

        def fall(tt, length):
            return 0.5 * (1 + np.cos(np.pi * np.clip(tt / length, 0.0, 1.0)))

        reference, load = 10.0 * fall(times, 0.5), np.array([0.0, 0.0, 4.9 * fall(t, 0.6)])
        plan, check = (
            ours.solve(reference, load, x, last_command=u),
            theirs.solve(reference, load, x, last_command=u),
        )
        assert plan.status == check.status == "optimal", (plan.reason, check.reason)
        np.testing.assert_allclose(plan.command, check.command, atol=1e-5, rtol=0)
        bound += np.abs(np.diff(np.concatenate([[u], plan.command]))).max() > 0.2 - 1.01e-3
        u = float(plan.command[0])
        x = a @ x + b * u
    assert bound > 10  # the rate limit does bind, on many ticks: the case is the one it claims to be


class _Reporting:
    """DAQP's workspace, whose solve reports the given (exit flag, solution) in turn, then the real ones."""

    def __init__(self, model, reports):
        self.model, self.reports, self.senses = model, list(reports), []

    def update(self, **data):
        self.senses.append(data.get("sense"))
        return self.model.update(**data)

    def solve(self):
        x, fval, flag, info = self.model.solve()
        if not self.reports:
            return x, fval, flag, info
        flag, poison = self.reports.pop(0)
        return (x if poison is None else poison(x)), fval, flag, {**info, "iterations": 7}


def test_a_failed_solve_is_retried_cold_once_and_then_falls_back(caplog):
    mpc = _daqp()
    mpc._daqp = fake = _Reporting(mpc._daqp, [(-4, None), (-4, None)])  # noqa: SLF001 - iteration limit twice
    floor = float(jaw_floor(BATON, 0.5, 1.3))
    plan = mpc.solve(np.full(70, 15.0), BATON, mpc.steady_state(12.0), last_command=12.0)
    assert plan.status == "fallback" and plan.reason == "DAQP exit flag -4" and plan.iterations == 14
    np.testing.assert_allclose(plan.command, max(12.0, floor))
    assert fake.senses[0] is None and np.array_equal(
        fake.senses[1], np.zeros(210)
    )  # retried with none active
    assert "GripMPC fallback: DAQP exit flag -4; commanding 12.000 N" in caplog.text


def test_a_cold_retry_that_solves_gives_the_plan_of_a_fresh_controller():
    mpc = _daqp()
    mpc._daqp = _Reporting(mpc._daqp, [(-2, None)])  # noqa: SLF001 - cycling once
    state = mpc.steady_state(12.0)
    plan = mpc.solve(np.full(70, 15.0), BATON, state, last_command=12.0)
    fresh = _daqp().solve(np.full(70, 15.0), BATON, state, last_command=12.0)
    assert plan.status == "optimal", plan.reason
    np.testing.assert_allclose(plan.command, fresh.command, atol=1e-9)


def test_an_infeasible_report_makes_the_plan_rise_at_the_rate_limit():
    mpc = _daqp(horizon=20)
    mpc._daqp = _Reporting(mpc._daqp, [(-1, None)])  # noqa: SLF001
    plan = mpc.solve(np.full(20, 15.0), BATON, mpc.steady_state(12.0), last_command=12.0)
    assert plan.status == "saturated" and plan.iterations == 7
    assert plan.reason == "DAQP reports the QP infeasible; rising at the rate limit"
    np.testing.assert_allclose(plan.no_slip_floor, float(jaw_floor(BATON, 0.5, 1.3)), rtol=1e-12)
    np.testing.assert_allclose(plan.command, np.minimum(12.0 + 2.499 * np.arange(1, 21), 40.0), rtol=1e-12)


@pytest.mark.parametrize(
    ("poison", "reason"),
    [
        (lambda x: np.where(np.arange(x.size) == 3, np.nan, x), "DAQP exit flag 1"),
        (lambda x: np.full(x.size, 16.0), "plan failed verification: rate limit exceeded by 1.50e+00 N"),
    ],
    ids=["nan", "rate"],
)
def test_a_solution_that_is_not_finite_or_breaks_a_limit_is_never_returned(poison, reason):
    """A NaN in the solution, or commands jumping 4 N from 12 N (the limit is 2.5 N a step)."""
    mpc = _daqp(horizon=10)
    mpc._daqp = _Reporting(mpc._daqp, [(1, poison)])  # noqa: SLF001
    plan = mpc.solve(np.zeros(10), BATON, mpc.steady_state(12.0), last_command=12.0)
    assert plan.status == "fallback" and plan.reason == reason
    assert plan.iterations == 7  # what the solver reported
    np.testing.assert_array_equal(plan.command, 12.0)


def test_a_transient_under_daqp_jumps_to_the_floors_holding_grip_then_rises_at_the_rate_limit():
    """From an open gripper (0 N) with the baton: the first command holds the floor at rest (DC gain 1),
    later ones rise by at most 2.5 N a step, and the grip reaches the floor as soon as the ramp can."""
    cfg = GripMPCConfig(solver="daqp")
    mpc = GripMPC(cfg)
    floor = float(jaw_floor(BATON, cfg.mu, cfg.safety_factor))
    state = mpc.steady_state(0.0)
    plan = mpc.solve(np.zeros(70), BATON, state, last_command=0.0)
    assert plan.status == "saturated" and "unreachable in time" in plan.reason
    assert floor - TOL <= plan.command[0] <= floor + TOL
    assert np.abs(np.diff(plan.command)).max() <= 2.5 + TOL
    np.testing.assert_allclose(plan.grip, simulate_grip(mpc.actuator, state, plan.command), atol=1e-9)
    assert plan.grip[-1] >= floor - TOL


def test_daqp_needs_the_parallel_jaw_and_the_solver_must_be_known():
    with pytest.raises(ValueError, match=r"GripMPCConfig\.solver: 'daqp' needs the parallel jaw"):
        GripMPC(GripMPCConfig(solver="daqp", formulation="general"))
    three = [Contact(normal=[np.cos(a), np.sin(a), 0.0]) for a in (0.0, 2.1, 4.2)]
    with pytest.raises(ValueError, match=r"GripMPCConfig\.solver"):
        GripMPC(GripMPCConfig(solver="daqp", contacts=three))
    with pytest.raises(
        ValueError, match=r"GripMPCConfig\.solver: must be 'auto', 'osqp' or 'daqp', got 'cplex'"
    ):
        GripMPC(GripMPCConfig(solver="cplex"))


def test_a_too_heavy_load_saturates_without_a_solve():
    mpc = _daqp()
    mpc._daqp = SimpleNamespace()  # noqa: SLF001 - any call to the solver would raise AttributeError
    plan = mpc.solve(np.zeros(70), [0.0, 0.0, 40.0], mpc.steady_state(39.0), last_command=39.0)
    assert plan.status == "saturated" and plan.reason.startswith("load too heavy")
    np.testing.assert_array_equal(plan.command, 40.0)


_FADING = np.tile(BATON, (70, 1)) * np.linspace(0.5, 1.0, 70)[:, None]  # a forecast load, rising to the baton


@pytest.mark.parametrize(
    ("last_command", "start", "load", "status"),
    [
        (None, 12.0, BATON, "optimal"),  # no last command: the first command is free of the rate limit
        (0.0, 0.0, _FADING, "saturated"),  # from an open gripper: a transient, raised command bounds
        (12.0, 12.0, np.zeros(3), "optimal"),  # nothing held: the floor is 0 and the plan may fall to 0 N
        (
            20.0,
            20.0,
            np.zeros(3),
            "optimal",
        ),  # let go to a zero reference: the commands sit on their 0 N bound
        (10.0, 0.0, BATON, "saturated"),  # 10 N commanded, grip still 0 N: the first step may rise to 12.5 N,
        # above the floor's holding grip (10.2 N), which is then only the commands' lower bound
    ],
    ids=["no-last-command", "transient-forecast", "empty", "release-to-zero", "transient-lagging-grip"],
)
def test_daqp_plans_equal_osqps_polished_plans_with_and_without_the_rate_row(
    last_command, start, load, status
):
    """The same QP in both forms: the dense one's first rate row and raised command bounds must be the sparse
    one's (saturated ticks included, whose bounds are raised for the transient)."""
    reference = np.zeros(70) if start == 20.0 else 8.0 + 4.0 * np.sin(np.arange(70) / 9.0)
    tight = GripMPCConfig(eps=1e-9, polish=True, max_iter=100000)
    ours, theirs = _daqp(), GripMPC(tight)
    state = ours.steady_state(start)
    plan = ours.solve(reference, load, state, last_command=last_command)
    check = theirs.solve(reference, load, state, last_command=last_command)
    assert plan.status == check.status == status and plan.reason == check.reason
    np.testing.assert_allclose(plan.command, check.command, atol=1e-5, rtol=0)
    np.testing.assert_allclose(plan.no_slip_floor, jaw_floor(load, 0.5, 1.3) * np.ones(70), rtol=1e-12)


def test_the_default_solver_is_daqp_for_the_parallel_jaw_and_osqp_for_other_layouts():
    """'auto' picks the exact active-set solver where the condensed QP exists, else the sparse one; the
    default's plans are DAQP's own (same commands), and naming a solver still wins."""
    assert GripMPCConfig().solver == "auto"
    jaw = GripMPC(GripMPCConfig(horizon=10))
    assert jaw.solver == "daqp"
    three = [Contact(normal=[np.cos(a), np.sin(a), 0.0]) for a in (0.0, 2.1, 4.2)]
    assert GripMPC(GripMPCConfig(horizon=10, contacts=three)).solver == "osqp"
    assert GripMPC(GripMPCConfig(horizon=10, formulation="general")).solver == "osqp"
    assert GripMPC(GripMPCConfig(horizon=10, solver="osqp")).solver == "osqp"
    daqp = GripMPC(GripMPCConfig(horizon=10, solver="daqp"))
    reference, load = np.linspace(20.0, 0.0, 10), np.array([0.0, 0.0, 7.85])
    a = jaw.solve(reference, load, jaw.steady_state(20.0), last_command=20.0)
    b = daqp.solve(reference, load, daqp.steady_state(20.0), last_command=20.0)
    assert a.status == b.status == "optimal"
    np.testing.assert_array_equal(a.command, b.command)
