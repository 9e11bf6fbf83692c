"""Properties of the judge on real recorded runs: a sample repeated a rounding error later, or time stamps
jittered by up to 10 % of their step, leave the outcome class and the metrics (within what such a stamp error
can change) as they were; an exactly repeated stamp is refused, naming ``t``.

The runs (the default scenario, transferred; taker_abort, kept; both cut to 2.4 s, after the handover has
settled) are simulated once for the module."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gripmpc.outcome import OPTIONAL_SIGNALS, SAMPLED_SIGNALS, judge
from gripmpc.sim.run import simulate
from gripmpc.sim.scenario import load_scenario

RUNS = {"default": (None, "transferred"), "taker_abort": ("taker_abort", "kept")}

TIMES = ("release_start_s", "first_taker_contact_s", "last_giver_contact_s")  # [s] stamps of one sample each
DURATIONS = ("release_duration_ms", "transfer_time_ms")  # [ms] between two such stamps
SPEEDS = ("taker_pull_peak_n", "final_relative_speed")  # one smoothing (and at most one difference)
PEAKS = ("baton_accel_peak", "baton_jerk_peak")  # one and two differences
POSITIONS = ("max_slip_mm", "taker_slip_mm")  # positions at the samples: the values do not move


@pytest.fixture(scope="module")
def runs():
    """name -> (signals, their verdict's metrics, log period [s])."""
    out = {}
    for name, (scenario, expected) in RUNS.items():
        s = load_scenario(scenario, overrides=["output.replay=false", "simulation_duration=2.4"])
        signals = simulate(s, tick_timing=False).signals
        metrics = judge(signals).metrics
        assert metrics["outcome"] == expected  # the runs are what their names say
        out[name] = (signals, metrics, s.output.log_period)
    return out


def sampled_keys(signals: dict) -> list[str]:
    return [k for k in (*SAMPLED_SIGNALS, *OPTIONAL_SIGNALS) if k in signals]


def with_repeat(signals: dict, i: int, offset: float) -> dict:
    """``signals`` with sample ``i`` repeated ``offset`` [s] after its stamp (every sampled signal)."""
    out = dict(signals)
    for key in sampled_keys(signals):
        out[key] = np.insert(signals[key], i + 1, signals[key][i], axis=0)
    out["t"] = np.insert(signals["t"], i + 1, signals["t"][i] + offset)
    return out


def assert_close(got: dict, base: dict, tolerances: dict) -> None:
    """Every metric in ``tolerances`` (key -> (abs, rel)) is None in both or within abs + rel * |base|."""
    for key, (abs_tol, rel_tol) in tolerances.items():
        if base[key] is None:
            assert got[key] is None, key
        else:
            assert abs(got[key] - base[key]) <= abs_tol + rel_tol * abs(base[key]), (key, got[key], base[key])


UNCHANGED = (
    "min_no_slip_margin_n",
    "min_no_slip_margin_before_release_n",
    "final_baton_height_m",
    "lowest_baton_drop_m",
    "baton_mass",
    "mu",
)  # from the samples' values alone (no time window): the stamps cannot change them


@given(
    name=st.sampled_from(sorted(RUNS)),
    where=st.floats(0.0, 1.0),
    log_offset=st.floats(-12.0, -6.0),
)
def test_a_sample_repeated_a_rounding_error_later_changes_no_verdict(runs, name, where, log_offset):
    """Repeated 1e-12 to 1e-6 s after its stamp, a sample changes no grid value of a derivative: the class is
    the same; times move by at most the offset, shares by the repeated sample's weight in their mean."""
    signals, base, _ = runs[name]
    i = min(int(where * len(signals["t"])), len(signals["t"]) - 1)
    offset = 10.0**log_offset
    got = judge(with_repeat(signals, i, offset)).metrics
    assert got["outcome"] == base["outcome"]
    assert_close(
        got,
        base,
        {
            **{k: (offset + 1e-12, 0.0) for k in TIMES},
            **{k: (offset * 1e3 + 1e-9, 0.0) for k in (*DURATIONS, "shared_hold_ms")},
            **{k: (1e-9, 1e-6) for k in (*SPEEDS, *PEAKS, *POSITIONS)},
            **{k: (1e-3, 0.0) for k in ("giver_load_share_final", "taker_load_share_final")},
            **{k: (0.0, 0.0) for k in UNCHANGED},
        },
    )


@given(
    name=st.sampled_from(sorted(RUNS)),
    seed=st.integers(0, 2**32 - 1),
    amplitude=st.floats(0.0, 0.1),
    pattern=st.sampled_from(["uniform", "extremes", "alternating"]),
)
def test_time_stamps_jittered_by_a_tenth_of_their_step_keep_the_class_and_the_metrics(
    runs, name, seed, amplitude, pattern
):
    """Each stamp moved by up to ``amplitude`` (<= 10 %) of its shorter step (t still increases), the values
    kept. Times move by at most that; the slips, from positions at the samples, hardly. A rate over a step
    whose two ends are each 10 % off errs by up to 1 / 0.8 - 1 = 25 %: the smoothed speeds and the pull (one
    difference or none, averaged) stay within 30 %, the acceleration and jerk (one and two differences of the
    velocity) within 40 %."""
    signals, base, period = runs[name]
    t = signals["t"]
    rng = np.random.default_rng(seed)
    u = {
        "uniform": lambda: rng.uniform(-1.0, 1.0, len(t)),
        "extremes": lambda: rng.choice([-1.0, 1.0], len(t)),
        "alternating": lambda: np.where(np.arange(len(t)) % 2 == 0, 1.0, -1.0),
    }[pattern]()
    step = np.diff(t)
    room = np.minimum(np.r_[step[0], step], np.r_[step, step[-1]])  # (n,) the shorter step at each sample
    jittered = dict(signals, t=t + amplitude * u * room)
    assert np.all(np.diff(jittered["t"]) > 0)
    got = judge(jittered).metrics
    assert got["outcome"] == base["outcome"]
    moved = amplitude * period * 1.001  # [s] the most a stamp moves (steps are the log period)
    both = signals["giver_in_contact"] & signals["taker_in_contact"]
    runs_of_both = int(np.sum(both[1:] & ~both[:-1]) + both[0])  # each shared hold's two ends move
    assert_close(
        got,
        base,
        {
            **{k: (moved, 0.0) for k in TIMES},
            **{k: (2e3 * moved, 0.0) for k in DURATIONS},
            "shared_hold_ms": (2e3 * moved * max(runs_of_both, 1), 0.0),
            **{k: (1e-9, 0.3) for k in SPEEDS},
            **{k: (1e-9, 0.4) for k in PEAKS},
            **{k: (1e-3, 0.02) for k in POSITIONS},
            **{k: (1e-2, 0.0) for k in ("giver_load_share_final", "taker_load_share_final")},
            **{k: (0.0, 0.0) for k in UNCHANGED},
        },
    )


@given(name=st.sampled_from(sorted(RUNS)), where=st.floats(0.0, 1.0))
def test_an_exactly_repeated_time_stamp_is_refused_naming_t(runs, name, where):
    signals, _, _ = runs[name]
    i = min(int(where * len(signals["t"])), len(signals["t"]) - 1)
    repeated = with_repeat(signals, i, 0.0)
    with pytest.raises(ValueError, match=r"^t: must increase strictly, but t\[") as error:
        judge(repeated)
    assert f"t[{i + 1}] = {float(signals['t'][i])!r} <= t[{i}]" in str(error.value)
