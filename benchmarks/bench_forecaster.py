"""Streaming latency of the grip forecaster: update() vs re-running the whole window vs plain LSTM steps.

Usage:
    python benchmarks/bench_forecaster.py [--checkpoint PT] [--samples N] [--json OUT] [--check]

Rows (µs per 120 Hz sample, one torch thread, median and p99 after a warm-up):
    GripForecaster.update      the shipped O(1) streaming path (numpy, float64, normalisation folded in)
    GripForecaster.step        the pure (state, wrench) -> (state, forecast) step the Drake system calls
    plain numpy LSTM step      a textbook numpy step (sigmoid by exp, separate matmuls), same weights
    nn.LSTMCell step           torch, one LSTMCell call per layer, carried (h, c)
    nn.LSTM single step        torch, nn.LSTM on a (1, 1, 6) input, carried (h, c)
    whole window (150) torch   re-running nn.LSTM over the last 150 samples every sample (what O(1) avoids)
Targets: update median within 2x of the plain numpy step, update p99 under 200 µs; --check exits 1 when
one is missed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from machine import machine_line  # noqa: E402  (benchmarks/machine.py, beside this script)
from targets import Target, add_check_option, check_targets  # noqa: E402  (benchmarks/targets.py)

from gripmpc.models import DEFAULT_CHECKPOINT, GripForecaster, GripLSTM, Normalizer, load_forecaster  # noqa: E402

# The project's streaming requirements for the forecaster (it runs inside the 1 ms controller tick):
MAX_UPDATE_TO_NUMPY_RATIO = 2.0  # GripForecaster.update median <= 2x a textbook numpy LSTM step (no overhead)
MAX_UPDATE_P99_US = 200.0  # GripForecaster.update p99 < 200 µs, a fifth of the tick's 1 ms budget


def timed(fn, inputs, warmup: int) -> np.ndarray:
    """Per-call wall times [s] of fn(x) for x in inputs, the first ``warmup`` dropped."""
    out = np.empty(len(inputs))
    clock = time.perf_counter
    for i, x in enumerate(inputs):
        t0 = clock()
        fn(x)
        out[i] = clock() - t0
    return out[warmup:]


def plain_numpy_step(sd: dict, layers: int, hidden: int):
    """A textbook numpy LSTM (torch gate order i, f, g, o) on normalised inputs; returns step(x)."""
    w_ih = [sd[f"lstm.weight_ih_l{k}"] for k in range(layers)]
    w_hh = [sd[f"lstm.weight_hh_l{k}"] for k in range(layers)]
    b = [sd[f"lstm.bias_ih_l{k}"] + sd[f"lstm.bias_hh_l{k}"] for k in range(layers)]
    w_head, b_head = sd["head.weight"], sd["head.bias"]
    h = [np.zeros(hidden) for _ in range(layers)]
    c = [np.zeros(hidden) for _ in range(layers)]
    H = hidden

    def sigmoid(z):
        return 1.0 / (1.0 + np.exp(-z))

    def step(x):
        for k in range(layers):
            z = w_ih[k] @ x + w_hh[k] @ h[k] + b[k]
            i, f, g, o = sigmoid(z[:H]), sigmoid(z[H : 2 * H]), np.tanh(z[2 * H : 3 * H]), sigmoid(z[3 * H :])
            c[k] = f * c[k] + i * g
            h[k] = o * np.tanh(c[k])
            x = h[k]
        return w_head @ x + b_head

    return step


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--checkpoint", type=Path, help=f"forecaster checkpoint (default: {DEFAULT_CHECKPOINT})"
    )
    parser.add_argument("--samples", type=int, default=20000, help="timed samples per row (default 20000)")
    parser.add_argument("--warmup", type=int, default=500, help="untimed first samples per row (default 500)")
    parser.add_argument("--json", type=Path, metavar="OUT", help="also write the figures as JSON to OUT")
    add_check_option(parser)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    print(machine_line())
    if args.checkpoint is None and not DEFAULT_CHECKPOINT.is_file():
        print(f"note: {DEFAULT_CHECKPOINT} missing; timing a randomly initialised 2 x 40 network")
        torch.manual_seed(0)
        forecaster = GripForecaster(GripLSTM(), Normalizer(np.zeros(6), np.ones(6), 0.0, 1.0))
    else:
        forecaster = load_forecaster(args.checkpoint)
    print(f"forecaster: {forecaster!r}")

    rng = np.random.default_rng(0)
    n = args.samples + args.warmup
    wrenches = list(rng.normal(0.0, 1.0, (n, 6)) * np.array([0.1, 2.0, 0.8, 0.02, 0.02, 0.02]))
    L, H = forecaster.num_layers, forecaster.hidden_size
    model32 = GripLSTM(forecaster.config)
    model32.load_state_dict({k: v.float() for k, v in forecaster._torch.state_dict().items()})  # noqa: SLF001
    model32.eval()
    sd = {k: v.numpy() for k, v in forecaster._torch.state_dict().items()}  # noqa: SLF001
    rows = {}

    forecaster.reset()
    rows["GripForecaster.update"] = timed(forecaster.update, wrenches, args.warmup)

    state = [forecaster.initial_state()]

    def pure(x):
        state[0], _ = forecaster.step(state[0], x)

    rows["GripForecaster.step"] = timed(pure, wrenches, args.warmup)
    rows["plain numpy LSTM step"] = timed(plain_numpy_step(sd, L, H), wrenches, args.warmup)

    cells = [torch.nn.LSTMCell(forecaster.config.input_size if k == 0 else H, H) for k in range(L)]
    for k, cell in enumerate(cells):
        cell.load_state_dict(
            {
                "weight_ih": model32.lstm.state_dict()[f"weight_ih_l{k}"],
                "weight_hh": model32.lstm.state_dict()[f"weight_hh_l{k}"],
                "bias_ih": model32.lstm.state_dict()[f"bias_ih_l{k}"],
                "bias_hh": model32.lstm.state_dict()[f"bias_hh_l{k}"],
            }
        )
    hc = [(torch.zeros(1, H), torch.zeros(1, H)) for _ in range(L)]
    t_inputs = [torch.from_numpy(w.astype(np.float32))[None] for w in wrenches]

    @torch.no_grad()
    def cell_step(x):
        for k, cell in enumerate(cells):
            hc[k] = cell(x, hc[k])
            x = hc[k][0]
        return model32.head(x)

    rows["nn.LSTMCell step"] = timed(cell_step, t_inputs, args.warmup)
    carry = [None]

    @torch.no_grad()
    def lstm_step(x):
        out, carry[0] = model32.lstm(x[None], carry[0])
        return model32.head(out[:, -1])

    rows["nn.LSTM single step"] = timed(lstm_step, t_inputs, args.warmup)
    window = torch.from_numpy(np.array(wrenches[:150], dtype=np.float32))[None]
    n_window = min(n, 3000 + args.warmup // 5)

    @torch.no_grad()
    def whole(_):
        return model32(window)

    rows["whole window (150) torch"] = timed(whole, list(range(n_window)), args.warmup // 5)

    print(f"{'method':<28}{'median µs':>11}{'p99 µs':>9}{'samples':>9}")
    figures = {}
    for name, t in rows.items():
        figures[name] = {
            "median_us": float(np.median(t) * 1e6),
            "p99_us": float(np.percentile(t, 99) * 1e6),
            "samples": int(t.size),
        }
        print(f"{name:<28}{figures[name]['median_us']:>11.1f}{figures[name]['p99_us']:>9.1f}{t.size:>9}")
    upd, ref = figures["GripForecaster.update"], figures["plain numpy LSTM step"]
    ratio = upd["median_us"] / ref["median_us"]
    targets = [
        Target("update median / plain numpy step median", ratio, "<=", MAX_UPDATE_TO_NUMPY_RATIO),
        Target("update p99", upd["p99_us"], "<", MAX_UPDATE_P99_US, "µs"),
    ]
    status = check_targets(targets, check=args.check)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps(
                {
                    "machine": machine_line(),
                    "rows": figures,
                    "ratio_to_numpy": ratio,
                    "targets": [t.as_dict() for t in targets],
                },
                indent=2,
            )
            + "\n"
        )
    return status


if __name__ == "__main__":
    raise SystemExit(main())
