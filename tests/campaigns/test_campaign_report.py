"""Campaign summaries on constructed records: Wilson intervals by hand, counts, percentiles, feasibility, case
choice, paired benchmark differences; and the benchmark's same-draws-per-policy promise with a stand-in
simulation."""

import json
import math
import types

import numpy as np
import pytest

from gripmpc.campaigns import benchmark, engine
from gripmpc.campaigns.report import (
    EXTREMES_PER_METRIC,
    SUMMARY_KEYS,
    case_indices,
    feasibility_split,
    summarize,
    wilson_interval,
)
from gripmpc.campaigns.spec import parse_spec


def _wilson_by_hand(k, n, z=1.959963984540054):
    p = k / n
    centre = (2 * n * p + z**2) / (2 * (n + z**2))
    half = z * math.sqrt(z**2 + 4 * n * p * (1 - p)) / (2 * (n + z**2))
    return centre - half, centre + half


@pytest.mark.parametrize(("k", "n"), [(0, 10), (5, 10), (1, 1000), (999, 1000), (3, 7)])
def test_wilson_interval_matches_the_closed_form(k, n):
    lo, hi = wilson_interval(k, n)
    want = _wilson_by_hand(k, n)
    assert lo == pytest.approx(max(0.0, want[0]), abs=1e-12) and hi == pytest.approx(
        min(1.0, want[1]), abs=1e-12
    )


def test_wilson_interval_known_values_and_errors():
    # 0 of 10: [0, z^2 / (n + z^2)] = [0, 0.2775]; 5 of 10: 0.5 +- 0.2634
    assert wilson_interval(0, 10) == pytest.approx([0.0, 0.27753], abs=1e-5)
    assert wilson_interval(5, 10) == pytest.approx([0.23659, 0.76341], abs=1e-5)
    assert wilson_interval(0, 0) == [0.0, 1.0]
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(3, 2)


def _record(index, outcome, ok=True, feasible=True, error=None, **metrics):
    if error:
        return {"index": index, "values": None, "metrics": None, "outcome": None, "error": error}
    m = {
        "outcome": outcome,
        "ok": ok,
        "feasible": feasible,
        "infeasible_reason": None if feasible else "weak",
    }
    return {
        "index": index,
        "values": {"seed": index},
        "metrics": {**m, **metrics},
        "outcome": outcome,
        "error": None,
    }


def test_summary_counts_failures_outcomes_and_percentiles():
    slips = np.arange(1.0, 101.0)  # 1 .. 100 mm
    records = [
        _record(i, "transferred", max_slip_mm=float(s), worker_pid=1234) for i, s in enumerate(slips[:97])
    ]
    records += [
        _record(97, "dropped", ok=False, max_slip_mm=98.0),
        _record(98, "kept", ok=False, max_slip_mm=None),
    ]
    records += [_record(99, None, error="Traceback ...\nValueError: bad")]
    summary = summarize(records, wall_s=20.0, engine="local", workers=2)
    assert tuple(summary) == SUMMARY_KEYS
    assert summary["runs"] == 100 and summary["failures"] == 3 and summary["failure_rate"] == 0.03
    assert summary["outcomes"] == {"dropped": 1, "error": 1, "kept": 1, "transferred": 97}
    assert summary["failure_rate_ci95"] == wilson_interval(3, 100)
    slip = summary["metrics"]["max_slip_mm"]  # over the 98 runs that have it: 1 .. 98
    assert slip["median"] == 49.5 and slip["max"] == 98.0
    assert slip["p90"] == pytest.approx(np.percentile(np.arange(1.0, 99.0), 90))
    assert "worker_pid" not in summary["metrics"] and "ok" not in summary["metrics"]
    assert summary["runs_per_s"] == 5.0
    json.dumps(summary)  # JSON-ready


def test_feasible_split_keeps_every_run_and_cases_cover_failures_and_extremes():
    records = [_record(i, "transferred", taker_pull_peak_n=float(i)) for i in range(10)]
    records[2] = _record(2, "dropped", ok=False, feasible=False, taker_pull_peak_n=0.0)
    feasible, infeasible = feasibility_split(records)
    assert [r["index"] for r in infeasible] == [2] and len(feasible) == 9
    # failures (2) and the largest pull peaks (9, 8, 7)
    assert case_indices(records) == sorted({2, *range(10 - EXTREMES_PER_METRIC, 10)})


def test_the_report_says_why_each_run_is_not_feasible(tmp_path):
    from gripmpc.campaigns.report import write_report

    records = [_record(i, "transferred", max_slip_mm=0.01 * i) for i in range(4)]
    records[1] = _record(1, "dropped", ok=False, feasible=False, max_slip_mm=0.0)
    records[1]["metrics"]["infeasible_reason"] = "its hand alone <dropped it> during its withdrawal"
    records[3] = _record(3, "transferred", feasible=False, max_slip_mm=0.0)
    campaign = engine.Campaign(records=records, wall_s=1.0, ran=4, engine="local", workers=1)
    write_report(parse_spec({}, source="t"), campaign, tmp_path)
    page = (tmp_path / "report.html").read_text()
    start = page.index("why it is not feasible")
    table = page[start : page.index("</table>", start)]
    reason = "its hand alone &lt;dropped it&gt; during its withdrawal"
    assert f"<td>1</td><td>dropped</td><td>{reason}</td>" in table
    assert "<td>3</td><td>transferred</td><td>weak</td>" in table
    assert "<td>0</td><td>transferred</td>" not in table  # a feasible run is not listed


def test_paired_difference_median_and_bootstrap_interval():
    a = [10.0, 12.0, None, 15.0, 11.0]
    b = [9.0, 9.0, 3.0, 14.0, None]
    d = benchmark.paired_difference(a, b)
    assert d["pairs"] == 3 and d["median"] == 1.0  # differences 1, 3, 1
    assert 1.0 <= d["ci95"][0] <= d["ci95"][1] <= 3.0
    assert benchmark.paired_difference([None], [1.0]) == {"median": None, "ci95": [None, None], "pairs": 0}


def test_benchmark_runs_the_same_draws_for_every_policy(tmp_path, monkeypatch):
    """A stand-in simulation (pull = 10 x mass, +2 N for hold) in this process: the paired median must be 2 N
    for hold and 0 for threshold, which holds only if both policies saw the same baton in each run."""
    seen = []

    def fake_simulate(scenario, tick_timing=False):
        seen.append((scenario.release_policy, scenario.seed, scenario.baton_mass))
        pull = 10 * scenario.baton_mass + (2.0 if scenario.release_policy == "hold" else 0.0)
        ok = scenario.release_policy != "hold"
        metrics = {"outcome": "transferred" if ok else "stuck", "ok": ok, "taker_pull_peak_n": pull}
        return types.SimpleNamespace(metrics=metrics)

    monkeypatch.setattr("gripmpc.systems.run.simulate", fake_simulate)
    monkeypatch.setattr(
        engine, "iterate_runs", lambda spec, indices, **kw: (engine.run_one(spec, i) for i in indices)
    )
    spec = parse_spec({"sample": {"baton_mass": {"uniform": [0.5, 1.5]}}}, source="t")
    result = benchmark.run_benchmark(spec, ["lstm", "threshold", "hold"], 6, tmp_path, progress=False)
    by_policy = {p: [(s, m) for q, s, m in seen if q == p] for p in ("lstm", "threshold", "hold")}
    assert by_policy["lstm"] == by_policy["threshold"] == by_policy["hold"] and len(by_policy["lstm"]) == 6
    pull = result["paired"]["taker_pull_peak_n"]
    assert pull["hold"]["median"] == pytest.approx(2.0) and pull["threshold"]["median"] == 0.0
    assert result["policies"]["hold"]["failures"] == 6 and result["policies"]["lstm"]["failures"] == 0
    assert result["policies"]["lstm"]["metrics"]["taker_pull_peak_n"]["median"] > 0
    assert json.loads((tmp_path / "benchmark.json").read_text()) == result
    assert "| hold | 6 |" in (tmp_path / "benchmark.md").read_text()
    assert (tmp_path / "benchmark.png").stat().st_size > 0
    for name in ("lstm", "threshold", "hold"):
        assert (tmp_path / name / "report.html").is_file()


def test_benchmark_rejects_unknown_or_missing_default_policy(tmp_path):
    spec = parse_spec({}, source="t")
    with pytest.raises(ValueError, match="unknown policy 'grab'"):
        benchmark.run_benchmark(spec, ["lstm", "grab"], 2, tmp_path)
    with pytest.raises(ValueError, match="default policy 'lstm'"):
        benchmark.run_benchmark(spec, ["hold", "ramp"], 2, tmp_path)
