"""Benchmark: the robustness campaign (``gripmpc campaign robustness``), its outcomes among the feasible runs.

Runs ``gripmpc campaign robustness --runs N --out DIR --workers W`` (the shipped spec: baton 0.3-2.0 kg, mu
0.35-0.9, sensor noise, bias, drift, dropout and quantisation, human-taker styles, aborts with and without
coming back) as a process of its own and reads what it wrote (summary.json, feasibility.json). Prints the
outcomes of the feasible runs, each with its Wilson 95 % interval, how many ended as expected, the runs that
are not feasible by reason (reported apart, never dropped), and the campaign's rate.

Target (benchmarks/targets.py): no feasible run dropped, yanked or sunk, none raised. ``--check`` exits 1
when it is missed. ``--plot PNG`` copies the campaign report's outcome figure.

    python benchmarks/bench_robustness.py [--runs 1000] [--workers 2] [--out DIR] [--plot PNG] [--check]
        [--json OUT]
"""

import base64
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from machine import REPO, BenchRun, bench_parser  # benchmarks/machine.py, beside this script
from targets import MAX_LOST, Target

OUTCOMES = ("transferred", "kept", "stuck", "sunk", "yanked", "dropped", "error")
"""Every outcome a run can end in, best first (the tables list each, zero or not)."""


def run_campaign_command(argv: list[str], out: Path) -> str:
    """Run ``gripmpc ARGV --out OUT --quiet`` in a process of its own; the command as typed."""
    command = [sys.executable, "-m", "gripmpc", *argv, "--out", str(out), "--quiet"]
    path = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p)
    env = {**os.environ, "PYTHONPATH": path}  # this checkout's gripmpc, installed or not
    done = subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True)
    if done.returncode not in (0, 1):  # 1: some run did not end as expected, which is a result
        raise RuntimeError(f"gripmpc {' '.join(argv)} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    return " ".join(["gripmpc", *argv, "--out", "DIR"])


def reason_kind(reason: str) -> str:
    """A not-feasible reason with its numbers replaced by ``#``, so that runs group by kind."""
    return re.sub(r"-?\d+(\.\d+)?", "#", reason)


def outcome_table(summary: dict) -> list[dict]:
    """One row per outcome of :data:`OUTCOMES` (and any other the summary holds): runs, share, Wilson 95 %."""
    from gripmpc.campaigns.report import wilson_interval

    n = summary["runs"]
    names = list(OUTCOMES) + [o for o in summary["outcomes"] if o not in OUTCOMES]
    rows = []
    for name in names:
        count = summary["outcomes"].get(name, 0)
        rows.append(
            {
                "outcome": name,
                "runs": count,
                "share": count / n if n else 0.0,
                "ci95": wilson_interval(count, n),
            }
        )
    return rows


def figures_of(out: Path) -> dict:
    """The campaign's figures from what it wrote in ``out``."""
    import json

    from gripmpc.campaigns.report import wilson_interval

    summary = json.loads((out / "summary.json").read_text())
    feasibility = json.loads((out / "feasibility.json").read_text())
    feasible, infeasible = feasibility["feasible"], feasibility["infeasible"]
    n = feasible["runs"]
    expected = n - feasible["failures"]
    by_reason: dict[str, list[int]] = {}
    for index, reason in sorted(feasibility["infeasible_reasons"].items(), key=lambda item: int(item[0])):
        by_reason.setdefault(reason_kind(reason), []).append(int(index))
    bad = sum(feasible["outcomes"].get(o, 0) for o in ("dropped", "yanked", "sunk"))
    records = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines() if line.strip()]
    run_outcomes = {
        str(r["index"]): "error" if r["error"] else r["outcome"]
        for r in sorted(records, key=lambda r: r["index"])
    }
    return {
        "runs": summary["runs"],
        "workers": summary["workers"],
        "wall_s": summary["wall_s"],
        "runs_per_s": summary["runs_per_s"],
        "feasible_runs": n,
        "feasible_as_expected": {
            "runs": expected,
            "share": expected / n if n else 0.0,
            "ci95": wilson_interval(expected, n),
        },
        "feasible_lost": {
            "runs": bad,
            "share": bad / n if n else 0.0,
            "ci95": wilson_interval(bad, n),
        },
        "feasible_outcomes": outcome_table(feasible),
        "all_outcomes": outcome_table(summary),
        "infeasible_runs": infeasible["runs"],
        "infeasible_outcomes": infeasible["outcomes"],
        "infeasible_by_reason": {kind: {"runs": len(ix), "indices": ix} for kind, ix in by_reason.items()},
        "infeasible_reasons": feasibility["infeasible_reasons"],
        "rule": feasibility["rule"],
        "metrics": summary["metrics"],
        "run_outcomes": run_outcomes,
    }


def first_png(report: Path) -> bytes | None:
    """The first embedded PNG of a campaign's report.html (its outcome figure), or None."""
    match = re.search(r'src="data:image/png;base64,([^"]+)"', report.read_text())
    return base64.b64decode(match.group(1)) if match else None


def print_outcomes(f: dict) -> None:
    print(f"{'outcome (feasible runs)':<26}{'runs':>6}{'share':>9}{'Wilson 95 %':>20}")
    for row in f["feasible_outcomes"]:
        lo, hi = row["ci95"]
        print(f"{row['outcome']:<26}{row['runs']:>6}{row['share']:>9.2%}{f'[{lo:.2%}, {hi:.2%}]':>20}")
    e = f["feasible_as_expected"]
    print(
        f"as expected: {e['runs']} of {f['feasible_runs']} feasible runs ({e['share']:.2%} "
        f"[{e['ci95'][0]:.2%}, {e['ci95'][1]:.2%}]); not feasible: {f['infeasible_runs']}"
    )
    for kind, r in f["infeasible_by_reason"].items():
        print(f"    {r['runs']:>4} not feasible: {kind}")
    print(
        f"{f['runs']} runs in {f['wall_s']:.0f} s with {f['workers']} workers ({f['runs_per_s']:.2f} runs/s)"
    )


def main(argv: list[str] | None = None) -> int:
    parser = bench_parser(__doc__)
    parser.add_argument("--runs", type=int, default=1000, help="runs (default 1000)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--out", type=Path, help="the campaign's folder (default: a temporary one)")
    parser.add_argument("--plot", type=Path, metavar="PNG", help="also write the outcome figure to PNG")
    args = parser.parse_args(argv)
    run = BenchRun(args, argv)
    with tempfile.TemporaryDirectory(prefix="bench_robustness_") as tmp:
        out = args.out or Path(tmp)
        command = run_campaign_command(
            ["campaign", "robustness", "--runs", str(args.runs), "--workers", str(args.workers)], out
        )
        figures = {"campaign_command": command, **figures_of(out)}
        png = first_png(out / "report.html") if args.plot else None
    print(f"ran: {command}")
    print_outcomes(figures)
    if png is not None:
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        args.plot.write_bytes(png)
        print(f"wrote {args.plot}")
    errors = sum(row["runs"] for row in figures["all_outcomes"] if row["outcome"] == "error")
    targets = [
        Target(
            "feasible runs dropped, yanked or sunk",
            figures["feasible_lost"]["runs"],
            "<=",
            MAX_LOST,
            f"of {figures['feasible_runs']}",
        ),
        Target("runs that raised", errors, "<=", 0, f"of {figures['runs']}"),
    ]
    return run.finish(figures, targets)


if __name__ == "__main__":
    raise SystemExit(main())
