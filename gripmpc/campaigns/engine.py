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
    local: ``concurrent.futures.ProcessPoolExecutor`` (``forkserver``: no worker inherits the parent's
        threads or Drake objects), the workers replaced after about ``recycle`` runs each (a fresh pool for
        every ``workers * recycle`` runs), so memory a run leaves behind (Python LeafSystems can leak, about
        3 MB per run here) cannot pile up.
    ray: one remote task per run (``max_calls=recycle``), on the cluster at ``address`` or on a local Ray
        instance with ``workers`` CPUs. Every node needs gripmpc installed (the same version).
Both give the same records for the same spec and seed (up to the timing and worker fields, see
:data:`RUN_DEPENDENT_METRICS`).
"""

import dataclasses as dc
import json
import logging
import multiprocessing
import os
import sys
import time
import traceback
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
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


def _local(spec: CampaignSpec, indices: list[int], workers: int, recycle: int) -> Iterator[dict]:
    if sys.platform == "win32":
        context = multiprocessing.get_context("spawn")
    else:
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(list(FORKSERVER_PRELOAD))
    # Workers are recycled by giving each pool workers * recycle runs and starting a fresh pool for the next
    # ones. (ProcessPoolExecutor's own max_tasks_per_child hangs on Python 3.11 once the workers reach it: the
    # pool stops replacing them and the campaign waits forever.)
    chunk = workers * recycle
    for start in range(0, len(indices), chunk):
        with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_worker_setup) as pool:
            pending = {pool.submit(run_one, spec, i) for i in indices[start : start + chunk]}
            try:
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for future in done:
                        yield future.result()
            except BrokenProcessPool as e:
                for future in pending:
                    future.cancel()
                raise RuntimeError(
                    f"a worker process died ({e}); the finished runs are in runs.jsonl: rerun with --resume"
                ) from e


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
        pending = [task.remote(spec_ref, i) for i in indices]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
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
) -> Iterator[dict]:
    """Yield the records of runs ``indices`` of ``spec`` as they finish (in any order).

    Raises:
        ValueError: for an unknown engine, workers or recycle < 1, ``address`` without ``engine="ray"``, or
            Ray missing (the message names the install command).
        RuntimeError: if a local worker process dies (not an exception in a run: those are recorded).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine: expected one of {ENGINES}, got {engine!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: expected an integer >= 1, got {workers!r}")
    if isinstance(recycle, bool) or not isinstance(recycle, int) or recycle < 1:
        raise ValueError(f"recycle: expected an integer >= 1, got {recycle!r}")
    if address and engine != "ray":
        raise ValueError(f"address: only --engine ray connects to a cluster, got engine {engine!r}")
    ray = import_ray() if engine == "ray" else None
    indices = list(indices)
    if not indices:
        return iter(())
    if engine == "ray":
        return _ray(ray, spec, indices, workers, recycle, address)
    return _local(spec, indices, workers, recycle)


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
    progress: bool = True,
) -> Campaign:
    """Run runs 0 .. ``runs``-1 of ``spec``, appending each record to ``out/runs.jsonl`` as it finishes.

    Args:
        spec: the campaign.
        runs: number of runs, >= 1.
        out: output folder (``runs.jsonl``, ``campaign.json``: the spec as run).
        workers: processes (local) or CPUs of a local Ray instance.
        engine: ``local`` or ``ray``; address: a running Ray cluster (``ray``; None: start a local instance).
        resume: keep the records already in ``out/runs.jsonl`` and run only the missing indices (the folder
            must hold the same spec and seed); False starts ``runs.jsonl`` afresh.
        recycle: runs per worker process before it is replaced.
        progress: progress on stderr (:class:`gripmpc.progress.Progress`: a bar on a terminal, a line every
            few seconds otherwise).

    Raises:
        ValueError: for bad arguments (see :func:`iterate_runs`), ``runs`` < 1, or ``resume`` into a folder of
            another campaign.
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
        if previous != json.loads(json.dumps(ident)):
            raise ValueError(
                f"--resume {out}: it holds another campaign (spec or seed differ); use another --out"
            )
        done = {i: r for i, r in read_records(path).items() if i < runs}
    meta.write_text(json.dumps(ident, indent=2))
    if not resume:
        path.write_text("")
    todo = [i for i in range(runs) if i not in done]
    bar = Progress(runs, "campaign", "run", enabled=progress)
    failed = sum(1 for r in done.values() if _failed(r))
    bar.update(len(done), postfix=f"{failed} not as expected")
    start = time.perf_counter()
    with path.open("a") as stream:
        for record in iterate_runs(
            spec, todo, workers=workers, engine=engine, address=address, recycle=recycle
        ):
            stream.write(json.dumps(record) + "\n")
            stream.flush()
            done[record["index"]] = record
            failed += _failed(record)
            bar.update(1, postfix=f"{failed} not as expected")
            if record["error"]:
                log.warning("run %d failed: %s", record["index"], record["error"].strip().splitlines()[-1])
    wall = time.perf_counter() - start
    bar.close()
    return Campaign(
        records=[done[i] for i in sorted(done)], wall_s=wall, ran=len(todo), engine=engine, workers=workers
    )
