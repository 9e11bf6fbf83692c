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
import functools

import numpy as np
import scipy.sparse as sp

from gripmpc.control.grasp import GraspContacts, pyramid_directions

INFINITY = 1e30  # OSQP's infinity (OSQP_INFTY): bounds beyond it are treated as absent

__all__ = ["QpSettings", "GripQP", "DenseJawQP"]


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

    Built in named steps: state scaling, variable layout, cost, then the constraint rows block by block
    (dynamics, command bounds, rate, cones), then the condensed prediction the tick uses to check plans.

    Args:
        a, b, c, d: discrete actuator matrices (nx, nx), (nx,), (nx,), () in the user's coordinates.
        grasp: the contact layout.
        settings: horizon, limits, weights and margins.
    """

    def __init__(self, a, b, c, d, grasp: GraspContacts, settings: QpSettings):
        self.settings = settings
        self.grasp = grasp
        self.nx, self.horizon = a.shape[0], settings.horizon
        self.eliminate = settings.eliminate_contacts
        self.nc = 0 if self.eliminate else grasp.count
        self._scale_states(a, b, c, d)
        self._lay_out_variables()
        self.grip_map = self._grip_rows()
        diff = _difference_rows(self.horizon, self.n, self.iu)
        self._build_cost(diff)
        rows = _RowBlocks()
        self._add_dynamics_rows(rows)
        self._add_command_rows(rows)
        self._add_rate_rows(rows, diff)
        if self.eliminate:
            self._add_floor_rows(rows)
        else:
            self._add_cone_rows(rows)
        self.A, self.l, self.u, step_of_row = rows.stack()
        self.m = self.A.shape[0]
        # Shift permutations: step k <- step k+1 (the last step repeats itself).
        self.col_shift = _shift_permutation(self._step_of_columns())
        self.row_shift = _shift_permutation(step_of_row)
        self._build_prediction(a, b, c)
        self._build_cold_start(diff)
        self._build_fill_views()

    # -- build steps -----------------------------------------------------------------------------------------

    def _scale_states(self, a, b, c, d) -> None:
        """S = diag(scale), x = S x̃, scale from the finite-horizon controllability Gramian (output std 1)."""
        nx = self.nx
        gram = np.zeros((nx, nx))
        power = np.eye(nx)
        for _ in range(self.horizon):
            v = power @ b
            gram += np.outer(v, v)
            power = a @ power
        out_std = float(np.sqrt(max(c @ gram @ c + d * d, 1e-30)))
        scale = np.sqrt(np.maximum(np.diag(gram), 1e-30)) / out_std
        self.scale = scale
        self.a_scaled = a * (1.0 / scale)[:, None] * scale[None, :]
        self.b_scaled = b / scale
        self.c_scaled = c * scale
        self.d = float(d)

    def _lay_out_variables(self) -> None:
        """Column indices: commands u (N,), states x (N, nx), pushes p (N, nc), friction t (N, nc, 2)."""
        n_steps, nx, nc = self.horizon, self.nx, self.nc
        self.iu = np.arange(n_steps)
        self.ix = n_steps + np.arange(n_steps * nx).reshape(n_steps, nx)
        base = n_steps * (1 + nx)
        self.ip = base + np.arange(n_steps * nc).reshape(n_steps, nc)
        self.it = base + n_steps * nc + np.arange(n_steps * nc * 2).reshape(n_steps, nc, 2)
        self.n = base + 3 * n_steps * nc

    def _grip_rows(self, weight: float | np.ndarray = 1.0) -> sp.csc_matrix:
        """(N, n) map z -> weight * g: row k holds ``weight (C x_{k+1} + D u_k)``."""
        n_steps, nx = self.horizon, self.nx
        rows = np.repeat(np.arange(n_steps), nx)
        cols = self.ix.ravel()
        vals = np.tile(self.c_scaled, n_steps) * weight
        if self.d != 0.0:
            rows = np.concatenate([rows, np.arange(n_steps)])
            cols = np.concatenate([cols, self.iu])
            vals = np.concatenate([vals, np.full(n_steps, self.d * weight)])
        return sp.csc_matrix((vals, (rows, cols)), shape=(n_steps, self.n))

    def _build_cost(self, diff: sp.csc_matrix) -> None:
        """P = 2 (w_track GᵀG + w_rate DᵀD + diag(reg)) (upper triangle); q's per-step tracking factors."""
        s = self.settings
        reg = np.zeros(self.n)
        reg[self.iu] = s.w_command
        if self.nc:
            reg[self.ip.ravel()] = s.w_contact
            reg[self.it.ravel()] = s.w_contact
        grip_map = self.grip_map
        p_full = 2.0 * (s.w_track * (grip_map.T @ grip_map) + s.w_rate * (diff.T @ diff) + sp.diags(reg))
        self.P = sp.triu(sp.csc_matrix(p_full), format="csc")
        self.q = np.zeros(self.n)
        self._q_track_x = -2.0 * s.w_track * self.c_scaled  # per step, times r_k
        self._q_track_u = -2.0 * s.w_track * self.d

    def _add_dynamics_rows(self, rows: _RowBlocks) -> None:
        """``x̃_{k+1} - Ã x̃_k - b̃ u_k = 0`` (the k = 0 rows' right-hand side ``Ã x̃_0`` is set each tick)."""
        n_steps, nx = self.horizon, self.nx
        r = np.arange(n_steps * nx).reshape(n_steps, nx)  # row of (step k, state i)
        lag_rows = np.broadcast_to(r[1:, :, None], (n_steps - 1, nx, nx))
        lag_cols = np.broadcast_to(self.ix[:-1, None, :], (n_steps - 1, nx, nx))
        coupled = np.broadcast_to(
            self.a_scaled != 0.0, (n_steps - 1, nx, nx)
        )  # structural zeros of Ã left out
        row = np.concatenate([r.ravel(), r.ravel(), lag_rows[coupled]])
        col = np.concatenate([self.ix.ravel(), np.repeat(self.iu, nx), lag_cols[coupled]])
        lag = np.broadcast_to(-self.a_scaled, (n_steps - 1, nx, nx))
        val = np.concatenate([np.ones(n_steps * nx), np.tile(-self.b_scaled, n_steps), lag[coupled]])
        dyn = sp.csc_matrix((val, (row, col)), shape=(n_steps * nx, self.n))
        zeros = np.zeros(n_steps * nx)
        rows.add(dyn, zeros, zeros, np.repeat(np.arange(n_steps), nx))

    def _add_command_rows(self, rows: _RowBlocks) -> None:
        """``0 <= u_k <= grip_max`` (the lower bounds rise for a transient tick: :meth:`fill`)."""
        n_steps = self.horizon
        eye_u = sp.csc_matrix((np.ones(n_steps), (np.arange(n_steps), self.iu)), shape=(n_steps, self.n))
        self._command_rows = rows.add(
            eye_u, np.zeros(n_steps), np.full(n_steps, self.settings.grip_max), np.arange(n_steps)
        )
        self._command_floor_set = False

    def _add_rate_rows(self, rows: _RowBlocks, diff: sp.csc_matrix) -> None:
        """``|u_k - u_{k-1}| <= grip_rate_max dt - margin``; row 0 (against the last command) set per tick."""
        s = self.settings
        step = min(s.grip_rate_max * s.dt - s.margin, INFINITY)
        lo = np.full(self.horizon, -step)
        hi = np.full(self.horizon, step)
        lo[0], hi[0] = -INFINITY, INFINITY
        self.row_rate0 = rows.add(diff, lo, hi, np.arange(self.horizon)).start
        self.rate_step = step

    def _add_floor_rows(self, rows: _RowBlocks) -> None:
        """Parallel jaw, contact forces eliminated: ``g_k >= floor_k + margin`` (set each tick)."""
        n_steps = self.horizon
        self.rows_floor = rows.add(
            self.grip_map, np.zeros(n_steps), np.full(n_steps, INFINITY), np.arange(n_steps)
        )
        self._floor_start = self.rows_floor.start

    def _add_cone_rows(self, rows: _RowBlocks) -> None:
        """General contacts: load balance (3 rows a step), inner friction pyramids, pushes ``p >= 0``."""
        s, grasp = self.settings, self.grasp
        n_steps, nc, m = self.horizon, self.nc, s.cone_facets
        directions, inner = pyramid_directions(m)
        bases = grasp.tangent_bases()  # (nc, 2, 3)
        push_sum = (grasp.grip_ratio[:, None] * grasp.normals).sum(axis=0)  # (3,)
        steps = np.arange(n_steps)
        # Balance: Σ_c (σ_c g_k + p_c) n_c + T_c t_c = L_k, one row per step and axis.
        bal = sp.lil_matrix((3 * n_steps, self.n))
        for axis in range(3):
            axis_rows = 3 * steps + axis
            if push_sum[axis] != 0.0:
                bal[axis_rows, :] = self._grip_rows(push_sum[axis])
            for cc in range(nc):
                if grasp.normals[cc, axis] != 0.0:
                    bal[axis_rows, self.ip[:, cc]] = grasp.normals[cc, axis]
                for j in range(2):
                    if bases[cc, j, axis] != 0.0:
                        bal[axis_rows, self.it[:, cc, j]] = bases[cc, j, axis]
        self.rows_balance = rows.add(bal, np.zeros(3 * n_steps), np.zeros(3 * n_steps), np.repeat(steps, 3))
        # Pyramids: d_f · t_c - cos(π/m) μ_c σ_c g_k / s <= -margin, facet f of contact c at step k.
        pyr = sp.lil_matrix((n_steps * nc * m, self.n))
        for cc in range(nc):
            credit = inner * grasp.mu[cc] * grasp.grip_ratio[cc] / s.safety_factor
            for f in range(m):
                facet_rows = (steps * nc + cc) * m + f
                pyr[facet_rows, :] = self._grip_rows(-credit)
                for j in range(2):
                    pyr[facet_rows, self.it[:, cc, j]] = directions[f, j]
        npyr = n_steps * nc * m
        rows.add(pyr, np.full(npyr, -INFINITY), np.full(npyr, -s.margin), np.repeat(steps, nc * m))
        eye_p = sp.csc_matrix(
            (np.ones(n_steps * nc), (np.arange(n_steps * nc), self.ip.ravel())), shape=(n_steps * nc, self.n)
        )
        rows.add(eye_p, np.zeros(n_steps * nc), np.full(n_steps * nc, INFINITY), np.repeat(steps, nc))
        # Least-norm balance correction (3 x 3nc) over (p, t) of one step, used by contact_forces.
        e = np.zeros((3, 3 * nc))
        e[:, :nc] = grasp.normals.T
        for cc in range(nc):
            e[:, nc + 2 * cc : nc + 2 * cc + 2] = bases[cc].T
        self._balance_pinv = np.linalg.pinv(e)
        self.bases = bases

    def _build_prediction(self, a, b, c) -> None:
        """Condensed prediction (user coordinates): grips ``g = Φ x0 + Γ u`` and scaled states from x0, u.

        Γ and the states' map from u are lower block-Toeplitz: entry (k, j) is the Markov parameter
        ``C A^(k-j) B`` (plus D on the diagonal), resp. the impulse ``A^(k-j) B``, for j <= k; the powers are
        formed once, step by step, and the two maps gathered from them.
        """
        n_steps, nx = self.horizon, self.nx
        phi = np.zeros((n_steps, nx))
        states_x0 = np.zeros((n_steps * nx, nx))
        markov = np.zeros(n_steps)  # C A^j B
        impulse = np.zeros((n_steps, nx))  # A^j B
        impulse[0] = b
        power = np.eye(nx)
        for k in range(n_steps):
            markov[k] = c @ power @ b
            power = a @ power  # A^{k+1}
            phi[k] = c @ power
            states_x0[k * nx : (k + 1) * nx] = power / self.scale[:, None]
            if k + 1 < n_steps:
                impulse[k + 1] = a @ impulse[k]
        lag = np.subtract.outer(np.arange(n_steps), np.arange(n_steps))  # (N, N) k - j
        causal = lag >= 0
        gamma = np.where(causal, markov[np.maximum(lag, 0)], 0.0)
        gamma[np.diag_indices(n_steps)] += self.d
        scaled = (impulse / self.scale)[np.maximum(lag, 0)]  # (N, N, nx): [k, j] = A^(k-j) B / scale
        states_u = np.where(causal[:, :, None], scaled, 0.0).transpose(0, 2, 1).reshape(n_steps * nx, n_steps)
        self.phi, self.gamma = phi, gamma
        self._states_from_x0, self._states_from_u = states_x0, states_u

    def _build_cold_start(self, diff: sp.csc_matrix) -> None:
        """The cost's minimiser over the commands with every inequality row ignored, linear in the data.

        ``u = M (r - Φ x0) + m u_prev``, M and m from the pseudo-inverse of the stacked least-squares form
        [sqrt(w_track) Γ; sqrt(w_rate) D; sqrt(w_command) I] (conditioned like Γ, not like its square). It
        is the plan itself when no constraint binds, and a cold solve starts there.
        """
        s, n_steps = self.settings, self.horizon
        stack = np.vstack(
            [
                np.sqrt(s.w_track) * self.gamma,
                np.sqrt(s.w_rate) * diff[:, :n_steps].toarray(),
                np.sqrt(s.w_command) * np.eye(n_steps),
            ]
        )
        stack_pinv = _cached_pinv(stack.tobytes(), stack.shape)
        self._free_from_reference = np.sqrt(s.w_track) * stack_pinv[:, :n_steps]
        self._free_from_x0 = -self._free_from_reference @ self.phi
        self._free_from_last = np.sqrt(s.w_rate) * stack_pinv[:, n_steps]
        self._cold = np.zeros(self.n)
        self._ramp_steps = np.arange(1, n_steps + 1) * min(self.rate_step, INFINITY / n_steps)

    def _build_fill_views(self) -> None:
        """Views into q for the in-place fill, x0 -> Ã x̃0, and the parallel jaw's force split as floats."""
        n_steps, nx, grasp = self.horizon, self.nx, self.grasp
        self._q_u = self.q[:n_steps]
        self._q_x = self.q[n_steps : n_steps * (1 + nx)].reshape(n_steps, nx)
        self._a_x0 = self.a_scaled @ np.diag(1.0 / self.scale)
        self._x_slice = slice(n_steps, n_steps * (1 + nx))
        if self.eliminate:
            self._jaw_share = grasp.mu / grasp.mu.sum()
            self._jaw_share_floats = tuple(float(v) for v in self._jaw_share)
            self._jaw_normals = tuple(tuple(float(v) for v in n) for n in grasp.normals)
        self._normals_row = grasp.normals[None]  # (1, n_contacts, 3)

    # -- each tick -----------------------------------------------------------------------------------------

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


class DenseJawQP:
    """The parallel jaw's QP condensed to the commands alone, dense, for an active-set solver (DAQP).

    ``min ½ uᵀHu + fᵀu`` subject to ``lower <= [u; D u; Γ u] <= upper``: the first N rows are the command
    bounds (simple bounds), then the rate rows (``D``: first differences, row 0 ``u_0`` against the last
    command), then the floor rows (``Γ u >= floor + margin - Φ x0``). The same problem as :class:`GripQP`'s
    eliminated form, with the states substituted by the prediction ``g = Φ x0 + Γ u``; H and the rows are
    fixed, f and the bounds are rewritten in place by :meth:`fill`.

    Args:
        qp: the sparse QP of the same settings (eliminated parallel-jaw form), whose Φ and Γ are used.
    """

    def __init__(self, qp: GripQP):
        if not qp.eliminate:
            raise ValueError("qp: the dense form needs the parallel jaw with contact forces eliminated")
        s, n_steps = qp.settings, qp.horizon
        diff = np.eye(n_steps) - np.eye(n_steps, k=-1)
        self.phi, self.gamma, self.horizon = qp.phi, qp.gamma, n_steps
        self.H = 2.0 * (
            s.w_track * qp.gamma.T @ qp.gamma + s.w_rate * diff.T @ diff + s.w_command * np.eye(n_steps)
        )
        self.A = np.ascontiguousarray(np.vstack([diff, qp.gamma]))  # (2N, N): rate rows, floor rows
        self.f = np.zeros(n_steps)
        step = qp.rate_step
        self.upper = np.concatenate(
            [np.full(n_steps, s.grip_max), np.full(n_steps, step), np.full(n_steps, INFINITY)]
        )
        self.lower = np.concatenate([np.zeros(n_steps), np.full(n_steps, -step), np.zeros(n_steps)])
        self.upper[n_steps], self.lower[n_steps] = INFINITY, -INFINITY
        self._track = 2.0 * s.w_track * qp.gamma.T  # f = 2 w_track Γᵀ (Φ x0 - r) - 2 w_rate u_prev e_0
        self._rate0 = 2.0 * s.w_rate
        self._step, self._margin = step, s.margin
        self._commands = self.lower[:n_steps]
        self._rate0_row = n_steps
        self._floors = self.lower[2 * n_steps :]

    def fill(
        self,
        reference: np.ndarray,
        x0: np.ndarray,
        u_prev: float,
        rate_from_last: bool,
        floor: np.ndarray,
        command_floor: np.ndarray | None = None,
    ) -> None:
        """Rewrite f and the bounds in place for one tick (arguments as :meth:`GripQP.fill`)."""
        free = self.phi @ x0  # (N,) the grips with every command 0
        np.dot(self._track, free - reference, out=self.f)
        self.f[0] -= self._rate0 * u_prev
        if command_floor is None:
            self._commands[:] = 0.0
        else:
            self._commands[:] = command_floor
        row = self._rate0_row
        if rate_from_last:
            self.lower[row] = u_prev - self._step
            self.upper[row] = u_prev + self._step
            if command_floor is not None:
                self.upper[row] = max(u_prev + self._step, float(command_floor[0]))
        else:
            self.lower[row], self.upper[row] = -INFINITY, INFINITY
        np.subtract(floor + self._margin, free, out=self._floors)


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


class _RowBlocks:
    """Constraint rows collected block by block; each block is step-major (see the module docstring)."""

    def __init__(self):
        self._blocks: list[sp.csc_matrix] = []
        self._lower: list[np.ndarray] = []
        self._upper: list[np.ndarray] = []
        self._steps: list[np.ndarray] = []
        self._count = 0

    def add(self, matrix, lower, upper, steps) -> slice:
        """Append rows ``lower <= matrix z <= upper`` of the given steps; returns their slice of A's rows.

        Raises:
            ValueError: if ``lower``, ``upper`` or ``steps`` does not have one entry per row of ``matrix`` (a
                short step list would give the solver a warm start of the wrong length, which it accepts).
        """
        block = sp.csc_matrix(matrix)
        lower, upper, steps = np.asarray(lower, float), np.asarray(upper, float), np.asarray(steps)
        for name, values in (("lower", lower), ("upper", upper), ("steps", steps)):
            if values.shape != (block.shape[0],):
                raise ValueError(
                    f"constraint block: {name} has shape {values.shape}, expected ({block.shape[0]},)"
                )
        self._blocks.append(block)
        self._lower.append(lower)
        self._upper.append(upper)
        self._steps.append(steps)
        rows = slice(self._count, self._count + block.shape[0])
        self._count = rows.stop
        return rows

    def stack(self) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray, np.ndarray]:
        """A (m, n), l (m,), u (m,) and the step of each row (m,)."""
        a = sp.vstack(self._blocks, format="csc")
        a.sort_indices()
        return a, np.concatenate(self._lower), np.concatenate(self._upper), np.concatenate(self._steps)


@functools.lru_cache(maxsize=8)
def _cached_pinv(data: bytes, shape: tuple[int, int]) -> np.ndarray:
    """``np.linalg.pinv`` of the float matrix of ``shape`` stored in ``data`` (C order), read-only, cached.

    The cold start's stacked least-squares form depends only on the actuator model, the horizon and the
    weights, so every controller a process builds for the same settings (a campaign's runs) shares it: its
    SVD (about 1 ms alone, tens of ms when BLAS threads compete for the cores) runs once. Keyed on the
    matrix's bytes, the result is the very array ``pinv`` returns for it.
    """
    result = np.linalg.pinv(np.frombuffer(data, dtype=float).reshape(shape))
    result.setflags(write=False)
    return result


def _difference_rows(n_steps: int, n: int, iu: np.ndarray) -> sp.csc_matrix:
    """(N, n) first differences of the commands: row k is ``u_k - u_{k-1}`` (row 0: ``u_0`` alone)."""
    rows = np.concatenate([np.arange(n_steps), np.arange(1, n_steps)])
    cols = np.concatenate([iu, iu[:-1]])
    vals = np.concatenate([np.ones(n_steps), -np.ones(n_steps - 1)])
    return sp.csc_matrix((vals, (rows, cols)), shape=(n_steps, n))
