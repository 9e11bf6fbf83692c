"""The general contact form (:mod:`gripmpc.control.qp`, ``_add_cone_rows``) against physics by hand.

Each layout here is one whose plan follows from the contact model of :mod:`gripmpc.control.grasp` on paper:
``f_c = (σ_c g + p_c) n_c + T_c t_c`` with ``p_c >= 0`` and ``||t_c|| <= μ_c σ_c g / s`` (inner pyramids of
``cone_facets`` facets in between ``cos(π/m)`` of that and all of it).
"""

import control as ct
import numpy as np
import pytest
from control_checks import LAYOUTS, TOL, cone_excess, simulate_grip

from gripmpc.control import Contact, GripMPC, GripMPCConfig

N = 20  # horizon: enough steps to come down to the floor at the rate limit


def test_a_palm_under_the_jaw_pushes_with_the_grip_and_the_pads_pull_the_excess_down():
    """Two pads squeezing along y and a palm below pushing up (+z), all three with grip ratio 1: the grip's
    own push on the palm (g up) carries the 4 N load and more, so no structural push is needed (p = 0) and
    the pads' friction pulls the excess g - 4 N down, half each. At rest at a 10 N reference the plan holds
    10 N, and its forces are, by hand: palm (0, 0, 10), pads (0, -/+10, -3) N."""
    contacts = [
        Contact(position=[0.0, 0.02, 0.0], normal=[0.0, -1.0, 0.0]),
        Contact(position=[0.0, -0.02, 0.0], normal=[0.0, 1.0, 0.0]),
        Contact(position=[0.0, 0.0, -0.02], normal=[0.0, 0.0, 1.0]),
    ]
    mpc = GripMPC(GripMPCConfig(horizon=N, contacts=contacts))
    load = np.array([0.0, 0.0, 4.0])
    plan = mpc.solve(np.full(N, 10.0), load, mpc.steady_state(10.0), last_command=10.0)
    assert plan.status == "optimal", plan.reason
    np.testing.assert_allclose(plan.grip, 10.0, atol=1e-3)
    g = plan.grip[:, None]
    expected = np.stack(
        [
            np.hstack([0 * g, -g, -(g - 4.0) / 2]),
            np.hstack([0 * g, g, -(g - 4.0) / 2]),
            np.hstack([0 * g, 0 * g, g]),
        ],
        axis=1,
    )  # (N, 3, 3)
    np.testing.assert_allclose(plan.contact_forces, expected, atol=1e-3)
    normals = np.array([c.normal for c in contacts], float)
    assert cone_excess(plan.contact_forces, normals, [0.5] * 3, 1.3).max() <= TOL


FEEDTHROUGH = ct.ss(0.5, 0.5, 0.5, 0.5, 1.0 / 120.0)  # x+ = x/2 + u/2, grip = x+/2 + u/2: DC gain 1


@pytest.mark.parametrize(("ratio", "actuator"), [(2.0, None), (3.0, None), (2.0, FEEDTHROUGH)])
def test_pads_with_a_grip_ratio_come_down_to_the_floor_of_their_larger_normal_force(ratio, actuator):
    """Two opposed pads whose normal force is ``ratio`` times the grip (a linkage; the general form, as the
    ratio is not 1): a load of 7.848 N along z, tangential to both pads, needs 2 μ σ g / s >= 7.848 N, so
    with a zero reference the plan comes down to g = s 7.848 / (2 μ σ), by hand (the load along the pads'
    first tangent is a vertex of their pyramids, so the inner pyramid reaches the full cone there; at most
    1 / cos(π/8) above it for another orientation). Also with an actuator whose grip feeds the command
    through (D = 1/2), which then enters every pyramid row."""
    contacts = [
        Contact(position=[0.0, 0.02, 0.0], normal=[0.0, -1.0, 0.0], grip_ratio=ratio),
        Contact(position=[0.0, -0.02, 0.0], normal=[0.0, 1.0, 0.0], grip_ratio=ratio),
    ]
    cfg = GripMPCConfig(horizon=N, contacts=contacts)
    mpc = GripMPC(cfg, actuator=actuator)
    load = np.array([0.0, 0.0, 7.848])
    floor = cfg.safety_factor * 7.848 / (2 * cfg.mu * ratio)
    state = mpc.steady_state(floor + 6.0)
    plan = mpc.solve(np.zeros(N), load, state, last_command=floor + 6.0)
    assert plan.status == "optimal", plan.reason
    np.testing.assert_allclose(plan.grip, simulate_grip(mpc.actuator, state, plan.command), atol=1e-9)
    assert floor - TOL <= plan.grip.min()
    assert plan.grip[-1] <= floor / np.cos(np.pi / cfg.cone_facets) + 0.01
    normals = np.array([c.normal for c in contacts], float)
    # The true cones with the pads' normal force σ g (+ p): μ (σ g) / s, recomputed from the geometry.
    f_n = np.einsum("kcj,cj->kc", plan.contact_forces, normals)
    assert np.all(f_n >= ratio * plan.grip[:, None] - TOL)
    assert cone_excess(plan.contact_forces, normals, [cfg.mu] * 2, cfg.safety_factor).max() <= TOL
    np.testing.assert_allclose(plan.contact_forces.sum(axis=1), np.broadcast_to(load, (N, 3)), atol=TOL)


def test_a_forecast_on_the_general_form_has_the_floor_of_each_row_at_a_facet():
    """The jaw's pads (normals -/+y) in the general form: tangent bases (z, -/+x) and facets at (2j+1)π/8
    from the first tangent, so a load in the x-z plane at π/8 from z points at a facet, where the inner
    pyramid is cos(π/8) of the cone: each forecast row's floor is s ||L|| / (2 μ cos(π/8)), by hand."""
    cfg = GripMPCConfig(formulation="general")
    mpc = GripMPC(cfg)
    np.testing.assert_allclose(mpc.grasp.tangent_bases()[:, 0], [[0, 0, 1], [0, 0, 1]], atol=1e-15)
    size = np.linspace(2.0, 6.0, cfg.horizon)
    load = size[:, None] * np.array([np.sin(np.pi / 8), 0.0, np.cos(np.pi / 8)])
    floor = cfg.safety_factor * size / (2 * cfg.mu * np.cos(np.pi / 8))
    start = float(floor.max()) + 1.0
    plan = mpc.solve(np.full(cfg.horizon, start), load, mpc.steady_state(start), last_command=start)
    np.testing.assert_allclose(plan.no_slip_floor, floor, rtol=1e-6)
    assert plan.status == "optimal", plan.reason
    assert np.all(plan.grip >= floor - TOL)


def test_a_closed_loop_of_the_general_form_stays_optimal_tick_after_tick():
    """Three fingers, a load that wobbles, the grip coming down towards a low reference over 12 ticks, each
    warm-started from the shifted solution (primal and dual): every plan is optimal, holds its floor and
    keeps every force in its true cone (recomputed from the geometry)."""
    contacts = LAYOUTS["three_fingers"]
    cfg = GripMPCConfig(horizon=15, contacts=contacts, formulation="general")
    mpc = GripMPC(cfg)
    normals = np.array([c.normal for c in contacts], float)
    a, b = np.asarray(mpc.actuator.A), np.asarray(mpc.actuator.B)[:, 0]
    x, u = mpc.steady_state(8.0), 8.0
    for t in range(12):
        load = np.array([0.5, -0.3, 4.0 + 0.3 * np.sin(0.2 * t)])
        plan = mpc.solve(np.full(15, 3.0), load, x, last_command=u)
        assert plan.status == "optimal", (t, plan.reason)
        assert cone_excess(plan.contact_forces, normals, [cfg.mu] * 3, cfg.safety_factor).max() <= TOL
        np.testing.assert_allclose(plan.grip, simulate_grip(mpc.actuator, x, plan.command), atol=1e-9)
        u = float(plan.command[0])
        x = a @ x + b * u


@pytest.mark.parametrize("formulation", ["auto", "general"])
def test_the_qp_has_exactly_the_documented_variables(formulation):
    """The module docstring's layout of z: per step the command, the actuator's nx states and, in the general
    form, per contact one push and two friction components: N (1 + nx + 3 nc) columns (nc = 0 for the
    parallel jaw's eliminated form), every one of them in P and A."""
    cfg = GripMPCConfig(horizon=N, formulation=formulation)
    mpc = GripMPC(cfg)
    qp = mpc._qp  # noqa: SLF001
    nx, nc = mpc.actuator.nstates, 0 if formulation == "auto" else 2
    assert qp.n == N * (1 + nx + 3 * nc)
    assert qp.P.shape == (qp.n, qp.n) and qp.A.shape[1] == qp.n
    used = (abs(qp.A).sum(axis=0).A1 > 0) | (abs(qp.P).sum(axis=0).A1 > 0)
    assert used.all()  # no column that no cost and no row sees
