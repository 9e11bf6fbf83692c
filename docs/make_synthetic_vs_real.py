"""Make docs/synthetic_vs_real.png: synthetic handovers beside the real Handovers@RPL sample.

    python docs/make_synthetic_vs_real.py [--out docs/synthetic_vs_real.png] [--seed 0] [--n 6]

Generates a small synthetic data set (setting 1, 0.8 kg, like the sample) in a temporary folder, reads it back
through the same loader as the real sample (tests/fixtures/handovers_rpl_sample/handover_sample) and plots
grip forces and the six raw interaction-wrench channels against t.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a clone without installing

from gripmpc.data import SynthConfig, load_handovers, write_synthetic  # noqa: E402
from gripmpc.data.plots import plot_synthetic_vs_real  # noqa: E402

SAMPLE = ROOT / "tests" / "fixtures" / "handovers_rpl_sample" / "handover_sample"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "synthetic_vs_real.png")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n", type=int, default=6, help="synthetic handovers to draw")
    parser.add_argument("--tared", action="store_true", help="plot the tared wrench")
    args = parser.parse_args()
    real = load_handovers(SAMPLE).handovers
    with tempfile.TemporaryDirectory() as tmp:
        write_synthetic(
            tmp, SynthConfig(pairs=args.n, per_set=1, settings=(1,), seed=args.seed), progress=False
        )
        synth = load_handovers(tmp, settings=(1,), directions="forward").handovers
    # One handover per pair: different participants' styles.
    picked = {}
    for h in synth:
        picked.setdefault(h.pair, h)
    path = plot_synthetic_vs_real(real, list(picked.values())[: args.n], args.out, tared=args.tared)
    print(path)


if __name__ == "__main__":
    main()
