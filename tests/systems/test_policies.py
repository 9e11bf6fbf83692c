"""Release policies: ports and rate, each policy's reference by hand (hold, threshold, ramp, load share with
a pull and a sensor bias), the release latch, NaN samples, config errors, the factory, and small diagrams
with GripController (the no-slip floor under an opened threshold reference) and DirectGripCommand."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from gripmpc.control import GripMPCConfig
from gripmpc.models.constant import ConstantMeanForecaster
from gripmpc.systems.controller import GripController
from gripmpc.systems.direct_command import DirectGripCommand
from gripmpc.systems.policies import (
    POLICIES,
    HoldRelease,
    LoadShareRelease,
    RampRelease,
    ReleasePolicyConfig,
    ThresholdRelease,
    make_release_policy,
)
from gripmpc.systems.predictor import GripForcePredictor
from gripmpc.systems.release import ReleaseTrigger

DT = 1 / 120
G = 9.81
HOLD = np.array([0.0, 0.0, 0.8 * G, 0.0, 0.0, 0.0])  # wrist wrench of a static 0.8 kg hold, in G
NAN = np.full(6, np.nan)
HAND_WRITTEN = (HoldRelease, ThresholdRelease, RampRelease, LoadShareRelease)
CAL_END = 48  # valid samples until the load share is calibrated: 0.1 s skipped + 0.3 s recorded at 120 Hz


def run(policy, wrenches, release, context=None):
    """Tick once per sample; returns ((T, 70) references after each tick, context)."""
    context = context or policy.CreateDefaultContext()
    refs = []
    for w, r in zip(wrenches, release, strict=True):
        policy.GetInputPort("wrench").FixValue(context, np.asarray(w, dtype=float))
        policy.GetInputPort("release").FixValue(context, [float(r)])
        context.SetDiscreteState(policy.EvalUniquePeriodicDiscreteUpdate(context))
        refs.append(policy.GetOutputPort("grip_force_reference").Eval(context).copy())
    return np.array(refs), context


def step(n_before, n_after, value=1.0):
    """Release input: 0 for n_before ticks, then ``value`` for n_after."""
    return np.concatenate([np.zeros(n_before), np.full(n_after, value)])


@pytest.mark.parametrize("cls", HAND_WRITTEN)
def test_ports_sizes_rate_and_no_feedthrough(cls):
    policy = cls()  # defaults must just work
    assert [policy.get_input_port(i).get_name() for i in range(policy.num_input_ports())] == [
        "wrench",
        "release",
    ]
    assert policy.GetInputPort("wrench").size() == 6
    assert policy.GetInputPort("release").size() == 1
    assert policy.num_output_ports() == 1
    out = policy.GetOutputPort("grip_force_reference")
    assert out.size() == 70
    assert not policy.HasAnyDirectFeedthrough()
    event = policy.GetUniquePeriodicDiscreteUpdateAttribute()
    assert event.period_sec() == DT and event.offset_sec() == 0.0
    np.testing.assert_array_equal(out.Eval(policy.CreateDefaultContext()), np.full(70, 20.0))


def test_hold_never_changes_whatever_release_and_load_say():
    wrenches = [HOLD, HOLD * 0.5, -HOLD, HOLD * 3]
    refs, _ = run(HoldRelease(), wrenches, [0.0, 1.0, 1.0, 0.0])
    np.testing.assert_array_equal(refs, np.full((4, 70), 20.0))


def test_threshold_holds_before_release_and_is_zero_from_the_release_tick():
    refs, _ = run(ThresholdRelease(), [HOLD] * 10, step(4, 6))
    np.testing.assert_array_equal(refs[:4], np.full((4, 70), 20.0))
    np.testing.assert_array_equal(refs[4:], np.zeros((6, 70)))


def test_ramp_values_at_known_ticks_and_its_horizon_is_its_future():
    r = 5  # release tick
    refs, _ = run(RampRelease(), [HOLD] * (r + 60), step(r, 60))
    np.testing.assert_array_equal(refs[:r], np.full((r, 70), 20.0))
    ramp = lambda e: 20.0 * min(max(1.0 - e / 30.0, 0.0), 1.0)  # noqa: E731  20 N over 0.25 s = 30 ticks
    assert refs[r, 0] == pytest.approx(20.0)  # the release tick: the ramp starts at hold_grip
    assert refs[r + 15, 0] == pytest.approx(10.0, abs=1e-12)  # 15 ticks in: half way
    assert refs[r + 10, 0] == pytest.approx(20.0 * 2 / 3, abs=1e-12)
    np.testing.assert_allclose(refs[r + 30], np.zeros(70), atol=1e-12)  # done after 30 ticks
    for e in (0, 7, 15, 29):
        np.testing.assert_allclose(refs[r + e], [ramp(e + j) for j in range(70)], atol=1e-12)
        for j in (1, 5, 14):  # reference[j] now is reference[0] j ticks later (the ramp's future)
            assert refs[r + e, j] == pytest.approx(refs[r + e + j, 0], abs=1e-12)
    assert refs[r, 15] == pytest.approx(10.0, abs=1e-12)


@pytest.mark.parametrize("cls", (ThresholdRelease, RampRelease, LoadShareRelease))
def test_release_is_latched(cls):
    wrenches = [HOLD] * 60 + [HOLD * 0.5] * 10  # load share: calibrated, then half the load taken
    pulse = np.zeros(70)
    pulse[60] = 1.0  # set for one tick, then 0 again
    policy = cls()
    refs, context = run(policy, wrenches, pulse)
    assert policy.released(context)
    assert np.all(refs[69] < 20.0 - 1.0)  # still released 9 ticks after the input went back to 0
    np.testing.assert_array_equal(refs[59], np.full(70, 20.0))


@pytest.mark.parametrize("cls", (ThresholdRelease, RampRelease, LoadShareRelease))
def test_nan_release_reads_zero(cls):
    policy = cls()
    refs, context = run(policy, [HOLD] * 60, step(50, 10, math.nan))
    assert not policy.released(context)
    np.testing.assert_array_equal(refs, np.full((60, 70), 20.0))


def test_nan_wrench_sample_is_skipped_by_threshold_and_load_share():
    # threshold: a release arriving with a dropped wrench sample is not taken on that tick (state held)
    refs, _ = run(ThresholdRelease(), [HOLD, NAN, HOLD], [0.0, 1.0, 1.0])
    np.testing.assert_array_equal(refs[1], np.full(70, 20.0))
    np.testing.assert_array_equal(refs[2], np.zeros(70))
    # load share: NaN samples neither count towards calibration nor move the share after release
    policy = LoadShareRelease()
    wrenches = [HOLD] * CAL_END + [NAN] * 5 + [HOLD * 0.5, NAN, NAN, HOLD * 0.25]
    release = np.zeros(len(wrenches))
    release[CAL_END + 5 :] = 1.0
    refs, context = run(policy, wrenches, release)
    np.testing.assert_allclose(policy.held_load(context), HOLD[:3], atol=1e-12)
    assert np.isfinite(refs).all()
    np.testing.assert_allclose(refs[CAL_END + 5 : CAL_END + 8], np.full((3, 70), 10.0), atol=1e-9)  # held
    np.testing.assert_allclose(refs[-1], np.full(70, 5.0), atol=1e-9)


def test_nan_calibration_samples_are_not_counted():
    policy = LoadShareRelease()
    wrenches = [HOLD] * 20 + [NAN] * 10 + [HOLD] * (CAL_END - 21)
    _, context = run(policy, wrenches, np.zeros(len(wrenches)))
    np.testing.assert_array_equal(policy.held_load(context), np.zeros(3))  # one valid sample short
    _, context = run(policy, [HOLD], [0.0], context)
    np.testing.assert_allclose(policy.held_load(context), HOLD[:3], atol=1e-12)


def test_ramp_clock_advances_on_a_dropped_sample():
    r = 3
    clean, _ = run(RampRelease(), [HOLD] * 20, step(r, 17))
    dropped = [HOLD] * 20
    dropped[r + 4] = dropped[r + 5] = NAN
    refs, _ = run(RampRelease(), dropped, step(r, 17))
    np.testing.assert_allclose(refs, clean, atol=1e-12)  # on schedule: the ramp is a function of time
    assert refs[r + 5, 0] == pytest.approx(20.0 * (1 - 5 / 30), abs=1e-12)


def test_load_share_is_hold_grip_times_the_share_by_hand():
    policy = LoadShareRelease()
    half = np.array([0.0, 0.0, 3.925, 0.0, 0.0, 0.0])  # the taker carries half of a 7.85 N hold
    hold = np.array([0.0, 0.0, 7.85, 0.0, 0.0, 0.0])
    pull = np.array([-3.0, 0.0, 3.925, 0.1, 0.0, 0.0])  # the same, plus a 3 N pull towards the taker
    gone = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    wrenches = [hold] * 60 + [half, pull, gone, -hold]
    refs, context = run(policy, wrenches, step(60, 4))
    np.testing.assert_allclose(policy.held_load(context), [0.0, 0.0, 7.85], atol=1e-12)
    np.testing.assert_array_equal(refs[59], np.full(70, 20.0))  # before release: hold_grip
    np.testing.assert_allclose(refs[60], np.full(70, 10.0), atol=1e-12)  # 20 N * 3.925 / 7.85
    np.testing.assert_allclose(refs[61], np.full(70, 10.0), atol=1e-12)  # the pull is not load share
    np.testing.assert_allclose(refs[62], np.zeros(70), atol=1e-12)
    np.testing.assert_array_equal(refs[63], np.zeros(70))  # a negative share is clipped, never < 0


def test_load_share_calibrates_on_the_trigger_tare_window():
    """The held load is the mean of the last 100 ms of the window 0.1-0.4 s, the ReleaseTrigger's tare."""
    ramp_up = [HOLD + [0.0, 0.0, 0.01 * k, 0.0, 0.0, 0.0] for k in range(80)]
    policy, trigger = LoadShareRelease(), ReleaseTrigger()
    _, context = run(policy, ramp_up, np.zeros(80))
    expected = 0.8 * G + 0.01 * np.mean(np.arange(CAL_END - 12, CAL_END))  # samples 36..47
    np.testing.assert_allclose(policy.held_load(context), [0.0, 0.0, expected], atol=1e-12)
    tctx = trigger.CreateDefaultContext()
    for w in ramp_up:
        trigger.GetInputPort("wrench").FixValue(tctx, w)
        tctx.SetDiscreteState(trigger.EvalUniquePeriodicDiscreteUpdate(tctx))
    np.testing.assert_allclose(policy.held_load(context), trigger.tare(tctx)[:3], atol=1e-12)


def test_load_share_with_a_constant_sensor_bias():
    b = np.array([0.5, 0.3, 0.0])  # bias orthogonal to the (vertical) held load
    bias = np.concatenate([b, np.zeros(3)])
    hold = np.array([0.0, 0.0, 7.85, 0, 0, 0]) + bias
    half = np.array([0.0, 0.0, 3.925, 0, 0, 0]) + bias
    gone = bias
    refs, _ = run(LoadShareRelease(), [hold] * 60 + [half, gone], step(60, 2))
    n2 = 7.85**2 + b @ b
    assert refs[60, 0] == pytest.approx(20.0 * (3.925 * 7.85 + b @ b) / n2, abs=1e-12)  # 10.055 N
    assert refs[61, 0] == pytest.approx(20.0 * (b @ b) / n2, abs=1e-12)  # 0.11 N: second order in |b|
    # a bias along the held load cannot be told from load: share (s |L| + beta) / (|L| + beta)
    beta = 0.5
    along = np.array([0.0, 0.0, beta, 0, 0, 0])
    refs, _ = run(LoadShareRelease(), [HOLD + along] * 60 + [along], step(60, 1))
    assert refs[60, 0] == pytest.approx(20.0 * beta / (0.8 * G + beta), abs=1e-12)


def test_load_share_gain_offset_and_early_release():
    half = HOLD * 0.5
    refs, _ = run(
        LoadShareRelease(ReleasePolicyConfig(loadshare_gain=1.5)), [HOLD] * 60 + [half], step(60, 1)
    )
    assert refs[60, 0] == pytest.approx(15.0, abs=1e-12)  # 20 * clip(1.5 * 0.5, 0, 1)
    refs, _ = run(
        LoadShareRelease(ReleasePolicyConfig(loadshare_gain=2.5)), [HOLD] * 60 + [half], step(60, 1)
    )
    assert refs[60, 0] == pytest.approx(20.0, abs=1e-12)  # clipped at 1
    cfg = ReleasePolicyConfig(loadshare_offset=-12.0)
    refs, _ = run(LoadShareRelease(cfg), [HOLD] * 60 + [half], step(60, 1))
    assert refs[60, 0] == 0.0  # 10 - 12 < 0: clipped, never negative
    cfg = ReleasePolicyConfig(loadshare_offset=1.5)
    refs, _ = run(LoadShareRelease(cfg), [HOLD] * 60 + [half], step(60, 1))
    assert refs[60, 0] == pytest.approx(11.5, abs=1e-12)
    # a release before the calibration window ends calibrates on the samples seen so far (this one included)
    policy = LoadShareRelease()
    early = [HOLD * 1.0, HOLD * 1.1, HOLD * 1.2, HOLD * 0.6]
    refs, context = run(policy, early, [0, 0, 1, 1])
    np.testing.assert_allclose(policy.held_load(context), HOLD[:3] * 1.1, atol=1e-12)
    assert refs[2, 0] == 20.0  # share 1.2 / 1.1 is clipped at 1
    assert refs[3, 0] == pytest.approx(20.0 * 0.6 / 1.1, abs=1e-12)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("hold_grip", -1.0),
        ("hold_grip", math.nan),
        ("ramp_duration", 0.0),
        ("loadshare_calibration_start", -0.1),
        ("loadshare_calibration_duration", 0.001),
        ("loadshare_gain", 0.0),
        ("loadshare_offset", math.inf),
        ("horizon", 0),
        ("horizon", 70.0),
        ("hold_grip", True),
    ],
)
@pytest.mark.parametrize("cls", HAND_WRITTEN)
def test_bad_config_names_the_field(cls, field, value):
    with pytest.raises(ValueError, match=rf"^policy\.{field}: "):
        cls(ReleasePolicyConfig(**{field: value}))


def test_config_type_and_copy():
    with pytest.raises(ValueError, match="config: expected a ReleasePolicyConfig"):
        RampRelease(GripMPCConfig())
    cfg = ReleasePolicyConfig(hold_grip=12.0)
    policy = HoldRelease(cfg)
    cfg.hold_grip = 30.0  # later edits do not leak in
    assert policy.config.hold_grip == 12.0
    np.testing.assert_array_equal(run(policy, [HOLD], [0.0])[0][0], np.full(70, 12.0))


def test_factory_names_types_and_errors(forecaster):
    expected = {"threshold": ThresholdRelease, "loadshare": LoadShareRelease, "ramp": RampRelease}
    expected["hold"] = HoldRelease
    assert set(POLICIES) == {"lstm", "lstm_frozen", "constant_forecast", *expected}
    for name, cls in expected.items():
        assert type(make_release_policy(name, ReleasePolicyConfig())) is cls
    lstm = make_release_policy("lstm", ReleasePolicyConfig(hold_grip=1.0), forecaster=forecaster)
    assert isinstance(lstm, GripForcePredictor)
    assert lstm.config.hold_grip == 20.0  # the LSTM reads PredictorConfig, not the policy config
    assert lstm.after_release == "streaming"
    frozen = make_release_policy("lstm_frozen", forecaster=forecaster)
    assert isinstance(frozen, GripForcePredictor) and frozen.after_release == "frozen"
    constant = make_release_policy("constant_forecast", forecaster=forecaster)  # the trained one is not used
    assert isinstance(constant, GripForcePredictor) and constant.after_release == "streaming"
    assert isinstance(constant.forecaster, ConstantMeanForecaster)
    with pytest.raises(ValueError) as e:
        make_release_policy("nope", ReleasePolicyConfig())
    assert str(e.value) == (
        "release_policy: expected one of ('lstm', 'lstm_frozen', 'constant_forecast', 'threshold', "
        "'loadshare', 'ramp', 'hold'), got 'nope'"
    )
    with pytest.raises(ValueError, match=r"^policy\.ramp_duration: "):
        make_release_policy("ramp", ReleasePolicyConfig(ramp_duration=-1.0))


# -- small diagrams: policy -> GripController, and the DirectGripCommand ablation -----------------------
RELEASE_AT = 0.5 + DT / 2  # between ticks: the policy first reads release at tick 61 (t = 61/120 s)


def simulate(name, end=1.0):
    """A static 0.8 kg hold; release steps to 1 at RELEASE_AT. Returns (controller, direct) commands [N] at
    every tick up to ``end`` (after that tick's update) and the controller's no-slip floor [N]."""
    builder = DiagramBuilder()
    policy = builder.AddNamedSystem("policy", make_release_policy(name))
    controller = builder.AddNamedSystem("grip_controller", GripController(initial_grip=20.0))
    direct = builder.AddNamedSystem("direct", DirectGripCommand(initial_grip=20.0))
    wrench = builder.AddNamedSystem("wrench", ConstantVectorSource(HOLD))
    measured = builder.AddNamedSystem("measured", ConstantVectorSource([20.0]))
    release = builder.AddNamedSystem(
        "release",
        TrajectorySource(
            PiecewisePolynomial.ZeroOrderHold([0.0, RELEASE_AT, 10.0], np.array([[0.0, 1.0, 1.0]]))
        ),
    )
    builder.Connect(wrench.get_output_port(), policy.GetInputPort("wrench"))
    builder.Connect(release.get_output_port(), policy.GetInputPort("release"))
    builder.Connect(wrench.get_output_port(), controller.GetInputPort("wrench"))
    builder.Connect(measured.get_output_port(), controller.GetInputPort("grip_force_measured"))
    for sink in (controller, direct):
        builder.Connect(
            policy.GetOutputPort("grip_force_reference"), sink.GetInputPort("grip_force_reference")
        )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    commands = []
    for k in range(round(end * 120) + 1):
        simulator.AdvanceTo(k * DT + DT / 4)  # tick k's events have run
        commands.append(
            [
                controller.GetOutputPort("grip_force_command").Eval(controller.GetMyContextFromRoot(context))[
                    0
                ],
                direct.GetOutputPort("grip_force_command").Eval(direct.GetMyContextFromRoot(context))[0],
            ]
        )
    return np.array(commands)


FLOOR = 1.3 * 0.8 * G / (2 * 0.5)  # s m g / (2 mu) with GripMPCConfig's defaults: 10.2 N


@pytest.mark.parametrize(
    ("name", "after"),
    [("threshold", FLOOR), ("ramp", FLOOR), ("hold", 20.0), ("loadshare", 20.0)],  # static load: share 1
)
def test_policy_feeds_grip_controller_which_keeps_the_floor(name, after):
    commands = simulate(name)
    controller, direct = commands[:, 0], commands[:, 1]
    assert np.all(controller >= FLOOR - 1e-9)  # never below the no-slip grip of the static load
    np.testing.assert_allclose(controller[1:61], 20.0, atol=0.05)  # before release: tracks hold_grip
    np.testing.assert_allclose(direct[:62], 20.0, atol=1e-12)
    np.testing.assert_allclose(controller[-10:], after, atol=0.01)  # floor + GripMPC's 2 mN cushion
    if name == "threshold":  # the ablation: the same reference sent straight to the actuator opens it
        np.testing.assert_array_equal(direct[62:], 0.0)  # zeros computed at tick 61, commanded at 62
    if name == "ramp":  # the direct command at tick k is the ramp at k + 1 (the end of its period)
        for k in (62, 70, 76, 85, 90):
            e = k + 1 - 61
            assert direct[k] == pytest.approx(20.0 * max(0.0, 1 - e / 30), abs=1e-9)


def test_config_loads_from_yaml_as_a_scenario_nests_it():
    from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

    cfg = yaml_load_typed(schema=ReleasePolicyConfig, data="hold_grip: 15.5\nloadshare_offset: -1.0\n")
    assert (cfg.hold_grip, cfg.loadshare_offset, cfg.ramp_duration) == (15.5, -1.0, 0.25)
    assert yaml_load_typed(schema=ReleasePolicyConfig, data=yaml_dump_typed(cfg)) == cfg
    with pytest.raises(RuntimeError, match="ramp_durration"):
        yaml_load_typed(schema=ReleasePolicyConfig, data="ramp_durration: 1.0\n")


# -- bounds, messages, state layout and logs, each against values by hand ---------------------------------


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("hold_grip", -1.0, "expected a finite number >= 0.0, got -1.0"),
        ("ramp_duration", 0.0, "expected a finite number > 0.0, got 0.0"),
        ("loadshare_offset", math.inf, "expected a finite number, got inf"),
        ("horizon", 0, "expected an integer >= 1, got 0"),
    ],
)
def test_bad_config_messages_say_the_bound(field, value, message):
    with pytest.raises(ValueError) as error:
        RampRelease(ReleasePolicyConfig(**{field: value}))
    assert str(error.value) == f"policy.{field}: {message}"


def test_zero_hold_grip_and_an_immediate_calibration_are_accepted():
    """The inclusive bounds: hold_grip 0 (a giver that holds nothing) and loadshare_calibration_start 0."""
    cfg = ReleasePolicyConfig(hold_grip=0.0, loadshare_calibration_start=0.0)
    refs, _ = run(HoldRelease(cfg), [HOLD], [0.0])
    np.testing.assert_array_equal(refs[0], np.zeros(70))
    policy = LoadShareRelease(cfg)
    _, context = run(policy, [HOLD] * 36, np.zeros(36))  # on time after 36 samples: no skipped ones
    np.testing.assert_allclose(policy.held_load(context), HOLD[:3], atol=1e-12)


def test_a_short_calibration_window_averages_only_its_own_samples():
    """0.05 s = 6 samples after the 12 skipped: the held load is the mean of samples 12-17 (the window is
    shorter than the 100 ms tare window, so only its own samples count)."""
    ramp_up = [HOLD + [0.0, 0.0, 0.01 * k, 0.0, 0.0, 0.0] for k in range(30)]
    policy = LoadShareRelease(ReleasePolicyConfig(loadshare_calibration_duration=0.05))
    _, context = run(policy, ramp_up, np.zeros(30))
    np.testing.assert_allclose(policy.held_load(context), [0.0, 0.0, HOLD[2] + 0.01 * 14.5], atol=1e-12)


def test_release_input_of_exactly_one_half_is_set():
    refs, context = run(ThresholdRelease(), [HOLD] * 2, [0.0, 0.5])
    np.testing.assert_array_equal(refs[1], np.zeros(70))


@pytest.mark.parametrize(
    ("cls", "size"),
    [(HoldRelease, 2), (ThresholdRelease, 2), (RampRelease, 2), (LoadShareRelease, 2 + 6 + 6 * 12)],
)
def test_initial_state_is_the_documented_layout(cls, size):
    """Reference (70) at hold_grip; memory: latch 0, elapsed 0, then (load share) count 0, calibrated 0,
    share 1, held load 0 (3) and a 100 ms buffer of 12 wrench samples, all 0."""
    context = cls().CreateDefaultContext()
    np.testing.assert_array_equal(context.get_discrete_state(0).get_value(), np.full(70, 20.0))
    expected = np.zeros(size)
    if cls is LoadShareRelease:
        expected[4] = 1.0
    np.testing.assert_array_equal(context.get_discrete_state(1).get_value(), expected)


@pytest.mark.parametrize("cls", (ThresholdRelease, LoadShareRelease))
def test_a_dropped_sample_after_release_changes_no_state_of_an_unclocked_policy(cls):
    policy = cls()
    _, context = run(policy, [HOLD] * 60 + [HOLD * 0.5] * 2, step(60, 2))
    before = [context.get_discrete_state(i).get_value().copy() for i in range(2)]
    _, context = run(policy, [NAN], [1.0], context)
    for i in range(2):
        np.testing.assert_array_equal(context.get_discrete_state(i).get_value(), before[i])


def test_the_log_lines_of_release_and_calibration(caplog):
    caplog.set_level("INFO", logger="gripmpc.systems.policies")
    hold = np.array([0.0, 0.0, 7.84812, 0.0, 0.0, 0.0])
    run(ThresholdRelease(), [hold] * 4, step(1, 3))
    assert caplog.messages == ["ThresholdRelease: release starts"]  # once: latched
    caplog.clear()
    run(LoadShareRelease(), [hold] * CAL_END, np.zeros(CAL_END))
    assert caplog.messages == ["load share calibrated: held load [0.0, 0.0, 7.848] N"]
    caplog.clear()
    run(LoadShareRelease(), [hold] * 3, step(2, 1))
    assert caplog.messages == [
        "load share calibrated early, at release: held load [0.0, 0.0, 7.848] N",
        "LoadShareRelease: release starts",
    ]


@pytest.mark.parametrize(
    ("held", "share"),
    [(1e-6, 0.5), (1e-7, 1.0), (0.0, 1.0)],
    ids=["|L_hold| = 1e-6 N: a load", "1e-7 N: nothing held", "0: nothing held"],
)
def test_load_share_of_a_tiny_held_load(held, share):
    """|L_hold| >= 1e-6 N is a load; below, the share reads 1 (the giver keeps holding). Released at once, the
    policy calibrates on the first sample; the next one carries half of it. Gain 0.25: 20 N x 0.25 x share."""
    policy = LoadShareRelease(ReleasePolicyConfig(loadshare_gain=0.25))
    w = np.array([0.0, 0.0, held, 0.0, 0.0, 0.0])
    refs, context = run(policy, [w, w * 0.5], [1.0, 1.0])
    assert policy.held_load(context)[2] == held
    assert refs[1, 0] == pytest.approx(20.0 * 0.25 * share, abs=1e-12)


def test_factory_passes_the_lstm_its_config_and_forecaster(forecaster):
    from gripmpc.systems.predictor import PredictorConfig

    lstm = make_release_policy(
        "lstm", predictor_config=PredictorConfig(hold_grip=12.0), forecaster=forecaster
    )
    assert lstm.config.hold_grip == 12.0
    with pytest.raises(ValueError, match="^forecaster: object has no "):
        make_release_policy("lstm", forecaster=object())


def test_more_bounds_and_messages():
    with pytest.raises(ValueError) as error:
        LoadShareRelease(ReleasePolicyConfig(loadshare_calibration_duration=0.0))
    assert (
        str(error.value) == "policy.loadshare_calibration_duration: expected a finite number > 0.0, got 0.0"
    )
    with pytest.raises(ValueError) as error:
        HoldRelease(GripMPCConfig())
    assert str(error.value) == "config: expected a ReleasePolicyConfig, got GripMPCConfig"
    # the smallest accepted: one calibration sample (its held load is that sample), a horizon of 1
    cfg = ReleasePolicyConfig(loadshare_calibration_duration=1 / 120, horizon=1)
    policy = LoadShareRelease(cfg)
    refs, context = run(policy, [HOLD * 0.9] * 12 + [HOLD, HOLD * 0.5], step(13, 1))
    np.testing.assert_allclose(policy.held_load(context), HOLD[:3], atol=1e-12)
    assert refs.shape == (14, 1) and refs[-1, 0] == pytest.approx(10.0, abs=1e-12)
    refs, _ = run(RampRelease(cfg), [HOLD] * 16, step(1, 15))
    assert refs[:, 0] == pytest.approx([20.0] + [20.0 * (1 - e / 30) for e in range(15)], abs=1e-12)
