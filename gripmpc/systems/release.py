"""ReleaseTrigger: detect the taker's interaction in the tared wrist wrench and latch a release flag.

The trigger calibrates on the giver-only hold, then watches the tared force:

1. **Calibration.** After ``calibration_start`` s of valid wrist samples it records ``calibration_duration`` s
   of them. At the end, the tare is :func:`gripmpc.data.handover.giver_hold_tare` of the recorded samples
   (the mean of the last 100 ms: the same tare training and the predictor use), and the threshold is
   ``max(threshold_floor, min(k × d_max, weight_fraction × ‖f_tare‖))`` with ``d_max`` the largest tared-force
   deviation ``‖f − f_tare‖`` over the whole calibration window: k times what the robot's own hold reads
   (sensor noise, settling, the sway of the arm that holds), at most a fraction of the load it holds, never
   below a floor in N. The largest deviation, not a typical one: a hold is not white noise. On the recorded
   Handovers@RPL handover the giver's own hold sways 0.5-0.9 N in the 0.4 s before the taker's grip passes
   1 N, three to five times the window's median deviation (0.18 N), so k times the median fired before the
   taker held anything; k times the largest (0.58 N) fires 83 ms after the taker's grip passes 1 N. With
   white noise of standard deviation σ per axis the window's largest deviation is about 3.2 σ, so k = 3 sets
   about 9.6 σ: the cap keeps that from being most of a light object's weight on a noisy sensor (3.3 N, 70 %
   of a 0.47 kg baton at 0.35 N of noise, which a fast lift passed only once it had dragged the baton through
   the fingers; capped at 0.35 of the weight, 1.6 N, the lift releases it).
2. **Detection.** Release starts once ``‖f − f_tare‖ > threshold`` for ``persistence`` consecutive valid
   samples, and then stays on (latched). The force norm is frame-independent, so the test reads the same in G
   and in the interaction frame I; torques are not used (they stay below 0.2 N·m in human handovers).

A sample with a NaN/inf entry (a dropped sample) is skipped: it never counts towards calibration or detection,
and it resets the persistence count (a dropout is no evidence of contact). The trigger is a system of its own
with the interface ``wrench`` in, ``release`` out, so a learned classifier (the prior work's LSTM) can replace
it without touching the diagram.
"""

import copy
import dataclasses as dc
import logging
import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from gripmpc.control.trigger_step import TriggerParams, TriggerState, trigger_step
from gripmpc.data.handover import RATE_HZ

log = logging.getLogger(__name__)


@dc.dataclass
class ReleaseTriggerConfig:
    """Settings of :class:`ReleaseTrigger` (builtins only, so a scenario can nest and YAML-load it)."""

    calibration_start: float = 0.1  # [s] of valid samples skipped before calibrating (the hold settles)
    calibration_duration: float = 0.3  # [s] of giver-only hold recorded for the tare and the threshold
    # threshold = max(threshold_floor, min(k × largest tared-force deviation while calibrating,
    # weight_fraction × the tared force's magnitude)); see the module docstring
    k: float = 3.0
    weight_fraction: float = 0.35  # [-] the threshold is at most this fraction of the held load's magnitude
    # [N] smallest threshold on ‖f − f_tare‖: above the push a taker's touch leaves while it closes its grip
    # (0.3-0.5 N in the simulated handovers, as sensed), so release starts on the load the taker takes, not on
    # a touch whose size is a matter of chance
    threshold_floor: float = 0.8
    persistence: int = 3  # consecutive valid samples above the threshold before release starts


def _validate(config: ReleaseTriggerConfig) -> None:
    def number(name: str, value, low: float, strict: bool) -> None:
        ok = (
            isinstance(value, int | float)
            and math.isfinite(value)
            and (value > low if strict else value >= low)
        )
        if not ok:
            raise ValueError(
                f"ReleaseTriggerConfig.{name}: expected a finite number {'>' if strict else '>='} "
                f"{low}, got {value!r}"
            )

    number("calibration_start", config.calibration_start, 0.0, False)
    number("calibration_duration", config.calibration_duration, 0.0, True)
    number("k", config.k, 0.0, True)
    number("weight_fraction", config.weight_fraction, 0.0, True)
    number("threshold_floor", config.threshold_floor, 0.0, True)
    if (
        isinstance(config.persistence, bool)
        or not isinstance(config.persistence, int)
        or config.persistence < 1
    ):
        raise ValueError(
            f"ReleaseTriggerConfig.persistence: expected an integer >= 1, got {config.persistence!r}"
        )
    if round(config.calibration_duration * RATE_HZ) < 1:
        raise ValueError(
            f"ReleaseTriggerConfig.calibration_duration: {config.calibration_duration} s is under "
            f"one sample at {RATE_HZ} Hz"
        )


class ReleaseTrigger(LeafSystem):
    """Latched release flag from the taker's interaction in the tared wrist wrench, at 120 Hz.

    Ports (connect by name):
        input ``wrench``: (6,) wrist wrench [fx, fy, fz, tx, ty, tz] [N, N·m] in the gripper frame G (the
            wrench the gripper applies to the object). NaN entries mark a dropped sample (skipped).
        output ``release``: (1,) 0.0 until the interaction is detected, then 1.0 for good. From state (no
            direct feedthrough).
        output ``detection``: (3,) [tared force deviation ‖f − f_tare‖ of the last valid sample [N],
            threshold [N] (0 until calibrated), calibrated (0/1)]. From state. For logging and plots.

    State (discrete, updated every 1/120 s, offset 0): group 0 the release flag (1), 1 the detection
    statistics (3), 2 the memory, one vector (fewer Python-Drake crossings per tick): the calibration samples
    in G (n × 6), the tare in G (6), the scalars (counters, calibrated flag, threshold, persistence count), in
    this order: :class:`gripmpc.control.trigger_step.TriggerState`, stepped by
    :func:`gripmpc.control.trigger_step.trigger_step`. The design is in the module docstring.

    Args:
        config: settings (None = defaults).

    Raises:
        ValueError: on a bad config field (named).
    """

    def __init__(self, config: ReleaseTriggerConfig | None = None):
        super().__init__()
        config = ReleaseTriggerConfig() if config is None else config
        if not isinstance(config, ReleaseTriggerConfig):
            raise ValueError(f"config: expected a ReleaseTriggerConfig, got {type(config).__name__}")
        config = copy.deepcopy(config)  # ours: later edits of the caller's object do not leak in
        _validate(config)
        self._config = config
        self._params = TriggerParams(
            skip=round(config.calibration_start * RATE_HZ),
            n_cal=round(config.calibration_duration * RATE_HZ),
            k=config.k,
            weight_fraction=config.weight_fraction,
            threshold_floor=config.threshold_floor,
            persistence=config.persistence,
        )
        self.period = 1.0 / RATE_HZ

        self._wrench = self.DeclareVectorInputPort("wrench", 6)
        initial = TriggerState.initial(self._params)
        self._release = self.DeclareDiscreteState(np.array([initial.release]))
        self._detection = self.DeclareDiscreteState(initial.detection)
        self._memory = self.DeclareDiscreteState(initial.pack_memory())
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareStateOutputPort("release", self._release)
        self.DeclareStateOutputPort("detection", self._detection)

    @property
    def config(self) -> ReleaseTriggerConfig:
        """A copy of the settings in use."""
        return dc.replace(self._config)

    def _state(self, context) -> TriggerState:
        """The trigger's named state in ``context`` (a copy)."""
        xd = context.get_discrete_state()  # then one pybind call per group, not two
        return TriggerState.unpack(
            xd.value(self._release)[0], xd.value(self._detection), xd.value(self._memory), self._params
        )

    def threshold(self, context) -> float:
        """Calibrated threshold [N] on ‖f − f_tare‖ in ``context`` (inf until calibrated)."""
        s = self._state(context)
        return float(s.threshold) if s.calibrated else math.inf

    def tare(self, context) -> np.ndarray:
        """(6,) the calibrated tare [N, N·m] in G (zeros until calibrated)."""
        return self._state(context).tare

    def _update(self, context, discrete_state) -> None:
        old = self._state(context)
        new = trigger_step(old, self._wrench.Eval(context), self._params, logger=log)
        if new is old:
            return  # nothing changed (a dropped sample with no count to reset)
        # set_value: one pybind call per group (get_mutable_vector + SetFromVector are two)
        discrete_state.set_value(self._release, [new.release])
        discrete_state.set_value(self._detection, new.detection)
        discrete_state.set_value(self._memory, new.pack_memory())


__all__ = ["ReleaseTrigger", "ReleaseTriggerConfig"]
