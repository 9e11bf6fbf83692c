"""ScriptedTaker: the script's shape (reach, human-like grip rise, load, lift/pull, abort) and, in the plant,
that the taker takes the baton once the giver lets go (a scripted giver command stands in for the
controller)."""

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from gripmpc.systems.actuator import GripActuator
from gripmpc.systems.scene import add_handover_scene, set_baton_mass_properties, set_default_poses
from gripmpc.systems.taker import ScriptedTaker, TakerConfig, _min_jerk, _min_jerk_acceleration

G = 9.81


def outputs(taker, t):
    """The ports' values after the update at time t (the state holds the script sampled at t)."""
    context = taker.CreateDefaultContext()
    context.SetTime(t)
    context.SetDiscreteState(taker.EvalUniquePeriodicDiscreteUpdate(context))
    return (
        taker.GetOutputPort("desired_state").Eval(context).copy(),
        taker.GetOutputPort("actuation").Eval(context).copy(),
        taker.GetOutputPort("grip_force").Eval(context)[0],
    )


def test_ports_rate_and_no_feedthrough():
    taker = ScriptedTaker()
    assert [taker.GetOutputPort(n).size() for n in ("desired_state", "actuation", "grip_force")] == [10, 5, 1]
    assert taker.num_input_ports() == 0
    assert taker.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == 1e-3
    # The initial state is the script at t = 0 (no jump at the first update).
    context = taker.CreateDefaultContext()
    np.testing.assert_array_equal(taker.GetOutputPort("actuation").Eval(context), taker.sample(0.0)[1])


def test_script_reaches_closes_like_a_person_takes_the_load_and_pulls_away():
    c = TakerConfig()
    taker = ScriptedTaker(c, baton_weight=0.8 * G, hand_weight=0.5 * G)
    x0, u0, g0 = outputs(taker, 0.0)
    assert x0[0] == c.start_x and g0 == 0.0 and u0[3] > 0 > u0[4]  # waiting, fingers held open
    assert u0[2] == pytest.approx(0.5 * G)  # the hand's weight is compensated
    xc, _, _ = outputs(taker, c.contact_time)
    assert xc[0] == pytest.approx(0.0, abs=1e-12) and xc[2] == c.grasp_height
    times = np.linspace(c.contact_time, c.contact_time + c.close_duration, 31)
    grips = np.array([outputs(taker, t)[2] for t in times])
    assert np.all(np.diff(grips) >= 0) and grips[-1] == pytest.approx(c.grip)  # smooth monotone rise
    assert grips[len(grips) // 2] == pytest.approx(c.grip / 2, rel=1e-6)  # minimum jerk: symmetric
    _, u_loaded, _ = outputs(taker, c.contact_time + c.load_delay + c.load_duration)
    assert u_loaded[2] == pytest.approx(0.5 * G + 0.8 * G)  # carries the baton's weight
    xe, ue, ge = outputs(taker, c.lift_time + max(c.lift_duration, c.pull_duration))
    assert xe[0] == pytest.approx(c.pull_distance) and xe[2] == pytest.approx(c.grasp_height + c.lift_height)
    assert ge == pytest.approx(c.grip) and ue[3] == pytest.approx(-c.grip)


def test_abort_lets_go_and_withdraws():
    c = TakerConfig()
    taker = ScriptedTaker(c, baton_weight=0.8 * G, hand_weight=0.5 * G, abort_time=0.3)
    t_abort = c.contact_time + 0.3
    assert taker.abort_time == pytest.approx(t_abort)
    _, u_before, g_before = outputs(taker, t_abort - 1e-3)
    assert g_before > 0.9 * c.grip
    x_end, u_end, g_end = outputs(taker, t_abort + c.withdraw_delay + c.withdraw_duration + 0.1)
    assert g_end == 0.0 and u_end[2] == pytest.approx(0.5 * G)  # no grip, no load any more
    assert u_end[3] > 0 > u_end[4]  # fingers open
    assert x_end[0] == pytest.approx(c.start_x)  # back where it came from, no lift
    assert x_end[2] == c.grasp_height


@pytest.mark.parametrize(
    "bad", [dict(abort_time=-0.1), dict(abort_time=float("nan")), dict(baton_weight=-1.0)]
)
def test_bad_arguments_raise(bad):
    with pytest.raises(ValueError, match="abort_time" if "abort_time" in bad else "baton_weight"):
        ScriptedTaker(**bad)


def test_bad_script_order_raises_naming_it():
    with pytest.raises(ValueError, match="contact_time"):
        ScriptedTaker(TakerConfig(contact_time=0.2, reach_start=0.5))


def test_the_taker_takes_the_baton_when_the_giver_lets_go():
    """The giver holds 15 N, then a stand-in command ramps to 0 (1.6-2.0 s): by 3 s the baton must be in the
    taker's hand, lifted and pulled away by the script, the giver's fingers open."""
    c = TakerConfig()
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="sap", contact_model="point"),
        builder,
    )
    scene = add_handover_scene(plant, scene_graph)
    set_default_poses(
        plant,
        scene,
        baton_radius=0.02,
        baton_grip_offset=0.07,
        taker_start=(c.start_x, 0.0, c.grasp_height),
        taker_open=c.open_width,
    )
    plant.Finalize()
    actuator = builder.AddSystem(GripActuator(initial_grip=15.0))
    taker = builder.AddSystem(ScriptedTaker(c, baton_weight=0.8 * G, hand_weight=0.5 * G))
    command = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.FirstOrderHold([0, 1.6, 2.0, 3.0], [[15.0, 15.0, 0.0, 0.0]]))
    )
    builder.Connect(command.get_output_port(), actuator.GetInputPort("grip_force_command"))
    builder.Connect(actuator.GetOutputPort("finger_forces"), plant.get_actuation_input_port(scene.giver))
    builder.Connect(taker.GetOutputPort("actuation"), plant.get_actuation_input_port(scene.taker))
    builder.Connect(taker.GetOutputPort("desired_state"), plant.get_desired_state_input_port(scene.taker))
    simulator = Simulator(builder.Build())
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    set_baton_mass_properties(plant, context, scene, mass=0.8, radius=0.02, length=0.30)
    simulator.AdvanceTo(1.55)
    np.testing.assert_allclose(
        plant.EvalBodyPoseInWorld(context, scene.baton_body).translation(), [0, 0, -0.07], atol=5e-4
    )  # still held by the giver while the taker loads
    simulator.AdvanceTo(3.0)
    p = plant.EvalBodyPoseInWorld(context, scene.baton_body).translation()
    # Lifted by 5 cm and pulled 20 cm towards +x with the taker's hand (H moved by the same amount).
    np.testing.assert_allclose(p, [c.pull_distance, 0.0, -0.07 + c.lift_height], atol=5e-3)
    left, right = scene.giver_fingers
    assert left.get_translation(context) > 0.05 and right.get_translation(context) < -0.05  # giver open


def test_the_min_jerk_acceleration_is_the_second_derivative_of_the_blend():
    """Central second differences of the blend s(t) over 0.5 s from t = 1 s, and 0 outside it."""
    h = 1e-4
    for t in np.linspace(1.01, 1.49, 25):
        s = [float(_min_jerk(t + d, 1.0, 0.5)[0]) for d in (-h, 0.0, h)]
        assert _min_jerk_acceleration(t, 1.0, 0.5) == pytest.approx(
            (s[0] - 2 * s[1] + s[2]) / h**2, rel=1e-4, abs=1e-3
        )
    assert _min_jerk_acceleration(0.9, 1.0, 0.5) == _min_jerk_acceleration(1.6, 1.0, 0.5) == 0.0
    assert _min_jerk_acceleration(1.2, 1.0, 0.0) == 0.0  # no blend: a step
    assert _min_jerk_acceleration(1.0 + 0.5 * (3 - 3**0.5) / 6, 1.0, 0.5) == pytest.approx(
        5.7735 / 0.25, rel=1e-4
    )
