"""``gripmpc data info`` and ``gripmpc data synth``, and the data options every command that reads a data set
shares (``train``, ``evaluate``, ``fit-constant``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gripmpc.cli.common import int_list, masses


def add_data_options(parser: argparse.ArgumentParser) -> None:
    """Options every command that reads a data set shares."""
    parser.add_argument(
        "data", type=Path, help="Handovers@RPL tree or zip, one handover folder, or a long-form CSV"
    )
    parser.add_argument(
        "--settings",
        type=int_list,
        default=None,
        help="Handovers@RPL settings to read, e.g. 1,2 (default: 1, the 0.8 kg baton; 1,2 with --masses)",
    )
    parser.add_argument(
        "--masses",
        type=masses,
        nargs="+",
        metavar="KG",
        help="weight classes to read [kg], e.g. --masses 0.8 1.0 1.4: the settings' batons of these masses "
        "and the MassX.Ykg folders of synthetic data (default: the settings only)",
    )
    parser.add_argument(
        "--mass-kg",
        type=float,
        default=0.0,
        help="object mass [kg] of handovers whose path names no setting or weight class (the real sample: "
        "0.8); needed by a model that reads the held mass",
    )
    parser.add_argument(
        "--directions",
        choices=["both", "forward", "reverse"],
        default="both",
        help="handovers (participant 1 gives), handovers_reverse (participant 2 gives), or both",
    )
    parser.add_argument(
        "--exclude",
        action="append",
        default=[],
        metavar="GLOB",
        help="skip folders or files whose path matches GLOB (repeatable)",
    )
    parser.add_argument("--strict", action="store_true", help="stop at the first unusable handover")


def flat_masses(args: argparse.Namespace) -> list[float] | None:
    """The ``--masses`` values (each given group flattened), or None."""
    return [m for group in args.masses for m in group] if args.masses else None


def load(args: argparse.Namespace, data: Path | None = None):
    """The load report of ``data`` (default ``args.data``) read with the data options."""
    from gripmpc.data import load_handovers

    chosen = flat_masses(args)
    settings = args.settings if args.settings is not None else ([1, 2] if chosen else [1])
    return load_handovers(
        args.data if data is None else data,
        settings=settings,
        masses=chosen,
        directions=args.directions,
        exclude=args.exclude,
        strict=args.strict,
        unknown_mass_kg=args.mass_kg,
    )


def usable_handovers(args: argparse.Namespace, data: Path | None = None) -> list:
    """The usable handovers of ``data`` (default ``args.data``); ValueError naming the path when none is."""
    data = args.data if data is None else data
    report = load(args, data)
    if not report.handovers:
        reasons = ", ".join(f"{n} {reason}" for reason, n in report.skipped_reasons.items())
        hint = f"; {report.include_hint} reads the handovers left out" if report.include_hint else ""
        raise ValueError(
            f"{data}: no usable handover (skipped: {reasons or 'none'}){hint}; --strict shows the first"
        )
    return report.handovers


def run_info(args: argparse.Namespace) -> int:
    report = load(args)
    if args.json:
        print(json.dumps(report.summary(), indent=2))
    else:
        print(report.format_summary())
    return 0


def run_synth(args: argparse.Namespace) -> int:
    from gripmpc.data import SynthConfig, write_synthetic

    chosen = tuple(flat_masses(args) or ())
    config = SynthConfig(
        pairs=args.pairs, per_set=args.per_set, settings=tuple(args.settings), seed=args.seed, masses=chosen
    )
    written = write_synthetic(args.out, config, zipped=args.zip, progress=not args.quiet)
    print(f"wrote {written} handovers under {args.out}")
    if chosen:
        every = " ".join(f"{m:g}" for m in sorted(chosen))
        print(f"read them all with: gripmpc data info {args.out} --masses {every}")
    elif len(config.settings) > 1:
        print(
            "gripmpc reads setting 1 by default; all of them: --settings "
            + ",".join(map(str, config.settings))
        )
    return 0


def add_data_parser(commands) -> None:
    """``gripmpc data info`` and ``gripmpc data synth``."""
    data = commands.add_parser("data", help="inspect or generate handover data")
    actions = data.add_subparsers(dest="action", required=True)
    info = actions.add_parser("info", help="summarise a data set: pairs, handovers, skipped, rate")
    add_data_options(info)
    info.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    info.set_defaults(run=run_info)

    synth = actions.add_parser("synth", help="write a synthetic data set in the Handovers@RPL layout")
    synth.add_argument("out", type=Path, help="output folder (gets dataset_pairwise/...)")
    synth.add_argument("--pairs", type=int, default=13, help="participant pairs (default 13)")
    synth.add_argument("--per-set", type=int, default=10, help="handovers per set and direction (default 10)")
    synth.add_argument("--settings", type=int_list, default=[1, 2], help="settings to generate (default 1,2)")
    synth.add_argument(
        "--masses",
        type=masses,
        nargs="+",
        metavar="KG",
        help="weight classes [kg] in place of --settings, e.g. --masses 0.8 1.0 1.2 1.4 1.6 1.8 2.0 (0.8 and "
        "1.8 are written as settings 1 and 2, the others as MassX.Ykg folders)",
    )
    synth.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    synth.add_argument("--zip", action="store_true", help="write zips, as the published data set does")
    synth.add_argument("--quiet", action="store_true", help="no progress bar")
    synth.set_defaults(run=run_synth)
