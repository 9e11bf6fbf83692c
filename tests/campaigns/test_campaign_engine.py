"""Campaign engine: a real 4-run local campaign on 2 worker processes (one run crashes on purpose), its files,
its case files re-run by ``gripmpc simulate --scenario``, resume, and the same campaign on a local Ray
instance."""

import json
import subprocess
import sys
import types

import pytest

from gripmpc import cli
from gripmpc.campaigns import engine
from gripmpc.campaigns.engine import RECORD_KEYS, RUN_DEPENDENT_METRICS, run_campaign
from gripmpc.campaigns.report import SUMMARY_KEYS, case_path, write_report
from gripmpc.campaigns.spec import parse_spec

RUNS = 4
# Each valid alone, so the spec's probe (each sampled value on the base) passes them: together they break
# GripMPCConfig's margin < grip_rate_max * dt (0.01 N >= 1 N/s * 1/120 s), which the run's build rejects.
MARGIN = 0.01  # [N]
BAD_RATE = 1.0  # [N/s]


def _crash_spec():
    """A short-duration spec whose first RUNS draws give exactly one run with a grip rate limit the builder
    rejects beside the margin."""
    data = {
        "scenario": {"simulation_duration": 1.2},
        "sample": {
            "baton.mass": {"uniform": [0.6, 1.2]},
            "baton.mu": {"uniform": [0.4, 0.8]},
            "controller.mpc.margin": {"choice": [MARGIN]},
            "controller.mpc.grip_rate_max": {"choice": [300.0, 300.0, 300.0, BAD_RATE]},
        },
    }
    spec = parse_spec(data, source="crash.yaml")
    for seed in range(100):
        draws = [spec.with_seed(seed).draw(i)["controller.mpc.grip_rate_max"] for i in range(RUNS)]
        if draws.count(BAD_RATE) == 1:
            return spec.with_seed(seed), draws.index(BAD_RATE)
    raise AssertionError("no seed below 100 gives exactly one bad run")


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    spec, bad = _crash_spec()
    out = tmp_path_factory.mktemp("local")
    campaign = run_campaign(spec, RUNS, out, workers=2, progress=False)
    written = write_report(spec, campaign, out)
    return types.SimpleNamespace(spec=spec, bad=bad, out=out, campaign=campaign, written=written)


def _comparable(record):
    metrics = record["metrics"]
    if metrics is not None:
        metrics = {k: v for k, v in metrics.items() if k not in RUN_DEPENDENT_METRICS}
    error = record["error"].strip().splitlines()[-1] if record["error"] else None
    return record["index"], record["values"], metrics, record["outcome"], error


def test_runs_jsonl_has_one_record_per_run_with_exact_keys(local):
    lines = (local.out / "runs.jsonl").read_text().splitlines()
    records = sorted((json.loads(line) for line in lines), key=lambda r: r["index"])
    assert [r["index"] for r in records] == list(range(RUNS))
    for r in records:
        assert tuple(r) == RECORD_KEYS
        assert r["values"]["random_seed"] == local.spec.draw(r["index"])["random_seed"]
        assert r["values"]["baton.mass"] == local.spec.draw(r["index"])["baton.mass"]
    good = [r for r in records if r["index"] != local.bad]
    for r in good:
        assert r["error"] is None and r["outcome"] == r["metrics"]["outcome"]
        assert r["metrics"]["baton_mass"] == r["values"]["baton.mass"]  # the plant ran the drawn baton
        assert 0 < r["metrics"]["worker_peak_rss_mb"] < 1536
    assert len({r["metrics"]["worker_pid"] for r in good}) >= 1


def test_a_crashing_run_is_recorded_with_its_traceback_and_the_others_finish(local):
    bad = next(r for r in local.campaign.records if r["index"] == local.bad)
    assert bad["outcome"] is None and bad["metrics"] is None
    assert bad["values"]["controller.mpc.grip_rate_max"] == BAD_RATE
    assert bad["error"].startswith("Traceback") and "GripMPCConfig.margin" in bad["error"]
    others = [r for r in local.campaign.records if r["index"] != local.bad]
    assert len(others) == RUNS - 1 and all(r["error"] is None for r in others)


def test_summary_has_exactly_the_keys_and_counts_the_error(local):
    summary = json.loads((local.out / "summary.json").read_text())
    assert tuple(summary) == SUMMARY_KEYS
    assert summary["runs"] == RUNS and summary["outcomes"]["error"] == 1
    assert sum(summary["outcomes"].values()) == RUNS
    not_ok = sum(1 for r in local.campaign.records if r["error"] or not r["metrics"]["ok"])
    assert summary["failures"] == not_ok and summary["engine"] == "local" and summary["workers"] == 2
    feasibility = json.loads((local.out / "feasibility.json").read_text())
    assert feasibility["feasible"]["runs"] + feasibility["infeasible"]["runs"] == RUNS
    page = (local.out / "report.html").read_text()
    # The outcomes, the failure and infeasibility rates per decile (this campaign has both), the histograms.
    assert page.count("data:image/png;base64,") == 4 and "cases/run_" in page


def test_a_case_file_reproduces_its_run_through_gripmpc_simulate(local, tmp_path, capsys):
    record = next(r for r in local.campaign.records if r["error"] is None)
    case = case_path(local.out, record["index"])
    assert case.is_file()  # at 1.2 s no handover is over: every run failed, so every run has a case
    status = cli.main(["simulate", "--scenario", str(case), "--out", str(tmp_path)])
    assert status == (0 if record["metrics"]["ok"] else 1)
    again = json.loads((tmp_path / "metrics.json").read_text())
    shared = [k for k in again if k in record["metrics"] and k not in RUN_DEPENDENT_METRICS]
    assert len(shared) > 20
    assert {k: again[k] for k in shared} == {k: record["metrics"][k] for k in shared}
    # The crashed run's case fails the same way: a bad value, exit status 2.
    assert (
        cli.main(["simulate", "--scenario", str(case_path(local.out, local.bad)), "--out", str(tmp_path)])
        == 2
    )
    assert "GripMPCConfig.margin" in capsys.readouterr().err


def test_resume_of_a_finished_campaign_runs_nothing(local):
    before = (local.out / "runs.jsonl").read_text()
    again = run_campaign(local.spec, RUNS, local.out, workers=2, resume=True, progress=False)
    assert again.ran == 0 and (local.out / "runs.jsonl").read_text() == before
    assert [_comparable(r) for r in again.records] == [_comparable(r) for r in local.campaign.records]


def test_local_ray_instance_gives_the_same_results(local, tmp_path):
    pytest.importorskip("ray", reason='Ray is not installed: pip install "gripmpc[cluster]"')
    campaign = run_campaign(local.spec, RUNS, tmp_path, workers=2, engine="ray", progress=False)
    assert [_comparable(r) for r in campaign.records] == [_comparable(r) for r in local.campaign.records]
    assert campaign.engine == "ray"


def _stand_in(monkeypatch):
    """Run records in this process with a stand-in simulation; returns the list of simulated indices."""
    calls = []

    def fake_simulate(scenario, tick_timing=False):
        calls.append(scenario.random_seed)
        return types.SimpleNamespace(metrics={"outcome": "transferred", "ok": True})

    monkeypatch.setattr("gripmpc.sim.run.simulate", fake_simulate)
    monkeypatch.setattr(engine, "feasibility", lambda scenario: None)  # the carry check simulates too
    monkeypatch.setattr(
        engine, "iterate_runs", lambda spec, indices, **kw: (engine.run_one(spec, i) for i in indices)
    )
    return calls


def test_progress_off_a_terminal_is_plain_lines_with_the_runs_not_as_expected(tmp_path, monkeypatch, capsys):
    """stderr is not a terminal here (a CI log): one line at the end (the 5 s interval is not reached), no
    carriage-return redraws; the count of runs that did not end as expected is in it (here the odd seeds)."""
    import types

    def simulate(scenario, tick_timing=False):
        ok = scenario.random_seed % 2 == 0
        return types.SimpleNamespace(metrics={"outcome": "transferred" if ok else "dropped", "ok": ok})

    monkeypatch.setattr("gripmpc.sim.run.simulate", simulate)
    monkeypatch.setattr(engine, "feasibility", lambda scenario: None)  # the carry check simulates too
    monkeypatch.setattr(
        engine, "iterate_runs", lambda spec, indices, **kw: (engine.run_one(spec, i) for i in indices)
    )
    spec = parse_spec({"sample": {"baton.mass": {"uniform": [0.5, 1.5]}}}, source="t")
    run_campaign(spec, 5, tmp_path, progress=True)
    odd = sum(spec.draw(i)["random_seed"] % 2 for i in range(5))
    assert 0 < odd < 5  # both kinds of run
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = [line for line in err.splitlines() if line.startswith("campaign:")]
    assert len(lines) == 1 and lines[0].startswith("campaign: 5/5 runs (100 %)")
    assert lines[0].endswith(f", {odd} not as expected")


def test_resume_runs_only_the_missing_indices(tmp_path, monkeypatch):
    calls = _stand_in(monkeypatch)
    spec = parse_spec({"sample": {"baton.mass": {"uniform": [0.5, 1.5]}}}, source="t")
    run_campaign(spec, 5, tmp_path, progress=False)
    assert len(calls) == 5
    lines = (tmp_path / "runs.jsonl").read_text().splitlines()
    kept = [json.loads(line)["index"] for line in lines[:3]]
    (tmp_path / "runs.jsonl").write_text("\n".join(lines[:3]) + "\n" + lines[3][:20])  # killed mid-line
    calls.clear()
    campaign = run_campaign(spec, 5, tmp_path, resume=True, progress=False)
    missing = sorted(set(range(5)) - set(kept))
    assert sorted(calls) == sorted(spec.draw(i)["random_seed"] for i in missing)
    assert campaign.ran == 2 and [r["index"] for r in campaign.records] == list(range(5))
    with pytest.raises(ValueError, match="another campaign"):
        run_campaign(spec.with_seed(9), 5, tmp_path, resume=True, progress=False)
    calls.clear()
    run_campaign(spec, 5, tmp_path, progress=False)  # without --resume: all again
    assert len(calls) == 5


def test_cli_bad_spec_and_missing_ray_exit_2_naming_them(tmp_path, monkeypatch, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("sample:\n  baton_mas: {uniform: [0.5, 1.5]}\n")
    assert cli.main(["campaign", str(bad), "--runs", "2", "--out", str(tmp_path / "o")]) == 2
    assert "unknown scenario field 'baton_mas'" in capsys.readouterr().err
    good = tmp_path / "good.yaml"
    good.write_text("sample:\n  baton.mass: {uniform: [0.5, 1.5]}\n")
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    status = cli.main(["campaign", str(good), "--runs", "2", "--out", str(tmp_path / "r"), "--engine", "ray"])
    assert status == 2 and 'pip install "gripmpc[cluster]"' in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
    assert (
        cli.main(["benchmark", str(good), "--runs", "2", "--out", str(tmp_path / "b"), "--policies", "x"])
        == 2
    )
    assert "unknown policy 'x'" in capsys.readouterr().err


def test_systems_do_not_import_campaigns_and_cli_help_loads_neither_ray_nor_campaigns():
    code = (
        "import sys, gripmpc.sim.run, gripmpc.cli; "
        "print([m for m in ('gripmpc.campaigns', 'ray') if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_worker_runs_the_default_handover_without_loading_torch():
    """A process set up as the local engine's workers (the fork server's preload, then ``_worker_setup``)
    simulates the default handover, its LSTM forecaster included, and never loads torch; where something
    did load torch, ``_worker_setup`` still gives it one thread."""
    code = (
        "import importlib, sys\n"
        "from gripmpc.campaigns import engine\n"
        "for name in engine.FORKSERVER_PRELOAD:\n"
        "    importlib.import_module(name)\n"
        "engine._worker_setup()\n"
        "from gripmpc.sim.run import simulate\n"
        "from gripmpc.sim.scenario import load_scenario\n"
        "s = load_scenario(overrides=['simulation_duration=0.3', 'output.replay=false'])\n"
        "result = simulate(s, tick_timing=False)\n"
        "print(type(result.handles.policy.forecaster).__name__, result.metrics['outcome'],"
        " 'torch' in sys.modules)\n"
        "import torch\n"
        "torch.set_num_threads(2)\n"
        "engine._worker_setup()\n"
        "print(torch.get_num_threads())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["GripForecaster", "kept", "False", "1"]
    assert "gripmpc.models.forecaster" in engine.FORKSERVER_PRELOAD


def test_workers_are_recycled_after_recycle_runs(tmp_path):
    """recycle=1 on 2 workers: a new pool every 2 runs (which of its workers takes which run is the pool's
    business), so the third run comes from a process the first two did not; the campaign must not hang when
    the workers reach their quota (as max_tasks_per_child does on 3.11)."""
    spec = parse_spec(
        {"scenario": {"simulation_duration": 0.2}, "sample": {"baton.mu": {"uniform": [0.4, 0.8]}}},
        source="t",
    )
    campaign = run_campaign(spec, 3, tmp_path, workers=2, recycle=1, progress=False)
    assert all(r["error"] is None for r in campaign.records)
    pid = {r["index"]: r["metrics"]["worker_pid"] for r in campaign.records}
    assert pid[2] not in {pid[0], pid[1]}


def test_a_run_its_giver_ended_well_is_feasible_where_the_carry_check_is_stricter():
    """Robustness run 881: the carry check's gentle giver hands the baton to a marginal pinch that lets it
    fall as the taker withdraws; the campaign's own giver transfers it, and it is still at rest in the
    taker's hand 2 s after the run's end. A giver ended it well, so it is feasible (the rules are asked only
    of the runs that did not end as expected)."""
    from gripmpc.campaigns.spec import feasibility, load_spec

    spec = load_spec("robustness")
    record = engine.run_one(spec, 881)
    assert record["error"] is None and record["outcome"] == "transferred"
    assert record["metrics"]["ok"] and record["metrics"]["feasible"]
    assert record["metrics"]["infeasible_reason"] is None
    # The ablation: the rules alone, as every run was once judged, call it infeasible.
    assert feasibility(spec.scenario_for(881)).startswith("taker_carry:")
