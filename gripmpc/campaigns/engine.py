"""Run a campaign: many handovers of one spec, in a local process pool or on Ray, streamed to runs.jsonl.

Each run is :func:`run_one` (spec, index): it resolves run ``index``'s scenario from the spec alone, builds
its own diagram, simulates and returns a plain dict (a record)::

    {"index": 17, "values": {"random_seed": ..., "baton.mass": 1.23, ...}, "metrics": {...},
     "outcome": "transferred", "error": None}

``values`` holds the sampled fields as resolved (a field a run leaves unset shows its base value);
``metrics`` is :func:`gripmpc.sim.run.simulate`'s plus ``feasible`` and ``infeasible_reason`` (a run
that ends as expected is feasible: a giver ended it well; of any other run
:func:`gripmpc.campaigns.spec.feasibility` says whether a giver could have) and ``worker_pid``,
``worker_peak_rss_mb`` (the worker process's peak resident memory after the run [MB]). A run that raises is
recorded with ``outcome`` None, ``metrics`` None and its traceback in ``error``; the campaign goes on.

Engines:
    local: ``workers`` processes of the engine's own (``forkserver``: no worker inherits the parent's
        threads or Drake objects), each given one run at a time and replaced after ``recycle`` runs, so
        memory a run leaves behind (Python LeafSystems can leak, about 3 MB per run here) cannot pile up. A
        run whose worker dies is run again in a fresh one (:data:`WORKER_DEATHS`), a run past
        ``run_timeout`` is stopped, and Ctrl-C or SIGTERM kills the workers at once
        (:class:`CampaignInterrupted`). A script that runs a campaign needs ``if __name__ == "__main__":``
        (each worker imports it): without it every worker dies at start.
    ray: one remote task per run (``max_calls=recycle``), on the cluster at ``address`` or on a local Ray
        instance with ``workers`` CPUs. Every node needs gripmpc installed (the same version).
Both give the same records for the same spec and seed (up to the timing and worker fields, see
:data:`RUN_DEPENDENT_METRICS`).
"""

import contextlib
import dataclasses as dc
import json
import logging
import multiprocessing
import os
import shutil
import signal
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Iterable, Iterator
from multiprocessing import connection
from multiprocessing.connection import Connection
from pathlib import Path

from gripmpc.campaigns.spec import CampaignSpec, feasibility

log = logging.getLogger(__name__)

ENGINES = ("local", "ray")
RECORD_KEYS = ("index", "values", "metrics", "outcome", "error")
"""The keys of one line of runs.jsonl."""

RUN_DEPENDENT_METRICS = (
    "wall_time_s",
    "real_time_factor",
    "cpu_time_s",
    "real_time_factor_cpu",
    "controller_tick_us",
    "worker_pid",
    "worker_peak_rss_mb",
)
"""Metrics that depend on the machine and the moment, not on the run's scenario (left out of comparisons)."""

RECYCLE = 50
"""Default runs per worker process before it is replaced."""

WORKER_DEATHS = 2
"""Times a run's worker process may die under it before the run is recorded as an error (once may be a kill
from outside or the out-of-memory killer, and the run gets a fresh worker; twice is the run)."""

REPORT_OUTPUTS = ("summary.json", "feasibility.json", "report.html", "cases")
"""What :func:`gripmpc.campaigns.report.write_report` writes into a campaign's folder: a campaign removes
an older campaign's before it starts, so a summary never sits beside runs it does not describe."""

RAY_INSTALL = 'pip install "gripmpc[cluster]"'


FORKSERVER_PRELOAD = (__name__, "gripmpc.sim.run", "gripmpc.models.forecaster")
"""What the local engine's fork server imports once, so that each (recycled) worker forks from it ready to
run instead of importing it itself: this module (whose run_one the workers call), Drake and the simulation,
the numpy forecaster and its checkpoint loader. No torch: the simulation never runs it."""


def _peak_rss_mb() -> float:
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # kB on Linux, bytes on macOS
    return peak / 1024.0 if sys.platform != "darwin" else peak / 2**20


def _worker_setup() -> None:
    """One thread per worker process (the workers are the parallelism); the simulation's own warnings (a
    fallback tick on every dropped wrist sample) stay out of the campaign's stderr: the records hold each
    run's outcome and metrics, and ``gripmpc simulate --scenario`` on its case file shows them again. The
    simulation runs no torch (the forecaster is numpy): torch's threads are set only where something already
    loaded it, and it is never imported here."""
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
    logging.getLogger("gripmpc.systems").setLevel(logging.ERROR)
    logging.getLogger("gripmpc.control").setLevel(logging.ERROR)


def _run_in_ray_worker(spec: CampaignSpec, index: int) -> dict:
    """:func:`run_one` in a Ray worker process, set up as the local engine's workers are."""
    _worker_setup()
    return run_one(spec, index)


def run_one(spec: CampaignSpec, index: int) -> dict:
    """Simulate run ``index`` of ``spec`` and return its record (plain data; see the module docstring).

    Any exception (a value the diagram builder rejects, a solver failure) is recorded with its traceback in
    ``error`` instead of raised, so one bad run does not end a campaign.
    """
    values = None
    try:
        from gripmpc.sim.run import simulate

        scenario = spec.scenario_for(index)
        scenario = dc.replace(scenario, output=dc.replace(scenario.output, replay=False))
        values = spec.values(scenario)
        result = simulate(scenario, tick_timing=False)
        metrics = dict(result.metrics)
        _let_go_of(result)
        reason = None if metrics["ok"] else feasibility(scenario)  # ended well: a giver could, this one did
        metrics.update(
            feasible=reason is None,
            infeasible_reason=reason,
            worker_pid=os.getpid(),
            worker_peak_rss_mb=_peak_rss_mb(),
        )
        return {
            "index": index,
            "values": values,
            "metrics": metrics,
            "outcome": metrics["outcome"],
            "error": None,
        }
    except Exception:  # recorded, not swallowed: the record carries the traceback
        return {
            "index": index,
            "values": values,
            "metrics": None,
            "outcome": None,
            "error": traceback.format_exc(),
        }


def _let_go_of(result) -> None:
    """Free a finished run's diagram now (pydrake keeps it otherwise: a worker would grow ~3 MB a run)."""
    handles = getattr(result, "handles", None)
    if handles is not None:
        from gripmpc.systems.lifetime import release_diagram

        release_diagram(handles.diagram)


def _failed(record: dict) -> bool:
    """A run that raised, or did not end in its scenario's expected outcome."""
    return bool(record["error"]) or not record["metrics"]["ok"]


def _serve(run, spec: CampaignSpec, conn) -> None:
    """A local worker process: run each index the campaign sends on ``conn`` and send back its record, until
    it sends None or its end of the pipe closes (the campaign ended, however it ended)."""
    _worker_setup()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the campaign's: it stops its workers itself
    while True:
        try:
            index = conn.recv()
        except (EOFError, OSError):
            return
        if index is None:
            return
        try:
            conn.send(run(spec, index))
        except (BrokenPipeError, OSError):
            return


@dc.dataclass
class _Worker:
    """One local worker process, its end of the pipe, and the run it is on (None: idle)."""

    process: multiprocessing.process.BaseProcess
    conn: Connection
    runs: int = 0
    index: int | None = None
    started: float = 0.0  # time.monotonic() [s] when it was given ``index``


def _start_worker(context, run, spec: CampaignSpec) -> _Worker:
    mine, theirs = context.Pipe()
    process = context.Process(target=_serve, args=(run, spec, theirs), daemon=True)
    process.start()
    theirs.close()  # the worker's end lives in the worker alone: its death closes the pipe
    return _Worker(process, mine)


def _stop(worker: _Worker, *, kill: bool) -> None:
    """End ``worker``'s process: ask it (``kill`` False: it finishes tearing down), or kill it at once."""
    if not kill:
        try:
            worker.conn.send(None)
        except OSError:
            pass
        worker.process.join(10.0)
    if worker.process.is_alive():
        worker.process.kill()
        worker.process.join()
    worker.conn.close()


def exit_reason(exitcode: int | None) -> str:
    """How a process ended, in words: ``killed by SIGSEGV``, ``exit code 3``."""
    if exitcode is None:
        return "exit status unknown"
    if exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit code {exitcode}"


def _error_record(index: int, error: str) -> dict:
    """The record of a run that left no record of its own (its worker died, or it ran out of time)."""
    return {"index": index, "values": None, "metrics": None, "outcome": None, "error": error}


def _local(
    spec: CampaignSpec, indices: list[int], workers: int, recycle: int, run_timeout: float | None
) -> Iterator[dict]:
    if sys.platform == "win32":
        context = multiprocessing.get_context("spawn")
    else:
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(list(FORKSERVER_PRELOAD))
    # A pool of our own (not ProcessPoolExecutor): each worker is given one run at a time, so the campaign
    # knows which run a worker that dies was on (a pool breaks as a whole and loses every pending run), can
    # stop a run that overruns run_timeout, replaces each worker after `recycle` runs (the pool's own
    # max_tasks_per_child hangs on Python 3.11), and kills its workers at once when it is stopped.
    run = run_one  # looked up here, so a test can stand in another module-level function
    todo = deque(indices)
    died: dict[int, list[str]] = {}
    idle: list[_Worker] = []
    busy: list[_Worker] = []
    finished = False
    try:
        while todo or busy:
            while todo and len(busy) < workers:
                worker = idle.pop() if idle else _start_worker(context, run, spec)
                worker.index, worker.started = todo.popleft(), time.monotonic()
                worker.conn.send(worker.index)
                busy.append(worker)
            timeout = None
            if run_timeout is not None:
                timeout = max(0.0, min(w.started for w in busy) + run_timeout - time.monotonic())
            ready = set(connection.wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout))
            for worker in list(busy):
                index, record = worker.index, None
                if worker.conn in ready:
                    try:
                        record = worker.conn.recv()
                    except (EOFError, OSError):  # the pipe closed: the process is dead
                        pass
                if record is not None:
                    busy.remove(worker)
                    worker.index, worker.runs = None, worker.runs + 1
                    if worker.runs >= recycle:
                        _stop(worker, kill=False)
                    else:
                        idle.append(worker)
                    yield record
                elif worker.conn in ready or worker.process.sentinel in ready:
                    busy.remove(worker)
                    worker.process.join()
                    how = exit_reason(worker.process.exitcode)
                    worker.conn.close()
                    died.setdefault(index, []).append(how)
                    if len(died[index]) < WORKER_DEATHS:
                        log.warning("run %d: its worker process died (%s); running it again", index, how)
                        todo.appendleft(index)
                    else:
                        yield _error_record(
                            index,
                            f"WorkerDied: the worker process died running this run, {len(died[index])} "
                            f"times ({'; '.join(died[index])}): a crash in native code, os._exit, the "
                            "out-of-memory killer or a kill",
                        )
                elif run_timeout is not None and time.monotonic() - worker.started >= run_timeout:
                    busy.remove(worker)
                    _stop(worker, kill=True)
                    yield _error_record(
                        index,
                        f"RunTimeout: still running after {run_timeout:g} s (run_timeout); its worker "
                        "process was killed",
                    )
        finished = True
    finally:  # normal end: the idle workers stop; stopped (Ctrl-C, an error writing a record): all killed
        for worker in idle + busy:
            _stop(worker, kill=not finished)


def import_ray():
    """The ``ray`` module.

    Raises:
        ValueError: if Ray is not installed (the message names the install command).
    """
    try:
        import ray
    except ImportError:
        raise ValueError(f"--engine ray needs Ray, which is not installed: {RAY_INSTALL}") from None
    return ray


def _ray(ray, spec: CampaignSpec, indices: list[int], workers: int, recycle: int, address: str | None):
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            # A local instance; the workers inherit this environment (PYTHONPATH included).
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1, max_calls=recycle)(_run_in_ray_worker)
        spec_ref = ray.put(spec)
        index = {task.remote(spec_ref, i): i for i in indices}
        pending = list(index)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            try:
                yield ray.get(done[0])
            except ray.exceptions.RayError as e:  # its worker died, more often than Ray retries a task
                yield _error_record(index[done[0]], f"{type(e).__name__}: {str(e).strip().splitlines()[0]}")
    finally:
        if started:
            ray.shutdown()


def iterate_runs(
    spec: CampaignSpec,
    indices: Iterable[int],
    *,
    workers: int = 2,
    engine: str = "local",
    address: str | None = None,
    recycle: int = RECYCLE,
    run_timeout: float | None = None,
) -> Iterator[dict]:
    """Yield the records of runs ``indices`` of ``spec`` as they finish (in any order).

    A run whose worker process dies (a crash in native code, ``os._exit``, a kill) is given a fresh worker;
    if that one dies too (:data:`WORKER_DEATHS`), the run is recorded as an error saying how the process
    ended, and the campaign goes on. On Ray, a task Ray gives up on is recorded so too.

    Args:
        run_timeout: with the local engine, the longest a run may take [s] before its worker is killed and
            the run recorded as an error (None: no limit); Ray's tasks have none.

    Raises:
        ValueError: for an unknown engine, workers or recycle < 1, run_timeout <= 0, ``address`` without
            ``engine="ray"``, or Ray missing (the message names the install command).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine: expected one of {ENGINES}, got {engine!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: expected an integer >= 1, got {workers!r}")
    if isinstance(recycle, bool) or not isinstance(recycle, int) or recycle < 1:
        raise ValueError(f"recycle: expected an integer >= 1, got {recycle!r}")
    if run_timeout is not None and not (isinstance(run_timeout, int | float) and run_timeout > 0):
        raise ValueError(f"run_timeout: expected a time > 0 [s] or None, got {run_timeout!r}")
    if address and engine != "ray":
        raise ValueError(f"address: only --engine ray connects to a cluster, got engine {engine!r}")
    ray = import_ray() if engine == "ray" else None
    indices = list(indices)
    if not indices:
        return (record for record in ())  # a generator all the same: it has close()
    if engine == "ray":
        return _ray(ray, spec, indices, workers, recycle, address)
    return _local(spec, indices, workers, recycle, run_timeout)


def read_records(path: Path) -> dict[int, dict]:
    """The records in a runs.jsonl by index (a last line cut short by a killed campaign is ignored)."""
    records = {}
    if not path.is_file():
        return records
    for line in path.read_text().splitlines():
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(record, dict) and set(record) == set(RECORD_KEYS):
            records[record["index"]] = record
    return records


class CampaignInterrupted(Exception):
    """Ctrl-C (SIGINT) or SIGTERM stopped a campaign: its workers are gone, the runs that finished are in its
    runs.jsonl, its campaign.json says ``"complete": false`` and no report was written.

    Attributes:
        signum: the signal that stopped it.
    """

    def __init__(self, message: str, signum: int):
        super().__init__(message)
        self.signum = signum


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread as Ctrl-C raises KeyboardInterrupt."""


@contextlib.contextmanager
def _sigterm_stops():
    """Within: SIGTERM stops the campaign as Ctrl-C does, so its workers are killed and its files closed
    (the default SIGTERM ends the process at once and leaves the workers running). Only the main thread can
    set a handler; elsewhere SIGTERM is left as it is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminated(signum, frame):
        raise _Terminated

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _remove_report(out: Path) -> None:
    for name in REPORT_OUTPUTS:
        path = out / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.exists() or path.is_symlink():
            path.unlink()


@dc.dataclass
class Campaign:
    """What :func:`run_campaign` returns.

    Attributes:
        records: every run's record, by index order (resumed ones included).
        wall_s: wall time of this invocation's runs [s]; ran: how many runs it simulated (not resumed).
        engine, workers: how they ran.
    """

    records: list[dict]
    wall_s: float
    ran: int
    engine: str
    workers: int


def _campaign_id(spec: CampaignSpec) -> dict:
    return {
        "base": spec.base,
        "scenario": spec.scenario,
        "forced": spec.forced,
        "seed": spec.seed,
        "sample": [dc.asdict(d) for d in spec.distributions],
    }


def run_campaign(
    spec: CampaignSpec,
    runs: int,
    out: Path,
    *,
    workers: int = 2,
    engine: str = "local",
    address: str | None = None,
    resume: bool = False,
    recycle: int = RECYCLE,
    run_timeout: float | None = None,
    progress: bool = True,
) -> Campaign:
    """Run runs 0 .. ``runs``-1 of ``spec``, appending each record to ``out/runs.jsonl`` as it finishes.

    Args:
        spec: the campaign.
        runs: number of runs, >= 1.
        out: output folder (``runs.jsonl``; ``campaign.json``: the spec as run, the runs asked for and
            ``complete``, false until every run has its record). An older campaign's report files there
            (:data:`REPORT_OUTPUTS`) are removed first.
        workers: processes (local) or CPUs of a local Ray instance.
        engine: ``local`` or ``ray``; address: a running Ray cluster (``ray``; None: start a local instance).
        resume: keep the records already in ``out/runs.jsonl`` and run only the missing indices (the folder
            must hold the same spec and seed); False starts ``runs.jsonl`` afresh.
        recycle: runs per worker process before it is replaced.
        run_timeout: the longest a run may take [s] (local engine; None: no limit), see :func:`iterate_runs`.
        progress: progress on stderr (:class:`gripmpc.progress.Progress`: a bar on a terminal, a line every
            few seconds otherwise).

    Raises:
        ValueError: for bad arguments (see :func:`iterate_runs`), ``runs`` < 1, or ``resume`` into a folder of
            another campaign.
        CampaignInterrupted: on Ctrl-C or SIGTERM (the message says how many runs finished and where).
        OSError: if ``out`` cannot be written (a file, no access, a full disk).
    """
    from gripmpc.progress import Progress

    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ValueError(f"runs: expected an integer >= 1, got {runs!r}")
    if engine == "ray":
        import_ray()  # before any file is touched
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path, meta = out / "runs.jsonl", out / "campaign.json"
    ident = _campaign_id(spec)
    done: dict[int, dict] = {}
    if resume and path.is_file():
        previous = json.loads(meta.read_text()) if meta.is_file() else None
        if isinstance(previous, dict):
            previous = {k: v for k, v in previous.items() if k not in ("runs", "complete")}
        if previous != json.loads(json.dumps(ident)):
            raise ValueError(
                f"--resume {out}: it holds another campaign (spec or seed differ); use another --out"
            )
        done = {i: r for i, r in read_records(path).items() if i < runs}
    _remove_report(out)
    meta.write_text(json.dumps({**ident, "runs": runs, "complete": False}, indent=2))
    if not resume:
        path.write_text("")
    todo = [i for i in range(runs) if i not in done]
    bar = Progress(runs, "campaign", "run", enabled=progress)
    failed = sum(1 for r in done.values() if _failed(r))
    bar.update(len(done), postfix=f"{failed} not as expected")
    start = time.perf_counter()
    records = iterate_runs(
        spec, todo, workers=workers, engine=engine, address=address, recycle=recycle, run_timeout=run_timeout
    )
    try:
        # closing: however the loop ends, the engine stops its workers before this returns or raises
        with _sigterm_stops(), contextlib.closing(records), path.open("a") as stream:
            for record in records:
                stream.write(json.dumps(record) + "\n")
                stream.flush()
                done[record["index"]] = record
                failed += _failed(record)
                bar.update(1, postfix=f"{failed} not as expected")
                if record["error"]:
                    log.warning(
                        "run %d failed: %s", record["index"], record["error"].strip().splitlines()[-1]
                    )
    except KeyboardInterrupt as e:
        bar.close()
        signum = signal.SIGTERM if isinstance(e, _Terminated) else signal.SIGINT
        raise CampaignInterrupted(
            f"{out}: stopped by {signal.Signals(signum).name} after {len(done)} of {runs} runs: their "
            f"records are in {path}, no report was written; rerun with --resume to run the rest",
            signum,
        ) from None
    wall = time.perf_counter() - start
    bar.close()
    meta.write_text(json.dumps({**ident, "runs": runs, "complete": True}, indent=2))
    return Campaign(
        records=[done[i] for i in sorted(done)], wall_s=wall, ran=len(todo), engine=engine, workers=workers
    )
