"""``gripmpc train``: the LSTM grip-force forecaster on a data set (the paper's or the extended recipe)."""

from __future__ import annotations

import argparse
from pathlib import Path

from gripmpc.cli.common import add_json_option, int_list, print_json, wrote_line
from gripmpc.cli.data import add_data_options, usable_handovers

TRAIN_OUTPUTS = ("forecaster.npz", "config.json", "metrics.json", "loss_curve.png", "predictions.png")
"""What ``gripmpc train --out DIR`` writes into DIR."""


def train_summary(metrics: dict, out: Path) -> list[str]:
    """The closing lines of ``gripmpc train``: what was trained on what, the test error, the files."""
    pairs = ", ".join(map(str, metrics["test_pairs"]))
    return [
        f"trained {metrics['epochs']} epochs on {metrics['n_train_handovers']} handovers in "
        f"{metrics['train_time_s']:.0f} s; test pairs {pairs} ({metrics['n_test_handovers']} handovers): "
        f"RMSE {metrics['final_test_rmse_n']:.3f} N",
        wrote_line(Path(out) / name for name in TRAIN_OUTPUTS),
    ]


def run_train(args: argparse.Namespace) -> int:
    from gripmpc.models import recipe, train

    overrides = {
        "batch_size": args.batch_size,
        "seed": args.seed,
        "hidden_size": args.hidden_size,
        "num_layers": args.num_layers,
        "threads": args.threads,
        "test_pairs": tuple(args.test_pairs) if args.test_pairs else None,
    }
    for name in ("epochs", "lr", "t_e_max_ms", "windows_per_handover"):
        if getattr(args, name) is not None:
            overrides[name] = getattr(args, name)
    config = recipe(args.recipe, **overrides)
    metrics = train(config, usable_handovers(args), args.out, progress=not args.quiet)
    if args.json:
        print_json(metrics)
    else:
        print("\n".join(train_summary(metrics, args.out)))
    return 0


def add_train_parser(commands) -> None:
    """``gripmpc train``."""
    train = commands.add_parser("train", help="train the LSTM grip-force forecaster (the paper's recipe)")
    add_data_options(train)
    train.add_argument("--out", type=Path, required=True, help="output folder for checkpoint, metrics, plots")
    train.add_argument(
        "--test-pairs", type=int_list, help="held-out pairs (default: the two highest-numbered)"
    )
    train.add_argument(
        "--recipe",
        choices=["paper", "extended"],
        default="paper",
        help="paper (default): windows end 250-0 ms before the grip crossing; extended: they also end during "
        "the transfer (up to +300 ms) and the model reads the held mass (train across weight classes)",
    )
    train.add_argument(
        "--t-e-max-ms",
        type=float,
        help="latest window end t_e [ms] relative to the grip crossing (default: the recipe's, 0 or 300)",
    )
    train.add_argument(
        "--windows-per-handover",
        type=int,
        help="fresh windows per handover and epoch (default: the recipe's)",
    )
    train.add_argument("--epochs", type=int, help="epochs (default: the recipe's, 100 or 40)")
    train.add_argument("--batch-size", type=int, default=30, help="batch size (default 30)")
    train.add_argument("--lr", type=float, help="Adam learning rate (default: the recipe's, 5e-4 or 2e-3)")
    train.add_argument("--hidden-size", type=int, default=40, help="LSTM hidden units (default 40)")
    train.add_argument("--num-layers", type=int, default=2, help="LSTM layers (default 2)")
    train.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    train.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    train.add_argument("--quiet", action="store_true", help="no progress bar")
    add_json_option(train, "metrics.json's figures")
    train.set_defaults(run=run_train)
