"""GripMPC: a grip-force tracking MPC on OSQP that never plans a slip.

Each tick, :meth:`GripMPC.solve` follows a grip reference (the forecaster's horizon) as closely as the
actuator allows while every contact force of the plan stays inside its friction cone scaled by the safety
factor. The sparse QP (:mod:`gripmpc.control.qp`) and the OSQP workspace are built once in ``__init__``;
each tick rewrites q, l, u in place, calls ``update`` and warm-starts from the previous solution shifted
by one step (states re-simulated from the new initial state). Without one (the first tick, or after a
saturated or fallback tick) it starts from the unconstrained optimum of the tracking cost
(:meth:`GripQP.cold_primal`): exact when no constraint binds, which a start from zero is not.

With ``solver='daqp'`` (parallel jaw only; what the default ``'auto'`` picks for it) the same QP is
condensed to the N commands (:class:`~gripmpc.control.qp.DenseJawQP`: states substituted by
``g = Φ x0 + Γ u``) and solved by DAQP, a
dual active-set method, from the previous tick's active set. Its plans are exact (no ADMM tolerance), and a
change of the active set costs a few rank-one updates instead of hundreds of ADMM iterations: on the
closed loops of ``benchmarks/bench_mpc.py`` it is several times faster than OSQP at the median and far
faster at the p99, where OSQP needs 150-300 iterations once a rate limit starts or stops binding.

The tracked reference is ``max(reference, floor + CUSHION)``: where the reference asks for less than the
no-slip floor, the plan is not pushed against its own safety constraint. (Pushed, OSQP needs thousands of
iterations once many consecutive floor rows are active with a slow actuator or fast sampling: the active
rows are then nearly dependent. The plans are the same to within CUSHION = 2 mN.)

Safety rules:

- ``optimal``: the plan meets the bounds, rate limits and cones (verified after the solve, to 1e-6 N,
  with the grip recomputed from the commands by the actuator model). Constraints are tightened by
  ``margin`` (1 mN); should OSQP's residual still cross a limit, one 100x tighter re-solve is tried first.
- ``saturated``, load too heavy (the floor exceeds what ``grip_max`` holds at rest): command ``grip_max``
  over the whole horizon.
- ``saturated``, too fast (the floor is reachable at rest but not in time, e.g. a load appears while the
  gripper is open): the rate-limited rise falls short at some steps. The commands are then never below
  the grip that holds the floor at rest (the first may jump over the rate limit to it: safety first),
  the plan rises as fast as the actuator allows and holds the floor afterwards; no jump to grip_max.
  In both cases the plan reports the grip the actuator will really apply and the contact forces the load
  needs, outside the cones where they are: the plan does not lie.
- ``fallback``: NaN/inf inputs, solver failure, non-finite or unverifiable output: command
  ``max(last command, no-slip floor of the last valid load)`` (at most grip_max); a finite load that comes
  with a non-finite reference or state is valid, and counts if it needs more than the last one. The next
  valid tick recovers.

Limits: the cones are enforced at the samples (the end of each period); the continuous-time grip between
samples is not constrained. The load is a force; a load torque is not modelled.
"""

import dataclasses as dc
import logging
import math
import time

import numpy as np
import osqp

from gripmpc.control.actuator import (
    actuator_observer_gain,
    as_discrete_actuator,
    dc_gain,
    grip_actuator,
    state_from_grip,
    steady_state,
)
from gripmpc.control.grasp import Contact, GraspContacts, no_slip_floor, parallel_jaw
from gripmpc.control.qp import DenseJawQP, GripQP, QpSettings

__all__ = ["GripMPCConfig", "GripPlan", "GripMPC", "validate_mpc_config"]

_log = logging.getLogger(__name__)

_VERIFY_TOL = 1e-6  # [N] the promised constraint accuracy of an 'optimal' plan
CUSHION = 0.002  # [N] the tracked reference is max(reference, floor + CUSHION) (see the module docstring)
_SOLVED = osqp.SolverStatus.OSQP_SOLVED
_SOLVED_INACCURATE = osqp.SolverStatus.OSQP_SOLVED_INACCURATE
_INFEASIBLE = (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE, osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE)
_DAQP_INFEASIBLE = -1  # DAQP's exit flag for a primal infeasible QP (> 0: solved)


@dc.dataclass
class GripMPCConfig:
    """Settings of the grip MPC. Builtins and nested dataclasses only (YAML via ``yaml_load_typed``).

    Validated by ``GripMPC.__init__`` (``ValueError`` naming the field).
    """

    dt: float = 1.0 / 120.0  # controller period [s], > 0
    horizon: int = 70  # N, prediction steps (70 at 120 Hz = the forecaster's 583 ms)
    mu: float = 0.5  # pad friction coefficient [-], > 0 (contacts without their own mu)
    safety_factor: float = 1.3  # s >= 1: every contact keeps ||f_t|| <= mu f_n / s
    grip_max: float = 40.0  # largest grip command [N], > 0
    grip_rate_max: float = 300.0  # largest command change per second [N/s], > 0 (inf: none)
    cone_facets: int = 8  # facets of the inner friction pyramids (general contact form) [-], >= 3
    w_track: float = 1.0  # weight on (grip - reference)² per step [1/N²], > 0
    w_rate: float = 0.05  # weight on (command_k - command_{k-1})² [1/N²], >= 0
    w_command: float = 0.0  # weight on command² [1/N²], >= 0
    w_contact: float = 1e-4  # regularisation on structural pushes and friction forces² (general form) [1/N²]
    actuator_bandwidth_hz: float = 30.0  # natural frequency of the default second-order actuator lag [Hz]
    actuator_damping: float = 0.7  # damping ratio of the default actuator lag [-]
    jaw_width: float = 0.04  # pad separation of the default parallel jaw [m] (contacts at y = ±w/2 in G)
    contacts: list[Contact] = dc.field(default_factory=list)  # contact layout in G; empty = parallel jaw
    formulation: str = "auto"  # 'auto': parallel jaws with contact forces eliminated; 'general': n contacts
    eps: float = 1e-5  # OSQP eps_abs = eps_rel [-] (absolute part in N)
    max_iter: int = 4000  # OSQP iteration limit per tick [-]
    rho: float = 0.3  # OSQP's initial ADMM step size [-], > 0 (warm-started ticks converge by the first
    # termination check, 25 iterations, where OSQP's default 0.1 needs 50 on about 45 % of the ticks)
    margin: float = 1e-3  # constraint tightening [N] so that OSQP's residuals stay inside the true limits
    polish: bool = False  # OSQP solution polishing (active-set refinement; exact but about 100 µs a tick)
    # 'auto': DAQP where it applies (the parallel jaw with contact forces eliminated), else OSQP; 'osqp':
    # sparse ADMM, any contact layout; 'daqp': dense dual active set, exact, the parallel jaw's eliminated
    # form only (the condensed QP over the N commands; benchmarks/bench_mpc.py compares them).
    solver: str = "auto"


@dc.dataclass(frozen=True)
class GripPlan:
    """One tick's plan over the horizon (step k ends at time (k+1) dt from now).

    Attributes:
        command: (N,) grip commands [N]; apply ``command[0]`` now.
        grip: (N,) applied grip [N] at the end of each period, predicted by the actuator model.
        contact_forces: (N, n_contacts, 3) forces [N] the contacts apply to the object, in G.
        no_slip_floor: (N,) minimum no-slip grip [N] for the load forecast (safety factor included).
        status: 'optimal', 'saturated', 'fallback', or 'open' (:meth:`GripMPC.open_plan`: no QP was solved).
        reason: why the plan is saturated or a fallback ('' when optimal).
        solve_time_s: wall time of :meth:`GripMPC.solve` [s].
        iterations: OSQP iterations (0 when OSQP did not run).
    """

    command: np.ndarray
    grip: np.ndarray
    contact_forces: np.ndarray
    no_slip_floor: np.ndarray
    status: str
    reason: str
    solve_time_s: float
    iterations: int = 0


@dc.dataclass(slots=True)
class _Tick:
    """What one tick's steps hand on: the resolved state and last command, and the tick's bounds."""

    state: np.ndarray  # (nx,) actuator state now
    last_command: float | None  # [N] as given (finite), or None
    u_prev: float  # [N] the rate penalty's (and, with last_ok, the rate limit's) previous command
    last_ok: bool  # whether command[0] is rate-limited against u_prev
    ramp: np.ndarray | None = None  # (N,) the fastest admissible rise [N]
    transient: bool = False  # the ramp falls short of the floor somewhere: the plan is 'saturated'
    command_floor: np.ndarray | None = None  # (N,) lower bounds on the commands [N] (transient), else None
    lowest: float | np.ndarray = 0.0  # [N] lower bound(s) the commands are clipped to
    qp_floor: np.ndarray | None = None  # (N,) the floor rows' bound [N] (relaxed where the ramp falls short)
    reason: str = ""  # why the plan is saturated ('' when optimal)


class GripMPC:
    """Grip-force tracking MPC with friction-cone no-slip constraints (OSQP, built once, warm-started).

    Args:
        config: settings; None = ``GripMPCConfig()``.
        actuator: optional SISO python-control model (command [N] -> grip [N]); continuous (discretised by
            ZOH at ``config.dt``) or discrete with period ``config.dt``. None = :func:`grip_actuator` from
            ``config.actuator_bandwidth_hz`` and ``config.actuator_damping``.

    Raises:
        ValueError: naming the config field or ``actuator`` when invalid.
    """

    def __init__(self, config: GripMPCConfig | None = None, actuator=None):
        self.config = config = config if config is not None else GripMPCConfig()
        validate_mpc_config(config)
        if actuator is None:
            self.actuator = grip_actuator(config.dt, config.actuator_bandwidth_hz, config.actuator_damping)
        else:
            self.actuator = as_discrete_actuator(actuator, config.dt, name="actuator")
        a = np.asarray(self.actuator.A, float)
        b = np.asarray(self.actuator.B, float)[:, 0]
        c = np.asarray(self.actuator.C, float)[0]
        d = float(np.asarray(self.actuator.D, float)[0, 0])
        self._a, self._b, self._c, self._d = a, b, c, d
        if config.contacts:
            self.grasp = GraspContacts.from_contacts(config.contacts, config.mu, name="contacts")
        else:
            self.grasp = parallel_jaw(config.jaw_width, config.mu)
        eliminate = config.formulation == "auto" and self.grasp.is_parallel_jaw
        self.solver = ("daqp" if eliminate else "osqp") if config.solver == "auto" else config.solver
        """The QP solver in use, 'osqp' or 'daqp' (``config.solver`` with 'auto' resolved)."""
        if self.solver == "daqp" and not eliminate:
            raise ValueError(
                "GripMPCConfig.solver: 'daqp' needs the parallel jaw's eliminated form (formulation 'auto' "
                f"and a parallel jaw), got {config.formulation!r} and {self.grasp.count} contacts"
            )
        self._eliminated = eliminate
        self._jaw_normal = tuple(float(v) for v in self.grasp.normals[0])
        self._jaw_normal_row = self.grasp.normals[0]
        self._jaw_floor_gain = config.safety_factor / float(self.grasp.mu.sum())
        self._floor_facets = None if eliminate else config.cone_facets
        settings = QpSettings(
            horizon=config.horizon,
            dt=config.dt,
            grip_max=config.grip_max,
            grip_rate_max=config.grip_rate_max,
            safety_factor=config.safety_factor,
            cone_facets=config.cone_facets,
            w_track=config.w_track,
            w_rate=config.w_rate,
            w_command=config.w_command,
            w_contact=config.w_contact,
            margin=config.margin,
            eliminate_contacts=eliminate,
        )
        self._qp = qp = GripQP(a, b, c, d, self.grasp, settings)
        self._setup_osqp(qp, config)
        self._dense = self._daqp = None
        if self.solver == "daqp":
            self._setup_daqp(qp, config)
        try:
            self._dc_gain = dc_gain(self.actuator)
        except ValueError:  # an integrating actuator: any grip is reachable in steady state
            self._dc_gain = math.inf
        self._warm_x: np.ndarray | None = None
        self._warm_y: np.ndarray | None = None
        self._floor_cache: dict[bytes, float] = {}
        self._last_valid_floor = 0.0  # [N] floor of the last valid load (fallback)
        self._last_valid_load = np.zeros(3)  # [N] in G, (3,) held or (N, 3)
        self._last_command = 0.0  # [N] command[0] of the last plan returned
        self._last_state = np.zeros(qp.nx)  # actuator state of the last valid tick

    def _setup_osqp(self, qp: GripQP, config: GripMPCConfig) -> None:
        """The OSQP workspace of the sparse QP (also the tighter re-solve of an 'osqp' plan)."""
        self._solver = osqp.OSQP()
        self._solver.setup(
            qp.P,
            qp.q,
            qp.A,
            qp.l,
            qp.u,
            warm_starting=True,
            polishing=config.polish,
            eps_abs=config.eps,
            eps_rel=config.eps,
            eps_prim_inf=1e-6,
            eps_dual_inf=1e-6,
            max_iter=config.max_iter,
            rho=config.rho,
            verbose=False,
        )
        # osqp-python's OSQP wraps an extension solver; calling it directly skips per-call copies (about 30 µs
        # a tick). Only if this osqp version lacks it, the public API is used.
        ext = getattr(self._solver, "_solver", None)
        needed = ("update_data_vec", "warm_start", "solve", "info", "solution")
        self._ext = ext if ext is not None and all(hasattr(ext, name) for name in needed) else None
        self._zeros_y = np.zeros(qp.m)

    def _setup_daqp(self, qp: GripQP, config: GripMPCConfig) -> None:
        """DAQP's workspace of the dense condensed QP: H and rows set up once, bounds updated per tick."""
        import daqp

        self._dense = dense = DenseJawQP(qp)
        self._daqp = daqp.Model()
        self._daqp.setup(dense.H, dense.f, dense.A, dense.upper, dense.lower)
        self._daqp.settings = {"iter_limit": config.max_iter}
        self._daqp_cold = np.zeros(dense.upper.size, dtype=np.int32)  # sense: no constraint active

    # ------------------------------------------------------------------------------------------------------
    # Helpers for users and for the Drake wrapper.

    @property
    def horizon(self) -> int:
        """N, the number of steps in a plan."""
        return self.config.horizon

    @property
    def contact_forms_eliminated(self) -> bool:
        """True when the parallel jaw's contact forces are eliminated analytically (the small QP)."""
        return self._eliminated

    def steady_state(self, command: float) -> np.ndarray:
        """Actuator state (nx,) at rest under a constant ``command`` [N]."""
        return steady_state(self.actuator, command)

    def state_from_grip(self, grip: float) -> np.ndarray:
        """Actuator state (nx,) at rest with measured applied grip ``grip`` [N]."""
        return state_from_grip(self.actuator, grip)

    def observer_gain(self, process_noise: float = 1.0, measurement_noise: float = 0.01) -> np.ndarray:
        """Steady-state Kalman gain L (nx,) (``control.dlqe``) for estimating the actuator state.

        Use: ``x̂ ← A x̂ + B u + L (y_measured - C x̂ - D u)`` once per period, with ``A, B, C, D`` from
        ``self.actuator``. See :func:`gripmpc.control.actuator.actuator_observer_gain`.
        """
        return actuator_observer_gain(self.actuator, process_noise, measurement_noise)

    def no_slip_floor(self, load: np.ndarray) -> np.ndarray:
        """(N,) or () minimum no-slip grip [N] (safety factor included) for load rows (N, 3) or (3,) in G."""
        load = np.asarray(load, float)
        if load.ndim == 1:
            return np.asarray(self._floor_rows(load[None, :])[0])
        return self._floor_rows(load)

    # ------------------------------------------------------------------------------------------------------

    def solve(self, reference, load, state=None, *, last_command: float | None = None) -> GripPlan:
        """Plan the grip commands for the next ``horizon`` periods.

        Each tick: check the inputs, find the no-slip floor of the load, the tick's bounds (too heavy, too
        fast), then update and solve the QP (OSQP or DAQP), verify the plan against the true limits, and fall
        back where any step fails.

        Args:
            reference: (N,) grip-force reference [N]; ``reference[k]`` is the wanted grip at time (k+1) dt.
            load: (N, 3) load forecast or (3,) the latest measured load [N] in G (held over the horizon):
                the force the giver's contacts must supply to the object.
            state: (nx,) actuator state in ``self.actuator``'s coordinates, or None: the steady state at
                ``last_command`` (or at zero grip when that is None too).
            last_command: the command applied over the last period [N] (rate limit and fallback); None =
                no rate limit on ``command[0]``, and the rate penalty refers to the previous plan's command.

        Returns:
            The plan; never NaN, never below the no-slip floor unless ``status == 'saturated'``.

        Raises:
            ValueError: naming ``reference``, ``load``, ``state`` or ``last_command`` (wrong shape or type).
        """
        start = time.perf_counter()
        reference, load, state, last_command = self._checked_inputs(reference, load, state, last_command)
        if not _finite_inputs(reference, load, state, last_command):
            self._keep_heavier_load(load)
            return self._fallback("non-finite input (NaN or inf)", last_command, state, start)
        floor, floor_value = self._floor_of(load)
        tick = self._begin_tick(load, floor_value, state, last_command)
        state = tick.state
        if not floor_value + self.config.margin <= self.config.grip_max * self._dc_gain:  # also infinite
            return self._saturated(self._why_too_heavy(floor), load, floor, state, start)
        self._bound_tick(tick, floor, floor_value, load)
        if tick.transient and not self._eliminated:  # the general form has no floor row to relax
            return self._saturated(tick.reason, load, floor, state, start, command=tick.ramp)
        tracked = np.maximum(reference, (floor_value if load.ndim == 1 else floor) + CUSHION)
        if self._daqp is not None:
            return self._plan_daqp(tracked, load, floor, tick, start)
        return self._plan_osqp(tracked, load, floor, tick, start)

    def open_plan(self, state) -> GripPlan:
        """The plan of a gripper that opens: command 0 over the horizon and no load to hold, with the actuator
        model's grip from ``state``. Nothing is left to optimise, so no QP is solved (a controller that has
        let go calls this instead of :meth:`solve`); a later fallback holds 0 N of no load.

        Args:
            state: (nx,) finite actuator state in ``self.actuator``'s coordinates.

        Raises:
            ValueError: naming ``state`` (wrong shape, or not finite).
        """
        start = time.perf_counter()
        state = _as_array("state", state, (self._qp.nx,))
        if not np.isfinite(state).all():
            raise ValueError("state: expected finite values")
        command = np.zeros(self.config.horizon)
        self._begin_tick(np.zeros(3), 0.0, state, 0.0)
        self._last_command = 0.0
        self._warm_x = self._warm_y = None
        grip = self._qp.predict_grip(state, command)
        return GripPlan(
            command=command,
            grip=grip,
            contact_forces=self._qp.contact_forces(grip, np.zeros(3), None),
            no_slip_floor=np.zeros(self.config.horizon),
            status="open",
            reason="open: no load to hold",
            solve_time_s=time.perf_counter() - start,
        )

    # -- the steps of a tick ---------------------------------------------------------------------------------

    def _checked_inputs(self, reference, load, state, last_command):
        """The inputs as float arrays of the documented shapes (ValueError naming the argument)."""
        reference = _as_array("reference", reference, (self.config.horizon,))
        load = _as_array("load", load, ((3,), (self.config.horizon, 3)))
        if state is not None:
            state = _as_array("state", state, (self._qp.nx,))
        if last_command is not None:
            if isinstance(last_command, bool) or not isinstance(last_command, int | float | np.floating):
                raise ValueError(
                    f"last_command: expected a number [N] or None, got {type(last_command).__name__}"
                )
            last_command = float(last_command)
        return reference, load, state, last_command

    def _floor_of(self, load: np.ndarray) -> tuple[np.ndarray, float]:
        """(N,) no-slip floor [N] of the load and its largest value; a held (3,) load is one constant."""
        if load.ndim == 1:
            floor_value = self._held_floor(load)
            return np.full(self.config.horizon, floor_value), floor_value
        if self._floor_facets is None:  # parallel jaw, rows known finite: no_slip_floor's formula, unchecked
            n = self._jaw_normal_row
            tangential = load - (load @ n)[:, None] * n[None, :]
            floor = self._jaw_floor_gain * np.sqrt(np.einsum("ij,ij->i", tangential, tangential))
        else:
            floor = self._floor_rows(load)  # (N,)
        return floor, float(floor.max())

    def _begin_tick(self, load, floor_value: float, state, last_command) -> "_Tick":
        """Remember this valid tick's load, floor and state (for a later fallback); resolve the defaults."""
        last_ok = last_command is not None
        self._last_valid_floor = floor_value if math.isfinite(floor_value) else self.config.grip_max
        self._last_valid_load = load
        if state is None:
            state = self.steady_state(last_command if last_ok else 0.0)
        self._last_state = state
        u_prev = last_command if last_ok else self._last_command
        return _Tick(state=state, last_command=last_command, u_prev=u_prev, last_ok=last_ok)

    def _keep_heavier_load(self, load: np.ndarray) -> None:
        """On a tick that falls back for a non-finite reference, state or last command: if its load is finite
        and needs a higher floor than the last valid load's, it becomes the last valid load (the fallback
        then holds what this load needs; a lighter one leaves the heavier floor in place)."""
        if not math.isfinite(float(load.ravel() @ load.ravel())):
            return
        _, floor_value = self._floor_of(load)
        floor_value = floor_value if math.isfinite(floor_value) else self.config.grip_max
        if floor_value > self._last_valid_floor:
            self._last_valid_floor, self._last_valid_load = floor_value, load

    def _bound_tick(self, tick: "_Tick", floor: np.ndarray, floor_value: float, load: np.ndarray) -> None:
        """Too fast? The fastest admissible rise (rate limit, then grip_max) may not reach the floor in time.

        The plan then has to rise at that limit there: the QP keeps those steps at least at the ramp's grip (a
        plan that exists), holds the true floor at all other steps, and reports 'saturated'.
        """
        qp, margin = self._qp, self.config.margin
        tick.ramp = qp.ramp_command(tick.u_prev, tick.last_ok)
        ramp_grip = qp.predict_grip(tick.state, tick.ramp)
        if load.ndim == 1:  # a constant floor: one reduction instead of a comparison and a reduction
            tick.transient = floor_value + margin > float(ramp_grip.min())
        else:
            tick.transient = bool((floor + margin > ramp_grip).any())
        tick.qp_floor = floor
        if not tick.transient:
            return
        # Never command less than what holds the floor at rest: the first command may jump up to it, over the
        # rate limit (safety first), then the ramp continues at the rate limit.
        tick.command_floor = np.minimum(floor / self._dc_gain, self.config.grip_max)
        tick.lowest = tick.command_floor
        tick.ramp = np.maximum(tick.ramp, tick.command_floor)
        ramp_grip = qp.predict_grip(tick.state, tick.ramp)
        short = floor + margin > ramp_grip
        tick.reason = self._why_too_fast(short)
        # At the steps still unreachable the bound sits 2 % below the ramp's grip (binding exactly on the ramp
        # would make the active set as ill-conditioned as the actuator's inverse); the tracked reference still
        # asks for the true floor there, so the plan rises as fast as it can.
        tick.qp_floor = np.where(short, 0.98 * ramp_grip - margin, floor)

    def _plan_osqp(self, tracked, load, floor, tick: "_Tick", start: float) -> GripPlan:
        """Update the sparse QP, solve it warm-started, verify (one tighter re-solve), or fall back."""
        qp, state = self._qp, tick.state
        qp.fill(tracked, load, state, tick.u_prev, tick.last_ok, tick.qp_floor, tick.command_floor)
        if self._warm_x is not None:
            warm_x, warm_y = qp.warm_primal(self._warm_x, state), self._warm_y
        else:
            warm_x, warm_y = qp.cold_primal(tracked, state, tick.u_prev, tick.lowest), self._zeros_y
        info, solution = self._osqp_solve(warm_x, warm_y)
        status, iterations = info.status_val, int(info.iter)
        if status in _INFEASIBLE:  # not expected (the ramp is a feasible plan); guard: rise at the ramp
            why = f"OSQP reports the QP infeasible ({info.status!r}); rising at the rate limit"
            return self._saturated(why, load, floor, state, start, iterations, command=tick.ramp)
        # 'solved inaccurate' (OSQP stopped at max_iter close to the tolerance) is used only if the plan then
        # passes the same verification against the true limits; its reason says so.
        x = solution.x if status in (_SOLVED, _SOLVED_INACCURATE) else None
        if status == _SOLVED_INACCURATE:
            tick.reason = (
                tick.reason + "; " if tick.reason else ""
            ) + "OSQP solved inaccurate (plan verified)"
        if x is None or not math.isfinite(float(x @ x)):
            self._warm_x = self._warm_y = None
            return self._fallback(f"OSQP status {info.status!r}", tick.last_command, state, start, iterations)
        command, grip, forces, problem = self._checked_plan(x, load, tick)
        if problem:  # rare: OSQP's residual crossed the margin. Refine once at 100x tighter tolerance.
            refined = self._osqp_refine(solution)
            iterations += int(refined.info.iter)
            if refined.info.status_val == _SOLVED and math.isfinite(float(refined.x @ refined.x)):
                solution = refined
                command, grip, forces, problem = self._checked_plan(refined.x, load, tick)
        if problem:
            self._warm_x = self._warm_y = None
            return self._rejected(problem, tick, start, iterations)
        self._warm_x = solution.x[qp.col_shift]
        self._warm_y = solution.y[qp.row_shift]
        return self._accepted(command, grip, forces, floor, tick, start, iterations)

    def _osqp_solve(self, warm_x: np.ndarray, warm_y: np.ndarray):
        """Push q, l, u and the warm start into OSQP and solve; returns (info, solution)."""
        qp = self._qp
        if self._ext is not None:  # the extension object: no argument copies, no result namespace
            ext = self._ext
            ext.update_data_vec(q=qp.q, l=qp.l, u=qp.u)
            ext.warm_start(warm_x, warm_y)
            ext.solve()
            return ext.info, ext.solution
        solver = self._solver
        solver.update(q=qp.q, l=qp.l, u=qp.u)
        solver.warm_start(x=warm_x, y=warm_y)
        solution = solver.solve(raise_error=False)
        return solution.info, solution

    def _osqp_refine(self, solution):
        """One re-solve at 100x tighter tolerance, warm-started from ``solution``; tolerance then restored."""
        solver, eps = self._solver, self.config.eps
        solver.update_settings(eps_abs=eps * 1e-2, eps_rel=eps * 1e-2)
        solver.warm_start(x=solution.x, y=solution.y)
        refined = solver.solve(raise_error=False)
        solver.update_settings(eps_abs=eps, eps_rel=eps)
        return refined

    def _plan_daqp(self, tracked, load, floor, tick: "_Tick", start: float) -> GripPlan:
        """Update the dense QP, solve from the last active set (cold once on failure), verify or fall back."""
        dense, model = self._dense, self._daqp
        dense.fill(tracked, tick.state, tick.u_prev, tick.last_ok, tick.qp_floor, tick.command_floor)
        model.update(f=dense.f, bupper=dense.upper, blower=dense.lower)
        x, _, flag, info = model.solve()
        iterations = int(info["iterations"])
        if flag < 1 and flag != _DAQP_INFEASIBLE:  # e.g. cycling from the old active set: once more, cold
            model.update(f=dense.f, bupper=dense.upper, blower=dense.lower, sense=self._daqp_cold)
            x, _, flag, info = model.solve()
            iterations += int(info["iterations"])
        if flag == _DAQP_INFEASIBLE:  # not expected (the ramp is a feasible plan); guard: rise at the ramp
            why = "DAQP reports the QP infeasible; rising at the rate limit"
            return self._saturated(why, load, floor, tick.state, start, iterations, command=tick.ramp)
        if flag < 1 or not math.isfinite(float(x @ x)):
            return self._fallback(f"DAQP exit flag {flag}", tick.last_command, tick.state, start, iterations)
        command, grip, forces, problem = self._checked_plan(x, load, tick)
        if problem:
            return self._rejected(problem, tick, start, iterations)
        return self._accepted(command, grip, forces, floor, tick, start, iterations)

    def _checked_plan(self, x: np.ndarray, load, tick: "_Tick"):
        """Commands of a solution (clipped into their bounds), the actuator's grip, forces, verification."""
        command = np.minimum(np.maximum(x[: self.config.horizon], tick.lowest), self.config.grip_max)
        grip = self._qp.predict_grip(tick.state, command)
        forces = self._qp.contact_forces(grip, load, x)
        rate_reference = tick.u_prev if tick.last_ok and not tick.transient else None  # a transient may jump
        return command, grip, forces, self._verify(command, grip, forces, load, tick.qp_floor, rate_reference)

    def _accepted(
        self, command, grip, forces, floor, tick: "_Tick", start: float, iterations: int
    ) -> GripPlan:
        self._last_command = float(command[0])
        return GripPlan(
            command=command,
            grip=grip,
            contact_forces=forces,
            no_slip_floor=floor,
            status="saturated" if tick.transient else "optimal",
            reason=tick.reason,
            solve_time_s=time.perf_counter() - start,
            iterations=iterations,
        )

    def _rejected(self, problem: str, tick: "_Tick", start: float, iterations: int) -> GripPlan:
        _log.warning("GripMPC: plan rejected by verification: %s", problem)
        why = f"plan failed verification: {problem}"
        return self._fallback(why, tick.last_command, tick.state, start, iterations)

    def _why_too_heavy(self, floor) -> str:
        k = int(np.argmax(np.where(np.isnan(floor), np.inf, floor)))
        if not math.isfinite(floor[k]):
            return "no-slip floor is infinite: the contacts cannot balance this load"
        return (
            f"load too heavy: no-slip floor {floor[k]:.3f} N at step {k} exceeds the "
            f"{self.config.grip_max * self._dc_gain:.3f} N that grip_max {self.config.grip_max} N holds"
        )

    @staticmethod
    def _why_too_fast(short) -> str:
        steps = np.flatnonzero(short)
        if steps.size == 0:
            return (
                "no-slip floor unreachable in time at the rate limit: the first command jumps to the grip "
                "that holds the floor (rate limit overridden)"
            )
        return (
            f"no-slip floor unreachable in time at {steps.size} step(s) (first {steps[0]}, last "
            f"{steps[-1]}) even with the first command at the floor's holding grip: the plan rises as fast "
            "as the rate limit and the actuator allow"
        )

    def _held_floor(self, load: np.ndarray) -> float:
        """No-slip floor [N] of one finite load row (3,)."""
        if self._floor_facets is None:  # parallel jaw, exact cone: s ||L - (L·n) n|| / Σμ, in floats
            n = self._jaw_normal
            lx, ly, lz = float(load[0]), float(load[1]), float(load[2])
            along = lx * n[0] + ly * n[1] + lz * n[2]
            tx, ty, tz = lx - along * n[0], ly - along * n[1], lz - along * n[2]
            return self._jaw_floor_gain * math.sqrt(tx * tx + ty * ty + tz * tz)
        return float(self._floor_rows(load[None, :])[0])

    def _floor_rows(self, load: np.ndarray) -> np.ndarray:
        s = self.config.safety_factor
        if self._floor_facets is None:
            return no_slip_floor(load, self.grasp, s)
        out = np.empty(load.shape[0])
        for k, row in enumerate(load):
            key = row.tobytes()
            value = self._floor_cache.get(key)
            if value is None:
                if len(self._floor_cache) > 4096:
                    self._floor_cache.clear()
                value = float(no_slip_floor(row, self.grasp, s, cone_facets=self._floor_facets))
                self._floor_cache[key] = value
            out[k] = value
        return out

    def _verify(self, command, grip, forces, load, floor, u_prev) -> str:
        """Check an 'optimal' plan against the true limits: '' if it holds, else what failed.

        Commands are already clipped to [0, grip_max]. The grip is the actuator model's response to them.
        With eliminated contact forces the cones hold exactly when grip >= floor (the forces are built from
        the grip that way); otherwise every contact force is checked against its circular cone.
        """
        cfg = self.config
        tol = _VERIFY_TOL
        # command and grip are finite here: the solution was checked, the state and load too.
        step = command[1:] - command[:-1]
        worst = max(float(step.max()), -float(step.min())) if command.size > 1 else 0.0
        if u_prev is not None:
            worst = max(worst, abs(float(command[0]) - u_prev))
        if worst > cfg.grip_rate_max * cfg.dt + tol:
            return f"rate limit exceeded by {worst - cfg.grip_rate_max * cfg.dt:.2e} N"
        below = float((floor - grip).max())
        if below > tol:
            return f"grip below the no-slip floor by {below:.2e} N"
        if self._eliminated:
            return ""
        normals = self.grasp.normals
        f_n = np.einsum("kcj,cj->kc", forces, normals)
        f_t = np.linalg.norm(forces - f_n[..., None] * normals[None], axis=-1)
        excess = f_t - self.grasp.mu[None, :] * f_n / cfg.safety_factor
        if np.max(excess) > tol:
            return f"friction cone exceeded by {np.max(excess):.2e} N"
        if np.max(np.abs(forces.sum(axis=1) - load)) > tol:
            return "contact forces do not balance the load"
        return ""

    def _saturated(self, reason, load, floor, state, start, iterations=0, command=None) -> GripPlan:
        qp = self._qp
        if command is None:
            command = np.full(self.config.horizon, self.config.grip_max)
        grip = qp.predict_grip(state, command)
        forces = qp.contact_forces(grip, load, None)
        self._last_command = float(command[0])
        self._warm_x = self._warm_y = None
        _log.debug("GripMPC saturated: %s", reason)
        return GripPlan(
            command=command,
            grip=grip,
            contact_forces=forces,
            no_slip_floor=np.asarray(floor, float),
            status="saturated",
            reason=reason,
            solve_time_s=time.perf_counter() - start,
            iterations=iterations,
        )

    def _fallback(self, reason, last_command, state, start, iterations=0) -> GripPlan:
        qp = self._qp
        n_steps = self.config.horizon
        previous = (
            last_command if last_command is not None and math.isfinite(last_command) else self._last_command
        )
        value = min(max(previous, self._last_valid_floor, 0.0), self.config.grip_max)
        command = np.full(n_steps, value)
        if state is None or not np.isfinite(state).all():
            state = self._last_state
        grip = qp.predict_grip(state, command)
        floor = np.full(n_steps, self._last_valid_floor)
        forces = qp.contact_forces(grip, self._last_valid_load, None)
        self._last_command = value
        _log.warning("GripMPC fallback: %s; commanding %.3f N", reason, value)
        return GripPlan(
            command=command,
            grip=grip,
            contact_forces=forces,
            no_slip_floor=floor,
            status="fallback",
            reason=reason,
            solve_time_s=time.perf_counter() - start,
            iterations=iterations,
        )


def validate_mpc_config(config: GripMPCConfig) -> None:
    """Check every field of ``config`` (what :class:`GripMPC` checks when built).

    Raises:
        ValueError: naming the field (``GripMPCConfig.<field>``) and what was wrong.
    """
    if not isinstance(config, GripMPCConfig):
        raise ValueError(f"config: expected a GripMPCConfig, got {type(config).__name__}")

    def number(name, low=None, *, strict=True, allow_inf=False):
        value = getattr(config, name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"GripMPCConfig.{name}: expected a number, got {value!r}")
        if math.isnan(value) or (math.isinf(value) and not allow_inf):
            raise ValueError(f"GripMPCConfig.{name}: must be finite, got {value!r}")
        if low is not None and (value <= low if strict else value < low):
            raise ValueError(f"GripMPCConfig.{name}: must be {'>' if strict else '>='} {low}, got {value!r}")

    def integer(name, low):
        value = getattr(config, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"GripMPCConfig.{name}: must be an integer >= {low}, got {value!r}")

    number("dt", 0.0)
    integer("horizon", 1)
    number("mu", 0.0)
    number("safety_factor", 1.0, strict=False)
    number("grip_max", 0.0)
    number("grip_rate_max", 0.0, allow_inf=True)
    integer("cone_facets", 3)
    number("w_track", 0.0)
    number("w_rate", 0.0, strict=False)
    number("w_command", 0.0, strict=False)
    number("w_contact", 0.0, strict=False)
    number("actuator_bandwidth_hz", 0.0)
    number("actuator_damping", 0.0)
    number("jaw_width", 0.0)
    number("eps", 0.0)
    integer("max_iter", 1)
    number("rho", 0.0)
    number("margin", 0.0, strict=False)
    if not isinstance(config.polish, bool):
        raise ValueError(f"GripMPCConfig.polish: expected a bool, got {config.polish!r}")
    if config.solver not in ("auto", "osqp", "daqp"):
        raise ValueError(f"GripMPCConfig.solver: must be 'auto', 'osqp' or 'daqp', got {config.solver!r}")
    if config.formulation not in ("auto", "general"):
        raise ValueError(
            f"GripMPCConfig.formulation: must be 'auto' or 'general', got {config.formulation!r}"
        )
    if not isinstance(config.contacts, list) or not all(isinstance(c, Contact) for c in config.contacts):
        raise ValueError("GripMPCConfig.contacts: expected a list of Contact")
    if config.margin >= config.grip_rate_max * config.dt:
        raise ValueError("GripMPCConfig.margin: must be smaller than grip_rate_max * dt")


def _finite_inputs(reference, load, state, last_command) -> bool:
    """One reduction per input: a NaN or inf anywhere (or an overflow) makes the square sum non-finite."""
    return (
        math.isfinite(float(reference @ reference))
        and math.isfinite(float(load.ravel() @ load.ravel()))
        and (state is None or math.isfinite(float(state @ state)))
        and (last_command is None or math.isfinite(last_command))
    )


def _as_array(name: str, value, shapes) -> np.ndarray:
    """Convert to a float array of one of the allowed shapes (ValueError naming ``name``)."""
    if value is None:
        raise ValueError(f"{name}: is required")
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: expected numbers, got {type(value).__name__}") from e
    allowed = shapes if isinstance(shapes[0], tuple) else (shapes,)
    if array.shape not in allowed:
        expected = " or ".join(str(s) for s in allowed)
        raise ValueError(f"{name}: expected shape {expected}, got {array.shape}")
    return array
