"""Benchmark: real-time factor of the nominal 3 s closed-loop handover, and the 120 Hz controller tick.

Runs the default scenario headless (no Meshcat) ``--runs`` times after one warm-up run, and reports the
real-time factor (simulated s per wall s, AdvanceTo only; also per CPU s of this process, which depends
less on other load) and the controller tick (release trigger +
predictor + MPC controller updates, replayed on each run's logged inputs) median and p99.
Targets (the project's real-time requirements): real-time factor >= 5 on the 2-core machine, tick p99 <=
1 ms. ``--check`` exits 1 when one is missed.

    python benchmarks/bench_handover.py [--runs 3] [--set key=value ...] [--json OUT] [--check]
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from machine import machine_line  # noqa: E402  (benchmarks/machine.py, beside this script)
from targets import Target, add_check_option, check_targets  # noqa: E402  (benchmarks/targets.py)

# The project's real-time requirements, on the 2-core development machine:
MIN_REAL_TIME_FACTOR = 5.0  # the nominal 3 s handover simulates at >= 5x real time (campaigns of many runs)
MAX_TICK_P99_US = 1000.0  # the 120 Hz controller tick (trigger + predictor + MPC) p99 <= 1 ms of its 8.3 ms


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--runs", type=int, default=3, help="timed runs after one warm-up run (default 3)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    parser.add_argument("--json", type=Path, metavar="OUT", help="also write the results as JSON to OUT")
    add_check_option(parser)
    args = parser.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from gripmpc.systems.run import simulate
    from gripmpc.systems.scenario import load_scenario

    scenario = load_scenario(overrides=["replay=false", *args.set])
    print(machine_line())
    simulate(scenario, tick_timing=False)  # warm-up (imports, first solves)
    rows = []
    for _ in range(args.runs):
        result = simulate(scenario, tick_timing=True)
        m = result.metrics
        rows.append(
            {
                "real_time_factor": m["real_time_factor"],
                "real_time_factor_cpu": m["real_time_factor_cpu"],
                "wall_time_s": m["wall_time_s"],
                "tick_median_us": m["controller_tick_us"]["median"],
                "tick_p99_us": m["controller_tick_us"]["p99"],
                "transferred": m["transferred"],
                "dropped": m["dropped"],
            }
        )
    print(
        f"{'run':<5}{'sim s':>7}{'wall s':>9}{'RTF':>7}{'RTF cpu':>9}{'tick median µs':>16}"
        f"{'tick p99 µs':>13}{'transferred':>13}"
    )
    for i, r in enumerate(rows):
        print(
            f"{i:<5}{scenario.duration:7.2f}{r['wall_time_s']:9.3f}{r['real_time_factor']:7.2f}"
            f"{r['real_time_factor_cpu']:9.2f}{r['tick_median_us']:16.0f}{r['tick_p99_us']:13.0f}{r['transferred']!s:>13}"
        )
    summary = {
        "machine": machine_line(),
        "scenario_overrides": args.set,
        "sim_time_s": scenario.duration,
        "real_time_factor_median": float(np.median([r["real_time_factor"] for r in rows])),
        "real_time_factor_cpu_median": float(np.median([r["real_time_factor_cpu"] for r in rows])),
        "tick_median_us": float(np.median([r["tick_median_us"] for r in rows])),
        "tick_p99_us": float(np.median([r["tick_p99_us"] for r in rows])),
        "runs": rows,
    }
    print(
        f"median RTF {summary['real_time_factor_median']:.2f} (per CPU second "
        f"{summary['real_time_factor_cpu_median']:.2f}); tick median {summary['tick_median_us']:.0f} µs"
    )
    targets = [
        Target(
            "real-time factor (median of runs)",
            summary["real_time_factor_median"],
            ">=",
            MIN_REAL_TIME_FACTOR,
            "x real time",
        ),
        Target("controller tick p99 (median of runs)", summary["tick_p99_us"], "<=", MAX_TICK_P99_US, "µs"),
    ]
    status = check_targets(targets, check=args.check)
    summary["targets"] = [t.as_dict() for t in targets]
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2))
    return status


if __name__ == "__main__":
    sys.exit(main())
