"""Property tests: every 'optimal' GripMPC plan meets its cones, balance, bounds, rates and actuator model.

Each constraint the MPC promises has its own property. All checks use control_checks.py (geometry chosen
here, python-control's simulation, the physics floor), never the QP's own matrices.
"""

import control as ct
import numpy as np
import pytest
from control_checks import (
    LAYOUTS,
    TOL,
    actuators,
    clarabel_plan,
    cone_excess,
    examples,
    jaw_floor,
    make_actuator,
    simulate_grip,
)
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gripmpc.control import Contact, GripMPC, GripMPCConfig, dc_gain
from gripmpc.control.mpc import CUSHION

FORCE = st.floats(-8.0, 8.0, allow_nan=False)
LOAD3 = arrays(float, 3, elements=FORCE)


def _check_plan(mpc: GripMPC, plan, state, load, last_command, normals, mu, s):
    """Assertions shared by the properties below, for an 'optimal' plan."""
    cfg = mpc.config
    assert plan.status == "optimal", plan.reason
    for name in ("command", "grip", "contact_forces", "no_slip_floor"):
        assert np.isfinite(getattr(plan, name)).all(), name
    # Bounds and rate limits (the first step against the last command).
    assert plan.command.min() >= 0.0 and plan.command.max() <= cfg.grip_max
    steps = np.diff(np.concatenate([[last_command], plan.command]))
    assert np.abs(steps).max() <= cfg.grip_rate_max * cfg.dt + TOL
    # grip is what python-control's simulation of the actuator gives for these commands.
    np.testing.assert_allclose(
        plan.grip, simulate_grip(mpc.actuator, state, plan.command), atol=1e-9, rtol=1e-9
    )
    # Every contact force inside its true (circular) cone scaled by s, and the forces carry the load.
    assert cone_excess(plan.contact_forces, normals, mu, s).max() <= TOL
    np.testing.assert_allclose(
        plan.contact_forces.sum(axis=1), np.broadcast_to(load, (cfg.horizon, 3)), atol=TOL, rtol=0
    )


@settings(max_examples=examples(60))
@given(
    mu=st.floats(0.3, 1.2),
    s=st.floats(1.0, 2.0),
    load0=LOAD3,
    load1=LOAD3,
    forecast=st.booleans(),
    reference=arrays(float, 70, elements=st.floats(0.0, 40.0)),
    extra=st.floats(0.0, 10.0),
    actuator=actuators(1 / 120),
)
@example(  # a pure squeeze-axis load: carried by the jaws, the floor is zero
    mu=0.5,
    s=1.3,
    load0=np.array([0.0, 6.0, 0.0]),
    load1=np.zeros(3),
    forecast=False,
    reference=np.zeros(70),
    extra=0.0,
    actuator=("lag", 30.0, 0.7),
)
def test_parallel_jaw_plans_meet_cones_balance_bounds_rates_and_model(
    mu, s, load0, load1, forecast, reference, extra, actuator
):
    model, bandwidth, damping = make_actuator(actuator, 1 / 120)
    cfg = GripMPCConfig(mu=mu, safety_factor=s, actuator_bandwidth_hz=bandwidth, actuator_damping=damping)
    mpc = GripMPC(cfg, actuator=model)
    assert mpc.contact_forms_eliminated
    ramp = np.linspace(0.0, 1.0, cfg.horizon)[:, None]
    load = load0 + ramp * (load1 - load0) if forecast else load0
    # Start at rest above every floor of the forecast, so that a plan holding still is feasible.
    start = min(float(jaw_floor(load, mu, s).max()) + extra, 0.95 * cfg.grip_max)
    command0 = start / dc_gain(mpc.actuator)
    state = mpc.steady_state(command0)
    plan = mpc.solve(reference, load, state, last_command=command0)
    normals = np.array([[0, -1, 0], [0, 1, 0]], float)  # the default jaw, from its geometry
    _check_plan(mpc, plan, state, load, command0, normals, [mu, mu], s)
    # Never below the no-slip minimum (the physics formula, per step of the forecast).
    assert np.all(plan.grip >= jaw_floor(np.broadcast_to(load, (70, 3)), mu, s) - TOL)


@settings(max_examples=examples(25))
@given(
    layout=st.sampled_from(sorted(LAYOUTS)),
    mu=st.floats(0.3, 1.2),
    s=st.floats(1.0, 2.0),
    facets=st.sampled_from([4, 6, 8, 12]),
    load=arrays(float, 3, elements=st.floats(-5.0, 5.0)),
    reference=arrays(float, 15, elements=st.floats(0.0, 40.0)),
    extra=st.floats(0.0, 5.0),
)
def test_general_contact_plans_meet_true_cones_and_balance(layout, mu, s, facets, load, reference, extra):
    contacts = LAYOUTS[layout]
    cfg = GripMPCConfig(
        horizon=15, mu=mu, safety_factor=s, cone_facets=facets, contacts=contacts, formulation="general"
    )
    mpc = GripMPC(cfg)
    assert not mpc.contact_forms_eliminated
    floor = float(mpc.no_slip_floor(load))
    start = floor + extra
    assume(start <= 0.95 * cfg.grip_max)  # heavier: saturation, tested in test_control_safety.py
    state = mpc.steady_state(start)
    plan = mpc.solve(reference, load, state, last_command=start)
    normals = np.array([c.normal for c in contacts], float)
    mus = [mu if c.mu is None else c.mu for c in contacts]
    _check_plan(mpc, plan, state, load, start, normals, mus, s)


@settings(max_examples=examples(25))
@given(
    steps=arrays(float, 70, elements=st.floats(-1.0, 1.0)),
    start=st.floats(5.0, 35.0),
    direction=arrays(float, 3, elements=st.floats(-1.0, 1.0)),
    actuator=actuators(1 / 120),
)
@example(  # a steep rise to 39 N with a slow lag: a solve started from zero stopped 12.6 mN off
    steps=np.ones(70), start=5.0, direction=np.zeros(3), actuator=("lag", 5.0, 0.5)
)
def test_with_slack_constraints_the_plan_tracks_a_reachable_reference(steps, start, direction, actuator):
    """A reference the actuator can follow exactly (made from admissible commands) is followed exactly.

    Only a reference that stays a grip: a lightly damped lag undershoots a fast fall of its commands to below
    zero (-0.11 N from 8 N at 5 Hz, damping 0.5). Such a pull is no reachable grip: every plan holds
    grip >= floor + margin >= 1 mN and tracks max(reference, floor + CUSHION).
    """
    model, bandwidth, damping = make_actuator(actuator, 1 / 120)
    cfg = GripMPCConfig(w_rate=0.0, actuator_bandwidth_hz=bandwidth, actuator_damping=damping)
    mpc = GripMPC(cfg, actuator=model)
    rate = 0.9 * cfg.grip_rate_max * cfg.dt  # strictly inside the rate limit
    command = np.clip(start + np.cumsum(rate * steps), 1.0, cfg.grip_max - 1.0)
    state = mpc.steady_state(start)
    reference = np.asarray(simulate_grip(mpc.actuator, state, command))
    assume(reference.min() >= 1.0)
    # A load whose no-slip floor stays 1 N below the reference: every constraint is slack.
    norm = np.hypot(direction[0], direction[2])
    scale = 0.0 if norm < 1e-6 else max(reference.min() - 1.0, 0.0) * 2 * cfg.mu / (cfg.safety_factor * norm)
    load = scale * direction
    plan = mpc.solve(reference, load, state, last_command=start)
    assert plan.status == "optimal", plan.reason
    # 10 mN: OSQP stops at eps 1e-5, and a slow actuator barely sees high-frequency command changes.
    assert np.abs(np.asarray(plan.grip) - np.asarray(reference)).max() < 1e-2


@settings(max_examples=examples(25))
@given(
    mu=st.floats(0.3, 1.2),
    s=st.floats(1.0, 2.0),
    load=LOAD3,
    extra=st.floats(0.0, 10.0),
    below=st.floats(0.0, 20.0),
)
def test_when_the_floor_binds_the_plan_sits_on_it_not_below(mu, s, load, extra, below):
    cfg = GripMPCConfig(mu=mu, safety_factor=s)
    mpc = GripMPC(cfg)
    floor = float(jaw_floor(load, mu, s))
    start = min(floor + extra, 0.95 * cfg.grip_max)
    state = mpc.steady_state(start)
    reference = np.full(cfg.horizon, max(floor - below, 0.0) if below > 0 else 0.0)
    plan = mpc.solve(reference, load, state, last_command=start)
    assert plan.status == "optimal", plan.reason
    assert plan.grip.min() >= floor - TOL  # never below
    np.testing.assert_allclose(plan.grip[-20:], floor, atol=0.02)  # settles on the floor (margin 1 mN)
    np.testing.assert_allclose(plan.no_slip_floor, floor, rtol=1e-12, atol=1e-12)


def _condensed_cost(mpc, state, reference, command, last):
    cfg = mpc.config
    grip = simulate_grip(mpc.actuator, state, command)
    rate = np.diff(np.concatenate([[last], command]))
    return cfg.w_track * np.sum((grip - reference) ** 2) + cfg.w_rate * np.sum(rate**2)


@settings(max_examples=examples(15))
@given(
    reference=arrays(float, 12, elements=st.floats(0.0, 30.0)),
    load=LOAD3,
    start=st.floats(0.0, 20.0),
)
def test_plan_is_optimal_against_a_second_solver(reference, load, start):
    """Clarabel (interior point, via Drake) on the condensed problem, built from python-control's impulse
    response and the physics floor, finds the same optimum. The documented objective tracks
    max(reference, floor + CUSHION): below the floor the plan is not pushed against its own constraint."""
    cfg = GripMPCConfig(horizon=12)
    mpc = GripMPC(cfg)
    floor = float(jaw_floor(load, cfg.mu, cfg.safety_factor))
    start = max(start, floor)
    state = mpc.steady_state(start)
    plan = mpc.solve(reference, load, state, last_command=start)
    assert plan.status == "optimal", plan.reason
    reference = np.maximum(reference, floor + CUSHION)
    best, free, gamma = clarabel_plan(mpc, state, reference, floor, start)
    ours = _condensed_cost(mpc, state, reference, plan.command, start)
    theirs = _condensed_cost(mpc, state, reference, best, start)
    # Ours is tightened by the 1 mN margin and stops at eps 1e-5: a little worse, never better.
    assert theirs - 1e-6 * (1 + theirs) <= ours <= theirs + 1e-3 * (1.0 + theirs)
    np.testing.assert_allclose(plan.grip, free + gamma @ best, atol=0.05)


def test_a_user_discrete_actuator_with_feedthrough_keeps_grip_consistent():
    """D != 0: grip[k] = C x[k+1] + D u[k]; checked against python-control's simulation."""
    dt = 1 / 120
    model = ct.c2d(ct.tf([0.02, 1.0], [0.03, 1.0]), dt)  # lead-lag, D != 0 after discretisation
    mpc = GripMPC(GripMPCConfig(), actuator=model)
    state = mpc.steady_state(12.0)
    plan = mpc.solve(np.full(70, 15.0), [0.0, 0.0, 5.0], state, last_command=12.0)
    normals = np.array([[0, -1, 0], [0, 1, 0]], float)
    _check_plan(mpc, plan, state, np.array([0.0, 0.0, 5.0]), 12.0, normals, [0.5, 0.5], 1.3)


@settings(max_examples=examples(25))
@given(
    load0=LOAD3,
    load1=LOAD3,
    forecast=st.booleans(),
    mus=st.tuples(st.floats(0.3, 1.2), st.floats(0.3, 1.2)),
    s=st.floats(1.0, 2.0),
    extra=st.floats(0.0, 5.0),
)
@example(  # a held load pressed into pad 0 (L·n < 0), and a forecast pressed into pad 1
    load0=np.array([1.0, -3.0, 0.5]), load1=np.zeros(3), forecast=False, mus=(0.4, 0.9), s=1.3, extra=0.5
)
@example(
    load0=np.array([2.0, 3.0, 1.0]),
    load1=np.array([-1.0, 4.0, 2.0]),
    forecast=True,
    mus=(0.9, 0.4),
    s=1.1,
    extra=1.0,
)
@example(load0=np.array([2.0, 3.0, 1.0]), load1=np.zeros(3), forecast=False, mus=(0.5, 0.5), s=1.3, extra=0.0)
def test_an_oblique_parallel_jaw_holds_its_floor_and_its_cones(load0, load1, forecast, mus, s, extra):
    """A jaw whose squeeze axis is (1, 1, 1)/√3 (every component of the normal counts), pads with unequal μ:
    the floor is s ||L - (L·n) n|| / (μ_0 + μ_1), by hand, and every contact force lies in its true cone."""
    n = np.ones(3) / np.sqrt(3.0)
    contacts = [Contact(normal=list(-n), mu=mus[0]), Contact(normal=list(n), mu=mus[1])]
    cfg = GripMPCConfig(contacts=contacts, safety_factor=s)
    mpc = GripMPC(cfg)
    assert mpc.contact_forms_eliminated
    ramp = np.linspace(0.0, 1.0, cfg.horizon)[:, None]
    load = load0 + ramp * (load1 - load0) if forecast else load0
    rows = np.broadcast_to(load, (cfg.horizon, 3))
    tangential = rows - (rows @ n)[:, None] * n
    floor = s * np.linalg.norm(tangential, axis=1) / (mus[0] + mus[1])
    np.testing.assert_allclose(
        mpc.no_slip_floor(load), floor if forecast else floor[0], rtol=1e-12, atol=1e-12
    )
    start = min(float(floor.max()) + extra, 0.95 * cfg.grip_max)
    state = mpc.steady_state(start)
    plan = mpc.solve(np.full(cfg.horizon, 5.0), load, state, last_command=start)
    _check_plan(mpc, plan, state, load, start, np.array([-n, n]), list(mus), s)
    np.testing.assert_allclose(plan.no_slip_floor, floor, rtol=1e-12, atol=1e-12)
    assert np.all(plan.grip >= floor - TOL)


def test_general_form_unequal_friction_sits_on_its_floor_with_every_force_in_its_cone(monkeypatch):
    """Pads with μ 0.4 and 0.9 along x: at the floor the weaker pad must take less of the load than half
    (an even split would leave its cone), and the plan's forces still balance the load exactly."""
    contacts = LAYOUTS["jaw_x_unequal_mu"]
    cfg = GripMPCConfig(horizon=15, contacts=contacts, formulation="general")
    mpc = GripMPC(cfg)
    load = np.array([0.0, 0.0, 7.848])
    floor = float(mpc.no_slip_floor(load))
    assert floor == pytest.approx(1.3 * 7.848 / 1.3, rel=0.1)  # near s L / (μ0 + μ1), the cone floor
    state = mpc.steady_state(floor + 0.5)
    if mpc._ext is None:  # noqa: SLF001
        pytest.skip("osqp without the extension object: the public solve is the first solve too")
    resolves = []
    monkeypatch.setattr(mpc._solver, "solve", lambda **k: resolves.append(k))  # noqa: SLF001 - re-solve only
    plan = mpc.solve(np.zeros(15), load, state, last_command=floor + 0.5)
    normals = np.array([c.normal for c in contacts], float)
    _check_plan(mpc, plan, state, load, floor + 0.5, normals, [0.4, 0.9], cfg.safety_factor)
    assert plan.grip[-1] < floor + 0.05  # it does sit near the floor, where the split matters
    assert resolves == []  # the first solution's own contact forces pass verification: no re-solve


@pytest.mark.parametrize("layout", ["four_fingers_tilted", "three_fingers"])
def test_general_form_plans_of_fixed_layouts_meet_their_cones(layout):
    """Tilted fingers push the object up with the grip itself (Σ σ n ≠ 0): that push is in the balance."""
    contacts = LAYOUTS[layout]
    cfg = GripMPCConfig(horizon=15, contacts=contacts, formulation="general")
    mpc = GripMPC(cfg)
    load = np.array([0.5, -0.3, 4.0])
    start = float(mpc.no_slip_floor(load)) + 1.0
    state = mpc.steady_state(start)
    plan = mpc.solve(np.zeros(15), load, state, last_command=start)
    normals = np.array([c.normal for c in contacts], float)
    _check_plan(mpc, plan, state, load, start, normals, [0.5] * len(contacts), cfg.safety_factor)
    assert plan.grip[-1] < start - 0.9  # reference 0: it comes down to (near) the floor, no more grip
