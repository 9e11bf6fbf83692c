"""Benchmark: every release policy in every shipped scenario, with the human taker, judged by the plant.

For each policy (``lstm``, ``threshold``, ``loadshare``, ``ramp``, ``hold``) and each shipped scenario it runs
the handover through the grip MPC (and, with ``--direct``, also with the reference sent straight to the
actuator) at the default plant step and, with ``--reference-step``, at a finer step too, and prints outcome,
slip in the giver's fingers, transfer time, the taker's pull peak and the baton's jerk peak. Then the
discrimination targets, judged against the default policy (``lstm`` through the MPC) at the default step:
    the default policy ends every shipped scenario in its expected outcome where the taker does not abort
        (and in ``kept`` where it aborts for good);
    ``threshold`` gives at least 3x the default policy's baton jerk peak, or a sunk/dropped outcome, in every
        scenario (reported for each controller);
    ``hold`` gives at least 3x the default policy's taker pull peak, or a stuck/yanked outcome, in every
        scenario where the taker does not abort.

``--policies`` runs a subset (lstm, threshold and hold among them, for the targets); ``--workers N`` simulates
N runs at once in worker processes (the figures are the same: nothing is timed).

    python benchmarks/bench_policies.py [--only default,heavy_baton] [--policies lstm,threshold,hold]
        [--direct] [--reference-step 0.001] [--workers 2] [--check] [--json OUT]
"""

import sys

from machine import BenchRun, bench_parser, parallel_map  # benchmarks/machine.py, beside this script
from targets import JERK_RATIO, PULL_RATIO, Target

POLICIES = ("lstm", "lstm_frozen", "threshold", "loadshare", "ramp", "hold")
METRICS = (
    "outcome",
    "expected_outcome",
    "max_slip_mm",
    "transfer_time_ms",
    "taker_pull_peak_n",
    "baton_jerk_peak",
    "release_duration_ms",
    "min_no_slip_margin_before_release_n",
    "reason",
)
"""The metrics of each run that a row keeps."""


def run_row(case: tuple) -> dict:
    """One run: the case ``(shipped scenario, policy, controller, plant step or None)`` simulated."""
    from gripmpc.sim.run import simulate
    from gripmpc.sim.scenario import load_scenario

    name, policy, controller, step = case
    overrides = [
        "output.replay=false",
        f"controller.release_policy={policy}",
        f"controller.grip_controller={controller}",
    ]
    if step is not None:
        overrides.append(f"plant_config.time_step={step}")
    result = simulate(load_scenario(name, overrides=overrides), tick_timing=False)
    m = result.metrics
    del result
    return {
        "scenario": name,
        "policy": policy,
        "controller": controller,
        "plant_time_step": m["plant_time_step"],
        "aborts_for_good": m["expected_outcome"] == "kept",
        **{k: m[k] for k in METRICS},
    }


def main(argv: list[str] | None = None) -> int:
    parser = bench_parser(__doc__)
    parser.add_argument("--only", help="comma-separated shipped scenario names (default: all)")
    parser.add_argument("--direct", action="store_true", help="also run every policy with controller=direct")
    parser.add_argument("--reference-step", type=float, help="also run at this plant step [s], e.g. 0.001")
    parser.add_argument(
        "--policies", default=",".join(POLICIES), help=f"comma-separated (default {','.join(POLICIES)})"
    )
    parser.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    args = parser.parse_args(argv)
    policies = args.policies.split(",")
    unknown = [p for p in policies if p not in POLICIES]
    if unknown or not {"lstm", "threshold", "hold"} <= set(policies):
        parser.error(
            f"--policies: expected some of {POLICIES}, lstm, threshold and hold among them; got {policies}"
        )

    from gripmpc.sim.scenario import SCENARIOS

    names = args.only.split(",") if args.only else sorted(p.stem for p in SCENARIOS.glob("*.yaml"))
    controllers = ("mpc", "direct") if args.direct else ("mpc",)
    steps = (None, args.reference_step) if args.reference_step else (None,)
    run = BenchRun(args, argv, threads=1)
    print(
        f"{'scenario':<19}{'policy':<11}{'ctrl':<7}{'step':<7}{'outcome':<12}{'slip mm':>9}{'transfer ms':>13}"  # noqa: E501
        f"{'pull N':>8}{'jerk m/s³':>11}"
    )
    cases = [
        (name, policy, controller, step)
        for name in names
        for controller in controllers
        for policy in policies
        for step in steps
    ]
    rows = []
    for (_, _, _, step), m in zip(cases, parallel_map(run_row, cases, args.workers), strict=True):
        rows.append(m)
        step_label = (
            "1 ms"
            if step is not None and abs(step - 1e-3) < 1e-12
            else ("dflt" if step is None else f"{step:g}")
        )
        print(
            f"{m['scenario']:<19}{m['policy']:<11}{m['controller']:<7}{step_label:<7}{m['outcome']:<12}"
            f"{_num(m['max_slip_mm'], '.2f'):>9}{_num(m['transfer_time_ms'], '.0f'):>13}"
            f"{_num(m['taker_pull_peak_n'], '.1f'):>8}{_num(m['baton_jerk_peak'], '.0f'):>11}",
            flush=True,
        )
    default_step = next(
        r["plant_time_step"] for (*_, step), r in zip(cases, rows, strict=True) if step is None
    )
    targets = discrimination_targets(rows, controllers, default_step=default_step)
    figures = {"default_step_s": default_step, "reference_step_s": args.reference_step, "rows": rows}
    return run.finish(figures, targets)


def discrimination_targets(rows: list[dict], controllers, *, default_step: float) -> list[Target]:
    """The targets of the module docstring, from the rows at the default plant step."""
    at = {
        (r["scenario"], r["policy"], r["controller"]): r for r in rows if r["plant_time_step"] == default_step
    }
    scenarios = sorted({r["scenario"] for r in rows})
    default_ok = sum(
        at[(s, "lstm", "mpc")]["outcome"] == at[(s, "lstm", "mpc")]["expected_outcome"] for s in scenarios
    )
    targets = [
        Target("default policy ends as expected", default_ok, ">=", len(scenarios), f"of {len(scenarios)}")
    ]
    for controller in controllers:
        told = 0
        for s in scenarios:
            base, r = at[(s, "lstm", "mpc")], at[(s, "threshold", controller)]
            told += (
                r["outcome"] in ("sunk", "dropped")
                or _ratio(r["baton_jerk_peak"], base["baton_jerk_peak"]) >= JERK_RATIO
            )
        targets.append(
            Target(
                f"threshold ({controller}) told apart by jerk or outcome",
                told,
                ">=",
                len(scenarios),
                f"of {len(scenarios)}",
            )
        )
    staying = [s for s in scenarios if not at[(s, "lstm", "mpc")]["aborts_for_good"]]
    told = 0
    for s in staying:
        base, r = at[(s, "lstm", "mpc")], at[(s, "hold", "mpc")]
        told += (
            r["outcome"] in ("stuck", "yanked")
            or _ratio(r["taker_pull_peak_n"], base["taker_pull_peak_n"]) >= PULL_RATIO
        )
    targets.append(
        Target("hold (mpc) told apart by pull or outcome", told, ">=", len(staying), f"of {len(staying)}")
    )
    return targets


def _ratio(value, base) -> float:
    if value is None or base is None or base <= 0:
        return 0.0
    return value / base


def _num(value, fmt: str) -> str:
    return "—" if value is None else format(value, fmt)


if __name__ == "__main__":
    sys.exit(main())
