"""Scripted human taker: reach, close with a human-like grip, take the load, lift and pull away, or abort."""

import dataclasses as dc
import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from gripmpc.sim.taker_step import TakerPhase, min_jerk

_BLOCK = 1000  # script samples computed at once (see ScriptedTaker._row)


@dc.dataclass
class TakerConfig:
    """The taker's script. Times are simulation times [s]; positions are of the hand's grasp frame H in W [m].

    The giver's grasp frame G sits at the world origin by default, and the baton hangs below it, so the taker
    grasps at z = ``grasp_height`` (the baton's lower half) and comes in along x from ``start_x`` > 0.
    """

    start_x: float = 0.25  # where the hand waits and withdraws to, along +x_W [m]
    grasp_height: float = -0.15  # z of H while grasping [m] (the baton's lower half)
    open_width: float = 0.045  # |y| of each open finger's pad face from H [m]
    reach_start: float = 0.5  # the hand starts moving in [s]
    contact_time: float = 1.0  # the hand has arrived and starts to close its fingers [s]
    close_duration: float = 0.25  # rise time of the taker's grip from 0 to `grip` [s]
    grip: float = 30.0  # the taker's hold grip [N] per finger (30-38 N in the Handovers@RPL sample)
    load_delay: float = 0.1  # after contact_time, the taker starts taking the load [s]
    load_duration: float = 0.4  # the taker's upward force rises to load_share x the baton weight in [s]
    load_share: float = 1.0  # fraction of the baton's weight the taker's arm carries once loaded
    push: float = 1.0  # while closing, the taker pushes the baton towards the giver (-x_W) with this [N]
    # While taking the load, the taker may pull the baton away (+x_W) with up to `pull` [N] (scenario
    # taker_pulls.yaml). Default 0. Once its release has started the giver's controller yields to a pull
    # (GripController's `release` input); before that it holds against it. It pulls away after lift_time.
    pull: float = 0.0
    lift_time: float = 2.1  # the taker starts to lift and pull away [s]
    lift_height: float = 0.05  # rise of the hand during the lift [m]
    lift_duration: float = 0.4  # [s]
    pull_distance: float = 0.2  # the hand moves this far along +x_W while pulling away [m]
    pull_duration: float = 0.7  # [s]
    # On abort: its support (the load it carries, and its push or pull) falls to zero in this [s]; once the
    # giver has the load again its grip falls to zero in this too
    release_duration: float = 0.1
    # On abort: the hand starts withdrawing this long after its grip starts to fall [s]
    withdraw_delay: float = 0.2
    withdraw_duration: float = 0.5  # [s]
    open_force: float = 5.0  # force [N] that holds each finger open
    # On abort, with the ``touch`` input: time constant [s] of the low-pass on the load its fingers feel
    # (as the human taker's felt_time_constant)
    felt_time_constant: float = 0.05
    stiffness: float = 2000.0  # [N/m] of the taker hand carriage's PD (its arm's impedance)
    damping: float = 100.0  # [N s/m] of the taker hand carriage's PD


def validate_taker(config: TakerConfig, abort_time: float | None) -> None:
    """Check a taker script.

    Raises:
        ValueError: naming the field that is out of range or out of order.
    """
    for f in dc.fields(config):
        value = getattr(config, f.name)
        if not np.isfinite(value):
            raise ValueError(f"taker.{f.name}: expected a finite number, got {value}")
    for name in (
        "push",
        "pull",
        "close_duration",
        "load_duration",
        "lift_duration",
        "pull_duration",
        "release_duration",
        "withdraw_duration",
        "load_delay",
        "withdraw_delay",
        "open_width",
        "grip",
        "load_share",
    ):
        if getattr(config, name) < 0:
            raise ValueError(f"taker.{name}: expected a value >= 0, got {getattr(config, name)}")
    for name in ("open_force", "felt_time_constant"):
        if getattr(config, name) <= 0:
            raise ValueError(f"taker.{name}: expected a value > 0, got {getattr(config, name)}")
    if not (0 <= config.reach_start <= config.contact_time <= config.lift_time):
        raise ValueError(
            "taker: expected 0 <= reach_start <= contact_time <= lift_time, got "
            f"{config.reach_start}, {config.contact_time}, {config.lift_time}"
        )
    if abort_time is not None and not (np.isfinite(abort_time) and abort_time >= 0):
        raise ValueError(f"taker.abort_time: expected null or a value >= 0 [s], got {abort_time}")


class ScriptedTaker(LeafSystem):
    """The taker's hand, scripted like a person; a source system (its outputs depend on time only) until an
    abort, after which it feels the load in its fingers (``touch``) as a person does.

    The script is sampled every ``period`` into discrete state (zero-order hold), which the ports read.

    Input ports:
        touch (optional): (4,) the force [N] the baton exerts on the taker's fingers, in W (3), then the
            number of finger-baton contact points (:class:`gripmpc.sim.contact.TakerTouch`). Read only
            after an abort. Unconnected, the taker cannot feel: it lets go on its script.
    Output ports:
        desired_state: (10,) the taker model instance's desired state [m, m/s] for the plant's
            ``desired_state`` input: carriage (x, y, z) positions of H in W, two finger entries (ignored: the
            fingers have no PD), then the five velocities.
        actuation: (5,) actuation [N] for the taker instance (order x, y, z, left finger, right finger): on
            the carriage, feed-forward added to the implicit PD (x: the push, then the pull; z: the hand's
            weight plus the share of the baton's weight the taker carries); on the fingers, the squeeze
            (left -f, right +f, finger axes +y) or, while open, +-open_force outwards.
        grip_force: (1,) the taker's commanded grip [N] (per finger).
        phase: (1,) a :class:`gripmpc.sim.human_taker.TakerPhase` code of the script's stage (waiting,
            reaching, closing, taking the load, lifting and pulling away as withdrawing, done; aborting,
            and taking again once it holds on after an abort).

    Script: wait at start_x; reach (minimum jerk) to x = 0 by contact_time; close with a minimum-jerk grip
    rising to ``grip`` over close_duration; after load_delay, take the load (upward force rising to
    load_share x baton weight over load_duration); at lift_time lift by lift_height and pull away by
    pull_distance. With ``abort_time`` (s after contact_time), the taker instead lets go there: its support
    (load, push, pull) falls to zero over release_duration and the hand stays where it was; once the load it
    feels falls below half the baton's weight (the giver has it again) its grip falls to zero over
    release_duration, the fingers open, and after withdraw_delay the hand withdraws to start_x. A taker that
    aborts after the giver has let go still feels the weight once its support is gone
    (release_duration + 3 felt_time_constant after the abort), and then holds on and takes the load again, as
    the human taker does, so the baton is not dropped by the hand that alone holds it.
    """

    def __init__(
        self,
        config: TakerConfig | None = None,
        *,
        baton_weight: float = 0.8 * 9.81,
        hand_weight: float = 0.5 * 9.81,
        abort_time: float | None = None,
        period: float = 1e-3,
    ):
        """Make the taker.

        Args:
            config: the script (default TakerConfig()).
            baton_weight: the baton's weight m g [N] the taker expects to carry, >= 0.
            hand_weight: weight [N] that the z carriage carries (palm and fingers), compensated, >= 0.
            abort_time: time [s] after ``config.contact_time`` at which the taker lets go; None = never.
            period: the script is sampled (zero-order hold) every period [s], > 0 (default the plant's 1 ms).

        Raises:
            ValueError: naming the field or argument that is out of range.
        """
        super().__init__()
        self._phases = TakerPhase
        self._config = dc.replace(config or TakerConfig())
        validate_taker(self._config, abort_time)
        for name, value in (("baton_weight", baton_weight), ("hand_weight", hand_weight)):
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: expected a finite value >= 0, got {value}")
        self._baton_weight = float(baton_weight)
        self._hand_weight = float(hand_weight)
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period: expected a finite value > 0 [s], got {period}")
        self._abort = None if abort_time is None else self._config.contact_time + float(abort_time)
        self._period = float(period)
        self._block_start, self._block, self._changed = -(10**9), None, None  # cache of _row (see there)
        # The script is sampled into state once per period (one Python call), and the ports read the state
        # directly (no Python per evaluation): the plant steps at 1 ms and reads them every step.
        desired, actuation, grip = self.sample(0.0)
        self._desired = self.DeclareDiscreteState(desired)
        self._actuation = self.DeclareDiscreteState(actuation)
        self._grip = self.DeclareDiscreteState(grip)
        self._phase = self.DeclareDiscreteState([float(self.phase_at(0.0))])
        # After an abort: [felt load (NaN until the abort) [N], time the giver has the load again, time the
        # taker holds on (inf: not yet)] [s]
        self._memory = self.DeclareDiscreteState([math.nan, math.inf, math.inf])
        self._touch = self.DeclareVectorInputPort("touch", 4)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareStateOutputPort("desired_state", self._desired)
        self.DeclareStateOutputPort("actuation", self._actuation)
        self.DeclareStateOutputPort("grip_force", self._grip)
        self.DeclareStateOutputPort("phase", self._phase)

    @property
    def config(self) -> TakerConfig:
        """A copy of the script."""
        return dc.replace(self._config)

    @property
    def abort_time(self) -> float | None:
        """Simulation time [s] of the abort, or None."""
        return self._abort

    def _support(self, t):
        """1 before the abort (or without one), falling to 0 over release_duration after it: the share of its
        load, push and pull the arm still gives."""
        if self._abort is None:
            return np.ones_like(np.asarray(t, dtype=float))
        return 1.0 - min_jerk(t, self._abort, self._config.release_duration)[0]

    def _given(self, given: float | None) -> float:
        """The time [s] the giver has the load again after the abort: ``given``, or by default the abort
        (the script alone: it lets go at once); inf without an abort."""
        if self._abort is None:
            return math.inf
        return self._abort if given is None else float(given)

    def carriage(self, t, *, given: float | None = None):
        """Position [m] and velocity [m/s] of H the script asks for at time(s) ``t`` [s]: (3,) each for a
        float ``t``, (n, 3) each for an array of n times.

        Args:
            t: time(s) [s].
            given: after an abort, the time [s] the giver has the load again (the hand withdraws from
                withdraw_delay after it; inf = not (yet): it stays); default the abort time.
        """
        c = self._config
        t = np.asarray(t, dtype=float)

        def script(t):
            s_reach, ds_reach = min_jerk(t, c.reach_start, c.contact_time - c.reach_start)
            s_lift, ds_lift = min_jerk(t, c.lift_time, c.lift_duration)
            s_pull, ds_pull = min_jerk(t, c.lift_time, c.pull_duration)
            px = c.start_x * (1 - s_reach) + c.pull_distance * s_pull
            vx = -c.start_x * ds_reach + c.pull_distance * ds_pull
            return px, c.grasp_height + c.lift_height * s_lift, vx, c.lift_height * ds_lift

        px, pz, vx, vz = script(t)
        if self._abort is not None:  # after an abort: no more lift or pull; it stays, then withdraws
            x_a, z_a, _, _ = script(self._abort)
            after = t >= self._abort
            s_w, ds_w = min_jerk(t, self._given(given) + c.withdraw_delay, c.withdraw_duration)
            px = np.where(after, x_a + (c.start_x - x_a) * s_w, px)
            vx = np.where(after, (c.start_x - x_a) * ds_w, vx)
            pz = np.where(after, z_a, pz)
            vz = np.where(after, 0.0, vz)
        zero = np.zeros_like(t)
        return np.stack([px, zero, pz], axis=-1), np.stack([vx, zero, vz], axis=-1)

    def grip(self, t, *, given: float | None = None):
        """The taker's commanded grip [N] per finger at time(s) ``t`` [s] (0 while open); after an abort it
        falls over release_duration from ``given`` (see :meth:`carriage`)."""
        c = self._config
        opening = min_jerk(t, self._given(given), c.release_duration)[0]
        return c.grip * min_jerk(t, c.contact_time, c.close_duration)[0] * (1.0 - opening)

    def load(self, t, *, hold: float = math.inf):
        """Upward force [N] the taker's arm adds to carry the baton at time(s) ``t`` [s]; after an abort it
        falls to 0, and from ``hold`` [s] (the taker holds on; inf = never) it rises again over
        load_duration to load_share x the baton's weight."""
        c = self._config
        carried = c.load_share * self._baton_weight
        s = min_jerk(t, c.contact_time + c.load_delay, c.load_duration)[0]
        return carried * (s * self._support(t) + min_jerk(t, hold, c.load_duration)[0])

    def horizontal(self, t):
        """Force [N] along +x_W the taker's arm adds at time(s) ``t`` [s]: a push towards the giver while it
        closes its fingers, then a pull that grows with the load it takes (as in the Handovers@RPL data: tared
        f_z < 0 at the touch, then > 0)."""
        c = self._config
        closing = min_jerk(t, c.contact_time, c.close_duration)[0]
        push = c.push * 4.0 * closing * (1.0 - closing)  # a bump, 0 -> push -> 0 over the close
        pull = c.pull * min_jerk(t, c.contact_time + c.load_delay, c.load_duration)[0]
        return (pull - push) * self._support(t)

    def sample_many(self, t: np.ndarray, *, given: float | None = None, hold: float = math.inf) -> np.ndarray:
        """The script at n times ``t`` [s]: (n, 16) rows [desired_state (10), actuation (5), grip (1)].

        Args:
            t: (n,) times [s].
            given: after an abort, the time [s] the giver has the load again (inf: not yet); default the
                abort time (a taker that does not feel lets go at once).
            hold: the time [s] the taker holds on after an abort (inf: it does not).
        """
        c = self._config
        t = np.asarray(t, dtype=float).reshape(-1)
        q, v = self.carriage(t, given=given)
        grip = self.grip(t, given=given)
        closing = (t >= c.contact_time) & ((t < self._given(given)) | (grip > 0.05 * c.grip))
        zeros = np.zeros((len(t), 2))
        return np.column_stack(
            [
                q,
                zeros,
                v,
                zeros,  # desired_state
                self.horizontal(t),
                np.zeros(len(t)),
                self._hand_weight + self.load(t, hold=hold),  # carriage feed-forward
                np.where(closing, -grip, c.open_force),
                np.where(closing, grip, -c.open_force),  # fingers
                grip,
            ]
        )

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The script at time ``t`` [s]: desired_state (10,), actuation (5,), grip_force (1,)."""
        row = self.sample_many(np.array([t]))[0]
        return row[:10], row[10:15], row[15:]

    def phase_at(self, t: float, *, hold: float = math.inf) -> int:
        """The :class:`gripmpc.sim.human_taker.TakerPhase` code of the script at time ``t`` [s] (see the
        ``phase`` output); ``hold`` as in :meth:`sample_many`."""
        c, P = self._config, self._phases
        if t >= hold:
            return int(P.TAKING if t < hold + c.load_duration else P.DONE)
        if self._abort is not None and t >= self._abort:
            return int(P.ABORTING)
        for phase, end in (
            (P.WAITING, c.reach_start),
            (P.REACHING, c.contact_time),
            (P.CLOSING, c.contact_time + c.close_duration),
            (P.TAKING, c.lift_time),
            (P.WITHDRAWING, c.lift_time + max(c.lift_duration, c.pull_duration)),
        ):
            if t < end:
                return int(phase)
        return int(P.DONE)

    def _row(self, t: float) -> tuple[np.ndarray, bool]:
        """The script at ``t`` and whether it differs from the sample one period earlier, from a cache of
        _BLOCK samples on the period grid (computed vectorised).

        The cache changes no result (the rows are a pure function of time); times off the grid are computed.
        """
        k = round(t / self._period)
        if abs(k * self._period - t) > 1e-9:
            return self.sample_many(np.array([t]))[0], True
        if not (self._block_start < k < self._block_start + _BLOCK):
            self._block_start = k - 1  # one sample of overlap: the first row's change needs its predecessor
            self._block = self.sample_many((k - 1 + np.arange(_BLOCK)) * self._period)
            self._changed = np.concatenate([[True], np.any(self._block[1:] != self._block[:-1], axis=1)])
        i = k - self._block_start
        return self._block[i], bool(self._changed[i])

    def _feel(self, context, memory: np.ndarray) -> None:
        """After the abort, with ``touch`` connected: filter the felt load and decide, once, whether the
        giver has the load again (memory[1]) or the taker holds on (memory[2])."""
        c, t = self._config, context.get_time()
        felt = -float(self._touch.Eval(context)[2])  # the baton presses the fingers down with its load
        if math.isnan(memory[0]):
            memory[0] = felt  # from the abort on: no filter lag at the start
        else:
            memory[0] += (1.0 - math.exp(-self._period / c.felt_time_constant)) * (felt - memory[0])
        if math.isinf(memory[1]) and math.isinf(memory[2]):
            if memory[0] < 0.5 * self._baton_weight:
                memory[1] = t  # the giver carries the baton again: let go of it, then withdraw
            elif t >= self._abort + c.release_duration + 3.0 * c.felt_time_constant - 1e-9:
                memory[2] = t  # its support is gone and it still feels the weight: nobody else holds it

    def _update(self, context, discrete_state):
        # The values for the period that starts now (the event time is the context's time).
        t = context.get_time()
        feels = self._abort is not None and t >= self._abort - 1e-9 and self._touch.HasValue(context)
        if feels:
            memory = context.get_discrete_state(self._memory).get_value().copy()
            self._feel(context, memory)
            discrete_state.get_mutable_vector(self._memory).SetFromVector(memory)
            row, changed = self.sample_many(np.array([t]), given=memory[1], hold=memory[2])[0], True
            hold = memory[2]
        else:
            (row, changed), hold = self._row(t), math.inf
        discrete_state.get_mutable_vector(self._phase).SetAtIndex(0, float(self.phase_at(t, hold=hold)))
        if t > 0 and not changed:
            return  # unchanged since the last sample: the state (pre-filled with the current values) stays
        discrete_state.get_mutable_vector(self._desired).SetFromVector(row[:10])
        discrete_state.get_mutable_vector(self._actuation).SetFromVector(row[10:15])
        discrete_state.get_mutable_vector(self._grip).SetFromVector(row[15:])
