"""What the plan checks elsewhere do not see: the solver paths and settings of GripMPC, and its exact edges.

The cold start's exactness, DAQP's iteration limit, weights and reports, the public OSQP path, polishing and
silence, the default actuator's damping, boundaries at exactly the documented values (what grip_max holds,
the 1 mN margin, the 1e-6 N verification tolerance, positive limits), and an oblique jaw's force split.
Oracles: the unconstrained least-squares optimum and the grips from python-control's responses (numpy lstsq),
OSQP's polished plan, DAQP's own reports, physics and messages written out here.
"""

import control as ct
import numpy as np
import pytest
from control_checks import simulate_grip

from gripmpc.control import Contact, GripMPC, GripMPCConfig
from gripmpc.control.qp import DenseJawQP

BATON = np.array([0.0, 0.0, 7.848])  # 0.8 kg held, in G [N]


def test_a_cold_solve_on_which_no_constraint_binds_is_the_unconstrained_optimum():
    """A 5 Hz actuator (ADMM barely moves along what the tracking cost hardly sees): the first, cold, solve
    must start at the unconstrained optimum, which is then its plan to a few µN. The optimum here is numpy's
    least squares of the documented cost on python-control's responses; it keeps inside every limit (no rate
    step near 2.5 N, commands in 0..40 N, the floor of a 2 N load far below)."""
    cfg = GripMPCConfig(actuator_bandwidth_hz=5.0)
    mpc, n = GripMPC(cfg), cfg.horizon
    reference = 30.0 + 2.0 * np.sin(np.arange(n) / 9.0)
    state = mpc.steady_state(30.0)
    plan = mpc.solve(reference, [0.0, 0.0, 2.0], state, last_command=30.0)
    free = simulate_grip(mpc.actuator, state, np.zeros(n))
    gamma = np.stack(
        [simulate_grip(mpc.actuator, np.zeros(mpc.actuator.nstates), np.eye(n)[j]) for j in range(n)], axis=1
    )
    diff = np.eye(n) - np.eye(n, k=-1)
    previous = np.zeros(n)
    previous[0] = 30.0
    stacked = np.vstack([np.sqrt(cfg.w_track) * gamma, np.sqrt(cfg.w_rate) * diff])
    target = np.concatenate([np.sqrt(cfg.w_track) * (reference - free), np.sqrt(cfg.w_rate) * previous])
    optimum = np.linalg.lstsq(stacked, target, rcond=None)[0]
    assert np.abs(np.diff(np.r_[30.0, optimum])).max() < 2.0 and 0.0 < optimum.min() < optimum.max() < 40.0
    assert plan.status == "optimal", plan.reason
    np.testing.assert_allclose(plan.command, optimum, atol=5e-5)


def test_daqp_stops_at_max_iter_and_the_cold_retry_too():
    """Letting go from 20 N to a zero reference takes DAQP more than 5 active-set changes: with max_iter = 5
    it stops (exit flag -4) twice, warm and cold, and the plan is the fallback holding 20 N; the default
    limit lets it solve."""
    mpc = GripMPC(GripMPCConfig(solver="daqp", max_iter=5))
    plan = mpc.solve(np.zeros(70), np.zeros(3), mpc.steady_state(20.0), last_command=20.0)
    assert plan.status == "fallback" and plan.reason == "DAQP exit flag -4" and plan.iterations == 10
    np.testing.assert_array_equal(plan.command, 20.0)
    mpc = GripMPC(GripMPCConfig(solver="daqp"))
    assert mpc.solve(np.zeros(70), np.zeros(3), mpc.steady_state(20.0), last_command=20.0).status == "optimal"


@pytest.mark.parametrize(("w_track", "w_command"), [(0.5, 0.0), (1.0, 0.01), (3.0, 0.002)])
def test_daqp_weighs_tracking_and_command_as_osqp_does(w_track, w_command):
    """Other weights than the defaults (w_track 1, w_command 0): DAQP's plan is OSQP's polished plan."""
    reference = 8.0 + 4.0 * np.sin(np.arange(70) / 9.0)
    weights = {"w_track": w_track, "w_command": w_command}
    ours = GripMPC(GripMPCConfig(solver="daqp", **weights))
    theirs = GripMPC(GripMPCConfig(eps=1e-9, polish=True, max_iter=100000, **weights))
    state = ours.steady_state(12.0)
    plan = ours.solve(reference, BATON, state, last_command=12.0)
    check = theirs.solve(reference, BATON, state, last_command=12.0)
    assert plan.status == check.status == "optimal"
    np.testing.assert_allclose(plan.command, check.command, atol=1e-5, rtol=0)


def test_a_daqp_plan_reports_the_iterations_daqp_took():
    mpc = GripMPC(GripMPCConfig(solver="daqp"))
    model, counts = mpc._daqp, []  # noqa: SLF001

    class Counting:
        def update(self, **data):
            return model.update(**data)

        def solve(self):
            x, fval, flag, info = model.solve()
            counts.append(int(info["iterations"]))
            return x, fval, flag, info

    mpc._daqp = Counting()  # noqa: SLF001
    plan = mpc.solve(np.zeros(70), np.zeros(3), mpc.steady_state(20.0), last_command=20.0)
    assert plan.status == "optimal" and len(counts) == 1 and counts[0] > 1
    assert plan.iterations == counts[0]


def test_the_dense_form_refuses_the_general_contact_form():
    qp = GripMPC(GripMPCConfig(formulation="general"))._qp  # noqa: SLF001
    with pytest.raises(ValueError) as error:
        DenseJawQP(qp)
    assert str(error.value) == "qp: the dense form needs the parallel jaw with contact forces eliminated"


def _first_order(a: float, b: float, c: float, d: float) -> ct.StateSpace:
    """The discrete first-order actuator x+ = a x + b u, grip = c x+ + d u, at 120 Hz (python-control)."""
    return ct.ss(a, b, c, d, 1.0 / 120.0)


@pytest.mark.parametrize(
    ("actuator", "w_track", "hold"),
    [
        (ct.c2d(ct.tf([0.02, 1.0], [0.03, 1.0]), 1 / 120), 1.0, 15.0),  # a discretised lead-lag, D != 0
        (_first_order(0.5, 0.5, 0.5, 1.0), 1.0, 10.0),  # D = 1 exactly: x+ = x/2 + u/2, grip = x/2 + u
        (_first_order(0.5, 0.5, 0.5, 1.0), 2.0, 10.0),
    ],
)
def test_a_feedthrough_actuator_tracks_a_reachable_reference(actuator, w_track, hold):
    """A reference made of admissible commands' grips (python-control's simulation) is followed, with the
    tracking weight 1 or 2."""
    mpc = GripMPC(GripMPCConfig(w_rate=0.0, w_track=w_track), actuator=actuator)
    state = mpc.steady_state(hold)
    command = hold + np.cumsum(0.8 * np.sin(0.2 * np.arange(70)))
    reference = simulate_grip(mpc.actuator, state, command)
    plan = mpc.solve(reference, [0.0, 0.0, 2.0], state, last_command=hold)
    assert plan.status == "optimal", plan.reason
    assert np.abs(plan.grip - reference).max() < 1e-2


def test_a_floor_of_exactly_what_grip_max_holds_is_not_too_heavy():
    """DC gain exactly 1 (x+ = x/2 + u/2, grip = x+), margin 0, s 1, μ 0.5: a 40 N tangential load has the
    floor 40 N = grip_max * DC gain exactly, which grip_max holds: a plan at 40 N, not 'too heavy'."""
    cfg = GripMPCConfig(margin=0.0, safety_factor=1.0)
    mpc = GripMPC(cfg, actuator=_first_order(0.5, 0.5, 1.0, 0.0))
    load = np.array([0.0, 0.0, 40.0])
    assert float(mpc.no_slip_floor(load)) == 40.0 == cfg.grip_max
    plan = mpc.solve(np.full(70, 40.0), load, mpc.steady_state(40.0), last_command=40.0)
    assert not plan.reason.startswith("load too heavy"), plan.reason
    np.testing.assert_allclose(plan.command, 40.0, atol=1e-4)
    heavier = mpc.solve(np.full(70, 40.0), load + [0, 0, 1e-9], mpc.steady_state(40.0), last_command=40.0)
    assert heavier.reason.startswith("load too heavy")


def test_a_rising_forecast_the_ramp_reaches_in_time_is_not_a_transient():
    """From 5 N at rest, a forecast load rising from 1.5 N to 7.848 N over the horizon: its floor (s L_z / 2μ,
    1.95 N to 10.2 N) stays below the fastest rise (2.5 N a step, python-control's grip) at every step, so
    the plan is optimal, though the largest floor is above the rise's first grip."""
    cfg = GripMPCConfig()
    mpc = GripMPC(cfg)
    load = np.zeros((70, 3))
    load[:, 2] = np.linspace(1.5, 7.848, 70)
    floor = 1.3 * load[:, 2] / (2 * 0.5)
    state = mpc.steady_state(5.0)
    rise = np.minimum(5.0 + 2.499 * np.arange(1, 71), 40.0)
    rise_grip = simulate_grip(mpc.actuator, state, rise)
    assert np.all(floor + cfg.margin < rise_grip) and floor.max() > rise_grip.min()
    plan = mpc.solve(np.full(70, 12.0), load, state, last_command=5.0)
    assert plan.status == "optimal", plan.reason
    assert np.all(plan.grip >= floor - 1e-6)


def test_without_a_last_command_the_rate_penalty_and_the_fallback_use_the_last_plan_s_first_command():
    """The previous plan's command[0] (not command[1]): a NaN tick without last_command then holds it."""
    mpc = GripMPC(GripMPCConfig())
    plan = mpc.solve(np.full(70, 20.0), BATON, mpc.steady_state(12.0), last_command=12.0)
    assert plan.command[0] != pytest.approx(plan.command[1], abs=1e-3)
    held = mpc.solve(np.full(70, np.nan), BATON)
    assert held.status == "fallback"
    np.testing.assert_allclose(held.command, plan.command[0], rtol=1e-12)


def test_verify_lets_through_what_is_exactly_at_its_tolerance():
    """1e-6 N, the promised accuracy, is allowed: a rate step of exactly the limit + 1e-6 N, a grip exactly
    1e-6 N below the floor, a friction force exactly 1e-6 N outside its cone, a balance off by exactly 1e-6 N;
    a little more is refused."""
    jaw = GripMPC(GripMPCConfig(horizon=2))
    limit = jaw.config.grip_rate_max * jaw.config.dt
    zeros, forces = np.zeros(2), np.zeros((2, 2, 3))
    verify = jaw._verify  # noqa: SLF001
    assert verify(np.array([0.0, limit + 1e-6]), zeros, forces, np.zeros(3), zeros, None) == ""
    assert verify(np.array([0.0, limit + 2e-6]), zeros, forces, np.zeros(3), zeros, None).startswith("rate")
    assert verify(zeros, zeros, forces, np.zeros(3), np.array([1e-6, 0.0]), None) == ""
    assert verify(zeros, zeros, forces, np.zeros(3), np.array([2e-6, 0.0]), None).startswith("grip below")
    general = GripMPC(GripMPCConfig(horizon=2, formulation="general"))
    verify = general._verify  # noqa: SLF001
    sliding = np.zeros((2, 2, 3))
    sliding[:, 0, 0], sliding[:, 1, 0] = 1e-6, -1e-6  # along x, tangential to both pads, no normal force
    assert verify(zeros, zeros, sliding, np.zeros(3), zeros, None) == ""
    assert verify(zeros, zeros, 2 * sliding, np.zeros(3), zeros, None).startswith("friction cone")
    pushing = np.zeros((2, 2, 3))
    pushing[:, 0, 1] = -1e-6  # pad 0 pushes along its normal -y: in its cone, 1e-6 N off the zero load
    assert verify(zeros, zeros, pushing, np.zeros(3), zeros, None) == ""
    assert (
        verify(zeros, zeros, 2 * pushing, np.zeros(3), zeros, None)
        == "contact forces do not balance the load"
    )


def test_an_oblique_jaw_holding_a_load_splits_it_by_friction_and_presses_its_axial_part_into_one_pad():
    """A held load on a jaw squeezing along (1, 1, 1)/√3 with μ 0.4 and 0.9: each pad carries μ_c / Σμ of
    the load's tangential part L - (L·n) n, by hand, and the part along n is pressed into one pad."""
    n = np.ones(3) / np.sqrt(3.0)
    contacts = [Contact(normal=list(-n), mu=0.4), Contact(normal=list(n), mu=0.9)]
    mpc = GripMPC(GripMPCConfig(contacts=contacts))
    load = np.array([1.0, -3.0, 0.5])
    start = float(mpc.no_slip_floor(load)) + 1.0
    plan = mpc.solve(np.full(70, start), load, mpc.steady_state(start), last_command=start)
    tangential = load - (load @ n) * n
    for c, share in enumerate((0.4 / 1.3, 0.9 / 1.3)):
        pad = plan.contact_forces[:, c]
        np.testing.assert_allclose(pad - (pad @ n)[:, None] * n, np.broadcast_to(share * tangential, (70, 3)))
    # Along the squeeze axis: L·n0 = 1.5/√3 N > 0 is pressed into pad 0 (normal n0 = -n) on top of the grip.
    pressed = float(load @ -n)
    np.testing.assert_allclose(plan.contact_forces[:, 0] @ -n, plan.grip + pressed, atol=1e-9)
    np.testing.assert_allclose(plan.contact_forces[:, 1] @ n, plan.grip, atol=1e-9)
    np.testing.assert_allclose(plan.contact_forces.sum(axis=1), np.broadcast_to(load, (70, 3)), atol=1e-9)


@pytest.mark.parametrize("forecast", [False, True])
def test_a_floor_half_a_margin_below_the_fastest_rise_is_a_transient(forecast):
    """The floor rows need grip >= floor + 1 mN. From 10 N at rest, the fastest admissible rise (2.499 N a
    step, grip by python-control) ends its first period 0.5 mN above the floor chosen here: step 0 cannot
    meet floor + margin, so the tick is a transient at exactly one step (step 0), not an infeasible QP. The
    floor is held over the horizon, or a forecast 1 N below the rise after step 0."""
    cfg = GripMPCConfig()
    mpc = GripMPC(cfg)
    state = mpc.steady_state(10.0)
    rise = np.minimum(10.0 + 2.499 * np.arange(1, 71), cfg.grip_max)
    rise_grip = simulate_grip(mpc.actuator, state, rise)
    assert int(np.argmin(rise_grip)) == 0
    floor = rise_grip - 1.0
    floor[0] = rise_grip[0] - 0.5 * cfg.margin
    to_load = 2 * cfg.mu / cfg.safety_factor  # the jaw's floor is s L_z / (2 mu)
    load = np.zeros((70, 3))
    load[:, 2] = floor * to_load
    plan = mpc.solve(np.zeros(70), load if forecast else load[0], state, last_command=10.0)
    assert plan.status == "saturated"
    assert plan.reason == (
        "no-slip floor unreachable in time at 1 step(s) (first 0, last 0) even with the first command at the "
        "floor's holding grip: the plan rises as fast as the rate limit and the actuator allow"
    )


def test_polishing_when_asked_puts_the_rate_limited_steps_exactly_on_the_limit():
    """A jump of the reference from 12 N to 30 N: the first steps rise at the rate limit, 300 N/s * dt less
    the 1 mN margin = 2.499 N, by hand. OSQP's polished solution is exact there (1e-9 N); unpolished, ADMM
    stops about 0.1 mN short of it."""
    steps = {}
    for polish in (True, False):
        mpc = GripMPC(GripMPCConfig(solver="osqp", polish=polish))
        plan = mpc.solve(np.full(70, 30.0), BATON, mpc.steady_state(12.0), last_command=12.0)
        assert plan.status == "optimal", plan.reason
        steps[polish] = np.diff(np.r_[12.0, plan.command[:5]])
    np.testing.assert_allclose(steps[True], 2.499, atol=1e-9)
    assert np.abs(steps[False] - 2.499).max() > 1e-6


def test_building_and_solving_print_nothing(capfd):
    """OSQP prints its banner and iteration log to stdout unless told not to (verbose): the controller must
    keep stdout for the commands' results."""
    for solver in ("osqp", "daqp"):
        mpc = GripMPC(GripMPCConfig(solver=solver))
        mpc.solve(np.full(70, 15.0), BATON, mpc.steady_state(12.0), last_command=12.0)
    assert capfd.readouterr() == ("", "")


def test_the_default_actuator_uses_the_configured_damping():
    """actuator_damping 1.2 (overdamped): the controller's actuator is python-control's ZOH discretisation of
    wn² / (s² + 2 ζ wn s + wn²) with ζ = 1.2, wn = 2π 30 Hz (step responses compared)."""
    cfg = GripMPCConfig(actuator_damping=1.2)
    wn = 2 * np.pi * cfg.actuator_bandwidth_hz
    expected = ct.c2d(ct.tf([wn**2], [1.0, 2 * 1.2 * wn, wn**2]), cfg.dt, method="zoh")
    t = np.arange(40) * cfg.dt
    ours = ct.step_response(GripMPC(cfg).actuator, T=t).outputs
    np.testing.assert_allclose(
        np.squeeze(ours), np.squeeze(ct.step_response(expected, T=t).outputs), atol=1e-12
    )


def test_a_fresh_controller_s_fallback_without_a_last_command_commands_zero_for_no_load():
    """Nothing commanded yet, no load seen: a NaN reference falls back to max(0 N, floor 0 N) = 0 N."""
    plan = GripMPC(GripMPCConfig()).solve(np.full(70, np.nan), np.zeros(3))
    assert plan.status == "fallback"
    np.testing.assert_array_equal(plan.command, 0.0)


def test_small_positive_limits_are_valid_settings():
    """grip_max and actuator_bandwidth_hz must be > 0, nothing more: 0.5 N and 0.5 Hz are accepted."""
    mpc = GripMPC(GripMPCConfig(grip_max=0.5, actuator_bandwidth_hz=0.5))
    plan = mpc.solve(np.full(70, 0.2), np.zeros(3), mpc.steady_state(0.2), last_command=0.2)
    assert plan.status == "optimal" and plan.command.max() <= 0.5


def test_daqp_s_refusal_of_the_general_form_says_what_it_needs_and_what_it_got():
    with pytest.raises(ValueError) as error:
        GripMPC(GripMPCConfig(solver="daqp", formulation="general"))
    assert str(error.value) == (
        "GripMPCConfig.solver: 'daqp' needs the parallel jaw's eliminated form (formulation 'auto' and a "
        "parallel jaw), got 'general' and 2 contacts"
    )


@pytest.mark.parametrize("short", ["lower", "upper", "steps"])
def test_a_constraint_block_whose_bounds_or_steps_do_not_match_its_rows_is_refused(short):
    """Two rows need two lower bounds, two upper bounds and two step labels; one of them gets one entry."""
    from gripmpc.control.qp import _RowBlocks

    args = {"lower": [0.0, 0.0], "upper": [1.0, 1.0], "steps": [0, 1]}
    args[short] = args[short][:1]
    with pytest.raises(ValueError, match=f"constraint block: {short} has shape \\(1,\\), expected \\(2,\\)"):
        _RowBlocks().add(np.eye(2), **args)
