"""ScriptedTaker: the script's shape (reach, human-like grip rise, load, lift/pull, abort), an abort that
feels the load (it lets go once the giver has the baton, holds on when nobody else does) and, in the plant,
that the taker takes the baton once the giver lets go (a scripted giver command stands in for the
controller), and in the closed loop that a taker aborting after the let-go keeps the baton."""

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from gripmpc.outcome import judge
from gripmpc.sim.human_taker import TakerPhase, held_on_after_abort
from gripmpc.sim.run import simulate
from gripmpc.sim.scenario import expected_outcome, load_scenario
from gripmpc.sim.scene import add_handover_scene, set_baton_mass_properties, set_default_poses
from gripmpc.sim.taker import ScriptedTaker, TakerConfig
from gripmpc.sim.taker_step import min_jerk, min_jerk_acceleration
from gripmpc.systems.actuator import GripActuator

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
    names = ("desired_state", "actuation", "grip_force", "phase")
    assert [taker.GetOutputPort(n).size() for n in names] == [10, 5, 1, 1]
    assert taker.num_input_ports() == 1 and taker.GetInputPort("touch").size() == 4
    assert not any(taker.HasDirectFeedthrough(0, j) for j in range(taker.num_output_ports()))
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


def test_themin_jerk_acceleration_is_the_second_derivative_of_the_blend():
    """Central second differences of the blend s(t) over 0.5 s from t = 1 s, and 0 outside it."""
    h = 1e-4
    for t in np.linspace(1.01, 1.49, 25):
        s = [float(min_jerk(t + d, 1.0, 0.5)[0]) for d in (-h, 0.0, h)]
        assert min_jerk_acceleration(t, 1.0, 0.5) == pytest.approx(
            (s[0] - 2 * s[1] + s[2]) / h**2, rel=1e-4, abs=1e-3
        )
    assert min_jerk_acceleration(0.9, 1.0, 0.5) == min_jerk_acceleration(1.6, 1.0, 0.5) == 0.0
    assert min_jerk_acceleration(1.2, 1.0, 0.0) == 0.0  # no blend: a step
    assert min_jerk_acceleration(1.0 + 0.5 * (3 - 3**0.5) / 6, 1.0, 0.5) == pytest.approx(
        5.7735 / 0.25, rel=1e-4
    )


# ---- an abort that feels the load ------------------------------------------------------------------------

W = 0.8 * G  # [N] the baton's weight the taker is told


def run_alone(taker: ScriptedTaker, felt: float, until: float) -> dict:
    """The taker alone, its fingers feeling a constant downward load ``felt`` [N] (``touch`` fixed), sampled
    after each update up to ``until`` [s]: name -> (n, ...) arrays and ``t``."""
    context = taker.CreateDefaultContext()
    taker.GetInputPort("touch").FixValue(context, [0.0, 0.0, -felt, 2.0])
    simulator = Simulator(taker, context)
    out = {k: [] for k in ("t", "desired_state", "actuation", "grip_force", "phase")}
    for t in np.arange(0.0, until, 1e-3):
        simulator.AdvanceTo(t + 5e-4)  # the update at t has run
        out["t"].append(t)
        for name in ("desired_state", "actuation", "grip_force", "phase"):
            out[name].append(taker.GetOutputPort(name).Eval(context).copy())
    return {k: np.array(v) for k, v in out.items()}


def test_an_abort_that_still_feels_the_weight_once_its_support_is_gone_holds_on():
    """Nobody else carries the baton (the fingers feel its whole weight): at 1.9 s + 0.1 s + 3 x 0.05 s =
    2.15 s it holds on: grip kept at 30 N, the hand where it was, its support back to the weight after 0.4 s;
    the phase goes from aborting back to taking (what the expected outcome reads)."""
    c = TakerConfig()
    taker = ScriptedTaker(c, baton_weight=W, hand_weight=0.5 * G, abort_time=0.9)
    r = run_alone(taker, felt=W, until=3.0)
    t, phase = r["t"], r["phase"][:, 0]
    hold = c.contact_time + 0.9 + c.release_duration + 3 * c.felt_time_constant
    assert np.all(phase[(t >= 1.9) & (t < hold - 1e-3)] == TakerPhase.ABORTING)
    assert np.all(phase[(t > hold + 1e-3) & (t < hold + c.load_duration)] == TakerPhase.TAKING)
    assert held_on_after_abort(phase)
    np.testing.assert_allclose(
        r["grip_force"][t >= c.contact_time + c.close_duration, 0], c.grip
    )  # never opens
    fingers = r["actuation"][:, 3:5]
    assert np.all(fingers[t >= 1.5] == [-c.grip, c.grip])  # squeezing throughout
    feed = r["actuation"][:, 2] - 0.5 * G  # [N] the support beyond the hand's own weight
    assert feed[np.argmin(np.abs(t - (hold - 0.01)))] == pytest.approx(0.0, abs=1e-9)  # gone
    np.testing.assert_allclose(feed[t >= hold + c.load_duration + 2e-3], W)  # carried again
    np.testing.assert_allclose(r["desired_state"][t >= 1.9, 0], 0.0, atol=1e-12)  # no withdrawal
    np.testing.assert_allclose(r["desired_state"][t >= 1.9, 2], c.grasp_height)


def test_an_abort_whose_load_the_giver_takes_back_lets_go_and_withdraws():
    """The fingers feel nothing once the support falls (the giver holds the baton): it lets go at once, as
    the script alone does (grip to 0 over release_duration, then open), and withdraws to start_x; it never
    holds on."""
    c = TakerConfig()
    taker = ScriptedTaker(c, baton_weight=W, hand_weight=0.5 * G, abort_time=0.3)
    r = run_alone(taker, felt=0.0, until=2.5)
    t = r["t"]
    t_abort = c.contact_time + 0.3
    assert np.all(r["phase"][t >= t_abort, 0] == TakerPhase.ABORTING) and not held_on_after_abort(r["phase"])
    after = t >= t_abort + c.release_duration + 2e-3
    assert np.all(r["grip_force"][after, 0] == 0.0) and np.all(r["actuation"][after, 3:5] == [5.0, -5.0])
    assert r["desired_state"][-1, 0] == pytest.approx(c.start_x)
    alone = ScriptedTaker(c, baton_weight=W, hand_weight=0.5 * G, abort_time=0.3)  # touch unconnected
    for k in (np.argmin(np.abs(t - x)) for x in (t_abort + 0.05, t_abort + 0.3, 2.4)):
        np.testing.assert_allclose(r["actuation"][k], alone.sample(t[k])[1], atol=1e-9)
        np.testing.assert_allclose(r["desired_state"][k], alone.sample(t[k])[0], atol=1e-9)


@pytest.fixture(scope="module")
def aborts():
    """Closed-loop runs of the scripted taker aborting 0.3 s after contact (while the giver holds) and 0.9 s
    after it (1.9 s: the giver let go at 1.46 s), 2.8 s each."""
    return {
        after: simulate(
            load_scenario(
                overrides=[
                    "output.replay=false",
                    "taker.model=scripted",
                    "simulation_duration=2.8",
                    f"taker.abort_time={after}",
                ]
            ),
            tick_timing=False,
        )
        for after in (0.3, 0.9)
    }


def test_a_scripted_taker_aborting_after_the_giver_let_go_holds_the_baton_instead_of_dropping_it(aborts):
    """Judged from the plant's poses: before, it opened its hand and the baton fell (``dropped``, expected
    ``kept``). Now it holds on: the baton at its height in the taker's still hand, the giver's fingers off,
    and the expectation agrees (its phase went from aborting to taking)."""
    result = aborts[0.9]
    s, m = result.signals, result.metrics
    assert m["last_giver_contact_s"] < 1.9  # the giver had let go before the abort
    assert s["taker_in_contact"][s["t"] >= 1.9].all() and not s["giver_in_contact"][-1]
    assert m["lowest_baton_drop_m"] < 0.02  # [m] it sagged in the hand's spring, no more
    p_HB = s["baton_position_W"] - s["taker_hand_position_W"]
    end = s["t"] >= s["t"][-1] - 0.1
    assert np.ptp(p_HB[end], axis=0).max() < 1e-4  # at rest in the hand
    assert s["taker_force_on_baton_W"][end, 2].mean() == pytest.approx(0.8 * G, rel=0.02)  # it carries it
    assert held_on_after_abort(s["taker_phase"])
    verdict = judge(s)
    assert verdict.outcome == "transferred", verdict.reason
    assert expected_outcome(result.handles.scenario, s) == "transferred" and m["ok"]


def test_a_scripted_taker_aborting_while_the_giver_holds_still_leaves_it_the_baton(aborts):
    result = aborts[0.3]
    s, m = result.signals, result.metrics
    assert not held_on_after_abort(s["taker_phase"])
    assert m["outcome"] == "kept" and m["expected_outcome"] == "kept" and m["ok"], m["reason"]
    assert not s["taker_in_contact"][-1] and s["giver_in_contact"][-1]
