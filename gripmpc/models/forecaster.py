"""Streaming grip-force forecaster for control: O(1) work per 120 Hz wrench sample.

:class:`GripForecaster` carries the LSTM state between samples and runs one LSTM step per sample in plain
numpy with float64 weights (about 20 µs here; a single-step ``nn.LSTM`` call costs ~6x that in per-call
overhead). The stored normalisation is folded into the first layer's input weights and into the head, so the
step reads tared wrenches in N, N·m and returns grip forces in N. It is built from a
:class:`~gripmpc.models.checkpoint.Checkpoint` of plain arrays and imports no torch, so neither loading the
shipped checkpoint nor running the forecaster in a simulation does.

Recurrent state layout (a flat float vector of size ``2 * num_layers * hidden_size``)::

    [h_0, h_1, ..., h_{L-1}, c_0, c_1, ..., c_{L-1}]      each (hidden_size,), layer 0 first

i.e. torch's ``(h_n, c_n)``, each ``(num_layers, 1, hidden_size)``, flattened and concatenated. The zero
vector is the state after :meth:`GripForecaster.reset` (torch's default initial state).

**Held mass.** A model trained with ``mass_input`` (the extended recipe) also reads the held object's mass
[kg] at every step: pass ``held_mass_kg`` to :meth:`GripForecaster.step`, :meth:`~GripForecaster.update` and
:meth:`~GripForecaster.predict` (a robot measures it while it holds the object alone:
:func:`gripmpc.data.sensor_map.held_mass_kg` of the hold tare). Left out (None), it is
:data:`DEFAULT_HELD_MASS_KG`, the data set's 0.8 kg baton. A model without mass input ignores the argument.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from gripmpc.models.checkpoint import Checkpoint, load_checkpoint

_ONE = np.ones(1)

DEFAULT_HELD_MASS_KG = 0.8
"""Held mass [kg] assumed when a caller of a mass-conditioned model passes none (the data set's baton)."""

DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "checkpoints" / "forecaster.npz"
"""The shipped forecaster, trained on the synthetic data set (see checkpoints/MODEL_CARD.md)."""


def _as_mass(held_mass_kg) -> float:
    m = DEFAULT_HELD_MASS_KG if held_mass_kg is None else held_mass_kg
    if not (isinstance(m, int | float | np.floating) and math.isfinite(m) and m > 0):
        raise ValueError(f"held_mass_kg: expected a positive finite mass [kg], got {held_mass_kg!r}")
    return float(m)


def _as_wrench(name: str, value, n: int) -> np.ndarray:
    w = np.asarray(value, dtype=np.float64)
    if w.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},), got {w.shape}")
    if not np.isfinite(w).all():
        raise ValueError(f"{name}: non-finite values {w.tolist()}")
    return w


class GripForecaster:
    """Giver grip forecast over the next ``horizon`` samples from a stream of tared wrenches.

    Inputs are tared interaction wrenches ``[fx, fy, fz, tx, ty, tz]`` [N, N·m] in the data set's interaction
    frame I (tared with :func:`gripmpc.data.giver_hold_tare`, as in training); outputs are giver grip forces
    [N] at the current sample and the ``horizon - 1`` following ones (1 / rate_hz apart).

    Numpy only: building one and running it imports no torch (:meth:`Checkpoint.from_module` makes the
    checkpoint of a torch network in memory).

    Args:
        checkpoint: the trained network's weights, normalisation and training metadata (its weights are
            copied; later changes to ``checkpoint`` do not leak in). ``info`` keeps ``checkpoint.train``,
            ``path`` its file.
    """

    def __init__(self, checkpoint: Checkpoint):
        self.config = checkpoint.config
        norm = self.norm = checkpoint.norm
        self.info = dict(checkpoint.train or {})
        self.path = checkpoint.path
        c = self.config
        H, L = c.hidden_size, c.num_layers
        sd = {k: np.asarray(v).astype(np.float64) for k, v in checkpoint.weights.items()}  # exact: float32
        mean, std = np.asarray(norm.mean, dtype=np.float64), np.asarray(norm.std, dtype=np.float64)
        # Sigmoid(z) = 0.5 * (1 + tanh(z / 2)): halve the i, f, o gate rows (torch order i, f, g, o) so that
        # one tanh call per layer serves all four gates.
        scale = np.full(4 * H, 0.5)
        scale[2 * H : 3 * H] = 1.0
        # Per layer one matrix [W_ih | W_hh | b] acting on [x, h, 1]: one matmul per layer and step.
        self._w = []
        for layer in range(L):
            w_ih, w_hh = sd[f"lstm.weight_ih_l{layer}"], sd[f"lstm.weight_hh_l{layer}"]
            b = sd[f"lstm.bias_ih_l{layer}"] + sd[f"lstm.bias_hh_l{layer}"]
            if layer == 0:  # fold x_n = (x - mean) / std (and the mass's m_n likewise) into the input weights
                m_mean = [norm.mass_mean] if c.mass_input else []
                m_std = [norm.mass_std] if c.mass_input else []
                mean_all, std_all = np.r_[mean, m_mean], np.r_[std, m_std]
                b = b - w_ih @ (mean_all / std_all)
                w_ih = w_ih / std_all
            self._w.append(np.ascontiguousarray(np.column_stack([w_ih, w_hh, b]) * scale[:, None]))
        # Fold y = (W h + b) * grip_std + grip_mean into the head.
        self._w_head = np.ascontiguousarray(sd["head.weight"] * norm.grip_std)
        self._b_head = sd["head.bias"] * norm.grip_std + norm.grip_mean
        self._mass_input = bool(c.mass_input)
        self._state = np.zeros(self.state_size)

    # -- properties the Drake GripForcePredictor needs -------------------------------------------------------
    @property
    def horizon(self) -> int:
        """Forecast length [samples]."""
        return self.config.horizon

    @property
    def mass_input(self) -> bool:
        """True if the model reads the held mass (pass ``held_mass_kg``; see the module docstring)."""
        return self._mass_input

    @property
    def hidden_size(self) -> int:
        """LSTM hidden units per layer."""
        return self.config.hidden_size

    @property
    def num_layers(self) -> int:
        """Stacked LSTM layers."""
        return self.config.num_layers

    @property
    def rate_hz(self) -> float:
        """Sample rate of inputs and outputs [Hz]."""
        return self.config.rate_hz

    @property
    def state_size(self) -> int:
        """Length of the flat recurrent state: 2 * num_layers * hidden_size (see the module docstring)."""
        return 2 * self.config.num_layers * self.config.hidden_size

    def initial_state(self) -> np.ndarray:
        """(state_size,) the state after :meth:`reset`: zeros."""
        return np.zeros(self.state_size)

    @property
    def state(self) -> np.ndarray:
        """(state_size,) a copy of the carried recurrent state."""
        return self._state.copy()

    def set_state(self, state) -> None:
        """Set the carried recurrent state.

        Raises:
            ValueError: if ``state`` is not a finite (state_size,) vector.
        """
        self._state = _as_wrench("state", state, self.state_size).copy()

    # -- streaming -------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the past: start a new window at the next :meth:`update`."""
        self._state = np.zeros(self.state_size)

    def step(self, state, wrench, held_mass_kg: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Pure LSTM step: no attribute of ``self`` changes.

        Args:
            state: (state_size,) recurrent state (layout in the module docstring).
            wrench: (6,) tared interaction wrench [N, N·m] in frame I (the middle sensor's: map a wrist wrench
                with :func:`gripmpc.data.sensor_map.wrist_to_middle_sensor`).
            held_mass_kg: held object's mass [kg] (used by a ``mass_input`` model; None = 0.8 kg).

        Returns:
            (new_state (state_size,), forecast (horizon,) giver grip [N] from this sample on).

        Raises:
            ValueError: naming the argument if a shape is wrong or a value is not finite.
        """
        state = _as_wrench("state", state, self.state_size)
        x = _as_wrench("wrench", wrench, self.config.input_size)
        return self._step(state, self._with_mass(x, held_mass_kg))

    def _with_mass(self, x: np.ndarray, held_mass_kg) -> np.ndarray:
        """The LSTM's input vector: the wrench, plus the held mass [kg] for a mass-conditioned model."""
        if not self._mass_input:
            return x
        return np.concatenate((x, [_as_mass(held_mass_kg)]))

    def _step(self, state: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        H, L = self.config.hidden_size, self.config.num_layers
        hs, cs = [], []
        for layer in range(L):
            buf = np.concatenate((x, state[layer * H : (layer + 1) * H], _ONE))  # [x, h, 1]
            t = np.tanh(self._w[layer] @ buf)  # (4H,): tanh(z / 2) for i, f, o; tanh(z) for g
            s = 0.5 * t + 0.5  # sigmoid(z) in the i, f, o blocks (the g block of s is unused)
            c = s[H : 2 * H] * state[(L + layer) * H : (L + layer + 1) * H] + s[:H] * t[2 * H : 3 * H]
            x = s[3 * H :] * np.tanh(c)  # h of this layer = input of the next
            hs.append(x)
            cs.append(c)
        return np.concatenate(hs + cs), self._w_head @ x + self._b_head

    def update(self, wrench, held_mass_kg: float | None = None) -> np.ndarray:
        """Feed one 120 Hz sample and return the forecast from it on; O(1) work (one LSTM step).

        Args:
            wrench: (6,) tared interaction wrench [N, N·m] in frame I.
            held_mass_kg: held object's mass [kg] (used by a ``mass_input`` model; None = 0.8 kg).

        Returns:
            (horizon,) giver grip forecast [N]; element k is the grip k samples after this one.

        Raises:
            ValueError: naming ``wrench`` if its shape is wrong or a value is not finite (the state is then
                left unchanged).
        """
        x = self._with_mass(_as_wrench("wrench", wrench, self.config.input_size), held_mass_kg)
        self._state, forecast = self._step(self._state, x)
        return forecast

    # -- whole windows ---------------------------------------------------------------------------------------
    def predict(self, window, held_mass_kg: float | None = None) -> np.ndarray:
        """Forecast from a whole window, independent of the streaming state (which is left unchanged).

        Streams the window through the LSTM step from the zero state (T steps of :meth:`step`'s numpy work),
        so it is exactly what :meth:`update` gives after :meth:`reset` and the same samples.

        Args:
            window: (T, 6) tared interaction wrench [N, N·m] in frame I, oldest first, T >= 1 (a numpy array,
                anything ``np.asarray`` takes, or a torch tensor when torch is already loaded). The forecast
                starts at the window's last sample.
            held_mass_kg: held object's mass [kg] (used by a ``mass_input`` model; None = 0.8 kg).

        Returns:
            (horizon,) giver grip forecast [N] (float64).

        Raises:
            ValueError: naming ``window`` if it is not (T >= 1, 6) or holds non-finite values.
        """
        torch = sys.modules.get("torch")  # a tensor exists only if torch is loaded: never import it here
        if torch is not None and isinstance(window, torch.Tensor):
            window = window.detach().cpu().numpy()
        w = np.asarray(window, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] != self.config.input_size or len(w) == 0:
            raise ValueError(f"window: expected shape (T >= 1, {self.config.input_size}), got {w.shape}")
        if not np.isfinite(w).all():
            raise ValueError("window: non-finite values")
        if self._mass_input:
            w = np.column_stack((w, np.full(len(w), _as_mass(held_mass_kg))))  # (T, 7)
        state = np.zeros(self.state_size)
        for x in w:
            state, forecast = self._step(state, x)
        return forecast

    def __repr__(self) -> str:
        c = self.config
        where = f", path={str(self.path)!r}" if self.path else ""
        return (
            f"GripForecaster(layers={c.num_layers}, hidden={c.hidden_size}, horizon={c.horizon}, "
            f"rate_hz={c.rate_hz:g}{where})"
        )


def load_forecaster(path: str | Path | None = None) -> GripForecaster:
    """Load a streaming forecaster from a checkpoint.

    Args:
        path: a checkpoint written by ``gripmpc train``; None = the shipped default ``DEFAULT_CHECKPOINT``.

    Raises:
        ValueError: naming the file if it is missing or not a usable checkpoint (see :func:`load_checkpoint`).
    """
    return GripForecaster(load_checkpoint(DEFAULT_CHECKPOINT if path is None else path))
