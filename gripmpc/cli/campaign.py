"""``gripmpc campaign`` (many randomized handovers of one spec, with a report) and ``gripmpc benchmark`` (the
release policies on the same sampled population)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gripmpc.cli.catalog import release_policies, resolve_named_file, shipped_specs, spec_folder
from gripmpc.cli.common import (
    add_json_option,
    interval,
    percent,
    positive_int,
    print_json,
    seconds,
    text_table,
    wrote_line,
)

RUN_TIMEOUT = 600.0
"""``--run-timeout`` by default [s]: a run of the shipped specs takes 1-2 s; one still running after this is
stuck, and is recorded as an error instead of holding the campaign up for ever."""

DEFAULT_POLICIES = "lstm,threshold,loadshare,ramp,hold"
"""``--policies`` of ``gripmpc benchmark`` by default: the learned forecast and the hand-written policies (the
forecaster's ablations ``lstm_frozen`` and ``constant_forecast`` on request)."""


def load_campaign_spec(text: str | Path, seed: int | None):
    """The spec a command names: a YAML file, or a shipped spec's name.

    Raises:
        ValueError: ``no such file`` for a missing file, ``not a file and not a shipped campaign spec`` for an
            unknown name (with the nearest shipped names), both listing the shipped specs; or what the spec
            loader finds wrong in the file.
    """
    from gripmpc.campaigns.spec import load_spec

    path = resolve_named_file(text, "campaign spec", spec_folder(), shipped_specs())
    return load_spec(path, seed=seed)


def outcome_table(summary: dict) -> list[str]:
    """Lines of a table of ``summary``'s outcomes: runs, share and Wilson 95 % interval."""
    from gripmpc.campaigns.report import wilson_interval

    n = summary["runs"]
    rows = [
        [name, count, percent(count / n), interval(*wilson_interval(count, n))]
        for name, count in sorted(summary["outcomes"].items(), key=lambda item: -item[1])
    ]
    return text_table(rows, ["outcome", "runs", "share", "95 % interval"], right=(1, 2))


def campaign_summary(spec, feasibility: dict, summary: dict, written: list[Path]) -> list[str]:
    """The closing lines of ``gripmpc campaign``: the runs, the feasible runs' outcomes with their Wilson
    intervals and failures, the runs that are not feasible by reason, and the files written."""
    from gripmpc.campaigns.report import reason_class, runs

    fs, infeasible = feasibility["feasible"], feasibility["infeasible"]
    speed = f", {summary['runs_per_s']:.2f} runs/s" if summary["runs_per_s"] else ""
    lines = [
        f"campaign {spec.source}, seed {spec.seed}: {runs(summary['runs'])}, {summary['wall_s']:.1f} s"
        f"{speed} ({summary['engine']}, {summary['workers']} worker{'' if summary['workers'] == 1 else 's'})"
    ]
    if fs["runs"]:
        lines.append(f"{runs(fs['runs'], 'feasible')}:")
        lines += outcome_table(fs)
        lines.append(
            f"failures (not the expected outcome, or an error): {fs['failures']} of "
            f"{runs(fs['runs'], 'feasible')}, {percent(fs['failure_rate'])} "
            f"{interval(*fs['failure_rate_ci95'])}"
        )
    else:
        lines.append("no feasible run")
    if infeasible["runs"]:
        classes: dict[str, int] = {}
        for reason in feasibility["infeasible_reasons"].values():
            classes[reason_class(reason)] = classes.get(reason_class(reason), 0) + 1
        why = "; ".join(f"{n} {c}" for c, n in sorted(classes.items(), key=lambda item: -item[1]))
        lines.append(f"{runs(infeasible['runs'])} not feasible (reported apart): {why}")
    else:
        lines.append("runs not feasible: none")
    lines.append(wrote_line(written))
    return lines


def stopped(command):
    """``command``, returning 128 + the signal's number, after saying on stderr what was kept, when Ctrl-C or
    SIGTERM stops its campaign (instead of a traceback)."""

    def run(args: argparse.Namespace) -> int:
        from gripmpc.campaigns.engine import CampaignInterrupted

        try:
            return command(args)
        except CampaignInterrupted as e:
            print(f"gripmpc: {e}", file=sys.stderr)
            return 128 + e.signum

    return run


def _run_timeout(args: argparse.Namespace) -> float | None:
    return args.run_timeout or None  # 0: no limit


@stopped
def run_campaign_command(args: argparse.Namespace) -> int:
    from gripmpc.campaigns.engine import run_campaign
    from gripmpc.campaigns.report import write_report

    spec = load_campaign_spec(args.spec, args.seed)
    campaign = run_campaign(
        spec,
        args.runs,
        args.out,
        workers=args.workers,
        engine=args.engine,
        address=args.address,
        resume=args.resume,
        run_timeout=_run_timeout(args),
        progress=not args.quiet,
    )
    written = write_report(spec, campaign, args.out)
    summary = json.loads(written["summary"].read_text())
    feasibility = json.loads(written["feasibility"].read_text())
    paths = [written["report"], written["summary"], written["feasibility"], args.out / "runs.jsonl"]
    paths.append(written["cases"])
    if args.json:
        outputs = {name: str(path) for name, path in written.items()}
        print_json({"summary": summary, "feasibility": feasibility, "outputs": outputs})
    else:
        print("\n".join(campaign_summary(spec, feasibility, summary, paths)))
    return 0


def benchmark_summary(result: dict, out: Path) -> list[str]:
    """The closing lines of ``gripmpc benchmark``: per policy, the feasible runs, the failures among them
    with their Wilson interval, and the runs that are not feasible; then the files written."""
    rows = []
    for name, s in result["feasible"].items():
        rows.append(
            [
                name,
                s["runs"],
                s["failures"],
                f"{percent(s['failure_rate'])} {interval(*s['failure_rate_ci95'])}",
                result["infeasible"][name]["runs"],
            ]
        )
    header = ["policy", "feasible runs", "failures", "failure rate [95 %]", "not feasible"]
    lines = [f"benchmark {result['spec']}, seed {result['seed']}: {result['runs']} runs per policy"]
    lines += text_table(rows, header, right=(1, 2, 4))
    reasons = next(iter(result["infeasible"].values()), {}).get("reasons", {})
    if reasons:
        lines.append(
            "not feasible (the same runs for every policy): "
            + "; ".join(f"{n} {w}" for w, n in reasons.items())
        )
    out = Path(out)
    lines.append(wrote_line([out / "benchmark.md", out / "benchmark.json", out / "benchmark.png"]))
    lines.append(f"each policy's campaign and report: {out / '<policy>' / 'report.html'}")
    return lines


@stopped
def run_benchmark_command(args: argparse.Namespace) -> int:
    from gripmpc.campaigns.benchmark import run_benchmark

    spec = load_campaign_spec(args.spec, args.seed)
    policies = [p.strip() for p in args.policies.split(",") if p.strip()]
    result = run_benchmark(
        spec,
        policies,
        args.runs,
        args.out,
        workers=args.workers,
        engine=args.engine,
        address=args.address,
        resume=args.resume,
        run_timeout=_run_timeout(args),
        default_policy=args.default_policy,
        progress=not args.quiet,
    )
    if args.json:
        names = ("benchmark.json", "benchmark.md", "benchmark.png")
        print_json({**result, "outputs": {name: str(args.out / name) for name in names}})
    else:
        print("\n".join(benchmark_summary(result, args.out)))
    return 0


def add_campaign_options(parser: argparse.ArgumentParser) -> None:
    """Options ``gripmpc campaign`` and ``gripmpc benchmark`` share."""
    parser.add_argument(
        "spec",
        metavar="SPEC",
        help="campaign spec YAML, or a shipped spec's name (" + ", ".join(shipped_specs()) + ")",
    )
    parser.add_argument("--runs", type=positive_int, required=True, help="number of runs (per policy)")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=2,
        help="processes, or CPUs of a local Ray instance (default 2)",
    )
    parser.add_argument(
        "--engine", choices=["local", "ray"], default="local", help="process pool (default) or Ray"
    )
    parser.add_argument(
        "--address", help="with --engine ray: a running Ray cluster (e.g. auto, ray://host:10001)"
    )
    parser.add_argument("--resume", action="store_true", help="keep the runs already in --out, run the rest")
    parser.add_argument(
        "--run-timeout",
        type=seconds,
        default=RUN_TIMEOUT,
        metavar="SECONDS",
        help=f"a run still going after this is stopped and recorded as an error (local engine; default "
        f"{RUN_TIMEOUT:g}, 0: no limit)",
    )
    parser.add_argument("--seed", type=int, help="campaign seed (default: the spec's)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def add_campaign_parser(commands) -> None:
    """``gripmpc campaign``."""
    campaign = commands.add_parser(
        "campaign",
        help="many randomized handovers of one spec: runs.jsonl, summary.json, report.html",
        description="Run many randomized handovers of one spec (a base scenario and a distribution per drawn "
        "field), then write summary.json, feasibility.json, cases/ and report.html; ends with the feasible "
        "runs' outcomes (Wilson 95 % intervals) and the runs that are not feasible, apart. Shipped specs: "
        + ", ".join(shipped_specs())
        + ".",
    )
    add_campaign_options(campaign)
    add_json_option(campaign, "summary.json and feasibility.json (with the paths written)")
    campaign.set_defaults(run=run_campaign_command)


def add_benchmark_parser(commands) -> None:
    """``gripmpc benchmark``."""
    policies = release_policies()
    benchmark = commands.add_parser(
        "benchmark",
        help="release policies on the same sampled population: benchmark.json/.md/.png",
        description="Run the same draws of a spec once per release policy (each a campaign of its own under "
        "OUT/<policy>/) and compare them: failures among the feasible runs, the runs that are not feasible "
        "apart, and paired differences against --default-policy. Release policies: "
        + ", ".join(policies)
        + ".",
    )
    add_campaign_options(benchmark)
    benchmark.add_argument(
        "--policies",
        default=DEFAULT_POLICIES,
        help=f"comma-separated release policies, any of the {len(policies)}: {', '.join(policies)} "
        f"(default: {DEFAULT_POLICIES})",
    )
    benchmark.add_argument(
        "--default-policy", default="lstm", help="the policy the others are paired against (default lstm)"
    )
    add_json_option(benchmark, "benchmark.json (with the paths written)")
    benchmark.set_defaults(run=run_benchmark_command)
