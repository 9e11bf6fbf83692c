"""Configurations of the grip-force forecaster and of its training recipe (plain dataclasses, no torch)."""

from __future__ import annotations

import dataclasses as dc
import math

RATE_HZ = 120.0  # the model rate [Hz]; equal to gripmpc.data.RATE_HZ


@dc.dataclass
class ForecasterConfig:
    """Architecture of :class:`gripmpc.models.GripLSTM` (the paper's Sec. III-B: 2 x 40 LSTM, linear head).

    Attributes:
        input_size: wrench channels read per step (fx, fy, fz, tx, ty, tz).
        hidden_size: LSTM hidden units per layer.
        num_layers: stacked LSTM layers.
        horizon: forecast steps of giver grip force [samples at rate_hz]; 70 = 583.33 ms at 120 Hz.
        rate_hz: sample rate of inputs and outputs [Hz].
        mass_input: the held object's mass [kg] is one more input channel, the same at every step of the
            window (the LSTM then reads input_size + 1 channels). A robot measures it with its wrist sensor
            while it holds the object alone (:func:`gripmpc.data.sensor_map.held_mass_kg`).
    """

    input_size: int = 6
    hidden_size: int = 40
    num_layers: int = 2
    horizon: int = 70
    rate_hz: float = RATE_HZ
    mass_input: bool = False


@dc.dataclass
class TrainConfig:
    """The paper's training recipe; every field is a ``gripmpc train`` flag or a documented default.

    Windows (the paper's Sec. III-A): input X = tared wrench from t_o to t_e (both inclusive), output Y =
    giver grip over the ``horizon`` samples starting at t_e (Y[0] is the grip at t_e). Times are relative to
    the grip crossing t = 0 and are drawn as whole samples inside the bounds below.

    Attributes:
        epochs: passes over the training handovers.
        batch_size: windows per Adam step.
        lr: Adam learning rate.
        seed: seeds torch (weights, shuffling) and the window draws; same config + data -> same model.
        hidden_size: LSTM hidden units per layer.
        num_layers: stacked LSTM layers.
        threads: torch CPU threads for training (2 on the reference machine; more oversubscribes it).
        test_pairs: held-out participant pairs; None = the two highest-numbered pairs in the data.
        t_e_min_ms: earliest window end t_e [ms].
        t_e_max_ms: latest window end t_e [ms].
        t_o_min_ms: earliest window start t_o [ms].
        t_o_max_ms: latest window start t_o [ms].
        horizon: output samples from t_e (70 = 583.33 ms at 120 Hz).
        windows_per_handover: fresh windows drawn per training handover and epoch.
        eval_windows_per_handover: fixed windows per test handover for the per-epoch test loss.
        plot_samples: typical test samples drawn in predictions.png.
        mass_input: condition the model on the held object's mass (:attr:`ForecasterConfig.mass_input`);
            every handover must then know its mass (``Handover.mass_kg`` > 0).
        loss: ``"mse"`` (the paper's: the forecast is the conditional mean) or ``"l1"`` (the per-step
            conditional median: when the release time is uncertain the mean trajectory falls slowly and
            reaches 1 N late, while the median of falling trajectories reaches it at the median release
            time). The history and metrics report MSE [N²] either way.
        lr_decay: lower the learning rate from ``lr`` to ``lr / 20`` over the epochs (cosine), so that a
            short run with a large ``lr`` still ends on a settled model.

    The paper's recipe is the default (``recipe("paper")``); ``recipe("extended")`` trains windows that also
    end during the transfer (t_e up to +300 ms, so a forecast streamed through the transfer knows how far
    the release has gone) and conditions on the held mass (training across weight classes).
    """

    epochs: int = 100
    batch_size: int = 30
    lr: float = 5e-4
    seed: int = 0
    hidden_size: int = 40
    num_layers: int = 2
    threads: int = 2
    test_pairs: tuple[int, ...] | None = None
    t_e_min_ms: float = -250.0
    t_e_max_ms: float = 0.0
    t_o_min_ms: float = -1250.0
    t_o_max_ms: float = -260.0
    horizon: int = 70
    windows_per_handover: int = 1
    eval_windows_per_handover: int = 4
    plot_samples: int = 4
    mass_input: bool = False
    loss: str = "mse"
    lr_decay: bool = False


RECIPES = {
    "paper": {},
    "extended": {
        "t_e_max_ms": 300.0,
        "mass_input": True,
        "windows_per_handover": 1,
        "epochs": 40,
        "lr": 2e-3,
        "lr_decay": True,
        "loss": "l1",
    },
}
"""Named training recipes: the TrainConfig fields each sets on top of the defaults."""


def recipe(name: str, **overrides) -> TrainConfig:
    """The TrainConfig of a named recipe (:data:`RECIPES`), with ``overrides`` (field=value) on top.

    Raises:
        ValueError: naming ``recipe`` for an unknown name, or the field for an unknown override.
    """
    if name not in RECIPES:
        raise ValueError(f"recipe: expected one of {sorted(RECIPES)}, got {name!r}")
    fields = {f.name for f in dc.fields(TrainConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise ValueError(f"TrainConfig: unknown field(s) {unknown}")
    return TrainConfig(**{**RECIPES[name], **overrides})


@dc.dataclass(frozen=True)
class WindowBounds:
    """Window bounds in whole samples relative to the crossing index (t = 0 <-> offset 0).

    Attributes:
        e_min, e_max: inclusive range of the end offset (sample of t_e).
        o_min, o_max: inclusive range of the start offset (sample of t_o).
        horizon: output samples from the end offset on.
    """

    e_min: int
    e_max: int
    o_min: int
    o_max: int
    horizon: int

    @property
    def max_length(self) -> int:
        """Longest input window [samples]."""
        return self.e_max - self.o_min + 1

    @property
    def before(self) -> int:
        """Samples needed before t = 0 (the earliest input sample is at offset -before)."""
        return -self.o_min

    @property
    def after(self) -> int:
        """Samples needed from t = 0 on (exclusive end offset of the latest output)."""
        return self.e_max + self.horizon


def window_bounds(config: TrainConfig, rate_hz: float = RATE_HZ) -> WindowBounds:
    """Convert the ms bounds of ``config`` to whole-sample offsets at ``rate_hz``.

    A bound becomes the nearest sample inside the interval (ceil for lower bounds, floor for upper ones; a
    bound that lies on a sample within 1e-9 is kept): at 120 Hz, t_e in [-250, 0] ms -> [-30, 0] and t_o in
    [-1250, -260] ms -> [-150, -32].

    Raises:
        ValueError: naming the field if a range is empty, t_o may reach t_e, or horizon < 1.
    """

    def lo(ms: float) -> int:
        return math.ceil(ms * rate_hz / 1000.0 - 1e-9)

    def hi(ms: float) -> int:
        return math.floor(ms * rate_hz / 1000.0 + 1e-9)

    b = WindowBounds(
        lo(config.t_e_min_ms),
        hi(config.t_e_max_ms),
        lo(config.t_o_min_ms),
        hi(config.t_o_max_ms),
        int(config.horizon),
    )
    if b.e_min > b.e_max:
        raise ValueError(
            f"t_e_min_ms/t_e_max_ms: [{config.t_e_min_ms}, {config.t_e_max_ms}] ms holds no sample"
        )
    if b.o_min > b.o_max:
        raise ValueError(
            f"t_o_min_ms/t_o_max_ms: [{config.t_o_min_ms}, {config.t_o_max_ms}] ms holds no sample"
        )
    if b.o_max >= b.e_min:
        raise ValueError(
            f"t_o_max_ms: {config.t_o_max_ms} ms must lie before t_e_min_ms {config.t_e_min_ms} ms"
        )
    if b.horizon < 1:
        raise ValueError(f"horizon: expected >= 1, got {config.horizon}")
    return b
