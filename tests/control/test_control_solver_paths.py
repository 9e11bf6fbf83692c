"""The solver paths of GripMPC that the plan checks elsewhere do not see: the cold start's exactness, DAQP's
own iteration limit and cost weights, the iterations a DAQP plan reports, the dense form's refusal.

Oracles: the unconstrained least-squares optimum from python-control's responses (numpy lstsq), OSQP's
polished plan of the same config, DAQP's own reports, messages written out here.
"""

import numpy as np
import pytest
from control_checks import simulate_grip

from gripmpc.control import GripMPC, GripMPCConfig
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
