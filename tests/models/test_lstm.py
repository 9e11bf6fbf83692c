"""GripLSTM: shapes, and that right-padded batches give exactly the unpadded per-window result."""

import numpy as np
import torch

from gripmpc.models import ForecasterConfig, GripLSTM


def test_forward_shapes_and_config():
    model = GripLSTM()
    assert model.config == ForecasterConfig(6, 40, 2, 70, 120.0)
    assert model.lstm.hidden_size == 40 and model.lstm.num_layers == 2 and model.lstm.batch_first
    assert model(torch.zeros(3, 17, 6)).shape == (3, 70)


def test_padded_batch_equals_each_window_alone():
    torch.manual_seed(0)
    model = GripLSTM().double().eval()
    lengths = [5, 40, 151, 1]
    x = torch.randn(len(lengths), max(lengths), 6, dtype=torch.float64)
    for i, n in enumerate(lengths):
        x[i, n:] = 1e3 * torch.randn(max(lengths) - n, 6, dtype=torch.float64)  # junk padding must not matter
    with torch.no_grad():
        batch = model(x, torch.tensor(lengths))
        alone = torch.cat([model(x[i : i + 1, :n]) for i, n in enumerate(lengths)])
    np.testing.assert_allclose(batch.numpy(), alone.numpy(), rtol=0, atol=1e-12)
