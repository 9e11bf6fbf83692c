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
(:class:`~gripmpc.sim.human_taker.HumanTaker`, the same style; its abort is kept when it comes back from
it, which takes its time, and dropped when it does not, since such a run need carry nothing) and, instead of
the scenario's giver, a gentle one (:class:`GentleGiver`): its fingers hold the baton with the hold grip, or
the grip that holds the weight at the MPC's safety factor if that is more (at most ``grip_max``), while the
taker reaches, touches and grips; once the taker's grip is firm they open, and a hand without friction takes
their place. It holds the baton where it is (a stiff spring on its centre's height and its tilt, plus its
weight, never pulling down), as a giver's fingers do, and carries what the taker does not: the taker's
lift slides its fingers along a baton that stays put and lets them centre on its axis, as it does against
a giver that holds on, and the taker takes the weight at its own pace. Once the taker carries half of the
weight, the hand's force and torque fall to 0 over ``release`` (minimum jerk), with no finger left to drag,
twist or push the baton. If the baton still falls or slides out of the taker's hand, its hand is what fails
it; if the taker never takes half of the weight, or too late to carry the baton alone before the run ends,
no giver could hand it over (a giver that lets go of more leaves it to a hand that does not hold it up).

An earlier form opened the fingers at the taker's firm grip and let an upward force on the centre carry the
weight, falling over ``release`` from then on: the baton rose with the taker's lift, kept the pinch where the
fingers first met it (off the axis, far below the centre) and took its weight at the giver's pace, not the
taker's; it called runs infeasible that the campaign's giver transferred (runs 574, 759, 923 of the
robustness campaign's first 1000, with 0.2-4.8 mm slip in the taker's hand), which this form carries; it
still calls two such runs infeasible, pinches with 0.96 times the weight in friction that slid 4.9 and
9.9 mm in the taker's hand with the campaign's giver (10 mm is sunk) and 12 and 20 mm here (228, 255).

The check watches the whole carry, not only the scenario's duration: once the taker carries the baton alone
by the run's end, it runs on until the taker has withdrawn and held still for ``settle`` (at most
``carry_limit`` longer). A baton that a weak pinch far from its centre lets tip at the end of a fast
withdrawal falls out of the hand over the next second whichever giver handed it over; a run that ends a few
tenths of a second into that fall hides it from a check whose gentle giver let go a little later than the
campaign's (robustness run 466: 8 mm of slip at the run's end here, 15 mm with the campaign's giver, which
let go 60 ms sooner; the baton is on the floor a second later in both).

Verdict (the thresholds of :class:`gripmpc.outcome.JudgeConfig`): the taker cannot carry the baton if its
centre falls more than ``drop_height`` below its start, or the baton's material point at the grasp (H's
origin once the hand has let go: from then on the taker alone holds it, as the judge counts a taker's slip)
moves more than ``sink_slip_mm`` in H, tangentially (x, z), rotation included, from then to the end, or the
hand has not let go ``rest_window`` before the scenario's end. It costs a simulation of the plant and two
Python systems over the scenario's duration and the rest of a carry that outlasts it (a third of a run).
"""

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import VectorLogSink

from gripmpc.outcome import JudgeConfig
from gripmpc.sim.diagram import add_handover_plant, add_taker
from gripmpc.sim.scenario import HandoverScenario
from gripmpc.sim.scene import HandoverScene, set_baton_mass_properties
from gripmpc.sim.taker_step import TakerPhase, grip_for_load, min_jerk

_LOG_PERIOD = 1.0 / 120.0  # [s] the baton and hand poses are judged at the loggers' rate of a handover
_FIRM = (TakerPhase.TAKING, TakerPhase.WITHDRAWING, TakerPhase.TUGGING, TakerPhase.DONE)  # grip is firm
_STEP = 0.1  # [s] past the scenario's end, the check advances in steps of this until the carry is over


class GentleGiver(LeafSystem):
    """A gentle giver: its fingers squeeze the baton with ``hold`` [N] per finger until the taker's ``phase``
    says its grip is firm (``TakerPhase.TAKING``, withdrawing, tugging or done); then they open (with
    ``open_force`` [N]) and a hand without friction takes their place: a stiff spring-damper on the baton's
    centre height (``stiffness`` [N/m], critically damped for ``mass`` [kg]) and on its tilt
    (``tilt_stiffness`` [N m/rad], ``tilt_damping`` [N m s/rad]), about where the baton was as the fingers
    opened, plus its whole ``weight`` [N], acting at the centre, never pulling down. It holds the baton where
    it is, as a giver's fingers do, while the taker's hand lifts, slides along it or takes its weight at its
    own pace, and carries what the taker does not. Once the taker carries at least ``share`` of the weight
    (the hand's lift force <= (1 - share) weight), the hand lets go: its force and torque fall to 0 over
    ``release`` [s] (minimum jerk). It never drags, twists or pushes the baton along the taker's pull. With
    ``stiffness`` and ``tilt_stiffness`` 0 and ``share`` 0 it is the earlier form (module docstring).

    Input ports ``taker_phase`` (1,), ``baton_state`` (13,) (the plant's baton state: quaternion, position,
    angular and translational velocity in W). Output ports ``finger_forces`` (2,): the giver's finger
    actuation (left, right) [N]; ``support``: the hand's force and torque on the baton (a list of
    ExternallyAppliedSpatialForce, for the plant's ``applied_spatial_force`` port); ``release_start`` (1,):
    when the fingers opened [s]; ``let_go`` (1,): when the hand let go [s] (both inf until then).
    """

    def __init__(
        self,
        hold: float,
        weight: float,
        release: float,
        open_force: float,
        baton,
        *,
        mass: float,
        share: float = 0.5,
        stiffness: float = 5000.0,
        tilt_stiffness: float = 20.0,
        tilt_damping: float = 0.5,
        period: float = 1.0 / 120.0,
    ):
        super().__init__()
        self._hold, self._weight, self._release = float(hold), float(weight), float(release)
        self._open, self._baton = float(open_force), baton.index()
        self._share, self._k, self._c = float(share), float(stiffness), 2.0 * np.sqrt(stiffness * mass)
        self._k_tilt, self._c_tilt = float(tilt_stiffness), float(tilt_damping)
        self._phase = self.DeclareVectorInputPort("taker_phase", 1)
        self._baton_state = self.DeclareVectorInputPort("baton_state", 13)
        self._start = self.DeclareDiscreteState(np.array([np.inf]))
        self._let_go = self.DeclareDiscreteState(np.array([np.inf]))
        self._z0 = self.DeclareDiscreteState(np.array([0.0]))
        self._forces = self.DeclareDiscreteState(np.array([-self._hold, self._hold]))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("finger_forces", self._forces)
        self.DeclareStateOutputPort("release_start", self._start)
        self.DeclareStateOutputPort("let_go", self._let_go)
        self.DeclareAbstractOutputPort(
            "support",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._support,
        )

    def _update(self, context, state):
        t = context.get_time()
        start = context.get_discrete_state(self._start).GetAtIndex(0)
        phase = round(self._phase.Eval(context)[0])
        if np.isinf(start):
            if phase in _FIRM:
                state.get_mutable_vector(self._start).SetAtIndex(0, t)
                state.get_mutable_vector(self._z0).SetAtIndex(0, self._baton_state.Eval(context)[6])
                state.get_mutable_vector(self._forces).SetFromVector([self._open, -self._open])
        elif np.isinf(context.get_discrete_state(self._let_go).GetAtIndex(0)):
            if self._lift(context)[1][2] <= (1.0 - self._share) * self._weight:
                state.get_mutable_vector(self._let_go).SetAtIndex(0, t)

    def _lift(self, context) -> tuple[np.ndarray, np.ndarray]:
        """The hand's (torque, force) [N m, N] on the baton in W before it lets go (zeros before it holds)."""
        if np.isinf(context.get_discrete_state(self._start).GetAtIndex(0)):
            return np.zeros(3), np.zeros(3)
        x = self._baton_state.Eval(context)
        z0 = context.get_discrete_state(self._z0).GetAtIndex(0)
        force = max(0.0, self._weight + self._k * (z0 - x[6]) - self._c * x[12])  # it never pulls down
        q = x[:4] / np.linalg.norm(x[:4])  # (w, x, y, z)
        axis = np.array(
            [
                2 * (q[1] * q[3] + q[0] * q[2]),
                2 * (q[2] * q[3] - q[0] * q[1]),
                1 - 2 * (q[1] ** 2 + q[2] ** 2),
            ]
        )  # the baton's axis in W
        omega = x[7:10]
        torque = self._k_tilt * np.cross(axis, [0.0, 0.0, 1.0]) - self._c_tilt * (
            omega - (omega @ axis) * axis
        )
        return torque, np.array([0.0, 0.0, force])

    def _support(self, context, value):
        torque, force = self._lift(context)
        let_go = context.get_discrete_state(self._let_go).GetAtIndex(0)
        if np.isfinite(let_go):
            left = 1.0 - float(min_jerk(context.get_time(), let_go, self._release)[0])
            torque, force = left * torque, left * force
        support = ExternallyAppliedSpatialForce()
        support.body_index = self._baton
        support.p_BoBq_B = np.zeros(3)
        support.F_Bq_W = SpatialForce(torque, force)
        value.set_value([support])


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
    let_go_s: float = np.inf  # [s] when the gentle giver's hand let go (inf: the taker never took half)
    end_s: float = np.inf  # [s] the scenario's end
    watched_s: float = np.inf  # [s] the check's own end: past the scenario's while the taker still carries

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
            if np.isfinite(self.let_go_s):
                return (
                    "held still by a hand that carried what it did not, the taker took half of the weight "
                    f"only at {self.let_go_s:.2f} s, too late to carry it alone before the run's end at "
                    f"{self.end_s:.2f} s"
                )
            return (
                "held still by a hand that carried what it did not, the taker never took half of the weight "
                "before the run's end: it never took the baton"
            )
        when = "before it withdrew" if self.hold_slip_mm > self.slip_mm / 2 else "as it withdrew"
        what = f"dropped it (centre {self.drop_m:.2f} m down)" if self.dropped else "let it slide"
        return (
            "handed over as gently as a giver can (held still until the taker carried half of the weight, "
            f"the rest taken off over {self.release_s:g} s), the taker's hand, gripping up to "
            f"{self.grip_n:.1f} N per finger {self.offset_mm:.1f} mm off the baton's axis, {what} {when}: "
            f"{self.slip_mm:.1f} mm slip in its hand"
        )


def taker_grip(scenario: HandoverScenario, gravity: float = 9.81) -> float:
    """The human taker's grip [N per finger] once it carries the baton: its grip-load coupling at the
    baton's weight, within its strength."""
    return grip_for_load(scenario.taker.human, scenario.baton.mass * gravity)


def gentle_hold_grip(scenario: HandoverScenario, gravity: float = 9.81) -> float:
    """The grip [N per finger] the gentle giver holds the baton with: the hold grip, or what holds the
    weight at the MPC's safety factor (``s m g / (2 mu)``) if that is more, at most ``grip_max``."""
    need = scenario.controller.mpc.safety_factor * scenario.baton.mass * gravity / (2.0 * scenario.baton.mu)
    return float(min(max(scenario.controller.hold_grip, need), scenario.controller.mpc.grip_max))


def check_taker_carry(
    scenario: HandoverScenario,
    *,
    release: float = 0.3,
    judge_config: JudgeConfig | None = None,
    hold_still: bool = True,
    settle: float = 0.5,
    carry_limit: float = 2.0,
) -> CarryCheck:
    """Simulate the scenario's human taker taking the baton from a gentle giver (see the module docstring).

    Args:
        scenario: a scenario with ``taker.model: human``; its plant, baton, friction, taker style and
            duration are used, and its taker's abort if the taker comes back from it (``return_after``).
        release: [s] the gentle giver's hand lets go over this long once the taker carries half of the
            weight, > 0.
        judge_config: the drop and sink thresholds (None: the defaults).
        hold_still: False: the earlier gentle giver (module docstring), which lets the weight go from the
            taker's firm grip on and does not hold the baton in place; for comparison.
        settle: [s] once the taker carries the baton alone by the scenario's end, the check runs until the
            taker has been withdrawn and holding (``TakerPhase.DONE``) for this long, past the scenario's end
            if need be, >= 0.
        carry_limit: [s] at most this long past the scenario's end, >= 0.

    Raises:
        ValueError: if the scenario's taker is not the human model, or ``release`` is out of range.
    """
    if scenario.taker.model != "human":
        raise ValueError(f"scenario.taker.model: the carry check needs 'human', got {scenario.taker.model!r}")
    if not (np.isfinite(release) and release > 0):
        raise ValueError(f"release: expected a finite time > 0 [s], got {release}")
    for name, value in (("settle", settle), ("carry_limit", carry_limit)):
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{name}: expected a finite time >= 0 [s], got {value}")
    judge = judge_config or JudgeConfig()
    returns = scenario.taker.human.return_after is not None  # an abort it comes back from takes its time
    scenario = dc.replace(
        scenario,
        taker=dc.replace(scenario.taker, abort_time=scenario.taker.abort_time if returns else None),
        output=dc.replace(scenario.output, replay=False),
    )
    rig = _build(scenario, release, hold_still)
    context, start = _simulate(rig, scenario, release, judge, settle, carry_limit)
    return _judge(
        rig.plant,
        rig.scene,
        rig.state_log.FindLog(context),
        rig.phase_log.FindLog(context).data()[0],
        taker_grip(scenario, rig.g),
        start,
        release,
        judge,
        scenario.simulation_duration,
    )


@dc.dataclass(frozen=True)
class _Rig:
    """The carry check's diagram and the parts of it that the check reads (see :func:`_build`)."""

    diagram: Diagram
    plant: MultibodyPlant
    scene: HandoverScene  # the handover scene's models and bodies
    taker: LeafSystem  # the scenario's human taker
    giver: GentleGiver
    state_log: VectorLogSink  # the plant's state, every _LOG_PERIOD s
    phase_log: VectorLogSink  # the taker's phase, every _LOG_PERIOD s
    g: float  # [m/s²] the plant's gravity


def _build(scenario: HandoverScenario, release: float, hold_still: bool) -> _Rig:
    """The handover plant with the scenario's human taker, a :class:`GentleGiver` in place of the giver's
    controller (letting go over ``release`` s; ``hold_still``: see :func:`check_taker_carry`), and loggers of
    the plant's state and the taker's phase."""
    builder = DiagramBuilder()
    plant, _, scene = add_handover_plant(builder, scenario)
    g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
    taker = add_taker(builder, plant, scene, scenario)
    giver = builder.AddSystem(
        GentleGiver(
            gentle_hold_grip(scenario, g),
            scenario.baton.mass * g,
            release,
            scenario.controller.fingers.open_force,
            scene.baton_body,
            mass=scenario.baton.mass,
            **({} if hold_still else {"share": 0.0, "stiffness": 0.0, "tilt_stiffness": 0.0}),
        )
    )
    builder.Connect(plant.get_state_output_port(scene.baton), giver.GetInputPort("baton_state"))
    builder.Connect(taker.GetOutputPort("phase"), giver.GetInputPort("taker_phase"))
    builder.Connect(giver.GetOutputPort("finger_forces"), plant.get_actuation_input_port(scene.giver))
    builder.Connect(giver.GetOutputPort("support"), plant.get_applied_spatial_force_input_port())
    state_log = builder.AddSystem(VectorLogSink(plant.num_multibody_states(), _LOG_PERIOD))
    builder.Connect(plant.get_state_output_port(), state_log.get_input_port())
    phase_log = builder.AddSystem(VectorLogSink(1, _LOG_PERIOD))
    builder.Connect(taker.GetOutputPort("phase"), phase_log.get_input_port())
    return _Rig(builder.Build(), plant, scene, taker, giver, state_log, phase_log, g)


def _simulate(
    rig: _Rig,
    scenario: HandoverScenario,
    release: float,
    judge: JudgeConfig,
    settle: float,
    carry_limit: float,
):
    """Simulate ``rig`` with the scenario's baton to the scenario's end, and on while the taker carries the
    baton alone (see :func:`check_taker_carry`).

    Returns:
        (context, start): the diagram's context at the end (its loggers published), and when [s] the gentle
        giver started to let go.
    """
    context = rig.diagram.CreateDefaultContext()
    set_baton_mass_properties(  # the scenario's baton, as in a handover (the SDF's is 0.8 kg)
        rig.plant,
        rig.plant.GetMyMutableContextFromRoot(context),
        rig.scene,
        mass=scenario.baton.mass,
        radius=scenario.baton.radius,
        length=scenario.baton.length,
    )
    simulator = Simulator(rig.diagram, context)
    simulator.AdvanceTo(scenario.simulation_duration)
    giver_context = rig.giver.GetMyContextFromRoot(context)
    start = float(rig.giver.GetOutputPort("let_go").Eval(giver_context)[0])
    if start + release <= scenario.simulation_duration - judge.rest_window:  # the taker carries it alone
        limit = scenario.simulation_duration + carry_limit
        _carry_on(simulator, rig.taker.GetOutputPort("phase"), rig.phase_log.FindLog(context), limit, settle)
    rig.diagram.ForcedPublish(context)
    return context, start


def _carry_on(simulator, phase_port, phase_log, limit: float, settle: float) -> None:
    """Simulate on in steps of ``_STEP`` until the taker has been DONE for ``settle`` [s] (counted from when
    ``phase_log`` first shows it DONE for good), at most to the time ``limit`` [s]."""
    context = simulator.get_context()
    taker_context = phase_port.get_system().GetMyContextFromRoot(context)
    phases, times = np.rint(phase_log.data()[0]), phase_log.sample_times()
    other = np.flatnonzero(phases != TakerPhase.DONE)
    done_since = None if other.size == phases.size else times[other[-1] + 1] if other.size else times[0]
    while context.get_time() < limit - 1e-9:
        if round(phase_port.Eval(taker_context)[0]) == TakerPhase.DONE:
            done_since = context.get_time() if done_since is None else done_since
            if context.get_time() - done_since >= settle - 1e-9:
                return
        else:
            done_since = None
        simulator.AdvanceTo(min(context.get_time() + _STEP, limit))


def _judge(
    plant,
    scene,
    log,
    phase,
    grip: float,
    start: float,
    release: float,
    judge: JudgeConfig,
    end: float,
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
    let_go = start
    start = let_go + release  # the hand is gone: from here on the taker alone holds the baton
    if not start <= end - judge.rest_window:  # it never took the weight (inf), or too late to carry it alone
        return CarryCheck(
            dropped=drop > judge.drop_height,
            sunk=True,
            grip_n=grip,
            drop_m=drop,
            slip_mm=np.inf,
            release_s=release,
            let_go_s=let_go,
            end_s=end,
            watched_s=float(t[-1]),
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
        let_go_s=let_go,
        end_s=end,
        watched_s=float(t[-1]),
    )


__all__ = [
    "CarryCheck",
    "GentleGiver",
    "check_taker_carry",
    "gentle_hold_grip",
    "taker_grip",
]
