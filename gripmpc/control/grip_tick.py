"""The grip controller's tick: load shaping, let-go, faults and the MPC call, as a plain function of a named
state (numpy; no Drake).

:class:`gripmpc.systems.controller.GripController` is the Drake adapter of :func:`grip_tick`: every
``config.dt`` s it unpacks :class:`GripTickState` from its discrete state (:meth:`GripTickState.unpack`),
steps, and packs it back (:meth:`GripTickState.pack_memory`); its module docstring gives the design (observer,
reference lead, the load the giver still holds, the let-go, the clamp to the no-slip floor, faults). The MPC
is passed in (:class:`gripmpc.control.GripMPC`: its workspace is a cache, not state), as the predictor's
step takes its forecaster.
"""

from __future__ import annotations

import copy
import dataclasses as dc
import logging
import math

import numpy as np

from gripmpc.control.actuator import actuator_observer_gain, steady_state
from gripmpc.control.layout import consecutive_slices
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
from gripmpc.control.mpc import GripMPC, GripMPCConfig, GripPlan

STATUS_CODES = {"optimal": 0, "saturated": 1, "fallback": 2, "open": 4}
"""Numeric form of GripPlan.status in the ``status`` output (any other status reads 3)."""
_OTHER_STATUS = 3

RELEASING_MARGIN = 0.5
"""[N] a reference that falls this far below the hold grip within its horizon is releasing (see
LetGoConfig)."""

STATUS_SIZE = 8
"""Length of the status vector (see :class:`gripmpc.systems.controller.GripController`)."""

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
class TickParams:
    """What :func:`grip_tick` needs besides its state (fixed for a controller; see :func:`tick_params`).

    Attributes:
        config: the MPC settings (a private copy).
        A, B, C, D: the MPC's discrete actuator model, (nx, nx), (nx,), (nx,), scalar (grip command [N] ->
            grip [N]); M: (nx,) the observer's filter-form Kalman gain; x0: (nx,) the state at rest at
            ``initial_grip``.
        horizon: N, the MPC's horizon [ticks]; period: the tick [s]; lead: the reference lead [ticks].
        initial_grip: [N] the hold grip the controller starts at (a reference below it is releasing).
        pull_axis, lift_axis, squeeze_axis: (3,) unit vectors in G (squeeze = lift x pull).
        torsion_radius: [m] the pads' contact radius about the squeeze axis (None: the torque is ignored).
        load_lead_ticks: the load anticipation [ticks] (0: none).
        let_go: the checked let-go config; share_gain: its share filter's per-tick gain.
        window: samples per held-load window; n_recent: how many recent valid loads are kept.
        contact_shape: (N, n_contacts, 3), the plan's contact forces.
        memory_layout: the slices of :meth:`GripTickState.pack_memory`'s parts, in its order
            (:func:`memory_layout`).
    """

    config: GripMPCConfig
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float
    M: np.ndarray
    x0: np.ndarray
    horizon: int
    period: float
    lead: int
    initial_grip: float
    pull_axis: np.ndarray
    lift_axis: np.ndarray
    squeeze_axis: np.ndarray
    torsion_radius: float | None
    load_lead_ticks: float
    let_go: LetGoConfig
    share_gain: float
    window: int
    n_recent: int
    contact_shape: tuple[int, int, int]
    memory_layout: tuple[slice, ...]


def tick_params(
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
) -> tuple[TickParams, GripMPC]:
    """Check the controller's settings and build its MPC (the arguments of
    :class:`gripmpc.systems.controller.GripController`, which documents them).

    Longer than a screen for a reason: one check per argument, in the order (and with the messages) the
    constructor has always raised them, then one constructor call; split, that order would live in two places.

    Returns:
        (params, mpc): the fixed settings of :func:`grip_tick` and the MPC it calls (QP and solver workspace
        built once, here).

    Raises:
        ValueError: on a bad config field (GripMPC names it) or a bad keyword argument (named).
    """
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
    mpc = GripMPC(config)
    act = mpc.actuator
    A = np.asarray(act.A, float)
    L = actuator_observer_gain(act, process_noise=process_noise, measurement_noise=measurement_noise)
    N, period = int(config.horizon), float(config.dt)
    if isinstance(reference_lead, bool) or not isinstance(reference_lead, int) or not 0 <= reference_lead < N:
        raise ValueError(f"reference_lead: expected an integer in [0, {N}), got {reference_lead!r}")
    pull, lift = _unit("pull_axis", pull_axis), _unit("lift_axis", lift_axis)
    if torsion_radius is not None and not (
        isinstance(torsion_radius, int | float) and math.isfinite(torsion_radius) and torsion_radius > 0
    ):
        raise ValueError(f"torsion_radius: expected None or a finite radius > 0 [m], got {torsion_radius!r}")
    if abs(float(pull @ lift)) > 1e-6:
        raise ValueError(f"lift_axis: must be orthogonal to pull_axis, got {lift_axis!r} and {pull_axis!r}")
    if (
        isinstance(load_lead, bool)
        or not isinstance(load_lead, int | float)
        or not (math.isfinite(load_lead) and 0 <= load_lead < N * period)
    ):
        raise ValueError(
            f"load_lead: expected a finite time in [0, {N * period:.3f}) [s] (under the horizon), "
            f"got {load_lead!r}"
        )
    let_go = validate_let_go(LetGoConfig() if let_go is None else let_go)
    window = round(HELD_LOAD_LEAD / config.dt)
    n_recent = max(2 * window, round(HELD_LOAD_HISTORY / config.dt))
    nx = A.shape[0]
    params = TickParams(
        config=config,
        A=A,
        B=np.asarray(act.B, float)[:, 0],
        C=np.asarray(act.C, float)[0],
        D=float(np.asarray(act.D, float)[0, 0]),
        M=np.linalg.solve(A, L),  # filter-form gain: x̂ = x̂⁻ + M (y − ŷ⁻)
        x0=steady_state(act, float(initial_grip)),
        horizon=N,
        period=period,
        lead=reference_lead,
        initial_grip=float(initial_grip),
        pull_axis=pull,
        lift_axis=lift,
        squeeze_axis=np.cross(lift, pull),
        torsion_radius=None if torsion_radius is None else float(torsion_radius),
        load_lead_ticks=float(load_lead) / period,
        let_go=let_go,
        share_gain=filter_gain(let_go, period),
        window=window,
        n_recent=n_recent,
        contact_shape=(N, mpc.grasp.count, 3),
        memory_layout=memory_layout(nx, N, N * mpc.grasp.count * 3, n_recent),
    )
    return params, mpc


def memory_layout(nx: int, horizon: int, n_contact_values: int, n_recent: int) -> tuple[slice, ...]:
    """Where each part of :meth:`GripTickState.pack_memory` sits in the packed vector, in its order:
    predicted (nx), load (3), estimate (nx), plan command, grip and floor (horizon each), contacts
    (``n_contact_values``), held (:attr:`HeldLoad.SIZE`), let_go (:attr:`LetGoState.SIZE`), recent
    (3 ``n_recent``), filled (1), measured_load (3). The last slice's stop is the packed length."""
    sizes = (nx, 3, nx, horizon, horizon, horizon, n_contact_values, HeldLoad.SIZE, LetGoState.SIZE)
    return consecutive_slices((*sizes, 3 * n_recent, 1, 3))


@dc.dataclass
class GripTickState:
    """The controller's memory between ticks, named: three vectors for Drake (the command, the status and
    :meth:`pack_memory`, the memory in this order from ``predicted`` on).

    Attributes:
        command: the last grip command [N] (the ``grip_force_command`` output).
        status: (8,) the last tick's status vector (the ``status`` output; layout in
            :class:`gripmpc.systems.controller.GripController`).
        predicted: (nx,) the actuator-state prediction x̂⁻ for the next tick.
        load: (3,) the last valid load [N] in G (after shaping: the one the floor is of).
        estimate: (nx,) the state estimate x̂ used by the last solve.
        plan_command, plan_grip, plan_floor: (N,) the last plan's command (element 0 the applied one), grip
            and no-slip floor [N].
        contacts: (N, n_contacts, 3) the last plan's contact forces [N] in G.
        held: the held load (:class:`gripmpc.control.let_go.HeldLoad`).
        let_go: the let-go bookkeeping (:class:`gripmpc.control.let_go.LetGoState`).
        recent: (n_recent, 3) the recent valid loads [N] in G, oldest first; filled: how many are filled.
        measured_load: (3,) the last valid load [N] in G as measured (before shaping).
    """

    command: float
    status: np.ndarray
    predicted: np.ndarray
    load: np.ndarray
    estimate: np.ndarray
    plan_command: np.ndarray
    plan_grip: np.ndarray
    plan_floor: np.ndarray
    contacts: np.ndarray
    held: HeldLoad
    let_go: LetGoState
    recent: np.ndarray
    filled: int
    measured_load: np.ndarray

    @property
    def fault(self) -> int:
        """The last tick's fault code (index in :data:`FAULT_REASONS`)."""
        return int(self.status[3])

    @classmethod
    def initial(cls, params: TickParams) -> GripTickState:
        """At rest at ``initial_grip``: nothing seen yet, no fault, no release."""
        N, grip = params.horizon, params.initial_grip
        return cls(
            command=grip,
            status=np.zeros(STATUS_SIZE),
            predicted=params.x0.copy(),
            load=np.zeros(3),
            estimate=params.x0.copy(),
            plan_command=np.full(N, grip),
            plan_grip=np.full(N, grip),
            plan_floor=np.zeros(N),
            contacts=np.zeros(params.contact_shape),
            held=HeldLoad(load=np.zeros(3), weight=0.0, noise=0.0),
            let_go=LetGoState(),
            recent=np.zeros((params.n_recent, 3)),
            filled=0,
            measured_load=np.zeros(3),
        )

    def pack_memory(self) -> np.ndarray:
        """The memory as one vector (fewer Python-Drake crossings per tick): predicted (nx), load (3),
        estimate (nx), plan command, grip and floor (3 N), contacts (N n_contacts 3), held
        (:attr:`HeldLoad.SIZE`), let_go (:attr:`LetGoState.SIZE`), recent (3 n_recent), filled (1),
        measured_load (3)."""
        parts = (
            self.predicted,
            self.load,
            self.estimate,
            self.plan_command,
            self.plan_grip,
            self.plan_floor,
            np.ravel(self.contacts),
            self.held.to_list() + self.let_go.to_list(),  # one conversion (the 120 Hz update)
            np.ravel(self.recent),
            [float(self.filled)],
            self.measured_load,
        )
        return np.concatenate(parts, dtype=float)

    @classmethod
    def unpack(cls, command: float, status, memory, params: TickParams) -> GripTickState:
        """The inverse of :attr:`command`, :attr:`status` and :meth:`pack_memory` (copies: the result shares
        nothing with the vectors).

        Raises:
            ValueError: if ``memory``'s length is not the packed length for ``params``.
        """
        v = np.array(memory, dtype=float)
        layout = params.memory_layout
        if v.size != layout[-1].stop:
            raise ValueError(f"grip controller memory: expected {layout[-1].stop} values, got {v.size}")
        (pred, load, est, cmd, grip, floor, contacts, held, let_go, recent, filled, measured) = [
            v[part] for part in layout
        ]
        return cls(
            command=float(command),
            status=np.array(status, dtype=float),
            predicted=pred,
            load=load,
            estimate=est,
            plan_command=cmd,
            plan_grip=grip,
            plan_floor=floor,
            contacts=contacts.reshape(params.contact_shape),
            held=HeldLoad.from_vector(held),
            let_go=LetGoState.from_list(let_go.tolist()),
            recent=recent.reshape(params.n_recent, 3),
            filled=int(filled[0]),
            measured_load=measured,
        )

    def copy(self) -> GripTickState:
        """A deep copy (the arrays too; the held load and let-go bookkeeping are replaced, never edited; one
        constructor call, no field lookups: this runs every tick)."""
        return GripTickState(
            command=self.command,
            status=self.status.copy(),
            predicted=self.predicted.copy(),
            load=self.load.copy(),
            estimate=self.estimate.copy(),
            plan_command=self.plan_command.copy(),
            plan_grip=self.plan_grip.copy(),
            plan_floor=self.plan_floor.copy(),
            contacts=self.contacts.copy(),
            held=self.held,
            let_go=self.let_go,
            recent=self.recent.copy(),
            filled=self.filled,
            measured_load=self.measured_load.copy(),
        )


@dc.dataclass(frozen=True)
class TickInputs:
    """One tick's inputs (the controller's input ports).

    Attributes:
        reference: (N,) grip reference [N] (NaN: a fault).
        wrench: (6,) wrist wrench [fx, fy, fz, tx, ty, tz] [N, N·m] in G (NaN: a dropped sample).
        measured: applied grip [N] (NaN: a fault).
        release: the release flag (>= 0.5: release has started; NaN, e.g. unconnected, reads 0).
    """

    reference: np.ndarray
    wrench: np.ndarray
    measured: float
    release: float = math.nan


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


def controller_status(state: GripTickState) -> ControllerStatus:
    """The ``plan`` output of ``state``: its last plan, fault, load and state estimate (copies)."""
    status = state.status
    code = int(status[0])
    name = next((k for k, v in STATUS_CODES.items() if v == code), "other")
    fault = FAULT_REASONS[int(status[3])] if 0 <= int(status[3]) < len(FAULT_REASONS) else ""
    plan = GripPlan(
        command=np.array(state.plan_command),
        grip=np.array(state.plan_grip),
        contact_forces=np.array(state.contacts),
        status=name,
        solve_time_s=float(status[2]),
        no_slip_floor=np.array(state.plan_floor),
        reason=fault or ("" if name == "optimal" else name),
    )
    return ControllerStatus(
        plan=plan, fault=fault, load=np.array(state.load), state_estimate=np.array(state.estimate)
    )


def grip_tick(
    state: GripTickState, inputs: TickInputs, params: TickParams, mpc: GripMPC
) -> tuple[GripTickState, GripPlan]:
    """One tick of the grip controller (the design is in :mod:`gripmpc.systems.controller`).

    Shapes the load the giver still holds (:func:`shaped_load`), lets go once the taker carries the object,
    corrects the actuator-state estimate with the measured grip, solves the MPC (or, once let go with a
    releasing reference, plans an opening gripper), clamps the command to the no-slip floor and ``grip_max``
    (:func:`applied_command`) and stores it all (``_stored``). A non-finite input is a fault (the MPC
    falls back; the command stays at least the last one and the floor of the last valid load): NaN, inf,
    or values whose square sum overflows (GripMPC's own test), in the reference, in the wrench's force (its
    torque too with ``torsion_radius``; or a load that overflows once shaped), or in the estimate the
    measured grip corrects.

    Args:
        state: the memory after the last tick (not modified).
        inputs: this tick's inputs.
        params: the fixed settings (:func:`tick_params`).
        mpc: the controller's MPC (its ``solve``, ``open_plan`` and ``no_slip_floor``).

    Returns:
        (state, plan): the memory after this tick (its ``command`` the grip command [N], never NaN) and the
        MPC's plan as it returned it (for the log).
    """
    p = params
    reference = np.asarray(inputs.reference, dtype=float)
    wrench = np.asarray(inputs.wrench, dtype=float)
    measured = float(inputs.measured)
    u_prev = state.command
    s = state.copy()
    # GripMPC's test of its inputs: NaN, inf, or a square sum that overflows (beyond about 1e154)
    fault = 0 if math.isfinite(float(reference @ reference)) else 1
    load = wrench[:3].copy()  # the load the jaws supply: the wrench's force part (frames.load_from_wrench)
    released = float(inputs.release) >= 0.5  # NaN >= 0.5 is False
    last_load = s.load
    used = wrench if p.torsion_radius else load  # the torque counts where the twist raises the floor
    shaped = (
        shaped_load(s, load, wrench, released, u_prev, p, mpc) if math.isfinite(float(used @ used)) else None
    )
    if shaped is not None and math.isfinite(float(shaped @ shaped)):
        load = last_load = shaped
    else:  # a dropped (or absurd) sample: nothing of it is kept, and GripMPC falls back
        if shaped is not None:
            s = state.copy()  # undo what shaping recorded
        load = np.full(3, math.nan)
        fault = fault or 2
    let_go = released and s.let_go.let_go(p.let_go)
    # The policy is releasing: complete the release now (the fingers open; no grip to track)
    opening = let_go and float(reference.min()) < p.initial_grip - RELEASING_MARGIN
    if let_go:
        load = np.zeros(3)  # the taker carries it: no floor to keep (a NaN wrench still falls back)
        if opening:
            reference = np.zeros_like(reference)
    x_est = s.predicted
    corrected = x_est + p.M * (measured - p.C @ x_est - p.D * u_prev)  # NaN for a NaN measured grip
    if math.isfinite(float(corrected @ corrected)):
        x_est = corrected
    elif not fault:
        fault = 3  # prediction only
    if p.lead:
        reference = np.concatenate([reference[p.lead :], np.full(p.lead, reference[-1])])
    plan = _planned(mpc, reference, load, x_est, u_prev, fault, state.fault, opening)
    command, floor = applied_command(plan, fault, let_go, opening, u_prev, last_load, p, mpc)
    return _stored(s, plan, command, floor, x_est, last_load, fault, let_go, p), plan


def shaped_load(
    s: GripTickState,
    load: np.ndarray,
    wrench: np.ndarray,
    released: bool,
    u_prev: float,
    p: TickParams,
    mpc: GripMPC,
) -> np.ndarray:
    """The load [N] (3,) in G whose no-slip floor this tick holds, from a valid measured ``load``; updates
    ``s`` in place (recent loads and held load before release, the let-go bookkeeping after it, the last
    measured load).

    Before release the held load follows the recent loads (:func:`recorded_held_load`). After it, the let-go
    step decides whether the taker carries the object; if so, the giver yields to its pull, push and lift
    (:func:`yield_to_taker`); if not, it yields to a lift only, and counts the ticks it is overpowered
    (:func:`count_overpowered`). The twist about the squeeze axis is folded in (:func:`with_torsion`) unless
    the taker carries it, and a rising load is anticipated (:func:`anticipated_load`).
    """
    if not released:
        s.held = recorded_held_load(s, load, p)
    held = s.held
    measured_load = load
    carries = False
    progress = s.let_go
    if released:
        progress, carries = let_go_step(
            progress, load, held, u_prev, p.let_go, period=p.period, gain=p.share_gain, lift_axis=p.lift_axis
        )
    if carries:
        load = yield_to_taker(load, p.pull_axis, -p.pull_axis, p.lift_axis)
    else:
        if released:  # jaws holding the object down: the taker bears all its weight and lifts
            load = yield_to_taker(load, p.lift_axis)
        if p.torsion_radius:
            torque = float(wrench[3:] @ p.squeeze_axis)
            load = with_torsion(load, torque, p.torsion_radius, p.squeeze_axis)
        if released:
            progress = count_overpowered(load, measured_load, held.load, progress, p, mpc)
    s.let_go = progress
    if p.load_lead_ticks:
        load = anticipated_load(load, measured_load, s.measured_load, held.load, p.load_lead_ticks)
    s.measured_load = measured_load
    return load


def recorded_held_load(s: GripTickState, load: np.ndarray, p: TickParams) -> HeldLoad:
    """Record ``load`` among ``s``'s recent valid loads (in place); return the held load as of this tick
    (:func:`gripmpc.control.let_go.held_load` of them: the :data:`HELD_LOAD_LEAD` window, ended at least
    that long ago, in which the giver carried the most weight; fewer at the start)."""
    s.recent[:-1] = s.recent[1:]
    s.recent[-1] = load
    s.filled = min(int(s.filled) + 1, p.n_recent)
    return held_load(s.recent[p.n_recent - s.filled :], p.lift_axis, p.window)


def count_overpowered(
    load: np.ndarray,
    measured: np.ndarray,
    hold: np.ndarray,
    progress: LetGoState,
    p: TickParams,
    mpc: GripMPC,
) -> LetGoState:
    """After release started, while the taker does not carry the object: count the ticks in a row in which
    ``load`` (twist folded in) holds the object back against a pull and needs more than ``grip_max``
    while the taker supplies at least ``safety_factor`` times the held load ``hold`` (``hold − measured``,
    the wrench's own load); at ``let_go.overpowered_samples`` the giver lets go (:class:`LetGoConfig`).

    Returns:
        ``progress`` with its ``overpowered`` count (and, at the let-go, its ``dwell``) updated.
    """
    pulled = float(load @ p.pull_axis) < 0.0
    taker = hold - measured  # what the taker's hand supplies: it already carries a force this large
    able = float(taker @ taker) >= p.config.safety_factor**2 * float(hold @ hold)
    # the no-slip floor is evaluated only when the two cheap tests pass (the 120 Hz update)
    overpowered = pulled and able and mpc.no_slip_floor(load) > p.config.grip_max
    count = progress.overpowered + 1 if overpowered else 0
    # LetGoState(...) is dc.replace(progress, ...) without its cost (the 120 Hz update)
    share, dwell, lifted, lowest = progress.share, progress.dwell, progress.lifted, progress.lowest
    if count >= p.let_go.overpowered_samples:
        return LetGoState(share, max(dwell, p.let_go.dwell), lifted, 0, lowest)
    return LetGoState(share, dwell, lifted, count, lowest)


def _planned(mpc, reference, load, x_est, u_prev, fault: int, was_fault: int, opening: bool) -> GripPlan:
    """The MPC's plan for this tick: an opening gripper's (no QP) once let go with a releasing reference and
    no fault, else a solve. A fault hands the non-finite input to GripMPC, which falls back; its per-tick
    warning is kept to the first tick of a fault (the controller logs the fault once itself)."""
    quiet = _Quiet() if fault and was_fault else None
    mpc_log = logging.getLogger(type(mpc).__module__) if quiet else None
    if quiet:
        mpc_log.addFilter(quiet)
    try:
        x = np.full_like(x_est, np.nan) if fault == 3 else x_est
        if opening and not fault:  # the command is 0 whatever a QP would plan
            return mpc.open_plan(x)
        return mpc.solve(reference, load, x, last_command=u_prev)
    finally:
        if quiet:
            mpc_log.removeFilter(quiet)


def applied_command(
    plan: GripPlan,
    fault: int,
    let_go: bool,
    opening: bool,
    u_prev: float,
    last_load: np.ndarray,
    p: TickParams,
    mpc: GripMPC,
) -> tuple[float, float]:
    """The command [N] to apply and the no-slip floor [N] of this tick: the plan's first command, at least
    the floor (on a fault: the floor of the last valid load, and at least the last command), at most
    ``grip_max``; 0 while the gripper opens."""
    command = float(plan.command[0])
    if not math.isfinite(command):
        command = -math.inf
    floor = float(plan.no_slip_floor[0]) if not fault else math.nan  # GripMPC's floor of this load
    if not math.isfinite(floor):
        floor = 0.0 if let_go else float(mpc.no_slip_floor(last_load))
    # GripMPC keeps this already; held here from the state (so a fault falls back to the last valid load of
    # *this* state, whatever the solver saw last).
    command = max(command, floor, u_prev) if fault else max(command, floor)
    command = min(command, float(p.config.grip_max))  # saturated: the most the gripper can give
    if opening:
        # 0, not the MPC's first move: it keeps the lagging actuator's predicted grip >= 0, and so
        # squeezes the opening fingers again for a tick or two whenever the model undershoots
        command = 0.0
    return command, floor


def _stored(s, plan, command, floor, x_est, last_load, fault, let_go, p: TickParams) -> GripTickState:
    """``s`` with this tick's command, plan, estimate, prediction, load and status stored (no NaN or inf:
    GripMPC promises finite plans, and state must never hold one anyway)."""
    s.plan_command = np.array(plan.command, dtype=float)
    s.plan_command[0] = command
    s.plan_grip = np.array(plan.grip, dtype=float)
    s.plan_floor = np.array(plan.no_slip_floor, dtype=float)
    s.contacts = np.array(plan.contact_forces, dtype=float).reshape(p.contact_shape)
    # One sum for all four: NaN or inf anywhere makes it non-finite (a finite overflow only costs the no-op
    # replacement below), in four reductions instead of eight calls (the 120 Hz update)
    if not math.isfinite(
        float(s.plan_command.sum() + s.plan_grip.sum() + s.plan_floor.sum() + s.contacts.sum())
    ):
        s.plan_command = _finite(s.plan_command, command)
        s.plan_grip = _finite(s.plan_grip, command)
        s.plan_floor = _finite(s.plan_floor, floor)
        s.contacts = _finite(s.contacts, 0.0)
    s.estimate = np.array(x_est, dtype=float)
    s.load = last_load
    s.predicted = p.A @ x_est + p.B * command
    s.command = command
    lx, ly, lz = last_load.tolist()
    s.status = np.array(
        [
            STATUS_CODES.get(plan.status, _OTHER_STATUS),
            floor,
            float(plan.solve_time_s),
            fault,
            math.sqrt(lx * lx + ly * ly + lz * lz),
            float(getattr(plan, "iterations", 0)),
            s.let_go.share,
            float(let_go),
        ],
        dtype=float,
    )
    return s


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
    "FAULT_REASONS",
    "RELEASING_MARGIN",
    "STATUS_CODES",
    "STATUS_SIZE",
    "ControllerStatus",
    "GripTickState",
    "TickInputs",
    "TickParams",
    "anticipated_load",
    "applied_command",
    "controller_status",
    "count_overpowered",
    "grip_tick",
    "memory_layout",
    "recorded_held_load",
    "shaped_load",
    "tick_params",
    "with_torsion",
    "yield_to_taker",
]
