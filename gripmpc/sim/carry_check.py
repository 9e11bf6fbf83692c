"""Can the human taker carry the baton away once it is handed over gently? A short simulation of the plant.

A run can only end well if, once the giver has let go, the taker's own hand keeps the baton through the
taker's own lift and withdrawal. A static friction count (``2 mu grip >= m g``) misses most of what can go
wrong there: the taker grasps the baton below its centre of mass (the baton stands on its pinch, an inverted
pendulum), off the baton's axis by the bump its reach aims for (``contact_push / stiffness`` towards the
giver) or where its closing fingers met it, and its hand lifts and accelerates the baton, so the pads must
keep the baton upright against a twist as well as carry its weight, with the friction its grip gives them.
Off the baton's axis a pad touches it with one column of its spheres instead of two, nearly square on, and
loses the friction the tilted normals of two columns add (about 6 %): a pinch that holds the weight on the
axis can let the baton slide down until it has centred itself in it, and a weak pinch far below the centre
can let it tip over and fall out of the hand as it withdraws.

This check asks the plant itself, with the scenario's own taker
(:class:`~gripmpc.sim.human_taker.HumanTaker`, the same style, without its abort: the check is about
carrying) and, instead of the scenario's giver, a gentle one (:class:`GentleGiver`): its fingers hold the
baton with the hold grip, or the grip that holds the weight at the MPC's safety factor if that is more (at
most ``grip_max``), while the taker reaches, touches and grips; once the taker's grip is firm they open, and
an upward force on the baton's centre that carries its whole weight takes their place and falls to 0 over
``release`` (minimum jerk): the load moves over smoothly, with no finger left to drag, twist or push the
baton. If the baton still falls or slides out of the taker's hand, its hand is what fails it.

On the 1000 runs of the robustness campaign it calls 12 runs infeasible: in 7 the campaign's own giver
failed too (5 dropped, 2 sunk); 5 that giver transferred: three pinches with 0.95-1.06 times the weight
in friction (runs 228, 255, 574), which slid 4.5-9.9 mm in the taker's hand with that giver (10 mm is
sunk) and 20-120 mm here, and two with 1.3 times it (759, 923) that dropped the baton here as the taker
withdrew: there the check is stricter than the best giver. An earlier form (the hand still at its aim with
its grip for the weight from the start, a minimum-jerk withdrawal) called 9 runs infeasible that the giver
transferred, and a linear finger release instead of the support force was stricter still.

Verdict (the thresholds of :class:`gripmpc.outcome.JudgeConfig`): the taker cannot carry the baton if its
centre falls more than ``drop_height`` below its start, or the baton's material point at the grasp (H's
origin as the giver lets go) moves more than ``sink_slip_mm`` in H, tangentially (x, z), rotation included,
from then to the end. It costs a simulation of the plant and two Python systems over the scenario's
duration (about a third of a run).
"""

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import VectorLogSink

from gripmpc.outcome import JudgeConfig
from gripmpc.sim.diagram import add_handover_plant, add_taker
from gripmpc.sim.human_taker import TakerPhase, grip_for_load
from gripmpc.sim.scenario import HandoverScenario
from gripmpc.sim.scene import set_baton_mass_properties
from gripmpc.sim.taker import _min_jerk

_LOG_PERIOD = 1.0 / 120.0  # [s] the baton and hand poses are judged at the loggers' rate of a handover


class GentleGiver(LeafSystem):
    """A gentle giver: its fingers squeeze the baton with ``hold`` [N] per finger until the
    taker's ``phase`` is ``TakerPhase.TAKING`` or later (its grip is firm); then they open (with
    ``open_force`` [N]) and, in their place, an upward force on the baton's centre that carries its whole
    ``weight`` [N] at first falls to 0 over ``release`` [s] (minimum jerk): the load moves over to the taker
    smoothly, with no finger left to drag, twist or push the baton.

    Input port ``taker_phase`` (1,). Output ports ``finger_forces`` (2,): the giver's finger actuation (left,
    right) [N]; ``support``: the upward force (a list of ExternallyAppliedSpatialForce, for the plant's
    ``applied_spatial_force`` port); ``release_start`` (1,): when it let go [s] (inf until then).
    """

    def __init__(
        self,
        hold: float,
        weight: float,
        release: float,
        open_force: float,
        baton,
        period: float = 1.0 / 120.0,
    ):
        super().__init__()
        self._hold, self._weight, self._release = (
            float(hold),
            float(weight),
            float(release),
        )
        self._open, self._baton = float(open_force), baton.index()
        self._phase = self.DeclareVectorInputPort("taker_phase", 1)
        self._start = self.DeclareDiscreteState(np.array([np.inf]))
        self._forces = self.DeclareDiscreteState(np.array([-self._hold, self._hold]))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("finger_forces", self._forces)
        self.DeclareStateOutputPort("release_start", self._start)
        self.DeclareAbstractOutputPort(
            "support",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._support,
        )

    def _update(self, context, state):
        t, start = (
            context.get_time(),
            context.get_discrete_state(self._start).GetAtIndex(0),
        )
        phase = round(self._phase.Eval(context)[0])
        if np.isinf(start) and phase >= TakerPhase.TAKING and phase != TakerPhase.ABORTING:
            state.get_mutable_vector(self._start).SetAtIndex(0, t)
            state.get_mutable_vector(self._forces).SetFromVector([self._open, -self._open])

    def _support(self, context, value):
        start = context.get_discrete_state(self._start).GetAtIndex(0)
        left = 0.0
        if np.isfinite(start):
            left = self._weight * (1.0 - float(_min_jerk(context.get_time(), start, self._release)[0]))
        force = ExternallyAppliedSpatialForce()
        force.body_index = self._baton
        force.p_BoBq_B = np.zeros(3)
        force.F_Bq_W = SpatialForce(np.zeros(3), np.array([0.0, 0.0, left]))
        value.set_value([force])


@dc.dataclass(frozen=True)
class CarryCheck:
    """What the taker did with the baton once it was handed over gently (see the module docstring)."""

    dropped: bool  # the baton's centre fell more than the judge's drop height
    sunk: bool  # the baton slid more than the judge's sink slip in the hand
    grip_n: float  # the taker's grip per finger [N]: its style's grip for the baton's weight
    drop_m: float  # largest fall of the baton's centre below its start [m]
    slip_mm: float  # largest tangential slip of the baton's point at the grasp, in H [mm]
    offset_mm: float = 0.0  # how far the pinch (H) sat off the baton's axis as the giver let go [mm]
    hold_slip_mm: float = 0.0  # the largest slip before the taker started to withdraw [mm]
    release_s: float = 0.3  # [s] over which the gentle giver took the weight off

    @property
    def carried(self) -> bool:
        """It kept the baton: no drop, slip within the sink threshold."""
        return not (self.dropped or self.sunk)

    @property
    def reason(self) -> str | None:
        """Why it cannot carry the baton (None if it can)."""
        if self.carried:
            return None
        if not np.isfinite(self.slip_mm):
            return "its grip never became firm on the baton before the run's end: it never took it"
        when = "before it withdrew" if self.hold_slip_mm > self.slip_mm / 2 else "as it withdrew"
        what = f"dropped it (centre {self.drop_m:.2f} m down)" if self.dropped else "let it slide"
        return (
            f"handed over as gently as a giver can (the weight taken off over {self.release_s:g} s once its "
            f"grip was firm), the taker's hand, gripping up to {self.grip_n:.1f} N per finger "
            f"{self.offset_mm:.1f} mm off the baton's axis, {what} {when}: {self.slip_mm:.1f} mm slip in its "
            "hand"
        )


def taker_grip(scenario: HandoverScenario, gravity: float = 9.81) -> float:
    """The human taker's grip [N per finger] once it carries the baton: its grip-load coupling at the
    baton's weight, within its strength."""
    return grip_for_load(scenario.human_taker, scenario.baton_mass * gravity)


def gentle_hold_grip(scenario: HandoverScenario, gravity: float = 9.81) -> float:
    """The grip [N per finger] the gentle giver holds the baton with: the hold grip, or what holds the
    weight at the MPC's safety factor (``s m g / (2 mu)``) if that is more, at most ``grip_max``."""
    need = scenario.mpc.safety_factor * scenario.baton_mass * gravity / (2.0 * scenario.mu)
    return float(min(max(scenario.hold_grip, need), scenario.mpc.grip_max))


def check_taker_carry(
    scenario: HandoverScenario,
    *,
    release: float = 0.3,
    judge_config: JudgeConfig | None = None,
) -> CarryCheck:
    """Simulate the scenario's human taker taking the baton from a gentle giver (see the module docstring).

    Args:
        scenario: a scenario with ``taker_model: human``; its plant, baton, friction, taker style and
            duration are used (its taker's abort is not: the check is about carrying).
        release: [s] the gentle giver lets go over this long once the taker's grip is firm, > 0.
        judge_config: the drop and sink thresholds (None: the defaults).

    Raises:
        ValueError: if the scenario's taker is not the human model, or ``release`` is out of range.
    """
    if scenario.taker_model != "human":
        raise ValueError(f"scenario.taker_model: the carry check needs 'human', got {scenario.taker_model!r}")
    if not (np.isfinite(release) and release > 0):
        raise ValueError(f"release: expected a finite time > 0 [s], got {release}")
    judge = judge_config or JudgeConfig()
    scenario = dc.replace(scenario, taker_abort_time=None, replay=False)
    builder = DiagramBuilder()
    plant, _, scene = add_handover_plant(builder, scenario)
    g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
    taker = add_taker(builder, plant, scene, scenario)
    giver = builder.AddSystem(
        GentleGiver(
            gentle_hold_grip(scenario, g),
            scenario.baton_mass * g,
            release,
            scenario.finger_open_force,
            scene.baton_body,
        )
    )
    builder.Connect(taker.GetOutputPort("phase"), giver.GetInputPort("taker_phase"))
    builder.Connect(giver.GetOutputPort("finger_forces"), plant.get_actuation_input_port(scene.giver))
    builder.Connect(giver.GetOutputPort("support"), plant.get_applied_spatial_force_input_port())
    state_log = builder.AddSystem(VectorLogSink(plant.num_multibody_states(), _LOG_PERIOD))
    builder.Connect(plant.get_state_output_port(), state_log.get_input_port())
    phase_log = builder.AddSystem(VectorLogSink(1, _LOG_PERIOD))
    builder.Connect(taker.GetOutputPort("phase"), phase_log.get_input_port())
    diagram = builder.Build()

    context = diagram.CreateDefaultContext()
    set_baton_mass_properties(  # the scenario's baton, as in a handover (the SDF's is 0.8 kg)
        plant,
        plant.GetMyMutableContextFromRoot(context),
        scene,
        mass=scenario.baton_mass,
        radius=scenario.baton_radius,
        length=scenario.baton_length,
    )
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(scenario.duration)
    diagram.ForcedPublish(context)
    start = giver.GetOutputPort("release_start").Eval(giver.GetMyContextFromRoot(context))[0]
    return _judge(
        plant,
        scene,
        state_log.FindLog(context),
        phase_log.FindLog(context).data()[0],
        taker_grip(scenario, g),
        float(start),
        release,
        judge,
    )


def _judge(
    plant, scene, log, phase, grip: float, start: float, release: float, judge: JudgeConfig
) -> CarryCheck:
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
    if not np.isfinite(start):  # the taker's grip never became firm: it never took the baton
        return CarryCheck(
            dropped=drop > judge.drop_height,
            sunk=True,
            grip_n=grip,
            drop_m=drop,
            slip_mm=np.inf,
        )
    ref = int(min(np.searchsorted(t, start), t.size - 1))
    p_BP = X_WB[ref].inverse() @ X_WH[ref].translation()  # the baton's point at the grasp
    offset = abs(float(p_BP[0])) if abs(p_BP[0]) >= abs(p_BP[1]) else abs(float(p_BP[1]))
    slips = np.zeros(t.size)
    for k in range(ref, t.size):
        p_HP = X_WH[k].inverse() @ (X_WB[k] @ p_BP)
        slips[k] = 1e3 * float(np.linalg.norm(p_HP[[0, 2]]))
    withdrawing = np.flatnonzero((np.rint(phase) >= TakerPhase.WITHDRAWING) & (t >= start))
    before = slips[: withdrawing[0]] if withdrawing.size else slips
    slip_mm = float(slips.max())
    return CarryCheck(
        dropped=drop > judge.drop_height,
        sunk=slip_mm > judge.sink_slip_mm,
        grip_n=grip,
        drop_m=drop,
        slip_mm=slip_mm,
        offset_mm=1e3 * offset,
        hold_slip_mm=float(before.max()) if before.size else 0.0,
        release_s=release,
    )


__all__ = [
    "CarryCheck",
    "GentleGiver",
    "check_taker_carry",
    "gentle_hold_grip",
    "taker_grip",
]
