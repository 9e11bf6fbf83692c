"""The recorder's time stamps: never repeated, decreasing or a rounding error apart (a forced publish at the
final time just after the last periodic sample is one sample with it, the newest values kept), checked on
logs built by hand and on a simulated run whose duration is not a whole number of log periods."""

import numpy as np
import pytest

from gripmpc.outcome import judge
from gripmpc.sim.recording import TRUTH_SIZE, TRUTH_SLICES, distinct_samples, signals_from_logs
from gripmpc.sim.run import simulate
from gripmpc.sim.scenario import load_scenario

PERIOD = 1 / 120
PADS = np.zeros((8, 3))


def test_distinct_samples_keeps_the_newest_of_stamps_closer_than_the_tolerance():
    t = np.array([0.0, 1.0, 2.0, 2.0 + 4.4e-16, 3.0, 3.0])
    np.testing.assert_array_equal(distinct_samples(t, 0.5), [1, 1, 0, 1, 0, 1])
    # Out of order: 2.0 lies after the later 1.5, and 1.0 within 0.5 of it; the newest win.
    np.testing.assert_array_equal(distinct_samples(np.array([0.0, 1.0, 2.0, 1.5, 3.0]), 0.5), [1, 0, 0, 1, 1])
    # A chain of stamps 0.3 apart: each is within 0.5 of the next, but the kept ones are 0.6 apart.
    np.testing.assert_array_equal(distinct_samples(np.array([0.0, 0.3, 0.6, 0.9, 1.2]), 0.5), [1, 0, 1, 0, 1])


def truth_log(t: np.ndarray) -> np.ndarray:
    """(n, TRUTH_SIZE) truth rows: the baton centre z is the sample index (rows tell which is which)."""
    rows = np.zeros((len(t), TRUTH_SIZE))
    rows[:, TRUTH_SLICES["baton_rotation_W"]] = np.eye(3).ravel()
    rows[:, TRUTH_SLICES["gripper_rotation_W"]] = np.eye(3).ravel()
    rows[:, TRUTH_SLICES["baton_position_W"].start + 2] = np.arange(len(t))
    return rows


def test_a_forced_publish_a_rounding_error_after_the_last_sample_is_one_sample_with_the_newest_values():
    """The log of a 3.7 s run at 120 Hz: periodic samples up to 3.6999999999999997 s, then the forced
    publish at 3.7 s (4.4e-16 s later), in the truth and in a system signal's log."""
    t = np.r_[np.arange(445) * PERIOD, 3.7]  # 444 / 120 = 3.6999999999999997
    assert 0 < t[-1] - t[-2] < 1e-15  # the case: both stamps differ, by a rounding error
    command = np.arange(len(t), dtype=float)[:, None] * 10.0  # (n, 1) the signal's value tells its sample
    signals = signals_from_logs(
        {"truth": (t, truth_log(t)), "grip_command": (t, command)},
        pad_points_G=PADS,
        period=PERIOD,
        baton_mass=0.8,
        mu=0.5,
        gravity=9.81,
    )
    ts = signals["t"]
    assert len(ts) == len(t) - 1 and ts[-1] == 3.7  # one sample at the final time
    assert np.diff(ts).min() > 0.5 * PERIOD  # no near-zero step left
    assert signals["baton_position_W"][-1, 2] == len(t) - 1  # the newest values: the forced publish's
    assert signals["grip_command"][-1] == 10.0 * (len(t) - 1)
    np.testing.assert_array_equal(signals["grip_command"][:-1], 10.0 * np.arange(len(t) - 2))


def test_repeated_and_decreasing_stamps_never_reach_the_signals():
    t = np.array([0.0, 1, 2, 2, 3, 2.2, 4, 5]) * PERIOD  # a repeat, a stamp that goes back near it
    signals = signals_from_logs(
        {"truth": (t, truth_log(t))}, pad_points_G=PADS, period=PERIOD, baton_mass=0.8, mu=0.5, gravity=9.81
    )
    np.testing.assert_allclose(signals["t"], np.array([0.0, 1, 2.2, 4, 5]) * PERIOD)
    np.testing.assert_array_equal(signals["baton_position_W"][:, 2], [0, 1, 5, 6, 7])  # the newest rows


@pytest.mark.parametrize("period", [0.0, -1.0, float("nan")])
def test_a_bad_period_raises_naming_it(period):
    t = np.arange(3) * PERIOD
    with pytest.raises(ValueError, match="period"):
        signals_from_logs(
            {"truth": (t, truth_log(t))},
            pad_points_G=PADS,
            period=period,
            baton_mass=0.8,
            mu=0.5,
            gravity=9.81,
        )


def test_a_run_that_ends_between_log_periods_is_judged_on_its_real_steps():
    """``simulation_duration=3.7``: at 120 Hz the last periodic sample falls 4.4e-16 s before the forced
    publish at the final time. Recorded as two samples, the judge saw the transferred baton move at 2e8 m/s
    relative to the taker's hand (``sunk``). One sample: the run is transferred, the baton at rest in the
    taker's hand."""
    result = simulate(
        load_scenario(overrides=["output.replay=false", "simulation_duration=3.7"]), tick_timing=False
    )
    t = result.signals["t"]
    period = result.handles.scenario.output.log_period
    assert t[-1] == pytest.approx(3.7, abs=1e-12)
    assert np.diff(t).min() > 0.5 * period
    verdict = judge(result.signals)
    assert verdict.outcome == "transferred", verdict.reason
    assert verdict.metrics["final_relative_speed"] < 0.01
    assert verdict.metrics["baton_jerk_peak"] < 1e3  # [m/s^3]: finite steps, no blown-up difference
