"""The benchmarks' target check, their results pipeline (``benchmarks/run_all.py``) and the committed results.

The heavy benchmarks themselves are not run here, and no test asserts on a timing (timing belongs to
benchmarks, not tests): the target check is fed constructed figures, each script's ``--help`` is read in a
subprocess, run_all runs a fake benchmark and the smallest real one, and the committed docs/results are
checked to be their JSON rendered, with deterministic figures recomputed where that is cheap.
"""

import io
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

from targets import Target, check_targets  # noqa: E402  (benchmarks/targets.py)

SCRIPTS = sorted(BENCHMARKS.glob("bench_*.py"))


def _check(targets, check=True):
    out = io.StringIO()
    status = check_targets(targets, check=check, out=out)
    return status, out.getvalue().splitlines()


def test_all_targets_met_exit_0_with_one_line_each():
    status, lines = _check(
        [
            Target("real-time factor", 7.2, ">=", 5.0, "x real time"),
            Target("tick p99", 450.0, "<=", 1000.0, "µs"),
        ]
    )
    assert status == 0
    assert lines[0] == "target real-time factor: 7.2 x real time (target >= 5 x real time): met"
    assert lines[1] == "target tick p99: 450 µs (target <= 1000 µs): met"
    assert lines[2] == "targets: 2 of 2 met"


def test_one_missed_target_exits_1_and_is_named():
    status, lines = _check(
        [Target("real-time factor", 7.2, ">=", 5.0), Target("tick p99", 1200.0, "<=", 1000.0, "µs")]
    )
    assert status == 1
    assert lines[1] == "target tick p99: 1200 µs (target <= 1000 µs): MISSED"
    assert lines[2] == "targets: 1 of 2 met"


def test_without_check_a_miss_is_reported_but_exits_0():
    status, lines = _check([Target("training time", 160.0, "<", 150.0, "s")], check=False)
    assert status == 0 and lines[0].endswith("MISSED")


@pytest.mark.parametrize(
    ("value", "op", "bound", "met"),
    [
        (150.0, "<", 150.0, False),  # strict: equal misses
        (150.0, "<=", 150.0, True),
        (5.0, ">=", 5.0, True),
        (5.0, ">", 5.0, False),
        (4.99, ">=", 5.0, False),
        (float("nan"), "<=", 1e3, False),  # nothing measured never meets a target
        (float("nan"), ">=", 0.0, False),
    ],
)
def test_bounds_by_operator(value, op, bound, met):
    target = Target("x", value, op, bound)
    assert target.met is met
    assert _check([target])[0] == (0 if met else 1)
    assert target.as_dict()["met"] is met


def test_bad_operator_and_no_targets_raise():
    with pytest.raises(ValueError, match="op"):
        Target("x", 1.0, "=<", 2.0)
    with pytest.raises(ValueError, match="targets"):
        check_targets([])


def test_there_are_benchmarks():
    assert {p.stem for p in SCRIPTS} >= {
        "bench_handover",
        "bench_controller_tick",
        "bench_mpc",
        "bench_forecaster",
        "bench_training",
    }


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_every_benchmark_offers_check_and_json(script):
    out = subprocess.run(
        [sys.executable, str(script), "--help"], capture_output=True, text=True, check=True, timeout=120
    ).stdout
    # argparse's option list, not the docstring's usage lines: "  --check   exit with status 1 ..."
    assert re.search(r"^\s+--check\s+exit with status 1", out, re.MULTILINE), out
    assert re.search(r"^\s+--json OUT\s", out, re.MULTILINE), out


def test_the_release_bound_regenerates_the_handovers_and_with_the_true_traits_times_each_release_exactly():
    import bench_release_bound as bound
    import numpy as np

    from gripmpc.data import synthetic
    from gripmpc.data.rpl import GIVER_FILE

    config = synthetic.SynthConfig(per_set=6, masses=(0.8, 1.4), seed=0)
    rng = np.random.default_rng(0)
    for args in ((12, 1, False, 0, None), (13, 2, True, 3, 1.4)):
        rec = bound.regenerate(config, *args)
        written = synthetic.synthesize_handover(config, *args)[GIVER_FILE]
        np.testing.assert_array_equal(rec.grip, -written[:, 2])
        e = np.arange(-30, 37, 6)
        tau_e, tau_o = rec.tau_zero + e / 120.0, rec.tau_zero + np.full(e.size, -60) / 120.0
        horizon = tau_e[:, None] + np.arange(bound.HORIZON)[None, :] / 120.0
        actual = bound.release_steps(np.interp(horizon, rec.tau, rec.grip))
        ranges = ((-30 / 120, 36 / 120), (-150 / 120, -32 / 120))

        def true_traits(config, trial, rng, rec=rec):
            return rec.trial.anticipation, rec.trial.release_share

        exact = bound.oracle_release_steps(config, rec, tau_e, tau_o, 2, *ranges, rng, traits=true_traits)
        np.testing.assert_array_equal(exact, actual)
        # Blind to the two traits, the oracle errs (the figure the benchmark reports is over many windows).
        blind = bound.oracle_release_steps(config, rec, tau_e, tau_o, 50, *ranges, rng)
        assert np.all(np.isfinite(blind)) and np.any(np.abs(blind - actual) >= 2)


def test_the_release_bound_by_hand():
    import bench_release_bound as bound
    import numpy as np

    # Every draw agrees on each window: a forecaster with that knowledge hits every release exactly.
    assert bound.coverage_bound_steps(np.array([[5.0, 9.0], [5.0, 9.0]]))[0] == 0
    # Draws spread evenly over ten steps: an interval of 2 d + 1 steps holds half of them from d = 2 on.
    spread = np.repeat(np.arange(10.0), 3)[:, None]
    d, shares = bound.coverage_bound_steps(spread)
    assert d == 2 and shares == [0.1, 0.3, 0.5]
    # Draws that could not have given the window (NaN) and releases beyond the horizon do not count.
    mixed = np.array([[3.0], [np.nan], [70.0], [3.0]])
    assert bound.coverage_bound_steps(mixed) == (0, [1.0])


# ------------------------------------------------------------------------------ run_all, headers and results

REPO = BENCHMARKS.parent
RESULTS = REPO / "docs" / "results"
FAKE = """
import sys
sys.path.insert(0, {benchmarks!r})
from machine import BenchRun, bench_parser
from targets import Target

parser = bench_parser("a fake benchmark")
parser.add_argument("--runs", type=int, default=5)
parser.add_argument("--fail", action="store_true")
args = parser.parse_args()
run = BenchRun(args)
if args.fail:
    raise RuntimeError("the fake benchmark failed on purpose")
values = [1.5 * (i + 1) for i in range(args.runs)]
print("run  value")
targets = [Target("total", sum(values), ">=", 3.0, "N")]
raise SystemExit(run.finish({{"runs": args.runs, "total": sum(values)}}, targets))
"""


@pytest.fixture
def fake_job(tmp_path):
    import run_all

    script = tmp_path / "bench_fake.py"
    script.write_text(FAKE.format(benchmarks=str(BENCHMARKS)))
    return run_all.Job(
        "fake", str(script), ("--runs", "5"), ("--runs", "2"), "quick: 2 runs", "a fake benchmark"
    )


def _git(*args, cwd=REPO) -> str:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=True).stdout.strip()


def test_run_all_runs_a_quick_benchmark_and_writes_its_header_tables_and_index(tmp_path, fake_job):
    import datetime as dt
    import json
    import os
    from importlib.metadata import version

    import machine
    import numpy as np
    import run_all

    out = tmp_path / "results"
    assert run_all.main(["--quick", "--out", str(out)], jobs=(fake_job,)) == 0
    data = json.loads((out / "fake.json").read_text())
    assert data["runs"] == 2 and data["total"] == 1.5 + 3.0  # the quick arguments, not the full ones
    h = data["header"]
    assert h["commit"] == _git("rev-parse", "--short=12", "HEAD") and isinstance(h["dirty"], bool)
    date = dt.datetime.strptime(h["date"], "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=dt.UTC)
    assert abs((dt.datetime.now(dt.UTC) - date).total_seconds()) < 120
    assert (h["cpu"], h["cores"]) == (machine._cpu_model(), os.cpu_count())
    assert h["load_before"] >= 0 and h["load_after"] >= 0
    assert (h["python"], h["numpy"], h["drake"]) == (
        machine.platform.python_version(),
        np.__version__,
        version("drake"),
    )
    assert h["command"] == f"python {fake_job.script} --runs 2 --json {out / 'fake.json'}"
    assert data["run_all"] == {
        "command": f"python benchmarks/run_all.py --quick --out {out}",
        "quick": True,
        "label": "quick: 2 runs",
        "elapsed_s": data["run_all"]["elapsed_s"],
        "title": "a fake benchmark",
        "plot": None,
    }
    assert data["targets"] == [
        {"name": "total", "value": 4.5, "op": ">=", "bound": 3.0, "unit": "N", "met": True}
    ]
    md = (out / "fake.md").read_text().splitlines()
    assert md[0] == "# fake: a fake benchmark"
    line = md[2]
    assert line.startswith(f"commit {h['commit']}") and f"{h['cpu']}, {h['cores']} cores" in line
    assert f"load {h['load_before']:.2f} → {h['load_after']:.2f}" in line and line.endswith(
        "**quick: 2 runs**"
    )
    assert f"`{h['command']}`" in md[4]
    assert "| total | 4.5 |" in md and "| total | 4.5 N | >= 3 N | met |" in md
    captions = [row for row in md if row.startswith("**")]
    assert captions == ["**Figures** (quick: 2 runs)", "**Targets: 1 of 1 met** (quick: 2 runs)"]
    index = (out / "index.md").read_text()
    assert (
        f"- **fake**: a fake benchmark. [fake.md](fake.md) · [fake.json](fake.json)\n  {line}; targets 1 of 1"
        in index
    )


def test_run_all_full_run_has_no_quick_label(tmp_path, fake_job):
    import json

    import run_all

    assert run_all.main(["--out", str(tmp_path)], jobs=(fake_job,)) == 0
    data = json.loads((tmp_path / "fake.json").read_text())
    assert data["runs"] == 5 and data["total"] == 22.5 and data["run_all"]["label"] == "full"
    assert "quick" not in (tmp_path / "fake.md").read_text()


def test_a_benchmark_that_fails_fails_run_all_and_leaves_no_stale_result(tmp_path, fake_job, capsys):
    import dataclasses as dc

    import run_all

    for suffix in (".json", ".md", ".png"):  # a result of an earlier run
        (tmp_path / f"fake{suffix}").write_text("{}")
    broken = dc.replace(fake_job, quick=("--fail",))
    assert run_all.main(["--quick", "--out", str(tmp_path)], jobs=(broken,)) == 1
    assert not any((tmp_path / f"fake{suffix}").exists() for suffix in (".json", ".md", ".png"))
    assert "the fake benchmark failed on purpose" in capsys.readouterr().err
    assert "- **fake**: a fake benchmark." in (index := (tmp_path / "index.md").read_text())
    assert "Not generated yet." in index


def test_run_all_rejects_an_unknown_name(fake_job, capsys):
    import run_all

    with pytest.raises(SystemExit) as exit_:
        run_all.main(["--only", "nonesuch"], jobs=(fake_job,))
    assert (
        exit_.value.code == 2 and "--only: unknown nonesuch; expected some of fake" in capsys.readouterr().err
    )


def test_the_dirty_flag_ignores_what_run_all_writes(tmp_path):
    import machine

    _git("init", "-q", cwd=tmp_path)
    (tmp_path / "code.py").write_text("x = 1\n")
    (tmp_path / "docs" / "results").mkdir(parents=True)
    (tmp_path / "docs" / "results" / "a.json").write_text("{}\n")
    _git("add", ".", cwd=tmp_path)
    _git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "c", cwd=tmp_path)
    commit, dirty = machine.git_state(tmp_path)
    assert commit == _git("rev-parse", "--short=12", "HEAD", cwd=tmp_path) and dirty is False
    (tmp_path / "docs" / "results" / "a.json").write_text('{"new": 1}\n')
    (tmp_path / "docs" / "results" / "b.md").write_text("new\n")
    assert machine.git_state(tmp_path) == (commit, False)
    (tmp_path / "code.py").write_text("x = 2\n")
    assert machine.git_state(tmp_path) == (commit, True)
    other = tmp_path.parent / f"{tmp_path.name}_not_git"
    other.mkdir()
    assert machine.git_state(other) == ("unknown", None)


def test_run_all_runs_one_real_benchmark_quick(tmp_path):
    """bench_data at its smallest (1 pair, 1 per set: 2 settings x 2 sets x 2 directions = 8 handovers)."""
    import json

    import run_all

    job = next(j for j in run_all.JOBS if j.name == "data")
    job = run_all.dc.replace(job, quick=("--pairs", "1", "--per-set", "1"), quick_label="quick: 8 handovers")
    assert run_all.main(["--quick", "--out", str(tmp_path)], jobs=(job,)) == 0
    data = json.loads((tmp_path / "data.json").read_text())
    assert data["config"] == {"pairs": 1, "per_set": 1, "settings": [1, 2]}
    assert [r["handovers"] for r in data["rows"].values()] == [8, 8, 4]
    md = (tmp_path / "data.md").read_text()
    row = data["rows"]["write_synthetic"]
    assert (
        f"| write_synthetic | 8 | {row['median_s']:.2f} | {row['min_s']:.2f} | {row['ms_per_handover']:.2f} |"
        in md
    )
    assert "**1 pairs, 1 per set and direction, settings [1, 2]; 1 timed runs** (quick: 8 handovers)" in md
    assert [t["name"] for t in data["targets"]] == ["write_synthetic (8 handovers)", "load_handovers (8)",
                                                   "data info (setting 1)"]  # fmt: skip


def test_the_campaign_loop_rate_and_fixed_start_by_hand():
    from bench_campaign import loop_rate

    # One worker: runs 2-4 take 1 s each after a first that ended at 5 s: 1 run/s, so 4 s are not the loop.
    assert loop_rate([5.0, 6.0, 7.0, 8.0], 1) == (1.0, 4.0)
    # Two workers, their first runs at 5 and 5.5 s, two more by 6.5 s: 2 runs/s; 6.5 - 4 / 2 = 4.5 s.
    assert loop_rate([5.0, 5.5, 6.0, 6.5], 2) == (2.0, 4.5)
    rate, start = loop_rate([5.0, 5.5], 2)
    assert np.isnan(rate) and np.isnan(start)


# --------------------------------------------------------------------------- the committed results themselves

RESULT_FILES = sorted(RESULTS.glob("*.json"))


def test_every_result_the_docs_quote_is_committed():
    import run_all

    assert {p.stem for p in RESULT_FILES} == {job.name for job in run_all.JOBS}


@pytest.mark.parametrize("path", RESULT_FILES, ids=lambda p: p.stem)
def test_each_committed_result_is_its_json_rendered(path):
    """No Markdown result is edited by hand: rendering its JSON again gives it byte for byte, and its header
    names the commit, date, machine, load and command."""
    import json

    import render

    data = json.loads(path.read_text())
    assert path.with_suffix(".md").read_text() == render.render(path.stem, data)
    h = data["header"]
    assert {"commit", "dirty", "date", "cpu", "cores", "load_before", "load_after", "command"} <= set(h)
    assert (
        h["command"].startswith("python benchmarks/")
        and f"--json docs/results/{path.stem}.json" in h["command"]
    )
    quick = data["run_all"]["quick"]
    captions = [row for row in path.with_suffix(".md").read_text().splitlines() if row.startswith("**")]
    assert captions and all(("(quick: " in c) == quick for c in captions), captions


def test_the_index_lists_every_result_with_its_header_line():
    import json

    import render

    index = (RESULTS / "index.md").read_text()
    for path in RESULT_FILES:
        assert f"- **{path.stem}**: " in index and render.header_line(json.loads(path.read_text())) in index


def test_the_handover_ratio_is_the_two_real_time_factors_of_the_same_run():
    import json

    d = json.loads((RESULTS / "handover.json").read_text())
    plant = np.median([d["sim_time_s"] / w for w in d["plant_alone_wall_s"]])
    assert d["plant_alone_real_time_factor_median"] == pytest.approx(plant, rel=1e-12)
    ratio = d["real_time_factor_median"] / plant
    assert d["closed_loop_to_plant_alone"] == pytest.approx(ratio, rel=1e-12)
    target = next(t for t in d["targets"] if t["name"].startswith("closed loop / plant alone"))
    assert target["value"] == pytest.approx(ratio) and target["met"] is bool(ratio >= 0.8)


def test_callback_times_charge_each_system_its_own_time_only():
    """The callback timer of bench_handover's split, on a clock that each callback moves by known amounts:
    an update that pulls another Python system's output is charged only for its own part."""
    from callback_times import CallbackTimes
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder, LeafSystem

    now = [0.0]

    class Inner(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("y", 1, self._calc)

        def _calc(self, context, output):
            now[0] += 5.0
            output.SetAtIndex(0, context.get_time())

    class Outer(LeafSystem):
        def __init__(self):
            super().__init__()
            self._u = self.DeclareVectorInputPort("u", 1)
            self.DeclareDiscreteState(1)
            self.DeclarePeriodicDiscreteUpdateEvent(0.1, 0.0, self._update)

        def _update(self, context, discrete_state):
            now[0] += 3.0
            discrete_state.get_mutable_vector(0).SetAtIndex(0, self._u.Eval(context)[0])
            now[0] += 2.0

    with CallbackTimes(clock=lambda: now[0]) as times:
        builder = DiagramBuilder()
        inner, outer = builder.AddSystem(Inner()), builder.AddSystem(Outer())
    builder.Connect(inner.get_output_port(), outer.get_input_port())
    Outer()  # built after the block: not timed
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.25)  # updates at 0, 0.1, 0.2
    assert dict(times.calls) == {"Outer": 3, "Inner": 3}
    assert times.seconds["Outer"] == 15.0 and times.seconds["Inner"] == 15.0
    assert times.rows()[0][1:] == (15.0, 3) and times.total() == 30.0


def test_the_first_runs_of_the_robustness_campaign_end_as_its_results_say():
    """The campaign is seeded, so its outcome counts are deterministic: its first runs, simulated again here,
    end as docs/results/robustness.json records them (a behaviour change that moves them fails here until the
    results are regenerated)."""
    import json

    from gripmpc.campaigns.engine import run_one
    from gripmpc.campaigns.spec import load_spec

    d = json.loads((RESULTS / "robustness.json").read_text())
    spec = load_spec("robustness")
    assert len(d["run_outcomes"]) == d["runs"]
    for index in range(3):
        record = run_one(spec, index)
        assert record["error"] is None, record["error"]
        assert record["outcome"] == d["run_outcomes"][str(index)], index


def test_the_forecaster_benchmark_times_the_shipped_mass_input_checkpoint(tmp_path):
    """Its baselines read the network's own input width (the shipped checkpoint has the mass channel)."""
    import json

    import bench_forecaster

    out = tmp_path / "f.json"
    assert bench_forecaster.main(["--samples", "30", "--warmup", "5", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert {r["samples"] for name, r in d["rows"].items() if not name.startswith("whole")} == {30}
    rows = d["rows"]
    ratio = rows["GripForecaster.update"]["median_us"] / rows["plain numpy LSTM step"]["median_us"]
    assert d["ratio_to_numpy"] == pytest.approx(ratio) and "accuracy" not in d


def test_the_soaks_growth_interval_is_the_least_squares_slopes():
    from bench_soak import slope, slope_half_width
    from scipy import stats

    rng = np.random.default_rng(3)
    y = 0.8 + 1e-4 * np.arange(150) + rng.normal(0.0, 0.05, 150)
    fit = stats.linregress(np.arange(150), y)
    assert slope(y) == pytest.approx(fit.slope, rel=1e-9)
    assert slope_half_width(y) == pytest.approx(1.96 * fit.stderr, rel=1e-9)
    assert slope_half_width(2.0 * y) == pytest.approx(2.0 * slope_half_width(y), rel=1e-9)
