"""Can the human taker carry the baton away by itself? A short simulation of its hand alone.

A run can only end well if, once the giver has let go, the taker's own grip keeps the baton through the
taker's own withdrawal. A static friction count (``2 mu grip >= m g``) misses the withdrawal: the taker
grasps the baton below its centre of mass (the baton stands on its pinch, an inverted pendulum), off the
baton's axis by the bump its reach aims for (``contact_push / stiffness`` towards the giver), and its hand
accelerates the baton sideways, so the pads must keep the baton upright against a twist as well as carry
its weight, with the friction its grip gives them. A weak pinch that holds the weight still can let the
baton tip backwards and fall out of the hand as it withdraws. This check asks the plant itself: the same
scene (baton, pads, friction, the taker's arm stiffness and damping), the giver's fingers open, the
taker's hand holding the baton alone where its reach aims (H at ``x = -contact_push / stiffness``, the
grasp height), with the grip its style gives for the baton's weight, then withdrawing as it does in a
handover.

Timeline (simulation time [s]): the hand holds still for ``hold`` (the grip settles), withdraws from its
grasp by ``withdraw_distance`` along +x_W over ``withdraw_duration`` (minimum jerk, its inertial force fed
forward as the human taker does), then holds still for ``settle``. All inputs come from C++ trajectory
sources, so the check costs about as much as the plant alone (about 0.4 s on the 2-core machine).

Verdict (the thresholds of :class:`gripmpc.outcome.JudgeConfig`): the taker cannot carry the baton if its
centre falls more than ``drop_height`` below its start, or the baton's material point at the grasp (H's
origin at the start, where the hand took hold of it) moves more than ``sink_slip_mm`` in H, tangentially
(x, z), rotation included. The slip counts from the start, the hold included: off the baton's axis a pad
touches it with fewer of its spheres and holds less than on the axis (the pads' tilted normals add friction
only where both columns of spheres touch), so a pinch that holds the weight on the axis can let the baton
slide down until it has centred itself in the pinch. In a handover that happens as the giver lets go (a
0.97 kg baton at mu 0.39 in a 12.3 N pinch 5.3 mm off its axis slid 20.4 mm there, 20.8 mm here).
"""

import dataclasses as dc

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from gripmpc.outcome import JudgeConfig
from gripmpc.systems.diagram import add_handover_plant, taker_hand_weight, taker_moving_mass
from gripmpc.systems.human_taker import grip_for_load
from gripmpc.systems.scenario import HandoverScenario
from gripmpc.systems.scene import pad_contact_offset, set_baton_mass_properties
from gripmpc.systems.taker import _min_jerk, _min_jerk_acceleration

_KNOT = 0.002  # [s] between the knots of the input trajectories (first-order hold between them)
_LOG_PERIOD = 1.0 / 120.0  # [s] the baton and hand poses are judged at the loggers' rate of a handover


@dc.dataclass(frozen=True)
class CarryCheck:
    """What the taker's hand alone did with the baton (see the module docstring)."""

    dropped: bool  # the baton's centre fell more than the judge's drop height
    sunk: bool  # the baton slid more than the judge's sink slip in the hand
    grip_n: float  # the taker's grip per finger [N]: its style's grip for the baton's weight
    drop_m: float  # largest fall of the baton's centre below its start [m]
    slip_mm: float  # largest tangential slip of the baton's point at the grasp, in H [mm]
    offset_mm: float = 0.0  # how far the pinch (H) sits off the baton's axis along x_W [mm]: the reach's bump
    hold_slip_mm: float = 0.0  # the largest slip before the hand moved (while it held the baton still) [mm]

    @property
    def carried(self) -> bool:
        """It kept the baton: no drop, slip within the sink threshold."""
        return not (self.dropped or self.sunk)

    @property
    def reason(self) -> str | None:
        """Why it cannot carry the baton (None if it can)."""
        if self.carried:
            return None
        when = "while it held it still" if self.hold_slip_mm > self.slip_mm / 2 else "during its withdrawal"
        what = f"dropped it (centre {self.drop_m:.2f} m down)" if self.dropped else "let it slide"
        return (
            f"the taker's hand alone, gripping {self.grip_n:.1f} N per finger {self.offset_mm:.1f} mm off "
            f"the baton's axis, {what} {when}: {self.slip_mm:.1f} mm slip in its hand"
        )


def taker_grip(scenario: HandoverScenario, gravity: float = 9.81) -> float:
    """The human taker's grip [N per finger] once it carries the baton: its grip-load coupling at the
    baton's weight, within its strength."""
    return grip_for_load(scenario.human_taker, scenario.baton_mass * gravity)


def check_taker_carry(
    scenario: HandoverScenario,
    *,
    hold: float = 0.3,
    settle: float = 0.5,
    judge_config: JudgeConfig | None = None,
) -> CarryCheck:
    """Simulate the scenario's human taker carrying the baton away alone (see the module docstring).

    Args:
        scenario: a scenario with ``taker_model: human``; its plant, baton, friction and taker style are used.
        hold: [s] the hand holds still before it withdraws, > 0.
        settle: [s] it holds still after the withdrawal, >= 0.
        judge_config: the drop and sink thresholds (None: the defaults).

    Raises:
        ValueError: if the scenario's taker is not the human model, or ``hold``/``settle`` is out of range.
    """
    if scenario.taker_model != "human":
        raise ValueError(f"scenario.taker_model: the carry check needs 'human', got {scenario.taker_model!r}")
    if not (np.isfinite(hold) and hold > 0 and np.isfinite(settle) and settle >= 0):
        raise ValueError(f"hold, settle: expected hold > 0 and settle >= 0 [s], got {hold}, {settle}")
    judge = judge_config or JudgeConfig()
    c = scenario.human_taker
    builder = DiagramBuilder()
    plant, _, scene = add_handover_plant(builder, scenario)
    g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
    grip = taker_grip(scenario, g)
    mass_x, _ = taker_moving_mass(plant, scene)
    duration = hold + c.withdraw_duration + settle
    grasp_x = -c.contact_push / c.stiffness  # where the reach aims: past the baton's axis, towards the giver

    # The giver's fingers held open; the taker's arm follows its withdrawal plan through its PD (the
    # carriage's stiffness and damping), with the plan's inertial force and the carried weight fed forward.
    giver = builder.AddSystem(ConstantVectorSource([scenario.finger_open_force, -scenario.finger_open_force]))
    builder.Connect(giver.get_output_port(), plant.get_actuation_input_port(scene.giver))
    times = np.arange(0.0, duration + _KNOT, _KNOT)
    s, ds = _min_jerk(times, hold, c.withdraw_duration)
    accel = np.array([_min_jerk_acceleration(t, hold, c.withdraw_duration) for t in times])
    x, v, a = grasp_x + c.withdraw_distance * s, c.withdraw_distance * ds, c.withdraw_distance * accel
    zeros = np.zeros_like(times)
    z = np.full_like(times, c.grasp_height)
    desired = np.vstack([x, zeros, z, zeros, zeros, v, zeros, zeros, zeros, zeros])
    support = taker_hand_weight(plant, scene) + min(scenario.baton_mass * g, c.carry_max)
    actuation = np.vstack([mass_x * a, zeros, support + zeros, -grip + zeros, grip + zeros])
    for port, values in (
        (plant.get_desired_state_input_port(scene.taker), desired),
        (plant.get_actuation_input_port(scene.taker), actuation),
    ):
        source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, values)))
        builder.Connect(source.get_output_port(), port)
    logger = builder.AddSystem(VectorLogSink(plant.num_multibody_states(), _LOG_PERIOD))
    builder.Connect(plant.get_state_output_port(), logger.get_input_port())
    diagram = builder.Build()

    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    touch = pad_contact_offset(scenario.baton_radius)
    for joint, q in zip(scene.taker_carriage, (grasp_x, 0.0, c.grasp_height), strict=True):
        joint.set_translation(plant_context, q)
    for joint, q in zip(scene.taker_fingers, (touch, -touch), strict=True):
        joint.set_translation(plant_context, q)
    for joint, q in zip(scene.giver_fingers, (touch + 0.02, -touch - 0.02), strict=True):
        joint.set_translation(plant_context, q)
    set_baton_mass_properties(
        plant,
        plant_context,
        scene,
        mass=scenario.baton_mass,
        radius=scenario.baton_radius,
        length=scenario.baton_length,
    )
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(duration)
    diagram.ForcedPublish(context)
    return _judge(plant, scene, logger.FindLog(context), grip, hold, -grasp_x, judge)


def _judge(plant, scene, log, grip: float, hold: float, offset: float, judge: JudgeConfig) -> CarryCheck:
    """The verdict from the logged positions (see the module docstring)."""
    t, q = log.sample_times(), log.data()
    context = plant.CreateDefaultContext()
    hand = plant.GetBodyByName("palm", scene.taker)
    X_WB, X_WH = [], []
    for k in range(t.size):
        plant.SetPositions(context, q[: plant.num_positions(), k])
        X_WB.append(plant.EvalBodyPoseInWorld(context, scene.baton_body))
        X_WH.append(plant.EvalBodyPoseInWorld(context, hand))
    drop = max(0.0, float(X_WB[0].translation()[2] - min(X.translation()[2] for X in X_WB)))
    p_BP = X_WB[0].inverse() @ X_WH[0].translation()  # the baton's point at the grasp, where the hand took it
    moved = [X_WH[k].inverse() @ (X_WB[k] @ p_BP) for k in range(t.size)]  # in H
    slips = 1e3 * np.array([float(np.linalg.norm(p_HP[[0, 2]])) for p_HP in moved])
    slip_mm = float(slips.max())
    return CarryCheck(
        dropped=drop > judge.drop_height,
        sunk=slip_mm > judge.sink_slip_mm,
        grip_n=grip,
        drop_m=drop,
        slip_mm=slip_mm,
        offset_mm=1e3 * offset,
        hold_slip_mm=float(slips[t <= hold].max()),
    )


__all__ = ["CarryCheck", "check_taker_carry", "taker_grip"]
