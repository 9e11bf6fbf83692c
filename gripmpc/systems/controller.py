"""GripController: the grip-force MPC (:class:`gripmpc.control.GripMPC`) as a Drake system.

Every ``config.dt`` s (1/120 s by default) the controller

1. reads the grip reference (70,), the wrist wrench (6,) and the measured grip (1,);
2. corrects its actuator-state estimate with the measured grip (steady-state Kalman filter of the MPC's own
   discrete actuator model, gain from :func:`gripmpc.control.actuator.actuator_observer_gain`, i.e.
   ``control.dlqe``): ``x̂ = x̂⁻ + M (y − C x̂⁻ − D u_prev)`` with ``M = A⁻¹ L`` (filter form of the
   predictor gain ``L``);
3. advances the reference by ``reference_lead`` steps (see the constructor) and solves the MPC with the load
   the giver still carries, the wrist wrench's force in G (:func:`gripmpc.systems.frames.load_from_wrench`;
   the MPC holds it over the horizon; once ``release`` reads 1, never held down against a lift, and only
   the weight not yet taken once the taker carries the object: :func:`yield_to_taker`; and none at all once
   the taker has carried it for a while: :class:`LetGoConfig`), the
   estimate ``x̂`` and ``last_command`` (so GripMPC's fallback works); once let go with a policy that is
   releasing, the command is 0 and the plan that of an opening gripper (:meth:`GripMPC.open_plan`: no QP);
4. applies ``command[0]`` clamped to ``[no-slip floor of the load, grip_max]``: GripMPC keeps the *predicted
   grip* above the floor, and may command below it for a tick while the lagging actuator is still above;
   the controller keeps the command itself above the floor too (a conservative choice: the grip never has
   to catch up from below when the load stays);
5. stores the first command, the prediction ``x̂⁻ ← A x̂ + B u`` for the next tick, the last valid load and
   the plan, all as discrete state; the outputs read that state only (no direct feedthrough).

**Faults.** A NaN/inf entry in the reference, the wrench or the measured grip is a fault: the controller hands
the non-finite input to GripMPC, which falls back (``max(last command, no-slip minimum of the last valid
load)``), and on top of that keeps the command at least at ``max(last command, no-slip minimum of the last
valid load held in this context's state)`` (so the floor never depends on solver memory outside the
context). A faulty measurement
skips the observer's correction (prediction only); a faulty wrench leaves the last valid load unchanged. The
fault is logged once when it starts (``logging`` warning) and once when the next valid tick recovers (info).
"""

from __future__ import annotations

import copy
import dataclasses as dc
import logging
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from gripmpc.control.let_go import (
    HELD_LOAD_HISTORY,
    HELD_LOAD_LEAD,
    HeldLoad,
    LetGoConfig,
    LetGoState,
    filter_gain,
    held_load,
    let_go_step,
    validate_let_go,
)
from gripmpc.systems.frames import load_from_wrench
from gripmpc.systems.lifetime import weak_callback

log = logging.getLogger(__name__)

STATUS_CODES = {"optimal": 0, "saturated": 1, "fallback": 2, "open": 4}
"""Numeric form of GripPlan.status in the ``status`` output (any other status reads 3)."""
_OTHER_STATUS = 3

RELEASING_MARGIN = 0.5
"""[N] a reference that falls this far below the hold grip within its horizon is releasing (see
LetGoConfig)."""

STATUS_SIZE = 8
"""Length of the ``status`` output (see :class:`GripController`)."""

FAULT_REASONS = ("", "non-finite reference", "non-finite wrench", "non-finite measured grip")
"""Controller-level fault reasons, by code (0 = no fault); several at once keep the first."""


def yield_to_taker(load: np.ndarray, *axes: np.ndarray) -> np.ndarray:
    """The load without what the taker pulls or lifts: what the giver must still hold once release started.

    A force that pulls the object out of the jaws along the pull axis (towards the taker) or lifts it along
    the lift axis (up, beyond its weight) can only come from a taker who grasps it, so a giver that has
    started to release lets it go that way instead of squeezing against it (a tug of war). Once the taker
    carries the object, the giver also yields to a push along the handover axis (pass minus the pull axis):
    only the weight not yet taken is still held.

    Args:
        load: (3,) force [N] the jaws supply to the object, in G (NaN passes through).
        axes: (3,) unit vectors in G, orthogonal or opposite to each other, along which the giver yields: the
            load's component along minus each is removed.

    Returns:
        (3,) ``load`` with its component along minus each axis removed (unchanged along an axis where it
        has none).
    """
    for axis in axes:
        held_back = -float(load @ axis)  # > 0: the jaws hold the object back against a pull or a lift
        if held_back > 0:
            load = load + held_back * axis
    return load


def anticipated_load(
    load: np.ndarray, measured: np.ndarray, previous: np.ndarray, held: np.ndarray, lead_ticks: float
) -> np.ndarray:
    """The load to hold [N] (3,) in G, scaled up for a measured load that rises: by the rise of its magnitude
    over the last tick times ``lead_ticks``, at most to the held load's magnitude (or the measured one's, if
    larger), so a returning load finds its grip already there and a pull is not extrapolated beyond it.

    Args:
        load: the load the floor is of (after :func:`yield_to_taker` / :func:`with_torsion`).
        measured, previous: this tick's and the last tick's measured load (the wrench's force in G).
        held: the held load (zero: not known yet, then nothing is anticipated).
        lead_ticks: the lead in ticks (>= 0).
    """
    now = math.sqrt(float(measured @ measured))
    rise = now - math.sqrt(float(previous @ previous))
    if rise <= 0.0 or now <= 0.0:
        return load
    cap = max(math.sqrt(float(held @ held)), now)
    return load * (min(now + lead_ticks * rise, cap) / now)


def with_torsion(load: np.ndarray, torque: float, radius: float, squeeze_axis: np.ndarray) -> np.ndarray:
    """The load with the twist about the squeeze axis folded into its tangential part, for the no-slip floor.

    A parallel jaw resists a torque ``τ`` about its squeeze axis by friction over its pads' contacts, at about
    ``radius`` from the axis. With the ellipsoidal approximation of a pad's limit surface (the combinations of
    tangential force and torsion at which it starts to slide), the pair holds the force ``f_t`` and the twist
    while ``‖f_t‖² + (τ / radius)² <= (2 μ N / s)²``. This returns the load whose tangential part has the size
    ``sqrt(‖f_t‖² + (τ / radius)²)`` (same direction; perpendicular to the squeeze axis if it had none), so
    the floor ``s ‖f_t‖ / (2 μ)`` of :func:`gripmpc.control.min_no_slip_grip` covers the twist. A taker
    pulling 3 N at 15 cm below the giver's grasp twists it with 0.45 N·m: with pads 16.6 mm from the axis
    the pair then needs ``s · 27 N / (2 μ)`` — far more than the pull's own 3 N.

    Args:
        load: (3,) force [N] the jaws supply to the object, in G.
        torque: the wrench's torque [N·m] about the squeeze axis (about G's origin).
        radius: the pads' contact radius [m] about the squeeze axis, > 0.
        squeeze_axis: (3,) unit squeeze axis in G.

    Returns:
        (3,) the equivalent load (unchanged along the squeeze axis).
    """
    if torque == 0.0:
        return load
    normal = float(load @ squeeze_axis) * squeeze_axis
    tangential = load - normal
    size = float(np.linalg.norm(tangential))
    equivalent = math.hypot(size, torque / radius)
    if size < 1e-12:  # any direction perpendicular to the squeeze axis will do
        helper = np.eye(3)[int(np.argmin(np.abs(squeeze_axis)))]
        tangential = np.cross(squeeze_axis, helper)
        size = float(np.linalg.norm(tangential))
    return normal + tangential * (equivalent / size)


@dc.dataclass(frozen=True)
class ControllerStatus:
    """What the ``plan`` output holds: the controller's last GripPlan, rebuilt from state, plus its fault.

    Attributes:
        plan: the last :class:`gripmpc.control.GripPlan` (``reason`` is the controller's fault reason, or the
            plan's status for solver-side outcomes; solver detail goes to the log).
        fault: the controller-level fault reason of the last tick ("" if none, see :data:`FAULT_REASONS`).
        load: (3,) the last valid load [N] in G the controller holds on to.
        state_estimate: (nx,) the actuator-state estimate used by that tick's solve.
    """

    plan: object
    fault: str
    load: np.ndarray
    state_estimate: np.ndarray


class GripController(LeafSystem):
    """Tracks a grip-force reference with GripMPC every ``config.dt`` s, never below the no-slip grip.

    Ports (connect by name):
        input ``grip_force_reference``: (horizon,) grip reference [N] at this tick and the following ones,
            ``config.dt`` apart (e.g. :class:`GripForcePredictor`'s output).
        input ``wrench``: (6,) wrist wrench [fx, fy, fz, tx, ty, tz] [N, N·m] in the gripper frame G (the
            wrench the gripper applies to the object; a static hold of mass m reads (0, 0, m·g, 0, 0, 0)).
            Its force part is the load the jaws must supply. NaN entries mark a dropped sample.
        input ``grip_force_measured``: (1,) applied grip force [N] (the actuator's output).
        input ``release``: (1,) optional (may stay unconnected): 1 once release has started (e.g.
            :class:`ReleaseTrigger`'s output). From then on a lift along ``lift_axis`` is not held against,
            and once the taker carries the object (:class:`LetGoConfig`) only the weight not yet taken is
            (:func:`yield_to_taker`: no pull or push along ``pull_axis``); once the taker has carried it for
            ``let_go.dwell`` the no-slip floor is no longer enforced.
            Unconnected: the giver holds against everything and never lets go on its own.
        output ``grip_force_command``: (1,) grip command [N] for the actuator. From state (no direct
            feedthrough).
        output ``plan``: abstract :class:`ControllerStatus` (the last GripPlan, the fault, the load, the
            state estimate), rebuilt from state (no direct feedthrough).
        output ``status``: (8,) [status code (:data:`STATUS_CODES`), no-slip floor of the first step [N],
            solve time [s], fault code (index in :data:`FAULT_REASONS`), magnitude of the last valid load [N],
            OSQP iterations, the giver's filtered share of the held weight (1 before release), let go (0/1,
            see :class:`LetGoConfig`)]. From state.

    State (discrete, updated every ``config.dt`` s, offset 0): group 0 the command (1), 1 the status vector
    (6), 2 the memory, one vector (fewer Python-Drake crossings per tick): the actuator-state prediction x̂⁻
    for the next tick (nx), the last valid load in G (3), the state estimate used by the last solve (nx), the
    last plan's command, grip and no-slip floor (3 × horizon) and its contact forces in G
    (horizon × n_contacts × 3), the held load (:class:`gripmpc.control.let_go.HeldLoad`, 5), the let-go
    bookkeeping (:class:`gripmpc.control.let_go.LetGoState`, 5), the recent valid loads in G
    (:data:`HELD_LOAD_HISTORY` / dt × 3, oldest first), how many are filled (1) and the last valid load as
    measured, in G (3), in this order.

    Args:
        config: the MPC settings (None = ``GripMPCConfig()``).
        initial_grip: grip [N] the actuator is assumed to hold at t = 0 (command and state estimate start at
            rest there).
        process_noise: variance [N²] of the command disturbance in the observer model.
        measurement_noise: variance [N²] of the grip measurement noise in the observer model.
        reference_lead: steps [periods] by which the reference is advanced before it reaches GripMPC (the
            last element repeated at the end). GripMPC wants ``reference[k]`` at (k+1)·dt after this tick; a
            reference whose element 0 refers to the previous tick (the usual wiring: the predictor computed it
            at the same rate, and simultaneous events see each other's state one tick late) needs 2.
        pull_axis: (3,) direction in G from the giver towards the taker (default +x_G, the scene's).
        lift_axis: (3,) up in G (default +z_G), orthogonal to ``pull_axis``.
        let_go: when the giver lets go of an object the taker carries (None = ``LetGoConfig()``).
        torsion_radius: radius [m] about the squeeze axis at which the pads' contacts resist a twist; the
            wrench's torque about that axis then raises the floor (:func:`with_torsion`). None: the torque is
            ignored (a gripper whose pad geometry is unknown).
        load_lead: [s] >= 0, under the horizon: the no-slip floor of a rising load anticipates its rise
            over this long (:func:`anticipated_load`), the loop's latency from a load to the grip that
            holds it (the sensor's averaging, the tick, the actuator's lag). A load handed back (a taker
            who aborts while the giver's grip has fallen with the release) otherwise outruns the floor that
            follows it. 0: the floor of the load as sensed.

    Raises:
        ValueError: on a bad config field (GripMPC names it) or a bad keyword argument (named).
    """

    def __init__(
        self,
        config=None,
        *,
        initial_grip: float = 0.0,
        process_noise: float = 1.0,
        measurement_noise: float = 0.01,
        reference_lead: int = 2,
        pull_axis=(1.0, 0.0, 0.0),
        lift_axis=(0.0, 0.0, 1.0),
        let_go: LetGoConfig | None = None,
        torsion_radius: float | None = None,
        load_lead: float = 0.0,
    ):
        super().__init__()
        from gripmpc.control import GripMPC, GripMPCConfig, GripPlan
        from gripmpc.control.actuator import actuator_observer_gain, steady_state

        config = GripMPCConfig() if config is None else config
        if not isinstance(config, GripMPCConfig):
            raise ValueError(f"config: expected a GripMPCConfig, got {type(config).__name__}")
        config = copy.deepcopy(config)  # ours: later edits of the caller's object do not leak in
        if (
            isinstance(initial_grip, bool)
            or not isinstance(initial_grip, int | float)
            or not (math.isfinite(initial_grip) and initial_grip >= 0)
        ):
            raise ValueError(f"initial_grip: must be a finite grip >= 0 [N], got {initial_grip!r}")
        self._config = config
        self._mpc = GripMPC(config)  # QP and OSQP workspace built once, here (the only mutable attribute)
        act = self._mpc.actuator
        self._A = np.asarray(act.A, float)
        self._B = np.asarray(act.B, float)[:, 0]
        self._C = np.asarray(act.C, float)[0]
        self._D = float(np.asarray(act.D, float)[0, 0])
        L = actuator_observer_gain(act, process_noise=process_noise, measurement_noise=measurement_noise)
        self._M = np.linalg.solve(self._A, L)  # filter-form gain: x̂ = x̂⁻ + M (y − ŷ⁻)
        N = self._horizon = int(config.horizon)
        self.period = float(config.dt)

        if (
            isinstance(reference_lead, bool)
            or not isinstance(reference_lead, int)
            or not 0 <= reference_lead < N
        ):
            raise ValueError(f"reference_lead: expected an integer in [0, {N}), got {reference_lead!r}")
        self._lead = reference_lead
        self._initial_grip = float(initial_grip)
        self._pull_axis = _unit("pull_axis", pull_axis)
        self._lift_axis = _unit("lift_axis", lift_axis)
        self._squeeze_axis = np.cross(self._lift_axis, self._pull_axis)
        if torsion_radius is not None and not (
            isinstance(torsion_radius, int | float) and math.isfinite(torsion_radius) and torsion_radius > 0
        ):
            raise ValueError(
                f"torsion_radius: expected None or a finite radius > 0 [m], got {torsion_radius!r}"
            )
        self._torsion_radius = None if torsion_radius is None else float(torsion_radius)
        if abs(float(self._pull_axis @ self._lift_axis)) > 1e-6:
            raise ValueError(
                f"lift_axis: must be orthogonal to pull_axis, got {lift_axis!r} and {pull_axis!r}"
            )
        if (
            isinstance(load_lead, bool)
            or not isinstance(load_lead, int | float)
            or not (math.isfinite(load_lead) and 0 <= load_lead < N * self.period)
        ):
            raise ValueError(
                f"load_lead: expected a finite time in [0, {N * self.period:.3f}) [s] (under the horizon), "
                f"got {load_lead!r}"
            )
        self._load_lead_ticks = float(load_lead) / self.period
        self._let_go = validate_let_go(LetGoConfig() if let_go is None else let_go)
        self._share_gain = filter_gain(self._let_go, self.period)
        self._plan_type = GripPlan
        self._contact_shape = (N, self._mpc.grasp.count, 3)
        self._mpc_log = logging.getLogger(type(self._mpc).__module__)

        x0 = steady_state(act, float(initial_grip))
        nx = x0.size
        self._reference = self.DeclareVectorInputPort("grip_force_reference", N)
        self._wrench = self.DeclareVectorInputPort("wrench", 6)
        self._measured = self.DeclareVectorInputPort("grip_force_measured", 1)
        self._release = self.DeclareVectorInputPort("release", 1)  # optional: yields to a taker's pull
        self._command = self.DeclareDiscreteState(np.array([float(initial_grip)]))
        self._status = self.DeclareDiscreteState(np.zeros(STATUS_SIZE))
        plan0 = np.concatenate(
            [np.full(N, float(initial_grip)), np.full(N, float(initial_grip)), np.zeros(N)]
        )
        # Slices of the memory group: x̂⁻, last valid load, x̂ used, plan (command, grip, floor), contacts,
        # the held load (HeldLoad), the let-go bookkeeping (LetGoState), the recent valid loads (oldest
        # first), how many of them are filled, and the last valid load as measured.
        n_contacts = int(np.prod(self._contact_shape))
        self._window = round(HELD_LOAD_LEAD / config.dt)  # samples per held-load window
        self._n_recent = max(2 * self._window, round(HELD_LOAD_HISTORY / config.dt))
        bounds = np.cumsum(
            [0, nx, 3, nx, 3 * N, n_contacts, HeldLoad.SIZE, LetGoState.SIZE, 3 * self._n_recent, 1, 3]
        )
        (
            self._m_pred,
            self._m_load,
            self._m_used,
            self._m_plan,
            self._m_contacts,
            self._m_hold,
            self._m_let_go,
            self._m_recent,
            self._m_filled,
            self._m_measured,
        ) = (slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True))
        memory0 = np.concatenate(
            [
                x0,
                np.zeros(3),
                x0,
                plan0,
                np.zeros(n_contacts),
                np.zeros(HeldLoad.SIZE),
                LetGoState().to_vector(),
                np.zeros(3 * self._n_recent),
                [0.0],
                np.zeros(3),
            ]
        )
        self._memory = self.DeclareDiscreteState(memory0)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareStateOutputPort("grip_force_command", self._command)
        # The allocator and the calc hold no reference to self (lifetime.weak_callback): a finished diagram
        # can be freed.
        model_plan = AbstractValue.Make(
            self._status_from_vectors(np.zeros(STATUS_SIZE), plan0, None, np.zeros(3), x0)
        )
        self.DeclareAbstractOutputPort(
            "plan",
            model_plan.Clone,
            weak_callback(self._calc_plan),
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.DeclareStateOutputPort("status", self._status)

    @property
    def config(self):
        """A copy of the MPC settings in use."""
        return dc.replace(self._config)

    @property
    def mpc(self):
        """The wrapped :class:`gripmpc.control.GripMPC` (its workspace is a cache, not state)."""
        return self._mpc

    @property
    def observer_gain(self) -> np.ndarray:
        """(nx,) filter-form Kalman gain M used for the actuator-state correction."""
        return self._M.copy()

    # -- the periodic update -----------------------------------------------------------------------------
    def _update(self, context, discrete_state) -> None:
        reference = np.asarray(self._reference.Eval(context), dtype=float)
        wrench = np.asarray(self._wrench.Eval(context), dtype=float)
        measured = float(self._measured.Eval(context)[0])
        u_prev = float(context.get_discrete_state(self._command).GetAtIndex(0))
        was_fault = int(context.get_discrete_state(self._status).GetAtIndex(3))
        memory = context.get_discrete_state(self._memory).get_value().copy()
        x_pred = memory[self._m_pred]
        last_load = memory[self._m_load]

        fault = 0
        if not np.isfinite(reference).all():
            fault = 1
        load = load_from_wrench(wrench)
        released = self._release.HasValue(context) and self._release.Eval(context)[0] >= 0.5
        progress = LetGoState.from_vector(memory[self._m_let_go])
        if np.isfinite(load).all():
            if not released:
                memory[self._m_hold] = self._held_load(memory, load).to_vector()
            held = HeldLoad.from_vector(memory[self._m_hold])
            measured_load = load
            carries = False
            if released:
                progress, carries = let_go_step(
                    progress,
                    load,
                    held,
                    u_prev,
                    self._let_go,
                    period=self.period,
                    gain=self._share_gain,
                    lift_axis=self._lift_axis,
                )
            if carries:
                load = yield_to_taker(load, self._pull_axis, -self._pull_axis, self._lift_axis)
            else:
                if released:  # jaws holding the object down: the taker bears all its weight and lifts
                    load = yield_to_taker(load, self._lift_axis)
                if self._torsion_radius:
                    torque = float(wrench[3:] @ self._squeeze_axis)
                    load = with_torsion(load, torque, self._torsion_radius, self._squeeze_axis)
                if released:
                    progress = self._count_overpowered(load, measured_load, held.load, progress)
            memory[self._m_let_go] = progress.to_vector()
            if self._load_lead_ticks:
                load = anticipated_load(
                    load, measured_load, memory[self._m_measured], held.load, self._load_lead_ticks
                )
            memory[self._m_measured] = measured_load
            last_load = load
        elif not fault:
            fault = 2
        let_go = released and progress.let_go(self._let_go)
        # The policy is releasing: complete the release now (the fingers open; no grip to track)
        opening = let_go and float(reference.min()) < self._initial_grip - RELEASING_MARGIN
        if let_go:
            load = np.zeros(3)  # the taker carries it: no floor to keep (a NaN wrench still falls back)
            if opening:
                reference = np.zeros_like(reference)
        if math.isfinite(measured):
            x_est = x_pred + self._M * (measured - self._C @ x_pred - self._D * u_prev)
        else:
            x_est = x_pred  # prediction only
            if not fault:
                fault = 3
        if self._lead:
            reference = np.concatenate([reference[self._lead :], np.full(self._lead, reference[-1])])

        # A fault hands the non-finite input to GripMPC, which falls back; its per-tick warning is kept to the
        # first tick of a fault (this controller logs the fault once itself).
        quiet = _Quiet() if fault and was_fault else None
        if quiet:
            self._mpc_log.addFilter(quiet)
        try:
            state = np.full_like(x_est, np.nan) if fault == 3 else x_est
            if opening and not fault:  # the command is 0 whatever a QP would plan
                plan = self._mpc.open_plan(state)
            else:
                plan = self._mpc.solve(reference, load, state, last_command=u_prev)
        finally:
            if quiet:
                self._mpc_log.removeFilter(quiet)
        command = float(plan.command[0])
        if not math.isfinite(command):
            command = -math.inf
        floor = float(plan.no_slip_floor[0]) if not fault else math.nan  # GripMPC's floor of this load
        if not math.isfinite(floor):
            floor = 0.0 if let_go else float(self._mpc.no_slip_floor(last_load))
        # GripMPC keeps this already; held here from the context's own state (so a fault falls back to the
        # last valid load of *this* context, whatever the solver saw last).
        command = max(command, floor, u_prev) if fault else max(command, floor)
        command = min(command, float(self._config.grip_max))  # saturated: the most the gripper can give
        if opening:
            # 0, not the MPC's first move: it keeps the lagging actuator's predicted grip >= 0, and so
            # squeezes the opening fingers again for a tick or two whenever the model undershoots
            command = 0.0
        if fault and not was_fault:
            log.warning(
                "grip controller fault: %s; fallback command %.3f N (GripMPC %s: %s)",
                FAULT_REASONS[fault],
                command,
                plan.status,
                plan.reason,
            )
        elif was_fault and not fault:
            log.info("grip controller recovered from %r", FAULT_REASONS[was_fault])

        N = self._horizon
        plan_slice = memory[self._m_plan]
        plan_slice[:N] = plan.command
        plan_slice[0] = command
        plan_slice[N : 2 * N] = plan.grip
        plan_slice[2 * N :] = plan.no_slip_floor
        memory[self._m_contacts] = plan.contact_forces.reshape(-1)
        memory[self._m_used] = x_est
        memory[self._m_load] = last_load
        memory[self._m_pred] = self._A @ x_est + self._B * command
        # GripMPC promises finite plans; state must never hold NaN anyway (one reduction checks them all).
        if not math.isfinite(float(memory @ memory)):
            plan_slice[:N] = _finite(plan_slice[:N], command)
            plan_slice[N : 2 * N] = _finite(plan_slice[N : 2 * N], command)
            plan_slice[2 * N :] = _finite(plan_slice[2 * N :], floor)
            memory[self._m_contacts] = _finite(memory[self._m_contacts], 0.0)
        lx, ly, lz = last_load.tolist()
        status = [
            STATUS_CODES.get(plan.status, _OTHER_STATUS),
            floor,
            float(plan.solve_time_s),
            fault,
            math.sqrt(lx * lx + ly * ly + lz * lz),
            float(getattr(plan, "iterations", 0)),
            progress.share,
            float(let_go),
        ]
        discrete_state.get_mutable_vector(self._command).SetAtIndex(0, command)
        discrete_state.get_mutable_vector(self._status).SetFromVector(status)
        discrete_state.get_mutable_vector(self._memory).SetFromVector(memory)

    def _held_load(self, memory: np.ndarray, load: np.ndarray) -> HeldLoad:
        """Record ``load`` among the recent valid loads; return the held load as of this tick
        (:func:`gripmpc.control.let_go.held_load` of them: the :data:`HELD_LOAD_LEAD` window, ended at least
        that long ago, in which the giver carried the most weight; fewer at the start)."""
        recent = memory[self._m_recent].reshape(self._n_recent, 3)
        recent[:-1] = recent[1:]
        recent[-1] = load
        filled = min(int(memory[self._m_filled][0]) + 1, self._n_recent)
        memory[self._m_filled] = filled
        return held_load(recent[self._n_recent - filled :], self._lift_axis, self._window)

    def _count_overpowered(
        self, load: np.ndarray, measured: np.ndarray, hold: np.ndarray, progress: LetGoState
    ) -> LetGoState:
        """After release started, while the taker does not carry the object: count the ticks in a row in which
        ``load`` (twist folded in) holds the object back against a pull and needs more than ``grip_max``
        while the taker supplies at least ``safety_factor`` times the held load ``hold`` (``hold − measured``,
        the wrench's own load); at ``let_go.overpowered_samples`` the giver lets go (:class:`LetGoConfig`).

        Returns:
            ``progress`` with its ``overpowered`` count (and, at the let-go, its ``dwell``) updated.
        """
        pulled = float(load @ self._pull_axis) < 0.0
        taker = hold - measured  # what the taker's hand supplies: it already carries a force this large
        able = float(taker @ taker) >= self._config.safety_factor**2 * float(hold @ hold)
        # the no-slip floor is evaluated only when the two cheap tests pass (the 120 Hz update)
        overpowered = pulled and able and self._mpc.no_slip_floor(load) > self._config.grip_max
        count = progress.overpowered + 1 if overpowered else 0
        if count >= self._let_go.overpowered_samples:
            return dc.replace(progress, overpowered=0, dwell=max(progress.dwell, self._let_go.dwell))
        return dc.replace(progress, overpowered=count)

    # -- outputs -----------------------------------------------------------------------------------------
    def _calc_plan(self, context, value) -> None:
        xd = context.get_discrete_state()
        memory = xd.get_vector(self._memory).get_value()
        value.set_value(
            self._status_from_vectors(
                xd.get_vector(self._status).get_value(),
                memory[self._m_plan],
                memory[self._m_contacts],
                memory[self._m_load],
                memory[self._m_used],
            )
        )

    def _status_from_vectors(self, status, plan_vec, contacts, load, x_used) -> ControllerStatus:
        N = self._horizon
        code = int(status[0])
        name = next((k for k, v in STATUS_CODES.items() if v == code), "other")
        fault = FAULT_REASONS[int(status[3])] if 0 <= int(status[3]) < len(FAULT_REASONS) else ""
        contacts = np.zeros(self._contact_shape) if contacts is None else np.asarray(contacts)
        plan = self._plan_type(
            command=np.array(plan_vec[:N]),
            grip=np.array(plan_vec[N : 2 * N]),
            contact_forces=contacts.reshape(self._contact_shape).copy(),
            status=name,
            solve_time_s=float(status[2]),
            no_slip_floor=np.array(plan_vec[2 * N :]),
            reason=fault or ("" if name == "optimal" else name),
        )
        return ControllerStatus(plan=plan, fault=fault, load=np.array(load), state_estimate=np.array(x_used))


class _Quiet(logging.Filter):
    """Drops GripMPC's per-tick fallback warnings while a fault persists."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "fallback" not in record.getMessage()


def _finite(values: np.ndarray, fill: float) -> np.ndarray:
    """``values`` with non-finite entries replaced by ``fill`` (state must never hold NaN)."""
    return np.where(np.isfinite(values), values, fill)


def _unit(name: str, vector) -> np.ndarray:
    """``vector`` normalised, or ValueError naming ``name`` if it is not a finite non-zero (3,) vector."""
    axis = np.asarray(vector, dtype=float)
    if axis.shape != (3,) or not np.isfinite(axis).all() or np.linalg.norm(axis) < 1e-9:
        raise ValueError(f"{name}: expected a finite non-zero (3,) vector in G, got {vector!r}")
    return axis / np.linalg.norm(axis)


__all__ = [
    "ControllerStatus",
    "GripController",
    "LetGoConfig",
    "STATUS_CODES",
    "STATUS_SIZE",
    "FAULT_REASONS",
]
