"""Scripted human taker: reach, close with a human-like grip, take the load, lift and pull away, or abort."""

import dataclasses as dc

import numpy as np
from pydrake.systems.framework import LeafSystem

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
    release_duration: float = 0.1  # on abort: the taker's grip and load fall to zero in [s]
    withdraw_delay: float = 0.2  # on abort: the hand starts withdrawing this long after the abort [s]
    withdraw_duration: float = 0.5  # [s]
    open_force: float = 5.0  # force [N] that holds each finger open


def _min_jerk(t, start: float, duration: float):
    """Minimum-jerk blend s(t) in [0, 1] from ``start`` over ``duration`` [s], and its rate ds/dt [1/s].

    ``t`` may be a float or an array of times (then both results are arrays of its shape).
    """
    t = np.asarray(t, dtype=float)
    if duration <= 0:
        return np.where(t >= start, 1.0, 0.0), np.zeros_like(t)
    tau = np.clip((t - start) / duration, 0.0, 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2 / duration
    return s, ds


def _min_jerk_acceleration(t: float, start: float, duration: float) -> float:
    """d²s/dt² [1/s²] of :func:`_min_jerk`'s blend at time ``t`` (0 outside the blend)."""
    if duration <= 0 or not start < t < start + duration:
        return 0.0
    tau = (t - start) / duration
    return 60 * tau * (1 - tau) * (1 - 2 * tau) / duration**2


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
    if config.open_force <= 0:
        raise ValueError(f"taker.open_force: expected a value > 0, got {config.open_force}")
    if not (0 <= config.reach_start <= config.contact_time <= config.lift_time):
        raise ValueError(
            "taker: expected 0 <= reach_start <= contact_time <= lift_time, got "
            f"{config.reach_start}, {config.contact_time}, {config.lift_time}"
        )
    if abort_time is not None and not (np.isfinite(abort_time) and abort_time >= 0):
        raise ValueError(f"taker_abort_time: expected null or a value >= 0 [s], got {abort_time}")


class ScriptedTaker(LeafSystem):
    """The taker's hand, scripted like a person; a source system (its outputs depend on time only).

    The script is sampled every ``period`` into discrete state (zero-order hold), which the ports read.

    Output ports:
        desired_state: (10,) the taker model instance's desired state [m, m/s] for the plant's
            ``desired_state`` input: carriage (x, y, z) positions of H in W, two finger entries (ignored: the
            fingers have no PD), then the five velocities.
        actuation: (5,) actuation [N] for the taker instance (order x, y, z, left finger, right finger): on
            the carriage, feed-forward added to the implicit PD (x: the push, then the pull; z: the hand's
            weight plus the share of the baton's weight the taker carries); on the fingers, the squeeze
            (left -f, right +f, finger axes +y) or, while open, +-open_force outwards.
        grip_force: (1,) the taker's commanded grip [N] (per finger).

    Script: wait at start_x; reach (minimum jerk) to x = 0 by contact_time; close with a minimum-jerk grip
    rising to ``grip`` over close_duration; after load_delay, take the load (upward force rising to
    load_share x baton weight over load_duration); at lift_time lift by lift_height and pull away by
    pull_distance. With ``abort_time`` (s after contact_time), the taker instead lets go there: grip and
    load fall to zero over release_duration, the fingers open, and after withdraw_delay the hand withdraws
    to start_x.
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
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareStateOutputPort("desired_state", self._desired)
        self.DeclareStateOutputPort("actuation", self._actuation)
        self.DeclareStateOutputPort("grip_force", self._grip)

    @property
    def config(self) -> TakerConfig:
        """A copy of the script."""
        return dc.replace(self._config)

    @property
    def abort_time(self) -> float | None:
        """Simulation time [s] of the abort, or None."""
        return self._abort

    def _let_go(self, t):
        """1 before the abort (or without one), falling to 0 over release_duration after it."""
        if self._abort is None:
            return np.ones_like(np.asarray(t, dtype=float))
        return 1.0 - _min_jerk(t, self._abort, self._config.release_duration)[0]

    def carriage(self, t):
        """Position [m] and velocity [m/s] of H the script asks for at time(s) ``t`` [s]: (3,) each for a
        float ``t``, (n, 3) each for an array of n times."""
        c = self._config
        t = np.asarray(t, dtype=float)
        s_reach, ds_reach = _min_jerk(t, c.reach_start, c.contact_time - c.reach_start)
        x = c.start_x * (1 - s_reach)
        vx = -c.start_x * ds_reach
        s_lift, ds_lift = _min_jerk(t, c.lift_time, c.lift_duration)
        s_pull, ds_pull = _min_jerk(t, c.lift_time, c.pull_duration)
        px, pz = x + c.pull_distance * s_pull, c.grasp_height + c.lift_height * s_lift
        vxx, vz = vx + c.pull_distance * ds_pull, c.lift_height * ds_lift
        if self._abort is not None:  # after an abort: no lift or pull, withdraw to start_x instead
            after = t >= self._abort
            s_w, ds_w = _min_jerk(t, self._abort + c.withdraw_delay, c.withdraw_duration)
            px = np.where(after, x + (c.start_x - x) * s_w, px)
            vxx = np.where(after, vx + (c.start_x - x) * ds_w, vxx)
            pz = np.where(after, c.grasp_height, pz)
            vz = np.where(after, 0.0, vz)
        zero = np.zeros_like(t)
        return np.stack([px, zero, pz], axis=-1), np.stack([vxx, zero, vz], axis=-1)

    def grip(self, t):
        """The taker's commanded grip [N] per finger at time(s) ``t`` [s] (0 while open)."""
        c = self._config
        return c.grip * _min_jerk(t, c.contact_time, c.close_duration)[0] * self._let_go(t)

    def load(self, t):
        """Upward force [N] the taker's arm adds to carry the baton at time(s) ``t`` [s]."""
        c = self._config
        s = _min_jerk(t, c.contact_time + c.load_delay, c.load_duration)[0]
        return c.load_share * self._baton_weight * s * self._let_go(t)

    def horizontal(self, t):
        """Force [N] along +x_W the taker's arm adds at time(s) ``t`` [s]: a push towards the giver while it
        closes its fingers, then a pull that grows with the load it takes (as in the Handovers@RPL data: tared
        f_z < 0 at the touch, then > 0)."""
        c = self._config
        closing = _min_jerk(t, c.contact_time, c.close_duration)[0]
        push = c.push * 4.0 * closing * (1.0 - closing)  # a bump, 0 -> push -> 0 over the close
        pull = c.pull * _min_jerk(t, c.contact_time + c.load_delay, c.load_duration)[0]
        return (pull - push) * self._let_go(t)

    def sample_many(self, t: np.ndarray) -> np.ndarray:
        """The script at n times ``t`` [s]: (n, 16) rows [desired_state (10), actuation (5), grip (1)]."""
        c = self._config
        t = np.asarray(t, dtype=float).reshape(-1)
        q, v = self.carriage(t)
        grip = self.grip(t)
        closing = t >= c.contact_time
        if self._abort is not None:
            closing &= (t < self._abort) | (grip > 0.05 * c.grip)
        zeros = np.zeros((len(t), 2))
        return np.column_stack(
            [
                q,
                zeros,
                v,
                zeros,  # desired_state
                self.horizontal(t),
                np.zeros(len(t)),
                self._hand_weight + self.load(t),  # carriage feed-forward
                np.where(closing, -grip, c.open_force),
                np.where(closing, grip, -c.open_force),  # fingers
                grip,
            ]
        )

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The script at time ``t`` [s]: desired_state (10,), actuation (5,), grip_force (1,)."""
        row = self.sample_many(np.array([t]))[0]
        return row[:10], row[10:15], row[15:]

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

    def _update(self, context, discrete_state):
        # The values for the period that starts now (the event time is the context's time).
        t = context.get_time()
        row, changed = self._row(t)
        if t > 0 and not changed:
            return  # unchanged since the last sample: the state (pre-filled with the current values) stays
        discrete_state.get_mutable_vector(self._desired).SetFromVector(row[:10])
        discrete_state.get_mutable_vector(self._actuation).SetFromVector(row[10:15])
        discrete_state.get_mutable_vector(self._grip).SetFromVector(row[15:])
