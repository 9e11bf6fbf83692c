"""DirectGripCommand: ports and rate, the element it commands (the one GripController's first MPC step
tracks, checked against GripController itself), clipping, NaN, argument errors."""

import math

import numpy as np
import pytest

from gripmpc.control import GripMPCConfig
from gripmpc.systems.controller import GripController
from gripmpc.systems.direct_command import DirectGripCommand

DT = 1 / 120
RAMP = 12.0 + 0.5 * np.arange(70)  # a reference whose elements all differ (by 0.5 N)


def tick(system, reference, context=None) -> tuple[float, object]:
    """One periodic update with ``reference`` fixed; returns (command [N] after it, context)."""
    context = context or system.CreateDefaultContext()
    system.GetInputPort("grip_force_reference").FixValue(context, np.asarray(reference, dtype=float))
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    return float(system.GetOutputPort("grip_force_command").Eval(context)[0]), context


def test_ports_sizes_rate_and_no_feedthrough():
    direct = DirectGripCommand()  # defaults must just work
    assert direct.num_input_ports() == 1 and direct.num_output_ports() == 1
    assert direct.GetInputPort("grip_force_reference").size() == 70
    assert direct.GetOutputPort("grip_force_command").size() == 1
    assert not direct.HasAnyDirectFeedthrough()
    event = direct.GetUniquePeriodicDiscreteUpdateAttribute()
    assert event.period_sec() == DT and event.offset_sec() == 0.0
    assert direct.GetOutputPort("grip_force_command").Eval(direct.CreateDefaultContext())[0] == 0.0
    assert DirectGripCommand(initial_grip=20.0).reference_lead == 2


@pytest.mark.parametrize("lead", [0, 1, 2, 5])
def test_commands_the_element_grip_controller_tracks_first(lead):
    """Same reference, same lead: the direct command equals GripController's command when its MPC can track
    exactly (an actuator fast enough to settle within one period, no rate limit or rate cost, no load)."""
    command, _ = tick(DirectGripCommand(reference_lead=lead), RAMP)
    assert command == RAMP[lead]  # by hand: 12 + 0.5 lead
    fast = GripMPCConfig(
        actuator_bandwidth_hz=400.0, actuator_damping=1.0, grip_rate_max=math.inf, w_rate=0.0
    )
    controller = GripController(fast, initial_grip=12.0, reference_lead=lead)
    context = controller.CreateDefaultContext()
    controller.GetInputPort("wrench").FixValue(context, np.zeros(6))
    controller.GetInputPort("grip_force_measured").FixValue(context, [12.0])
    tracked, _ = tick(controller, RAMP, context)
    assert tracked == pytest.approx(command, abs=1e-3)  # the neighbouring elements are 0.5 N away


def test_clipped_to_zero_and_grip_max_and_nan_keeps_the_last_command():
    direct = DirectGripCommand(GripMPCConfig(grip_max=30.0))
    reference = np.full(70, 25.0)
    command, context = tick(direct, reference)
    assert command == 25.0
    command, context = tick(direct, np.full(70, 55.0), context)
    assert command == 30.0
    command, context = tick(direct, np.full(70, -3.0), context)
    assert command == 0.0
    command, context = tick(direct, reference, context)
    bad = reference.copy()
    bad[2] = math.nan
    command, context = tick(direct, bad, context)
    assert command == 25.0  # kept
    other = np.full(70, 7.0)
    other[[0, 1, 3]] = math.nan  # only the commanded element counts
    command, context = tick(direct, other, context)
    assert command == 7.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"reference_lead": 70}, r"^reference_lead: expected an integer in \[0, 70\)"),
        ({"reference_lead": -1}, r"^reference_lead: "),
        ({"reference_lead": True}, r"^reference_lead: "),
        ({"initial_grip": -1.0}, r"^initial_grip: "),
        ({"initial_grip": 41.0}, r"^initial_grip: "),
        ({"config": GripMPCConfig(grip_max=math.nan)}, r"^GripMPCConfig\.grip_max: "),
        ({"config": GripMPCConfig(dt=0.0)}, r"^GripMPCConfig\.dt: "),
        ({"config": GripMPCConfig(horizon=0)}, r"^GripMPCConfig\.horizon: "),
        ({"config": object()}, r"^config: expected a GripMPCConfig"),
    ],
)
def test_bad_arguments_name_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DirectGripCommand(**kwargs)
