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
        "values": {"random_seed": index},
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
        seen.append((scenario.controller.release_policy, scenario.random_seed, scenario.baton.mass))
        pull = 10 * scenario.baton.mass + (2.0 if scenario.controller.release_policy == "hold" else 0.0)
        ok = scenario.controller.release_policy != "hold"
        metrics = {"outcome": "transferred" if ok else "stuck", "ok": ok, "taker_pull_peak_n": pull}
        return types.SimpleNamespace(metrics=metrics)

    monkeypatch.setattr("gripmpc.sim.run.simulate", fake_simulate)
    monkeypatch.setattr(
        engine, "iterate_runs", lambda spec, indices, **kw: (engine.run_one(spec, i) for i in indices)
    )
    spec = parse_spec({"sample": {"baton.mass": {"uniform": [0.5, 1.5]}}}, source="t")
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


def _section(page: str, key: str) -> str:
    """The HTML of report.html's section ``key``."""
    start = page.index(f'<section id="{key}">')
    return page[start : page.index("</section>", start)]


def _rows(html_text: str) -> list[list[str]]:
    """The cells of every body row of the tables in ``html_text``."""
    import re

    rows = re.findall(r"<tr>((?:<td>.*?</td>)+)</tr>", html_text)
    return [re.findall(r"<td>(.*?)</td>", row) for row in rows]


def _report(records, tmp_path, sample=None) -> str:
    from gripmpc.campaigns.report import write_report

    campaign = engine.Campaign(records=records, wall_s=2.0, ran=len(records), engine="local", workers=2)
    write_report(parse_spec({"sample": sample or {}}, source="t"), campaign, tmp_path)
    return (tmp_path / "report.html").read_text()


def test_the_outcomes_table_shares_and_intervals_are_over_the_feasible_runs_only(tmp_path):
    """6 feasible runs (5 transferred, 1 dropped) and 4 not feasible (all dropped): dropped is 1 of 6 = 16.7 %
    of the feasible runs (Wilson by hand), not 5 of 10; the 4 are counted in their own column."""
    records = [_record(i, "transferred") for i in range(5)]
    records += [_record(5, "dropped", ok=False)]
    records += [_record(i, "dropped", ok=False, feasible=False) for i in range(6, 10)]
    page = _report(records, tmp_path)
    rows = {row[0]: row[1:] for row in _rows(_section(page, "outcomes"))}
    lo, hi = _wilson_by_hand(1, 6)
    assert rows["dropped"] == ["1", f"{1 / 6:.1%}", f"[{lo:.1%}, {hi:.1%}]", "4"]
    lo, hi = _wilson_by_hand(5, 6)
    assert rows["transferred"] == ["5", f"{5 / 6:.1%}", f"[{lo:.1%}, {hi:.1%}]", "0"]
    lo, hi = _wilson_by_hand(1, 6)
    assert (
        f"6 feasible runs; failures among them (not the expected outcome, or an error): 1, 16.7% [{lo:.1%}, "
        in page
    )
    assert page.count("<h2>") == len(set(page.split("<h2>")[1:]))  # no section twice


def test_the_worst_runs_are_failures_ranked_by_what_makes_each_bad(tmp_path):
    records = [_record(0, "transferred", max_slip_mm=50.0)]  # the largest slip, but it ended as expected
    records += [_record(1, "dropped", ok=False, lowest_baton_drop_m=0.5)]
    records += [_record(2, "yanked", ok=False, max_slip_mm=30.0)]
    records += [_record(3, "dropped", ok=False, lowest_baton_drop_m=1.9)]
    records += [_record(4, None, error="Traceback ...\nRuntimeError: solver failed")]
    records += [_record(5, "dropped", ok=False, feasible=False, lowest_baton_drop_m=2.0)]
    records += [_record(6, "sunk", ok=False, taker_slip_mm=12.0)]
    page = _report(records, tmp_path)
    worst = _section(page, "worst")
    rows = _rows(worst)
    assert [row[0] for row in rows] == ["4", "3", "1", "2", "6"]  # run 5 is not feasible: listed apart
    assert [row[2] for row in rows] == [
        "RuntimeError: solver failed",
        "fell 1.9 m",
        "fell 0.5 m",
        "slid 30 mm through the giver&#x27;s fingers",
        "slid 12 mm in the taker&#x27;s hand",
    ]
    assert "5 feasible runs did not end in the expected outcome" in worst
    assert "1 run that is not feasible did not end as expected either" in worst
    extreme = _rows(_section(page, "extreme"))
    assert ["max_slip_mm", "0", "50", "transferred", "yes"] == extreme[0][:5]  # ranked by the metric


def test_sections_with_nothing_in_them_say_so_in_one_line(tmp_path):
    """8 runs, all feasible and as expected: no empty table, 'none' and the 0-of-8 upper bound instead."""
    records = [_record(i, "transferred", max_slip_mm=0.1 * i) for i in range(8)]
    for r in records:
        r["values"]["baton.mass"] = 0.5 + 0.1 * r["index"]
    page = _report(records, tmp_path, sample={"baton.mass": {"uniform": [0.5, 1.5]}})
    assert "<p>none: every one of the 8 runs is feasible.</p>" in _section(page, "not-feasible")
    assert "<p>none: every one of the 8 feasible runs ended in its expected outcome.</p>" in _section(
        page, "worst"
    )
    bound = _wilson_by_hand(0, 8)[1]  # 3.84 / (8 + 3.84) = 32.4 %
    where = _section(page, "where-failures")
    assert f"<p>no failures in 8 feasible runs, 95 % upper bound {bound:.1%}.</p>" in where
    assert "<img" not in where and "<table" not in where  # no panel of zeros
    assert (
        "<p>none: every one of the 8 runs is feasible; the rate of runs that are not is below 32.4% (95 % "
        "upper bound).</p>" in _section(page, "where-not-feasible")
    )
    tables = page.split("<table>")[1:]
    assert tables and all("<td>" in t.split("</table>")[0] for t in tables)  # no table without a row


def test_the_failure_rate_per_decile_shows_where_the_failures_are(tmp_path):
    """100 runs of baton masses 0.30 .. 2.00 kg: the 5 heaviest fail, so the top decile holds 5 of its 10 runs
    and the other nine none; mu, drawn independently, spreads them."""
    masses = np.linspace(0.3, 2.0, 100)
    rng = np.random.default_rng(0)
    records = []
    for i, m in enumerate(masses):
        r = _record(i, "dropped" if i >= 95 else "transferred", ok=i < 95, feasible=i != 3)
        r["values"].update({"baton.mass": float(m), "baton.mu": float(rng.uniform(0.35, 0.9))})
        records.append(r)
    sample = {"baton.mass": {"uniform": [0.3, 2.0]}, "baton.mu": {"uniform": [0.35, 0.9]}}
    page = _report(records, tmp_path, sample=sample)
    where = _section(page, "where-failures")
    rows = {row[0]: row for row in _rows(where)}
    import re

    cells = re.findall(r">(\d+/\d+)</span>", rows["baton.mass"][1])
    assert cells == [
        "0/9",
        *["0/10"] * 8,
        "5/10",
    ]  # run 3 is not feasible: 9 feasible runs in the first decile
    assert rows["baton.mass"][2].startswith("1.83–2: 5/10, 50% ")
    assert list(rows)[0] == "baton.mass"  # the field whose worst bin is worst comes first
    assert "<img" in where
    infeasible = {row[0]: row for row in _rows(_section(page, "where-not-feasible"))}
    assert re.findall(r">(\d+/\d+)</span>", infeasible["baton.mass"][1]) == ["1/10", *["0/10"] * 9]


def test_field_bins_of_few_values_and_of_unset_fields():
    from gripmpc.campaigns.report import field_bins, rates_by_bin

    records = [_record(i, "transferred", ok=i % 2 == 0) for i in range(6)]
    for r, q in zip(records, [0.0, 0.05, 0.05, 0.1, None, None], strict=True):
        r["values"]["sensor.quantization"] = q
    bins = field_bins(records, "sensor.quantization")
    assert bins.labels == ("0", "0.05", "0.1", "unset") and bins.edges is None and bins.unset
    assert bins.of == {0: 0, 1: 1, 2: 1, 3: 2, 4: 3, 5: 3}
    assert rates_by_bin(bins, records, lambda r: not r["metrics"]["ok"]) == [(0, 1), (1, 2), (1, 1), (1, 2)]


def test_the_bins_of_a_skewed_field_are_its_deciles_not_equal_widths():
    """100 values (i / 100)^4: most lie near 0, yet each of the ten bins holds ten runs (equal widths would
    put 56 in the first)."""
    from gripmpc.campaigns.report import field_bins, rates_by_bin

    records = [_record(i, "transferred") for i in range(100)]
    for r in records:
        r["values"]["sensor.noise_std"] = (r["index"] / 100) ** 4
    bins = field_bins(records, "sensor.noise_std")
    assert [n for _, n in rates_by_bin(bins, records, lambda r: False)] == [10] * 10
    tenth = 0.1 * 0.09**4 + 0.9 * 0.10**4  # the 10 % quantile: between the 10th and 11th smallest values
    assert bins.labels[0] == f"0–{tenth:.3g}" and len(bins.edges) == 11


def test_benchmark_counts_failures_among_feasible_runs_and_the_others_apart(tmp_path, monkeypatch, capsys):
    """Runs whose taker grips 5 N (it cannot hold the 0.8 kg baton: not feasible) drop the baton under every
    policy; lstm fails none of the feasible runs, hold all of them. The table and the summary say 0 and N
    among the feasible runs and list the others apart, as each policy's feasibility.json does."""

    def fake_simulate(scenario, tick_timing=False):
        weak = scenario.taker.human.grip_strength < 10
        outcome = (
            "dropped"
            if weak
            else ("stuck" if scenario.controller.release_policy == "hold" else "transferred")
        )
        return types.SimpleNamespace(metrics={"outcome": outcome, "ok": outcome == "transferred"})

    monkeypatch.setattr("gripmpc.sim.run.simulate", fake_simulate)
    monkeypatch.setattr(
        engine, "iterate_runs", lambda spec, indices, **kw: (engine.run_one(spec, i) for i in indices)
    )
    spec_file = tmp_path / "weak.yaml"
    spec_file.write_text("sample:\n  taker.human.grip_strength: {choice: [5.0, 60.0]}\n")
    from gripmpc.cli import main

    out = tmp_path / "bench"
    argv = ["benchmark", str(spec_file), "--runs", "8", "--out", str(out), "--policies", "lstm,hold"]
    assert main(argv) == 0
    result = json.loads((out / "benchmark.json").read_text())
    weak = sum(
        parse_spec({"sample": {"taker.human.grip_strength": {"choice": [5.0, 60.0]}}})
        .draw(i)
        .get("taker.human.grip_strength")
        == 5.0
        for i in range(8)
    )
    assert 0 < weak < 8
    feasible = 8 - weak
    assert result["feasible"]["lstm"]["failures"] == 0 and result["feasible"]["hold"]["failures"] == feasible
    assert result["policies"]["lstm"]["failures"] == weak  # all runs: the weak takers' drops would count
    assert result["infeasible"]["hold"]["runs"] == weak
    reason = (
        "taker_grip: the taker's strongest grip, … N per finger at mu …, holds … N in friction (… N with the "
        "pads' …% allowance), less than the baton's … N weight"
    )
    assert result["infeasible"]["lstm"]["reasons"] == {reason: weak}
    md = (out / "benchmark.md").read_text()
    lo, hi = _wilson_by_hand(0, feasible)
    assert f"| lstm | {feasible} | 0 | 0.0% [{max(lo, 0):.1%}, {hi:.1%}] | 0 | {feasible} | {weak} |" in md
    printed, err = capsys.readouterr()
    lines = printed.splitlines()
    assert lines[0] == f"benchmark spec {spec_file}, seed 0: 8 runs per policy"
    assert lines[2].split() == [
        "lstm",
        str(feasible),
        "0",
        "0.0",
        "%",
        "[0.0",
        "%,",
        f"{100 * hi:.1f}",
        "%]",
        str(weak),
    ]
    assert lines[4] == f"not feasible (the same runs for every policy): {weak} {reason}"
    assert lines[5] == f"wrote {out}/: benchmark.md, benchmark.json, benchmark.png"
    # the progress lines say which policy runs (stderr is no terminal here: plain lines, now and then and
    # one at the end of each policy)
    progress = [line for line in err.splitlines() if line.startswith("campaign")]
    assert list(dict.fromkeys(line.split(":")[0] for line in progress)) == [
        "campaign (policy lstm, 1 of 2)",
        "campaign (policy hold, 2 of 2)",
    ]
    assert progress[-1].split(": ")[1].startswith("8/8 runs (100 %), ")
    assert progress[-1].endswith(", 8 not as expected")  # the engine's count: every run of hold


def test_the_benchmark_failure_panel_shows_its_bars(tmp_path):
    """2 of 94 and 0 of 94 feasible runs fail: the panel's scale follows the intervals (not 0..1), so the bar
    of 2 % is drawn (red pixels), and each bar is labelled with its count."""
    from gripmpc.campaigns.benchmark import _plot

    def summary(k, n):
        from gripmpc.campaigns.report import wilson_interval

        return {"runs": n, "failures": k, "failure_rate": k / n, "failure_rate_ci95": wilson_interval(k, n)}

    result = {
        "default_policy": "lstm",
        "policies": {"lstm": {}, "hold": {}},
        "feasible": {"lstm": summary(2, 94), "hold": summary(0, 94)},
        "infeasible": {"lstm": {"runs": 6}, "hold": {"runs": 6}},
        "paired": {"taker_pull_peak_n": {"hold": {"median": 1.0, "ci95": [0.5, 1.5], "pairs": 94}}},
    }
    _plot(result, tmp_path / "benchmark.png")
    from PIL import Image

    rgb = np.asarray(Image.open(tmp_path / "benchmark.png").convert("RGB")).astype(int)
    left = rgb[:, : rgb.shape[1] // 2]
    red = (left[..., 0] > 180) & (left[..., 1] < 130) & (left[..., 2] < 130)
    assert red.sum() > 3000, red.sum()  # the 2 % bar: 7319 px here; on a 0-100 % scale, 588


def test_the_feasibility_rule_reads_word_for_word_and_lists_each_infeasible_reason():
    from gripmpc.campaigns.report import feasibility_report

    records = [_record(0, "transferred"), _record(1, "dropped", ok=False, feasible=False)]
    campaign = engine.Campaign(records=records, wall_s=1.0, ran=2, engine="local", workers=1)
    report = feasibility_report(records, campaign)
    assert report["rule"] == (
        "feasible: the run ended as expected; or else the taker's grip holds the baton alone (2 mu "
        "grip_strength x 1.11 >= m g), the giver's grip_max does (2 mu grip_max / safety_factor >= m g), "
        "and, its hand alone carries the baton through its withdrawal (gripmpc.sim.carry_check)"
    )
    assert report["infeasible_reasons"] == {"1": "weak"}
    assert report["feasible"]["runs"] == 1 and report["infeasible"]["runs"] == 1


def test_a_reason_class_leaves_out_the_numbers():
    from gripmpc.campaigns.report import reason_class

    assert reason_class("taker's grip holds 7.9 N < weight 9.8 N") == "taker's grip holds … N < weight … N"
    assert reason_class("1e-3 s, -2 and .5") == "… s, … and …"


def test_the_worst_measure_of_an_error_an_unknown_outcome_and_a_metric_that_is_no_number():
    """An error: its traceback's last line, worst of all (inf). An outcome without a measure, a NaN or a
    boolean metric: least bad (-inf), no words."""
    from gripmpc.campaigns.report import worst_measure

    error = _record(
        0, None, error="Traceback (most recent call last):\n  File x\nRuntimeError: solver failed\n"
    )
    assert worst_measure(error) == (math.inf, "RuntimeError: solver failed")
    assert worst_measure(_record(1, "odd", ok=False)) == (-math.inf, "")
    assert worst_measure(_record(2, "yanked", ok=False, max_slip_mm=math.nan)) == (-math.inf, "")
    assert worst_measure(_record(3, "yanked", ok=False, max_slip_mm=True)) == (-math.inf, "")
    assert worst_measure(_record(4, "yanked", ok=False, max_slip_mm=3)) == (
        3.0,
        "slid 3 mm through the giver's fingers",
    )


def test_field_bins_of_exactly_ten_values_an_inner_edge_and_a_mixed_field():
    """Ten distinct values (as many as bins): by value, not by quantile. Eleven, 0..10: deciles with edges at
    the integers, each value on an edge in the bin that edge opens (the last closes the top bin). A field of
    numbers and words: by value as words ("0.5" and "x"), the number found by its text."""
    from gripmpc.campaigns.report import field_bins

    ten = [_record(i, "transferred") for i in range(10)]
    for r in ten:
        r["values"]["mu"] = float(r["index"])
    bins = field_bins(ten, "mu")
    assert bins.edges is None and bins.labels == tuple(str(i) for i in range(10))
    eleven = [_record(i, "transferred") for i in range(11)]
    for r in eleven:
        r["values"]["mu"] = float(r["index"])
    bins = field_bins(eleven, "mu")
    assert bins.edges == pytest.approx([float(i) for i in range(11)], abs=1e-12) and len(bins.labels) == 10
    on_an_edge = [i for i in range(11) if float(i) in bins.edges]  # the quantiles that come out exact
    assert len(on_an_edge) >= 7 and {i: bins.of[i] for i in on_an_edge} == {i: min(i, 9) for i in on_an_edge}
    mixed = [_record(i, "transferred") for i in range(3)]
    for r, v in zip(mixed, [0.5, "x", 0.5], strict=True):
        r["values"]["taker"] = v
    bins = field_bins(mixed, "taker")
    assert bins.labels == ("0.5", "x") and bins.of == {0: 0, 1: 1, 2: 0} and bins.edges is None


def test_the_outcome_rows_go_from_the_best_outcome_to_the_worst_and_say_nothing_without_feasible_runs():
    from gripmpc.campaigns.report import case_path, outcome_rows, worst_runs

    names = ["dropped", "odd", "transferred", "kept", "error", "stuck", "yanked", "sunk", "another"]
    records = [
        _record(i, n, ok=n == "transferred") if n != "error" else _record(i, None, error="x\nE: y")
        for i, n in enumerate(names)
    ]
    rows = outcome_rows(records, [])
    order = ["transferred", "kept", "stuck", "sunk", "yanked", "dropped", "error", "another", "odd"]
    assert [row[0] for row in rows] == order
    assert rows[0][1:] == [1, f"{1 / 9:.1%}", "[{:.1%}, {:.1%}]".format(*wilson_interval(1, 9)), 0]
    none = outcome_rows([], records[:2])
    assert none == [["dropped", 0, "", "", 1], ["odd", 0, "", "", 1]]
    # the worst runs: by severity, then the outcomes the severity scale does not know (by index)
    assert [r["index"] for r in worst_runs(records)] == [4, 0, 6, 7, 5, 3, 1, 8]
    assert case_path("out", 17).as_posix() == "out/cases/run_00017.yaml"


def test_a_wilson_interval_of_all_successes_ends_at_one_not_past_it():
    """k = n: the upper end is 1 in exact arithmetic; in floats it comes out a hair above 1 for some n
    (16 of 16, 40 of 40): clipped to 1, as a share must be."""
    for n in (16, 40, 46):
        centre_plus_half = wilson_interval(n, n)[1]
        assert centre_plus_half == 1.0
        assert wilson_interval(0, n)[0] == 0.0


def test_the_summary_of_no_runs_of_a_resumed_campaign_and_of_no_wall_time():
    """No runs: failure rate 0, interval [0, 1]. A resumed campaign: runs_per_s counts the runs simulated
    (``ran``), not the records (4 runs in 2 s of 10 records: 2 runs/s); half a second: 8 runs/s; no wall
    time: no rate. The p99 of 1..100 is numpy's 99.01, not the maximum."""
    empty = summarize([], wall_s=0.0, engine="local", workers=1)
    assert empty["failure_rate"] == 0.0 and empty["failure_rate_ci95"] == [0.0, 1.0]
    assert empty["runs_per_s"] is None and empty["metrics"] == {}
    records = [_record(i, "transferred", max_slip_mm=float(i + 1)) for i in range(10)]
    assert summarize(records, wall_s=2.0, engine="ray", workers=4, ran=4)["runs_per_s"] == 2.0
    assert summarize(records, wall_s=0.5, engine="ray", workers=4, ran=4)["runs_per_s"] == 8.0
    hundred = [_record(i, "transferred", max_slip_mm=float(i + 1)) for i in range(100)]
    p99 = summarize(hundred, wall_s=1.0, engine="local", workers=1)["metrics"]["max_slip_mm"]["p99"]
    assert p99 == pytest.approx(99.01, abs=1e-9)


def test_the_line_for_no_hits_by_hand():
    from gripmpc.campaigns.report import none_hit_line

    bound = _wilson_by_hand(0, 8)[1]
    assert none_hit_line("failures", 8) == f"no failures in 8 runs, 95 % upper bound {bound:.1%}"
    assert (
        none_hit_line("drops", 8, "feasible runs")
        == f"no drops in 8 feasible runs, 95 % upper bound {bound:.1%}"
    )
