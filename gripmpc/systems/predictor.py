"""GripForcePredictor: the learned giver-grip forecast as a 120 Hz Drake system.

The system streams the wrist wrench, tared as the forecaster's training data were
(:func:`gripmpc.data.handover.giver_hold_tare`), turned into the interaction frame
(:mod:`gripmpc.systems.frames`) and into what the baton's middle sensor of the training data would read
(:func:`gripmpc.data.sensor_map.middle_sensor_matrix`: it sees 0.80 of a load passed between the hands, with
torques about its own centre), through the forecaster's pure LSTM step
(:meth:`gripmpc.models.forecaster.GripForecaster.step`, numpy, O(1) per tick); a forecaster that reads the
held mass gets the mass of the hold the lane tared on (:func:`gripmpc.data.sensor_map.held_mass_kg`). The
recurrent state, the tares and the trailing tare buffer are Drake discrete state: contexts clone, simulations
replay.

**When it arms.** The forecaster was trained on windows that start 260–1250 ms before the grip crossing and
end 0–250 ms before it, tared on the giver-only hold. A deployed window therefore has to start a few hundred
ms before the taker arrives, which is not known in advance. The predictor runs two *lanes* (two LSTM states,
two tares) on a rolling basis: a lane *arms* (tare = :func:`giver_hold_tare` of the trailing 100 ms of wrist
wrench, LSTM state reset, window starts at this sample) and re-arms whenever its window reaches
``window_max`` s. Lane A first arms after ``arm_delay`` s of valid samples, lane B ``window_max / 2`` s later,
so from then on the older lane's window is always ``(window_max / 2, window_max]`` long (0.5–1 s by default:
inside the trained range), and its tare was taken at least ``window_max / 2`` s earlier, i.e. on the
giver-only hold before the taker's first touch. When ``release`` first reads 1 the older lane becomes the
*active* lane: it stops re-arming and keeps streaming; the other lane stops.

**What it outputs.** Before release starts: ``hold_grip`` over the whole horizon, except that the streaming
predictor (below) with ``follow_before_release`` follows the learned grip level of the older lane: ``hold_grip
· min(1, forecast[0] / f_hold)``, ``f_hold`` the forecast's own level on the hold (an exponential average of
``forecast[0]`` since the first lane armed, time constant ``hold_level_time_constant``; while ``f_hold <
min_forecast_start`` there is no level to follow: hold). So when the taker starts to take the load, the grip
falls with the learned giver's as soon as the wrench shows it, before the release trigger has confirmed the
release (in the recorded Handovers@RPL sample the human giver's grip has already fallen from 18.1 to 15.3 N
when the interaction force has changed by the trigger's 0.8 N); on a quiet hold it stays within the forecast's
own jitter below ``hold_grip``. From the tick release starts: the active lane's forecast scaled to start from
the robot's current grip reference. The scale ``hold_grip / max(f, min_forecast_start)`` (clipped to ``[0,
max_scale]``), with ``f = f_hold`` when following and ``f = forecast[0]`` of that tick otherwise, is frozen at
that tick, so the human-like profile keeps its shape and still falls to 0, and the reference goes on from
where it was; it is clipped at >= 0. The controller keeps the no-slip floor on top of any reference, before
release too. A release that arrives before any lane is armed arms lane A on the spot.

Which forecast, ``after_release`` (a constructor argument; the ``lstm`` release policy streams,
``lstm_frozen`` plays out the paper's frozen profile):

* ``"frozen"``: the profile forecast at the tick release starts is *played out*, as the paper
  proposes (the giver computes its grip variation beforehand): ``j`` ticks later the reference is
  ``scale · profile[j:]`` followed by zeros (past the forecast horizon the release is complete). A forecaster
  trained on windows ending 0–250 ms before the crossing does not know how far into the release it already
  is: streamed on, it keeps forecasting "the fall starts now" (measured on the real sample with a checkpoint
  trained on synthetic data: forecast[0] stays at 14–17 N from 125 ms before to 330 ms after the crossing
  while the giver's grip went to 0), so a receding reference built from it would never fall.
* ``"streaming"`` (default): the latest forecast of the active lane every tick, scaled (the receding-horizon
  variant, for forecasters trained on windows that also end during the transfer, so that they track the
  release phase).

The active lane keeps streaming after release either way (the ``forecast`` output, for logs and plots).

**Faults.** A wrist wrench sample with a NaN/inf entry is skipped: no state changes (buffer, lanes, ages,
release latch), so nothing non-finite ever reaches the LSTM or the output. Windows and delays count valid
samples. The one exception is time itself: a ``"frozen"`` profile being played out advances by one tick on a
dropped sample too. A ``release`` input that is NaN reads as 0.
"""

import copy
import dataclasses as dc
import logging
import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from gripmpc.data.handover import RATE_HZ, TARE_WINDOW_S, giver_hold_tare
from gripmpc.data.sensor_map import held_mass_kg, middle_sensor_matrix
from gripmpc.systems.frames import DEFAULT_R_IG, as_rotation, interaction_matrix

log = logging.getLogger(__name__)

# Indices into the "scalars" discrete-state group.
_N_BUF = 0  # valid samples held in the tare buffer (<= buffer length)
_N_VALID = 1  # valid wrist samples seen since the start
_ARMED = (2, 3)  # lane A / lane B armed (0/1)
_AGE = (4, 5)  # samples in each lane's window (since its last arming, this sample included)
_RELEASED = 6  # release has started (latched, 0/1)
_ACTIVE = 7  # the lane followed after release starts (0/1), -1 before
_SCALE = 8  # frozen reference scale hold_grip / forecast[0], or / f_hold when following (0 before release)
_WINDOW = 9  # window length [samples] of the active lane when release started
_ELAPSED = 10  # ticks since release started (the position in a frozen profile)
_HOLD_LEVEL = 11  # f_hold: the forecast's level on the hold [N] (0 before any lane is armed)
_N_SCALARS = 12
_AFTER_RELEASE = ("frozen", "streaming")
_MIN_HELD_MASS_KG = 0.05  # [kg] floor on the held mass read from a tare (an empty or badly zeroed gripper)


@dc.dataclass
class PredictorConfig:
    """Settings of :class:`GripForcePredictor` (builtins only, so a scenario can nest and YAML-load it)."""

    checkpoint: str | None = None  # forecaster checkpoint file; None = the shipped default forecaster.pt
    hold_grip: float = 20.0  # [N] grip reference before release starts (a human giver holds 18-20 N)
    arm_delay: float = 0.25  # [s] of valid wrist samples before lane A first arms (tare + LSTM reset)
    window_max: float = 1.0  # [s] a lane re-arms when its window reaches this (window at release: (w/2, w])
    min_forecast_start: float = 1.0  # [N] floor on forecast[0] (f_hold when following) in the release scale
    max_scale: float = 3.0  # upper bound on that scale (a forecast starting near 0 must not blow up)
    # Streaming only: before release, follow the learned grip level, hold_grip * min(1, forecast[0] / f_hold)
    # (module docstring); False holds hold_grip until release (the ablation).
    follow_before_release: bool = True
    hold_level_time_constant: float = 0.25  # [s] of the exponential average f_hold of forecast[0] on the hold
    R_IG: list[list[float]] = dc.field(default_factory=lambda: DEFAULT_R_IG.tolist())  # G -> I rotation


def _validate(config: PredictorConfig) -> None:
    def positive(name: str, value, *, allow_zero: bool = False) -> None:
        ok = (
            isinstance(value, int | float)
            and math.isfinite(value)
            and (value >= 0 if allow_zero else value > 0)
        )
        if not ok:
            raise ValueError(
                f"PredictorConfig.{name}: expected a finite number {'>=' if allow_zero else '>'} 0, "
                f"got {value!r}"
            )

    positive("hold_grip", config.hold_grip, allow_zero=True)
    positive("arm_delay", config.arm_delay, allow_zero=True)
    positive("window_max", config.window_max)
    positive("min_forecast_start", config.min_forecast_start)
    positive("max_scale", config.max_scale)
    positive("hold_level_time_constant", config.hold_level_time_constant)
    if not isinstance(config.follow_before_release, bool):
        got = config.follow_before_release
        raise ValueError(f"PredictorConfig.follow_before_release: expected true or false, got {got!r}")
    if round(config.window_max * RATE_HZ) < 2:
        raise ValueError(
            f"PredictorConfig.window_max: {config.window_max} s is under two samples at {RATE_HZ} Hz"
        )
    as_rotation(config.R_IG, "PredictorConfig.R_IG")


class GripForcePredictor(LeafSystem):
    """Human-like grip-force reference from the wrist wrench, with the learned forecaster, at 120 Hz.

    Ports (connect by name):
        input ``wrench``: (6,) wrist wrench [fx, fy, fz, tx, ty, tz] [N, N·m] in the gripper frame G, about
            G's origin (the wrench the gripper applies to the object; a static hold of mass m reads
            (0, 0, m·g, 0, 0, 0)). NaN entries mark a dropped sample (skipped).
        input ``release``: (1,) 1.0 once the taker's interaction is detected (e.g. :class:`ReleaseTrigger`);
            >= 0.5 counts as set, NaN as 0. Latched inside.
        output ``grip_force_reference``: (70,) giver grip reference [N] at this tick and the next 69 ticks
            (1/120 s apart): before release ``hold_grip`` (following: the learned grip level, at most
            ``hold_grip``), the scaled forecast after. From state (no direct feedthrough).
        output ``forecast``: (70,) raw forecast [N] of the older (after release: the active) lane, unscaled;
            zeros before any lane is armed. From state. For logging and plots.

    State (discrete, all updated every 1/120 s, offset 0): group 0 the reference (70), 1 the forecast (70),
    2 the memory, one vector (fewer Python-Drake crossings per tick), in this order: the LSTM states of lanes
    A and B (2 × state_size), their tares in G (2 × 6), the trailing tare buffer of wrist wrench samples in G
    (n × 6, oldest first; n = 100 ms), the scalars (counters, armed flags, window ages, release latch, active
    lane, frozen scale, ticks since release, hold level f_hold), the forecast frozen when release started
    (70, unscaled). See the module docstring for the design.

    Args:
        config: settings (None = defaults, shipped checkpoint).
        forecaster: an already loaded :class:`~gripmpc.models.forecaster.GripForecaster` to use instead of
            loading ``config.checkpoint`` (its weights are read, never its streaming state).
        after_release: ``"streaming"`` (the latest forecast every tick) or ``"frozen"`` (the forecast at the
            tick release starts, played out); see the module docstring.

    Raises:
        ValueError: on a bad config field (named), an unusable checkpoint (file named), or a forecaster whose
            horizon or rate does not match 120 Hz.
    """

    def __init__(
        self, config: PredictorConfig | None = None, *, forecaster=None, after_release: str = "streaming"
    ):
        super().__init__()
        config = PredictorConfig() if config is None else config
        if not isinstance(config, PredictorConfig):
            raise ValueError(f"config: expected a PredictorConfig, got {type(config).__name__}")
        self._config = config = copy.deepcopy(config)  # later edits of the caller's object do not leak in
        _validate(config)
        if after_release not in _AFTER_RELEASE:
            raise ValueError(f"after_release: expected one of {_AFTER_RELEASE}, got {after_release!r}")
        self._frozen = after_release == "frozen"
        self._follows = config.follow_before_release and not self._frozen
        self._hold_gain = 1.0 - math.exp(-1.0 / (RATE_HZ * config.hold_level_time_constant))
        if forecaster is None:
            from gripmpc.models.forecaster import load_forecaster

            forecaster = load_forecaster(config.checkpoint)
        for attr in ("step", "initial_state", "state_size", "horizon", "rate_hz"):
            if not hasattr(forecaster, attr):
                raise ValueError(
                    f"forecaster: {type(forecaster).__name__} has no {attr!r} (need a GripForecaster)"
                )
        if abs(float(forecaster.rate_hz) - RATE_HZ) > 1e-9:
            raise ValueError(f"forecaster: rate {forecaster.rate_hz} Hz, the predictor runs at {RATE_HZ} Hz")
        self._forecaster = forecaster  # weights: a plain attribute, not state
        # Wrist wrench in G -> the baton's middle sensor in I: the forecaster's input (data.sensor_map).
        to_I = interaction_matrix(as_rotation(config.R_IG, "PredictorConfig.R_IG"))  # (6, 6)
        self._to_input = middle_sensor_matrix() @ to_I
        self._mass_input = bool(getattr(forecaster, "mass_input", False))
        self._horizon = H = int(forecaster.horizon)
        self._state_size = int(forecaster.state_size)
        self._n_tare = round(TARE_WINDOW_S * RATE_HZ)
        self._arm_at = round(config.arm_delay * RATE_HZ)  # lane A first arms on valid sample number max(1, .)
        self._window_n = round(config.window_max * RATE_HZ)
        self._stagger = self._window_n // 2
        self.period = 1.0 / RATE_HZ

        self._wrench = self.DeclareVectorInputPort("wrench", 6)
        self._release = self.DeclareVectorInputPort("release", 1)
        self._reference = self.DeclareDiscreteState(np.full(H, config.hold_grip))
        self._forecast = self.DeclareDiscreteState(np.zeros(H))
        lstm0 = np.concatenate([forecaster.initial_state(), forecaster.initial_state()])
        scalars = np.zeros(_N_SCALARS)
        scalars[_ACTIVE] = -1.0
        parts = (lstm0, np.zeros(12), np.zeros(self._n_tare * 6), scalars, np.zeros(H))
        bounds = np.cumsum([0, *(part.size for part in parts)])
        self._m_lstm, self._m_tare, self._m_buffer, self._m_scalars, self._m_profile = (
            slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)
        )
        self._memory = self.DeclareDiscreteState(np.concatenate(parts))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareStateOutputPort("grip_force_reference", self._reference)
        self.DeclareStateOutputPort("forecast", self._forecast)

    @property
    def config(self) -> PredictorConfig:
        """A copy of the settings in use."""
        return dc.replace(self._config)

    @property
    def after_release(self) -> str:
        """``"frozen"`` or ``"streaming"``: which forecast the reference follows after release starts."""
        return "frozen" if self._frozen else "streaming"

    @property
    def forecaster(self):
        """The forecaster whose weights are used (its own streaming state is never touched)."""
        return self._forecaster

    @property
    def horizon(self) -> int:
        """Length of the reference [samples at 120 Hz]."""
        return self._horizon

    def scalars(self, context) -> dict:
        """Readable view of the scalar state in ``context`` (counters, flags, lanes, scale)."""
        s = context.get_discrete_state(self._memory).get_value()[self._m_scalars]
        return dict(
            n_valid=int(s[_N_VALID]),
            armed=(bool(s[_ARMED[0]]), bool(s[_ARMED[1]])),
            window=(int(s[_AGE[0]]), int(s[_AGE[1]])),
            released=bool(s[_RELEASED]),
            active_lane=int(s[_ACTIVE]),
            scale=float(s[_SCALE]),
            release_window=int(s[_WINDOW]),
            elapsed=int(s[_ELAPSED]),
            hold_level=float(s[_HOLD_LEVEL]),
        )

    def tare(self, context, lane: int) -> np.ndarray:
        """(6,) the tare [N, N·m] in G that lane ``lane`` (0 = A, 1 = B) last armed with."""
        return (
            context.get_discrete_state(self._memory).get_value()[self._m_tare][6 * lane : 6 * lane + 6].copy()
        )

    # -- the 120 Hz update --------------------------------------------------------------------------------
    def _update(self, context, discrete_state) -> None:
        w = np.asarray(self._wrench.Eval(context), dtype=float)
        if not np.isfinite(w).all():  # dropped sample: hold every state but the clock of a frozen profile
            memory = context.get_discrete_state(self._memory).get_value()
            if memory[self._m_scalars][_RELEASED] and self._frozen:
                memory = memory.copy()
                s = memory[self._m_scalars]
                s[_ELAPSED] += 1
                profile = memory[self._m_profile]
                discrete_state.get_mutable_vector(self._reference).SetFromVector(self._played(profile, s))
                discrete_state.get_mutable_vector(self._memory).SetFromVector(memory)
            return
        release_in = float(self._release.Eval(context)[0])
        release_now = release_in >= 0.5  # NaN >= 0.5 is False

        memory = context.get_discrete_state(self._memory).get_value().copy()  # the views below write into it
        s = memory[self._m_scalars]
        lstm = memory[self._m_lstm]
        tare = memory[self._m_tare]
        buf = memory[self._m_buffer].reshape(self._n_tare, 6)
        forecast = context.get_discrete_state(self._forecast).get_value().copy()

        # trailing 100 ms tare buffer (oldest first)
        buf[:-1] = buf[1:]
        buf[-1] = w
        s[_N_BUF] = min(s[_N_BUF] + 1, self._n_tare)
        s[_N_VALID] += 1
        n_valid = int(s[_N_VALID])
        released = bool(s[_RELEASED])
        nothing_armed = not (s[_ARMED[0]] or s[_ARMED[1]])

        S = self._state_size
        lane_forecast = [None, None]
        for lane in (0, 1):
            if released and lane != int(s[_ACTIVE]):
                continue  # after release only the active lane streams
            first_arm = self._arm_at + lane * self._stagger
            arm = (
                (not s[_ARMED[lane]] and n_valid >= max(1, first_arm))
                or (not released and s[_ARMED[lane]] and s[_AGE[lane]] >= self._window_n)
                or (lane == 0 and release_now and nothing_armed)
            )
            if arm:
                n = int(s[_N_BUF])
                tare[6 * lane : 6 * lane + 6] = giver_hold_tare(buf[self._n_tare - n :])
                lstm[lane * S : (lane + 1) * S] = self._forecaster.initial_state()
                s[_ARMED[lane]] = 1.0
                s[_AGE[lane]] = 0.0
            if not s[_ARMED[lane]]:
                continue
            lane_tare = tare[6 * lane : 6 * lane + 6]
            x = self._to_input @ (w - lane_tare)  # tared, as the middle sensor would read it, in I
            if self._mass_input:  # the mass it holds, from the hold it tared on
                mass = max(held_mass_kg(lane_tare), _MIN_HELD_MASS_KG)
                new_state, f = self._forecaster.step(lstm[lane * S : (lane + 1) * S], x, held_mass_kg=mass)
            else:
                new_state, f = self._forecaster.step(lstm[lane * S : (lane + 1) * S], x)
            lstm[lane * S : (lane + 1) * S] = new_state
            s[_AGE[lane]] += 1.0
            lane_forecast[lane] = np.asarray(f, dtype=float)
            if not (np.isfinite(new_state).all() and np.isfinite(f).all()):
                log.warning("forecaster returned non-finite values; sample skipped")
                return  # hold every state: never let a NaN into the state or the reference

        if released:
            lead = int(s[_ACTIVE])
        else:
            armed = [lane for lane in (0, 1) if s[_ARMED[lane]]]
            lead = max(armed, key=lambda lane: s[_AGE[lane]]) if armed else -1
        if lead >= 0:
            forecast = lane_forecast[lead]

        following = self._follows and lead >= 0
        if following and not released:  # f_hold: the forecast's own level on the hold
            f0 = float(forecast[0])
            s[_HOLD_LEVEL] = (
                f0 if s[_HOLD_LEVEL] <= 0.0 else s[_HOLD_LEVEL] + self._hold_gain * (f0 - s[_HOLD_LEVEL])
            )
        # a forecaster whose own hold level is below min_forecast_start gives no level to follow
        following = following and s[_HOLD_LEVEL] >= self._config.min_forecast_start
        if release_now and not released and lead >= 0:
            s[_RELEASED] = 1.0
            s[_ACTIVE] = float(lead)
            s[_WINDOW] = s[_AGE[lead]]
            level = float(s[_HOLD_LEVEL]) if following else float(forecast[0])
            start = max(level, self._config.min_forecast_start)
            s[_SCALE] = min(max(self._config.hold_grip / start, 0.0), self._config.max_scale)
            s[_ELAPSED] = -1.0  # +1 below: 0 on the release tick
            memory[self._m_profile] = forecast
            released = True
            log.info(
                "release starts: lane %s, window %d samples, scale %.3f", "AB"[lead], s[_WINDOW], s[_SCALE]
            )

        if released:
            s[_ELAPSED] += 1
            if self._frozen:
                profile = memory[self._m_profile]
                reference = self._played(profile, s)
            else:
                reference = np.maximum(s[_SCALE] * forecast, 0.0)
        elif following:  # the learned grip level, never above the hold grip
            level = max(float(forecast[0]), 0.0) / float(s[_HOLD_LEVEL])
            reference = np.full(self._horizon, self._config.hold_grip * min(1.0, level))
        else:
            reference = np.full(self._horizon, self._config.hold_grip)

        discrete_state.get_mutable_vector(self._reference).SetFromVector(reference)
        discrete_state.get_mutable_vector(self._forecast).SetFromVector(forecast)
        discrete_state.get_mutable_vector(self._memory).SetFromVector(memory)

    def _played(self, profile: np.ndarray, s: np.ndarray) -> np.ndarray:
        """(H,) the frozen profile ``s[_ELAPSED]`` ticks in, scaled, zeros past its horizon, >= 0."""
        j = min(int(s[_ELAPSED]), self._horizon)
        out = np.zeros(self._horizon)
        out[: self._horizon - j] = profile[j:]
        return np.maximum(s[_SCALE] * out, 0.0)


__all__ = ["GripForcePredictor", "PredictorConfig"]
