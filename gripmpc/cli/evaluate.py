"""``gripmpc evaluate`` (the LSTM against the loadshare and constant baselines) and ``gripmpc fit-constant``
(the constant-mean forecaster the ``constant_forecast`` release policy runs)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gripmpc.cli.common import int_list
from gripmpc.cli.data import add_data_options, usable_handovers

STDOUT = "-"
"""``--json -``: the evaluation's JSON on stdout instead of a file."""


def evaluate_argv(args: argparse.Namespace) -> list[str]:
    """The ``gripmpc evaluate`` arguments that give the same figures (no --json)."""
    argv = ["evaluate", str(args.model), str(args.data)]
    if args.settings is not None:
        argv += ["--settings", ",".join(map(str, args.settings))]
    if args.mass_kg:
        argv += ["--mass-kg", f"{args.mass_kg:g}"]
    if args.directions != "both":
        argv += ["--directions", args.directions]
    for pattern in args.exclude:
        argv += ["--exclude", pattern]
    if args.test_pairs:
        argv += ["--test-pairs", ",".join(map(str, args.test_pairs))]
    if args.baselines_from:
        argv += ["--baselines-from", str(args.baselines_from)]
    if args.seed:
        argv += ["--seed", str(args.seed)]
    if args.masses:  # last: it takes every value that follows
        argv += ["--masses", *(f"{m:g}" for group in args.masses for m in group)]
    return argv


def run_evaluate(args: argparse.Namespace) -> int:
    from gripmpc.models import evaluate, format_evaluation

    baselines = usable_handovers(args, args.baselines_from) if args.baselines_from else None
    result = evaluate(
        args.model,
        usable_handovers(args),
        test_pairs=args.test_pairs,
        seed=args.seed,
        baseline_handovers=baselines,
    )
    result["command"] = "gripmpc " + " ".join(evaluate_argv(args))
    if args.json == STDOUT:
        print(json.dumps(result, indent=2))
        return 0
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
    print(format_evaluation(result))
    if args.json:
        print(f"wrote {args.json}")
    print(f"reproduce: {result['command']}")  # last: scripts read it from the last line
    return 0


def run_fit_constant(args: argparse.Namespace) -> int:
    from gripmpc.models.constant import fit_constant_forecaster

    constant = fit_constant_forecaster(args.model, usable_handovers(args), test_pairs=args.test_pairs)
    path = constant.save(args.out)
    print(f"constant-mean forecaster: {constant.horizon} samples, {constant.fitted_on}")
    print(f"wrote {path}")
    return 0


def _json_target(text: str) -> str | Path:
    return STDOUT if text == STDOUT else Path(text)


def add_evaluate_parser(commands) -> None:
    """``gripmpc evaluate``."""
    evaluate = commands.add_parser(
        "evaluate", help="compare the LSTM with the loadshare and constant baselines"
    )
    evaluate.add_argument(
        "model",
        type=Path,
        help="forecaster checkpoint (.npz, or an older .pt), or the folder gripmpc train --out wrote",
    )
    add_data_options(evaluate)
    evaluate.add_argument("--test-pairs", type=int_list, help="held-out pairs (default: the checkpoint's)")
    evaluate.add_argument(
        "--baselines-from",
        type=Path,
        metavar="TRAIN_DATA",
        help="fit the baselines on this data set (all of it, read with the same options) instead of the "
        "other pairs of DATA: for a test recording that holds nothing else, e.g. the real sample",
    )
    evaluate.add_argument(
        "--seed", type=int, default=0, help="seed of the fixed evaluation windows (default 0)"
    )
    evaluate.add_argument(
        "--json",
        type=_json_target,
        metavar="OUT",
        help="also write the results as JSON to OUT; '--json -' prints them on stdout instead of the table",
    )
    evaluate.set_defaults(run=run_evaluate)


def add_fit_constant_parser(commands) -> None:
    """``gripmpc fit-constant``."""
    fit = commands.add_parser(
        "fit-constant",
        help="fit the constant-mean forecaster of a trained model's data (release_policy constant_forecast)",
        description="Fit the mean training grip trajectory (the constant baseline) on the training pairs of "
        "DATA, cut into MODEL's windows, and write it as a forecaster file (.npz) the constant_forecast "
        "release policy runs in place of the trained model. Read DATA with the options MODEL was trained "
        "with (--masses).",
    )
    fit.add_argument(
        "model",
        type=Path,
        help="forecaster checkpoint (.npz, or an older .pt), or the folder gripmpc train --out wrote",
    )
    add_data_options(fit)
    fit.add_argument("--test-pairs", type=int_list, help="held-out pairs (default: the checkpoint's)")
    fit.add_argument("--out", type=Path, required=True, help="the .npz file to write")
    fit.set_defaults(run=run_fit_constant)
