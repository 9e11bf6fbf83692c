"""Benchmark: does the default plant step (1 ms) give the same answers as a finer reference (0.5 ms)?

Runs every shipped scenario and ``--samples`` randomly drawn ones (seeded) twice: at the default plant
step and at ``--reference-step``, and compares what the verdict depends on
(``--set plant_config.time_step=...`` compares another step). A pair agrees when
    the outcome is the same;
    max_slip_mm differs by at most 0.3 mm;
    release_duration_ms differs by at most 25 ms (or is None in both);
    neither run has a negative true no-slip margin while the giver must hold (before release starts; from
        then on the giver yields on purpose: to the taker's pull or lift, and it lets go once the taker
        carries the baton, so the margin then counts the force it lets slide).
Prints one row per scenario and the targets; ``--check`` exits 1 if any pair disagrees.

``--workers N`` simulates N pairs at once in worker processes (the figures are the same: nothing here is
timed).

    python benchmarks/bench_fidelity.py [--samples 20] [--seed 0] [--only default,heavy_baton] [--workers 2]
        [--check] [--json OUT]
"""

import sys

import numpy as np
from machine import BenchRun, bench_parser, parallel_map  # benchmarks/machine.py, beside this script
from targets import RELEASE_TOL_MS, SLIP_TOL_MM, Target

REFERENCE_STEP = 5e-4  # [s] the reference plant step, half the default


def sampled_overrides(rng: np.random.Generator) -> list[str]:
    """One randomly drawn scenario as ``--set`` items: object, friction, sensor and the human taker's
    style. Each lasts 4 s (as in the robustness campaign), so a heavy baton and a slow taker end at rest."""
    return [
        "simulation_duration=4.0",
        f"baton.mass={rng.uniform(0.5, 1.8):.3f}",
        f"baton.mu={rng.uniform(0.35, 0.8):.3f}",
        f"sensor.noise_std={rng.uniform(0.0, 0.2):.3f}",
        f"sensor.bias={rng.uniform(-0.5, 0.5):.3f}",
        f"random_seed={int(rng.integers(0, 10_000))}",
        f"taker.human.stiffness={np.exp(rng.uniform(np.log(300.0), np.log(2000.0))):.0f}",
        f"taker.human.reach_duration={rng.uniform(0.35, 0.75):.3f}",
        f"taker.human.rise_time={rng.uniform(0.3, 0.6):.3f}",
    ]


def compare(a: dict, b: dict) -> dict:
    """Agreement of two runs' metrics (see the module docstring)."""
    slip = abs((a["max_slip_mm"] or 0.0) - (b["max_slip_mm"] or 0.0))
    ra, rb = a["release_duration_ms"], b["release_duration_ms"]
    release = 0.0 if ra is None and rb is None else (abs(ra - rb) if None not in (ra, rb) else np.inf)
    release = round(release, 6)  # [ms] both are whole log periods: 3 of 1/120 s is 25 ms, not 25.0000001

    def margin_ok(m: dict) -> bool:
        margin = m["min_no_slip_margin_before_release_n"]
        return margin is None or margin >= 0

    agree = {
        "outcome": a["outcome"] == b["outcome"],
        "slip": slip <= SLIP_TOL_MM,
        "release": release <= RELEASE_TOL_MS,
        "margin": margin_ok(a) and margin_ok(b),
    }
    return {"slip_diff_mm": slip, "release_diff_ms": release, "agree": agree, "all": all(agree.values())}


def run_pair(case: tuple) -> dict:
    """One row: the case ``(label, shipped name or None, overrides, overrides for all, reference step)``
    simulated at the default step and at the reference step, and compared."""
    from gripmpc.sim.run import simulate
    from gripmpc.sim.scenario import load_scenario

    label, name, overrides, common, reference_step = case
    base = ["output.replay=false", *overrides, *common]
    runs = []
    for step in (None, reference_step):
        extra = [] if step is None else [f"plant_config.time_step={step}"]
        scenario = load_scenario(name, overrides=base + extra)
        result = simulate(scenario, tick_timing=False)
        runs.append(result.metrics)
        del result
    a, b = runs
    return {"scenario": label, "overrides": overrides, "default": a, "reference": b, **compare(a, b)}


def main(argv: list[str] | None = None) -> int:
    parser = bench_parser(__doc__)
    parser.add_argument("--samples", type=int, default=20, help="randomly drawn scenarios (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the drawn scenarios (default 0)")
    parser.add_argument("--only", help="comma-separated shipped scenario names (default: all) ")
    parser.add_argument("--reference-step", type=float, default=REFERENCE_STEP, help="reference step [s]")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override for all runs"
    )
    parser.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    args = parser.parse_args(argv)

    from gripmpc.sim.scenario import SCENARIOS

    names = args.only.split(",") if args.only else sorted(p.stem for p in SCENARIOS.glob("*.yaml"))
    rng = np.random.default_rng(args.seed)
    cases = [(name, name, []) for name in names]
    cases += [(f"sample_{i:02d}", None, sampled_overrides(rng)) for i in range(args.samples)]
    run = BenchRun(args, argv, threads=1)
    header = (
        f"{'scenario':<22}{'outcome (step / ref)':<26}{'slip mm':>16}{'release ms':>16}"
        f"{'hold margin N':>16}{'agree':>7}"
    )
    print(header)
    rows = []
    jobs = [(label, name, overrides, args.set, args.reference_step) for label, name, overrides in cases]
    for row in parallel_map(run_pair, jobs, args.workers):
        rows.append(row)
        a, b = row["default"], row["reference"]
        print(
            f"{row['scenario']:<22}{a['outcome'] + ' / ' + b['outcome']:<26}"
            f"{_pair(a['max_slip_mm'], b['max_slip_mm'], '.2f'):>16}"
            f"{_pair(a['release_duration_ms'], b['release_duration_ms'], '.0f'):>16}"
            f"{_pair(a['min_no_slip_margin_before_release_n'], b['min_no_slip_margin_before_release_n'], '.2f'):>16}"  # noqa: E501
            f"{'yes' if row['all'] else 'NO':>7}",
            flush=True,
        )
    disagree = [r["scenario"] for r in rows if not r["all"]]
    targets = [
        Target("pairs that agree", len(rows) - len(disagree), ">=", len(rows), f"of {len(rows)}"),
        Target("largest slip difference", max(r["slip_diff_mm"] for r in rows), "<=", SLIP_TOL_MM, "mm"),
        Target(
            "largest release-duration difference",
            max(r["release_diff_ms"] for r in rows),
            "<=",
            RELEASE_TOL_MS,
            "ms",
        ),
    ]
    if disagree:
        print(f"disagree: {', '.join(disagree)}")
    figures = {
        "reference_step_s": args.reference_step,
        "samples": args.samples,
        "seed": args.seed,
        "rows": rows,
    }
    return run.finish(figures, targets)


def _pair(a, b, fmt: str) -> str:
    def one(x):
        return "—" if x is None else format(x, fmt)

    return f"{one(a)} / {one(b)}"


if __name__ == "__main__":
    sys.exit(main())
