"""What every benchmark shares: its first line (machine, load, threads, versions), its results header (commit,
date, CPU, load before and after, versions, the exact command) and its command-line tail (``--json OUT``,
``--check``: the targets printed, the figures written, the exit status).

A benchmark's ``main`` reads::

    parser = bench_parser(__doc__)
    parser.add_argument("--runs", type=int, default=3, help="...")
    args = parser.parse_args(argv)
    run = BenchRun(args, argv)            # prints machine_line(), starts the header (load before)
    ...                                   # measure, print the table
    return run.finish(figures, targets)   # target lines; figures + header -> --json OUT; exit status
"""

import argparse
import datetime as dt
import json
import os
import platform
import shlex
import subprocess
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from targets import Target, add_check_option, check_targets

REPO = Path(__file__).resolve().parents[1]
VERSIONS = ("numpy", "torch", "drake", "osqp", "daqp", "control", "cvxpy")
"""The packages whose versions a header names."""
GENERATED = ("docs/results", "gripmpc/models/checkpoints/MODEL_CARD.md")
"""What ``benchmarks/run_all.py`` writes: left out of the header's dirty check (a regeneration in progress
does not make its own tree dirty)."""


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(package: str) -> str:
    try:
        return version(package)
    except PackageNotFoundError:
        return "absent"


def _load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def machine_line(threads: int | None = None) -> str:
    """``machine: <cpu>, <n> cores, load avg <1 min>; torch threads <n>; <package> <version> ...``.

    Args:
        threads: torch threads the benchmark runs with; None = what torch reports now (imports torch only if
            it is already loaded, so a benchmark that does not use torch does not pay for it).
    """
    if threads is None:
        torch = sys.modules.get("torch")
        threads = torch.get_num_threads() if torch is not None else 1
    packages = ", ".join(
        f"{p} {_version(p)}" for p in ("numpy", "torch", "osqp", "control", "cvxpy", "drake")
    )
    return (
        f"machine: {_cpu_model()}, {os.cpu_count()} cores, load avg {_load():.2f}; torch threads {threads}; "
        f"python {platform.python_version()}, {packages}"
    )


def git_state(root: Path = REPO) -> tuple[str, bool | None]:
    """(commit, dirty) of the checkout at ``root``: the short hash of HEAD and whether a tracked or untracked
    file outside :data:`GENERATED` differs from it; ``("unknown", None)`` outside a git checkout."""
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short=12", "HEAD"], cwd=root, capture_output=True, text=True, timeout=30
        )
        if commit.returncode != 0:
            return "unknown", None
        excluded = [f":(exclude){path}" for path in GENERATED]
        status = subprocess.run(
            ["git", "status", "--porcelain", "--", ".", *excluded],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=30,
        )
        return commit.stdout.strip(), bool(status.stdout.strip())
    except (OSError, subprocess.SubprocessError):
        return "unknown", None


def command_line(argv: list[str] | None = None, script: str | None = None) -> str:
    """The command as typed from the repository root: ``python benchmarks/bench_X.py ARGS``."""
    script = sys.argv[0] if script is None else script
    path = Path(script).resolve()
    try:
        shown = str(path.relative_to(REPO))
    except ValueError:
        shown = str(script)
    return shlex.join(["python", shown, *(sys.argv[1:] if argv is None else argv)])


def start_header(argv: list[str] | None = None, *, threads: int | None = None) -> dict:
    """The results header at the start of a run (see :func:`finish_header` for the rest).

    Keys: commit, dirty, date (UTC, ISO 8601), cpu, cores, load_before (1-minute load average), python and
    the :data:`VERSIONS`, torch_threads, command.
    """
    commit, dirty = git_state()
    return {
        "commit": commit,
        "dirty": dirty,
        "date": dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "load_before": round(_load(), 2),
        "python": platform.python_version(),
        **{p: _version(p) for p in VERSIONS},
        "torch_threads": threads,
        "command": command_line(argv),
    }


def finish_header(header: dict, started: float | None = None) -> dict:
    """``header`` plus load_after (1-minute load average now) and wall_s (since ``started``, a
    ``time.perf_counter()``), as a new dict."""
    import time

    out = {**header, "load_after": round(_load(), 2)}
    if started is not None:
        out["wall_s"] = round(time.perf_counter() - started, 2)
    return out


def bench_parser(doc: str | None) -> argparse.ArgumentParser:
    """A benchmark's parser: ``doc`` as its description (raw), ``--json OUT`` and ``--check``."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--json", type=Path, metavar="OUT", help="also write the figures and the header as JSON to OUT"
    )
    add_check_option(parser)
    return parser


class BenchRun:
    """One benchmark run: prints the machine line, keeps the header, and ends the run (:meth:`finish`).

    Args:
        args: the parsed arguments (``json`` and ``check`` are read).
        argv: the arguments the benchmark was called with (None: ``sys.argv[1:]``), for the header's command.
        threads: torch threads, for the header and the machine line (None: what torch reports, if loaded).
        quiet: do not print the machine line (a benchmark that prints its own).
    """

    def __init__(
        self,
        args: argparse.Namespace,
        argv: list[str] | None = None,
        *,
        threads: int | None = None,
        quiet=False,
    ):
        import time

        self.args, self.threads = args, threads
        self.started = time.perf_counter()
        self.header = start_header(argv, threads=threads)
        self.line = machine_line(threads)
        if not quiet:
            print(self.line, flush=True)

    def finish(self, figures: dict, targets: list[Target]) -> int:
        """Print the target lines; write ``figures`` with ``targets``, ``machine`` and ``header`` to
        ``--json OUT`` (if given); return 1 if ``--check`` and a target is missed, else 0."""
        status = check_targets(targets, check=self.args.check)
        if self.args.json:
            if self.header["torch_threads"] is None and "torch" in sys.modules:
                self.header["torch_threads"] = sys.modules["torch"].get_num_threads()
            out = {
                "header": finish_header(self.header, self.started),
                "machine": self.line,
                **figures,
                "targets": [t.as_dict() for t in targets],
            }
            path = Path(self.args.json)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(out, indent=2, default=_plain) + "\n")
            print(f"wrote {path}")
        return status


def _plain(value):
    """JSON for numpy scalars and arrays, paths and anything else a benchmark's figures hold."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, float | int):
        return float(value)
    return str(value)


def _worker_setup() -> None:
    """One torch thread per worker (the workers are the parallelism); the simulation's warnings stay out."""
    import logging

    import torch

    torch.set_num_threads(1)
    logging.getLogger("gripmpc.systems").setLevel(logging.ERROR)
    logging.getLogger("gripmpc.control").setLevel(logging.ERROR)


def parallel_map(fn, items: list, workers: int):
    """Yield ``fn(item)`` for each item, in order: in this process (``workers`` 1), or in ``workers`` fresh
    processes (``forkserver``: none inherits this process's threads or Drake objects). For benchmarks whose
    figures are outcomes, not timings.

    Raises:
        ValueError: if ``workers`` < 1.
    """
    if workers < 1:
        raise ValueError(f"--workers: expected >= 1, got {workers}")
    if workers == 1:
        _worker_setup()
        yield from map(fn, items)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    context = multiprocessing.get_context("forkserver")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_worker_setup) as pool:
        yield from pool.map(fn, items)
