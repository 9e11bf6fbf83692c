"""Benchmark: does one worker's memory or time per run grow over a long campaign? (RSS and time slopes)

Runs ``--runs`` handovers one after another in this one process, as a campaign worker that is never
recycled would: by default the same scenario each time (identical work, so any growth is the process's
own, not the runs'), with ``--spec NAME`` the runs of a campaign spec in order
(``gripmpc.campaigns.engine.run_one``). After each run (and a ``gc.collect()``) it reads the resident
memory now (``/proc/self/statm``, not the peak), the Python objects the garbage collector tracks
(``gc.get_objects()``) and the run's wall and CPU time, and fits straight lines over the runs after the
first ``--warmup``:

    RSS slope       MB per run (x 1000: what a 1000-run campaign in one worker would add)
    object slope    tracked Python objects left behind per run: a leak's count, which the machine's speed
                    does not move
    time slope      CPU s per run per run, as % of the mean run per 1000 runs, with its 95 % interval
                    (least squares, independent runs assumed): the machine's speed drifts over minutes and
                    moves this figure as a growth would, so the object slope is the leak's evidence and the
                    time slope what it costs

Targets: RSS slope <= 0.1 MB/run (under 100 MB over 1000 runs), object slope <= 1 per run, and CPU-time
growth <= 10 % per 1000 runs.
``--check`` exits 1 when one is missed. pydrake 1.51 keeps every diagram with a Python system alive; with
``--release`` each run's diagram is let go by :func:`gripmpc.systems.lifetime.release_diagram` (what is then
left is kept by the systems whose output-port callbacks still hold them: see that module).

    python benchmarks/bench_soak.py --runs 1000            # the campaign-length soak (about 30 min)
    python benchmarks/bench_soak.py --runs 40              # a quick check
    python benchmarks/bench_soak.py --runs 40 --release    # each run's diagram released after it
    python benchmarks/bench_soak.py --runs 200 --spec population --json out/soak.json
"""

import gc
import os
import sys
import time
from pathlib import Path

import numpy as np
from machine import BenchRun, bench_parser, machine_line  # benchmarks/machine.py, beside this script
from targets import (
    MAX_OBJECT_SLOPE_PER_RUN,
    MAX_RSS_SLOPE_MB_PER_RUN,
    MAX_TIME_GROWTH_PERCENT_PER_1000,
    Target,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing


def resident_mb() -> float:
    """Resident memory of this process now [MB] (Linux ``/proc/self/statm``)."""
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def slope(y: np.ndarray) -> float:
    """Least-squares slope of ``y`` against its index (per run)."""
    x = np.arange(len(y), dtype=float)
    return float(np.polyfit(x, y, 1)[0]) if len(y) > 1 else float("nan")


def slope_half_width(y: np.ndarray) -> float:
    """Half-width of the 95 % interval of :func:`slope` (normal approximation, independent samples)."""
    y = np.asarray(y, dtype=float)
    if len(y) < 3:
        return float("nan")
    x = np.arange(len(y), dtype=float)
    residual = y - np.polyval(np.polyfit(x, y, 1), x)
    variance = float(residual @ residual) / (len(y) - 2)
    return 1.96 * float(np.sqrt(variance / float(((x - x.mean()) ** 2).sum())))


def make_runner(spec_name: str | None, scenario_overrides: list[str], release: bool):
    """A function of the run index that simulates one handover and returns its outcome."""
    if spec_name is not None:
        from gripmpc.campaigns.engine import run_one
        from gripmpc.campaigns.spec import load_spec

        spec = load_spec(spec_name)

        def run(index: int) -> str:
            record = run_one(spec, index)
            if record["error"]:
                raise RuntimeError(f"run {index} failed:\n{record['error']}")
            return str(record["outcome"])

        return run
    from gripmpc.sim.run import simulate
    from gripmpc.sim.scenario import load_scenario

    scenario = load_scenario(overrides=["output.replay=false", *scenario_overrides])

    from gripmpc.systems.lifetime import release_diagram

    def run(index: int) -> str:
        result = simulate(scenario, tick_timing=False)
        outcome, diagram = str(result.verdict.outcome), result.handles.diagram
        del result  # the handles go first: nothing will use the diagram again
        if release:
            release_diagram(diagram)
        return outcome

    return run


def main(argv: list[str] | None = None) -> int:
    parser = bench_parser(__doc__)
    parser.add_argument("--runs", type=int, default=200, help="runs in this one process (default 200)")
    parser.add_argument("--warmup", type=int, default=5, help="first runs left out of the fits (default 5)")
    parser.add_argument("--spec", help="a campaign spec's runs in order (default: one scenario repeated)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    parser.add_argument(
        "--release", action="store_true", help="release each run's diagram (release_diagram) after the run"
    )
    parser.add_argument("--every", type=int, default=10, help="print a row every this many runs (default 10)")
    args = parser.parse_args(argv)
    if args.runs <= args.warmup + 1:
        parser.error(f"--runs must exceed --warmup + 1 ({args.warmup + 1}) to fit a slope")
    if args.release and args.spec:
        parser.error("--release: only with one scenario repeated (a spec's runs build their diagrams inside)")

    bench = BenchRun(args, argv, threads=1)
    run = make_runner(args.spec, args.set, args.release)
    rss, objects, wall, cpu, outcomes = [], [], [], [], {}
    print(f"{'run':>6}{'RSS MB':>9}{'objects':>9}{'wall s':>9}{'CPU s':>8}  outcome")
    for index in range(args.runs):
        t0, c0 = time.perf_counter(), time.process_time()
        outcome = run(index)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        gc.collect()
        rss.append(resident_mb())
        objects.append(len(gc.get_objects()))
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
        if index % args.every == 0 or index == args.runs - 1:
            print(
                f"{index:>6}{rss[-1]:9.1f}{objects[-1]:9d}{wall[-1]:9.2f}{cpu[-1]:8.2f}  {outcome}",
                flush=True,
            )
    fitted = slice(args.warmup, None)
    rss_slope = slope(np.asarray(rss[fitted]))
    object_slope = slope(np.asarray(objects[fitted], dtype=float))
    cpu_fit = np.asarray(cpu[fitted])
    growth = slope(cpu_fit) * 1000 / float(cpu_fit.mean()) * 100
    growth_95 = slope_half_width(cpu_fit) * 1000 / float(cpu_fit.mean()) * 100
    footer = machine_line(threads=1)
    print(footer)
    print(
        f"RSS {rss[args.warmup]:.1f} MB after run {args.warmup}, {rss[-1]:.1f} MB after run {args.runs - 1}: "
        f"slope {rss_slope * 1e3:.1f} kB/run ({rss_slope * 1000:.1f} MB per 1000 runs)"
    )
    print(
        f"tracked Python objects {objects[args.warmup]} after run {args.warmup}, {objects[-1]} after run "
        f"{args.runs - 1}: slope {object_slope:+.2f} per run"
    )
    print(
        f"CPU time per run {cpu_fit.mean():.3f} s mean, slope {slope(cpu_fit) * 1e3:.3f} ms/run "
        f"({growth:+.1f} ± {growth_95:.1f} % per 1000 runs, 95 %); wall {np.mean(wall[fitted]):.3f} s mean; "
        f"outcomes {outcomes}"
    )
    targets = [
        Target("RSS slope", rss_slope, "<=", MAX_RSS_SLOPE_MB_PER_RUN, "MB/run"),
        Target("tracked Python objects slope", object_slope, "<=", MAX_OBJECT_SLOPE_PER_RUN, "per run"),
        Target("CPU time growth", growth, "<=", MAX_TIME_GROWTH_PERCENT_PER_1000, "% per 1000 runs"),
    ]
    result = {
        "machine_after": footer,
        "runs": args.runs,
        "warmup": args.warmup,
        "spec": args.spec,
        "scenario_overrides": args.set,
        "release": args.release,
        "rss_mb": rss,
        "wall_s": wall,
        "cpu_s": cpu,
        "rss_slope_mb_per_run": rss_slope,
        "objects": objects,
        "object_slope_per_run": object_slope,
        "cpu_growth_percent_per_1000_runs": growth,
        "cpu_growth_95_half_width": growth_95,
        "cpu_s_per_run_mean": float(cpu_fit.mean()),
        "outcomes": outcomes,
    }
    return bench.finish(result, targets)


if __name__ == "__main__":
    raise SystemExit(main())
