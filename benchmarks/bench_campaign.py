"""Benchmark: campaign throughput at 1 and 2 local worker processes, and the workers' memory.

Runs the shipped ``population`` spec (3 s human-taker handovers, the default giver) ``--runs`` times with 1
worker and again with 2, through the campaign engine (``gripmpc.campaigns.engine.iterate_runs``), and prints
for each: wall time including worker start-up, the steady rate (runs after the first ``workers`` ones, which
carry the start-up, over the time they took), and the workers' peak resident memory per run. Then the targets:
    >= 2 runs/s with 2 workers (steady), and a speed-up of >= 1.7x from 1 to 2 workers;
    every worker's peak RSS < 1.5 GB (workers are recycled every ``--recycle`` runs).

    python benchmarks/bench_campaign.py [--runs 20] [--recycle 50] [--check] [--json OUT]
"""

import argparse
import json
import time
from pathlib import Path

from machine import machine_line  # noqa: E402  (benchmarks/machine.py, beside this script)
from targets import Target, add_check_option, check_targets  # noqa: E402

RUNS_PER_S_2_WORKERS = 2.0  # steady campaign rate with 2 workers [runs/s], 3 s handovers
SPEEDUP_1_TO_2 = 1.7  # steady rate with 2 workers / with 1
WORKER_RSS_MB = 1536.0  # peak resident memory of any worker process [MB]


def measure(spec, runs: int, workers: int, recycle: int) -> dict:
    from gripmpc.campaigns.engine import iterate_runs

    start = time.perf_counter()
    stamps, records = [], []
    for record in iterate_runs(spec, range(runs), workers=workers, recycle=recycle):
        stamps.append(time.perf_counter() - start)
        records.append(record)
    errors = [r for r in records if r["error"]]
    if errors:
        raise RuntimeError(f"run {errors[0]['index']} failed:\n{errors[0]['error']}")
    steady = (runs - workers) / (stamps[-1] - stamps[workers - 1]) if runs > workers else float("nan")
    rss = [r["metrics"]["worker_peak_rss_mb"] for r in sorted(records, key=lambda r: r["index"])]
    by_worker: dict[int, list[float]] = {}
    for r in records:
        by_worker.setdefault(r["metrics"]["worker_pid"], []).append(r["metrics"]["worker_peak_rss_mb"])
    return {
        "workers": workers,
        "runs": runs,
        "wall_s": stamps[-1],
        "runs_per_s_wall": runs / stamps[-1],
        "runs_per_s_steady": steady,
        # CPU time of the simulations alone, mean per run [s]: the load other processes put on the machine
        # does not enter it (2 / this = the rate 2 free cores would give, start-up and builds aside)
        "cpu_s_per_run": sum(r["metrics"]["cpu_time_s"] for r in records) / runs,
        "worker_processes": len(by_worker),
        "peak_rss_mb_max": max(rss),
        "peak_rss_mb_first_last": {str(pid): [v[0], v[-1], len(v)] for pid, v in by_worker.items()},
        "outcomes": {
            o: sum(r["outcome"] == o for r in records) for o in sorted({r["outcome"] for r in records})
        },
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--runs", type=int, default=20, help="runs per worker count (default 20)")
    parser.add_argument("--recycle", type=int, default=50, help="runs per worker process (default 50)")
    parser.add_argument("--json", type=Path, metavar="OUT", help="also write the results as JSON to OUT")
    add_check_option(parser)
    args = parser.parse_args(argv)

    from gripmpc.campaigns.spec import load_spec

    spec = load_spec("population")
    print(machine_line(threads=1))
    print(
        f"{'workers':>7}{'runs':>6}{'wall s':>9}{'runs/s wall':>13}{'runs/s steady':>15}{'sim CPU s/run':>15}"
        f"{'peak RSS MB':>13}"
    )
    rows = []
    for workers in (1, 2):
        row = measure(spec, args.runs, workers, args.recycle)
        rows.append(row)
        print(
            f"{workers:>7}{row['runs']:>6}{row['wall_s']:>9.1f}{row['runs_per_s_wall']:>13.2f}"
            f"{row['runs_per_s_steady']:>15.2f}{row['cpu_s_per_run']:>15.2f}{row['peak_rss_mb_max']:>13.0f}"
        )
        for pid, (first, last, n) in row["peak_rss_mb_first_last"].items():
            print(
                f"    worker {pid}: {n} runs, peak RSS {first:.0f} MB after its first run, "
                f"{last:.0f} MB after its last"
            )
    one, two = rows
    targets = [
        Target("runs/s with 2 workers (3 s handovers)", two["runs_per_s_steady"], ">=", RUNS_PER_S_2_WORKERS),
        Target(
            "speed-up 1 -> 2 workers",
            two["runs_per_s_steady"] / one["runs_per_s_steady"],
            ">=",
            SPEEDUP_1_TO_2,
        ),
        Target("worker peak RSS", max(r["peak_rss_mb_max"] for r in rows), "<", WORKER_RSS_MB, "MB"),
    ]
    status = check_targets(targets, check=args.check)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps(
                {"machine": machine_line(threads=1), "rows": rows, "targets": [t.as_dict() for t in targets]},
                indent=2,
            )
        )
    return status


if __name__ == "__main__":
    raise SystemExit(main())
