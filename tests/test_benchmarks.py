"""The benchmarks' target check: a missed target gives exit status 1, every benchmark offers ``--check``.

The heavy benchmarks themselves are not run here (timing belongs to benchmarks, not tests); the helper they
share is fed constructed figures, and each script's ``--help`` is read in a subprocess.
"""

import io
import re
import subprocess
import sys
from pathlib import Path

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
