"""WristForceTorqueSensor: [tau, f] -> [f, tau] in one adapter, the gripper's weight zeroed, 120 Hz sampling,
and the fault options (noise, bias, quantisation, dropout) deterministic per seed."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder

from gripmpc.sim.scene import add_handover_scene, model_mass
from gripmpc.sim.sensors import WristForceTorqueSensor, reaction_to_wrist_wrench

G = 9.81


@pytest.fixture(scope="module")
def plant_and_scene():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    scene = add_handover_scene(plant, scene_graph)
    plant.Finalize()
    return plant, scene


def make(plant_and_scene, **kwargs):
    plant, scene = plant_and_scene
    sensor = WristForceTorqueSensor(plant, scene.wrist_weld, scene.giver, **kwargs)
    return sensor, sensor.CreateDefaultContext(), plant, scene


def feed(sensor, context, plant, scene, tau, f):
    """Fix the reaction input: the wrist weld gets SpatialForce(tau, f), every other joint zero."""
    forces = [SpatialForce(np.zeros(3), np.zeros(3)) for _ in range(plant.num_joints())]
    forces[int(scene.wrist_weld.index())] = SpatialForce(np.asarray(tau, float), np.asarray(f, float))
    sensor.GetInputPort("reaction_forces").FixValue(context, AbstractValue.Make(forces))


def tick(sensor, context):
    context.SetDiscreteState(sensor.EvalUniquePeriodicDiscreteUpdate(context))
    return sensor.GetOutputPort("wrench").Eval(context)


def test_ports_rate_and_no_feedthrough(plant_and_scene):
    sensor, context, _, _ = make(plant_and_scene)
    assert sensor.GetOutputPort("wrench").size() == 6
    assert not sensor.HasAnyDirectFeedthrough()
    event = sensor.GetUniquePeriodicDiscreteUpdateAttribute()
    assert event.period_sec() == 1 / 120 and event.offset_sec() == 0.0


def test_adapter_swaps_drake_order_and_removes_the_gripper_weight(plant_and_scene):
    """Static hold of m = 0.8 kg: the world pushes the palm up with (m_G + m) g; the sensor must read
    (0, 0, m g) in [f, tau] order. A reaction torque (1, 2, 3) N m must land in entries 3..5, not 0..2."""
    sensor, context, plant, scene = make(plant_and_scene)
    m_G = model_mass(plant, scene.giver)
    # The gripper's centre of mass lies at x_G < 0 (palm behind the grasp): its weight's torque about G is
    # p x w; the world's reaction torque in a static hold cancels it, so the zeroed torque is 0.
    p = plant.CalcCenterOfMassPositionInWorld(plant.CreateDefaultContext(), [scene.giver])
    w = np.array([0.0, 0.0, -m_G * G])
    tau_world = -np.cross(p, w)
    feed(sensor, context, plant, scene, tau_world, [0.0, 0.0, (m_G + 0.8) * G])
    wrench = tick(sensor, context)
    np.testing.assert_allclose(wrench, [0, 0, 0.8 * G, 0, 0, 0], atol=1e-9)
    feed(sensor, context, plant, scene, tau_world + [1.0, 2.0, 3.0], [0.5, -0.25, (m_G + 0.8) * G])
    wrench = tick(sensor, context)
    np.testing.assert_allclose(wrench, [0.5, -0.25, 0.8 * G, 1.0, 2.0, 3.0], atol=1e-9)


def test_reaction_to_wrist_wrench_by_hand():
    out = reaction_to_wrist_wrench(
        np.array([1.0, 2, 3, 4, 5, 6]), np.array([0, 0, -10.0]), np.array([0.1, 0, 0])
    )
    # f = f_world + w; tau = tau_world + p x w, p x w = (0.1, 0, 0) x (0, 0, -10) = (0, 1, 0)
    np.testing.assert_allclose(out, [4, 5, -4, 1, 3, 3])


def test_output_holds_between_samples(plant_and_scene):
    sensor, context, plant, scene = make(plant_and_scene)
    feed(sensor, context, plant, scene, np.zeros(3), [0, 0, 20.0])
    before = sensor.GetOutputPort("wrench").Eval(context).copy()
    np.testing.assert_array_equal(before, 0.0)  # state, not the input: nothing until the sample
    assert tick(sensor, context)[2] != 0.0


def test_bias_noise_quantisation_and_dropout(plant_and_scene):
    plant, scene = plant_and_scene
    m_G = model_mass(plant, scene.giver)
    p = plant.CalcCenterOfMassPositionInWorld(plant.CreateDefaultContext(), [scene.giver])
    tau_world = -np.cross(p, [0.0, 0.0, -m_G * G])

    def series(n=400, **kwargs):
        sensor, context, _, _ = make(plant_and_scene, **kwargs)
        feed(sensor, context, plant, scene, tau_world, [0.0, 0.0, (m_G + 0.8) * G])
        return np.array([tick(sensor, context).copy() for _ in range(n)])

    biased = series(bias=0.3)
    np.testing.assert_allclose(
        biased[:, :3], np.array([0.3, 0.3, 0.8 * G + 0.3]) + 0 * biased[:, :3], atol=1e-9
    )
    np.testing.assert_allclose(biased[:, 3:], 0.3 * 0.05, atol=1e-9)

    drifting = series(n=240, bias=0.3, drift_rate=-0.5)  # sample k at k/120 s: offset 0.3 - 0.5 k/120 N
    offset = 0.3 - 0.5 * np.arange(240) / 120
    np.testing.assert_allclose(drifting[:, 0], offset, atol=1e-9)
    np.testing.assert_allclose(drifting[:, 2], 0.8 * G + offset, atol=1e-9)
    np.testing.assert_allclose(drifting[:, 5], 0.05 * offset, atol=1e-9)

    noisy = series(noise_std=0.2, seed=3)
    assert np.std(noisy[:, 0]) == pytest.approx(0.2, rel=0.2)
    assert np.std(noisy[:, 3]) == pytest.approx(0.2 * 0.05, rel=0.2)
    np.testing.assert_array_equal(noisy, series(noise_std=0.2, seed=3))  # same seed, same samples
    assert not np.array_equal(noisy, series(noise_std=0.2, seed=4))

    quantised = series(n=5, quantization=0.5)
    np.testing.assert_allclose(quantised[:, 2], round(0.8 * G / 0.5) * 0.5)

    dropped = series(dropout_probability=0.25, seed=1)
    nan_rows = np.isnan(dropped).any(axis=1)
    assert np.isnan(dropped[nan_rows]).all()  # a dropped sample is NaN in all six entries
    assert nan_rows.mean() == pytest.approx(0.25, abs=0.07)


@pytest.mark.parametrize(
    "bad",
    [
        dict(noise_std=-1.0),
        dict(dropout_probability=1.0),
        dict(period=0.0),
        dict(torque_scale=0.0),
        dict(bias=float("nan")),
        dict(drift_rate=float("inf")),
    ],
)
def test_bad_options_raise_naming_them(plant_and_scene, bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        make(plant_and_scene, **bad)


@settings(max_examples=200, deadline=None)
@given(
    coeffs=arrays(float, 6, elements=st.floats(-100, 100)),
    weight=arrays(float, 3, elements=st.floats(-20, 20)),
    p=arrays(float, 3, elements=st.floats(-0.2, 0.2)),
)
def test_adapter_is_newton_euler_in_gripmpc_order(coeffs, weight, p):
    """Any reaction [tau, f]: the output is [f + w, tau + p x w] (np.cross as the second computation)."""
    out = reaction_to_wrist_wrench(coeffs, weight, p)
    np.testing.assert_allclose(out[:3], coeffs[3:] + weight, atol=1e-12)
    np.testing.assert_allclose(out[3:], coeffs[:3] + np.cross(p, weight), atol=1e-9)


@settings(max_examples=300, deadline=None)
@given(
    coeffs=arrays(float, 6, elements=st.floats(-100, 100)),
    weight=arrays(float, 3, elements=st.floats(-20, 20)),
    p=arrays(float, 3, elements=st.floats(-0.2, 0.2)),
)
def test_the_adapter_on_python_floats_is_the_numpy_expression_bit_for_bit(coeffs, weight, p):
    """[f + w, tau + p x w] as (3,) numpy sums (p x w entry by entry): the same bits, signed zeros too."""
    (px, py, pz), (wx, wy, wz) = p, weight
    p_cross_w = np.array([py * wz - pz * wy, pz * wx - px * wz, px * wy - py * wx])
    expected = np.concatenate([coeffs[3:] + weight, coeffs[:3] + p_cross_w])
    assert reaction_to_wrist_wrench(coeffs, weight, p).tobytes() == expected.tobytes()


def _spike_source(plant, scene, spike: float, start: float, end: float):
    """A reaction-forces source: a static 0.8 kg hold, plus ``spike`` N along z_G at t in [start, end)."""
    from pydrake.systems.framework import LeafSystem

    m_G = model_mass(plant, scene.giver)
    p = plant.CalcCenterOfMassPositionInWorld(plant.CreateDefaultContext(), [scene.giver])
    tau_world = -np.cross(p, [0.0, 0.0, -m_G * G])
    weld, n_joints = int(scene.wrist_weld.index()), plant.num_joints()

    def calc(context, value):
        fz = (m_G + 0.8) * G + (spike if start <= context.get_time() < end else 0.0)
        forces = [SpatialForce(np.zeros(3), np.zeros(3)) for _ in range(n_joints)]
        forces[weld] = SpatialForce(tau_world, np.array([0.0, 0.0, fz]))
        value.set_value(forces)

    source = LeafSystem()
    zero = [SpatialForce(np.zeros(3), np.zeros(3)) for _ in range(n_joints)]
    source.DeclareAbstractOutputPort("reaction_forces", lambda: AbstractValue.Make(zero), calc)
    return source


def _reports(plant_and_scene, spike_start: float, **kwargs) -> dict[int, float]:
    """The z force [N] of reports 1..4 of a sensor fed a 0.5 ms, 8 N spike at ``spike_start``."""
    from pydrake.systems.analysis import Simulator

    plant, scene = plant_and_scene
    builder = DiagramBuilder()
    source = builder.AddSystem(_spike_source(plant, scene, 8.0, spike_start, spike_start + 5e-4))
    sensor = builder.AddSystem(WristForceTorqueSensor(plant, scene.wrist_weld, scene.giver, **kwargs))
    builder.Connect(source.get_output_port(), sensor.GetInputPort("reaction_forces"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    reports = {}
    for k in range(1, 5):
        simulator.AdvanceTo(k / 120 + 1e-6)  # just after report k (at k/120 s)
        context = sensor.GetMyContextFromRoot(simulator.get_context())
        reports[k] = float(sensor.GetOutputPort("wrench").Eval(context)[2])
    return reports


def test_internal_sampling_averages_a_transient_the_report_instant_misses(plant_and_scene):
    """A spike at 10 ms, between reports (8.3 and 16.7 ms): a point-sampled report never sees it; with 1 ms
    internal samples, report 2 (the mean of the 8 samples at 9..16 ms) carries 1/8 of it, the others none."""
    hold = 0.8 * G
    point = _reports(plant_and_scene, 0.0098)
    assert point == pytest.approx({k: hold for k in range(1, 5)}, abs=1e-9)
    boxcar = _reports(plant_and_scene, 0.0098, internal_period=1e-3)
    assert boxcar == pytest.approx({1: hold, 2: hold + 8.0 / 8, 3: hold, 4: hold}, abs=1e-9)


def test_an_internal_sample_at_a_report_instant_belongs_to_the_next_report(plant_and_scene):
    """25 ms is both an internal (1 ms) and a report (3/120 s) instant: report 3 averages the samples at
    17..24 ms, report 4 the nine at 25..33 ms, so a spike sampled at 25 ms shows as 8/9 N in report 4 only."""
    hold = 0.8 * G
    boxcar = _reports(plant_and_scene, 0.0248, internal_period=1e-3)
    assert boxcar == pytest.approx({1: hold, 2: hold, 3: hold, 4: hold + 8.0 / 9}, abs=1e-9)


@pytest.mark.parametrize("internal_period", [0.0, -1e-3, 0.01, float("nan")])
def test_internal_period_out_of_range_is_named(plant_and_scene, internal_period):
    with pytest.raises(ValueError, match=r"internal_period: expected None or a value in \(0, period"):
        make(plant_and_scene, internal_period=internal_period)


def test_box_car_on_a_stepping_plant_is_the_mean_of_what_each_step_reads():
    """On the handover plant (sampled output ports), each report is the mean of the wrist reactions that a
    discrete update at each plant step of its interval reads: computed here by a Python accumulator that reads
    the plant at every step, the way the sensor did before its internal samples moved into Drake holds. The
    baton settles in the squeezing fingers over these 50 ms, so the reactions change from step to step, and
    a chain read one step early or late gives other means."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import LeafSystem
    from pydrake.systems.primitives import ConstantVectorSource

    from gripmpc.sim.diagram import add_handover_plant
    from gripmpc.sim.scenario import HandoverScenario

    scenario = HandoverScenario()
    builder = DiagramBuilder()
    plant, _, scene = add_handover_plant(builder, scenario)
    assert plant.has_sampled_output_ports()
    grip = scenario.controller.hold_grip
    taker_x = plant.GetPositionsAndVelocities(plant.CreateDefaultContext(), scene.taker)
    for port, value in (
        (plant.get_actuation_input_port(scene.giver), [-grip, grip]),
        (plant.get_actuation_input_port(scene.taker), np.zeros(plant.num_actuated_dofs(scene.taker))),
        (plant.get_desired_state_input_port(scene.taker), taker_x),
    ):
        builder.Connect(
            builder.AddSystem(ConstantVectorSource(np.asarray(value, float))).get_output_port(), port
        )
    sensor = builder.AddSystem(
        WristForceTorqueSensor(
            plant, scene.wrist_weld, scene.giver, internal_period=plant.time_step(), step_sampled=True
        )
    )
    builder.Connect(plant.get_reaction_forces_output_port(), sensor.GetInputPort("reaction_forces"))
    weld = int(scene.wrist_weld.index())
    steps = []  # (t, reaction coefficients) read by a discrete update at every plant step

    class Reader(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareAbstractInputPort(
                "reaction_forces", plant.get_reaction_forces_output_port().Allocate()
            )
            self.DeclareDiscreteState(1)
            self.DeclarePeriodicDiscreteUpdateEvent(plant.time_step(), 0.0, self._read)

        def _read(self, context, _):
            steps.append((context.get_time(), self.get_input_port().Eval(context)[weld].get_coeffs().copy()))

    reader = builder.AddSystem(Reader())
    builder.Connect(plant.get_reaction_forces_output_port(), reader.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = sensor.GetMyContextFromRoot(simulator.get_context())
    weight = sensor._sampler._weight_G, sensor._sampler._p_GScm
    period = sensor.period
    for k in range(1, 7):
        simulator.AdvanceTo(k * period + 1e-6)
        inside = [c for t, c in steps if (k - 1) * period - 1e-9 <= t < k * period - 1e-9]
        assert len(inside) in (8, 9)
        expected = reaction_to_wrist_wrench(np.mean(inside, axis=0), *weight)
        np.testing.assert_allclose(sensor.GetOutputPort("wrench").Eval(context), expected, rtol=0, atol=1e-9)
    spread = np.ptp([c[5] for _, c in steps])
    assert spread > 1e-3  # the reactions did change from step to step


def _hold(plant_and_scene, **kwargs):
    """A sensor fed the static 0.8 kg hold plus a reaction torque (1, -2, 0.5) N m and a side force, and its
    fault-free wrench (the adapter by hand: the gripper's weight and its torque about G removed)."""
    sensor, context, plant, scene = make(plant_and_scene, **kwargs)
    m_G = model_mass(plant, scene.giver)
    p = plant.CalcCenterOfMassPositionInWorld(plant.CreateDefaultContext(), [scene.giver])
    w = np.array([0.0, 0.0, -m_G * G])
    extra_tau, extra_f = np.array([1.0, -2.0, 0.5]), np.array([0.7, -0.3, 0.8 * G])
    feed(sensor, context, plant, scene, -np.cross(p, w) + extra_tau, extra_f - w)
    return sensor, context, np.r_[extra_f, extra_tau]


def test_noise_and_dropout_of_sample_k_are_row_k_mod_1024_of_block_k_div_1024(plant_and_scene):
    """1100 samples cross a block: sample k reads row k % 1024 of ``default_rng([seed, k // 1024])``'s
    (1024, 6) normals and then 1024 uniforms, drawn here again; torque noise is 0.05 times the force noise."""
    seed, std, drop = 7, 0.2, 0.1
    sensor, context, true = _hold(plant_and_scene, noise_std=std, dropout_probability=drop, seed=seed)
    assert np.allclose(sensor.true_wrench(context), true, atol=1e-9)
    samples = np.array([tick(sensor, context).copy() for _ in range(1100)])
    scale = np.array([1, 1, 1, 0.05, 0.05, 0.05]) * std
    for k in (0, 1, 513, 1023, 1024, 1025, 1099):
        rng = np.random.default_rng([seed, k // 1024])
        normals, uniforms = rng.standard_normal((1024, 6)), rng.random(1024)
        if uniforms[k % 1024] < drop:
            assert np.isnan(samples[k]).all(), k
        else:
            np.testing.assert_allclose(
                samples[k], true + scale * normals[k % 1024], atol=1e-9, err_msg=str(k)
            )
    uniforms = []
    for block in (0, 1):
        rng = np.random.default_rng([seed, block])
        rng.standard_normal((1024, 6))
        uniforms.append(rng.random(1024))
    dropped = np.concatenate(uniforms)[:1100] < drop
    np.testing.assert_array_equal(np.isnan(samples[:, 0]), dropped)


def test_dropout_alone_draws_and_noise_alone_drops_nothing(plant_and_scene):
    sensor, context, true = _hold(plant_and_scene, dropout_probability=0.5, seed=2)
    samples = np.array([tick(sensor, context).copy() for _ in range(200)])
    kept = ~np.isnan(samples[:, 0])
    assert 60 < kept.sum() < 140
    np.testing.assert_allclose(samples[kept], np.broadcast_to(true, (kept.sum(), 6)), atol=1e-9)
    sensor, context, _ = _hold(plant_and_scene, noise_std=1e-3, seed=2)
    assert not np.isnan([tick(sensor, context) for _ in range(200)]).any()


def test_quantisation_rounds_forces_to_the_quantum_and_torques_to_the_quantum_times_torque_scale(
    plant_and_scene,
):
    sensor, context, true = _hold(plant_and_scene, quantization=0.4, torque_scale=0.1, bias=0.05)
    quantum = np.array([0.4, 0.4, 0.4, 0.04, 0.04, 0.04])
    offset = 0.05 * np.array([1, 1, 1, 0.1, 0.1, 0.1])
    np.testing.assert_allclose(
        tick(sensor, context), np.round((true + offset) / quantum) * quantum, atol=1e-12
    )


def test_drift_is_the_rate_times_the_sample_time_on_torques_too(plant_and_scene):
    sensor, context, true = _hold(plant_and_scene, drift_rate=0.6, torque_scale=0.1, period=0.02)
    samples = np.array([tick(sensor, context).copy() for _ in range(5)])
    drift = 0.6 * 0.02 * np.arange(5)[:, None] * np.array([1, 1, 1, 0.1, 0.1, 0.1])
    np.testing.assert_allclose(samples, true + drift, atol=1e-9)


@pytest.mark.parametrize(
    "bad, message",
    [
        (dict(noise_std=-1.0), "noise_std: expected a finite value >= 0, got -1.0"),
        (dict(noise_std=float("inf")), "noise_std: expected a finite value >= 0, got inf"),
        (dict(quantization=-0.1), "quantization: expected a finite value >= 0, got -0.1"),
        (dict(quantization=float("nan")), "quantization: expected a finite value >= 0, got nan"),
        (dict(period=-0.5), "period: expected a finite value > 0, got -0.5"),
        (dict(period=float("inf")), "period: expected a finite value > 0, got inf"),
        (
            dict(internal_period=0.02),
            "internal_period: expected None or a value in (0, period = 0.008333333333333333], got 0.02",
        ),
        (dict(bias=float("inf")), "bias: expected a finite value, got inf"),
        (dict(drift_rate=float("nan")), "drift_rate: expected a finite value, got nan"),
        (dict(dropout_probability=-0.1), "dropout_probability: expected a value in [0, 1), got -0.1"),
        (dict(dropout_probability=1.0), "dropout_probability: expected a value in [0, 1), got 1.0"),
        (dict(torque_scale=-0.05), "torque_scale: expected a finite value > 0, got -0.05"),
        (dict(torque_scale=float("inf")), "torque_scale: expected a finite value > 0, got inf"),
    ],
)
def test_bad_options_raise_word_for_word(plant_and_scene, bad, message):
    with pytest.raises(ValueError) as error:
        make(plant_and_scene, **bad)
    assert str(error.value) == message


@pytest.mark.parametrize(
    "edge",
    [
        dict(noise_std=0.0, quantization=0.0, dropout_probability=0.0, bias=0.0, drift_rate=0.0),
        dict(internal_period=1 / 120),
        dict(dropout_probability=0.999),
        dict(torque_scale=1e-9),
    ],
)
def test_the_edges_of_the_options_are_accepted(plant_and_scene, edge):
    sensor, _, _, _ = make(plant_and_scene, **edge)
    assert sensor.period == 1 / 120
    assert sensor.internal_period == edge.get("internal_period")


def test_an_unfinalized_plant_is_refused_by_name():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    scene = add_handover_scene(plant, scene_graph)
    with pytest.raises(ValueError) as error:
        WristForceTorqueSensor(plant, scene.wrist_weld, scene.giver)
    assert str(error.value) == "plant: must be finalized before making a WristForceTorqueSensor"


def test_the_gripper_mass_and_the_chain_of_internal_samples(plant_and_scene):
    """The sensor zeroes the gripper's own mass; its chain holds ceil(period / internal_period) + 2 samples
    (an exact ratio is not rounded up by its floating-point error)."""
    plant, scene = plant_and_scene
    sensor, _, _, _ = make(plant_and_scene)
    assert sensor.gripper_mass == pytest.approx(model_mass(plant, scene.giver), rel=1e-12)
    assert sensor.gripper_mass > 0
    for internal, n in ((1e-3, 11), (1 / 480, 6), (1 / 120, 3), (0.003, 5)):
        sensor, _, _, _ = make(plant_and_scene, internal_period=internal)
        assert sensor._sampler.n_held == n, internal
        names = [system.get_name() for system in sensor.GetSystems()]
        assert sorted(x for x in names if x.startswith("internal_sample_")) == sorted(
            f"internal_sample_{i}" for i in range(1, n + 1)
        )


def test_internal_ticks_before_and_at_a_time_are_counted_as_by_brute_force(plant_and_scene):
    """``_ticks(t)``: the ticks j * internal_period (j >= 0, the same float product) before t, or at or before
    it, counted one by one here, at report instants, at tick instants (where t / internal_period rounds
    either way) and one float either side of them."""
    for internal in (1e-3, 1 / 480, 7e-4, 1 / 120):
        sensor, _, _, _ = make(plant_and_scene, internal_period=internal)
        sampler = sensor._sampler
        ticks = np.arange(2000) * internal
        instants = np.r_[np.arange(150) / 120, np.arange(400) * internal]
        times = np.r_[instants, np.nextafter(instants, np.inf), np.nextafter(instants, -np.inf)[1:], -1e-3]
        for t in times:
            t = float(t)
            assert sampler._ticks(t, inclusive=False) == int(np.sum(ticks < t)), (internal, t)
            assert sampler._ticks(t, inclusive=True) == int(np.sum(ticks <= t)), (internal, t)


def _step_source(plant, scene, step: float, at: float):
    """A reaction-forces source: a static 0.8 kg hold, plus ``step`` N along z_G from t = ``at`` on."""
    from pydrake.systems.framework import LeafSystem

    m_G = model_mass(plant, scene.giver)
    p = plant.CalcCenterOfMassPositionInWorld(plant.CreateDefaultContext(), [scene.giver])
    tau_world = -np.cross(p, [0.0, 0.0, -m_G * G])
    weld, n_joints = int(scene.wrist_weld.index()), plant.num_joints()

    def calc(context, value):
        fz = (m_G + 0.8) * G + (step if context.get_time() >= at else 0.0)
        forces = [SpatialForce(np.zeros(3), np.zeros(3)) for _ in range(n_joints)]
        forces[weld] = SpatialForce(tau_world, np.array([0.0, 0.0, fz]))
        value.set_value(forces)

    source = LeafSystem()
    zero = [SpatialForce(np.zeros(3), np.zeros(3)) for _ in range(n_joints)]
    source.DeclareAbstractOutputPort("reaction_forces", lambda: AbstractValue.Make(zero), calc)
    return source


def test_the_first_report_and_reports_of_one_internal_sample(plant_and_scene):
    """Report 0 (t = 0, no internal sample yet) is the wrench at that instant; with internal_period = period
    each later report is the one internal sample of its interval, the one at the previous report's instant:
    a 4 N step at 10 ms shows in report 3 (16.7 to 25 ms: the sample at 16.7 ms), not in report 2."""
    from pydrake.systems.analysis import Simulator

    plant, scene = plant_and_scene
    hold = 0.8 * G
    for internal, expected in ((1 / 120, [hold, hold, hold, hold + 4, hold + 4]), (1e-3, None)):
        builder = DiagramBuilder()
        source = builder.AddSystem(_step_source(plant, scene, 4.0, 0.01))
        sensor = builder.AddSystem(
            WristForceTorqueSensor(plant, scene.wrist_weld, scene.giver, internal_period=internal)
        )
        builder.Connect(source.get_output_port(), sensor.GetInputPort("reaction_forces"))
        simulator = Simulator(builder.Build())
        reports = []
        for k in range(5):
            simulator.AdvanceTo(k / 120 + 1e-6)
            context = sensor.GetMyContextFromRoot(simulator.get_context())
            reports.append(float(sensor.GetOutputPort("wrench").Eval(context)[2]))
        if expected is None:  # 1 ms samples: report 2 holds 2 of its 8 (9, 10..16 ms: 7 after the step)
            expected = [hold, hold, hold + 4 * 7 / 8, hold + 4, hold + 4]
        np.testing.assert_allclose(reports, expected, atol=1e-9, err_msg=str(internal))


def test_the_default_seed_is_0_and_the_report_is_the_wrist_sampler(plant_and_scene):
    a, ca, _ = _hold(plant_and_scene, noise_std=0.3)
    b, cb, _ = _hold(plant_and_scene, noise_std=0.3, seed=0)
    np.testing.assert_array_equal(
        [tick(a, ca).copy() for _ in range(3)], [tick(b, cb).copy() for _ in range(3)]
    )
    assert [system.get_name() for system in a.GetSystems()] == ["wrist_sampler"]


def test_a_weld_whose_child_frame_is_not_the_body_frame_is_refused():
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import FixedOffsetFrame, SpatialInertia

    plant = MultibodyPlant(1e-3)
    body = plant.AddRigidBody("palm", SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1))
    offset = plant.AddFrame(FixedOffsetFrame("pad", body.body_frame(), RigidTransform([0.0, 0.0, 0.05])))
    weld = plant.WeldFrames(plant.world_frame(), offset)
    plant.Finalize()
    with pytest.raises(ValueError) as error:
        WristForceTorqueSensor(plant, weld, body.model_instance())
    assert str(error.value) == "weld: its child frame must be the gripper's body frame G"
