"""GripActuator: the MPC's python-control actuator as discrete state, finger forces that squeeze with the
grip, opening after the release, re-grip, and NaN commands ignored."""

import control as ct
import numpy as np
import pytest

from gripmpc.control.actuator import grip_actuator
from gripmpc.systems.actuator import GripActuator


def run(actuator, commands):
    context = actuator.CreateDefaultContext()
    port = actuator.GetInputPort("grip_force_command")
    grips, fingers = [], []
    for u in commands:
        port.FixValue(context, [u])
        grips.append(actuator.GetOutputPort("grip_force").Eval(context)[0])
        fingers.append(actuator.GetOutputPort("finger_forces").Eval(context).copy())
        context.SetDiscreteState(actuator.EvalUniquePeriodicDiscreteUpdate(context))
    return np.array(grips), np.array(fingers), context


def test_ports_rate_and_no_feedthrough():
    actuator = GripActuator()
    assert actuator.GetInputPort("grip_force_command").size() == 1
    assert actuator.GetOutputPort("grip_force").size() == 1
    assert actuator.GetOutputPort("finger_forces").size() == 2
    assert not actuator.HasAnyDirectFeedthrough()
    assert actuator.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == 1 / 120  # the MPC's dt


def test_step_response_matches_python_control_and_fingers_squeeze():
    """Same numbers as control.forced_response of grip_actuator(1 ms, 30 Hz, 0.7) (a second computation)."""
    n = 200
    grips, fingers, _ = run(GripActuator(dt=1e-3, bandwidth_hz=30.0, damping=0.7), np.full(n, 10.0))
    reference = ct.forced_response(grip_actuator(1e-3, 30.0, 0.7), T=np.arange(n) * 1e-3, U=np.full(n, 10.0))
    np.testing.assert_allclose(grips, np.ravel(reference.outputs), atol=1e-9)
    assert grips[-1] == pytest.approx(10.0, abs=0.05)  # unit DC gain
    np.testing.assert_allclose(fingers[:, 0], -grips, atol=1e-12)  # left finger (+y side) pushes -y
    np.testing.assert_allclose(fingers[:, 1], grips, atol=1e-12)  # right finger pushes +y


def test_starts_at_rest_at_the_initial_grip():
    grips, _, _ = run(GripActuator(initial_grip=15.0), np.full(50, 15.0))
    np.testing.assert_allclose(grips, 15.0, atol=1e-9)


def test_fingers_open_after_the_release_and_close_again_on_a_regrip():
    actuator = GripActuator(dt=1e-3, initial_grip=5.0, open_threshold=1.0, open_delay=0.1, open_force=2.0)
    commands = np.concatenate([np.full(50, 5.0), np.full(150, 0.0), np.full(20, 8.0)])
    grips, fingers, _ = run(actuator, commands)
    # Below the threshold for 100 ticks (0.1 s) before opening; squeezing (left force <= 0) until then.
    below_start = 50
    assert np.all(fingers[: below_start + 100, 0] <= 0.0)
    np.testing.assert_allclose(fingers[below_start + 101 : 200], [[2.0, -2.0]] * 49)
    # The first tick with a command above the threshold closes the fingers again.
    assert fingers[201, 0] <= 0.0 and fingers[201, 1] >= 0.0
    assert grips[-1] > 4.0


def test_commands_between_the_thresholds_neither_count_nor_reset():
    """Hysteresis: 1.5 N blips (between open 1 N and re-grip 2 N) pause the count; a 2 N command resets it."""
    actuator = GripActuator(
        dt=1e-3, initial_grip=0.0, open_threshold=1.0, regrip_threshold=2.0, open_delay=0.1
    )
    blips = np.tile([0.0] * 9 + [1.5], 12)  # 108 ticks below, 12 between: open after 100 below-ticks
    _, fingers, _ = run(actuator, blips)
    first_open = int(np.argmax(fingers[:, 0] > 0))
    assert fingers[first_open, 0] == 2.0 and 100 <= first_open <= 113
    _, fingers, _ = run(actuator, np.concatenate([np.zeros(60), [2.0], np.zeros(60)]))
    assert np.all(fingers[:, 0] <= 0.0)  # the 2 N command restarted the count: never 100 ticks below


def test_nan_command_keeps_the_last_command():
    grips, _, _ = run(GripActuator(initial_grip=10.0), [10.0] * 5 + [float("nan")] * 50)
    assert np.isfinite(grips).all()
    np.testing.assert_allclose(grips, 10.0, atol=1e-9)


@pytest.mark.parametrize(
    "bad",
    [
        dict(dt=0.0),
        dict(initial_grip=-1.0),
        dict(open_threshold=0.0),
        dict(open_force=float("nan")),
        dict(bandwidth_hz=-3.0),
        dict(regrip_threshold=0.5),
    ],
)
def test_bad_arguments_raise_naming_them(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        GripActuator(**bad)
