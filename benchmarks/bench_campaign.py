"""Benchmark: campaign throughput at 1 and 2 local worker processes, against what the plant alone allows.

Runs the shipped ``population`` spec (3 s human-taker handovers, the default giver) ``--runs`` times with 1
worker and again with 2, through the campaign engine (``gripmpc.campaigns.engine.iterate_runs``), and prints
for each: wall time including worker start-up, the rate on the run loop (runs after the first ``workers``
ones, which carry the start-up, over the time they took), the fixed start (the wall time that the run loop's
rate does not explain: worker start, imports, first builds) and the workers' peak resident memory. Before
them it times the plant alone (``bench_handover.plant_alone``: the same plant and step, C++ constant inputs)
on the spec's first runs, in this process: the runs/s a worker would reach if the Python systems and the
framework cost nothing.

Targets (benchmarks/targets.py), ratios measured in this run:
    one worker's runs/s on the run loop >= 0.8x the runs/s the plant alone allows;
    runs/s on the run loop with 2 workers >= 1.8x with 1;
    fixed start <= 3 s (the larger of the two);
    every worker's peak RSS < 1.5 GB (workers are recycled every ``--recycle`` runs).

    python benchmarks/bench_campaign.py [--runs 20] [--recycle 50] [--plant-runs 5] [--check] [--json OUT]
"""

import time

import numpy as np
from bench_handover import plant_alone  # benchmarks/bench_handover.py, beside this script
from machine import BenchRun, bench_parser
from targets import MAX_FIXED_START_S, MAX_WORKER_RSS_MB, MIN_SPEEDUP_1_TO_2, MIN_WORKER_TO_PLANT, Target


def loop_rate(stamps: list[float], workers: int) -> tuple[float, float]:
    """(runs/s on the run loop, fixed start [s]) of a campaign whose runs finished at ``stamps`` [s] after it
    started, in order: the rate of the runs after the first ``workers`` (which carry the start-up), and the
    wall time that rate does not explain (``stamps[-1] - runs / rate``). NaN for both if there are no such
    runs."""
    runs = len(stamps)
    if runs <= workers or stamps[-1] <= stamps[workers - 1]:
        return float("nan"), float("nan")
    rate = (runs - workers) / (stamps[-1] - stamps[workers - 1])
    return rate, stamps[-1] - runs / rate


def measure(spec, runs: int, workers: int, recycle: int) -> dict:
    """The spec's first ``runs`` runs with ``workers`` processes: rates, fixed start, memory, outcomes."""
    from gripmpc.campaigns.engine import iterate_runs

    start = time.perf_counter()
    stamps, records = [], []
    for record in iterate_runs(spec, range(runs), workers=workers, recycle=recycle):
        stamps.append(time.perf_counter() - start)
        records.append(record)
    errors = [r for r in records if r["error"]]
    if errors:
        raise RuntimeError(f"run {errors[0]['index']} failed:\n{errors[0]['error']}")
    steady, fixed_start = loop_rate(stamps, workers)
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
        "fixed_start_s": fixed_start,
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


def plant_rate(spec, runs: int) -> dict:
    """Wall time of the plant alone for the spec's first ``runs`` runs, and the runs/s it allows."""
    import dataclasses as dc

    walls = []
    for index in range(runs):
        scenario = spec.scenario_for(index)
        scenario = dc.replace(scenario, output=dc.replace(scenario.output, replay=False))
        walls.append(plant_alone(scenario)[0])
    return {"runs": runs, "wall_s": walls, "runs_per_s": 1.0 / float(np.mean(walls))}


def main(argv: list[str] | None = None) -> int:
    parser = bench_parser(__doc__)
    parser.add_argument("--runs", type=int, default=20, help="runs per worker count (default 20)")
    parser.add_argument("--recycle", type=int, default=50, help="runs per worker process (default 50)")
    parser.add_argument(
        "--plant-runs", type=int, default=5, help="the spec's runs timed as the plant alone (default 5)"
    )
    args = parser.parse_args(argv)
    if args.runs < 3:
        parser.error(f"--runs: must be >= 3 (two workers' first runs carry the start-up), got {args.runs}")

    from gripmpc.campaigns.spec import load_spec

    spec = load_spec("population")
    run = BenchRun(args, argv, threads=1)
    plant_alone(spec.scenario_for(0))  # the first build's imports, untimed
    plant = plant_rate(spec, args.plant_runs)
    print(
        f"plant alone, the spec's first {plant['runs']} runs: {np.mean(plant['wall_s']):.3f} s per run, "
        f"{plant['runs_per_s']:.2f} runs/s allowed"
    )
    print(
        f"{'workers':>7}{'runs':>6}{'wall s':>9}{'runs/s wall':>13}{'runs/s loop':>13}{'fixed start s':>15}"
        f"{'sim CPU s/run':>15}{'peak RSS MB':>13}"
    )
    rows = []
    for workers in (1, 2):
        row = measure(spec, args.runs, workers, args.recycle)
        rows.append(row)
        print(
            f"{workers:>7}{row['runs']:>6}{row['wall_s']:>9.1f}{row['runs_per_s_wall']:>13.2f}"
            f"{row['runs_per_s_steady']:>13.2f}{row['fixed_start_s']:>15.1f}{row['cpu_s_per_run']:>15.2f}"
            f"{row['peak_rss_mb_max']:>13.0f}",
            flush=True,
        )
        for pid, (first, last, n) in row["peak_rss_mb_first_last"].items():
            print(
                f"    worker {pid}: {n} runs, peak RSS {first:.0f} MB after its first run, "
                f"{last:.0f} MB after its last"
            )
    one, two = rows
    ratios = {
        "worker_to_plant_alone": one["runs_per_s_steady"] / plant["runs_per_s"],
        "speedup_1_to_2_loop": two["runs_per_s_steady"] / one["runs_per_s_steady"],
        "speedup_1_to_2_wall": two["runs_per_s_wall"] / one["runs_per_s_wall"],
    }
    print(
        f"one worker / plant alone: {ratios['worker_to_plant_alone']:.2f} "
        f"({one['runs_per_s_steady']:.2f} of {plant['runs_per_s']:.2f} runs/s); 2 workers / 1: "
        f"{ratios['speedup_1_to_2_loop']:.2f} on the run loop, {ratios['speedup_1_to_2_wall']:.2f} end to end"
    )
    targets = [
        Target(
            "one worker / plant alone (runs/s)", ratios["worker_to_plant_alone"], ">=", MIN_WORKER_TO_PLANT
        ),
        Target(
            "2 workers / 1 worker on the run loop", ratios["speedup_1_to_2_loop"], ">=", MIN_SPEEDUP_1_TO_2
        ),
        Target("fixed start", max(r["fixed_start_s"] for r in rows), "<=", MAX_FIXED_START_S, "s"),
        Target("worker peak RSS", max(r["peak_rss_mb_max"] for r in rows), "<", MAX_WORKER_RSS_MB, "MB"),
    ]
    return run.finish({"spec": "population", "plant_alone": plant, "rows": rows, **ratios}, targets)


if __name__ == "__main__":
    raise SystemExit(main())
