"""A campaign when things go wrong around it: a worker process that dies under a run (once, from outside; or
every time, the run's own doing), a run that never ends, Ctrl-C, SIGTERM and a full disk while it runs, an
older campaign's report in its folder, and a Ray task Ray gives up on.

The runs here are stand-ins (module-level functions, so the real worker processes import them from this
file): the engine's handling of its workers is under test, not the simulation."""

import errno
import json
import os
import signal
import threading
import time
import types
from pathlib import Path

import pytest

from gripmpc import cli
from gripmpc.campaigns import engine
from gripmpc.campaigns.engine import CampaignInterrupted, run_campaign
from gripmpc.campaigns.report import summarize, write_report
from gripmpc.campaigns.spec import parse_spec

RUNS = 4
VICTIM = 1  # the run the stand-ins misbehave in


def _spec(folder: Path):
    """A spec whose ``source`` is ``folder``: the stand-in runs (in other processes) leave their marks
    there."""
    return parse_spec({"sample": {"baton.mass": {"uniform": [0.5, 1.5]}}}, source=str(folder))


def _record(index: int) -> dict:
    metrics = {"outcome": "transferred", "ok": True, "feasible": True, "infeasible_reason": None}
    metrics["worker_pid"] = os.getpid()
    return {"index": index, "values": {}, "metrics": metrics, "outcome": "transferred", "error": None}


def _mark(spec, index: int) -> Path:
    """Note in the spec's folder that this process started run ``index``; returns the note."""
    note = Path(spec.source) / f"started_{index}_{os.getpid()}"
    note.touch()
    return note


def exits_in_the_victim(spec, index):
    _mark(spec, index)
    if index == VICTIM:
        os._exit(3)  # as a crash in native code would: no exception, no record
    return _record(index)


def killed_once_in_the_victim(spec, index):
    if index == VICTIM and not list(Path(spec.source).glob(f"started_{index}_*")):
        _mark(spec, index)
        os.kill(os.getpid(), signal.SIGKILL)  # the out-of-memory killer, or someone's kill -9
    _mark(spec, index)
    return _record(index)


def hangs_in_the_victim(spec, index):
    _mark(spec, index)
    if index == VICTIM:
        while True:
            time.sleep(0.05)
    return _record(index)


def hangs_after_two(spec, index):
    _mark(spec, index)
    if index >= 2:
        time.sleep(1000.0)
    return _record(index)


def _pids(folder: Path, index: int | None = None) -> list[int]:
    notes = folder.glob("started_*") if index is None else folder.glob(f"started_{index}_*")
    return [int(note.name.rsplit("_", 1)[1]) for note in notes]


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie (a dead child its parent has not reaped yet)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in status


def _gone(pids: list[int], within: float = 10.0) -> bool:
    deadline = time.monotonic() + within
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    return not any(_alive(p) for p in pids)


def test_a_run_that_kills_its_worker_every_time_is_an_error_saying_so_and_the_rest_finish(
    tmp_path, monkeypatch
):
    monkeypatch.setattr(engine, "run_one", exits_in_the_victim)
    campaign = run_campaign(_spec(tmp_path), RUNS, tmp_path / "out", workers=2, progress=False)
    by_index = {r["index"]: r for r in campaign.records}
    assert sorted(by_index) == list(range(RUNS))
    error = by_index[VICTIM]["error"]
    assert error.startswith("WorkerDied:") and "2 times (exit code 3; exit code 3)" in error
    assert len(_pids(tmp_path, VICTIM)) == engine.WORKER_DEATHS  # each time in a fresh process
    assert all(by_index[i]["error"] is None for i in range(RUNS) if i != VICTIM)
    summary = summarize(campaign.records, wall_s=1.0, engine="local", workers=2)
    assert summary["outcomes"] == {"error": 1, "transferred": RUNS - 1} and summary["failures"] == 1
    lines = (tmp_path / "out" / "runs.jsonl").read_text().splitlines()
    assert sorted(json.loads(line)["index"] for line in lines) == list(range(RUNS))


def test_a_worker_killed_from_outside_costs_its_run_a_second_start_not_its_record(tmp_path, monkeypatch):
    monkeypatch.setattr(engine, "run_one", killed_once_in_the_victim)
    campaign = run_campaign(_spec(tmp_path), RUNS, tmp_path / "out", workers=2, progress=False)
    assert [r["error"] for r in campaign.records] == [None] * RUNS
    pids = set(_pids(tmp_path, VICTIM))
    assert len(pids) == 2  # killed in one process, run again in another, which wrote the record
    assert campaign.records[VICTIM]["metrics"]["worker_pid"] in pids


def test_a_run_that_never_ends_is_stopped_at_run_timeout_and_recorded(tmp_path, monkeypatch):
    monkeypatch.setattr(engine, "run_one", hangs_in_the_victim)
    campaign = run_campaign(
        _spec(tmp_path), RUNS, tmp_path / "out", workers=2, run_timeout=2.0, progress=False
    )
    by_index = {r["index"]: r for r in campaign.records}
    assert by_index[VICTIM]["error"].startswith("RunTimeout: still running after 2 s")
    assert all(by_index[i]["error"] is None for i in range(RUNS) if i != VICTIM)
    assert _gone(_pids(tmp_path, VICTIM))  # the stuck worker was killed, not left spinning


def _stop_with(how: str, monkeypatch):
    """When run 1's record is to be written: have ``how`` sent to this process just after, or let that
    write fail as on a full disk."""
    real = engine.json

    def dumps(obj, **kw):
        if isinstance(obj, dict) and obj.get("index") == 1 and "error" in obj:
            if how == "ENOSPC":
                raise OSError(errno.ENOSPC, "No space left on device")
            threading.Timer(0.5, os.kill, (os.getpid(), getattr(signal, how))).start()
        return real.dumps(obj, **kw)

    monkeypatch.setattr(engine, "json", types.SimpleNamespace(dumps=dumps, loads=real.loads))


@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM", "ENOSPC"])
def test_a_stopped_campaign_kills_its_workers_keeps_its_records_and_says_it_is_incomplete(
    how, tmp_path, monkeypatch
):
    """Runs 2.. never end: only the engine killing its workers lets the campaign stop."""
    monkeypatch.setattr(engine, "run_one", hangs_after_two)
    monkeypatch.setattr(engine, "RECYCLE", 1000)
    out = tmp_path / "out"
    _stop_with(how, monkeypatch)
    expected = OSError if how == "ENOSPC" else CampaignInterrupted
    with pytest.raises(expected) as stopped:
        run_campaign(_spec(tmp_path), RUNS, out, workers=2, progress=False)
    if how != "ENOSPC":
        assert stopped.value.signum == getattr(signal, how)
        assert f"stopped by {how} after 2 of {RUNS} runs" in str(stopped.value)
    assert _gone(_pids(tmp_path))
    written = sorted(json.loads(line)["index"] for line in (out / "runs.jsonl").read_text().splitlines())
    assert written in ([[], [0]] if how == "ENOSPC" else [[0, 1]])  # the full disk: run 1's write failed
    assert json.loads((out / "campaign.json").read_text())["complete"] is False
    assert not (out / "summary.json").exists()


def _stand_in_runs(monkeypatch):
    monkeypatch.setattr(engine, "iterate_runs", lambda spec, indices, **kw: (_record(i) for i in indices))


def test_an_older_campaigns_report_is_removed_before_a_new_campaign_runs(tmp_path, monkeypatch):
    _stand_in_runs(monkeypatch)
    spec = _spec(tmp_path)
    out = tmp_path / "out"
    write_report(spec, run_campaign(spec, 3, out, progress=False), out)
    (out / "cases").mkdir(exist_ok=True)
    (out / "cases" / "run_00099.yaml").write_text("seed: 99\n")  # an older campaign's 100th run
    names = {"summary.json", "feasibility.json", "report.html", "cases"}
    assert names <= {p.name for p in out.iterdir()}
    assert set(engine.REPORT_OUTPUTS) == names
    seen = {}

    def runs_and_looks(spec, indices, **kw):
        seen["files"] = {p.name for p in out.iterdir()}
        seen["complete"] = json.loads((out / "campaign.json").read_text())["complete"]
        return (_record(i) for i in indices)

    monkeypatch.setattr(engine, "iterate_runs", runs_and_looks)
    campaign = run_campaign(spec, 2, out, progress=False)
    assert seen == {"files": {"campaign.json", "runs.jsonl"}, "complete": False}
    assert json.loads((out / "campaign.json").read_text())["complete"] is True
    assert len(campaign.records) == 2


def test_resume_accepts_the_campaign_json_it_wrote(tmp_path, monkeypatch):
    _stand_in_runs(monkeypatch)
    spec = _spec(tmp_path)
    run_campaign(spec, 2, tmp_path / "out", progress=False)
    assert run_campaign(spec, 3, tmp_path / "out", resume=True, progress=False).ran == 1


def test_a_ray_task_ray_gives_up_on_is_an_error_record_and_the_rest_arrive():
    class RayError(Exception):
        pass

    class WorkerCrashedError(RayError):
        pass

    def get(ref):
        if ref == VICTIM:
            raise WorkerCrashedError("The worker died unexpectedly while executing this task.\nmore")
        return _record(ref)

    fake = types.SimpleNamespace(
        is_initialized=lambda: True,
        remote=lambda **kw: lambda f: types.SimpleNamespace(remote=lambda spec, i: i),
        put=lambda x: x,
        wait=lambda pending, num_returns: (pending[:1], pending[1:]),
        get=get,
        exceptions=types.SimpleNamespace(RayError=RayError),
    )
    records = list(engine._ray(fake, None, list(range(RUNS)), 2, 1, None))
    assert [r["index"] for r in records] == list(range(RUNS))
    assert records[VICTIM]["error"] == (
        "WorkerCrashedError: The worker died unexpectedly while executing this task."
    )
    assert records[VICTIM]["metrics"] is None


def test_cli_stopped_campaign_says_what_it_kept_and_exits_128_plus_the_signal(tmp_path, monkeypatch, capsys):
    def stopped(*args, **kw):
        raise CampaignInterrupted("out: stopped by SIGTERM after 3 of 8 runs", signal.SIGTERM)

    monkeypatch.setattr(engine, "run_campaign", stopped)
    status = cli.main(["campaign", "robustness", "--runs", "8", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert status == 128 + signal.SIGTERM and err == "gripmpc: out: stopped by SIGTERM after 3 of 8 runs\n"


def test_cli_run_timeout_reaches_the_engine_and_0_means_none(tmp_path, monkeypatch):
    seen = []

    def fake(spec, runs, out, **kw):
        seen.append(kw["run_timeout"])
        raise CampaignInterrupted("x", signal.SIGINT)

    monkeypatch.setattr(engine, "run_campaign", fake)
    cli.main(["campaign", "robustness", "--runs", "2", "--out", str(tmp_path)])
    cli.main(["campaign", "robustness", "--runs", "2", "--out", str(tmp_path), "--run-timeout", "0"])
    cli.main(["campaign", "robustness", "--runs", "2", "--out", str(tmp_path), "--run-timeout", "7.5"])
    assert seen == [600.0, None, 7.5]
