"""gripmpc: human-like grip-force control for robot-to-human handovers.

Examples:
    gripmpc data info ../handovers_dataset/dataset_pairwise          # what a data set holds
    gripmpc data info recording.csv --json                           # the same, one JSON object
    gripmpc data synth out/synth --pairs 13 --per-set 10 --seed 0    # Handovers@RPL-layout synthetic data
    gripmpc data synth out/w --masses 0.8 1.0 1.2 1.4 1.6 1.8 2.0    # seven weight classes
    gripmpc train out/synth --out out/model                          # the paper's LSTM recipe
    gripmpc train out/w --recipe extended --masses 0.8 1.0 1.2 1.6 1.8 2.0 --out out/mw   # 1.4 kg held out
    gripmpc evaluate out/model out/synth --json out/eval.json        # the folder train --out wrote
    gripmpc evaluate out/mw out/w --masses 0.8 1.0 1.2 1.4 1.6 1.8 2.0    # per weight class
    gripmpc scenario list                                            # the shipped scenarios
    gripmpc scenario show heavy_baton                                # every field, its default, unit, range
    gripmpc simulate --out out/sim --set "baton: {mass: 1.8}"    # a simulated robot-to-human handover
    gripmpc campaign robustness --runs 1000 --out out/robustness     # randomized handovers, 2 processes
    gripmpc campaign robustness --runs 1000 --out out/r --engine ray --address auto   # on a Ray cluster
    gripmpc benchmark population --runs 200 --out out/bench          # release policies on the same draws
    gripmpc simulate --as-hardware "udpm://239.255.76.67:7667?ttl=0"  # the simulated robot, over LCM
    gripmpc hardware --lcm "udpm://239.255.76.67:7667?ttl=0" --duration 4 --out out/hw   # the controller

Every command ends with a short summary (the outcome and its reason, or a table of outcomes, and the files
written); --json prints the full record instead, one JSON object on stdout.

Exit status: 0 on success, 1 when a run fails its own check (a handover that does not end in its scenario's
expected outcome), 2 on bad usage or input.
"""

from __future__ import annotations

import argparse
import sys
import textwrap

from gripmpc.cli.campaign import add_benchmark_parser, add_campaign_parser
from gripmpc.cli.catalog import release_policies, shipped_scenarios, shipped_specs, version
from gripmpc.cli.data import add_data_parser
from gripmpc.cli.evaluate import add_evaluate_parser, add_fit_constant_parser
from gripmpc.cli.hardware import add_hardware_parser
from gripmpc.cli.scenario import add_scenario_parser
from gripmpc.cli.simulate import add_simulate_options, add_simulate_parser, simulate_command
from gripmpc.cli.train import add_train_parser

__all__ = ["add_simulate_options", "build_parser", "main", "simulate_command"]


def what_exists() -> str:
    """The epilog of ``gripmpc --help``: the release policies, shipped scenarios and campaign specs, read from
    the code (:mod:`gripmpc.cli.catalog`)."""
    policies = release_policies()
    lines = [
        f"release policies ({len(policies)}, scenario field release_policy): {', '.join(policies)}",
        f"shipped scenarios (simulate --scenario NAME): {', '.join(shipped_scenarios())}",
        f"campaign specs (campaign NAME, benchmark NAME): {', '.join(shipped_specs())}",
    ]
    return "\n".join(textwrap.fill(line, 110, subsequent_indent="    ") for line in lines)


class _Version(argparse.Action):
    """``--version``: :func:`gripmpc.cli.catalog.version` (git is asked only when the option is given)."""

    def __call__(self, parser, namespace, values, option_string=None):
        print(version())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The ``gripmpc`` parser: one sub-command per module of this package, each added by its own
    ``add_*_parser``."""
    parser = argparse.ArgumentParser(
        prog="gripmpc",
        description=__doc__,
        epilog=what_exists(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--version",
        action=_Version,
        nargs=0,
        help="print the package version (and the commit, from a git checkout) and exit",
    )
    commands = parser.add_subparsers(dest="command", required=True)
    add_data_parser(commands)
    add_train_parser(commands)
    add_evaluate_parser(commands)
    add_fit_constant_parser(commands)
    add_scenario_parser(commands)
    add_simulate_parser(commands)
    add_hardware_parser(commands)
    add_campaign_parser(commands)
    add_benchmark_parser(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except ValueError as e:  # our errors already say where and what
        print(f"gripmpc: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # stdout closed early (`gripmpc data info ... | head`): not an error
        sys.stdout = None
        return 0
    except OSError as e:  # an output path that cannot be written (a file where a folder must go, no access)
        print(f"gripmpc: error: {os_error_message(e)}", file=sys.stderr)
        return 2


def os_error_message(error: OSError) -> str:
    """``PATH: what went wrong`` for an OSError from writing the outputs, saying so where a file stands in
    a folder's place (``mkdir`` of an existing file, or a file among the path's folders)."""
    what = error.strerror or str(error)
    if isinstance(error, FileExistsError | NotADirectoryError):
        what += ": a file stands where a folder must go"
    return f"{error.filename}: {what}" if error.filename is not None else what
