"""The simulated human taker's phase machine as a plain function of a named state (numpy; no Drake).

:class:`gripmpc.sim.human_taker.HumanTaker` is the Drake adapter of :func:`taker_step`: every period it
unpacks a :class:`TakerState` from its discrete state (:meth:`TakerState.unpack`), steps, and packs it back
(:meth:`TakerState.pack_memory`). Its docstring gives the behaviour; :class:`HumanTakerConfig` the style and
its sources; :class:`TakerPhase` the phases. One step is, in this order: what the fingers feel
(:func:`feel`, :func:`note_touch`), what the hand shows of the baton (:func:`watch_the_baton`), at most one
phase transition (:data:`TRANSITIONS`), the abort (:func:`abort`, :func:`notice_given_back`), the grip and
the upward support for the period that starts now (:func:`grip_and_support`) and the impedance's target
(:func:`impedance_target`).
"""

from __future__ import annotations

import dataclasses as dc
import enum
import math
import operator

import numpy as np


class TakerPhase(enum.IntEnum):
    """Codes of the ``phase`` output of :class:`gripmpc.sim.human_taker.HumanTaker`."""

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
    return clip(float(c.grip_base + c.grip_gain * max(felt_load, 0.0)), 0.0, float(c.grip_strength))


def clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of a scalar (the same result, NaN and the sign of a zero kept), without numpy's ~5 µs."""
    return min(max(x, lo), hi)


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
        raise ValueError(f"taker.abort_time: expected null or a finite value >= 0 [s], got {abort_time!r}")


def min_jerk(t, start: float, duration: float):
    """Minimum-jerk blend s(t) in [0, 1] from ``start`` over ``duration`` [s], and its rate ds/dt [1/s].

    ``t`` may be a float or an array of times (then both results are arrays of its shape).
    """
    if isinstance(t, float | int | np.floating):  # one time: the same IEEE operations on Python floats
        t, start, duration = float(t), float(start), float(duration)  # (numpy's scalar calls cost ~1 us each)
        if duration <= 0:
            return (1.0 if t >= start else 0.0), 0.0
        tau = min(max((t - start) / duration, 0.0), 1.0)  # np.clip of a scalar, NaN kept
        return tau**3 * (10 - 15 * tau + 6 * tau**2), 30 * tau**2 * (1 - tau) ** 2 / duration
    t = np.asarray(t, dtype=float)
    if duration <= 0:
        return np.where(t >= start, 1.0, 0.0), np.zeros_like(t)
    tau = np.clip((t - start) / duration, 0.0, 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2 / duration
    return s, ds


def min_jerk_acceleration(t: float, start: float, duration: float) -> float:
    """d²s/dt² [1/s²] of :func:`min_jerk`'s blend at time ``t`` (0 outside the blend)."""
    if duration <= 0 or not start < t < start + duration:
        return 0.0
    tau = (t - start) / duration
    return 60 * tau * (1 - tau) * (1 - 2 * tau) / duration**2


CLOSE_LAST = 0.3
"""The fingers close over at most this last fraction of a reach (see ``close_lead``)."""
RISE_90 = 3.8897
"""x with (1 + x) exp(-x) = 0.1: a critically damped step reaches 90 % at omega t = x."""

GRASPING = (TakerPhase.TAKING, TakerPhase.WITHDRAWING, TakerPhase.TUGGING, TakerPhase.DONE)
"""The phases in which the fingers hold the baton."""
LOADING = (TakerPhase.TAKING, TakerPhase.WITHDRAWING, TakerPhase.TUGGING)
"""The phases in which its load rises at least at ``load_rate`` (until the baton comes)."""
PULLING = (TakerPhase.WITHDRAWING, TakerPhase.TUGGING, TakerPhase.DONE)
"""The phases in which the arm pulls along +x_W with at most the pull force (no inertial feed-forward)."""


@dc.dataclass(frozen=True)
class TakerParams:
    """What :func:`taker_step` needs besides its state (fixed for a taker; see :func:`taker_params`).

    Attributes:
        config: the style (a private copy, checked).
        hand_weight: weight [N] of the hand the z carriage carries.
        moving_mass: (2,) masses [kg] the x and the z carriage accelerate.
        abort_time: time [s] after the first contact at which the taker aborts, or None.
        period: the step [s].
        grip_step: (2, 2) the exact one-period transition of the grip's critically damped rise (error to
            its target, its rate): exp(A period) with A = [[0, 1], [-w², -2 w]], w = RISE_90 / rise_time.
    """

    config: HumanTakerConfig
    hand_weight: float
    moving_mass: np.ndarray
    abort_time: float | None
    period: float
    grip_step: np.ndarray


def taker_params(
    config: HumanTakerConfig | None = None,
    *,
    hand_weight: float = 0.5 * 9.81,
    moving_mass: tuple[float, float] = (0.9, 0.5),
    abort_time: float | None = None,
    period: float = 1.0 / 120.0,
) -> TakerParams:
    """Check a human taker's settings (the arguments of :class:`gripmpc.sim.human_taker.HumanTaker`, which
    documents them) and fix its step's parameters.

    Raises:
        ValueError: naming the field or argument that is out of range.
    """
    config = dc.replace(config or HumanTakerConfig())
    validate_human_taker(config, abort_time)
    if not (np.isfinite(hand_weight) and hand_weight >= 0):
        raise ValueError(f"hand_weight: expected a finite value >= 0 [N], got {hand_weight}")
    if not (np.isfinite(period) and period > 0):
        raise ValueError(f"period: expected a finite value > 0 [s], got {period}")
    mass = np.asarray(moving_mass, dtype=float)
    if mass.shape != (2,) or not (np.isfinite(mass).all() and (mass >= 0).all()):
        raise ValueError(f"moving_mass: expected two finite masses >= 0 [kg] (x, z), got {moving_mass!r}")
    w, dt = RISE_90 / config.rise_time, float(period)
    grip_step = math.exp(-w * dt) * np.array([[1 + w * dt, dt], [-(w**2) * dt, 1 - w * dt]])
    return TakerParams(
        config=config,
        hand_weight=float(hand_weight),
        moving_mass=mass,
        abort_time=None if abort_time is None else float(abort_time),
        period=dt,
        grip_step=grip_step,
    )


@dc.dataclass(frozen=True)
class Segment:
    """One minimum-jerk segment of the hand's plan: the (x, z) of H in W [m] from ``p0`` at ``t0`` [s] to
    ``p1`` over ``duration`` [s] (then held at ``p1``). Replaced, never edited."""

    t0: float
    duration: float
    p0: np.ndarray  # (2,) [m]
    p1: np.ndarray  # (2,) [m]

    @classmethod
    def of(cls, t0: float, duration: float, p0, p1) -> Segment:
        """A segment from (2,) ``p0`` to (2,) ``p1`` (copied)."""
        return cls(float(t0), float(duration), np.array(p0, dtype=float), np.array(p1, dtype=float))

    # at() and inertial_force() compute on Python floats, entry by entry: the IEEE operations of numpy's
    # (2,) arithmetic in the same order (so the same bits), without its ~1 µs a call.

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The plan's (x, z) position [m] and velocity [m/s] of H at time t [s]."""
        s, ds = min_jerk(t, self.t0, self.duration)
        s, ds = float(s), float(ds)
        (x0, z0), (x1, z1) = self.p0.tolist(), self.p1.tolist()
        dx, dz = x1 - x0, z1 - z0
        return np.array([x0 + dx * s, z0 + dz * s]), np.array([dx * ds, dz * ds])

    def inertial_force(self, t: float, moving_mass: np.ndarray) -> np.ndarray:
        """The (x, z) inertial force [N] of the plan's acceleration at time t (fed forward): moving_mass a."""
        (x0, z0), (x1, z1) = self.p0.tolist(), self.p1.tolist()
        mx, mz = moving_mass.tolist()
        a = min_jerk_acceleration(t, self.t0, self.duration)
        return np.array([mx * (x1 - x0) * a, mz * (z1 - z0) * a])

    def done(self, t: float) -> bool:
        """Whether the segment has ended at time t [s]."""
        return t >= self.t0 + self.duration

    def waiting_for(self, t: float, x: float) -> Segment:
        """This segment re-timed (later only) so that its x at time t [s] is ``x`` [m]."""
        span = self.p1[0] - self.p0[0]
        if span <= 0 or self.duration <= 0:
            return self
        fraction = float(np.clip((x - self.p0[0]) / span, 0.0, 1.0))
        lo, hi = 0.0, 1.0  # the blend rises monotonically over the segment: bisect for its phase
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if min_jerk(mid, 0.0, 1.0)[0] < fraction else (lo, mid)
        return dc.replace(self, t0=max(self.t0, t - lo * self.duration))


MEMORY_FIELDS = (
    "felt",
    "rate",
    "steady_since",
    "feed_forward",
    "pull",
    "t_first",
    "t_touch",
    "t_abort",
    "grip_at_given",
    "feed_forward_at_abort",
    "grip_rate",
    "blocked_since",
    "t_given",
    "t_came",
)
"""The scalar fields of :class:`TakerState` packed after the plan's segment (6), in this order."""
MEMORY_SIZE = 25
"""Length of :meth:`TakerState.pack_memory`: the segment (6), the scalars (14), the velocity and force at the
abort (2 + 2), grip_own (1)."""


@dc.dataclass
class TakerState:
    """The taker's memory between steps, named: three vectors for Drake (the phase, the grip and
    :meth:`pack_memory`, everything else). Times are simulation times [s], NaN = not yet (or not now).

    Attributes:
        phase: the current phase.
        grip: the grip [N] per finger commanded for the period that ends now (the ``grip_force`` output).
        plan: the plan's current minimum-jerk segment of H in W.
        felt: the filtered felt vertical load [N] (downward on the fingers); rate: its filtered rate [N/s].
        steady_since: since when the felt load has been >= carry_min and steady (NaN while not).
        feed_forward: the upward feed-forward [N] on the z carriage, above the hand's own weight.
        pull: the current pull force [N]: the cap of stiffness times the plan's lead while withdrawing.
        t_first: the first contact ever (the abort clock); t_touch: the first contact of the current grasp.
        t_abort: the abort; grip_at_given: the grip [N] once the giver took the load back;
            feed_forward_at_abort: the feed-forward [N] at the abort (both fall to 0 from there).
        grip_rate: d grip_own / dt [N/s] of the grip's second-order rise.
        blocked_since: since when the hand has stayed below its lifted target, stalled (NaN while not).
        t_given: when the aborting taker felt the giver take the load back.
        t_came: when the baton first came up with the grasping hand.
        v_at_abort, a_at_abort: (2,) the plan's (x, z) velocity [m/s] and inertial force [N] at the abort.
        grip_own: the grip's own part [N], rising to grip_base in human time (the load's part follows the
            felt load).
    """

    phase: TakerPhase
    grip: float
    plan: Segment
    felt: float
    rate: float
    steady_since: float
    feed_forward: float
    pull: float
    t_first: float
    t_touch: float
    t_abort: float
    grip_at_given: float
    feed_forward_at_abort: float
    grip_rate: float
    blocked_since: float
    t_given: float
    t_came: float
    v_at_abort: np.ndarray
    a_at_abort: np.ndarray
    grip_own: float

    @classmethod
    def initial(cls, config: HumanTakerConfig) -> TakerState:
        """Waiting, open, at start_x: nothing felt or touched yet, the pull at pull_start."""
        start = np.array([config.start_x, config.grasp_height])
        nan = math.nan
        return cls(
            phase=TakerPhase.WAITING,
            grip=0.0,
            plan=Segment.of(0.0, 0.0, start, start),
            felt=0.0,
            rate=0.0,
            steady_since=nan,
            feed_forward=0.0,
            pull=float(config.pull_start),
            t_first=nan,
            t_touch=nan,
            t_abort=nan,
            grip_at_given=0.0,
            feed_forward_at_abort=0.0,
            grip_rate=0.0,
            blocked_since=nan,
            t_given=nan,
            t_came=nan,
            v_at_abort=np.zeros(2),
            a_at_abort=np.zeros(2),
            grip_own=0.0,
        )

    def pack_memory(self) -> np.ndarray:
        """(MEMORY_SIZE,) the memory as one vector: the plan (t0, duration, p0, p1), the scalars of
        :data:`MEMORY_FIELDS`, v_at_abort, a_at_abort, grip_own."""
        plan = self.plan
        return np.array(
            [
                plan.t0,
                plan.duration,
                *plan.p0.tolist(),
                *plan.p1.tolist(),
                *_memory_scalars(self),
                *self.v_at_abort.tolist(),
                *self.a_at_abort.tolist(),
                self.grip_own,
            ],
            dtype=float,
        )

    @classmethod
    def unpack(cls, phase: float, grip: float, memory) -> TakerState:
        """The inverse of :attr:`phase`, :attr:`grip` and :meth:`pack_memory` (copies: the result shares
        nothing with ``memory``).

        Raises:
            ValueError: if ``memory`` does not hold MEMORY_SIZE values.
        """
        v = np.array(memory, dtype=float)
        if v.shape != (MEMORY_SIZE,):
            raise ValueError(f"human taker memory: expected {MEMORY_SIZE} values, got {v.size}")
        m = v.tolist()
        code = int(phase)
        if code not in _PHASE_OF:
            raise ValueError(f"human taker phase: {code} is not a TakerPhase code")
        # positional: the fields are phase, grip, plan, MEMORY_FIELDS, v_at_abort, a_at_abort, grip_own
        return cls(
            _PHASE_OF[code],
            float(grip),
            Segment(m[0], m[1], v[2:4], v[4:6]),
            *m[6:20],
            v[20:22],
            v[22:24],
            m[24],
        )

    def copy(self) -> TakerState:
        """A copy (the plan is replaced, never edited; the arrays are copied)."""
        new = object.__new__(type(self))  # what copy.copy does, without its generic dispatch
        new.__dict__.update(self.__dict__)
        new.v_at_abort, new.a_at_abort = self.v_at_abort.copy(), self.a_at_abort.copy()
        return new


_memory_scalars = operator.attrgetter(*MEMORY_FIELDS)  # TakerState -> its MEMORY_FIELDS, in order
_PHASE_OF = {int(p): p for p in TakerPhase}  # code -> TakerPhase (TakerPhase(code) costs ~1 µs)


@dc.dataclass(frozen=True)
class TakerInputs:
    """One step's inputs (the taker's input ports, and the time).

    Attributes:
        time: the simulation time [s] at which the step happens.
        hand_position, hand_velocity: (2,) the (x, z) of H in W [m] and its rate [m/s] (proprioception).
        touch_force: (3,) the force [N] the baton exerts on the hand's fingers, in W.
        touch_points: the number of finger-baton contact points (> 0: touching).
    """

    time: float
    hand_position: np.ndarray
    hand_velocity: np.ndarray
    touch_force: np.ndarray
    touch_points: float


@dc.dataclass(frozen=True)
class TakerOutputs:
    """What one step commands for the period that starts now (besides the state's grip and phase).

    Attributes:
        desired_state: (10,) the carriage's desired state [m, m/s]: (x, y, z) of H in W, two finger entries
            (0, ignored), then the five velocities.
        actuation: (5,) [N] (x, y, z carriage, left, right finger): the plan's inertial force on x and z,
            the hand's weight plus the feed-forward on z; the fingers squeeze (-grip, +grip) or are held open.
    """

    desired_state: np.ndarray
    actuation: np.ndarray

    @classmethod
    def at_rest(cls, params: TakerParams) -> TakerOutputs:
        """Before the first step: the hand held at start_x, carrying its own weight, the fingers open."""
        c = params.config
        desired = np.array([c.start_x, 0.0, c.grasp_height, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        actuation = np.array([0.0, 0.0, params.hand_weight + 0.0, c.open_force, -c.open_force])
        return cls(desired_state=desired, actuation=actuation)


def taker_step(
    state: TakerState, inputs: TakerInputs, params: TakerParams
) -> tuple[TakerState, TakerOutputs]:
    """One period of the human taker (the behaviour is in :class:`gripmpc.sim.human_taker.HumanTaker`).

    Args:
        state: the memory after the last step (not modified).
        inputs: this step's inputs.
        params: the fixed settings (:func:`taker_params`).

    Returns:
        (state, outputs): the memory after this step (its phase and grip those of the period that starts
        now) and the commands for that period.
    """
    s = state.copy()
    felt = feel(s, inputs, params)
    note_touch(s, inputs, params)
    target = grip_for_load(params.config, felt)
    plan = s.plan.at(inputs.time)[0]
    plan_done = s.plan.done(inputs.time)
    watch_the_baton(s, inputs, plan, plan_done, params)
    transition = TRANSITIONS.get(s.phase)  # at most one transition a step, except the abort (it overrides)
    if transition is not None:
        s.phase = transition(s, inputs, plan, plan_done, target, params)
    abort(s, inputs, plan, params)
    notice_given_back(s, inputs.time, params)
    squeeze = grip_and_support(s, inputs.time, plan_done, params)
    position, velocity, force = impedance_target(s, inputs, params)
    (x, z), (vx, vz), (fx, fz) = position.tolist(), velocity.tolist(), force.tolist()
    desired = np.array([x, 0.0, z, 0.0, 0.0, vx, 0.0, vz, 0.0, 0.0])
    f = s.grip if squeeze else -params.config.open_force
    actuation = np.array([0.0 + fx, 0.0, (params.hand_weight + s.feed_forward) + fz, -f, f])
    return s, TakerOutputs(desired_state=desired, actuation=actuation)


def feel(s: TakerState, inputs: TakerInputs, params: TakerParams) -> float:
    """What the fingers feel: update the filtered downward load [N], its rate and whether it is steady.

    Returns:
        the filtered felt vertical load [N] (also ``s.felt``).
    """
    c, dt = params.config, params.period
    a_felt = 1.0 - math.exp(-dt / c.felt_time_constant)
    felt = s.felt + a_felt * (-inputs.touch_force[2] - s.felt)
    s.rate += a_felt * ((felt - s.felt) / dt - s.rate)
    s.felt = felt
    if felt >= c.carry_min and abs(s.rate) <= c.steady_rate:
        s.steady_since = inputs.time if math.isnan(s.steady_since) else s.steady_since
    else:
        s.steady_since = math.nan
    return felt


def note_touch(s: TakerState, inputs: TakerInputs, params: TakerParams) -> None:
    """Note the first contact ever (the abort clock) and the first of this grasp: from that one the grip's
    own part starts from the closing fingers' squeeze, and a closing hand settles where it touched (the bump
    is over) over rise_time."""
    c, t = params.config, inputs.time
    touching = inputs.touch_points > 0
    if touching and math.isnan(s.t_first):
        s.t_first = t
    if touching and math.isnan(s.t_touch) and s.phase in (TakerPhase.CLOSING, *GRASPING):
        s.t_touch = t
        s.grip_own = s.grip
        if s.phase == TakerPhase.CLOSING:
            here = np.array([inputs.hand_position[0], c.grasp_height])
            s.plan = Segment.of(t, c.rise_time, s.plan.at(t)[0], here)


def watch_the_baton(
    s: TakerState, inputs: TakerInputs, plan: np.ndarray, plan_done: bool, params: TakerParams
) -> None:
    """Note when the baton first comes up with the grasping hand (the giver has let go of it: the hand rises
    at >= stall_speed or stands came_rise above its ``plan`` (2,) [m]), and since when the lift is blocked
    (taking, the lift over, the hand more than lift_height / 2 below its target, stalled, no more load)."""
    c, t = params.config, inputs.time
    hand, v_hand = inputs.hand_position, inputs.hand_velocity
    came = v_hand[1] >= c.stall_speed or hand[1] - plan[1] >= c.came_rise  # it carries more than the load
    if s.phase in GRASPING and math.isnan(s.t_came) and came:
        s.t_came = t
    blocked = (
        s.phase == TakerPhase.TAKING
        and plan_done
        and plan[1] - hand[1] > 0.5 * c.lift_height
        and abs(v_hand[1]) < c.stall_speed
        and abs(s.rate) <= c.steady_rate  # it no longer takes load: the giver holds the baton back
    )
    if blocked:
        s.blocked_since = t if math.isnan(s.blocked_since) else s.blocked_since
    else:
        s.blocked_since = math.nan


# The phase transitions: (state, inputs, plan (2,) [m] at the step's start, whether the plan's segment is
# over, the grip target [N], params) -> the next phase; each may replace the plan's segment.


def reach_out(s, inputs, plan, plan_done, target, params) -> TakerPhase:
    """WAITING -> REACHING at reach_start: a minimum-jerk reach aimed contact_push / stiffness past the
    baton's axis (it bumps the baton)."""
    c, t = params.config, inputs.time
    if t < c.reach_start:
        return s.phase
    aim = np.array([-c.contact_push / c.stiffness, c.grasp_height])
    s.plan = Segment.of(t, c.reach_duration, plan, aim)
    return TakerPhase.REACHING


def close_in_time(s, inputs, plan, plan_done, target, params) -> TakerPhase:
    """REACHING or RETURNING -> CLOSING close_lead before the reach ends (at most over its last 30 %); the
    reach goes on to its end and holds there."""
    c, p = params.config, s.plan
    if inputs.time >= p.t0 + p.duration - min(c.close_lead, CLOSE_LAST * p.duration):
        return TakerPhase.CLOSING
    return s.phase


def firm_up(s, inputs, plan, plan_done, target, params) -> TakerPhase:
    """CLOSING -> TAKING once touched and the grip is firm (firm_fraction of its target): lift by
    lift_height."""
    c = params.config
    if math.isnan(s.t_touch) or not s.grip >= c.firm_fraction * target:
        return s.phase
    s.plan = Segment.of(inputs.time, c.lift_duration, plan, plan + [0.0, c.lift_height])
    return TakerPhase.TAKING


def withdraw_once_carried(s, inputs, plan, plan_done, target, params) -> TakerPhase:
    """TAKING -> WITHDRAWING after the lift, once the load has been steady (or the lift blocked) for dwell:
    move away by withdraw_distance, the pull from pull_start."""
    c, t = params.config, inputs.time
    if not (plan_done and (t - s.steady_since >= c.dwell or t - s.blocked_since >= c.dwell)):  # NaN: False
        return s.phase
    s.pull = c.pull_start
    s.plan = Segment.of(t, c.withdraw_duration, plan, plan + [c.withdraw_distance, 0.0])
    return TakerPhase.WITHDRAWING


def pull_away(s, inputs, plan, plan_done, target, params) -> TakerPhase:
    """WITHDRAWING or TUGGING: while the hand is held back (the spring would pull harder than the pull
    force), the pull grows at tug_rate to pull_max and the plan waits for the hand; TUGGING while held and
    stalled, DONE once free at the plan's end."""
    c, t = params.config, inputs.time
    hand, v_hand = inputs.hand_position, inputs.hand_velocity
    # The hand is held back once the spring would pull it harder than the pull force (a hand that the plan
    # waits for, below, leads by exactly that: it is still held back).
    capped = (plan[0] - hand[0]) * c.stiffness >= s.pull * (1.0 - 1e-9)
    if capped:  # it pulls harder the longer it is held, and the plan waits for the hand: it leads the hand
        # by the pull's spring lead, no more (a person does not plan ahead of a held hand)
        s.pull = min(s.pull + c.tug_rate * params.period, c.pull_max)
        s.plan = s.plan.waiting_for(t, hand[0] + s.pull / c.stiffness)
    if capped and abs(v_hand[0]) < c.stall_speed:
        return TakerPhase.TUGGING
    if capped or not plan_done:
        return TakerPhase.WITHDRAWING
    return TakerPhase.DONE


def after_abort(s, inputs, plan, plan_done, target, params) -> TakerPhase:
    """ABORTING -> TAKING when nobody took the load back (its support gone, the felt load settled, it still
    feels it: it holds on where the hand is and takes the baton); -> RETURNING ``return_after`` after the
    abort (and abort_release after the giver took the load back): reach in again."""
    c, t = params.config, inputs.time
    if math.isnan(s.t_given) and t >= s.t_abort + c.abort_release + 3.0 * c.felt_time_constant:
        s.plan = Segment.of(t, c.lift_duration, plan, plan)  # its abort is spent
        return TakerPhase.TAKING
    if (
        c.return_after is not None
        and not math.isnan(s.t_given)  # the giver has the load (max() would skip a NaN and return)
        and t >= max(s.t_abort + c.return_after, s.t_given + c.abort_release)
    ):
        s.t_touch, s.t_came, s.feed_forward, s.grip_rate = math.nan, math.nan, 0.0, 0.0
        aim = np.array([-c.contact_push / c.stiffness, c.grasp_height])
        s.plan = Segment.of(t, c.reach_duration, inputs.hand_position, aim)
        return TakerPhase.RETURNING
    return s.phase


TRANSITIONS = {
    TakerPhase.WAITING: reach_out,
    TakerPhase.REACHING: close_in_time,
    TakerPhase.RETURNING: close_in_time,
    TakerPhase.CLOSING: firm_up,
    TakerPhase.TAKING: withdraw_once_carried,
    TakerPhase.WITHDRAWING: pull_away,
    TakerPhase.TUGGING: pull_away,
    TakerPhase.ABORTING: after_abort,
}
"""Phase -> its transition function (DONE has none)."""


def abort(s: TakerState, inputs: TakerInputs, plan: np.ndarray, params: TakerParams) -> None:
    """At abort_time after the first contact (once): ABORTING, whatever the phase. The arm relaxes while it
    hands the load back: its target comes to where the hand is over abort_release (a lift or a pull that the
    giver held back lets go with the support), and the plan's velocity and inertial force at the abort fall
    to 0 with the support (:func:`impedance_target`): the hand's force stays continuous."""
    t = inputs.time
    if params.abort_time is None or not math.isnan(s.t_abort) or math.isnan(s.t_first):
        return
    if not t >= s.t_first + params.abort_time:
        return
    s.phase = TakerPhase.ABORTING
    s.t_abort, s.feed_forward_at_abort = t, s.feed_forward
    s.v_at_abort = s.plan.at(t)[1]
    s.a_at_abort = s.plan.inertial_force(t, params.moving_mass)
    s.plan = Segment.of(t, params.config.abort_release, plan, inputs.hand_position)


def notice_given_back(s: TakerState, t: float, params: TakerParams) -> None:
    """Aborting, once the felt load is below carry_min / 2 the giver has the load: note the grip to let go
    from, and plan the withdrawal to start_x from abort_release on."""
    c = params.config
    if s.phase == TakerPhase.ABORTING and math.isnan(s.t_given) and s.felt < 0.5 * c.carry_min:
        s.t_given, s.grip_at_given = t, s.grip
        back = np.array([c.start_x, c.grasp_height])
        s.plan = Segment.of(t + c.abort_release, c.withdraw_duration, s.plan.at(t)[0], back)


def grip_and_support(s: TakerState, t: float, plan_done: bool, params: TakerParams) -> bool:
    """Set the grip [N] and the upward feed-forward [N] for the period that starts now.

    Aborting, the support falls to 0 over abort_release; the grip follows the felt load while the load is
    in the fingers, then falls to 0 over abort_release. Touched (closing or grasping), the grip-load
    coupling (:func:`coupled_grip`) and the support (:func:`support`). Closing untouched, close_force; else
    open.

    Returns:
        whether the fingers squeeze (else they are held open).
    """
    c = params.config
    if s.phase == TakerPhase.ABORTING:
        s.feed_forward = s.feed_forward_at_abort * (1.0 - float(min_jerk(t, s.t_abort, c.abort_release)[0]))
        if math.isnan(s.t_given):  # the load is still in its fingers: the grip follows it, as in a grasp
            s.grip = coupled_grip(s, params)
            return True
        s.grip = s.grip_at_given * (1.0 - float(min_jerk(t, s.t_given, c.abort_release)[0]))
        return s.grip > 0  # the giver has it: the fingers let go
    if s.phase in (TakerPhase.CLOSING, *GRASPING) and not math.isnan(s.t_touch):
        s.grip = coupled_grip(s, params)
        s.feed_forward = support(s, plan_done, params)
        return True
    if s.phase == TakerPhase.CLOSING:
        s.grip = c.close_force
        return True
    s.grip = 0.0  # waiting, reaching, returning: open
    return False


def coupled_grip(s: TakerState, params: TakerParams) -> float:
    """One period of the grip-load coupling [N]: its own part (``s.grip_own``) a period further along its
    S-shaped rise to grip_base, plus grip_gain times the felt load [N], within [0, grip_strength]."""
    c = params.config
    error, rate = params.grip_step @ [s.grip_own - c.grip_base, s.grip_rate]
    s.grip_own, s.grip_rate = float(c.grip_base + error), float(rate)
    return clip(float(s.grip_own + c.grip_gain * max(s.felt, 0.0)), 0.0, float(c.grip_strength))


def support(s: TakerState, plan_done: bool, params: TakerParams) -> float:
    """The upward feed-forward [N] for the period that starts now: it follows the felt load (time constant
    load_time_constant) and, taking after the lift until the baton comes, rises at least at load_rate;
    within [0, carry_max]."""
    c, dt = params.config, params.period
    a_load = 1.0 - math.exp(-dt / c.load_time_constant)
    ff = s.feed_forward + a_load * (s.felt - s.feed_forward)
    lifting = s.phase == TakerPhase.TAKING and not plan_done  # the lift itself takes load
    if s.phase in LOADING and not lifting and math.isnan(s.t_came):  # then it takes the load
        ff = max(ff, s.feed_forward + c.load_rate * dt)  # actively until the baton comes
    return float(clip(ff, 0.0, c.carry_max))


def impedance_target(
    s: TakerState, inputs: TakerInputs, params: TakerParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The impedance's target and the force fed forward for the period that starts now.

    The plan, and its inertial force fed forward; aborting (load still held), the plan's velocity and force
    at the abort die away with the support. While withdrawing (no feed-forward: the arm pulls the baton with
    at most the pull force), where the plan would pull the hand along +x_W harder than the pull force, the
    spring's lead is that force and the damper follows the hand: the pull force exactly, continuous as the
    hand catches up with its plan; a hand that runs ahead of the plan is braked by the whole impedance.

    Returns:
        (position, velocity, force): (2,) each, the (x, z) of H in W [m], its rate [m/s], the force [N].
    """
    c, t = params.config, inputs.time
    hand, v_hand = inputs.hand_position, inputs.hand_velocity
    p, v = s.plan.at(t)
    a = s.plan.inertial_force(t, params.moving_mass)
    if s.phase == TakerPhase.ABORTING and math.isnan(s.t_given):  # the motion at the abort dies away
        still = 1.0 - float(min_jerk(t, s.t_abort, c.abort_release)[0])
        v, a = s.v_at_abort * still, s.a_at_abort * still
    if s.phase in PULLING:
        a[:] = 0.0
        if c.stiffness * (p[0] - hand[0]) + c.damping * (v[0] - v_hand[0]) > s.pull:
            p[0], v[0] = hand[0] + s.pull / c.stiffness, v_hand[0]
    return p, v, a
