"""The grip-tracking QP in sparse form: built once, then each tick only q, l and u are rewritten in place.

Decision variables z (OSQP form ``min ½ zᵀPz + qᵀz  s.t.  l <= Az <= u``), steps k = 0..N-1:

- ``u_k``: grip command [N] held over period k;
- ``x_{k+1}`` (nx each): actuator state at the end of period k, in internally *scaled* coordinates
  ``x̃ = S⁻¹ x`` (S diagonal, so every state has the magnitude of the grip; OSQP's absolute tolerance then
  means the same thing for every row);
- general contact form only: per contact c the structural normal push ``p_{c,k} >= 0`` [N] and the tangential
  force ``t_{c,k}`` (2,) [N] in the contact's tangent basis (see :mod:`gripmpc.control.grasp`).

The predicted grip ``g_k = C x_{k+1} + D u_k`` [N] is the applied grip at the end of period k (time (k+1) dt),
compared with ``reference[k]``.

Cost: ``Σ w_track (g_k - r_k)² + w_rate (u_k - u_{k-1})² + w_command u_k² + w_contact (p² + ||t||²)``, with
``u_{-1}`` the last command and ``r`` the tracked reference (GripMPC passes max(reference, floor + CUSHION)).

Rows (each block step-major, so shifting a solution by one step is a fixed permutation):

1. dynamics ``x_{k+1} - A x_k - B u_k = 0`` (``= A x_0`` for k = 0), equality;
2. command bounds ``0 <= u_k <= grip_max``;
3. rate ``|u_k - u_{k-1}| <= grip_rate_max dt - margin`` (k = 0 against the last command, if known);
4. parallel jaw (contact forces eliminated): ``g_k >= floor_k + margin`` with ``floor_k = s ||L_t,k|| / Σμ``
   (exact in the circular cones: the two pads' friction forces split in proportion to μ);
   general: balance ``Σ_c (σ_c g_k + p_c) n_c + T_c t_c = L_k`` (3 rows, equality), inner pyramids
   ``d_j · t_c - cos(π/m) μ_c σ_c g_k / s <= -margin``, and ``p_{c,k} >= 0``.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import scipy.sparse as sp

from gripmpc.control.grasp import GraspContacts, pyramid_directions

INFINITY = 1e30  # OSQP's infinity (OSQP_INFTY): bounds beyond it are treated as absent

__all__ = ["QpSettings", "GripQP"]


@dc.dataclass(frozen=True)
class QpSettings:
    """Numbers the QP is built from (resolved from GripMPCConfig)."""

    horizon: int
    dt: float
    grip_max: float
    grip_rate_max: float
    safety_factor: float
    cone_facets: int
    w_track: float
    w_rate: float
    w_command: float
    w_contact: float
    margin: float
    eliminate_contacts: bool


class GripQP:
    """Sparse QP data (P, A fixed; q, l, u rewritten in place by :meth:`fill`).

    Args:
        a, b, c, d: discrete actuator matrices (nx, nx), (nx,), (nx,), () in the user's coordinates.
        grasp: the contact layout.
        settings: horizon, limits, weights and margins.
    """

    def __init__(self, a, b, c, d, grasp: GraspContacts, settings: QpSettings):
        self.settings = settings
        self.grasp = grasp
        n_steps = settings.horizon
        nx = a.shape[0]
        self.nx, self.horizon = nx, n_steps
        self.eliminate = settings.eliminate_contacts
        nc = 0 if self.eliminate else grasp.count
        self.nc = nc

        # State scaling: S = diag(scale), x = S x̃, with scale from the finite-horizon controllability Gramian.
        gram = np.zeros((nx, nx))
        power = np.eye(nx)
        for _ in range(n_steps):
            v = power @ b
            gram += np.outer(v, v)
            power = a @ power
        out_std = float(np.sqrt(max(c @ gram @ c + d * d, 1e-30)))
        scale = np.sqrt(np.maximum(np.diag(gram), 1e-30)) / out_std
        self.scale = scale
        a_s = a * (1.0 / scale)[:, None] * scale[None, :]
        b_s = b / scale
        c_s = c * scale
        self.a_scaled, self.b_scaled, self.c_scaled, self.d = a_s, b_s, c_s, float(d)

        # Variable layout.
        self.iu = np.arange(n_steps)
        self.ix = n_steps + np.arange(n_steps * nx).reshape(n_steps, nx)
        base = n_steps * (1 + nx)
        self.ip = base + np.arange(n_steps * nc).reshape(n_steps, nc)
        self.it = base + n_steps * nc + np.arange(n_steps * nc * 2).reshape(n_steps, nc, 2)
        self.n = base + 3 * n_steps * nc

        # Grip map G (N x n): g = G z.
        rows, cols, vals = [], [], []
        for k in range(n_steps):
            for i in range(nx):
                rows.append(k)
                cols.append(self.ix[k, i])
                vals.append(c_s[i])
            if self.d != 0.0:
                rows.append(k)
                cols.append(self.iu[k])
                vals.append(self.d)
        grip_map = sp.csc_matrix((vals, (rows, cols)), shape=(n_steps, self.n))
        self.grip_map = grip_map

        # Cost.
        diff = sp.lil_matrix((n_steps, self.n))
        for k in range(n_steps):
            diff[k, self.iu[k]] = 1.0
            if k > 0:
                diff[k, self.iu[k - 1]] = -1.0
        diff = diff.tocsc()
        reg = np.zeros(self.n)
        reg[self.iu] = settings.w_command
        if nc:
            reg[self.ip.ravel()] = settings.w_contact
            reg[self.it.ravel()] = settings.w_contact
        p_full = 2.0 * (
            settings.w_track * (grip_map.T @ grip_map) + settings.w_rate * (diff.T @ diff) + sp.diags(reg)
        )
        self.P = sp.triu(sp.csc_matrix(p_full), format="csc")
        self.q = np.zeros(self.n)
        self._q_track_x = -2.0 * settings.w_track * c_s  # per step, times r_k
        self._q_track_u = -2.0 * settings.w_track * self.d

        # Constraints, block by block.
        blocks: list[sp.spmatrix] = []
        lower: list[np.ndarray] = []
        upper: list[np.ndarray] = []
        step_of_row: list[np.ndarray] = []

        def add(matrix, lo, hi, steps):
            blocks.append(sp.csc_matrix(matrix))
            lower.append(np.asarray(lo, float))
            upper.append(np.asarray(hi, float))
            step_of_row.append(np.asarray(steps))

        offset = 0
        # 1. dynamics
        dyn = sp.lil_matrix((n_steps * nx, self.n))
        for k in range(n_steps):
            for i in range(nx):
                r = k * nx + i
                dyn[r, self.ix[k, i]] = 1.0
                dyn[r, self.iu[k]] = -b_s[i]
                if k > 0:
                    for j in range(nx):
                        if a_s[i, j] != 0.0:
                            dyn[r, self.ix[k - 1, j]] = -a_s[i, j]
        add(dyn, np.zeros(n_steps * nx), np.zeros(n_steps * nx), np.repeat(np.arange(n_steps), nx))
        offset += n_steps * nx
        # 2. command bounds
        eye_u = sp.csc_matrix((np.ones(n_steps), (np.arange(n_steps), self.iu)), shape=(n_steps, self.n))
        add(eye_u, np.zeros(n_steps), np.full(n_steps, settings.grip_max), np.arange(n_steps))
        self._command_rows = slice(offset, offset + n_steps)
        self._command_floor_set = False
        offset += n_steps
        # 3. rate
        step = min(settings.grip_rate_max * settings.dt - settings.margin, INFINITY)
        lo = np.full(n_steps, -step)
        hi = np.full(n_steps, step)
        lo[0], hi[0] = -INFINITY, INFINITY
        add(diff, lo, hi, np.arange(n_steps))
        self.row_rate0 = offset
        self.rate_step = step
        offset += n_steps
        # 4. no-slip
        if self.eliminate:
            add(grip_map, np.zeros(n_steps), np.full(n_steps, INFINITY), np.arange(n_steps))
            self.rows_floor = slice(offset, offset + n_steps)
            offset += n_steps
        else:
            directions, inner = pyramid_directions(settings.cone_facets)
            bases = grasp.tangent_bases()  # (nc, 2, 3)
            m = settings.cone_facets
            bal = sp.lil_matrix((3 * n_steps, self.n))
            pyr = sp.lil_matrix((n_steps * nc * m, self.n))
            push_sum = (grasp.grip_ratio[:, None] * grasp.normals).sum(axis=0)  # (3,)
            for k in range(n_steps):
                for axis in range(3):
                    r = 3 * k + axis
                    if push_sum[axis] != 0.0:
                        for i in range(nx):
                            bal[r, self.ix[k, i]] = push_sum[axis] * c_s[i]
                        if self.d != 0.0:
                            bal[r, self.iu[k]] = push_sum[axis] * self.d
                    for cc in range(nc):
                        if grasp.normals[cc, axis] != 0.0:
                            bal[r, self.ip[k, cc]] = grasp.normals[cc, axis]
                        for j in range(2):
                            if bases[cc, j, axis] != 0.0:
                                bal[r, self.it[k, cc, j]] = bases[cc, j, axis]
                for cc in range(nc):
                    credit = inner * grasp.mu[cc] * grasp.grip_ratio[cc] / settings.safety_factor
                    for f in range(m):
                        r = (k * nc + cc) * m + f
                        for i in range(nx):
                            pyr[r, self.ix[k, i]] = -credit * c_s[i]
                        if self.d != 0.0:
                            pyr[r, self.iu[k]] = -credit * self.d
                        for j in range(2):
                            pyr[r, self.it[k, cc, j]] = directions[f, j]
            add(bal, np.zeros(3 * n_steps), np.zeros(3 * n_steps), np.repeat(np.arange(n_steps), 3))
            self.rows_balance = slice(offset, offset + 3 * n_steps)
            offset += 3 * n_steps
            npyr = n_steps * nc * m
            add(
                pyr,
                np.full(npyr, -INFINITY),
                np.full(npyr, -settings.margin),
                np.repeat(np.arange(n_steps), nc * m),
            )
            offset += npyr
            eye_p = sp.csc_matrix(
                (np.ones(n_steps * nc), (np.arange(n_steps * nc), self.ip.ravel())),
                shape=(n_steps * nc, self.n),
            )
            add(
                eye_p,
                np.zeros(n_steps * nc),
                np.full(n_steps * nc, INFINITY),
                np.repeat(np.arange(n_steps), nc),
            )
            offset += n_steps * nc
            # Least-norm balance correction (3 x 3nc) over (p, t) of one step, used by unpack.
            e = np.zeros((3, 3 * nc))
            e[:, :nc] = grasp.normals.T
            for cc in range(nc):
                e[:, nc + 2 * cc : nc + 2 * cc + 2] = bases[cc].T
            self._balance_pinv = np.linalg.pinv(e)
            self.bases = bases

        self.A = sp.vstack(blocks, format="csc")
        self.l = np.concatenate(lower)
        self.u = np.concatenate(upper)
        self.m = self.A.shape[0]

        # Shift permutations: step k <- step k+1 (the last step repeats itself).
        self.col_shift = _shift_permutation(self._step_of_columns())
        self.row_shift = _shift_permutation(np.concatenate(step_of_row))

        # Condensed prediction for exact grips: g = Phi x0 + Gamma u (user coordinates).
        phi = np.zeros((n_steps, nx))
        gamma = np.zeros((n_steps, n_steps))
        power = np.eye(nx)
        markov = []  # C A^j B
        for _k in range(n_steps):
            markov.append(c @ power @ b)
            power = a @ power
            phi[_k] = c @ power  # C A^{k+1}
        for k in range(n_steps):
            for j in range(k + 1):
                gamma[k, j] = markov[k - j]
            gamma[k, k] += self.d
        self.phi, self.gamma = phi, gamma
        # The cost's minimiser over the commands with every inequality row ignored, linear in the data:
        # u = M (r - Phi x0) + m u_prev, M and m from the pseudo-inverse of the stacked least-squares form
        # [sqrt(w_track) Gamma; sqrt(w_rate) D; sqrt(w_command) I] (conditioned like Gamma, not like its
        # square). It is the plan itself when no constraint binds, and a cold solve starts there.
        stack = np.vstack(
            [
                np.sqrt(settings.w_track) * gamma,
                np.sqrt(settings.w_rate) * diff[:, :n_steps].toarray(),
                np.sqrt(settings.w_command) * np.eye(n_steps),
            ]
        )
        stack_pinv = np.linalg.pinv(stack)
        self._free_from_reference = np.sqrt(settings.w_track) * stack_pinv[:, :n_steps]
        self._free_from_x0 = -self._free_from_reference @ phi
        self._free_from_last = np.sqrt(settings.w_rate) * stack_pinv[:, n_steps]
        self._cold = np.zeros(self.n)
        self._ramp_steps = np.arange(1, n_steps + 1) * min(self.rate_step, INFINITY / n_steps)

        # Views into q for the in-place fill; x0 -> A x̃0 (scaled); stacked state prediction (scaled).
        self._q_u = self.q[:n_steps]
        self._q_x = self.q[n_steps : n_steps * (1 + nx)].reshape(n_steps, nx)
        self._a_x0 = a_s @ np.diag(1.0 / scale)
        self._x_slice = slice(n_steps, n_steps * (1 + nx))
        states_x0 = np.zeros((n_steps * nx, nx))
        states_u = np.zeros((n_steps * nx, n_steps))
        power = np.eye(nx)
        impulse = [b]
        for k in range(n_steps):
            power = a @ power
            states_x0[k * nx : (k + 1) * nx] = power / scale[:, None]
            for j in range(k + 1):
                states_u[k * nx : (k + 1) * nx, j] = impulse[k - j] / scale
            impulse.append(a @ impulse[-1])
        self._states_from_x0, self._states_from_u = states_x0, states_u
        if self.eliminate:
            self._floor_start = self.rows_floor.start
            self._jaw_share = grasp.mu / grasp.mu.sum()
            self._jaw_share_floats = tuple(float(v) for v in self._jaw_share)
            self._jaw_normals = tuple(tuple(float(v) for v in n) for n in grasp.normals)
        self._normals_row = grasp.normals[None]  # (1, n_contacts, 3)

    def _step_of_columns(self) -> np.ndarray:
        steps = np.empty(self.n, dtype=int)
        steps[self.iu] = np.arange(self.horizon)
        steps[self.ix] = np.arange(self.horizon)[:, None]
        if self.nc:
            steps[self.ip] = np.arange(self.horizon)[:, None]
            steps[self.it] = np.arange(self.horizon)[:, None, None]
        return steps

    def fill(
        self,
        reference: np.ndarray,
        load: np.ndarray,
        x0: np.ndarray,
        u_prev: float,
        rate_from_last: bool,
        floor: np.ndarray,
        command_floor: np.ndarray | None = None,
    ) -> None:
        """Rewrite q, l, u in place for one tick.

        Args:
            reference: (N,) grip reference [N].
            load: (N, 3) load forecast [N] in G.
            x0: (nx,) actuator state now, user coordinates.
            u_prev: the command applied in the previous period [N] (rate penalty; rate row if known).
            rate_from_last: whether the first command is rate-limited against ``u_prev``.
            floor: (N,) no-slip floor [N] (parallel jaw form).
            command_floor: (N,) lower bounds on the commands [N] for this tick (the first may then jump above
                the rate limit to reach it), or None for 0.
        """
        s = self.settings
        n_steps = self.horizon
        np.multiply(reference, self._q_track_u, out=self._q_u)
        np.multiply(reference[:, None], self._q_track_x[None, :], out=self._q_x)
        self._q_u[0] -= 2.0 * s.w_rate * u_prev
        ax0 = self._a_x0 @ x0  # (nx,) A x0 in scaled coordinates
        self.l[: self.nx] = ax0
        self.u[: self.nx] = ax0
        if command_floor is not None:
            self.l[self._command_rows] = command_floor
            self._command_floor_set = True
        elif self._command_floor_set:
            self.l[self._command_rows] = 0.0
            self._command_floor_set = False
        if rate_from_last:
            self.l[self.row_rate0] = u_prev - self.rate_step
            self.u[self.row_rate0] = u_prev + self.rate_step
            if command_floor is not None:
                self.u[self.row_rate0] = max(u_prev + self.rate_step, float(command_floor[0]))
        else:
            self.l[self.row_rate0] = -INFINITY
            self.u[self.row_rate0] = INFINITY
        if self.eliminate:
            np.add(floor, s.margin, out=self.l[self._floor_start : self._floor_start + n_steps])
        else:
            self.l[self.rows_balance].reshape(n_steps, 3)[:] = load  # (3,) held or (N, 3)
            self.u[self.rows_balance].reshape(n_steps, 3)[:] = load

    def warm_primal(self, shifted: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """Make a shifted solution consistent with the new initial state: states re-simulated from ``x0``.

        Args:
            shifted: (n,) previous solution shifted one step (modified in place and returned).
            x0: (nx,) actuator state now, user coordinates.
        """
        shifted[self._x_slice] = self._states_from_x0 @ x0 + self._states_from_u @ shifted[: self.horizon]
        return shifted

    def cold_primal(self, reference: np.ndarray, x0: np.ndarray, u_prev: float, lowest) -> np.ndarray:
        """A start for OSQP without a previous solution: the unconstrained optimum, clipped into the bounds.

        ADMM barely moves along the directions the tracking cost hardly sees (with a slow actuator: fast
        command changes and the last commands of the horizon), and its stopping test scales with the
        reference's size, so a solve started from zero keeps most of its start's error there: 10 mN of grip
        for a 40 N reference at 5 Hz. Started here instead, a plan on which no constraint binds is exact.

        Args:
            reference: (N,) tracked grip reference [N].
            x0: (nx,) actuator state now, user coordinates.
            u_prev: the command applied in the previous period [N] (the rate penalty's reference).
            lowest: lower bound(s) [N] on the commands, scalar or (N,).

        Returns:
            (n,) commands, states re-simulated from ``x0``, contact variables 0 (a buffer reused each call).
        """
        start = self._cold
        command = start[: self.horizon]
        np.dot(self._free_from_reference, reference, out=command)
        command += self._free_from_x0 @ x0
        command += u_prev * self._free_from_last
        np.clip(command, lowest, self.settings.grip_max, out=command)
        return self.warm_primal(start, x0)

    def ramp_command(self, u_prev: float, rate_from_last: bool) -> np.ndarray:
        """(N,) the fastest admissible rise: from ``u_prev`` at the rate limit up to grip_max."""
        if not rate_from_last:
            return np.full(self.horizon, self.settings.grip_max)
        return np.minimum(np.maximum(u_prev, 0.0) + self._ramp_steps, self.settings.grip_max)

    def predict_grip(self, x0: np.ndarray, command: np.ndarray) -> np.ndarray:
        """(N,) applied grip [N] at the end of each period under ``command`` (N,), from state ``x0``."""
        return self.phi @ x0 + self.gamma @ command

    def contact_forces(self, grip: np.ndarray, load: np.ndarray, solution: np.ndarray | None) -> np.ndarray:
        """(N, n_contacts, 3) contact forces [N] in G that carry ``load`` (N, 3) with applied ``grip`` (N,).

        Parallel jaw: the tangential load splits in proportion to μ, the squeeze-axis load is pressed into the
        jaw it points away from. General form: the QP's (p, t), corrected (least norm) so that the forces sum
        to the load exactly with the given grip; with ``solution=None`` the least-norm balance alone.
        """
        grasp = self.grasp
        if self.eliminate:
            # f_c = g n_c + (load pressed into jaw c along its normal) + (μ_c / Σμ) (tangential load).
            n0 = grasp.normals[0]
            if load.ndim == 1:  # one load row held over the horizon: the grip-free part is one (2, 3) block
                # In Python floats: each numpy call on a 3-vector costs about 2 µs here.
                (a0, a1, a2), (b0, b1, b2) = self._jaw_normals
                s0, s1 = self._jaw_share_floats
                lx, ly, lz = load.tolist()
                along = lx * a0 + ly * a1 + lz * a2
                tx, ty, tz = lx - along * a0, ly - along * a1, lz - along * a2
                p0, p1 = max(along, 0.0), max(-along, 0.0)
                base = np.array(
                    [
                        [s0 * tx + p0 * a0, s0 * ty + p0 * a1, s0 * tz + p0 * a2],
                        [s1 * tx + p1 * b0, s1 * ty + p1 * b1, s1 * tz + p1 * b2],
                    ]
                )
                forces = grip[:, None, None] * self._normals_row
                forces += base
                return forces
            along = load @ n0  # (N,) load component along contact 0's normal
            tangential = load - along[:, None] * n0
            base = np.empty((load.shape[0], 2, 3))
            base[:, 0] = np.maximum(along, 0.0)[:, None] * n0 + self._jaw_share[0] * tangential
            base[:, 1] = np.maximum(-along, 0.0)[:, None] * grasp.normals[1] + self._jaw_share[1] * tangential
            return base + grip[:, None, None] * grasp.normals[None]
        if load.ndim == 1:
            load = np.broadcast_to(load, (self.horizon, 3))
        nc = self.nc
        if solution is None:
            pt = np.zeros((self.horizon, 3 * nc))
        else:
            pt = np.concatenate([solution[self.ip], solution[self.it].reshape(self.horizon, 2 * nc)], axis=1)
        grip_push = grip[:, None, None] * (grasp.grip_ratio[:, None] * grasp.normals)[None]  # (N, nc, 3)
        forces = self._forces_from(grip_push, pt)
        residual = load - forces.sum(axis=1)  # (N, 3)
        pt = pt + residual @ self._balance_pinv.T
        return self._forces_from(grip_push, pt)

    def _forces_from(self, grip_push: np.ndarray, pt: np.ndarray) -> np.ndarray:
        nc = self.nc
        push = pt[:, :nc]
        tang = pt[:, nc:].reshape(self.horizon, nc, 2)
        return (
            grip_push
            + push[:, :, None] * self.grasp.normals[None]
            + np.einsum("kcj,cjd->kcd", tang, self.bases)
        )


def _shift_permutation(steps: np.ndarray) -> np.ndarray:
    """Index array s with new[i] = old[s[i]]: entry of step k takes the same entry of step k+1."""
    horizon = int(steps.max()) + 1
    order = np.arange(steps.size)
    perm = order.copy()
    # Entries of one kind are laid out step-major in each block, with a constant count per step, so the entry
    # at step k+1 of the same kind is a fixed distance ahead within its block. Find it by ranking.
    for block_start, block_stop in _blocks(steps):
        block_steps = steps[block_start:block_stop]
        per_step = (block_stop - block_start) // horizon
        idx = np.arange(block_start, block_stop)
        nxt = idx + per_step
        last = block_steps == horizon - 1
        nxt[last] = idx[last]
        perm[block_start:block_stop] = nxt
    return perm


def _blocks(steps: np.ndarray):
    """Contiguous runs in which the step index is non-decreasing from 0 to N-1."""
    start = 0
    for i in range(1, steps.size):
        if steps[i] < steps[i - 1]:
            yield start, i
            start = i
    yield start, steps.size
