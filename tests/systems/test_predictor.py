"""GripForcePredictor: ports and rate, the same numbers as the plain GripForecaster on a recorded handover,
arming schedule, release scaling, NaN samples, context cloning, the rotation parameter, a small Diagram."""

import dataclasses as dc
from pathlib import Path

import numpy as np
import pytest
import torch
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from gripmpc.data.handover import giver_hold_tare
from gripmpc.data.sensor_map import held_mass_kg, wrist_to_middle_sensor
from gripmpc.systems.frames import DEFAULT_R_IG, interaction_wrench, wrist_wrench
from gripmpc.systems.predictor import GripForcePredictor, PredictorConfig

torch.set_num_threads(1)
DT = 1 / 120
HOLD = np.array([0.0, 0.0, 0.8 * 9.81, 0.0, 0.0, 0.0])  # wrist wrench of a static 0.8 kg hold, in G
NAN = np.full(6, np.nan)
SAMPLE = [Path(__file__).resolve().parents[1] / "fixtures" / "handovers_rpl_sample" / "handover_sample"]


@pytest.fixture(scope="module")
def recorded() -> np.ndarray:
    """(T, 6) wrist wrench in G a robot giver would read in the real Handovers@RPL sample handover.

    The recorded interaction wrench (frame I), tared on the giver-only hold before the taker's grip passes
    1 N, mapped back to G on top of a static 0.8 kg hold; from 20 samples after the giver picks the baton up
    (index 260) until the taker holds it (index 600).
    """
    folder = next((p for p in SAMPLE if p.is_dir()), None)
    if folder is None:
        pytest.skip("the Handovers@RPL sample is not here")
    read = lambda name: np.loadtxt(folder / name, delimiter=",", skiprows=1)  # noqa: E731
    interaction = read("Wrench_interaction_saved.csv")
    taker = -read("Wrench_taker_saved.csv")[:, 2]
    hold_end = int(np.argmax(taker[260:] > 1.0)) + 260
    return wrist_wrench(interaction[260:600] - giver_hold_tare(interaction, hold_end), HOLD)


def run(predictor, wrenches, release=None, context=None):
    """Tick once per sample; returns (references (T, 70), forecasts (T, 70), context)."""
    context = context or predictor.CreateDefaultContext()
    release = np.zeros(len(wrenches)) if release is None else release
    refs, fcs = [], []
    for w, r in zip(wrenches, release, strict=True):
        predictor.GetInputPort("wrench").FixValue(context, np.asarray(w, dtype=float))
        predictor.GetInputPort("release").FixValue(context, [float(r)])
        context.SetDiscreteState(predictor.EvalUniquePeriodicDiscreteUpdate(context))
        refs.append(predictor.GetOutputPort("grip_force_reference").Eval(context).copy())
        fcs.append(predictor.GetOutputPort("forecast").Eval(context).copy())
    return np.array(refs), np.array(fcs), context


def plain_forecasts(forecaster, wrenches, config):
    """The documented two-lane schedule run with the plain GripForecaster's own reset()/update(), fed the
    middle sensor's wrench (gripmpc.data.sensor_map) and the held mass of each lane's tare.

    Returns (T, 70) the forecast of the older armed lane at each sample (NaN before any lane is armed), and
    the window start of that lane.
    """
    W = round(config.window_max * 120)
    first = [max(1, round(config.arm_delay * 120)) - 1, max(1, round(config.arm_delay * 120)) - 1 + W // 2]
    out = np.full((len(wrenches), 2, 70), np.nan)
    start = np.full((len(wrenches), 2), -1)
    for lane in (0, 1):
        armed_at, tare = None, None
        for k, w in enumerate(wrenches):
            if k >= first[lane] and (k - first[lane]) % W == 0:
                armed_at, tare = k, giver_hold_tare(wrenches[max(0, k - 11) : k + 1])
                forecaster.reset()
            if armed_at is not None:
                x = wrist_to_middle_sensor(interaction_wrench(w, tare, DEFAULT_R_IG))
                out[k, lane] = forecaster.update(x, held_mass_kg=held_mass_kg(tare))
                start[k, lane] = armed_at
    older = np.where((start[:, 1] < 0) | ((start[:, 0] >= 0) & (start[:, 0] < start[:, 1])), 0, 1)
    return out[np.arange(len(wrenches)), older], start[np.arange(len(wrenches)), older]


def test_ports_sizes_rate_and_no_feedthrough(forecaster):
    predictor = GripForcePredictor(forecaster=forecaster)
    assert [predictor.get_input_port(i).get_name() for i in range(2)] == ["wrench", "release"]
    assert predictor.GetInputPort("wrench").size() == 6 and predictor.GetInputPort("release").size() == 1
    for name in ("grip_force_reference", "forecast"):
        port = predictor.GetOutputPort(name)
        assert port.size() == 70
        assert not predictor.HasDirectFeedthrough(output_port=port.get_index())
    event = predictor.GetUniquePeriodicDiscreteUpdateAttribute()
    assert event.period_sec() == DT and event.offset_sec() == 0.0
    assert predictor.num_discrete_state_groups() == 3  # reference, forecast, memory


def test_constructs_with_no_arguments_from_the_shipped_checkpoint():
    predictor = GripForcePredictor()
    context = predictor.CreateDefaultContext()
    np.testing.assert_array_equal(predictor.GetOutputPort("grip_force_reference").Eval(context), 20.0)


def test_same_numbers_as_the_plain_forecaster_on_the_recorded_handover(forecaster, recorded):
    config = PredictorConfig()
    predictor = GripForcePredictor(config, forecaster=forecaster)
    refs, fcs, context = run(predictor, recorded)
    expected, start = plain_forecasts(forecaster, recorded, config)
    armed = start >= 0
    assert armed.sum() == len(recorded) - round(config.arm_delay * 120) + 1
    np.testing.assert_allclose(fcs[armed], expected[armed], atol=1e-6)
    np.testing.assert_array_equal(fcs[~armed], 0.0)
    # no release: the learned grip level of the older lane, hold_grip * min(1, forecast[0] / f_hold)
    np.testing.assert_allclose(
        refs, np.repeat(followed(fcs[:, 0], armed, config)[:, None], 70, axis=1), atol=1e-9
    )
    held = GripForcePredictor(dc.replace(config, follow_before_release=False), forecaster=forecaster)
    np.testing.assert_array_equal(run(held, recorded)[0], config.hold_grip)  # the ablation: hold throughout
    # and the whole-window path (torch, float64) agrees at the last sample
    k = len(recorded) - 1
    tare = giver_hold_tare(recorded[max(0, start[k] - 11) : start[k] + 1])
    window = wrist_to_middle_sensor(interaction_wrench(recorded[start[k] : k + 1], tare))
    np.testing.assert_allclose(fcs[k], forecaster.predict(window, held_mass_kg(tare)), atol=1e-6)


class _MassSpy:
    """The shipped forecaster, recording the held mass [kg] and input wrench of every step."""

    def __init__(self, inner):
        self._inner, self.masses, self.inputs = inner, [], []

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def step(self, state, wrench, held_mass_kg=None):
        self.masses.append(held_mass_kg)
        self.inputs.append(np.array(wrench))
        return self._inner.step(state, wrench, held_mass_kg=held_mass_kg)


def test_the_forecaster_reads_the_mass_held_and_the_middle_sensors_share_of_a_load(forecaster):
    """A 1.4 kg hold: every step gets 1.4 kg (|f| / g of the tare). Then the taker takes 2 N of weight: the
    wrist reads f_z 2 N lower in G; the middle sensor the model was trained on sees 0.80 of it, along y_I."""
    g = 9.81
    hold = np.array([0.0, 0.0, 1.4 * g, 0.0, 0.0, 0.0])
    spy = _MassSpy(forecaster)
    predictor = GripForcePredictor(forecaster=spy)
    run(predictor, [hold] * 60 + [hold - [0.0, 0.0, 2.0, 0.0, 0.0, 0.0]] * 5)
    assert spy.masses and np.allclose(spy.masses, 1.4, atol=1e-12)
    np.testing.assert_allclose(spy.inputs[0], 0.0, atol=1e-12)  # tared on the hold itself
    f_I = spy.inputs[-1][:3]
    assert abs(f_I[1]) == pytest.approx(0.80 * 2.0, abs=1e-9)  # kappa = 0.28 + 0.52 of the 2 N
    assert np.abs(f_I[[0, 2]]).max() < 1e-9


def test_the_window_at_release_lies_in_the_stagger_range(forecaster):
    config = PredictorConfig()
    predictor = GripForcePredictor(config, forecaster=forecaster)
    n = 300
    _, start = plain_forecasts(forecaster, np.tile(HOLD, (n, 1)), config)
    for release_at in (100, 147, 148, 149, 150, 208, 209, 250, 299):  # lane A re-arms at 149, B at 209
        release = (np.arange(n) >= release_at).astype(float)
        _, _, context = run(predictor, [HOLD] * (release_at + 1), release[: release_at + 1])
        window = predictor.scalars(context)["release_window"]
        assert window == release_at - start[release_at] + 1, release_at  # the documented schedule
        assert 60 < window <= 120, (release_at, window)  # (window_max / 2, window_max] at 120 Hz


def hold_levels(f0, armed, config):
    """f_hold by hand: the exponential average of forecast[0] since the first armed sample (0 before)."""
    gain = 1.0 - np.exp(-1.0 / (120.0 * config.hold_level_time_constant))
    level, out = 0.0, np.zeros(len(f0))
    for k, (f, on) in enumerate(zip(f0, armed, strict=True)):
        if on:
            level = f if level <= 0.0 else level + gain * (f - level)
        out[k] = level
    return out


def followed(f0, armed, config):
    """The documented reference before release, by hand: hold_grip * min(1, forecast[0] / f_hold)."""
    level = hold_levels(f0, armed, config)
    ratio = np.maximum(f0, 0.0) / np.maximum(level, 1e-12)
    follows = armed & (level >= config.min_forecast_start)
    return np.where(follows, config.hold_grip * np.minimum(1.0, ratio), config.hold_grip)


def played(profile, j):
    """The frozen profile j ticks in, zeros past its end (by hand)."""
    return np.concatenate([profile[j:], np.zeros(min(j, len(profile)))])[: len(profile)]


def test_frozen_release_plays_out_the_release_start_forecast(forecaster, recorded):
    config = PredictorConfig(hold_grip=15.0)
    predictor = GripForcePredictor(config, forecaster=forecaster, after_release="frozen")
    assert predictor.after_release == "frozen"
    release_at = 150
    release = (np.arange(len(recorded)) >= release_at).astype(float)
    refs, fcs, context = run(predictor, recorded, release)
    np.testing.assert_array_equal(refs[:release_at], 15.0)
    scale = min(15.0 / max(fcs[release_at, 0], config.min_forecast_start), config.max_scale)
    assert predictor.scalars(context)["scale"] == pytest.approx(scale)
    for j in (0, 1, 30, 69, 70, 150):
        expected = np.maximum(scale * played(fcs[release_at], j), 0.0)
        np.testing.assert_allclose(refs[release_at + j], expected, atol=1e-12)
    np.testing.assert_array_equal(refs[release_at + 70 :], 0.0)  # past the horizon: released
    assert not np.allclose(fcs[release_at + 30], fcs[release_at])  # the stream went on, the plan did not
    # a dropped sample during playback still advances it by one tick
    with_nan = recorded.copy()
    with_nan[release_at + 10] = np.nan
    refs_nan, _, _ = run(predictor, with_nan, release)
    np.testing.assert_allclose(refs_nan[release_at + 10], refs[release_at + 10], atol=1e-12)
    np.testing.assert_allclose(refs_nan[release_at + 20], refs[release_at + 20], atol=1e-12)


def test_streaming_release_scales_the_latest_forecast(forecaster, recorded):
    config = PredictorConfig(hold_grip=15.0)
    predictor = GripForcePredictor(config, forecaster=forecaster)  # streaming: the default
    assert predictor.after_release == "streaming"
    release_at = 150
    release = (np.arange(len(recorded)) >= release_at).astype(float)
    refs, fcs, context = run(predictor, recorded, release)
    armed = np.arange(len(recorded)) >= round(config.arm_delay * 120) - 1
    np.testing.assert_allclose(
        refs[:release_at],
        np.repeat(followed(fcs[:release_at, 0], armed[:release_at], config)[:, None], 70, axis=1),
    )
    level = hold_levels(fcs[:, 0], armed, config)[release_at]  # f_hold as of the release tick
    scale = min(15.0 / max(level, config.min_forecast_start), config.max_scale)
    assert predictor.scalars(context)["hold_level"] == pytest.approx(level)
    assert predictor.scalars(context)["scale"] == pytest.approx(scale)
    np.testing.assert_allclose(refs[release_at:], np.maximum(scale * fcs[release_at:], 0.0), atol=1e-12)
    # the reference goes on from the followed level: no step at the release tick
    assert abs(refs[release_at, 0] - refs[release_at - 1, 0]) < 1.0
    assert (refs >= 0).all() and (refs <= 15.0 + 1e-9).all()
    # after release only the active lane streams: it never re-arms, its window keeps growing
    s = predictor.scalars(context)
    assert (
        s["released"]
        and s["window"][s["active_lane"]] == s["release_window"] + len(recorded) - 1 - release_at
    )


def test_before_release_the_grip_follows_the_learned_level_down_as_the_load_goes(forecaster):
    """On a quiet 0.8 kg hold the streaming reference stays within 10 % below hold_grip; when the taker takes
    load (the wrist reads 0.25 N less weight per tick, 3 N in all) it falls with the learned grip, before any
    release; the paper's frozen mode and the ablation hold hold_grip until release."""
    rng = np.random.default_rng(0)
    quiet = HOLD + rng.normal(0.0, 0.05, (240, 6)) * [1, 1, 1, 0.05, 0.05, 0.05]
    taking = HOLD - np.outer(np.minimum(np.arange(1, 25), 12) * 0.25, [0, 0, 1, 0, 0, 0])
    wrenches = np.vstack([quiet, taking])
    refs = run(GripForcePredictor(forecaster=forecaster), wrenches)[0][:, 0]
    hold = PredictorConfig().hold_grip
    assert refs[60:240].min() >= 0.9 * hold and refs.max() <= hold
    assert refs[240 + 12] < 0.8 * hold  # 3 N taken: the grip has fallen, release not yet started
    for predictor in (
        GripForcePredictor(forecaster=forecaster, after_release="frozen"),
        GripForcePredictor(PredictorConfig(follow_before_release=False), forecaster=forecaster),
        GripForcePredictor(forecaster=_ZeroForecast(forecaster)),  # no hold level: nothing to follow
    ):
        np.testing.assert_array_equal(run(predictor, wrenches)[0], hold)


class _ZeroForecast:
    """The shipped forecaster's recurrent state with an all-zero forecast."""

    def __init__(self, inner):
        self._inner = inner

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def step(self, state, wrench, held_mass_kg=None):
        new_state, f = self._inner.step(state, wrench, held_mass_kg=held_mass_kg)
        return new_state, np.zeros_like(f)


def test_release_before_arming_arms_on_the_spot(forecaster):
    predictor = GripForcePredictor(PredictorConfig(arm_delay=1.0), forecaster=forecaster)
    refs, fcs, context = run(predictor, [HOLD] * 5, np.ones(5))
    s = predictor.scalars(context)
    assert s["released"] and s["active_lane"] == 0 and s["window"][0] == 5
    assert np.isfinite(refs).all() and not np.allclose(fcs, 0.0)


@pytest.mark.parametrize("after_release", ["streaming", "frozen"])
def test_nan_samples_are_skipped_and_never_reach_the_output(forecaster, recorded, after_release):
    predictor = GripForcePredictor(forecaster=forecaster, after_release=after_release)
    drop = np.zeros(len(recorded), bool)
    drop[[5, 40, 41, 42, 130, 200, 201] + ([250] if after_release == "streaming" else [])] = True
    with_nan = np.where(drop[:, None], NAN, recorded)
    release = (np.arange(len(recorded)) >= 220).astype(float)
    refs, fcs, _ = run(predictor, with_nan, release)
    assert np.isfinite(refs).all() and np.isfinite(fcs).all()
    # a dropped sample changes no state: the same as the sequence without those samples
    refs_kept, fcs_kept, _ = run(predictor, recorded[~drop], release[~drop])
    np.testing.assert_allclose(refs[~drop], refs_kept, atol=1e-12)
    np.testing.assert_allclose(fcs[~drop], fcs_kept, atol=1e-12)
    # and at a dropped sample the outputs hold the previous tick's values
    np.testing.assert_array_equal(refs[41], refs[39])


def test_all_state_lives_in_the_context(forecaster, recorded):
    predictor = GripForcePredictor(forecaster=forecaster)
    _, _, context = run(predictor, recorded[:150])
    clone = context.Clone()
    refs_a, fcs_a, _ = run(predictor, recorded[150:], np.ones(len(recorded) - 150), context)
    _, _, _ = run(predictor, recorded[::-1])  # another context in between must not leak in
    refs_b, fcs_b, _ = run(predictor, recorded[150:], np.ones(len(recorded) - 150), clone)
    np.testing.assert_array_equal(refs_a, refs_b)
    np.testing.assert_array_equal(fcs_a, fcs_b)


def test_the_rotation_parameter_maps_a_turned_gripper_to_the_same_forecast(forecaster, recorded):
    """Gripper turned by Q about z reads W_G' = blockdiag(Q, Q) W_G; with R_IG' = R_IG Qᵀ nothing changes."""
    c, s = np.cos(0.7), np.sin(0.7)
    Q = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # v_G' = Q v_G
    turned = np.concatenate([recorded[:, :3] @ Q.T, recorded[:, 3:] @ Q.T], axis=1)
    base = GripForcePredictor(forecaster=forecaster)
    rotated = GripForcePredictor(PredictorConfig(R_IG=(DEFAULT_R_IG @ Q.T).tolist()), forecaster=forecaster)
    _, fcs, _ = run(base, recorded[:200])
    _, fcs_turned, _ = run(rotated, turned[:200])
    np.testing.assert_allclose(fcs_turned, fcs, atol=1e-9)
    _, fcs_wrong, _ = run(base, turned[:200])  # the default rotation on the turned gripper differs
    assert np.abs(fcs_wrong - fcs).max() > 1e-3


@pytest.mark.parametrize(
    "field, value",
    [
        ("hold_grip", -1.0),
        ("arm_delay", -0.1),
        ("window_max", 0.0),
        ("window_max", 0.004),
        ("min_forecast_start", 0.0),
        ("max_scale", float("inf")),
        ("hold_level_time_constant", 0.0),
        ("follow_before_release", "yes"),
        ("R_IG", np.diag([1.0, 1.0, -1.0]).tolist()),
    ],
)
def test_bad_config_names_the_field(forecaster, field, value):
    with pytest.raises(ValueError, match=f"PredictorConfig.{field}"):
        GripForcePredictor(PredictorConfig(**{field: value}), forecaster=forecaster)


def test_bad_after_release_is_named(forecaster):
    with pytest.raises(
        ValueError, match=r"after_release: expected one of \('frozen', 'streaming'\), got 'later'"
    ):
        GripForcePredictor(forecaster=forecaster, after_release="later")


@pytest.mark.parametrize("name", ["nope.npz", "nope.pt"])
def test_a_bad_checkpoint_names_the_file(tmp_path, name):
    bad = tmp_path / name
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match=name):
        GripForcePredictor(PredictorConfig(checkpoint=str(bad)))


def test_in_a_diagram_it_replays_like_the_ticks(forecaster, recorded):
    """TrajectorySource (sample k at t = k/120) -> predictor; the Simulator's 120 Hz events see sample k."""
    n = 120
    times = np.arange(n) * DT
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, recorded[:n].T)))
    release = builder.AddSystem(ConstantVectorSource([0.0]))
    predictor = builder.AddNamedSystem("predictor", GripForcePredictor(forecaster=forecaster))
    builder.Connect(source.get_output_port(), predictor.GetInputPort("wrench"))
    builder.Connect(release.get_output_port(), predictor.GetInputPort("release"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo((n - 1) * DT + 1e-6)  # runs the events at samples 0 .. n-1
    context = predictor.GetMyContextFromRoot(simulator.get_context())
    _, fcs, _ = run(predictor, recorded[:n])
    np.testing.assert_allclose(predictor.GetOutputPort("forecast").Eval(context), fcs[-1], atol=1e-9)
    assert predictor.scalars(context)["n_valid"] == n


def test_the_config_loads_from_yaml_with_drakes_typed_loader():
    from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

    config = yaml_load_typed(schema=PredictorConfig, data="hold_grip: 15\nR_IG: [[1,0,0],[0,1,0],[0,0,1]]\n")
    assert config.hold_grip == 15.0 and config.R_IG == np.eye(3).tolist() and config.checkpoint is None
    assert yaml_load_typed(schema=PredictorConfig, data=yaml_dump_typed(config)) == config


@pytest.mark.parametrize("after_release", ["streaming", "frozen"])
def test_the_system_is_its_pure_step_and_its_state_the_packed_named_state(forecaster, after_release):
    """Tick by tick (a hold, dropped samples, the taker taking the load, release), the LeafSystem's outputs
    and memory are bit for bit those of :func:`gripmpc.control.lanes.predictor_step` run alone on the same
    inputs: the system adds nothing but the packing."""
    from gripmpc.control.lanes import PredictorState, predictor_step

    system = GripForcePredictor(forecaster=forecaster, after_release=after_release)
    context = system.CreateDefaultContext()
    p = system._params
    state = PredictorState.initial(forecaster.initial_state(), p)
    reference, forecast = np.full(p.horizon, 20.0), np.zeros(p.horizon)
    assert np.array_equal(context.get_discrete_state(2).get_value(), state.pack())
    rng = np.random.default_rng(3)
    for k in range(300):
        load = 7.85 * (1.0 - min(max((k - 150) / 60, 0.0), 1.0))  # the taker takes the load from tick 150
        w = np.array([0.0, 0.0, load, 0.0, 0.0, 0.0]) + 0.05 * rng.standard_normal(6)
        if k in (40, 160, 161):
            w[2] = np.nan  # dropped samples
        release = 1.0 if k >= 170 else 0.0
        system.GetInputPort("wrench").FixValue(context, w)
        system.GetInputPort("release").FixValue(context, [release])
        context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
        state, reference, forecast = predictor_step(state, reference, forecast, w, release, p, forecaster)
        assert np.array_equal(system.GetOutputPort("grip_force_reference").Eval(context), reference), k
        assert np.array_equal(system.GetOutputPort("forecast").Eval(context), forecast), k
        assert np.array_equal(context.get_discrete_state(2).get_value(), state.pack()), k
    assert system.scalars(context)["released"] and state.released == 1.0
    assert reference.max() < 20.0  # the release has started to lower the reference
