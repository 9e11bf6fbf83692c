"""ReleaseTrigger: ports, rate, the calibrated threshold by hand, persistence, latching, NaN samples."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from gripmpc.data.handover import giver_hold_tare
from gripmpc.systems.release import ReleaseTrigger, ReleaseTriggerConfig

DT = 1 / 120
HOLD = np.array([0.0, 0.0, 0.8 * 9.81, 0.0, 0.0, 0.0])  # wrist wrench of a static 0.8 kg hold, in G
NAN = np.full(6, np.nan)


def run(trigger, samples):
    """Tick ``trigger`` once per sample; returns (release flags (T,), context)."""
    context = trigger.CreateDefaultContext()
    port = trigger.GetInputPort("wrench")
    flags = []
    for w in samples:
        port.FixValue(context, np.asarray(w, dtype=float))
        context.SetDiscreteState(trigger.EvalUniquePeriodicDiscreteUpdate(context))
        flags.append(trigger.GetOutputPort("release").Eval(context)[0])
    return np.array(flags), context


def noisy_hold(n, std=0.05, seed=0):
    return HOLD + np.random.default_rng(seed).normal(0.0, std, (n, 6))


def test_ports_sizes_rate_and_no_feedthrough():
    trigger = ReleaseTrigger()
    assert trigger.num_input_ports() == 1 and trigger.GetInputPort("wrench").size() == 6
    assert trigger.GetOutputPort("release").size() == 1
    assert trigger.GetOutputPort("detection").size() == 3
    for name in ("release", "detection"):
        assert not trigger.HasDirectFeedthrough(output_port=trigger.GetOutputPort(name).get_index())
    event = trigger.GetUniquePeriodicDiscreteUpdateAttribute()
    assert event.period_sec() == DT and event.offset_sec() == 0.0
    context = trigger.CreateDefaultContext()
    assert trigger.GetOutputPort("release").Eval(context)[0] == 0.0


def test_threshold_is_k_times_the_largest_deviation_of_the_calibration_window():
    cfg = ReleaseTriggerConfig()
    skip, n_cal = round(cfg.calibration_start * 120), round(cfg.calibration_duration * 120)
    samples = noisy_hold(skip + n_cal + 5, std=0.1)
    samples[skip + 3, 2] += 0.6  # one settling sample: the largest deviation of the window
    trigger = ReleaseTrigger()
    flags, context = run(trigger, samples)
    window = samples[skip : skip + n_cal]
    tare = window[-12:].mean(axis=0)  # the last 100 ms, by hand
    d_max = np.linalg.norm(window[:, :3] - tare[:3], axis=1).max()
    assert d_max == pytest.approx(np.linalg.norm(window[3, :3] - tare[:3]))
    assert cfg.threshold_floor < d_max * cfg.k < cfg.weight_fraction * np.linalg.norm(tare[:3])
    assert trigger.threshold(context) == pytest.approx(cfg.k * d_max, rel=1e-12)
    np.testing.assert_allclose(trigger.tare(context), giver_hold_tare(window), atol=1e-12)
    assert not flags.any()


def test_a_light_object_on_a_noisy_sensor_releases_once_the_taker_has_taken_a_third_of_its_weight():
    """0.47 kg (4.6 N) on a sensor with 0.3 N of noise per axis: k times the window's largest deviation (about
    3.2 sigma, so near 2.9 N) would be 63 % of the weight; the threshold is capped at 0.35 of it (1.6 N), so a
    taker who takes 45 % releases it."""
    cfg = ReleaseTriggerConfig()
    light = np.array([0.0, 0.0, 0.47 * 9.81, 0.0, 0.0, 0.0])
    rng = np.random.default_rng(5)
    hold = light + rng.normal(0.0, 0.3, (60, 6))
    trigger = ReleaseTrigger()
    _, context = run(trigger, hold)
    tare = trigger.tare(context)
    assert trigger.threshold(context) == pytest.approx(cfg.weight_fraction * np.linalg.norm(tare[:3]))
    held, _ = run(trigger, np.vstack([hold, light + rng.normal(0.0, 0.3, (600, 6))]))
    assert not held.any()  # 5 s more of the robot's hold alone: never
    taken = light - [0.0, 0.0, 0.45 * 0.47 * 9.81, 0.0, 0.0, 0.0] + rng.normal(0.0, 0.3, (40, 6))
    flags, _ = run(trigger, np.vstack([hold, taken]))
    assert flags[-1] == 1.0


def test_a_noisy_hold_of_the_study_baton_never_releases():
    flags, _ = run(ReleaseTrigger(), noisy_hold(1200, std=0.4, seed=7))  # 10 s at 120 Hz
    assert not flags.any()


def test_a_swaying_hold_above_the_median_noise_never_releases():
    """A hold that sways as a held object does (a slow 0.6 N oscillation under 0.05 N of noise) reads a median
    deviation of a third of its largest: k times the median would fire on the sway itself."""
    t = np.arange(300) / 120
    samples = noisy_hold(300, std=0.05, seed=2)
    samples[:, 2] += 0.6 * np.sin(2 * np.pi * 1.5 * t)
    trigger = ReleaseTrigger()
    flags, context = run(trigger, samples)
    assert not flags.any()
    assert trigger.threshold(context) > 1.5


def test_a_noise_free_hold_gets_the_floor_and_is_infinite_before_calibrating():
    trigger = ReleaseTrigger()
    _, context = run(trigger, [HOLD] * 5)
    assert trigger.threshold(context) == math.inf
    _, context = run(trigger, [HOLD] * 60)
    assert trigger.threshold(context) == ReleaseTriggerConfig().threshold_floor


def test_a_noisy_hold_never_releases():
    flags, _ = run(ReleaseTrigger(), noisy_hold(600, std=0.1, seed=3))
    assert not flags.any()


def test_the_taker_taking_load_releases_after_persistence_samples_and_latches():
    cfg = ReleaseTriggerConfig()
    samples = [HOLD] * 60 + [HOLD - [0, 0, 2.0, 0, 0, 0]] * 5 + [HOLD] * 10  # taker takes 2 N, then lets go
    flags, _ = run(ReleaseTrigger(), samples)
    first = int(np.argmax(flags))
    assert flags.any() and first == 60 + cfg.persistence - 1  # the third sample above 0.5 N
    assert flags[first:].all()  # latched, though the load came back


def test_a_pull_along_the_handover_also_releases():
    flags, _ = run(ReleaseTrigger(), [HOLD] * 60 + [HOLD - [1.0, 0, 0, 0, 0, 0]] * 4)
    assert flags[-1] == 1.0


def test_a_spike_shorter_than_the_persistence_does_not_release():
    flags, _ = run(ReleaseTrigger(), [HOLD] * 60 + [HOLD + [0, 0, 5.0, 0, 0, 0]] * 2 + [HOLD] * 20)
    assert not flags.any()


def test_nan_samples_never_release_and_never_count():
    trigger = ReleaseTrigger()
    flags, context = run(trigger, [NAN] * 300)
    assert not flags.any()
    assert trigger.threshold(context) == math.inf  # NaN samples do not calibrate either
    assert np.isfinite(trigger.GetOutputPort("detection").Eval(context)).all()
    # after calibration: above, NaN, above, above -> the NaN resets the count, no release yet
    above = HOLD - [0, 0, 2.0, 0, 0, 0]
    flags, _ = run(trigger, [HOLD] * 60 + [above, NAN, above, above])
    assert not flags.any()
    flags, _ = run(trigger, [HOLD] * 60 + [above, NAN, above, above, above])
    assert flags[-1] == 1.0


@pytest.mark.parametrize(
    "field, value",
    [
        ("calibration_start", -1.0),
        ("calibration_duration", 0.0),
        ("k", 0.0),
        ("threshold_floor", -0.1),
        ("persistence", 0),
        ("persistence", 2.5),
        ("k", float("nan")),
    ],
)
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=f"ReleaseTriggerConfig.{field}"):
        ReleaseTrigger(ReleaseTriggerConfig(**{field: value}))


def test_in_a_diagram_the_release_lands_on_the_predicted_tick():
    """Load drops 3 N half a period after t = 1 s: ticks 121, 122, 123 see it, release is state after 123."""
    t_step = 1.0 + 0.5 * DT
    times = [0.0, t_step, 2.0]
    values = np.stack([HOLD, HOLD - [0, 0, 3.0, 0, 0, 0], HOLD - [0, 0, 3.0, 0, 0, 0]], axis=1)
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, values)))
    trigger = builder.AddNamedSystem("release_trigger", ReleaseTrigger())
    builder.Connect(source.get_output_port(), trigger.GetInputPort("wrench"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = trigger.GetMyContextFromRoot(simulator.get_context())
    simulator.AdvanceTo(123 * DT - 1e-6)
    assert trigger.GetOutputPort("release").Eval(context)[0] == 0.0
    simulator.AdvanceTo(123 * DT + 1e-6)
    assert trigger.GetOutputPort("release").Eval(context)[0] == 1.0


def test_the_config_loads_from_yaml_with_drakes_typed_loader():
    from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

    config = yaml_load_typed(schema=ReleaseTriggerConfig, data="persistence: 4\nk: 2.5\n")
    assert config.persistence == 4 and config.k == 2.5
    assert yaml_load_typed(schema=ReleaseTriggerConfig, data=yaml_dump_typed(config)) == config
    ReleaseTrigger(config)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("calibration_start", -1.0, "expected a finite number >= 0.0, got -1.0"),
        ("calibration_duration", 0.0, "expected a finite number > 0.0, got 0.0"),
        ("k", 0.0, "expected a finite number > 0.0, got 0.0"),
        ("threshold_floor", 0.0, "expected a finite number > 0.0, got 0.0"),
        ("calibration_duration", 0.004, "0.004 s is under one sample at 120.0 Hz"),
    ],
)
def test_bad_config_messages_say_the_bound(field, value, message):
    with pytest.raises(ValueError) as error:
        ReleaseTrigger(ReleaseTriggerConfig(**{field: value}))
    assert str(error.value) == f"ReleaseTriggerConfig.{field}: {message}"


def test_calibration_may_start_at_once():
    """calibration_start = 0 (the bound, inclusive) records from the first valid sample on."""
    samples = [HOLD + [0.0, 0.0, 0.01 * k, 0.0, 0.0, 0.0] for k in range(36)]
    trigger = ReleaseTrigger(ReleaseTriggerConfig(calibration_start=0.0))
    _, context = run(trigger, samples)
    # tare: the mean of samples 24..35 (the last 100 ms of the first 0.3 s), by hand
    assert trigger.tare(context)[2] == pytest.approx(HOLD[2] + 0.01 * 29.5, abs=1e-12)


def test_detection_output_and_the_log_lines_by_hand(caplog):
    """A noise-free hold with a horizontal part: tare (0.5, -0.4, 7.84812) N, threshold = the floor. Then the
    taker takes 0.6 N (below), pulls 1.0 N along x (above, three times: release) and keeps pulling."""
    hold = np.array([0.5, -0.4, 7.84812, 0.01, 0.0, 0.0])
    cfg = ReleaseTriggerConfig()
    n_cal = round((cfg.calibration_start + cfg.calibration_duration) * 120)
    trigger = ReleaseTrigger()
    detection = trigger.GetOutputPort("detection")
    caplog.set_level("INFO", logger="gripmpc.systems.release")
    _, context = run(trigger, [hold] * n_cal)
    np.testing.assert_array_equal(detection.Eval(context), [0.0, 0.8, 1.0])
    assert caplog.messages == [
        "release trigger calibrated: tare [0.5, -0.4, 7.848, 0.01, 0.0, 0.0], threshold 0.800 N "
        "(largest deviation 0.000 N)"
    ]
    flags, context = run(trigger, [hold] * n_cal + [hold - [0.0, 0.0, 0.6, 0.0, 0.0, 0.0]])
    assert flags[-1] == 0.0  # ||f - f_tare|| = 0.6 N with the tare's x and y subtracted, not added
    assert detection.Eval(context) == pytest.approx([0.6, 0.8, 1.0], abs=1e-12)
    caplog.clear()
    pull = hold + [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    flags, context = run(trigger, [hold] * n_cal + [pull] * 6)
    assert flags.tolist() == [0.0] * (n_cal + 2) + [1.0] * 4
    assert detection.Eval(context) == pytest.approx([1.0, 0.8, 1.0], abs=1e-12)
    release_lines = [m for m in caplog.messages if m.startswith("release:")]
    assert release_lines == ["release: tared force 1.000 N > 0.800 N for 3 samples"]  # logged once


def test_a_deviation_exactly_at_the_threshold_does_not_count():
    """Release needs ||f - f_tare|| > threshold: 8 N held, 7.75 N seen is 0.25 N exactly, the floor."""
    hold = np.array([0.0, 0.0, 8.0, 0.0, 0.0, 0.0])
    cfg = ReleaseTriggerConfig(threshold_floor=0.25)
    n_cal = round((cfg.calibration_start + cfg.calibration_duration) * 120)
    trigger = ReleaseTrigger(cfg)
    flags, context = run(trigger, [hold] * n_cal + [hold - [0, 0, 0.25, 0, 0, 0]] * 10)
    assert trigger.GetOutputPort("detection").Eval(context)[0] == 0.25
    assert not flags.any()


def test_the_smallest_settings_are_accepted():
    """The bounds are inclusive where documented: k just above 0 (here 0.5 < 1), persistence 1 (release on
    the first sample above), a calibration of one sample (its tare is that sample)."""
    cfg = ReleaseTriggerConfig(calibration_start=0.0, calibration_duration=1 / 120, k=0.5, persistence=1)
    trigger = ReleaseTrigger(cfg)
    assert trigger.config == cfg
    flags, context = run(trigger, [HOLD, HOLD, HOLD - [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(trigger.tare(context), HOLD)
    assert trigger.threshold(context) == cfg.threshold_floor  # 0.5 x 0 N deviation: the floor
    assert flags.tolist() == [0.0, 0.0, 1.0]


def test_a_config_of_the_wrong_type_is_named():
    with pytest.raises(ValueError) as error:
        ReleaseTrigger({"k": 3.0})
    assert str(error.value) == "config: expected a ReleaseTriggerConfig, got dict"


def test_the_memory_state_holds_samples_tare_and_five_scalars():
    """The documented layout: n x 6 calibration samples (36 at 0.3 s), the tare (6), 5 scalars."""
    context = ReleaseTrigger().CreateDefaultContext()
    assert [context.get_discrete_state(i).size() for i in range(3)] == [1, 3, 36 * 6 + 6 + 5]
