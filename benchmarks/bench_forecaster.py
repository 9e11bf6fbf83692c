"""The grip forecaster: streaming latency (update() vs re-running the whole window vs plain LSTM steps) and,
with ``--accuracy``, the shipped checkpoint's accuracy on held-out data, as its model card states it.

Usage:
    python benchmarks/bench_forecaster.py [--checkpoint NPZ] [--samples N] [--accuracy] [--json OUT] [--check]

Rows (µs per 120 Hz sample, one torch thread, median and p99 after a warm-up):
    GripForecaster.update      the shipped O(1) streaming path (numpy, float64, normalisation folded in)
    GripForecaster.step        the pure (state, wrench) -> (state, forecast) step the Drake system calls
    plain numpy LSTM step      a textbook numpy step (sigmoid by exp, separate matmuls), same weights
    nn.LSTMCell step           torch, one LSTMCell call per layer, carried (h, c)
    nn.LSTM single step        torch, nn.LSTM on a (1, 1, 6) input, carried (h, c)
    whole window (150) torch   re-running nn.LSTM over the last 150 samples every sample (what O(1) avoids)
Targets: update median within 2x of the plain numpy step, update p99 under 200 µs.

``--accuracy`` (deterministic, about a minute) regenerates the model card's synthetic data (``gripmpc data
synth DIR --per-set 6 --masses 0.8 1.0 1.2 1.4 1.6 1.8 2.0 --seed 0``) in a temporary folder and evaluates the
checkpoint as ``gripmpc evaluate`` does: on the held-out pairs 12 and 13 of all seven weight classes (1.4 kg
is held out of training), overall and per class, and on the one real Handovers@RPL recording (pair 0,
0.8 kg) with the baselines fitted on the synthetic training classes. Targets: RMSE <= 0.7x the constant
baseline's and <= 0.8x loadshare's, overall and in every class; release-time error median <= 25 ms.
``--check`` exits 1 when a target is missed.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from machine import BenchRun, bench_parser  # noqa: E402  (benchmarks/machine.py, beside this script)
from targets import (  # noqa: E402  (benchmarks/targets.py)
    MAX_RELEASE_ERROR_MS,
    MAX_RMSE_TO_CONSTANT,
    MAX_RMSE_TO_LOADSHARE,
    MAX_UPDATE_P99_US,
    MAX_UPDATE_TO_NUMPY_RATIO,
    Target,
)

from gripmpc.models import (  # noqa: E402
    DEFAULT_CHECKPOINT,
    Checkpoint,
    GripForecaster,
    GripLSTM,
    Normalizer,
    load_checkpoint,
)

REPO = Path(__file__).resolve().parents[1]
CARD_MASSES = (0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0)  # [kg] the model card's weight classes
TRAIN_MASSES = (0.8, 1.0, 1.2, 1.6, 1.8, 2.0)  # [kg] those the checkpoint was trained on
TEST_PAIRS = (12, 13)
REAL_SAMPLE = REPO / "tests" / "fixtures" / "handovers_rpl_sample"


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


def accuracy(checkpoint: Path) -> dict:
    """The checkpoint's held-out and real-recording evaluations (see the module docstring), with the LSTM's
    RMSE ratios to each baseline overall and per weight class."""
    from gripmpc.data import SynthConfig, load_handovers, write_synthetic
    from gripmpc.models import evaluate

    config = SynthConfig(pairs=13, per_set=6, masses=CARD_MASSES, seed=0)
    with tempfile.TemporaryDirectory(prefix="bench_forecaster_") as tmp:
        data = Path(tmp) / "weights"
        write_synthetic(data, config, progress=False)
        held_out = evaluate(
            checkpoint,
            load_handovers(data, settings=(1, 2), masses=CARD_MASSES).handovers,
            test_pairs=TEST_PAIRS,
        )
        training = load_handovers(data, settings=(1, 2), masses=TRAIN_MASSES).handovers
        real = load_handovers(REAL_SAMPLE, unknown_mass_kg=0.8).handovers
        real_sample = evaluate(checkpoint, real, test_pairs=[0], baseline_handovers=training)
    for result in (held_out, real_sample):  # the path from the repository root, not this machine's
        path = Path(result["checkpoint"]).resolve()
        result["checkpoint"] = str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)
    groups = {"all": held_out["models"], **{k: c["models"] for k, c in held_out["by_mass"].items()}}
    ratios = {
        group: {
            "to_constant": models["lstm"]["rmse_n"] / models["constant"]["rmse_n"],
            "to_loadshare": models["lstm"]["rmse_n"] / models["loadshare"]["rmse_n"],
        }
        for group, models in groups.items()
    }
    return {
        "data": {"pairs": 13, "per_set": 6, "masses_kg": list(CARD_MASSES), "seed": 0},
        "held_out": held_out,
        "real_sample": real_sample,
        "rmse_ratios": ratios,
    }


def accuracy_targets(acc: dict) -> list[Target]:
    """The model card's targets on the held-out pairs (see the module docstring)."""
    ratios = acc["rmse_ratios"]
    worst_constant = max(ratios.values(), key=lambda r: r["to_constant"])["to_constant"]
    worst_loadshare = max(ratios.values(), key=lambda r: r["to_loadshare"])["to_loadshare"]
    lstm = acc["held_out"]["models"]["lstm"]
    return [
        Target(
            "held-out RMSE / constant's (overall)", ratios["all"]["to_constant"], "<=", MAX_RMSE_TO_CONSTANT
        ),
        Target("held-out RMSE / constant's (worst class)", worst_constant, "<=", MAX_RMSE_TO_CONSTANT),
        Target(
            "held-out RMSE / loadshare's (overall)",
            ratios["all"]["to_loadshare"],
            "<=",
            MAX_RMSE_TO_LOADSHARE,
        ),
        Target("held-out RMSE / loadshare's (worst class)", worst_loadshare, "<=", MAX_RMSE_TO_LOADSHARE),
        Target(
            "held-out release-time error median",
            lstm["release_time_error_ms"]["median"],
            "<=",
            MAX_RELEASE_ERROR_MS,
            "ms",
        ),
    ]


def print_accuracy(acc: dict) -> None:
    """The held-out table, per class, and the real recording's."""
    for title, result in (("held-out pairs 12, 13", acc["held_out"]), ("real recording", acc["real_sample"])):
        print(f"\n{title}: {result['n_test_samples']} windows")
        print(f"{'model':<12}{'RMSE N':>9}{'release median ms':>19}{'p90 ms':>9}")
        for name, m in result["models"].items():
            r = m["release_time_error_ms"]
            print(f"{name:<12}{m['rmse_n']:>9.3f}{r['median']:>19.1f}{r['p90']:>9.1f}")
    print(f"\n{'class kg':<10}{'lstm / constant':>17}{'lstm / loadshare':>18}")
    for group, r in acc["rmse_ratios"].items():
        print(f"{group:<10}{r['to_constant']:>17.2f}{r['to_loadshare']:>18.2f}")


def main(argv: list[str] | None = None) -> int:
    parser = bench_parser(__doc__)
    parser.add_argument(
        "--checkpoint", type=Path, help=f"forecaster checkpoint (default: {DEFAULT_CHECKPOINT})"
    )
    parser.add_argument("--samples", type=int, default=20000, help="timed samples per row (default 20000)")
    parser.add_argument("--warmup", type=int, default=500, help="untimed first samples per row (default 500)")
    parser.add_argument(
        "--accuracy", action="store_true", help="also evaluate the checkpoint as its model card does"
    )
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    run = BenchRun(args, argv, threads=1)
    if args.checkpoint is None and not DEFAULT_CHECKPOINT.is_file():
        print(f"note: {DEFAULT_CHECKPOINT} missing; timing a randomly initialised 2 x 40 network")
        torch.manual_seed(0)
        checkpoint = Checkpoint.from_module(GripLSTM(), Normalizer(np.zeros(6), np.ones(6), 0.0, 1.0))
    else:
        checkpoint = load_checkpoint(args.checkpoint or DEFAULT_CHECKPOINT)
    forecaster = GripForecaster(checkpoint)
    print(f"forecaster: {forecaster!r}")

    rng = np.random.default_rng(0)
    n = args.samples + args.warmup
    wrenches = list(rng.normal(0.0, 1.0, (n, 6)) * np.array([0.1, 2.0, 0.8, 0.02, 0.02, 0.02]))
    L, H = forecaster.num_layers, forecaster.hidden_size
    model32 = checkpoint.module()  # the float32 torch network, eval mode
    sd = {k: v.astype(np.float64) for k, v in checkpoint.weights.items()}
    rows = {}

    forecaster.reset()
    rows["GripForecaster.update"] = timed(forecaster.update, wrenches, args.warmup)

    state = [forecaster.initial_state()]

    def pure(x):
        state[0], _ = forecaster.step(state[0], x)

    rows["GripForecaster.step"] = timed(pure, wrenches, args.warmup)
    # The baselines read normalised inputs as the network does: with the mass input, one more channel (a
    # constant here: its value does not change the cost of a step).
    n_in = sd["lstm.weight_ih_l0"].shape[1]
    inputs = [np.concatenate([w, np.zeros(n_in - w.size)]) for w in wrenches]
    rows["plain numpy LSTM step"] = timed(plain_numpy_step(sd, L, H), inputs, args.warmup)

    cells = [torch.nn.LSTMCell(n_in if k == 0 else H, H) for k in range(L)]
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
    t_inputs = [torch.from_numpy(x.astype(np.float32))[None] for x in inputs]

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
    window = torch.from_numpy(np.array(inputs[:150], dtype=np.float32))[None]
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
    result = {"rows": figures, "ratio_to_numpy": ratio}
    if args.accuracy:
        result["accuracy"] = accuracy(args.checkpoint or DEFAULT_CHECKPOINT)
        print_accuracy(result["accuracy"])
        targets += accuracy_targets(result["accuracy"])
    return run.finish(result, targets)


if __name__ == "__main__":
    raise SystemExit(main())
