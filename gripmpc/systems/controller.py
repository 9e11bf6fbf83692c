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

import dataclasses as dc
import logging
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from gripmpc.control.grip_tick import (
    FAULT_REASONS,
    RELEASING_MARGIN,
    STATUS_CODES,
    STATUS_SIZE,
    ControllerStatus,
    GripTickState,
    TickInputs,
    anticipated_load,
    controller_status,
    count_overpowered,
    grip_tick,
    tick_params,
    with_torsion,
    yield_to_taker,
)
from gripmpc.control.let_go import LetGoConfig, LetGoState
from gripmpc.systems.lifetime import weak_callback

log = logging.getLogger(__name__)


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
    (8), 2 the memory, one vector: :class:`gripmpc.control.grip_tick.GripTickState` packed (the actuator-state
    prediction and estimate, the last valid load, the last plan, the held load, the let-go bookkeeping, the
    recent valid loads; see :meth:`state`). Each tick is :func:`gripmpc.control.grip_tick.grip_tick`, a
    Drake-free function of that state.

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
        # the settings, checked, and the MPC: QP and solver workspace built once (the only mutable attribute)
        self._params, self._mpc = tick_params(
            config,
            initial_grip=initial_grip,
            process_noise=process_noise,
            measurement_noise=measurement_noise,
            reference_lead=reference_lead,
            pull_axis=pull_axis,
            lift_axis=lift_axis,
            let_go=let_go,
            torsion_radius=torsion_radius,
            load_lead=load_lead,
        )
        self.period = self._params.period
        initial = GripTickState.initial(self._params)
        self._reference = self.DeclareVectorInputPort("grip_force_reference", self._params.horizon)
        self._wrench = self.DeclareVectorInputPort("wrench", 6)
        self._measured = self.DeclareVectorInputPort("grip_force_measured", 1)
        self._release = self.DeclareVectorInputPort("release", 1)  # optional: yields to a taker's pull
        self._command = self.DeclareDiscreteState(np.array([initial.command]))
        self._status = self.DeclareDiscreteState(initial.status)
        self._memory = self.DeclareDiscreteState(initial.pack_memory())
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareStateOutputPort("grip_force_command", self._command)
        # The allocator and the calc hold no reference to self (lifetime.weak_callback): a finished diagram
        # can be freed.
        self.DeclareAbstractOutputPort(
            "plan",
            AbstractValue.Make(controller_status(initial)).Clone,
            weak_callback(self._calc_plan),
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.DeclareStateOutputPort("status", self._status)

    @property
    def config(self):
        """A copy of the MPC settings in use."""
        return dc.replace(self._params.config)

    @property
    def mpc(self):
        """The wrapped :class:`gripmpc.control.GripMPC` (its workspace is a cache, not state)."""
        return self._mpc

    @property
    def observer_gain(self) -> np.ndarray:
        """(nx,) filter-form Kalman gain M used for the actuator-state correction."""
        return self._params.M.copy()

    def state(self, context) -> GripTickState:
        """The named memory (:class:`gripmpc.control.grip_tick.GripTickState`) in ``context`` (a copy)."""
        xd = context.get_discrete_state()
        return GripTickState.unpack(
            xd.value(self._command)[0],
            xd.value(self._status),
            xd.value(self._memory),
            self._params,
        )

    # -- the periodic update: the pure step on the unpacked state ------------------------------------------
    def _update(self, context, discrete_state) -> None:
        release = self._release.Eval(context)[0] if self._release.HasValue(context) else math.nan
        inputs = TickInputs(
            reference=self._reference.Eval(context),
            wrench=self._wrench.Eval(context),
            measured=float(self._measured.Eval(context)[0]),
            release=float(release),
        )
        before = self.state(context)
        after, plan = grip_tick(before, inputs, self._params, self._mpc)
        if after.fault and not before.fault:
            log.warning(
                "grip controller fault: %s; fallback command %.3f N (GripMPC %s: %s)",
                FAULT_REASONS[after.fault],
                after.command,
                plan.status,
                plan.reason,
            )
        elif before.fault and not after.fault:
            log.info("grip controller recovered from %r", FAULT_REASONS[before.fault])
        # set_value: one pybind call per group (get_mutable_vector + SetFromVector are two)
        discrete_state.set_value(self._command, [after.command])
        discrete_state.set_value(self._status, after.status)
        discrete_state.set_value(self._memory, after.pack_memory())

    def _count_overpowered(
        self, load: np.ndarray, measured: np.ndarray, hold: np.ndarray, progress: LetGoState
    ) -> LetGoState:
        """:func:`gripmpc.control.grip_tick.count_overpowered` with this controller's settings and MPC."""
        return count_overpowered(load, measured, hold, progress, self._params, self._mpc)

    # -- outputs -----------------------------------------------------------------------------------------
    def _calc_plan(self, context, value) -> None:
        value.set_value(controller_status(self.state(context)))


__all__ = [
    "ControllerStatus",
    "GripController",
    "LetGoConfig",
    "STATUS_CODES",
    "STATUS_SIZE",
    "FAULT_REASONS",
    # the load shaping, from gripmpc.control.grip_tick (importable from here as before)
    "RELEASING_MARGIN",
    "anticipated_load",
    "with_torsion",
    "yield_to_taker",
]
