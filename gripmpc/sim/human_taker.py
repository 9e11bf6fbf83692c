"""A reactive human taker: reaches, grips in human time, takes the load it feels, withdraws, tugs or aborts.

Unlike :class:`gripmpc.sim.taker.ScriptedTaker` it does not know the baton's weight: it feels the load
through its fingers (the ``touch`` port) and its own hand (``hand_state``), so the outcome depends on the
giver's release. A giver that lets go before the taker's grip is firm lets the baton sink through its fingers
or drop; one that holds on too long gets pulled (a tug), or the baton is dragged through its fingers.

The numbers in :class:`HumanTakerConfig` come from the Handovers@RPL recording (the taker's grip passes 1 N
0.21 s before the grip crossing and reaches 90 % of a 34.5 N plateau 0.5 s after first touch; the interaction
force stays within a few N while both hold) and from the papers cited on each field.
"""

import dataclasses as dc
import enum
import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from gripmpc.sim.taker import _min_jerk, _min_jerk_acceleration


class TakerPhase(enum.IntEnum):
    """Codes of the ``phase`` output of :class:`HumanTaker`."""

    WAITING = 0  # open, at start_x, until reach_start
    REACHING = 1  # the hand moves in to the baton (minimum jerk), fingers open
    CLOSING = 2  # fingers close with close_force; after first touch the grip rises until it is firm
    TAKING = 3  # grip firm: lifts by lift_height and takes the load (what it feels, and after the lift at
    # load_rate until the baton comes up with the hand), until it feels it carries it (or its lift is blocked)
    WITHDRAWING = 4  # moves away by withdraw_distance, pulling with at most the current pull force
    TUGGING = 5  # withdrawing, but the baton does not come (the hand stalls): the pull grows to pull_max
    ABORTING = 6  # hands the baton back: its support falls to 0 over abort_release while its grip follows the
    # load it feels; once the giver has the load again (felt < carry_min / 2) its grip falls to 0 over
    # abort_release, the fingers open and the hand goes back to start_x; if nobody takes the load, it holds
    # on (TAKING again: it takes the baton after all)
    RETURNING = 7  # after an abort: reaches in again (then closes and takes the baton as before)
    DONE = 8  # withdrawn and holding


PHASES = {int(p): p.name.lower() for p in TakerPhase}
"""Phase code -> name, as reported by the ``phase`` output."""


@dc.dataclass
class HumanTakerConfig:
    """A human taker's style. Times are simulation times [s] or durations [s]; positions are of the hand's
    grasp frame H in W [m]; forces are per finger for grips and on the hand for loads [N].

    The default taker waits at ``start_x``, reaches in from 0.5 s for 0.5 s, touches at about 1.06 s, and with
    a well-timed release has withdrawn with the baton before 3 s. Ranges in the comments are those of people
    (where a source gives them) or the range in which the model behaves like one.
    """

    start_x: float = 0.25  # where the hand waits and withdraws to on an abort, along +x_W [m]
    grasp_height: float = -0.15  # z of H while grasping [m] (the baton's lower half)
    open_width: float = 0.045  # |y| of each open finger's pad face from H [m]
    reach_start: float = 0.5  # the hand starts moving in [s]
    # Duration of the minimum-jerk reach to the baton [s]; 0.3-0.8, fast to slow (handovers last ~0.5 s:
    # Chan et al., "Grip forces and load forces in handovers", HRI 2012).
    reach_duration: float = 0.5
    # Endpoint stiffness of the arm [N/m] = the SAP PD gain of the carriage (see HumanTaker.pd_gains): a few
    # hundred N/m relaxed, several-fold with co-contraction, 200-2000 ("Neural, mechanical, and geometric
    # factors subserving arm posture in humans", Mussa-Ivaldi, Hogan & Bizzi 1985; "The central nervous system
    # stabilizes unstable dynamics by learning optimal impedance", Burdet et al. 2001).
    stiffness: float = 500.0
    # Viscous damping of the arm [N s/m], the PD's d gain: an estimate, near critical for the hand's own
    # ~1 kg at mid stiffness (2 sqrt(k m) = 45 N s/m at 500 N/m); 20-80.
    damping: float = 40.0
    open_force: float = 5.0  # force [N] that holds each finger open (or opens it)
    close_force: float = 0.8  # squeeze [N] per finger while the fingers close, before they touch; 0.3-2
    # The fingers start closing this long before the reach ends [s] (pre-shaping), at most over its last 30 %:
    # the hand's aperture peaks at about 70 % of a reach and closes in time to touch the object as the reach
    # ends ("The timing of natural prehension movements", Jeannerod 1984). A fast reach's fingers that closed
    # a fixed 0.15 s before its end touched the baton while the hand was still 8 mm short of its aim, and the
    # hand settled there, off the baton's axis.
    close_lead: float = 0.15
    # People bump what they grasp: the reach aims contact_push / stiffness past the baton's axis, so the hand
    # presses the baton towards the giver with about this force [N] as it touches, and then settles where it
    # touched over rise_time while it grips (no force left along the handover axis). 0.5-2.5; the interaction
    # force along the handover axis in the Handovers@RPL sample
    # spans -2.55 ... +1.00 N while both hold.
    contact_push: float = 1.0
    # Time [s] in which the grip's own part (grip_base, below) covers 90 % of its rise from the closing
    # fingers' squeeze: an S-shaped, critically damped second-order rise (natural frequency 3.89 /
    # rise_time); 0.3-0.6 (Handovers@RPL: 1 N -> 90 % of the 34.5 N plateau in about 0.5 s, while the load
    # moves over to the taker). The part that follows the load follows the felt load without a further lag.
    rise_time: float = 0.4
    firm_fraction: float = 0.8  # the grip is "firm" at this fraction of its target, (0, 1]; 0.7-0.95
    # grip = clip(grip_base + grip_gain * felt load, 0, grip_strength) [N] per finger: grip-load coupling
    # with a safety margin (Chan et al. HRI 2012; Handovers@RPL fit: taker grip ~ -2.9 + 50.2 s with s its
    # load share, 30-38 N at 0.8 kg), the grip_base part rising over rise_time from the first touch, the
    # load's part in phase with the felt load: grip and load force rise and fall together in a grasp
    # (Johansson & Westling 1984, below) and the fit's grip is linear in the load share of the same instant.
    # A rise_time lag on the load's part too let a lift or a giver's release outrun the grip: a 1.67 kg
    # baton slid 10.5 mm through a 20 N pinch whose target was already 42 N.
    grip_base: float = 20.0  # [N] grip with no load felt; 10-25
    grip_gain: float = 1.8  # [N grip per N of felt vertical load]; 1-3 (0.8 kg -> 34 N)
    grip_strength: float = 60.0  # most the fingers squeeze [N]; 8-100 (weak takers ~8, strong 60-100)
    # Time constant [s] of the felt-load filter and of its rate estimate: tactile afferents and the grip's
    # automatic response act within ~0.1 s ("Roles of glabrous skin receptors and sensorimotor memory in
    # automatic control of precision grip", Johansson & Westling 1984); 0.02-0.1.
    felt_time_constant: float = 0.05
    # Time constant [s] with which the upward feed-forward follows the felt vertical load (the hand does not
    # sag under what it takes), from the first touch on, tugs included (a person who pulls still holds up what
    # it feels); 0.1-0.2.
    load_time_constant: float = 0.15
    # Largest vertical load [N] its feed-forward takes up (~2 kg one-handed); 20-40. Not less than the
    # heaviest baton handed over (2 kg, 19.6 N): a taker whose feed-forward tops out below the baton's weight
    # never takes its load, and with the felt load steady withdraws and tugs while the giver still carries a
    # third of it (of 1000 runs drawn down to 10 N, four such ended stuck twice, yanked and dropped); a
    # one-handed carry of 2 kg is within an adult's strength.
    carry_max: float = 20.0
    # People take an object's load actively: the taker's load force rises while the giver's falls (Mason &
    # MacKenzie 2005, "Grip forces when passing an object to a partner"), at a rate of their own, not only as
    # much as a lift presses the arm's spring. From the end of its lift (the lift takes load through the
    # spring) until the baton comes up with the hand (below), while it takes, withdraws or tugs, its
    # feed-forward rises at least at load_rate [N/s]. Without it a compliant arm with a small lift takes the
    # load only through the lift's spring (stiffness * lift / load_time_constant: 1.5 N/s at 220 N/m and 1 mm)
    # and never carries it. The sample's taker takes 0.8 kg in about 0.43 s of shared hold (~18 N/s); 8-40;
    # 0 = through the lift only.
    load_rate: float = 15.0
    # The baton has come up with the hand once the hand rises at >= stall_speed or stands came_rise [m] above
    # its plan (a stiff arm rises slowly: its support then exceeds the load); 0.0005-0.003.
    came_rise: float = 0.001
    lift_height: float = 0.01  # once firm, the hand's target rises by this [m]; 0-0.05 (lift-first 0.03-0.05)
    lift_duration: float = 0.3  # [s] of the minimum-jerk lift; 0.2-0.5
    # It feels it carries the baton once the felt vertical load is >= carry_min [N] and |d load/dt| <=
    # steady_rate [N/s] for dwell [s] (after the lift): it never knows the true weight. It also withdraws
    # (and will tug) once its lift is blocked: after the lift the hand stays more than lift_height / 2 below
    # its target, slower than stall_speed, with the felt load no longer rising (|d load/dt| <= steady_rate:
    # it takes no more of the load), for dwell (the giver still holds the baton).
    carry_min: float = 2.0  # [N]; 1-4
    steady_rate: float = 3.0  # [N/s]; 1-10
    dwell: float = 0.2  # [s]; 0.1-0.4
    withdraw_distance: float = 0.15  # the hand moves this far along +x_W with the baton [m]; 0.1-0.3
    withdraw_duration: float = 0.6  # [s] of the minimum-jerk withdrawal (and of the withdrawal on an abort)
    # While withdrawing, the arm pulls the hand along +x_W with at most the pull force [N], which starts at
    # pull_start; while the hand lags its plan by more than that force's spring lead (pull / stiffness) the
    # pull grows at tug_rate [N/s] up to pull_max, and the plan waits for the hand (it leads it by that lead,
    # no more), so a hand that is let go moves on from where it was held. The hand is "tugging" while it
    # lags so and moves slower than stall_speed [m/s]: the baton does not come. Human-human pulls while both
    # hold stay within a few N (Handovers@RPL: -2.55 ... +1.00 N along the handover axis at 0.8 kg).
    pull_start: float = 2.0  # [N]; 1-5
    tug_rate: float = 10.0  # [N/s]; 5-30
    pull_max: float = 15.0  # [N]; 5-30
    stall_speed: float = 0.02  # [m/s]; 0.01-0.05
    # On abort the upward support falls to 0 over this [s] (minimum jerk), and so does the grip, once the felt
    # load shows that the giver has the baton again (below carry_min / 2): like putting an object down, the
    # grip is released only once the load has gone from the fingers, and until then it follows the load it
    # feels (grip and load force fall together; Johansson & Westling 1984, above). A taker who still feels the
    # load once its support is gone (the giver has let go) does not open its hand: it holds on and takes the
    # baton. 0.05-0.3
    abort_release: float = 0.1
    # After an abort the hand comes back this long [s] after the abort (and no sooner than abort_release after
    # the giver took the load back: a taker nobody took the load from holds on), reaches and takes the baton
    # again; None (YAML null) = it does not come back.
    return_after: float | None = None


STYLE_RANGES: dict[str, tuple[float, float]] = {
    "reach_duration": (0.3, 0.8),  # [s]
    "stiffness": (200.0, 2000.0),  # [N/m]
    "damping": (20.0, 80.0),  # [N s/m]
    "close_force": (0.3, 2.0),  # [N]
    "contact_push": (0.5, 2.5),  # [N]
    "rise_time": (0.3, 0.6),  # [s]
    "firm_fraction": (0.7, 0.95),  # [1]
    "grip_base": (10.0, 25.0),  # [N]
    "grip_gain": (1.0, 3.0),  # [N/N]
    "grip_strength": (8.0, 100.0),  # [N]
    "felt_time_constant": (0.02, 0.1),  # [s]
    "load_time_constant": (0.1, 0.2),  # [s]
    "carry_max": (20.0, 40.0),  # [N]
    "load_rate": (8.0, 40.0),  # [N/s]
    "came_rise": (0.0005, 0.003),  # [m]
    "lift_height": (0.0, 0.05),  # [m]
    "lift_duration": (0.2, 0.5),  # [s]
    "carry_min": (1.0, 4.0),  # [N]
    "steady_rate": (1.0, 10.0),  # [N/s]
    "dwell": (0.1, 0.4),  # [s]
    "withdraw_distance": (0.1, 0.3),  # [m]
    "pull_start": (1.0, 5.0),  # [N]
    "tug_rate": (5.0, 30.0),  # [N/s]
    "pull_max": (5.0, 30.0),  # [N]
    "stall_speed": (0.01, 0.05),  # [m/s]
    "abort_release": (0.05, 0.3),  # [s]
}
"""Field of :class:`HumanTakerConfig` -> (lo, hi): the range its comment documents, in the field's unit (that
of people where a source gives it, else the range in which the model behaves like one). The shipped
robustness campaign draws every one of them over its whole range."""


def grip_for_load(config: HumanTakerConfig, felt_load: float) -> float:
    """The grip [N per finger] the taker's grip-load coupling aims for at a felt vertical load [N]:
    ``clip(grip_base + grip_gain * max(felt_load, 0), 0, grip_strength)``."""
    c = config
    grip = float(c.grip_base + c.grip_gain * max(felt_load, 0.0))
    return min(max(grip, 0.0), float(c.grip_strength))  # np.clip of a scalar (NaN kept), without numpy


def held_on_after_abort(phase) -> bool:
    """Whether a logged ``phase`` series (:class:`TakerPhase` codes, (n,)) shows an abort that the taker
    could not complete: it went from aborting back to taking (nobody took the load back; it kept the baton).
    """
    codes = np.rint(np.asarray(phase, dtype=float)).astype(int)
    after = codes[1:][codes[:-1] == TakerPhase.ABORTING]
    return bool(np.any(after == TakerPhase.TAKING))


def validate_human_taker(config: HumanTakerConfig, abort_time: float | None) -> None:
    """Check a human taker's style and abort time.

    Args:
        config: the style.
        abort_time: time [s] after the taker's first contact at which it aborts, or None.

    Raises:
        ValueError: naming the field (``taker.human.<field>``) or ``abort_time`` that is out of range.
    """
    for f in dc.fields(config):
        value = getattr(config, f.name)
        if value is None and f.name == "return_after":
            continue
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"taker.human.{f.name}: expected a finite number, got {value!r}")
    positive = (
        "stiffness",
        "open_force",
        "rise_time",
        "felt_time_constant",
        "load_time_constant",
        "came_rise",
    )
    for name in positive:
        if getattr(config, name) <= 0:
            raise ValueError(f"taker.human.{name}: expected a value > 0, got {getattr(config, name)}")
    for f in dc.fields(config):
        value = getattr(config, f.name)
        if f.name not in positive + ("start_x", "grasp_height") and value is not None and value < 0:
            raise ValueError(f"taker.human.{f.name}: expected a value >= 0, got {value}")
    if not 0 < config.firm_fraction <= 1:
        raise ValueError(f"taker.human.firm_fraction: expected 0 < value <= 1, got {config.firm_fraction}")
    if config.pull_max < config.pull_start:
        raise ValueError(
            f"taker.human.pull_max: expected >= pull_start ({config.pull_start} N), got {config.pull_max}"
        )
    if abort_time is not None and not (
        isinstance(abort_time, int | float) and math.isfinite(abort_time) and abort_time >= 0
    ):
        raise ValueError(f"abort_time: expected None or a finite value >= 0 [s], got {abort_time!r}")


# Entries of the behaviour memory (discrete state group); times are simulation times [s], NaN = not yet.
_T0, _T, _P0X, _P0Z, _P1X, _P1Z = range(6)  # the plan's current minimum-jerk segment (x, z) of H in W [m]
_FELT = 6  # filtered felt vertical load [N] (downward on the fingers)
_RATE = 7  # filtered rate of the felt load [N/s]
_STEADY_SINCE = 8  # time since which the felt load has been steady (NaN while not)
_FF = 9  # upward feed-forward [N] on the z carriage, above the hand's own weight
_PULL = 10  # current pull force [N]: cap of stiffness * lead while withdrawing
_T_FIRST = 11  # first contact ever (the abort clock)
_T_TOUCH = 12  # first contact of the current grasp (NaN while the fingers have not touched)
_T_ABORT = 13  # time of the abort
_GRIP0, _FF0 = 14, 15  # grip once the giver took the load back, feed-forward at the abort (fall from there)
_GRIP_RATE = 16  # d grip / dt [N/s] of the second-order grip rise
_BLOCKED_SINCE = 17  # time since which the hand has stayed below its lifted target, stalled (NaN while not)
_T_GIVEN = 18  # time at which the aborting taker felt the giver take the load back (NaN until then)
_T_CAME = 19  # time at which the baton first came up with the grasping hand (NaN until then)
_V0X, _V0Z, _A0X, _A0Z = 20, 21, 22, 23  # the plan's (x, z) velocity [m/s], inertial force [N] at the abort
_GB = 24  # the grip's own part [N], rising to grip_base in human time; the load's part follows the felt load
_N_MEMORY = 25

_CLOSE_LAST = 0.3  # the fingers close over at most this last fraction of a reach (see close_lead)
_RISE_90 = 3.8897  # x with (1 + x) exp(-x) = 0.1: a critically damped step reaches 90 % at omega t = x

_GRASPING = (TakerPhase.TAKING, TakerPhase.WITHDRAWING, TakerPhase.TUGGING, TakerPhase.DONE)
_LOADING = (TakerPhase.TAKING, TakerPhase.WITHDRAWING, TakerPhase.TUGGING)  # its load rises at load_rate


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
        self._config = dc.replace(config or HumanTakerConfig())
        validate_human_taker(self._config, abort_time)
        if not (np.isfinite(hand_weight) and hand_weight >= 0):
            raise ValueError(f"hand_weight: expected a finite value >= 0 [N], got {hand_weight}")
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period: expected a finite value > 0 [s], got {period}")
        mass = np.asarray(moving_mass, dtype=float)
        if mass.shape != (2,) or not (np.isfinite(mass).all() and (mass >= 0).all()):
            raise ValueError(f"moving_mass: expected two finite masses >= 0 [kg] (x, z), got {moving_mass!r}")
        self._hand_weight = float(hand_weight)
        self._moving_mass = mass
        self._abort_time = None if abort_time is None else float(abort_time)
        self._period = float(period)
        c = self._config
        # Exact one-period transition of the grip's critically damped lag (error to the target, its rate),
        # for a target held over the period: exp(A dt) with A = [[0, 1], [-w^2, -2 w]].
        w, dt = _RISE_90 / c.rise_time, self._period
        self._grip_step = math.exp(-w * dt) * np.array([[1 + w * dt, dt], [-(w**2) * dt, 1 - w * dt]])
        self._hand_state = self.DeclareVectorInputPort("hand_state", 10)
        self._touch = self.DeclareVectorInputPort("touch", 4)
        start = np.array([c.start_x, c.grasp_height])
        memory = np.full(_N_MEMORY, np.nan)
        memory[[_T0, _T]] = 0.0
        memory[[_P0X, _P0Z]] = memory[[_P1X, _P1Z]] = start
        memory[[_FELT, _RATE, _FF, _GRIP0, _FF0, _GRIP_RATE, _V0X, _V0Z, _A0X, _A0Z, _GB]] = 0.0
        memory[_PULL] = c.pull_start
        self._memory = self.DeclareDiscreteState(memory)
        self._desired = self.DeclareDiscreteState(self._desired_state(start, np.zeros(2)))
        self._actuation = self.DeclareDiscreteState(self._actuation_of(0.0, 0.0, squeeze=False))
        self._grip = self.DeclareDiscreteState(1)
        self._phase = self.DeclareDiscreteState(np.array([float(TakerPhase.WAITING)]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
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

    def _desired_state(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(10,) desired state from the (x, z) position [m] and velocity [m/s] of H (y = 0, no fingers)."""
        return np.array([p[0], 0.0, p[1], 0.0, 0.0, v[0], 0.0, v[1], 0.0, 0.0])

    def _actuation_of(self, feed_forward: float, grip: float, *, squeeze: bool) -> np.ndarray:
        """(5,) actuation: z carries the hand's weight + feed_forward [N]; fingers squeeze ``grip`` or open"""
        f = grip if squeeze else -self._config.open_force
        return np.array([0.0, 0.0, self._hand_weight + feed_forward, -f, f])

    def _coupled_grip(self, m: np.ndarray, felt: float) -> float:
        """One period of the grip-load coupling [N]: its own part (memory ``_GB``) a period further along its
        S-shaped rise to grip_base, plus grip_gain times the felt load [N], within [0, grip_strength]."""
        c = self._config
        error, m[_GRIP_RATE] = self._grip_step @ [m[_GB] - c.grip_base, m[_GRIP_RATE]]
        m[_GB] = c.grip_base + error
        grip = float(m[_GB] + c.grip_gain * max(felt, 0.0))
        return min(max(grip, 0.0), float(c.grip_strength))  # np.clip of a scalar (NaN kept)

    @staticmethod
    def _plan(m: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The plan's (x, z) position [m] and velocity [m/s] of H at time t on the current segment."""
        s, ds = _min_jerk(t, m[_T0], m[_T])
        delta = m[[_P1X, _P1Z]] - m[[_P0X, _P0Z]]
        return m[[_P0X, _P0Z]] + delta * float(s), delta * float(ds)

    def _plan_inertial_force(self, m: np.ndarray, t: float) -> np.ndarray:
        """The (x, z) inertial force [N] of the plan's acceleration at time t (fed forward): moving_mass a."""
        delta = m[[_P1X, _P1Z]] - m[[_P0X, _P0Z]]
        return self._moving_mass * delta * _min_jerk_acceleration(t, m[_T0], m[_T])

    @staticmethod
    def _wait_for_hand(m: np.ndarray, t: float, x: float) -> None:
        """Re-time the current segment (later only) so that its x at time t is ``x`` [m]."""
        span = m[_P1X] - m[_P0X]
        if span <= 0 or m[_T] <= 0:
            return
        fraction = float(np.clip((x - m[_P0X]) / span, 0.0, 1.0))
        lo, hi = 0.0, 1.0  # the blend rises monotonically over the segment: bisect for its phase
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if _min_jerk(mid, 0.0, 1.0)[0] < fraction else (lo, mid)
        m[_T0] = max(m[_T0], t - lo * m[_T])

    @staticmethod
    def _segment(m: np.ndarray, t0: float, duration: float, p0: np.ndarray, p1: np.ndarray) -> None:
        m[[_T0, _T, _P0X, _P0Z, _P1X, _P1Z]] = [t0, duration, p0[0], p0[1], p1[0], p1[1]]

    def _update(self, context, discrete_state):
        c, dt = self._config, self._period
        t = context.get_time()
        q_v = self._hand_state.Eval(context)
        hand, v_hand = q_v[[0, 2]], q_v[[5, 7]]
        touch = self._touch.Eval(context)
        m = context.get_discrete_state(self._memory).get_value().copy()
        phase = TakerPhase(int(context.get_discrete_state(self._phase).GetAtIndex(0)))
        grip = context.get_discrete_state(self._grip).GetAtIndex(0)

        # What the fingers feel: the downward load, filtered, its rate, and whether it is steady.
        a_felt = 1.0 - math.exp(-dt / c.felt_time_constant)
        felt = m[_FELT] + a_felt * (-touch[2] - m[_FELT])
        m[_RATE] += a_felt * ((felt - m[_FELT]) / dt - m[_RATE])
        m[_FELT] = felt
        if felt >= c.carry_min and abs(m[_RATE]) <= c.steady_rate:
            m[_STEADY_SINCE] = t if np.isnan(m[_STEADY_SINCE]) else m[_STEADY_SINCE]
        else:
            m[_STEADY_SINCE] = np.nan
        touching = touch[3] > 0
        if touching and np.isnan(m[_T_FIRST]):
            m[_T_FIRST] = t
        if touching and np.isnan(m[_T_TOUCH]) and phase in (TakerPhase.CLOSING, *_GRASPING):
            m[_T_TOUCH] = t
            m[_GB] = grip  # the grip's own part starts from the closing fingers' squeeze
            if phase == TakerPhase.CLOSING:  # the bump is over: the hand settles where it touched as it grips
                self._segment(m, t, c.rise_time, self._plan(m, t)[0], np.array([hand[0], c.grasp_height]))
        target = grip_for_load(c, felt)
        plan, _ = self._plan(m, t)
        plan_done = t >= m[_T0] + m[_T]
        came = v_hand[1] >= c.stall_speed or hand[1] - plan[1] >= c.came_rise  # it carries more than the load
        if phase in _GRASPING and np.isnan(m[_T_CAME]) and came:
            m[_T_CAME] = t  # the baton comes up with the hand: the giver has let go of it
        blocked = (
            phase == TakerPhase.TAKING
            and plan_done
            and plan[1] - hand[1] > 0.5 * c.lift_height
            and abs(v_hand[1]) < c.stall_speed
            and abs(m[_RATE]) <= c.steady_rate  # it no longer takes load: the giver holds the baton back
        )
        if blocked:
            m[_BLOCKED_SINCE] = t if np.isnan(m[_BLOCKED_SINCE]) else m[_BLOCKED_SINCE]
        else:
            m[_BLOCKED_SINCE] = np.nan

        # Phase transitions (at most one per tick, except the abort, which overrides).
        if phase == TakerPhase.WAITING and t >= c.reach_start:
            phase = TakerPhase.REACHING
            self._segment(
                m, t, c.reach_duration, plan, np.array([-c.contact_push / c.stiffness, c.grasp_height])
            )
        elif phase in (TakerPhase.REACHING, TakerPhase.RETURNING) and t >= m[_T0] + m[_T] - min(
            c.close_lead, _CLOSE_LAST * m[_T]
        ):
            phase = TakerPhase.CLOSING  # the reach goes on to its end and holds there
        elif phase == TakerPhase.CLOSING and not np.isnan(m[_T_TOUCH]) and grip >= c.firm_fraction * target:
            phase = TakerPhase.TAKING
            self._segment(m, t, c.lift_duration, plan, plan + [0.0, c.lift_height])
        elif (
            phase == TakerPhase.TAKING
            and plan_done
            and (t - m[_STEADY_SINCE] >= c.dwell or t - m[_BLOCKED_SINCE] >= c.dwell)  # False while NaN
        ):
            phase = TakerPhase.WITHDRAWING
            m[_PULL] = c.pull_start
            self._segment(m, t, c.withdraw_duration, plan, plan + [c.withdraw_distance, 0.0])
        elif phase in (TakerPhase.WITHDRAWING, TakerPhase.TUGGING):
            # The hand is held back once the spring would pull it harder than the pull force (a hand that
            # the plan waits for, below, leads by exactly that: it is still held back).
            capped = (plan[0] - hand[0]) * c.stiffness >= m[_PULL] * (1.0 - 1e-9)
            if capped:  # it pulls harder the longer it is held, and the plan waits for the hand: it leads
                # the hand by the pull's spring lead, no more (a person does not plan ahead of a held hand)
                m[_PULL] = min(m[_PULL] + c.tug_rate * dt, c.pull_max)
                self._wait_for_hand(m, t, hand[0] + m[_PULL] / c.stiffness)
            if capped and abs(v_hand[0]) < c.stall_speed:
                phase = TakerPhase.TUGGING
            elif capped or not plan_done:
                phase = TakerPhase.WITHDRAWING
            else:
                phase = TakerPhase.DONE
        elif (
            phase == TakerPhase.ABORTING
            and np.isnan(m[_T_GIVEN])
            and t >= m[_T_ABORT] + c.abort_release + 3.0 * c.felt_time_constant
        ):
            # Its support is gone, the felt load has settled, and it still feels the load: nobody holds the
            # baton but its fingers. It holds on where the hand is (its abort is spent) and takes the baton.
            phase = TakerPhase.TAKING
            self._segment(m, t, c.lift_duration, plan, plan)
        elif (
            phase == TakerPhase.ABORTING
            and c.return_after is not None
            and not np.isnan(m[_T_GIVEN])  # the giver has the load (max() would skip a NaN and return)
            and t >= max(m[_T_ABORT] + c.return_after, m[_T_GIVEN] + c.abort_release)
        ):
            phase = TakerPhase.RETURNING
            m[[_T_TOUCH, _T_CAME, _FF, _GRIP_RATE]] = np.nan, np.nan, 0.0, 0.0
            grip = 0.0
            self._segment(
                m, t, c.reach_duration, hand, np.array([-c.contact_push / c.stiffness, c.grasp_height])
            )
        if (
            self._abort_time is not None
            and np.isnan(m[_T_ABORT])
            and not np.isnan(m[_T_FIRST])
            and t >= m[_T_FIRST] + self._abort_time
        ):
            phase = TakerPhase.ABORTING
            m[[_T_ABORT, _FF0]] = t, m[_FF]
            m[[_V0X, _V0Z]] = self._plan(m, t)[1]
            m[[_A0X, _A0Z]] = self._plan_inertial_force(m, t)
            # The arm relaxes while it hands the load back: its target comes to where the hand is (a lift or a
            # pull that the giver held back lets go with the support), and the plan's velocity and inertial
            # force at the abort fall to 0 with the support (below): the hand's force stays continuous.
            self._segment(m, t, c.abort_release, plan, hand)
        if phase == TakerPhase.ABORTING and np.isnan(m[_T_GIVEN]) and m[_FELT] < 0.5 * c.carry_min:
            m[[_T_GIVEN, _GRIP0]] = t, grip  # the giver has the load: let go of the baton, then withdraw
            back = np.array([c.start_x, c.grasp_height])
            self._segment(m, t + c.abort_release, c.withdraw_duration, self._plan(m, t)[0], back)

        # Grip and feed-forward for the period that starts now.
        squeeze = True
        if phase == TakerPhase.ABORTING:
            m[_FF] = m[_FF0] * (1.0 - float(_min_jerk(t, m[_T_ABORT], c.abort_release)[0]))
            if np.isnan(m[_T_GIVEN]):  # the load is still in its fingers: the grip follows it, as in a grasp
                grip = self._coupled_grip(m, felt)
            else:  # the giver has it: the fingers let go
                grip = m[_GRIP0] * (1.0 - float(_min_jerk(t, m[_T_GIVEN], c.abort_release)[0]))
                squeeze = grip > 0
        elif phase in (TakerPhase.CLOSING, *_GRASPING) and not np.isnan(m[_T_TOUCH]):
            grip = self._coupled_grip(m, felt)
            a_load = 1.0 - math.exp(-dt / c.load_time_constant)
            ff = m[_FF] + a_load * (felt - m[_FF])
            lifting = phase == TakerPhase.TAKING and not plan_done  # the lift itself takes load
            if phase in _LOADING and not lifting and np.isnan(m[_T_CAME]):  # then it takes the load
                ff = max(ff, m[_FF] + c.load_rate * dt)  # actively until the baton comes
            m[_FF] = float(np.clip(ff, 0.0, c.carry_max))
        elif phase == TakerPhase.CLOSING:
            grip = c.close_force
        else:  # waiting, reaching, returning: open
            grip, squeeze = 0.0, False

        # The impedance's target: the plan; while withdrawing, where the plan would pull the hand (along +x_W)
        # harder than the pull force, the spring's lead is that force and the damper follows the hand: the
        # pull force exactly, continuous as the hand catches up with its plan; a hand that runs ahead of the
        # plan is braked by the whole impedance.
        p, v = self._plan(m, t)
        # The plan's inertial force, fed forward; not while withdrawing, where the arm pulls the baton with
        # at most the pull force (a feed-forward would add to it while the giver still holds)
        a = self._plan_inertial_force(m, t)
        if phase == TakerPhase.ABORTING and np.isnan(m[_T_GIVEN]):  # the motion at the abort dies away
            still = 1.0 - float(_min_jerk(t, m[_T_ABORT], c.abort_release)[0])
            v, a = m[[_V0X, _V0Z]] * still, m[[_A0X, _A0Z]] * still
        if phase in (TakerPhase.WITHDRAWING, TakerPhase.TUGGING, TakerPhase.DONE):
            a[:] = 0.0
            if c.stiffness * (p[0] - hand[0]) + c.damping * (v[0] - v_hand[0]) > m[_PULL]:
                p[0], v[0] = hand[0] + m[_PULL] / c.stiffness, v_hand[0]

        discrete_state.get_mutable_vector(self._memory).SetFromVector(m)
        discrete_state.get_mutable_vector(self._desired).SetFromVector(self._desired_state(p, v))
        actuation = self._actuation_of(m[_FF], grip, squeeze=squeeze)
        actuation[[0, 2]] += a
        discrete_state.get_mutable_vector(self._actuation).SetFromVector(actuation)
        discrete_state.get_mutable_vector(self._grip).SetAtIndex(0, grip)
        discrete_state.get_mutable_vector(self._phase).SetAtIndex(0, float(phase))
