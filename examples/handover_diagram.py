"""A robot hands a baton to a simulated person the human way, in Drake, and never drops it.

The giver's wrist force/torque sensor detects the taker's interaction, the LSTM predicts a human-like grip
release, and the MPC follows it without letting the baton slip. Headless by default; writes into --out:
metrics.json, handover.png (grips, wrench, baton height), replay.html (a self-contained Meshcat replay,
open it in a browser) and scenario.yaml (the resolved scenario).

Examples:
    python examples/handover_diagram.py                                   # the default 0.8 kg handover
    python examples/handover_diagram.py --set baton_mass=1.8 --out out/heavy
    python examples/handover_diagram.py --scenario gripmpc/systems/scenarios/taker_abort.yaml
    python examples/handover_diagram.py --set replay=false                # no Meshcat at all (no port)
    python examples/handover_diagram.py --meshcat                         # also a live view (opens a port)

Exit status: 0 when the baton was handed over (or, with a taker abort, kept), 1 when it was dropped or not
transferred, 2 on a bad scenario or --set item.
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
