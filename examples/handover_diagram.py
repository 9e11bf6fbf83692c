"""A robot hands a baton to a simulated person the human way, in Drake, judged by the plant's truth.

The giver's wrist force/torque sensor detects the load the taker takes, the release policy (by default the LSTM's
human-like grip forecast) gives the grip reference, and the MPC follows it above the no-slip grip of the load
the giver still carries, letting go once the simulated person carries the baton. The person reacts to what its
own fingers feel. Headless by default; writes into --out (default out/handover): metrics.json (the outcome —
transferred, kept, dropped, yanked, stuck or sunk — its reason and the metrics), handover.png (grips, load
shares, slip), replay.html (a self-contained Meshcat replay, open it in a browser), scenario.yaml (the
scenario as it ran) and, with --save-signals, signals.npz (the raw signals).

Examples:
    python examples/handover_diagram.py                                   # the default 0.8 kg handover
    python examples/handover_diagram.py --scenario heavy_baton --out out/heavy
    python examples/handover_diagram.py --scenario taker_abort            # the giver keeps the baton
    python examples/handover_diagram.py --set release_policy=hold         # a giver that never lets go
    python examples/handover_diagram.py --set replay=false --save-signals # no Meshcat at all (no port)
    python examples/handover_diagram.py --meshcat                         # also a live view on localhost,
                                                                          # replaying the run until Ctrl-C

Exit status: 0 when the run ends in its scenario's expected outcome (the baton handed over, or kept when the
taker aborts for good), 1 otherwise, 2 on a bad scenario or --set item.
"""

import argparse
import sys

from gripmpc.cli import add_simulate_options, simulate_command


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_simulate_options(parser)
    args = parser.parse_args(argv)
    try:
        return simulate_command(args)
    except ValueError as e:  # our errors name the file, key or item
        print(f"handover_diagram: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
