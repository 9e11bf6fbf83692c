"""The paper's forecaster network: a stacked LSTM over the wrench window and a linear head to the horizon."""

from __future__ import annotations

import torch
from torch import nn

from gripmpc.models.config import ForecasterConfig


class GripLSTM(nn.Module):
    """2-layer, 40-unit LSTM reading a (normalised) wrench window; linear head to ``horizon`` grip values.

    The network works in normalised units (see :class:`gripmpc.models.Normalizer`); :class:`GripForecaster`
    wraps it with the stored normalisation for inputs in N, N·m and outputs in N.
    """

    def __init__(self, config: ForecasterConfig | None = None):
        super().__init__()
        self.config = config or ForecasterConfig()
        c = self.config
        if c.input_size < 1 or c.hidden_size < 1 or c.num_layers < 1 or c.horizon < 1:
            raise ValueError(f"config: sizes must be >= 1, got {c}")
        self.lstm = nn.LSTM(
            c.input_size + int(c.mass_input), c.hidden_size, num_layers=c.num_layers, batch_first=True
        )
        self.head = nn.Linear(c.hidden_size, c.horizon)

    def forward(self, x: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        """Forecast from a batch of windows.

        Args:
            x: (B, T, input_size (+ 1 with ``mass_input``: the normalised mass last)) normalised windows,
                right-padded where ``lengths`` is given. The LSTM is causal, so its output at step k
                ignores the padding after k: reading each window at its own last valid step is exact (no
                packing needed).
            lengths: (B,) valid steps per window, 1 <= length <= T; None = all T.

        Returns:
            (B, horizon) normalised grip forecast, from the top layer's hidden state at each window's last
            valid step.
        """
        out, _ = self.lstm(x)  # (B, T, H): top layer's hidden state at every step
        if lengths is None:
            last = out[:, -1]  # (B, H)
        else:
            idx = (lengths.to(torch.long) - 1).view(-1, 1, 1).expand(-1, 1, out.shape[-1])
            last = out.gather(1, idx).squeeze(1)  # (B, H)
        return self.head(last)  # (B, horizon)
