"""Checks of GripMPC plans written independently of the QP construction.

Cones are recomputed from the contact geometry the test itself chose (never from the QP's matrices), the
grip from python-control's own simulation of the actuator, the no-slip floor from the physics formula.
"""

from __future__ import annotations

import os

import control as ct
import numpy as np
from hypothesis import strategies as st

from gripmpc.control import Contact

TOL = 1e-6  # [N] the promised constraint accuracy
MUTATION_EXAMPLES = 5  # examples per property under HYPOTHESIS_PROFILE=mutation (docs/mutation-testing.md)


def examples(count: int) -> int:
    """A property's ``max_examples``: ``count``, or at most MUTATION_EXAMPLES in a mutation-testing run."""
    return min(count, MUTATION_EXAMPLES) if os.environ.get("HYPOTHESIS_PROFILE") == "mutation" else count


def cone_excess(forces: np.ndarray, normals: np.ndarray, mu: np.ndarray, s: float) -> np.ndarray:
    """(N, n) ||f_t|| - mu f_n / s for each contact force (N, n, 3); <= 0 inside the true circular cone."""
    normals = np.asarray(normals, float)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    f_n = np.einsum("kcj,cj->kc", forces, normals)
    f_t = np.linalg.norm(forces - f_n[..., None] * normals[None], axis=-1)
    return f_t - np.asarray(mu, float)[None, :] * f_n / s


def simulate_grip(actuator: ct.StateSpace, x0: np.ndarray, command: np.ndarray) -> np.ndarray:
    """(N,) grip at the end of each period: C x[k+1] + D u[k], with python-control's forced_response."""
    u = np.append(command, command[-1])
    response = ct.forced_response(actuator, T=np.arange(u.size) * actuator.dt, U=u, X0=x0)
    states = np.atleast_2d(response.states)  # (nx, N + 1)
    c = np.asarray(actuator.C, float)[0]
    d = float(np.asarray(actuator.D, float)[0, 0])
    return np.asarray(c @ np.asarray(states)[:, 1:] + d * np.asarray(command), dtype=float)


def clarabel_plan(mpc, state, tracked, floor, last: float, *, margin: float = 0.0, tol: float | None = None):
    """The documented condensed problem solved by Clarabel (interior point, via Drake), built from
    python-control's responses, not from the MPC's matrices: the commands u (N,) minimising
    ``w_track ||free + Γu - tracked||² + w_rate ||D u - prev||²`` with ``0 <= u <= grip_max``,
    ``|Δu| <= grip_rate_max dt - margin`` (the first step against ``last``) and grip ``>= floor + margin`` at
    every step. ``tol`` tightens Clarabel's gap and feasibility tolerances (None: its defaults).

    Returns:
        (u, free, gamma): the optimal commands, the grips with every command 0 and the impulse responses.
    """
    import pytest

    solvers = pytest.importorskip("pydrake.solvers")
    cfg = mpc.config
    n = cfg.horizon
    free = simulate_grip(mpc.actuator, state, np.zeros(n))
    gamma = np.stack(
        [simulate_grip(mpc.actuator, np.zeros(mpc.actuator.nstates), np.eye(n)[j]) for j in range(n)], axis=1
    )
    diff = np.eye(n) - np.eye(n, k=-1)
    prev = np.zeros(n)
    prev[0] = last
    rate = cfg.grip_rate_max * cfg.dt - margin
    prog = solvers.MathematicalProgram()
    u = prog.NewContinuousVariables(n, "u")
    # w_track ||free + Γu - r||² + w_rate ||D u - prev||² as ½ uᵀQu + bᵀu.
    quad = 2 * (cfg.w_track * gamma.T @ gamma + cfg.w_rate * diff.T @ diff)
    lin = 2 * (cfg.w_track * gamma.T @ (free - tracked) - cfg.w_rate * diff.T @ prev)
    prog.AddQuadraticCost(quad, lin, u, is_convex=True)
    prog.AddBoundingBoxConstraint(0.0, cfg.grip_max, u)
    prog.AddLinearConstraint(diff, prev - rate, prev + rate, u)
    prog.AddLinearConstraint(gamma, np.broadcast_to(floor, (n,)) + margin - free, np.full(n, np.inf), u)
    options = solvers.SolverOptions()
    if tol is not None:
        for key in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
            options.SetOption(solvers.ClarabelSolver.id(), key, tol)
    result = solvers.ClarabelSolver().Solve(prog, None, options)
    assert result.is_success()
    return result.GetSolution(u), free, gamma


def jaw_floor(load: np.ndarray, mu: float, s: float) -> np.ndarray:
    """Parallel jaw along y: s ||(L_x, L_z)|| / (2 mu), per row of load (..., 3)."""
    load = np.asarray(load, float)
    return s * np.hypot(load[..., 0], load[..., 2]) / (2.0 * mu)


# Contact layouts (normals point into the object; positions in m), each with a name for failure messages.
def _ring(count: int, tilt_deg: float = 0.0) -> list[Contact]:
    out = []
    tilt = np.radians(tilt_deg)
    for a in np.arange(count) * 2 * np.pi / count:
        radial = np.array([np.cos(a), np.sin(a), 0.0])
        normal = -np.cos(tilt) * radial + np.array([0.0, 0.0, np.sin(tilt)])
        out.append(Contact(position=list(0.03 * radial), normal=list(normal)))
    return out


LAYOUTS = {
    "jaw_y": [
        Contact(position=[0, 0.02, 0], normal=[0, -1, 0]),
        Contact(position=[0, -0.02, 0], normal=[0, 1, 0]),
    ],
    "jaw_x_unequal_mu": [
        Contact(position=[0.02, 0, 0], normal=[-1, 0, 0], mu=0.4),
        Contact(position=[-0.02, 0, 0], normal=[1, 0, 0], mu=0.9),
    ],
    "three_fingers": _ring(3),
    "four_fingers_tilted": _ring(4, tilt_deg=15.0),
}


def actuators(dt: float):
    """Strategy over actuator models: the default lag (any bandwidth/damping) or user SISO models."""
    default = st.builds(lambda bw, zeta: ("lag", bw, zeta), st.floats(5.0, 60.0), st.floats(0.4, 1.5))
    first_order = st.builds(lambda tau: ("tf1", tau), st.floats(0.005, 0.05))
    return st.one_of(default, first_order)


def make_actuator(spec, dt: float):
    """(actuator model or None, bandwidth, damping) for GripMPC from an ``actuators`` draw."""
    if spec[0] == "lag":
        return None, spec[1], spec[2]
    tau = spec[1]
    return ct.tf([1.0], [tau, 1.0]), 30.0, 0.7  # continuous first-order lag, unit DC gain
