"""Wall time of the paper's full training recipe (100 epochs, ~1200 training handovers) on this machine.

Usage:
    python benchmarks/bench_training.py [--data DIR] [--per-set 28] [--epochs 100] [--threads 2]
                                        [--packed-epochs 3] [--json OUT] [--check]

Without --data it writes a synthetic data set (gripmpc.data.write_synthetic, setting 1 only, 13 pairs x 2 sets
x 2 directions x per-set; 28 -> 1456 handovers, 1232 from the 11 training pairs) to a temporary folder. It
then times gripmpc.models.train with the defaults (the shipped recipe: right-padded batches, one nn.LSTM call
per batch) and, for comparison, a few epochs of a plain packed-sequence loop (pack_padded_sequence each batch,
same windows and model), extrapolated to the full epoch count. Target: under 150 s for the recipe (the
training loop alone, 100 epochs); --check exits 1 when it is missed. With fewer --epochs the target scales
to the same time per epoch (1.5 s), so a short run checks the same rate.
"""

from __future__ import annotations

import dataclasses as dc
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from machine import BenchRun, bench_parser  # noqa: E402  (benchmarks/machine.py, beside this script)
from targets import MAX_TRAIN_TIME_S, RECIPE_EPOCHS, Target  # noqa: E402  (benchmarks/targets.py)

from gripmpc.models import GripLSTM, TrainConfig, train, window_bounds  # noqa: E402
from gripmpc.models.normalizer import Normalizer  # noqa: E402
from gripmpc.models.windows import cut_segments, draw_windows, gather  # noqa: E402


def packed_epochs(config: TrainConfig, handovers, test_pairs, epochs: int) -> float:
    """Seconds per epoch of the plain packed-sequence loop on the same training windows."""
    bounds = window_bounds(config)
    seg = cut_segments(handovers, bounds)
    seg = seg.select(~np.isin(seg.pairs, test_pairs))
    o0 = bounds.o_min
    norm = Normalizer.fit(
        seg.wrench[:, : bounds.e_max - o0 + 1].reshape(-1, 6), seg.grip[:, bounds.e_min - o0 :]
    )
    w = norm.wrench(seg.wrench).astype(np.float32)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    model = GripLSTM()
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    start = time.perf_counter()
    for _ in range(epochs):
        index, e, o = draw_windows(len(seg), bounds, rng, config.windows_per_handover)
        order = rng.permutation(len(index))
        for s in range(0, len(order), config.batch_size):
            b = order[s : s + config.batch_size]
            x, lengths, y = gather(seg, index[b], e[b], o[b], wrench=w)
            packed = torch.nn.utils.rnn.pack_padded_sequence(
                torch.from_numpy(x), torch.from_numpy(lengths), batch_first=True, enforce_sorted=False
            )
            _, (h, _) = model.lstm(packed)
            loss = torch.nn.functional.mse_loss(
                model.head(h[-1]), torch.from_numpy(norm.grip(y).astype(np.float32))
            )
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    return (time.perf_counter() - start) / epochs


def main(argv: list[str] | None = None) -> int:
    parser = bench_parser(__doc__)
    parser.add_argument(
        "--data", type=Path, help="data set to train on (default: synthetic, written to a temp dir)"
    )
    parser.add_argument("--per-set", type=int, default=28, help="synthetic handovers per set and direction")
    parser.add_argument("--epochs", type=int, default=100, help="epochs of the timed recipe (default 100)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    parser.add_argument("--packed-epochs", type=int, default=3, help="epochs of the packed loop (0: skip it)")
    parser.add_argument(
        "--plot", type=Path, metavar="PNG", help="also copy the run's loss curve (loss_curve.png) to PNG"
    )
    args = parser.parse_args(argv)
    from gripmpc.data import SynthConfig, load_handovers, write_synthetic

    run = BenchRun(args, argv, threads=args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data
        if data is None:
            data = Path(tmp) / "synth"
            t0 = time.perf_counter()
            write_synthetic(data, SynthConfig(per_set=args.per_set, settings=(1,)), progress=False)
            print(f"synthetic data: per_set {args.per_set}, setting 1: {time.perf_counter() - t0:.1f} s")
        handovers = load_handovers(data).handovers
        config = TrainConfig(epochs=args.epochs, threads=args.threads)
        t0 = time.perf_counter()
        metrics = train(config, handovers, Path(tmp) / "model", progress=False)
        total = time.perf_counter() - t0
        if args.plot and (Path(tmp) / "model" / "loss_curve.png").is_file():
            args.plot.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(Path(tmp) / "model" / "loss_curve.png", args.plot)
            print(f"wrote {args.plot}")
        packed = None
        if args.packed_epochs > 0:
            torch.set_num_threads(args.threads)
            packed = packed_epochs(config, handovers, metrics["test_pairs"], args.packed_epochs) * args.epochs
    print(
        f"training handovers: {metrics['n_train_handovers']} (pairs {metrics['train_pairs']}), "
        f"test: {metrics['n_test_handovers']} (pairs {metrics['test_pairs']})"
    )
    print(f"{'loop':<40}{'wall s':>9}{'per epoch s':>13}")
    print(
        f"{'recipe (right-padded, one nn.LSTM call)':<40}{metrics['train_time_s']:>9.1f}"
        f"{metrics['train_time_s'] / args.epochs:>13.2f}"
    )
    print(f"{'  incl. setup, checkpoint, plots':<40}{total:>9.1f}")
    if packed is not None:
        print(
            f"{f'packed sequences (x{args.epochs} from {args.packed_epochs})':<40}{packed:>9.1f}"
            f"{packed / args.epochs:>13.2f}"
        )
    print(f"final test RMSE {metrics['final_test_rmse_n']:.3f} N")
    bound = MAX_TRAIN_TIME_S * args.epochs / RECIPE_EPOCHS
    targets = [Target(f"training time, {args.epochs} epochs", metrics["train_time_s"], "<", bound, "s")]
    figures = {
        "epochs": args.epochs,
        "threads": args.threads,
        "per_set": args.per_set if args.data is None else None,
        "n_train_handovers": metrics["n_train_handovers"],
        "train_time_s": metrics["train_time_s"],
        "total_s": total,
        "packed_extrapolated_s": packed,
        "final_test_rmse_n": metrics["final_test_rmse_n"],
        "config": {k: v for k, v in dc.asdict(config).items() if k != "test_pairs"},
    }
    return run.finish(figures, targets)


if __name__ == "__main__":
    raise SystemExit(main())
