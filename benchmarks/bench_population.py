"""Benchmark: release policies on one sampled population of human takers (``gripmpc benchmark population``).

Runs ``gripmpc benchmark population --runs N --policies P,... --out DIR --workers W`` (every policy on the
same draws of the shipped ``population`` spec, through the scenario's MPC) as a process of its own and reads
its benchmark.json: per policy the outcomes, the runs not as expected (Wilson 95 %) and the medians; per other
policy the paired differences against the default policy in the same runs (median, bootstrap 95 %).

Targets (benchmarks/targets.py): every policy but ``hold`` ends every run as expected; ``hold`` never lets
go (none of its runs ends as expected). ``--check`` exits 1 when one is missed. ``--plot PNG`` copies the
benchmark's figure.

    python benchmarks/bench_population.py [--runs 200] [--policies lstm,threshold,...] [--workers 2]
        [--out DIR] [--plot PNG] [--check] [--json OUT]
"""

import json
import shutil
import tempfile
from pathlib import Path

from bench_robustness import run_campaign_command  # benchmarks/bench_robustness.py, beside this script
from machine import REPO, BenchRun, bench_parser
from targets import Target

POLICIES = "lstm,lstm_frozen,constant_forecast,threshold,loadshare,hold"
"""The policies the docs compare (default of ``--policies``)."""


def main(argv: list[str] | None = None) -> int:
    parser = bench_parser(__doc__)
    parser.add_argument("--runs", type=int, default=200, help="runs per policy (default 200)")
    parser.add_argument("--policies", default=POLICIES, help=f"comma-separated (default {POLICIES})")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--out", type=Path, help="the benchmark's folder (default: a temporary one)")
    parser.add_argument("--plot", type=Path, metavar="PNG", help="also copy the benchmark's figure to PNG")
    args = parser.parse_args(argv)
    run = BenchRun(args, argv)
    with tempfile.TemporaryDirectory(prefix="bench_population_") as tmp:
        out = args.out or Path(tmp)
        argv_ = ["benchmark", "population", "--runs", str(args.runs), "--policies", args.policies]
        command = run_campaign_command([*argv_, "--workers", str(args.workers)], out)
        result = json.loads((out / "benchmark.json").read_text())
        print((out / "benchmark.md").read_text())
        if args.plot:
            args.plot.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(out / "benchmark.png", args.plot)
            print(f"wrote {args.plot}")
    print(f"ran: {command}")
    spec = str(result["spec"]).removeprefix("spec ")  # the path from the repository root, not this machine's
    result["spec"] = spec.removeprefix(f"{REPO}/")
    policies = result["policies"]
    targets = []
    for name, summary in policies.items():
        if name == "hold":
            expected = summary["runs"] - summary["failures"]
            targets.append(Target("hold: runs as expected", expected, "<=", 0, f"of {summary['runs']}"))
        else:
            targets.append(
                Target(f"{name}: runs not as expected", summary["failures"], "<=", 0, f"of {summary['runs']}")
            )
    return run.finish({"benchmark_command": command, **result}, targets)


if __name__ == "__main__":
    raise SystemExit(main())
