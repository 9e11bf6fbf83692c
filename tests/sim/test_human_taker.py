"""HumanTaker in the real scene: grip rise in human time, grip-load coupling, no knowledge of the weight,
a clean transfer with a well-timed release, a tug when the giver never lets go, a sinking or dropped baton
when the giver lets go too early, a weak taker, abort and come-back.

A small stand-in giver (test-only, :class:`StandInGiver`) drives the giver's fingers directly: it holds with
a constant grip and, depending on its mode, releases when the taker's grip passes a threshold, at once on the
taker's first touch, or never.
"""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import VectorLogSink

from gripmpc.sim.contact import TakerTouch
from gripmpc.sim.human_taker import (
    HumanTaker,
    HumanTakerConfig,
    TakerPhase,
    held_on_after_abort,
    validate_human_taker,
)
from gripmpc.sim.scenario import _plant_config
from gripmpc.sim.scene import add_handover_scene, set_baton_mass_properties, set_default_poses

G = 9.81
DT = 1.0 / 120.0


class StandInGiver(LeafSystem):
    """Giver fingers for tests: squeeze ``hold`` [N] per finger, then release (linear ramp to 0 over
    ``release_duration`` s) once triggered: ``when`` = "grip" (the taker's grip_force >= ``at_grip``), "touch"
    (the taker's first touch) or "never". Below 1 N the fingers open with 2 N. Output: giver actuation (2)."""

    def __init__(self, hold=20.0, when="grip", at_grip=15.0, release_duration=0.3):
        super().__init__()
        self._hold, self._when, self._at, self._duration = hold, when, at_grip, release_duration
        self._grip = self.DeclareVectorInputPort("taker_grip", 1)
        self._touch = self.DeclareVectorInputPort("touch", 4)
        self._start = self.DeclareDiscreteState(np.array([np.inf]))  # release start [s]
        self._forces = self.DeclareDiscreteState(np.array([-hold, hold]))
        self.DeclarePeriodicDiscreteUpdateEvent(DT, 0.0, self._update)
        self.DeclareStateOutputPort("finger_forces", self._forces)

    def _update(self, context, state):
        t, start = context.get_time(), context.get_discrete_state(self._start).GetAtIndex(0)
        fire = (self._when == "grip" and self._grip.Eval(context)[0] >= self._at) or (
            self._when == "touch" and self._touch.Eval(context)[3] > 0
        )
        if np.isinf(start) and fire:
            start = t
            state.get_mutable_vector(self._start).SetAtIndex(0, t)
        s = 0.0 if t < start else (1.0 if self._duration == 0 else min(1.0, (t - start) / self._duration))
        g = self._hold * (1.0 - s)
        state.get_mutable_vector(self._forces).SetFromVector([-g, g] if g >= 1.0 else [2.0, -2.0])


def run(mass=0.8, config=None, giver=None, abort_time=None, duration=3.0, moving_mass=(0.9, 0.5)):
    """Simulate the scene with a HumanTaker and a StandInGiver; return logged signals as a dict of arrays.
    ``moving_mass`` is the scene's (every taker body along x, the hand along z)."""
    config = config or HumanTakerConfig()
    builder = DiagramBuilder()
    plant_config = _plant_config()
    plant_config.time_step = 1 / 120  # one plant step per taker update: the logged touch is what it read
    plant, scene_graph = AddMultibodyPlant(plant_config, builder)
    taker = HumanTaker(config, hand_weight=0.5 * G, moving_mass=moving_mass, abort_time=abort_time)
    kp, kd = taker.pd_gains
    scene = add_handover_scene(plant, scene_graph, taker_kp=kp, taker_kd=kd)
    set_default_poses(
        plant,
        scene,
        baton_radius=0.02,
        baton_grip_offset=0.07,
        taker_start=(config.start_x, 0.0, config.grasp_height),
        taker_open=config.open_width,
    )
    plant.Finalize()
    builder.AddNamedSystem("human_taker", taker)
    touch = builder.AddNamedSystem("taker_touch", TakerTouch(plant, scene))
    giver = builder.AddNamedSystem("giver", giver or StandInGiver())
    builder.Connect(plant.get_contact_results_output_port(), touch.GetInputPort("contact_results"))
    builder.Connect(touch.GetOutputPort("touch"), taker.GetInputPort("touch"))
    builder.Connect(plant.get_state_output_port(scene.taker), taker.GetInputPort("hand_state"))
    builder.Connect(taker.GetOutputPort("actuation"), plant.get_actuation_input_port(scene.taker))
    builder.Connect(taker.GetOutputPort("desired_state"), plant.get_desired_state_input_port(scene.taker))
    builder.Connect(giver.GetOutputPort("finger_forces"), plant.get_actuation_input_port(scene.giver))
    builder.Connect(taker.GetOutputPort("grip_force"), giver.GetInputPort("taker_grip"))
    builder.Connect(touch.GetOutputPort("touch"), giver.GetInputPort("touch"))
    sources = {
        "touch": touch.GetOutputPort("touch"),
        "grip": taker.GetOutputPort("grip_force"),
        "phase": taker.GetOutputPort("phase"),
        "actuation": taker.GetOutputPort("actuation"),
        "desired": taker.GetOutputPort("desired_state"),
        "hand": plant.get_state_output_port(scene.taker),
        "baton": plant.get_state_output_port(scene.baton),
        "giver": giver.GetOutputPort("finger_forces"),
    }
    sinks = {}
    for name, port in sources.items():
        sinks[name] = builder.AddSystem(VectorLogSink(port.size(), DT))
        builder.Connect(port, sinks[name].get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    set_baton_mass_properties(
        plant, plant.GetMyMutableContextFromRoot(root), scene, mass=mass, radius=0.02, length=0.30
    )
    simulator.AdvanceTo(duration)
    out = {name: sink.FindLog(root).data().T.copy() for name, sink in sinks.items()}
    out["t"] = sinks["touch"].FindLog(root).sample_times().copy()
    out["mass"] = mass
    # Derived: baton centre height, hand height, baton height relative to the hand (slip), first touch.
    out["baton_z"] = out["baton"][:, 6]
    out["baton_x"] = out["baton"][:, 4]
    out["hand_x"], out["hand_z"] = out["hand"][:, 0], out["hand"][:, 2]
    out["arm_pull"] = config.stiffness * (out["desired"][:, 0] - out["hand_x"])  # spring force along +x [N]
    out["rel_z"] = out["baton_z"] - out["hand_z"]
    touching = out["touch"][:, 3] > 0
    out["t_touch"] = out["t"][np.argmax(touching)] if touching.any() else np.nan
    return out


def first(mask) -> int:
    """Index of the first True entry (fails the test if there is none)."""
    mask = np.asarray(mask)
    assert mask.any()
    return int(np.argmax(mask))


def felt_load(r) -> np.ndarray:
    """The vertical load [N] pressing the taker's fingers down: minus the baton's force on them along z_W."""
    return -r["touch"][:, 2]


def feed_forward(r) -> np.ndarray:
    """The taker's upward feed-forward [N] on the z carriage above its own hand's weight."""
    return r["actuation"][:, 2] - 0.5 * G


EARLY = dict(when="touch", release_duration=0.0)  # the giver lets go at the taker's first touch, at once


@pytest.fixture(scope="module")
def good():
    """The well-timed release: the giver's 20 N grip falls to 0 over 0.3 s once the taker's grip is 15 N
    (3.5 s, so the withdrawn hand has come to rest)."""
    return run(mass=0.8, duration=3.5)


@pytest.fixture(scope="module")
def good_heavy():
    return run(mass=1.8)


@pytest.fixture(scope="module")
def early():
    return run(mass=0.8, giver=StandInGiver(**EARLY))


def test_ports_sizes_no_feedthrough_and_defaults():
    taker = HumanTaker()
    inputs = {taker.get_input_port(i).get_name(): taker.get_input_port(i).size() for i in range(2)}
    outputs = {taker.get_output_port(i).get_name(): taker.get_output_port(i).size() for i in range(4)}
    assert inputs == {"hand_state": 10, "touch": 4}
    assert outputs == {"desired_state": 10, "actuation": 5, "grip_force": 1, "phase": 1}
    assert not any(taker.HasDirectFeedthrough(i, o) for i in range(2) for o in range(4))
    assert taker.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == DT
    c = HumanTakerConfig()
    assert taker.pd_gains == (c.stiffness, c.damping)
    context = taker.CreateDefaultContext()
    np.testing.assert_array_equal(
        taker.GetOutputPort("desired_state").Eval(context),
        [c.start_x, 0, c.grasp_height, 0, 0, 0, 0, 0, 0, 0],
    )
    np.testing.assert_allclose(
        taker.GetOutputPort("actuation").Eval(context), [0, 0, 0.5 * G, c.open_force, -c.open_force]
    )
    # One tick at reach_start with the hand where it waits and nothing felt: it starts to reach, still open.
    taker.GetInputPort("hand_state").FixValue(context, [c.start_x, 0, c.grasp_height, 0, 0, 0, 0, 0, 0, 0])
    taker.GetInputPort("touch").FixValue(context, np.zeros(4))
    context.SetTime(c.reach_start)
    context.SetDiscreteState(taker.EvalUniquePeriodicDiscreteUpdate(context))
    assert taker.GetOutputPort("phase").Eval(context)[0] == TakerPhase.REACHING
    assert taker.GetOutputPort("grip_force").Eval(context)[0] == 0.0


def test_the_constructor_takes_no_baton_mass_or_weight():
    import inspect

    assert list(inspect.signature(HumanTaker).parameters) == [
        "config",
        "hand_weight",
        "moving_mass",
        "abort_time",
        "period",
    ]
    assert not any("mass" in f.name or "weight" in f.name for f in dc.fields(HumanTakerConfig))


@pytest.mark.parametrize(
    "field, value",
    [
        ("stiffness", -100.0),
        ("rise_time", 0.0),
        ("grip_gain", float("nan")),
        ("grip_strength", -1.0),
        ("reach_duration", float("inf")),
        ("firm_fraction", 1.5),
        ("return_after", -0.5),
        ("pull_max", 1.0),  # below pull_start
    ],
)
def test_bad_config_raises_naming_the_field(field, value):
    config = dc.replace(HumanTakerConfig(), **{field: value})
    with pytest.raises(ValueError, match=f"taker.human.{field}"):
        validate_human_taker(config, None)
    with pytest.raises(ValueError, match=f"taker.human.{field}"):
        HumanTaker(config)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(abort_time=-0.1), "abort_time"),
        (dict(hand_weight=-1.0), "hand_weight"),
        (dict(period=0.0), "period"),
        (dict(moving_mass=(0.9, -0.5)), "moving_mass"),
        (dict(moving_mass=(0.9,)), "moving_mass"),
    ],
)
def test_bad_arguments_raise_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name):
        HumanTaker(**kwargs)


def test_grip_rises_in_human_time(early):
    """With the load on its fingers from the first touch (the giver lets go at once), the grip passes 1 N at
    the touch and reaches 90 % of its plateau in about rise_time (0.29 s; its own part, grip_base, rises over
    rise_time): neither a step nor slow. The load's part comes with the load, in phase, as grip and load
    force do in a grasp: 0.1 s after the touch the grip is 21.4 N, 63 % of its plateau (with a rise_time
    lag on the load's part too, 5.5 N)."""
    r, c = early, HumanTakerConfig()
    t, grip = r["t"], r["grip"][:, 0]
    plateau = grip[-1]
    assert plateau == pytest.approx(c.grip_base + c.grip_gain * 0.8 * G, rel=0.02)
    t_1n = t[first(grip > 1.0)]
    t_90 = t[first(grip >= 0.9 * plateau)]
    assert 0.0 <= t_1n - r["t_touch"] <= 0.05
    assert 0.25 <= t_90 - r["t_touch"] <= 0.6
    assert grip[first(t >= r["t_touch"] + 0.1)] > 0.5 * plateau


def test_grip_plateau_scales_with_the_felt_load(good, good_heavy):
    c = HumanTakerConfig()
    light, heavy = good["grip"][-1, 0], good_heavy["grip"][-1, 0]
    assert light == pytest.approx(c.grip_base + c.grip_gain * 0.8 * G, rel=0.02)  # 34.1 N: 30-38 N as people
    assert heavy == pytest.approx(c.grip_base + c.grip_gain * 1.8 * G, rel=0.02)
    assert heavy - light == pytest.approx(c.grip_gain * 1.0 * G, rel=0.05)


def test_feed_forward_follows_the_felt_load_not_the_true_weight(good, good_heavy):
    """The logged feed-forward is reproduced, tick by tick, from the logged touch and hand alone by the
    documented law (felt-load lag, then the load lag; from the lift's end at least load_rate until the baton
    comes up with the hand): the same law for both masses; it ends at each baton's m g."""
    c = HumanTakerConfig()
    a_felt = 1 - np.exp(-DT / c.felt_time_constant)
    a_load = 1 - np.exp(-DT / c.load_time_constant)
    loading = (TakerPhase.TAKING, TakerPhase.WITHDRAWING, TakerPhase.TUGGING)
    for r in (good, good_heavy):
        load, ff, phase = felt_load(r), feed_forward(r), r["phase"][:, 0]
        felt = np.zeros(len(load))
        for k in range(1, len(load)):
            felt[k] = felt[k - 1] + a_felt * (load[k] - felt[k - 1])  # the tick at t_k reads touch at t_k
        k0 = first(phase == TakerPhase.TAKING)
        lifting = (r["t"] > r["t"][k0]) & (r["t"] < r["t"][k0] + c.lift_duration)
        came = k0 + first(r["hand"][k0:, 7] >= c.stall_speed)  # the tick that sees the baton come up
        replay = ff.copy()
        for k in range(k0 + 1, len(load)):
            step = replay[k - 1] + a_load * (felt[k] - replay[k - 1])
            if phase[k] in loading and not lifting[k] and k < came:
                step = max(step, replay[k - 1] + c.load_rate * DT)
            replay[k] = np.clip(step, 0, c.carry_max)
        # the z actuation also feeds the lift's inertial force forward: compare outside the lift
        np.testing.assert_allclose(replay[k0:][~lifting[k0:]], ff[k0:][~lifting[k0:]], atol=1e-9)
        assert ff[-1] == pytest.approx(r["mass"] * G, rel=0.01)
    assert good_heavy["mass"] * G - feed_forward(good_heavy)[-1] < 0.2  # it took up the heavy baton as well


def test_a_well_timed_release_transfers_cleanly(good):
    r, c = good, HumanTakerConfig()
    end = r["t"] > r["t"][-1] - 0.1
    assert np.all(r["phase"][end, 0] == TakerPhase.DONE)
    np.testing.assert_allclose(felt_load(r)[end], 0.8 * G, rtol=0.01)  # the taker carries the weight
    np.testing.assert_allclose(r["touch"][end, :2], 0.0, atol=0.1)
    np.testing.assert_allclose(r["giver"][end], [[2.0, -2.0]] * end.sum())  # the giver's fingers are open
    grasped_at = r["hand_x"][first(r["phase"][:, 0] == TakerPhase.TAKING)]  # where it settled as it gripped
    np.testing.assert_allclose(r["hand_x"][end] - grasped_at, c.withdraw_distance, atol=2e-3)  # withdrawn
    np.testing.assert_allclose(r["baton"][end, 10:13], 0.0, atol=5e-3)  # the baton is at rest ...
    k_touch = first(r["t"] >= r["t_touch"])
    slip = r["rel_z"][k_touch:] - r["rel_z"][k_touch]
    assert np.abs(slip).max() < 1e-3  # ... in the hand: it moved with the hand, < 1 mm slip
    assert abs((r["baton_x"] - r["hand_x"])[-1] - (r["baton_x"] - r["hand_x"])[k_touch]) < 3e-3


def test_a_release_at_first_touch_lets_the_baton_sink_in_the_hand(early, good):
    k = first(early["t"] >= early["t_touch"])
    sink = early["rel_z"][k] - early["rel_z"][k:].min()
    assert sink > 0.010  # the baton slides down through the taker's fingers (measured: 70 mm) ...
    assert early["touch"][-1, 3] > 0 and felt_load(early)[-1] == pytest.approx(
        0.8 * G, rel=0.01
    )  # ... caught
    k = first(good["t"] >= good["t_touch"])
    assert good["rel_z"][k] - good["rel_z"][k:].min() < 1e-3  # while a well-timed release does not


def test_a_weak_taker_drops_the_baton_when_the_giver_lets_go_early():
    """grip_strength 7 N: 2 mu 7 N = 7 N of friction against 7.85 N of weight; it slides out. At 8 N (8 N of
    friction) it catches the baton only after it has slid 80 mm through its fingers (sunk). The default
    taker, given the same early release, catches it (previous test)."""
    r = run(mass=0.8, config=HumanTakerConfig(grip_strength=7.0), giver=StandInGiver(**EARLY))
    assert r["grip"][:, 0].max() <= 7.0 + 1e-9
    assert r["touch"][-1, 3] == 0  # nothing in the hand
    assert r["baton_z"][-1] < r["hand_z"][-1] - 0.5  # fallen
    r = run(mass=0.8, config=HumanTakerConfig(grip_strength=8.0), giver=StandInGiver(**EARLY))
    slid = (r["baton_z"][0] - r["hand_z"][0]) - (r["baton_z"][-1] - r["hand_z"][-1])
    assert r["touch"][-1, 3] > 0 and 0.05 < slid < 0.15


@pytest.fixture(scope="module")
def never():
    """The giver never lets go (30 N). The taker reaches at once (reach_start 0), takes up to carry_max of
    load, finds its lift blocked, and tugs: 4 s, so the tug's 1 s fits."""
    return run(
        mass=0.8,
        config=HumanTakerConfig(reach_start=0.0),
        giver=StandInGiver(hold=30.0, when="never"),
        duration=4.0,
    )


def test_a_giver_that_never_lets_go_gets_tugged(never):
    """The taker's arm pulls (its spring, stiffness x lead of the plan over the hand) harder the longer it is
    held, up to pull_max; the baton feels it (its contact force along +x_W, averaged over 0.1 s: the baton
    creeps and pivots in the stand-in giver's fingers by stick-slip, which makes the instantaneous force jump
    and, once the twist at the 15 cm lever outgrows the pads' torsional friction, drop)."""
    r, c = never, HumanTakerConfig()
    t = r["t"]
    pull = np.convolve(-r["touch"][:, 0], np.ones(12) / 12, mode="same")
    k = first(r["phase"][:, 0] == TakerPhase.TUGGING)
    at = [first(t >= t[k] + dt) for dt in (0.2, 0.6, 1.0)]
    arm = r["arm_pull"]
    assert arm[at[0]] < arm[at[1]] < arm[at[2]]  # it pulls harder the longer it is held
    assert arm[at[1]] - arm[at[0]] == pytest.approx(0.4 * c.tug_rate, rel=0.1)  # at tug_rate
    assert arm[at[2]] <= c.pull_max + 1e-9 and arm.max() == pytest.approx(c.pull_max, rel=0.01)  # capped
    assert pull[at[0]] > c.pull_start  # the baton feels the tug
    assert pull[: k - 6].max() < c.pull_start  # no yank before the tug
    # It does not get the baton (plan: 0.15 m): the baton only creeps and pivots in the giver's fingers.
    assert r["baton_x"][-1] < 0.5 * c.withdraw_distance
    assert r["phase"][-1, 0] in (TakerPhase.TUGGING, TakerPhase.WITHDRAWING)


def test_a_compliant_taker_who_does_not_lift_takes_the_load_at_its_own_rate():
    """A relaxed arm (220 N/m) that does not lift presses no spring: it takes the load actively, its
    feed-forward rising at load_rate from the end of its (still) lift while the giver holds the baton (it
    does not come up with the hand), past the baton's weight. With load_rate 0 (the ablation) only what it
    feels feeds its support, and the giver carries the baton for ever: the feed-forward stays below 2 N."""
    c = HumanTakerConfig(reach_start=0.0, stiffness=220.0, damping=22.0, lift_height=0.0)
    r = run(mass=0.8, config=c, giver=StandInGiver(hold=30.0, when="never"))
    t, ff = r["t"], feed_forward(r)
    k0 = first(t >= t[first(r["phase"][:, 0] == TakerPhase.TAKING)] + c.lift_duration + DT)
    k1 = first(t >= t[k0] + 0.5)
    assert np.all(r["hand"][k0:k1, 7] < c.stall_speed)  # the baton does not come up ...
    assert (ff[k1] - ff[k0]) / (t[k1] - t[k0]) == pytest.approx(c.load_rate, rel=0.05)  # ... it takes load
    assert ff[: first(r["phase"][:, 0] == TakerPhase.TUGGING)].max() > 0.8 * G  # more than the weight
    passive = run(mass=0.8, config=dc.replace(c, load_rate=0.0), giver=StandInGiver(hold=30.0, when="never"))
    assert feed_forward(passive).max() < 2.0


def test_a_stiff_taker_stops_taking_load_once_the_baton_rises_above_its_plan():
    """A stiff arm (1800 N/m) that does not lift, against a giver who lets go slowly (0.8 s): the 15 N/s of
    its load rate move the hand at 8 mm/s, below stall_speed, so the baton "comes" only by the hand standing
    came_rise above its plan. It then follows what it feels: the feed-forward peaks near the weight and ends
    at it, the hand back on its plan. Without that test (came_rise 1 m: the ablation) its support climbs to
    carry_max and lifts the hand several mm above the plan."""
    c = HumanTakerConfig(reach_start=0.0, stiffness=1800.0, damping=80.0, lift_height=0.0)
    results = {}
    for rise in (c.came_rise, 1.0):
        r = run(
            mass=0.8,
            config=dc.replace(c, came_rise=rise),
            giver=StandInGiver(hold=30.0, release_duration=0.8),
        )
        assert r["hand"][:, 7].max() < c.stall_speed and r["phase"][-1, 0] == TakerPhase.DONE
        results[rise] = feed_forward(r), r["hand_z"] - r["desired"][:, 2]
    ff, above = results[c.came_rise]
    assert ff.max() < 0.8 * G + 3.0 and ff[-1] == pytest.approx(0.8 * G, rel=0.01)  # measured: 10.3, 7.85 N
    assert above.max() < 2 * c.came_rise and abs(above[-1]) < 2e-4  # measured: 1.2 mm, then 0
    ff, above = results[1.0]
    assert ff.max() == pytest.approx(c.carry_max) and above.max() > 0.005  # measured: 20 N, 6.8 mm


def test_abort_lets_go_and_withdraws():
    c = HumanTakerConfig()
    r = run(mass=0.8, abort_time=0.3, giver=StandInGiver(when="never"))
    phase = r["phase"][:, 0]
    k = first(phase == TakerPhase.ABORTING)
    assert r["t"][k] == pytest.approx(r["t_touch"] + 0.3, abs=2 * DT)
    assert r["grip"][-1, 0] == 0.0 and r["touch"][-1, 3] == 0  # let go: no contact at the end
    assert r["hand_x"][-1] == pytest.approx(c.start_x, abs=2e-3)  # withdrawn to where it waited
    assert r["baton_z"][-1] == pytest.approx(-0.07, abs=2e-3)  # the giver still holds the baton
    assert not held_on_after_abort(phase)


def test_an_abort_after_the_giver_has_let_go_holds_on_to_the_baton_instead_of_dropping_it():
    """The giver lets go once the taker grips 15 N; the taker aborts 0.6 s after its first touch, when it
    alone holds the baton. Its support falls (the hand sags 5-25 mm under the weight), the load stays in its
    fingers, so it does not open them: it goes back to taking, withdraws with the baton and holds it at the
    end. Against a giver who holds on (the test above) the same abort lets go: what it does follows what it
    feels."""
    c = HumanTakerConfig()
    r = run(mass=0.8, abort_time=0.6, duration=3.5)
    phase = r["phase"][:, 0]
    k = first(phase == TakerPhase.ABORTING)
    assert (r["giver"][k] == [2.0, -2.0]).all()  # the giver's fingers are open when it aborts
    back = k + first(phase[k:] == TakerPhase.TAKING)
    held = r["t"][back] - r["t"][k]
    assert held == pytest.approx(c.abort_release + 3 * c.felt_time_constant, abs=2 * DT)
    # It never loosened its grip beyond the load it feels, which dips as its hand sags (31.9 of 33.9 N): over
    # three times what holds the baton (0.8 G / (2 mu) = 7.85 N)
    assert r["grip"][k:back, 0].min() >= 0.9 * r["grip"][k, 0] > 3 * 0.8 * G / (2 * 0.5)
    assert 0.005 <= r["hand_z"][k] - r["hand_z"][k:].min() <= 0.025
    assert held_on_after_abort(phase) and phase[-1] == TakerPhase.DONE
    end = r["t"] > r["t"][-1] - 0.1
    np.testing.assert_allclose(felt_load(r)[end], 0.8 * G, rtol=0.02)  # it carries the baton at the end
    assert r["hand_x"][-1] == pytest.approx(c.withdraw_distance, abs=0.01)


def test_abort_then_come_back_and_take_it():
    config = HumanTakerConfig(reach_start=0.2, return_after=0.6)
    r = run(mass=0.8, config=config, abort_time=0.15)
    phase = r["phase"][:, 0]
    k_abort, k_back = first(phase == TakerPhase.ABORTING), first(phase == TakerPhase.RETURNING)
    assert r["t"][k_back] - r["t"][k_abort] == pytest.approx(0.6, abs=2 * DT)
    assert (r["touch"][k_abort:k_back, 3] == 0).any()  # it had let go in between
    end = r["t"] > r["t"][-1] - 0.1
    np.testing.assert_allclose(felt_load(r)[end], 0.8 * G, rtol=0.02)  # it carries the baton at the end
    np.testing.assert_allclose(r["giver"][end], [[2.0, -2.0]] * end.sum())  # which the giver has let go


def test_the_reach_feeds_the_arms_inertia_forward_so_the_hand_meets_the_baton_where_it_aims():
    """The reach (0.25 m in 0.5 s, minimum jerk: peak acceleration 5.77 * 0.25 / 0.5**2 = 5.8 m/s^2) through
    a 500 N/m arm moving 0.9 kg lags its plan by up to m a / k = 10 mm without feed-forward: the hand then
    arrives past its aim (-contact_push / stiffness = -2 mm) and springs back, dragging the baton by friction
    as its fingers close. With the plan's acceleration fed forward it touches within 1 mm of its aim and,
    after the fingers' impact, presses the baton along x by less than 0.5 N while it closes."""
    config = HumanTakerConfig()
    aim = -config.contact_push / config.stiffness
    for moving_mass, near in (((0.9, 0.5), True), ((0.0, 0.0), False)):
        out = run(config=config, giver=StandInGiver(when="never"), duration=1.3, moving_mass=moving_mass)
        touching = out["touch"][:, 3] > 0
        first = int(np.argmax(touching))
        assert touching.any()
        after = (out["t"] > out["t"][first]) & (out["t"] < out["t"][first] + 0.1)
        if near:
            assert abs(out["hand_x"][first] - aim) < 1e-3
            assert np.abs(out["touch"][after, 0]).max() < 0.5
        else:
            assert out["hand_x"][first] < aim - 3e-3  # overshot by more than 3 mm (measured 4.0 mm)


def test_an_abort_mid_lift_hands_the_load_back_without_a_step_in_the_arms_force():
    """An abort while the hand still follows its lift: the plan's velocity and inertial force at the abort
    die away with the support (minimum jerk over abort_release), so the arm's force on the hand (spring,
    damper and feed-forward along z) changes by no more in the abort's tick than in the ticks around it.
    Dropping them at once stepped it by the damper's ``damping * v_lift`` (2.3 N at 40 N s/m)."""
    c = HumanTakerConfig()
    r = run(mass=0.8, abort_time=0.45, giver=StandInGiver(when="never"), duration=2.0)
    phase = r["phase"][:, 0]
    k = first(phase == TakerPhase.ABORTING)
    assert phase[k - 1] == TakerPhase.TAKING and abs(r["desired"][k - 1, 7]) > 0.02  # mid-lift, > 2 cm/s
    arm_z = (
        r["actuation"][:, 2]
        + c.stiffness * (r["desired"][:, 2] - r["hand_z"])
        + c.damping * (r["desired"][:, 7] - r["hand"][:, 7])
    )
    steps = np.abs(np.diff(arm_z))
    fall = steps[k - 1 : k + round(c.abort_release / DT)]
    assert steps[k - 1] < 0.5  # the abort's own tick (measured: 0.26 N; 2.3 N without the blend)
    assert fall.max() < 1.2  # no tick of the fall (measured: 0.85 N, the minimum-jerk fall's steepest)
    assert r["desired"][k + round(c.abort_release / DT), 7] == pytest.approx(0.0, abs=1e-9)  # then still


def test_a_fast_reachs_fingers_close_over_its_last_30_percent_and_touch_the_baton_where_it_aims():
    """A fast reach (0.3 s) with fingers that close hard (1.8 N): closing a fixed close_lead (0.15 s, half
    the reach) before its end they touched the baton 35 ms before the reach ended, 8 mm short of its aim, and
    the hand settled there, off the baton's axis. Closing over the reach's last 30 % (0.09 s) they touch it
    as the reach ends, within 1 mm of its aim (-contact_push / stiffness)."""
    config = HumanTakerConfig(reach_duration=0.3, close_force=1.8, stiffness=1385.0, contact_push=1.26)
    aim = -config.contact_push / config.stiffness
    out = run(mass=1.75, config=config, giver=StandInGiver(when="never"), duration=1.0)
    k = first(out["touch"][:, 3] > 0)
    end = config.reach_start + config.reach_duration
    closing = first(out["phase"][:, 0] == TakerPhase.CLOSING)
    assert out["t"][closing] == pytest.approx(end - 0.3 * config.reach_duration, abs=2 * DT)
    assert out["t"][k] > end - DT and abs(out["hand_x"][k] - aim) < 1e-3
    # A reach of 0.5 s or more closes close_lead before its end, as before (0.15 s <= 30 % of it).
    out = run(config=HumanTakerConfig(), giver=StandInGiver(when="never"), duration=1.2)
    closing = first(out["phase"][:, 0] == TakerPhase.CLOSING)
    assert out["t"][closing] == pytest.approx(1.0 - 0.15, abs=2 * DT)


def test_a_hand_that_touched_short_of_its_aim_keeps_the_baton_through_a_fast_stiff_lift():
    """The campaign run (``touched_before_its_reach_ended.yaml``): settled where it touched, 8 mm short of the
    axis, the pinch slid up the 1.75 kg baton under a 36.5 mm, 0.22 s lift and off the axis (15 mm), and
    squeezed the baton out sideways once the giver let go: dropped. Touching where it aims (the fingers close
    over the reach's last 30 %) keeps the pinch on the axis: transferred."""
    from pathlib import Path

    from gripmpc.sim.run import simulate
    from gripmpc.sim.scenario import load_scenario

    case = Path(__file__).parents[1] / "fixtures" / "cases" / "touched_before_its_reach_ended.yaml"
    result = simulate(load_scenario(case, overrides=["output.replay=false"]), tick_timing=False)
    m = result.verdict.metrics
    assert m["outcome"] == "transferred", m["reason"]
    assert m["lowest_baton_drop_m"] < 0.05 and m["taker_slip_mm"] < 10.0 and m["max_slip_mm"] < 2.0


def test_a_lift_first_takers_grip_keeps_up_with_the_weight_it_takes():
    """The campaign run (``outran_by_its_own_lift.yaml``): as the giver let go of the 1.67 kg baton under a
    45 mm, 0.33 s lift, the weight came onto the taker's fingers within 0.1 s; with its grip lagging the felt
    load by a second rise_time (20 N of a 42 N target) the baton slid 10.5 mm through it (sunk). With the
    load's part in phase with the felt load it holds it: transferred."""
    from pathlib import Path

    from gripmpc.sim.run import simulate
    from gripmpc.sim.scenario import load_scenario

    case = Path(__file__).parents[1] / "fixtures" / "cases" / "outran_by_its_own_lift.yaml"
    m = simulate(load_scenario(case), tick_timing=False).verdict.metrics
    assert m["outcome"] == "transferred", m["reason"]
    assert m["taker_slip_mm"] < 2.0 and m["max_slip_mm"] < 2.0


def test_a_taker_who_comes_back_soon_after_an_abort_still_holds_on_when_nobody_took_the_load():
    """The abort of the test above, by a taker who would come back 0.2 s after its abort: sooner than its
    support has fallen and its felt load settled (abort_release + 3 felt_time_constant = 0.25 s). Nobody took
    the load, so it holds on and takes the baton, as without a return; it never opens its hand to come back
    (before, the return's time test skipped the missing hand-back time and it let the baton fall 55 m)."""
    c = HumanTakerConfig(return_after=0.2)
    assert c.return_after < c.abort_release + 3 * c.felt_time_constant
    r = run(mass=0.8, config=c, abort_time=0.6, duration=3.5)
    phase = r["phase"][:, 0]
    k = first(phase == TakerPhase.ABORTING)
    assert (r["giver"][k] == [2.0, -2.0]).all()  # the giver's fingers are open when it aborts
    assert not (phase == TakerPhase.RETURNING).any()
    assert held_on_after_abort(phase) and phase[-1] == TakerPhase.DONE
    end = r["t"] > r["t"][-1] - 0.1
    np.testing.assert_allclose(felt_load(r)[end], 0.8 * G, rtol=0.02)  # it carries the baton at the end
    assert r["baton_z"][-1] > r["baton_z"][0] - 0.05  # the baton did not fall
