"""Reuse in a fresh diagram without a plant: a recorded handover replayed into trigger, predictor, controller.

The real Handovers@RPL sample's interaction wrench (frame I, tared on the giver-only hold) is mapped back to
the wrist wrench a robot giver holding the 0.8 kg baton would read (frame G) and replayed at 120 Hz by a
``TrajectorySource``. The grip actuator is Drake's own ``LinearSystem`` with the MPC's actuator matrices.
"""

from pathlib import Path

import numpy as np
import pytest
import torch
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from gripmpc.control import GripMPCConfig
from gripmpc.data.handover import giver_hold_tare
from gripmpc.systems.controller import GripController
from gripmpc.systems.frames import wrist_wrench
from gripmpc.systems.predictor import GripForcePredictor
from gripmpc.systems.release import ReleaseTrigger

torch.set_num_threads(1)
DT = 1 / 120
CFG = GripMPCConfig()
HOLD = np.array([0.0, 0.0, 0.8 * 9.81, 0.0, 0.0, 0.0])
START, STOP = 260, 600  # 20 samples after the giver picks the baton up .. the taker holds it alone
SAMPLE = [Path(__file__).resolve().parents[1] / "fixtures" / "handovers_rpl_sample" / "handover_sample"]


@pytest.fixture(scope="module")
def handover():
    """(wrist wrench (T, 6) in G, index of the taker's grip passing 1 N, taker grip (T,) [N])."""
    folder = next((p for p in SAMPLE if p.is_dir()), None)
    if folder is None:
        pytest.skip("the Handovers@RPL sample is not here")
    read = lambda name: np.loadtxt(folder / name, delimiter=",", skiprows=1)  # noqa: E731
    interaction = read("Wrench_interaction_saved.csv")
    taker = -read("Wrench_taker_saved.csv")[:, 2]  # grip = -Fz of the taker's handle sensor
    hold_end = int(np.argmax(taker[START:] > 1.0)) + START
    wrench = wrist_wrench(interaction[START:STOP] - giver_hold_tare(interaction, hold_end), HOLD)
    return wrench, hold_end - START, taker[START:STOP]


def replay(wrench, forecaster):
    """Build the plant-free diagram and run it tick by tick: per-tick (command, release, reference[0])."""
    builder = DiagramBuilder()
    times = np.arange(len(wrench)) * DT
    source = builder.AddNamedSystem(
        "replay", TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, wrench.T))
    )
    trigger = builder.AddNamedSystem("release_trigger", ReleaseTrigger())
    predictor = builder.AddNamedSystem(
        "predictor", GripForcePredictor(forecaster=forecaster, after_release="frozen")
    )
    controller = builder.AddNamedSystem("grip_controller", GripController(initial_grip=20.0))
    act = controller.mpc.actuator
    actuator = builder.AddNamedSystem(
        "actuator",
        LinearSystem(np.asarray(act.A), np.asarray(act.B), np.asarray(act.C), np.asarray(act.D), DT),
    )
    for system in (trigger, predictor, controller):
        builder.Connect(source.get_output_port(), system.GetInputPort("wrench"))
    builder.Connect(trigger.GetOutputPort("release"), predictor.GetInputPort("release"))
    builder.Connect(
        predictor.GetOutputPort("grip_force_reference"), controller.GetInputPort("grip_force_reference")
    )
    builder.Connect(controller.GetOutputPort("grip_force_command"), actuator.get_input_port())
    builder.Connect(actuator.get_output_port(), controller.GetInputPort("grip_force_measured"))
    diagram = builder.Build()
    diagram.set_name("replayed_handover")
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    actuator.GetMyMutableContextFromRoot(root).SetDiscreteState(controller.mpc.state_from_grip(20.0))
    out = []
    for k in range(len(wrench)):
        simulator.AdvanceTo(k * DT + 1e-6)  # runs the events of tick k (they read sample k)
        out.append(
            (
                controller.GetOutputPort("grip_force_command").Eval(controller.GetMyContextFromRoot(root))[0],
                trigger.GetOutputPort("release").Eval(trigger.GetMyContextFromRoot(root))[0],
                predictor.GetOutputPort("grip_force_reference").Eval(predictor.GetMyContextFromRoot(root))[0],
            )
        )
    return np.array(out).T


def floor_of(load):
    """s ‖(L_x, L_z)‖ / (2 μ): the parallel jaw's no-slip grip for load rows (T, 3) in G, by hand."""
    return CFG.safety_factor * np.hypot(load[:, 0], load[:, 2]) / (2 * CFG.mu)


@pytest.fixture(scope="module")
def nominal(handover, forecaster):
    return replay(handover[0], forecaster)


def test_the_command_never_drops_below_the_no_slip_grip_of_the_replayed_load(handover, nominal):
    wrench, _, _ = handover
    command, _, _ = nominal
    assert np.isfinite(command).all()
    assert np.all(command >= floor_of(wrench[:, :3]) - 1e-6)


def test_the_release_follows_the_recorded_taker_contact(handover, nominal):
    _, contact, taker = handover
    _, release, reference = nominal
    first = int(np.argmax(release > 0.5))
    assert release.any() and release[first:].all()
    assert contact <= first <= contact + 24, (contact, first)  # within 200 ms after the taker's grip > 1 N
    assert taker[first] > 1.0  # the taker really holds by then
    np.testing.assert_array_equal(reference[:first], 20.0)  # the hold grip until then


def test_after_release_the_grip_falls_to_the_no_slip_floor_of_what_is_left(handover, nominal):
    """The frozen profile is played out: 70 ticks after release starts the reference is 0 and the command
    sits on the no-slip floor of the load the giver still carries (the taker holds the rest)."""
    wrench, _, _ = handover
    command, release, reference = nominal
    first = int(np.argmax(release > 0.5)) + 1  # the predictor sees the trigger's flag one tick later
    np.testing.assert_array_equal(reference[first + 70 :], 0.0)
    assert reference[first + 69] >= 0.0 and reference[first - 1] == 20.0
    later = slice(first + 80, None)
    assert len(command[later]) > 50
    np.testing.assert_allclose(command[later], floor_of(wrench[later, :3]), atol=0.5)
    assert command[-1] < 0.5 * command[first]


def test_the_shipped_forecaster_plans_a_human_like_fall(handover, nominal):
    """Giver grip in the data: 18-20 N held, below 1 N 0.2-0.5 s after the taker's grip passes 1 N."""
    _, contact, _ = handover
    _, release, reference = nominal
    first = int(np.argmax(release > 0.5)) + 1  # the predictor sees the trigger's flag one tick later
    assert reference[first] == pytest.approx(20.0, abs=1e-6)  # starts from the hold grip
    below = int(np.argmax(reference[first:] < 1.0))
    assert 0 < below < 70 and 0.15 <= (first + below - contact) * DT <= 0.8


def test_dropped_samples_never_release_early_nor_unsafe(handover, forecaster):
    wrench, contact, _ = handover
    dropped = wrench.copy()
    dropped[::17] = np.nan  # one sample in 17 lost
    dropped[contact - 30 : contact - 20] = np.nan  # and a 10-sample burst before the taker arrives
    # the TrajectorySource cannot carry NaN through its interpolation, so feed the NaN samples directly
    command, release, _ = replay_fixed(dropped, forecaster)
    first = int(np.argmax(release > 0.5))
    assert release.any() and first >= contact
    assert np.isfinite(command).all()
    valid = np.isfinite(dropped).all(axis=1)
    last_valid = wrench[np.maximum.accumulate(np.where(valid, np.arange(len(wrench)), 0))]
    assert np.all(command >= floor_of(last_valid[:, :3]) - 1e-6)


def replay_fixed(wrench, forecaster):
    """The same three systems fed sample by sample with FixValue (NaN samples included)."""
    trigger, predictor = ReleaseTrigger(), GripForcePredictor(forecaster=forecaster)
    controller = GripController(initial_grip=20.0)
    contexts = [s.CreateDefaultContext() for s in (trigger, predictor, controller)]
    act = controller.mpc.actuator
    A, B, C = np.asarray(act.A), np.asarray(act.B)[:, 0], np.asarray(act.C)[0]
    x = controller.mpc.state_from_grip(20.0)
    out = []
    for w in wrench:
        ct, cp, cc = contexts
        release = trigger.GetOutputPort("release").Eval(ct).copy()  # outputs before this tick's updates
        reference = predictor.GetOutputPort("grip_force_reference").Eval(cp).copy()
        trigger.GetInputPort("wrench").FixValue(ct, w)
        predictor.GetInputPort("wrench").FixValue(cp, w)
        predictor.GetInputPort("release").FixValue(cp, release)
        controller.GetInputPort("wrench").FixValue(cc, w)
        controller.GetInputPort("grip_force_reference").FixValue(cc, reference)
        controller.GetInputPort("grip_force_measured").FixValue(cc, [C @ x])
        for system, context in zip((trigger, predictor, controller), contexts, strict=True):
            context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
        u = controller.GetOutputPort("grip_force_command").Eval(cc)[0]
        x = A @ x + B * u
        out.append((u, trigger.GetOutputPort("release").Eval(ct)[0], reference[0]))
    return np.array(out).T
