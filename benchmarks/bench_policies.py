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

    python benchmarks/bench_policies.py [--only default,heavy_baton] [--direct] [--reference-step 0.001]
        [--check] [--json OUT]
"""

import argparse
import json
import sys
from pathlib import Path

from machine import machine_line  # noqa: E402  (benchmarks/machine.py, beside this script)
from targets import Target, add_check_option, check_targets  # noqa: E402

POLICIES = ("lstm", "lstm_frozen", "threshold", "loadshare", "ramp", "hold")
JERK_RATIO = 3.0  # threshold vs the default policy: baton jerk peak at least this many times larger
PULL_RATIO = 3.0  # hold vs the default policy: taker pull peak at least this many times larger


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--only", help="comma-separated shipped scenario names (default: all)")
    parser.add_argument("--direct", action="store_true", help="also run every policy with controller=direct")
    parser.add_argument("--reference-step", type=float, help="also run at this plant step [s], e.g. 0.001")
    parser.add_argument("--json", type=Path, metavar="OUT", help="also write the results as JSON to OUT")
    add_check_option(parser)
    args = parser.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from gripmpc.systems.run import simulate
    from gripmpc.systems.scenario import SCENARIOS, load_scenario

    names = args.only.split(",") if args.only else sorted(p.stem for p in SCENARIOS.glob("*.yaml"))
    controllers = ("mpc", "direct") if args.direct else ("mpc",)
    steps = (None, args.reference_step) if args.reference_step else (None,)
    print(machine_line())
    print(
        f"{'scenario':<19}{'policy':<11}{'ctrl':<7}{'step':<7}{'outcome':<12}{'slip mm':>9}{'transfer ms':>13}"  # noqa: E501
        f"{'pull N':>8}{'jerk m/s³':>11}"
    )
    rows = []
    for name in names:
        for controller in controllers:
            for policy in POLICIES:
                for step in steps:
                    overrides = ["replay=false", f"release_policy={policy}", f"controller={controller}"]
                    if step is not None:
                        overrides.append(f"plant_config.time_step={step}")
                    scenario = load_scenario(name, overrides=overrides)
                    m = simulate(scenario, tick_timing=False).metrics
                    row = {
                        "scenario": name,
                        "policy": policy,
                        "controller": controller,
                        "plant_time_step": m["plant_time_step"],
                        "aborts_for_good": m["expected_outcome"] == "kept",
                        **{
                            k: m[k]
                            for k in (
                                "outcome",
                                "expected_outcome",
                                "max_slip_mm",
                                "transfer_time_ms",
                                "taker_pull_peak_n",
                                "baton_jerk_peak",
                                "release_duration_ms",
                                "reason",
                            )
                        },
                    }
                    rows.append(row)
                    step_label = (
                        "1 ms"
                        if step is not None and abs(step - 1e-3) < 1e-12
                        else ("dflt" if step is None else f"{step:g}")
                    )
                    print(
                        f"{name:<19}{policy:<11}{controller:<7}{step_label:<7}{m['outcome']:<12}"
                        f"{_num(m['max_slip_mm'], '.2f'):>9}{_num(m['transfer_time_ms'], '.0f'):>13}"
                        f"{_num(m['taker_pull_peak_n'], '.1f'):>8}{_num(m['baton_jerk_peak'], '.0f'):>11}",
                        flush=True,
                    )
    targets = discrimination_targets(rows, controllers, default_step=rows[0]["plant_time_step"])
    status = check_targets(targets)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        summary = {"machine": machine_line(), "rows": rows, "targets": [t.as_dict() for t in targets]}
        args.json.write_text(json.dumps(summary, indent=2))
    return status if args.check else 0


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
