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
