"""Run every benchmark and campaign the docs quote and write docs/results/: figures, tables, plots, an index.

    python benchmarks/run_all.py [--quick] [--only NAME ...] [--out DIR] [--list] [--render]

Each benchmark runs as a process of its own (a clean process: no import, cache or leak of one benchmark
moves the next one's figures) with ``--json DIR/<name>.json`` (and ``--plot DIR/<name>.png`` where it makes
a plot), one after the other (the timings are not shared with each other). Then this script adds to each
JSON how it was run (``run_all``: this command, quick or full, the wall time) and renders it to
``DIR/<name>.md``: the header (commit and whether the tree was dirty, date, CPU and cores, load average
before and after, versions, the exact command), the tables, the targets. ``DIR/index.md`` lists every
result with its header line. With ``--only`` only those are run again; the index keeps the others. Into the
repository's own docs/results, the shipped checkpoint's MODEL_CARD.md gets its generated figures from
forecaster.json and release_bound.json too. ``--render`` renders the Markdown, the index and the model card
again from the JSON already there, running nothing (after a change of ``benchmarks/render.py``).

``--quick`` runs each benchmark small (fewer runs, ticks, samples, epochs), in about 5 minutes on 2 cores:
every header and table then says so ("quick: N runs"). The full run is what the docs quote.

Progress goes to stderr, one line per benchmark with its wall time. Exit status 1 if a benchmark failed
(its error is printed; the others still run), 2 on bad usage.
"""

import argparse
import dataclasses as dc
import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

import render  # benchmarks/render.py, beside this script

BENCHMARKS = Path(__file__).resolve().parent
REPO = BENCHMARKS.parent
RESULTS = REPO / "docs" / "results"
MODEL_CARD = REPO / "gripmpc" / "models" / "checkpoints" / "MODEL_CARD.md"


@dc.dataclass(frozen=True)
class Job:
    """One result: the benchmark that writes it and how it is run.

    Attributes:
        name: the result's name (``<name>.json``, ``<name>.md``, ``<name>.png``).
        script: the benchmark script, relative to the repository root (or absolute).
        full: its arguments for the full run (what the docs quote).
        quick: its arguments for ``--quick``.
        quick_label: what the quick run is, for its header and tables, e.g. ``"quick: 1 run"``.
        title: what the result holds, one line.
        plot: the script takes ``--plot PNG`` (written as ``<name>.png``).
    """

    name: str
    script: str
    full: tuple[str, ...]
    quick: tuple[str, ...]
    quick_label: str
    title: str
    plot: bool = False


JOBS = (
    Job(
        "handover",
        "benchmarks/bench_handover.py",
        ("--runs", "3", "--profile"),
        ("--runs", "1", "--profile"),
        "quick: 1 run",
        "the 3 s default handover: closed-loop real-time factor against the plant alone's, controller tick",
    ),
    Job(
        "mpc",
        "benchmarks/bench_mpc.py",
        (),
        ("--ticks", "40", "--repeats", "1"),
        "quick: 40 ticks x 1 run per family",
        "GripMPC solve time (DAQP, OSQP) against cvxpy and Drake on six closed-loop families",
    ),
    Job(
        "controller_tick",
        "benchmarks/bench_controller_tick.py",
        ("--repeats", "3", "--solver", "daqp"),
        ("--repeats", "1", "--solver", "daqp"),
        "quick: 1 replay",
        "the 120 Hz tick (trigger, predictor, controller) replayed on the real recording",
    ),
    Job(
        "fidelity",
        "benchmarks/bench_fidelity.py",
        ("--samples", "20", "--workers", "2"),
        ("--samples", "1", "--only", "default,taker_abort", "--workers", "2"),
        "quick: 3 pairs",
        "the 1 ms plant step against 0.5 ms: every shipped scenario and drawn ones",
    ),
    Job(
        "policies",
        "benchmarks/bench_policies.py",
        ("--direct", "--reference-step", "0.0005", "--workers", "2"),
        ("--policies", "lstm,threshold,hold", "--workers", "2"),
        "quick: 3 policies, MPC only, default step",
        "every release policy in every shipped scenario (MPC and direct), and the shipped scenarios' figures",
    ),
    Job(
        "campaign_throughput",
        "benchmarks/bench_campaign.py",
        ("--runs", "20"),
        ("--runs", "4", "--plant-runs", "2"),
        "quick: 4 runs per worker count",
        "campaign runs/s with 1 and 2 workers against what the plant alone allows, fixed start, memory",
    ),
    Job(
        "robustness",
        "benchmarks/bench_robustness.py",
        ("--runs", "1000", "--workers", "2"),
        ("--runs", "16", "--workers", "2"),
        "quick: 16 runs",
        "the robustness campaign: outcomes among the feasible runs (Wilson 95 %), not feasible by reason",
        plot=True,
    ),
    Job(
        "population",
        "benchmarks/bench_population.py",
        ("--runs", "200", "--workers", "2"),
        ("--runs", "6", "--policies", "lstm,threshold,hold", "--workers", "2"),
        "quick: 6 runs per policy",
        "release policies on one population of human takers, paired against lstm",
        plot=True,
    ),
    Job(
        "forecaster",
        "benchmarks/bench_forecaster.py",
        ("--accuracy",),
        ("--samples", "2000", "--warmup", "200", "--accuracy"),
        "quick: 2000 samples per latency row (accuracy: the full, deterministic evaluation)",
        "the shipped forecaster: held-out and real-recording accuracy, streaming latency",
    ),
    Job(
        "release_bound",
        "benchmarks/bench_release_bound.py",
        ("--draws", "200", "--workers", "2"),
        ("--draws", "8", "--windows", "1", "--workers", "2"),
        "quick: 8 draws, 1 window per handover",
        "the best release-time error any wrench-only forecaster can reach on the held-out handovers",
    ),
    Job(
        "lcm",
        "benchmarks/bench_lcm.py",
        ("--duration", "60"),
        ("--duration", "5"),
        "quick: 5 s of real time",
        "the controller over LCM: agreement with the in-process run, latency and deadlines",
    ),
    Job(
        "data",
        "benchmarks/bench_data.py",
        (),
        ("--pairs", "2", "--per-set", "2"),
        "quick: 32 handovers",
        "writing and reading the synthetic data set",
    ),
    Job(
        "training",
        "benchmarks/bench_training.py",
        (),
        ("--per-set", "4", "--epochs", "2", "--packed-epochs", "1"),
        "quick: 2 epochs on 176 training handovers",
        "the training recipe's wall time",
        plot=True,
    ),
    Job(
        "soak",
        "benchmarks/bench_soak.py",
        ("--runs", "200", "--release"),
        ("--runs", "12", "--warmup", "2", "--release"),
        "quick: 12 runs",
        "one worker process, many runs: memory and time per run",
    ),
)
"""Every result the docs quote, in the order they run."""


def command(job: Job, quick: bool, out: Path, python: str = "python") -> list[str]:
    """The job's command line, its ``--json`` (and ``--plot``) into ``out``."""
    out = Path(out).resolve()
    shown = out.relative_to(REPO) if out.is_relative_to(REPO) else out
    argv = [
        python,
        job.script,
        *(job.quick if quick else job.full),
        "--json",
        str(shown / f"{job.name}.json"),
    ]
    if job.plot:
        argv += ["--plot", str(shown / f"{job.name}.png")]
    return argv


def run_job(job: Job, *, quick: bool, out: Path, invoked: str) -> dict:
    """Run one job as a process of its own; add how it ran to its JSON and render its Markdown.

    Returns:
        ``{"name", "status": "ok" | "failed", "elapsed_s", "error"}``.
    """
    argv = command(job, quick, out, python=sys.executable)  # paths relative to REPO, its working directory
    path = REPO / argv[argv.index("--json") + 1]
    stale = [path, path.with_suffix(".md"), path.with_suffix(".png")]
    for old in stale:  # a failed run leaves no result of an earlier one behind
        old.unlink(missing_ok=True)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p),
    }
    start = time.perf_counter()
    done = subprocess.run(argv, cwd=REPO, env=env, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if done.returncode != 0 or not path.is_file():
        tail = (done.stderr or done.stdout)[-3000:]
        return {"name": job.name, "status": "failed", "elapsed_s": elapsed, "error": tail}
    data = json.loads(path.read_text())
    plot = path.parent / f"{job.name}.png"
    data["run_all"] = {
        "command": invoked,
        "quick": quick,
        "label": job.quick_label if quick else "full",
        "elapsed_s": round(elapsed, 1),
        "title": job.title,
        "plot": plot.name if job.plot and plot.is_file() else None,
    }
    path.write_text(json.dumps(data, indent=2) + "\n")
    (path.parent / f"{job.name}.md").write_text(render.render(job.name, data))
    return {"name": job.name, "status": "ok", "elapsed_s": elapsed, "error": None}


def render_all(out: Path, jobs=JOBS) -> list[Path]:
    """Render ``<name>.md`` again from each ``<name>.json`` in ``out`` (run nothing); the files written."""
    written = []
    for job in jobs:
        path = Path(out) / f"{job.name}.json"
        if path.is_file():
            md = path.with_suffix(".md")
            md.write_text(render.render(job.name, json.loads(path.read_text())))
            written.append(md)
    return written


def update_model_card(out: Path, card: Path = MODEL_CARD) -> bool:
    """Fill the shipped checkpoint's model card's generated blocks from ``out/forecaster.json`` (and
    ``out/release_bound.json``, the checkpoint's metrics.json); True if the card changed. Only from the
    repository's own results folder: a run into another folder leaves the card alone."""
    forecaster = Path(out) / "forecaster.json"
    if Path(out).resolve() != RESULTS.resolve() or not forecaster.is_file():
        return False
    bound = Path(out) / "release_bound.json"
    blocks = render.model_card_blocks(
        json.loads(forecaster.read_text()),
        json.loads(bound.read_text()) if bound.is_file() else None,
        json.loads((card.parent / "metrics.json").read_text()),
    )
    text = card.read_text()
    filled = render.fill_blocks(text, blocks, where=str(card))
    if filled != text:
        card.write_text(filled)
    return filled != text


def write_index(out: Path, jobs=JOBS) -> Path:
    """``out/index.md``: every job's result with its header line (those not generated yet say so)."""
    rows = []
    for job in jobs:
        path = Path(out) / f"{job.name}.json"
        data = json.loads(path.read_text()) if path.is_file() else None
        rows.append((job, data, (Path(out) / f"{job.name}.png").is_file()))
    path = Path(out) / "index.md"
    path.write_text(render.index(rows))
    return path


def main(argv: list[str] | None = None, jobs=JOBS) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="small, clearly labelled runs (about 5 min)")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run only these (default: all)")
    parser.add_argument("--out", type=Path, default=RESULTS, help="results folder (default docs/results)")
    parser.add_argument("--list", action="store_true", help="print the jobs and their commands, run nothing")
    parser.add_argument(
        "--render", action="store_true", help="only render the Markdown, the index and the model card again"
    )
    args = parser.parse_args(argv)
    names = [job.name for job in jobs]
    unknown = [name for name in args.only or () if name not in names]
    if unknown:
        parser.error(f"--only: unknown {', '.join(unknown)}; expected some of {', '.join(names)}")
    chosen = [job for job in jobs if not args.only or job.name in args.only]
    if args.list:
        for job in chosen:
            print(f"{job.name:<20}{shlex.join(command(job, args.quick, args.out))}")
        return 0
    if args.render:
        written = render_all(args.out, chosen)
        index = write_index(args.out, jobs)
        card = update_model_card(args.out)
        print(f"rendered {len(written)} results and {index}" + (f"; updated {MODEL_CARD}" if card else ""))
        return 0
    invoked = shlex.join(["python", "benchmarks/run_all.py", *(sys.argv[1:] if argv is None else argv)])
    args.out.mkdir(parents=True, exist_ok=True)
    start, failed = time.perf_counter(), []
    for i, job in enumerate(chosen, start=1):
        print(
            f"[{i}/{len(chosen)}] {job.name}: {shlex.join(command(job, args.quick, args.out))}",
            file=sys.stderr,
        )
        result = run_job(job, quick=args.quick, out=args.out, invoked=invoked)
        total = time.perf_counter() - start
        print(
            f"[{i}/{len(chosen)}] {job.name}: {result['status']} in {result['elapsed_s']:.0f} s "
            f"({total / 60:.1f} min so far)",
            file=sys.stderr,
            flush=True,
        )
        if result["status"] != "ok":
            failed.append(job.name)
            print(result["error"], file=sys.stderr)
    index = write_index(args.out, jobs)
    if update_model_card(args.out):
        print(f"updated the generated figures of {MODEL_CARD.relative_to(REPO)}")
    print(f"wrote {index} ({len(chosen) - len(failed)} of {len(chosen)} results in {total / 60:.1f} min)")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
