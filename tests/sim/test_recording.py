"""The recorder's time stamps: never repeated, decreasing or a rounding error apart (a forced publish at the
final time just after the last periodic sample is one sample with it, the newest values kept), checked on
logs built by hand and on a simulated run whose duration is not a whole number of log periods."""

import numpy as np
import pytest

from gripmpc.outcome import judge
from gripmpc.sim.recording import (
    TRUTH_SIZE,
    TRUTH_SLICES,
    distinct_samples,
    signals_from_logs,
    taker_signals,
)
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


def test_distinct_samples_drops_a_stamp_exactly_the_tolerance_apart_and_keeps_one_just_beyond():
    np.testing.assert_array_equal(distinct_samples(np.array([0.0, 0.5, 1.0]), 0.5), [1, 0, 1])
    np.testing.assert_array_equal(
        distinct_samples(np.array([0.0, 0.5 + 2**-20, 1.0 + 2**-19]), 0.5), [1, 1, 1]
    )
    np.testing.assert_array_equal(distinct_samples(np.array([0.25]), 0.5), [1])
    assert distinct_samples(np.array([]), 0.5).shape == (0,)
    assert distinct_samples(np.array([0.0, 1.0]), 0.5).dtype == bool


def test_every_entry_of_the_schema_by_hand():
    """Three samples of the truth with every field set to a value of its own, a 1-wide, a 6-wide and a
    horizon signal logged at other times: each entry of the schema as the docstring defines it."""
    t = np.array([0.0, 1.0, 2.0]) * PERIOD
    truth = np.zeros((3, TRUTH_SIZE))
    rotation = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])  # 90 deg about z: row-major order tells
    for cut in TRUTH_SLICES.values():
        truth[:, cut] = np.arange(cut.start, cut.stop) + 100 * np.arange(3)[:, None]
    truth[:, TRUTH_SLICES["baton_rotation_W"]] = rotation.ravel()
    truth[:, TRUTH_SLICES["gripper_rotation_W"]] = rotation.T.ravel()
    truth[:, TRUTH_SLICES["giver_contacts"]] = [[0.0], [1.0], [0.0]]  # one contact is contact
    truth[:, TRUTH_SLICES["taker_contacts"]] = [[1.0], [0.0], [0.0]]
    truth[:, TRUTH_SLICES["giver_force_on_baton_W"].start + 2] = [0.0, 3.924, 7.848]
    t_log = np.array([0.0, 1.0, 2.0]) * PERIOD - np.array([0.0, 5e-10, 0.0])  # a stamp 0.5 ns early
    reference = np.array([[5.0, 6, 7], [8, 9, 10], [11, 12, 13]])  # a horizon: the first element is kept
    wrench = np.arange(18.0).reshape(3, 6)
    release = np.array([[0.0], [0.0], [1.0]])
    pads = [[1, 2, 3], [4, 5, 6]]
    signals = signals_from_logs(
        {
            "truth": (t, truth),
            "grip_reference": (t_log, reference),
            "wrench_G": (t_log, wrench),
            "release": (t_log, release),
            "grip_command": (np.array([0.5, 1.5]) * PERIOD, np.array([[42.0], [43.0]])),  # from 0.5 P on
        },
        pad_points_G=pads,
        period=PERIOD,
        baton_mass=0.4,
        mu=0.5,
        gravity=9.81,
    )
    assert set(signals) == {
        "t",
        "baton_position_W",
        "baton_rotation_W",
        "baton_velocity_W",
        "gripper_position_W",
        "gripper_rotation_W",
        "taker_hand_position_W",
        "giver_force_on_baton_W",
        "taker_force_on_baton_W",
        "giver_squeeze",
        "giver_in_contact",
        "taker_in_contact",
        "grip_reference",
        "wrench_G",
        "release",
        "grip_command",
        "giver_load_share",
        "giver_pad_points_G",
        "baton_mass",
        "mu",
        "gravity",
    }
    np.testing.assert_array_equal(signals["t"], t)
    for name in ("baton_position_W", "baton_velocity_W", "gripper_position_W", "taker_hand_position_W"):
        cut = TRUTH_SLICES[name]
        np.testing.assert_array_equal(
            signals[name], np.arange(cut.start, cut.stop) + 100 * np.arange(3)[:, None]
        )
    np.testing.assert_array_equal(signals["baton_rotation_W"], np.broadcast_to(rotation, (3, 3, 3)))
    np.testing.assert_array_equal(signals["gripper_rotation_W"], np.broadcast_to(rotation.T, (3, 3, 3)))
    squeeze = TRUTH_SLICES["giver_squeeze"].start
    np.testing.assert_array_equal(signals["giver_squeeze"], squeeze + 100 * np.arange(3))
    assert signals["giver_squeeze"].shape == (3,)
    np.testing.assert_array_equal(signals["giver_in_contact"], [False, True, False])
    np.testing.assert_array_equal(signals["taker_in_contact"], [True, False, False])
    assert signals["giver_in_contact"].dtype == bool
    np.testing.assert_array_equal(signals["grip_reference"], [5.0, 8.0, 11.0])
    np.testing.assert_array_equal(signals["wrench_G"], wrench)
    np.testing.assert_array_equal(signals["release"], [0.0, 0.0, 1.0])
    assert signals["release"].shape == (3,)
    np.testing.assert_array_equal(signals["grip_command"], [42.0, 42.0, 43.0])  # before its first: it
    np.testing.assert_allclose(signals["giver_load_share"], [0.0, 1.0, 2.0], rtol=1e-12)  # f_z / (m g)
    np.testing.assert_array_equal(signals["giver_pad_points_G"], pads)
    assert signals["giver_pad_points_G"].dtype == np.float64
    assert (signals["baton_mass"], signals["mu"], signals["gravity"]) == (0.4, 0.5, 9.81)
    assert all(isinstance(signals[k], np.float64) for k in ("baton_mass", "mu", "gravity"))


def test_a_signal_is_held_at_its_newest_sample_and_within_half_a_period_the_earlier_stamps_merge():
    """A log period of 1 s (stamps exact in binary): truth stamps 0.375 and exactly 0.5 s apart (merged: not
    more than half a period), 0.625 apart (kept); a signal logged twice at one stamp reads its newer value."""
    t = np.array([0.0, 0.375, 1.0, 1.5, 2.125])
    command = np.array([[1.0], [2.0], [3.0], [4.0], [5.0], [6.0]])
    t_command = np.array([0.0, 0.375, 1.0, 1.0, 1.5, 2.125])
    signals = signals_from_logs(
        {"truth": (t, truth_log(t)), "grip_command": (t_command, command)},
        pad_points_G=PADS,
        period=1.0,
        baton_mass=0.8,
        mu=0.5,
        gravity=9.81,
    )
    np.testing.assert_array_equal(signals["t"], [0.375, 1.5, 2.125])
    np.testing.assert_array_equal(signals["baton_position_W"][:, 2], [1, 3, 4])
    np.testing.assert_array_equal(signals["grip_command"], [2.0, 5.0, 6.0])


def test_missing_truth_and_bad_periods_are_refused_word_for_word():
    t = np.arange(3) * PERIOD
    kwargs = dict(pad_points_G=PADS, baton_mass=0.8, mu=0.5, gravity=9.81)
    with pytest.raises(ValueError) as error:
        signals_from_logs({"grip_command": (t, np.zeros((3, 1)))}, period=PERIOD, **kwargs)
    assert str(error.value) == "logs: no 'truth' log (the HandoverMonitor's output)"
    for period in (0.0, float("inf")):
        with pytest.raises(ValueError) as error:
            signals_from_logs({"truth": (t, truth_log(t))}, period=period, **kwargs)
        assert str(error.value) == f"period: expected a finite log period > 0 [s], got {period!r}"
    logs = {"truth": (t, truth_log(t))}
    signals_from_logs(logs, period=PERIOD, **kwargs)
    assert "truth" in logs  # the caller's dict is not emptied


def test_taker_signals_logs_the_grip_and_the_phase_where_the_taker_has_one():
    from pydrake.systems.framework import LeafSystem

    def taker(with_phase: bool):
        system = LeafSystem()
        system.DeclareVectorOutputPort("grip_force", 1, lambda context, out: out.SetAtIndex(0, 1.0))
        if with_phase:
            system.DeclareVectorOutputPort("phase", 1, lambda context, out: out.SetAtIndex(0, 2.0))
        return system

    scripted, human = taker(False), taker(True)
    ports = taker_signals(scripted)
    assert list(ports) == ["taker_grip"]
    assert ports["taker_grip"].get_name() == "grip_force" and ports["taker_grip"].get_system() is scripted
    ports = taker_signals(human)
    assert list(ports) == ["taker_grip", "taker_phase"]
    assert [p.get_name() for p in ports.values()] == ["grip_force", "phase"]
    assert all(p.get_system() is human for p in ports.values())


def test_the_recorded_truth_of_a_held_baton_is_its_weight_and_the_grip():
    """The default scenario's first second, before the taker touches: the giver's pads touch the baton, their
    net force on it carries its weight (m g up, at rest), and the squeeze, the mean of both fingers' normal
    forces along y_G, is the applied grip (the baton's weight is along z, not y_G)."""
    result = simulate(
        load_scenario(overrides=["output.replay=false", "simulation_duration=1.0"]), tick_timing=False
    )
    s = result.signals
    held = (s["t"] > 0.3) & ~s["taker_in_contact"]
    assert held.sum() > 50
    weight = float(s["baton_mass"] * s["gravity"])
    assert s["giver_in_contact"][held].all()
    np.testing.assert_allclose(s["giver_force_on_baton_W"][held, 2], weight, rtol=0.05)
    np.testing.assert_allclose(s["giver_force_on_baton_W"][held, :2], 0.0, atol=0.05 * weight)
    np.testing.assert_allclose(s["giver_squeeze"][held], s["grip_applied"][held], rtol=0.1)
    assert s["giver_squeeze"][held].min() > 2 * weight  # a squeeze, not the weight along z
