"""A reactive human taker: reaches, grips in human time, takes the load it feels, withdraws, tugs or aborts.

Unlike :class:`gripmpc.sim.taker.ScriptedTaker` it does not know the baton's weight: it feels the load
through its fingers (the ``touch`` port) and its own hand (``hand_state``), so the outcome depends on the
giver's release. A giver that lets go before the taker's grip is firm lets the baton sink through its fingers
or drop; one that holds on too long gets pulled (a tug), or the baton is dragged through its fingers.

The numbers in :class:`HumanTakerConfig` come from the Handovers@RPL recording (the taker's grip passes 1 N
0.21 s before the grip crossing and reaches 90 % of a 34.5 N plateau 0.5 s after first touch; the interaction
force stays within a few N while both hold) and from the papers cited on each field.

The phase machine itself is :func:`gripmpc.sim.taker_step.taker_step` (numpy; no Drake), with the style
(:class:`HumanTakerConfig`) and the phases (:class:`TakerPhase`), imported here.
"""

import dataclasses as dc

import numpy as np
from pydrake.systems.framework import LeafSystem

from gripmpc.sim.taker_step import (
    PHASES,
    STYLE_RANGES,
    HumanTakerConfig,
    TakerInputs,
    TakerOutputs,
    TakerPhase,
    TakerState,
    grip_for_load,
    held_on_after_abort,
    taker_params,
    taker_step,
    validate_human_taker,
)

__all__ = [
    "PHASES",
    "STYLE_RANGES",
    "HumanTaker",
    "HumanTakerConfig",
    "TakerPhase",
    "grip_for_load",
    "held_on_after_abort",
    "validate_human_taker",
]


class HumanTaker(LeafSystem):
    """A human taker's hand that reacts to what it feels; see :class:`HumanTakerConfig` and
    :class:`TakerPhase`.

    Behaviour (one discrete update every ``period``): wait at start_x; at reach_start reach to the baton (x =
    -contact_push / stiffness: it bumps the baton) in reach_duration; close the fingers with close_force from
    close_lead before the reach ends (at most over its last 30 %); from the first touch the grip is
    ``clip(b + grip_gain * felt_load, 0, grip_strength)``, its own part b rising to grip_base with an
    S-shaped lag (90 % in rise_time), the load's part in phase with the felt load, and an upward feed-forward
    follows the felt vertical load (time constant load_time_constant, capped at carry_max). Once the grip is
    firm (firm_fraction of its target) it lifts by lift_height, and from the lift's end until the baton comes
    up with the hand its feed-forward rises at least at load_rate (it takes the load actively); once the felt
    load is >= carry_min and steady for dwell after the lift (or the lift is blocked for dwell) it withdraws
    by withdraw_distance, pulling with at most the pull force; while the hand lags its plan by more than that
    force's spring lead, the pull grows at tug_rate to pull_max and the plan waits for the hand (tugging while
    the hand stalls).
    With ``abort_time`` it lets go that long after its first contact (its support to 0 over abort_release,
    then, once the giver has the load, its grip, the fingers open and the hand goes back to start_x; a taker
    still carrying the load holds on) and, with ``config.return_after``, comes back and takes the baton again.

    The arm's stiffness and damping are the SAP implicit PD gains of the plant's carriage actuators: set them
    before Finalize with :attr:`pd_gains` (``add_handover_scene(..., taker_kp=kp, taker_kd=kd)``). The
    impedance acts on deviations from the plan only: like a person, who knows the inertia of their own arm
    ("Adaptive representation of dynamics during learning of a motor task", Shadmehr & Mussa-Ivaldi 1994),
    the taker feeds the plan's acceleration times ``moving_mass`` forward (reach, lift, abort and return; not
    the withdrawal, whose pull is capped), so its hand follows the reach and meets the baton where it aims
    instead of overshooting by up to ``m a / stiffness`` (about 10 mm for the default reach) and dragging it
    back.

    Input ports:
        hand_state: (10,) the plant's taker-instance state (q: x, y, z, left, right finger; then v in that
            order) [m, m/s]: proprioception.
        touch: (4,) the force [N] the baton exerts on the hand's fingers, in W (3), then the number of
            finger-baton contact points (see :class:`gripmpc.sim.contact.TakerTouch`).
    Output ports (all state: no direct feedthrough):
        desired_state: (10,) desired state [m, m/s] for the plant's taker ``desired_state`` input: carriage
            (x, y, z) of H in W, two finger entries (ignored), then the five velocities.
        actuation: (5,) [N] for the taker instance (x, y, z, left, right): the x and z carriages carry the
            plan's inertial force, the z carriage also the hand's weight plus the load feed-forward; the
            fingers squeeze (left -f, right +f) or are held open (+-open_force).
        grip_force: (1,) the commanded grip [N] per finger.
        phase: (1,) a :class:`TakerPhase` code.
    """

    def __init__(
        self,
        config: HumanTakerConfig | None = None,
        *,
        hand_weight: float = 0.5 * 9.81,
        moving_mass: tuple[float, float] = (0.9, 0.5),
        abort_time: float | None = None,
        period: float = 1.0 / 120.0,
    ):
        """Make the taker.

        Args:
            config: the style (default HumanTakerConfig()).
            hand_weight: weight [N] of the hand the z carriage carries (palm and fingers), >= 0: a person
                knows their own arm, not the object.
            moving_mass: (2,) masses [kg] the x and the z carriage accelerate (the hand with the carriages
                beneath it), >= 0: the arm's model of its own inertia, for the feed-forward of the plan's
                acceleration.
            abort_time: time [s] after the taker's first contact at which it lets go; None = never.
            period: update period [s] of the taker, > 0 (fixed: a finer plant step changes only the physics).

        Raises:
            ValueError: naming the field or argument that is out of range.
        """
        super().__init__()
        self._params = taker_params(
            config, hand_weight=hand_weight, moving_mass=moving_mass, abort_time=abort_time, period=period
        )
        self._config = self._params.config
        initial, at_rest = TakerState.initial(self._config), TakerOutputs.at_rest(self._params)
        self._hand_state = self.DeclareVectorInputPort("hand_state", 10)
        self._touch = self.DeclareVectorInputPort("touch", 4)
        self._memory = self.DeclareDiscreteState(initial.pack_memory())
        self._desired = self.DeclareDiscreteState(at_rest.desired_state)
        self._actuation = self.DeclareDiscreteState(at_rest.actuation)
        self._grip = self.DeclareDiscreteState(np.array([initial.grip]))
        self._phase = self.DeclareDiscreteState(np.array([float(initial.phase)]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._params.period, 0.0, self._update)
        self.DeclareStateOutputPort("desired_state", self._desired)
        self.DeclareStateOutputPort("actuation", self._actuation)
        self.DeclareStateOutputPort("grip_force", self._grip)
        self.DeclareStateOutputPort("phase", self._phase)

    @property
    def config(self) -> HumanTakerConfig:
        """A copy of the style."""
        return dc.replace(self._config)

    @property
    def pd_gains(self) -> tuple[float, float]:
        """(kp [N/m], kd [N s/m]) for the taker's carriage actuators: the arm's stiffness and damping."""
        return self._config.stiffness, self._config.damping

    def _update(self, context, discrete_state):
        xd = context.get_discrete_state()  # one call, then a read-only view per group
        state = TakerState.unpack(xd.value(self._phase)[0], xd.value(self._grip)[0], xd.value(self._memory))
        q_v, touch = self._hand_state.Eval(context), self._touch.Eval(context)
        inputs = TakerInputs(
            time=context.get_time(),
            hand_position=q_v[0:3:2],  # (x, z): entries 0 and 2 (a slice: no fancy-index copy)
            hand_velocity=q_v[5:8:2],  # entries 5 and 7
            touch_force=touch[:3],
            touch_points=touch[3],
        )
        after, outputs = taker_step(state, inputs, self._params)
        discrete_state.set_value(self._memory, after.pack_memory())
        discrete_state.set_value(self._desired, outputs.desired_state)
        discrete_state.set_value(self._actuation, outputs.actuation)
        discrete_state.get_mutable_value(self._grip)[0] = after.grip
        discrete_state.get_mutable_value(self._phase)[0] = float(after.phase)
