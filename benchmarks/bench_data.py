"""Wall time of writing the README's synthetic data set and of reading it back.

Usage:
    python benchmarks/bench_data.py [--out DIR] [--pairs 13] [--per-set 10] [--settings 1,2] [--seed 0]
                                    [--runs 1] [--json OUT] [--check]

Rows (seconds per run, median and min over --runs, after an untimed warm-up on a one-pair set):
    write_synthetic            ``gripmpc data synth OUT --quiet`` (13 pairs x 2 settings x 2 sets
                               x 2 directions x 10 = 1040 handovers of 4 CSV files each, extracted folders)
    load_handovers (all)       reading every written handover back (``settings=(1, 2)``)
    data info (setting 1)      what ``gripmpc data info OUT`` does: ``load_handovers`` with its defaults
                               (setting 1: 520 handovers) and the summary
Every run checks the counts (written = read = pairs x settings x 4 x per-set, none skipped) so a broken
reader cannot look fast. Targets below; --check exits 1 when one is missed. Run k writes to DIR/run<k> (a
new folder; without --out, in a temporary folder removed afterwards).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from machine import BenchRun, bench_parser  # noqa: E402  (benchmarks/machine.py, beside this script)
from targets import MAX_INFO_S, MAX_READ_ALL_S, MAX_SYNTH_S, Target  # noqa: E402  (benchmarks/targets.py)

from gripmpc.data import SynthConfig, load_handovers, write_synthetic  # noqa: E402


def _int_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None


def _timed(fn) -> tuple[float, object]:
    start = time.perf_counter()
    value = fn()
    return time.perf_counter() - start, value


def expected_counts(config: SynthConfig) -> dict[str, int]:
    """Handovers each row handles: all written ones, and setting 1's for ``data info``."""
    per_setting = config.pairs * 4 * config.per_set  # 2 sets x 2 directions
    n = per_setting * len(set(config.settings))
    return {
        "write_synthetic": n,
        "load_handovers (all)": n,
        "data info (setting 1)": per_setting * (1 in config.settings),
    }


def run_once(config: SynthConfig, out: Path) -> dict[str, float]:
    """Seconds of each row for one data set written to the new folder ``out``."""
    if out.exists():
        raise ValueError(f"--out: {out} exists; the benchmark writes only to a new folder")
    counts = expected_counts(config)
    expected, n_info = counts["write_synthetic"], counts["data info (setting 1)"]
    t_synth, written = _timed(lambda: write_synthetic(out, config, progress=False))
    t_all, report = _timed(lambda: load_handovers(out, settings=config.settings))
    t_info, summary = _timed(lambda: load_handovers(out).summary())
    got = (written, len(report.handovers), len(report.skipped), summary["handovers"], summary["skipped"])
    if got != (expected, expected, 0, n_info, 0):
        raise RuntimeError(
            f"counts (written, read, skipped, data info read, skipped) {got}, expected "
            f"{(expected, expected, 0, n_info, 0)}"
        )
    return {"write_synthetic": t_synth, "load_handovers (all)": t_all, "data info (setting 1)": t_info}


def main(argv: list[str] | None = None) -> int:
    parser = bench_parser(__doc__)
    parser.add_argument("--out", type=Path, help="where to write the data set (default: a temporary folder)")
    parser.add_argument("--pairs", type=int, default=13, help="participant pairs (default 13)")
    parser.add_argument(
        "--per-set", type=int, default=10, help="handovers per set and direction (default 10)"
    )
    parser.add_argument("--settings", type=_int_list, default=(1, 2), help="settings (default 1,2)")
    parser.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    parser.add_argument("--runs", type=int, default=1, help="timed runs (default 1)")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f"--runs: must be >= 1, got {args.runs}")
    run = BenchRun(args, argv)
    config = SynthConfig(pairs=args.pairs, per_set=args.per_set, settings=args.settings, seed=args.seed)
    counts = expected_counts(config)
    n = counts["write_synthetic"]
    with tempfile.TemporaryDirectory(prefix="bench_data_") as tmp:
        warm = SynthConfig(pairs=1, per_set=1, settings=config.settings, seed=config.seed)
        try:
            run_once(warm, Path(tmp) / "warmup")  # imports, first file-system touches: untimed
            base = args.out or Path(tmp)
            runs = [run_once(config, base / f"run{k}") for k in range(args.runs)]
        except ValueError as e:  # a bad --out or SynthConfig field, named
            parser.error(str(e))
    print(
        f"data: {n} handovers (pairs {config.pairs}, per set {config.per_set}, settings "
        f"{','.join(map(str, config.settings))}, seed {config.seed}), {args.runs} run(s)"
    )
    print(f"{'step':<24}{'handovers':>10}{'median s':>10}{'min s':>8}{'ms/handover':>13}")
    figures = {}
    for name in runs[0]:
        t = np.array([r[name] for r in runs])
        figures[name] = {
            "handovers": counts[name],
            "median_s": float(np.median(t)),
            "min_s": float(t.min()),
            "ms_per_handover": float(np.median(t) / max(counts[name], 1) * 1e3),
        }
        f = figures[name]
        print(
            f"{name:<24}{counts[name]:>10}{f['median_s']:>10.2f}{f['min_s']:>8.2f}{f['ms_per_handover']:>13.2f}"
        )
    targets = [
        Target(
            f"write_synthetic ({n} handovers)", figures["write_synthetic"]["median_s"], "<=", MAX_SYNTH_S, "s"
        ),
        Target(
            f"load_handovers ({n})", figures["load_handovers (all)"]["median_s"], "<=", MAX_READ_ALL_S, "s"
        ),
        Target("data info (setting 1)", figures["data info (setting 1)"]["median_s"], "<=", MAX_INFO_S, "s"),
    ]
    figures = {
        "config": {"pairs": config.pairs, "per_set": config.per_set, "settings": list(config.settings)},
        "runs": args.runs,
        "rows": figures,
    }
    return run.finish(figures, targets)


if __name__ == "__main__":
    raise SystemExit(main())
