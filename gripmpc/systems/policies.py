"""Release policies: the giver-grip references GripController can track, as 120 Hz Drake systems.

Every policy has :class:`~gripmpc.systems.predictor.GripForcePredictor`'s interface, so any of them feeds the
same :class:`~gripmpc.systems.controller.GripController` (the scenario picks one by name,
:func:`make_release_policy`):

* ``hold`` (:class:`HoldRelease`): ``hold_grip`` forever, a giver that never lets go (the stuck reference).
* ``threshold`` (:class:`ThresholdRelease`): ``hold_grip`` until release starts, then 0 over the whole
  horizon: open at the trigger, as the fixed-threshold releasers common in open-source robot code do.
* ``ramp`` (:class:`RampRelease`): from the tick release starts, a linear fall from ``hold_grip`` to 0 over
  ``ramp_duration`` s; the reference over the horizon is the ramp's future, so a tracking MPC sees it coming.
* ``loadshare`` (:class:`LoadShareRelease`): the reactive baseline of "Grip forces and load forces in
  handovers: implications for designing human-robot handover controllers" (Chan et al., HRI 2012) and of the
  PR2 handover controller built on it ("A human-inspired object handover controller", Chan et al., IJRR
  2013): the giver's grip proportional to the share of the load it still carries.
* ``lstm``: :class:`~gripmpc.systems.predictor.GripForcePredictor`, the learned forecast, streamed through
  the transfer (each tick the latest forecast: a receding reference).
* ``lstm_frozen``: the same forecaster, its forecast at the tick release starts played out (the paper's
  variation, computed once at release onset).
* ``constant_forecast``: the same predictor with the trained model replaced by the constant-mean forecaster
  (:class:`~gripmpc.models.constant.ConstantMeanForecaster`: the mean training grip trajectory, whatever
  the wrench says), streamed as ``lstm``: the closed-loop ablation of the learned model.

**Interface.** Input ``wrench`` (6,) is the *untared* wrist wrench in G (the same signal the predictor and
the controller read; a static hold of mass m reads (0, 0, m·g, 0, 0, 0)); input ``release`` (1,) reads as set
at >= 0.5 (NaN reads 0) and is latched inside the policy. Output ``grip_force_reference`` (horizon,) [N] holds
the reference at the tick it was computed and the next ``horizon - 1`` ticks, 1/120 s apart, from state (no
direct feedthrough), updated by one periodic discrete update every 1/120 s, offset 0. It is never NaN or
negative.

**Faults.** A wrench sample with a NaN/inf entry is skipped: no state changes (the release latch and the load
share's calibration included). The one exception is time itself: the ramp's clock advances on a dropped
sample too, so the ramp keeps its schedule. Calibration windows count valid samples.
"""

import copy
import dataclasses as dc
import logging
import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from gripmpc.control.policy_step import (
    LoadShareParams,
    LoadShareState,
    PolicyState,
    observe_load_share,
    policy_step,
)
from gripmpc.data.handover import RATE_HZ, TARE_WINDOW_S

log = logging.getLogger(__name__)

POLICIES = ("lstm", "lstm_frozen", "constant_forecast", "threshold", "loadshare", "ramp", "hold")
"""The release policies by their scenario name (``release_policy:``)."""

FORECASTING_POLICIES = ("lstm", "lstm_frozen", "constant_forecast")
"""The policies that run :class:`~gripmpc.systems.predictor.GripForcePredictor` (its config, its horizon)."""


@dc.dataclass
class ReleasePolicyConfig:
    """Settings of the release policies (builtins only, so a scenario can nest it as ``policy:``).

    Validated by the policies' constructors (``ValueError`` naming ``policy.<field>``). The ``lstm`` policy
    reads :class:`~gripmpc.systems.predictor.PredictorConfig` instead (its own ``hold_grip``).
    """

    hold_grip: float = 20.0  # [N] grip reference while the giver holds alone (a human giver holds 18-20 N)
    ramp_duration: float = 0.25  # [s] ramp: time from hold_grip to 0 after release starts, > 0
    loadshare_calibration_start: float = 0.1  # [s] of valid samples skipped before calibrating (settling)
    loadshare_calibration_duration: float = 0.3  # [s] of giver-only hold; held load = mean of its last 0.1 s
    loadshare_gain: float = (
        1.0  # [-] reference = hold_grip·clip(gain·share, 0, 1) + offset; >= 1 holds longer
    )
    loadshare_offset: float = 0.0  # [N] added to the load-share reference after release (result clipped >= 0)
    horizon: int = 70  # reference length [samples at 120 Hz] (GripMPCConfig.horizon), >= 1


def _validate(config: ReleasePolicyConfig) -> None:
    def number(name: str, low: float | None, strict: bool) -> None:
        value = getattr(config, name)
        ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
        if ok and low is not None:
            ok = value > low if strict else value >= low
        if not ok:
            bound = "" if low is None else f" {'>' if strict else '>='} {low}"
            raise ValueError(f"policy.{name}: expected a finite number{bound}, got {value!r}")

    number("hold_grip", 0.0, False)
    number("ramp_duration", 0.0, True)
    number("loadshare_calibration_start", 0.0, False)
    number("loadshare_calibration_duration", 0.0, True)
    number("loadshare_gain", 0.0, True)
    number("loadshare_offset", None, False)
    if round(config.loadshare_calibration_duration * RATE_HZ) < 1:
        raise ValueError(
            f"policy.loadshare_calibration_duration: {config.loadshare_calibration_duration} s is under one "
            f"sample at {RATE_HZ} Hz"
        )
    if isinstance(config.horizon, bool) or not isinstance(config.horizon, int) or config.horizon < 1:
        raise ValueError(f"policy.horizon: expected an integer >= 1, got {config.horizon!r}")


class _ReleasePolicy(LeafSystem):
    """The shared ports, state and 120 Hz update; a policy says what its reference is (``_profile``).

    State (discrete, updated every 1/120 s, offset 0): group 0 the reference (horizon,), group 1 the memory,
    one vector: the release latch, the ticks since release started, then the policy's own slots
    (:class:`gripmpc.control.policy_step.PolicyState` or a subclass, stepped by
    :func:`gripmpc.control.policy_step.policy_step`).
    """

    _clocked = False  # True: a time-based profile, whose clock advances on a dropped wrench sample

    def __init__(self, config: ReleasePolicyConfig | None = None):
        super().__init__()
        config = ReleasePolicyConfig() if config is None else config
        if not isinstance(config, ReleasePolicyConfig):
            raise ValueError(f"config: expected a ReleasePolicyConfig, got {type(config).__name__}")
        self._config = config = copy.deepcopy(config)  # later edits of the caller's object do not leak in
        _validate(config)
        self._horizon = int(config.horizon)
        self.period = 1.0 / RATE_HZ
        self._wrench = self.DeclareVectorInputPort("wrench", 6)
        self._release = self.DeclareVectorInputPort("release", 1)
        self._reference = self.DeclareDiscreteState(np.full(self._horizon, float(config.hold_grip)))
        self._memory = self.DeclareDiscreteState(self._initial_state().pack())
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareStateOutputPort("grip_force_reference", self._reference)

    @property
    def config(self) -> ReleasePolicyConfig:
        """A copy of the settings in use."""
        return dc.replace(self._config)

    @property
    def horizon(self) -> int:
        """Length of the reference [samples at 120 Hz]."""
        return self._horizon

    def released(self, context) -> bool:
        """Whether release has started (latched) in ``context``."""
        return bool(self._state(context).released)

    def _initial_state(self) -> PolicyState:
        """The memory before the first tick."""
        return PolicyState()

    def _state(self, context) -> PolicyState:
        """The named memory in ``context`` (a copy)."""
        return PolicyState.unpack(context.get_discrete_state(self._memory).get_value())

    def _observe(self, state: PolicyState, wrench: np.ndarray, release_now: bool) -> None:
        """Take a valid wrench sample (6,) into ``state`` (in place), before the latch is updated."""

    def _profile(self, state: PolicyState) -> np.ndarray:
        """(horizon,) the reference [N] for the updated ``state`` (finite, >= 0)."""
        raise NotImplementedError

    def _update(self, context, discrete_state) -> None:
        w = np.asarray(self._wrench.Eval(context), dtype=float)
        # the release flag is read for a valid sample only, as policy_step reads it
        release = float(self._release.Eval(context)[0]) if np.isfinite(w).all() else math.nan
        new = policy_step(
            self._state(context),
            w,
            release,
            clocked=self._clocked,
            observe=self._observe,
            logger=log,
            name=type(self).__name__,
        )
        if new is None:
            return  # dropped sample: every state held
        discrete_state.get_mutable_vector(self._reference).SetFromVector(self._profile(new))
        discrete_state.get_mutable_vector(self._memory).SetFromVector(new.pack())


class HoldRelease(_ReleasePolicy):
    """A giver that never lets go: ``hold_grip`` [N] over the whole horizon, whatever ``release`` says.

    Ports, state and faults as in the module docstring.

    Args:
        config: settings (None = defaults); reads ``hold_grip`` and ``horizon``.

    Raises:
        ValueError: on a bad config field (named ``policy.<field>``).
    """

    def _profile(self, state: PolicyState) -> np.ndarray:
        return np.full(self._horizon, float(self._config.hold_grip))


class ThresholdRelease(_ReleasePolicy):
    """Open at the trigger: ``hold_grip`` [N] until release starts, then 0 over the whole horizon.

    The fixed-threshold releaser of open-source robot code, with the threshold in the release trigger.
    Ports, state and faults as in the module docstring.

    Args:
        config: settings (None = defaults); reads ``hold_grip`` and ``horizon``.

    Raises:
        ValueError: on a bad config field (named ``policy.<field>``).
    """

    def _profile(self, state: PolicyState) -> np.ndarray:
        return np.full(self._horizon, 0.0 if state.released else float(self._config.hold_grip))


class RampRelease(_ReleasePolicy):
    """A linear fall from ``hold_grip`` to 0 over ``ramp_duration`` s, starting at the tick release starts.

    ``e`` ticks after release started (``e = 0`` on the release tick, dropped samples counted), element ``j``
    of the reference is the ramp ``j`` ticks later:
    ``hold_grip · clip(1 − (e + j) / (ramp_duration · 120), 0, 1)`` [N]. With the defaults (20 N, 0.25 s =
    30 ticks) it reads 10 N at ``e + j = 15`` and 0 from 30 on. Before release: ``hold_grip``. Ports, state
    and faults as in the module docstring.

    Args:
        config: settings (None = defaults); reads ``hold_grip``, ``ramp_duration`` and ``horizon``.

    Raises:
        ValueError: on a bad config field (named ``policy.<field>``).
    """

    _clocked = True

    def __init__(self, config: ReleasePolicyConfig | None = None):
        super().__init__(config)
        self._ticks = np.arange(self._horizon, dtype=float)  # j

    def _profile(self, state: PolicyState) -> np.ndarray:
        hold = float(self._config.hold_grip)
        if not state.released:
            return np.full(self._horizon, hold)
        t = (state.elapsed + self._ticks) * self.period  # [s] since release started, per element
        return hold * np.clip(1.0 - t / self._config.ramp_duration, 0.0, 1.0)


class LoadShareRelease(_ReleasePolicy):
    """The giver's grip proportional to the share of the load it still carries (the reactive baseline).

    **Calibration** on the giver-only hold, as :class:`~gripmpc.systems.release.ReleaseTrigger` does: after
    ``loadshare_calibration_start`` s of valid samples it records ``loadshare_calibration_duration`` s; the
    held load ``L_hold`` is the force part of :func:`gripmpc.data.handover.giver_hold_tare` of the recorded
    samples (their mean over the last 100 ms). With the trigger's window settings (the defaults match) it is
    exactly the trigger's tare force. A release that starts before calibration ends calibrates on the spot
    on the valid samples seen so far (at most the last 100 ms, this one included).

    **Law.** With ``L`` the wrist force (the load the jaws supply, in G, untared), the share the giver still
    carries is the projection ``share = (L · L_hold) / |L_hold|²`` (1 while holding alone, 0 once the taker
    carries everything). From the tick release starts the reference is
    ``max(hold_grip · clip(gain · share, 0, 1) + offset, 0)`` [N], the same at every element of the horizon
    (a reactive law has no forecast); before: ``hold_grip``. A taker's pull along x_G, orthogonal to a
    vertical ``L_hold``, does not change the share. ``|L_hold| < 1e-6 N`` (nothing held) reads share 1: the
    giver cannot tell that the taker has the object and keeps holding (safe, not a release).

    **Sensor bias.** A constant bias ``b`` on the force reading enters the calibration too (``L_hold + b``).
    The projection cancels it to first order when ``b ⟂ L_hold``: once the taker carries everything the share
    reads ``|b|² / (|L_hold|² + |b|²)`` (0.4 % for 0.5 N on 7.85 N), where a norm ratio ``|L| / |L_hold|``
    would read ``|b| / |L_hold + b|`` (6 %). A bias along ``L_hold`` (``b = β·L_hold/|L_hold|``) cannot be
    told from load: the share reads ``(s·|L_hold| + β) / (|L_hold| + β)`` for a true share ``s``, so at
    ``s = 0`` the reference stays at ``hold_grip · β / (|L_hold| + β)`` (a positive β keeps a residual grip,
    a negative one opens early, clipped at 0).

    Ports, state and faults as in the module docstring; the memory appends the valid-sample count, the
    calibrated flag, the share, ``L_hold`` (3) and the trailing 100 ms buffer of wrench samples (n × 6).

    Args:
        config: settings (None = defaults); reads ``hold_grip``, ``loadshare_*`` and ``horizon``.

    Raises:
        ValueError: on a bad config field (named ``policy.<field>``).
    """

    def __init__(self, config: ReleasePolicyConfig | None = None):
        self._n_buf = round(TARE_WINDOW_S * RATE_HZ)  # giver_hold_tare's window [samples]; sizes the state
        super().__init__(config)
        self._params = LoadShareParams(
            skip=round(self._config.loadshare_calibration_start * RATE_HZ),
            n_cal=round(self._config.loadshare_calibration_duration * RATE_HZ),
        )

    def _initial_state(self) -> LoadShareState:
        return LoadShareState.initial(self._n_buf)

    def _state(self, context) -> LoadShareState:
        return LoadShareState.unpack(context.get_discrete_state(self._memory).get_value(), self._n_buf)

    def held_load(self, context) -> np.ndarray:
        """(3,) the calibrated held load L_hold [N] in G (zeros until calibrated)."""
        return self._state(context).held

    def _observe(self, state: LoadShareState, wrench: np.ndarray, release_now: bool) -> None:
        observe_load_share(state, wrench, release_now, self._params, logger=log)

    def _profile(self, state: LoadShareState) -> np.ndarray:
        cfg = self._config
        if not state.released:
            return np.full(self._horizon, float(cfg.hold_grip))
        share = min(max(cfg.loadshare_gain * state.share, 0.0), 1.0)
        return np.full(self._horizon, max(cfg.hold_grip * share + cfg.loadshare_offset, 0.0))


def make_release_policy(
    name: str,
    config: ReleasePolicyConfig | None = None,
    *,
    predictor_config=None,
    forecaster=None,
) -> LeafSystem:
    """The release policy system for a scenario's ``release_policy`` name.

    Args:
        name: one of :data:`POLICIES`.
        config: settings of the hand-written policies (None = defaults); unused for ``"lstm"``.
        predictor_config: :class:`~gripmpc.systems.predictor.PredictorConfig` for ``"lstm"`` (None =
            defaults; its ``hold_grip`` is the LSTM policy's hold grip); unused otherwise.
        forecaster: an already loaded forecaster for ``"lstm"`` (None = load ``predictor_config.checkpoint``);
            unused otherwise (``"constant_forecast"`` loads the shipped constant-mean forecaster).

    Returns:
        A LeafSystem with inputs ``wrench`` (6) and ``release`` (1) and output ``grip_force_reference``.

    Raises:
        ValueError: ``release_policy: ...`` for an unknown name; the policy's own errors for bad settings.
    """
    if name in FORECASTING_POLICIES:
        from gripmpc.systems.predictor import GripForcePredictor

        if name == "constant_forecast":
            from gripmpc.models.constant import ConstantMeanForecaster

            forecaster = ConstantMeanForecaster.load()
        mode = "frozen" if name == "lstm_frozen" else "streaming"
        return GripForcePredictor(predictor_config, forecaster=forecaster, after_release=mode)
    policies = {
        "threshold": ThresholdRelease,
        "loadshare": LoadShareRelease,
        "ramp": RampRelease,
        "hold": HoldRelease,
    }
    if not isinstance(name, str) or name not in policies:
        raise ValueError(f"release_policy: expected one of {POLICIES}, got {name!r}")
    return policies[name](config)


__all__ = [
    "FORECASTING_POLICIES",
    "POLICIES",
    "HoldRelease",
    "LoadShareRelease",
    "RampRelease",
    "ReleasePolicyConfig",
    "ThresholdRelease",
    "make_release_policy",
]
