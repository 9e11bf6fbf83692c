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
two tares) on a rolling basis: a lane *arms* (tare = :func:`gripmpc.data.handover.giver_hold_tare` of the
trailing 100 ms of wrist wrench, LSTM state reset, window starts at this sample) and re-arms whenever its
window reaches ``window_max`` s. Lane A first arms after ``arm_delay`` s of valid samples, lane B
``window_max / 2`` s later, so from then on the older lane's window is always ``(window_max / 2,
window_max]`` long (0.5–1 s by default: inside the trained range), and its tare was taken at least
``window_max / 2`` s earlier, i.e. on the giver-only hold before the taker's first touch. When ``release``
first reads 1 the older lane becomes the *active* lane: it stops re-arming and keeps streaming; the other lane
stops.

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

from gripmpc.control.lanes import LaneParams, PredictorState, predictor_step
from gripmpc.data.handover import RATE_HZ, TARE_WINDOW_S
from gripmpc.data.sensor_map import middle_sensor_matrix
from gripmpc.systems.frames import DEFAULT_R_IG, as_rotation, interaction_matrix

log = logging.getLogger(__name__)

_AFTER_RELEASE = ("frozen", "streaming")


@dc.dataclass
class PredictorConfig:
    """Settings of :class:`GripForcePredictor` (builtins only, so a scenario can nest and YAML-load it)."""

    checkpoint: str | None = None  # forecaster checkpoint file; None = the shipped default forecaster.npz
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
    2 the memory, one vector (fewer Python-Drake crossings per tick): a
    :class:`gripmpc.control.lanes.PredictorState` packed (LSTM states, tares, tare buffer, counters, release
    latch, frozen profile; see :meth:`state`). Each tick is :func:`gripmpc.control.lanes.predictor_step`, a
    Drake-free function of that state. See the module docstring for the design.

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
        window_n = round(config.window_max * RATE_HZ)
        self._params = LaneParams(
            hold_grip=config.hold_grip,
            min_forecast_start=config.min_forecast_start,
            max_scale=config.max_scale,
            frozen=self._frozen,
            follows=self._follows,
            hold_gain=self._hold_gain,
            to_input=self._to_input,
            mass_input=self._mass_input,
            horizon=H,
            state_size=self._state_size,
            n_tare=round(TARE_WINDOW_S * RATE_HZ),
            arm_at=round(config.arm_delay * RATE_HZ),  # lane A first arms on valid sample number max(1, .)
            window_n=window_n,
            stagger=window_n // 2,
        )
        self.period = 1.0 / RATE_HZ

        self._wrench = self.DeclareVectorInputPort("wrench", 6)
        self._release = self.DeclareVectorInputPort("release", 1)
        self._reference = self.DeclareDiscreteState(np.full(H, config.hold_grip))
        self._forecast = self.DeclareDiscreteState(np.zeros(H))
        initial = PredictorState.initial(forecaster.initial_state(), self._params)
        self._memory = self.DeclareDiscreteState(initial.pack())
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

    def state(self, context) -> PredictorState:
        """The named memory (:class:`gripmpc.control.lanes.PredictorState`) in ``context`` (a copy)."""
        return PredictorState.unpack(context.get_discrete_state(self._memory).get_value(), self._params)

    def scalars(self, context) -> dict:
        """Readable view of the scalar state in ``context`` (counters, flags, lanes, scale)."""
        s = self.state(context)
        return dict(
            n_valid=int(s.n_valid),
            armed=(bool(s.armed[0]), bool(s.armed[1])),
            window=(int(s.age[0]), int(s.age[1])),
            released=bool(s.released),
            active_lane=int(s.active),
            scale=float(s.scale),
            release_window=int(s.window),
            elapsed=int(s.elapsed),
            hold_level=float(s.hold_level),
        )

    def tare(self, context, lane: int) -> np.ndarray:
        """(6,) the tare [N, N·m] in G that lane ``lane`` (0 = A, 1 = B) last armed with."""
        return self.state(context).tare[lane].copy()

    # -- the 120 Hz update: the pure step on the unpacked state --------------------------------------------
    def _update(self, context, discrete_state) -> None:
        xd = context.get_discrete_state()  # then one pybind call per group, not two
        state, reference, forecast = predictor_step(
            PredictorState.unpack(xd.value(self._memory), self._params),
            xd.value(self._reference),
            xd.value(self._forecast),
            self._wrench.Eval(context),
            float(self._release.Eval(context)[0]),
            self._params,
            self._forecaster,
            logger=log,
        )
        # set_value: one pybind call per group (get_mutable_vector + SetFromVector are two)
        discrete_state.set_value(self._reference, reference)
        discrete_state.set_value(self._forecast, forecast)
        discrete_state.set_value(self._memory, state.pack())


__all__ = ["GripForcePredictor", "PredictorConfig"]
