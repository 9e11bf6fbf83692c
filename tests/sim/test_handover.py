"""The closed-loop handover, judged from the plant's truth: the diagram's structure, the CLI's exit status and
files, every failure the honest simulation fixed (each as a regression run), the release policies told apart,
and the forecaster's ablation. Each simulation is shared by its asserts through a module-scoped fixture."""

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from gripmpc.cli import main as cli_main
from gripmpc.control import min_no_slip_grip
from gripmpc.models import load_forecaster
from gripmpc.outcome import judge
from gripmpc.sim.diagram import build_handover_diagram
from gripmpc.sim.human_taker import held_on_after_abort
from gripmpc.sim.run import simulate
from gripmpc.sim.scenario import load_scenario

torch.set_num_threads(1)
G = 9.81


def sim(*overrides, scenario=None, forecaster=None):
    """Simulate a shipped scenario (None = the defaults) headless, with ``--set``-style overrides."""
    return simulate(
        load_scenario(scenario, overrides=["output.replay=false", *overrides]),
        tick_timing=False,
        forecaster=forecaster,
    )


class ConstantForecast:
    """The shipped forecaster's recurrent state, with its forecast replaced by a constant (the ablation)."""

    def __init__(self, inner, value: float):
        self._inner, self._value = inner, value

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def step(self, state, wrench, **mass):
        new_state, forecast = self._inner.step(state, wrench, **mass)
        return new_state, np.full_like(forecast, self._value)


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    """The default scenario through the CLI (``gripmpc simulate --save-signals``), headless."""
    out = tmp_path_factory.mktemp("nominal")
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):  # capsys is per test
        code = cli_main(["simulate", "--out", str(out), "--set", "output.replay=false", "--save-signals"])
    return code, json.loads((out / "metrics.json").read_text()), out, stdout.getvalue(), stderr.getvalue()


def test_diagram_is_named_and_wired_by_name():
    handles = build_handover_diagram(load_scenario(overrides=["output.replay=false"]))
    assert handles.diagram.get_name() == "handover"
    names = {s.get_name() for s in handles.diagram.GetSystems()}
    assert {
        "wrist_sensor",
        "release_trigger",
        "release_policy",
        "grip_controller",
        "grip_actuator",
        "taker",
        "taker_touch",
        "handover_monitor",
    } <= names
    assert handles.visualizer is None  # no Meshcat unless asked
    connections = {
        (src.get_name(), src.get_output_port(i).get_name(), dst.get_name(), dst.get_input_port(j).get_name())
        for (dst, j), (src, i) in handles.diagram.connection_map().items()
    }
    for edge in [
        ("wrist_sensor", "wrench", "grip_controller", "wrench"),
        ("release_trigger", "release", "release_policy", "release"),
        ("release_trigger", "release", "grip_controller", "release"),
        ("release_policy", "grip_force_reference", "grip_controller", "grip_force_reference"),
        ("grip_actuator", "grip_force", "grip_controller", "grip_force_measured"),
        ("grip_controller", "grip_force_command", "grip_actuator", "grip_force_command"),
        ("taker_touch", "touch", "taker", "touch"),
    ]:
        assert edge in connections
    # The human taker feels the baton through its fingers only: nothing but its touch and its own hand's
    # state reaches it (no true weight, no monitor output).
    into_taker = {(src, dst_port) for src, _, dst, dst_port in connections if dst == "taker"}
    assert into_taker == {("taker_touch", "touch"), (handles.plant.get_name(), "hand_state")}
    # The simulated actuator is the MPC's own discrete actuator model (same period, same matrices).
    ours, mpcs = handles.actuator.model, handles.controller.mpc.actuator
    assert ours.dt == mpcs.dt == 1 / 120
    for a, b in ((ours.A, mpcs.A), (ours.B, mpcs.B), (ours.C, mpcs.C), (ours.D, mpcs.D)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_scenario_mass_reaches_the_plant():
    handles = build_handover_diagram(load_scenario(overrides=["output.replay=false", "baton.mass=1.8"]))
    plant_context = handles.plant.GetMyContextFromRoot(handles.create_context())
    assert handles.scene.baton_body.get_mass(plant_context) == pytest.approx(1.8)


def test_nominal_handover_transfers_through_the_cli_and_its_signals_judge_the_same(nominal):
    code, metrics, out = nominal[:3]
    assert code == 0 and metrics["outcome"] == "transferred" and metrics["ok"]
    assert metrics["transferred"] and not metrics["dropped"]
    assert metrics["max_slip_mm"] <= 2.0 and metrics["taker_slip_mm"] <= 10.0
    assert 100 < metrics["release_duration_ms"] < 1500 and 100 < metrics["transfer_time_ms"] < 1500
    assert (out / "handover.png").stat().st_size > 10_000
    assert not (out / "replay.html").exists()  # replay=false: Meshcat never started
    assert load_scenario(out / "scenario.yaml").baton.mass == 0.8  # the resolved scenario, loadable
    signals = np.load(out / "signals.npz")
    verdict = judge(signals)  # the same code judges any recorded run
    assert verdict.outcome == "transferred"
    assert verdict.metrics["max_slip_mm"] == pytest.approx(metrics["max_slip_mm"])
    # At the end the taker's fingers carry the weight, measured by the plant: m g within 2 %.
    assert signals["taker_force_on_baton_W"][-1, 2] == pytest.approx(0.8 * G, rel=0.02)
    assert not signals["giver_in_contact"][-12:].any()


def test_simulate_prints_the_verdict_and_where_it_wrote_the_files(nominal):
    """stdout, for people: the outcome with the verdict's reason, then the folder and the files written
    (the figures are in metrics.json; ``--json`` prints them)."""
    _, metrics, out, stdout, _ = nominal
    assert stdout.splitlines() == [
        f"outcome: transferred (as expected): {metrics['reason']}",
        f"wrote {out}/: metrics.json, handover.png, scenario.yaml, signals.npz",
    ]
    assert set(metrics["outputs"]) >= {"metrics", "plot", "signals", "scenario"}


def test_the_margin_from_the_plants_squeeze_is_non_negative_while_the_giver_must_hold(nominal):
    """Recomputed here from the plant's contact forces and the plant's squeeze, at every sample before
    release starts (after it the giver lowers its grip on purpose)."""
    signals = np.load(nominal[2] / "signals.npz")
    F_W = signals["giver_force_on_baton_W"]
    before = (signals["release"] < 0.5) & (np.linalg.norm(F_W, axis=1) > 0.05 * 0.8 * G)
    assert before.sum() > 60  # the giver carried load alone for > 0.5 s: the check is not vacuous
    required = np.array([min_no_slip_grip(f, 0.5, 1.0) for f in F_W[before]])  # G = W here (identity weld)
    assert np.all(signals["giver_squeeze"][before] - required >= 0.0)
    assert nominal[1]["min_no_slip_margin_before_release_n"] >= 0.0


# -- every failure the honest simulation fixed, as a regression run ------------------------------------------
REGRESSIONS = {
    # mu = 0.2: the baton slid 86 mm and was still falling at 3 s, yet "transferred".
    "scripted_mu_0.2": (["taker.model=scripted", "baton.mu=0.2"], None, "transferred"),
    # The taker leaves 10 % of the weight: the floor kept the fingers on, the lift dragged it 36 mm.
    "scripted_residual_load": (
        ["taker.model=scripted", "taker.scripted.load_share=0.9"],
        None,
        "transferred",
    ),
    # A slower, lighter taker grip: 38 mm dragged.
    "scripted_slow_light_grip": (
        ["taker.model=scripted", "taker.scripted.close_duration=0.75", "taker.scripted.grip=20"],
        None,
        "transferred",
    ),
    # A biased, noisy sensor: the bias read as load, the fingers never opened (26 mm).
    "scripted_biased_sensor": (
        ["taker.model=scripted", "sensor.noise_std=0.3", "sensor.bias=0.8"],
        None,
        "transferred",
    ),
    "human_biased_sensor": ([], "biased_sensor", "transferred"),
    "human_negative_bias": (["sensor.noise_std=0.3", "sensor.bias=-0.8"], None, "transferred"),
    "human_mu_0.2": ([], "very_low_friction", "transferred"),
    "human_lifts_first": ([], "taker_lifts_first", "transferred"),
    "human_returns_after_abort": ([], "taker_returns", "transferred"),
    # A compliant arm with a small lift tugs while the giver still carries half of a 1.08 kg baton: it used
    # to stop holding up the load while it pulled, and dragged the baton 7.9 mm through the giver's fingers.
    "human_tugs_while_holding_up": (
        ["baton.mass=1.08", "taker.human.stiffness=275", "taker.human.lift_height=0.0045"],
        None,
        "transferred",
    ),
}


@pytest.fixture(scope="module", params=sorted(REGRESSIONS))
def regression(request):
    overrides, scenario, expected = REGRESSIONS[request.param]
    return request.param, sim(*overrides, scenario=scenario), expected


def test_each_fixed_failure_now_ends_as_it_should(regression):
    name, result, expected = regression
    m = result.metrics
    assert m["outcome"] == expected, f"{name}: {m['reason']}"
    assert m["max_slip_mm"] <= 2.0 and (m["taker_slip_mm"] or 0.0) <= 10.0
    # Judged over the whole run: the baton never dipped, and at the end it rests in the taker's hand.
    assert m["lowest_baton_drop_m"] < 0.02 and m["final_relative_speed"] <= 0.01


PULLED_OUT = Path(__file__).parents[1] / "fixtures" / "cases" / "pulled_out_harder_than_held.yaml"
PASSIVE_TAKER = "taker.human.load_rate=0"  # takes the load only through its lift's spring, as the campaign's
# takers did when the earlier cases were found
HELD_UNTIL_RELEASE = (
    "controller.predictor.follow_before_release=false"  # the grip held until release, as when the
)
# earlier cases were found (a grip that already falls with a fast lift before the trigger avoids some of them)


def test_a_taker_who_pulls_harder_than_the_jaws_can_hold_is_given_the_baton_not_dragged_through_them():
    """A campaign run: the taker pulls the baton away while the giver still carries most of it, and the
    pull's twist raises the no-slip floor past grip_max. The giver lets go (LetGoConfig) and the taker
    holds it: transferred. The ablation, the same run with that let-go switched off, drags it more than
    2 mm through the giver's fingers: yanked. The taker takes the load only through its lift's spring
    (:data:`PASSIVE_TAKER`): one who takes it actively is given the baton before it pulls
    (``test_a_relaxed_arm_that_does_not_lift_takes_the_load_instead_of_tugging_it_through_the_fingers``)."""
    m = sim(PASSIVE_TAKER, scenario=str(PULLED_OUT)).metrics
    assert m["outcome"] == "transferred" and m["ok"], m["reason"]
    assert m["max_slip_mm"] <= 2.0 and m["lowest_baton_drop_m"] < 0.02
    held_on = sim(
        PASSIVE_TAKER, "controller.let_go.overpowered_samples=1000000", scenario=str(PULLED_OUT)
    ).metrics
    assert held_on["outcome"] == "yanked" and held_on["max_slip_mm"] > 5.0, held_on["reason"]


LIFTED_AWAY = Path(__file__).parents[1] / "fixtures" / "cases" / "lifted_away_past_a_biased_sensor.yaml"


def test_a_biased_sensor_does_not_close_the_opening_fingers_on_a_baton_being_lifted_away():
    """A campaign run: the taker lifts the baton out of the fingers; once contact is lost the sensor's 0.92 N
    offset reads as a last bit of load, whose floor would close the opening fingers again (command 0 -> 2 N)
    for the rest of the let-go's dwell. Below the open threshold the giver lets go at once: transferred. The
    ablation (``controller.let_go.opened_grip=0``) drags the baton more than 2 mm through the fingers: yanked.
    The taker takes the load only through its lift's spring (:data:`PASSIVE_TAKER`) and the giver holds its
    grip until release (:data:`HELD_UNTIL_RELEASE`), and its trigger fires at the threshold the case was found
    with (3 times the largest deviation of its calibration window: 2.0 N, ``as_found``); at the default, 3
    times its median deviation, the trigger fires earlier and the baton is not dragged either way."""
    as_found = ("controller.trigger.k=1e-06", "controller.trigger.threshold_floor=1.999")
    m = sim(PASSIVE_TAKER, HELD_UNTIL_RELEASE, *as_found, scenario=str(LIFTED_AWAY)).metrics
    assert m["outcome"] == "transferred" and m["ok"], m["reason"]
    assert m["max_slip_mm"] <= 0.5
    ablated = sim(
        PASSIVE_TAKER,
        HELD_UNTIL_RELEASE,
        *as_found,
        "controller.let_go.opened_grip=0",
        scenario=str(LIFTED_AWAY),
    ).metrics
    assert ablated["outcome"] == "yanked" and ablated["max_slip_mm"] > 4.0, ablated["reason"]
    default = sim(PASSIVE_TAKER, HELD_UNTIL_RELEASE, scenario=str(LIFTED_AWAY)).metrics
    assert default["outcome"] == "transferred" and default["max_slip_mm"] <= 0.5, default["reason"]


ABORTED_LATE = Path(__file__).parents[1] / "fixtures" / "cases" / "aborted_after_the_giver_let_go.yaml"


def test_a_taker_who_aborts_once_it_alone_holds_the_baton_keeps_it_instead_of_dropping_it():
    """A campaign run: the taker aborts just after the giver let go (before: it opened its hand, the baton
    fell 31 m). It hands the load back as a person puts an object down, releasing its grip only once the
    load has left its fingers; nobody takes it, so it holds on and takes the baton, and the run is judged
    against that: transferred, as expected."""
    result = sim(scenario=str(ABORTED_LATE))
    m = result.metrics
    assert held_on_after_abort(result.signals["taker_phase"])
    assert m["outcome"] == "transferred" and m["expected_outcome"] == "transferred" and m["ok"], m["reason"]
    assert m["lowest_baton_drop_m"] < 0.05 and (m["taker_slip_mm"] or 0.0) <= 10.0


RELAXED_ARM = Path(__file__).parents[1] / "fixtures" / "cases" / "took_the_load_with_a_relaxed_arm.yaml"


def test_a_relaxed_arm_that_does_not_lift_takes_the_load_instead_of_tugging_it_through_the_fingers():
    """A campaign run: a relaxed arm (220 N/m) that does not lift presses no spring on a 1.39 kg baton. It
    takes the load actively (human_taker.load_rate) and the giver yields it: transferred, without a tug. The
    ablation (``load_rate=0``: the load only through the lift's spring) never carries it, tugs with 18 N, and
    the twist drags the baton through the giver's fingers."""
    m = sim(scenario=str(RELAXED_ARM)).metrics
    assert m["outcome"] == "transferred" and m["ok"], m["reason"]
    assert m["max_slip_mm"] <= 0.5 and m["taker_pull_peak_n"] < 3.0
    ablated = sim(PASSIVE_TAKER, scenario=str(RELAXED_ARM)).metrics
    assert ablated["outcome"] != "transferred" and ablated["taker_pull_peak_n"] > 10.0, ablated["reason"]


LIFTED_FAST = Path(__file__).parents[1] / "fixtures" / "cases" / "lifted_fast_as_the_trigger_fired.yaml"


def test_the_learned_grip_falls_with_a_fast_lift_before_the_trigger_confirms_the_release():
    """A benchmark run: the taker's lift takes the whole weight in about 60 ms. Streamed before release, the
    learned forecast follows the load down as soon as the wrench shows it (PredictorConfig.
    follow_before_release), so the giver's grip is already falling when the trigger fires and the fingers
    have opened when the lift would carry the baton up: less than 0.7x the taker's pull and 0.85x the
    baton's jerk of the same forecaster held at the hold grip until release (the ablation), and of
    ``threshold`` and ``loadshare``, which start at the trigger."""
    m = sim(scenario=str(LIFTED_FAST)).metrics
    assert m["outcome"] == "transferred" and m["ok"], m["reason"]
    assert m["max_slip_mm"] <= 0.5 and m["min_no_slip_margin_before_release_n"] >= 0.0
    for other in (
        "controller.predictor.follow_before_release=false",
        "controller.release_policy=threshold",
        "controller.release_policy=loadshare",
    ):
        o = sim(other, scenario=str(LIFTED_FAST)).metrics
        assert o["outcome"] == "transferred", (other, o["reason"])
        assert m["taker_pull_peak_n"] < 0.7 * o["taker_pull_peak_n"], (other, m["taker_pull_peak_n"], o)
        assert m["baton_jerk_peak"] < 0.85 * o["baton_jerk_peak"], (other, m["baton_jerk_peak"], o)


LIFTED_OUT = Path(__file__).parents[1] / "fixtures" / "cases" / "lifted_out_of_falling_fingers.yaml"
ABORTED_LIFTED = Path(__file__).parents[1] / "fixtures" / "cases" / "aborted_as_the_lift_took_it.yaml"


def test_a_taker_who_aborts_as_its_lift_takes_the_baton_grips_the_load_it_feels_and_keeps_it():
    """A campaign run: a stiff arm lifts a 1.68 kg baton out of the giver's fingers (the giver lets go of the
    lift) just as its abort starts. It holds the baton alone, its support falling: its grip follows the load
    it feels until it holds on and takes the baton (0.07 mm), where a grip held at its 14.5 N of the abort
    (2 μ 14.5 = 16.4 N of friction for 16.5 N of weight) let the baton slide 13.5 mm in its fingers (sunk)."""
    m = sim(scenario=str(ABORTED_LIFTED)).metrics
    assert m["outcome"] == "transferred" and m["ok"], m["reason"]
    assert m["taker_slip_mm"] < 5.0


def test_a_baton_lifted_out_of_the_falling_fingers_is_not_gripped_again_on_one_samples_twist():
    """A campaign run: a stiff arm lifts a 1.52 kg baton out of the fingers of a giver whose grip already
    follows the load down. As the fingers lose and regain contact one wrist sample reads a push and a twist
    while the filtered share still lags above the let-go share; on that sample's own share (the taker carries
    it) the giver yields instead of closing the fingers to the floor of that load (6.8 -> 20.1 N in one tick
    before), which held the baton while the lift dragged the taker's hand 15 mm along it (sunk). The
    mechanism alone, with the old behaviour as the failing case: ``test_a_pull_is_held_against_until_the_
    taker_carries_the_object_then_yielded`` in tests/systems/test_controller.py."""
    m = sim(scenario=str(LIFTED_OUT)).metrics
    assert m["outcome"] == "transferred" and m["ok"], m["reason"]
    assert m["max_slip_mm"] <= 0.5 and m["taker_slip_mm"] < 10.0


@pytest.mark.parametrize("taker", ["scripted", "human"])
def test_a_taker_too_weak_to_hold_the_baton_does_not_make_the_robot_drop_it(taker):
    """Scripted grip 8 N (dropped 0.7 m before) and a human whose grip saturates at 5 N: never dropped.
    The human cannot carry it (2 mu 5 N < m g), so the giver never lets go: the taker tugs, its fingers slide
    off, and the giver keeps it at rest, barely moved in its fingers (kept).
    The scripted one grips 8 N (2 mu 8 N just above m g): the giver hands it over, and it stays in the
    taker's hand — whatever slides there is the taker's grip at its limit, not a drop."""
    if taker == "scripted":
        m = sim("taker.model=scripted", "taker.scripted.grip=8").metrics
        assert m["outcome"] in ("transferred", "sunk")
        assert m["taker_load_share_final"] == pytest.approx(1.0, abs=0.05)
    else:
        m = sim(scenario="weak_taker").metrics
        assert m["outcome"] == "kept" and m["ok"] and m["max_slip_mm"] < 1.0
        assert m["giver_load_share_final"] > 0.25  # the giver still carries what the taker cannot
    assert not m["dropped"] and m["lowest_baton_drop_m"] < 0.05


def test_a_weak_taker_is_never_given_the_baton_however_long_it_tries():
    """The weak taker carries up to 64 % while it tugs, so the giver's share dips towards the let-go share
    (0.2) and back: over 4.5 s (1.5 s more than the shipped scenario) the giver must still never let go to
    it. A let-go hysteresis from 0.2 up to the regrip share (0.5) drops the baton here at 3.0 s."""
    m = sim("simulation_duration=4.5", scenario="weak_taker").metrics
    assert m["outcome"] in ("stuck", "kept"), m["reason"]
    assert m["last_giver_contact_s"] == pytest.approx(4.5)  # the giver's fingers never left it
    assert m["lowest_baton_drop_m"] < 0.01


def test_an_aborting_taker_leaves_the_baton_with_the_giver():
    m = sim(scenario="taker_abort").metrics
    assert m["outcome"] == "kept" and m["ok"] and m["expected_outcome"] == "kept"
    assert m["release_start_s"] is not None  # the giver had started to release: the abort is mid-transfer
    assert m["giver_load_share_final"] == pytest.approx(1.0, abs=0.03)  # it carries it all again
    assert m["lowest_baton_drop_m"] < 0.01


def test_a_load_handed_back_mid_release_is_regripped_without_slip_when_the_floor_leads_it():
    """taker_abort: the learned grip has fallen with the release to the floor of the third of the weight
    the giver still carries when the taker hands the load back (its support falls over 0.1 s). With the
    floor leading the rising load by the loop's latency (``load_lead``, 25 ms) the giver re-grips without
    slip (measured: 0.03 mm, jerk 1.7 m/s³); with the floor of the load as sensed (``controller.load_lead=0``)
    the load outruns the grip and the baton slips (0.70 mm, jerk 36.5 m/s³)."""
    led = sim(scenario="taker_abort").metrics
    sensed = sim("controller.load_lead=0", scenario="taker_abort").metrics
    assert led["outcome"] == sensed["outcome"] == "kept"
    assert led["max_slip_mm"] < 0.1 and led["baton_jerk_peak"] < 5.0
    assert sensed["max_slip_mm"] > 0.4 and sensed["baton_jerk_peak"] > 20.0


# -- the policies told apart, and what the MPC adds
# ------------------------------------------------------------
@pytest.fixture(scope="module")
def policies():
    """The default scenario with each policy, through the MPC and straight to the actuator."""
    runs = {}
    for policy, controller in (
        ("lstm", "mpc"),
        ("lstm", "direct"),
        ("threshold", "mpc"),
        ("threshold", "direct"),
        ("hold", "mpc"),
        ("constant_forecast", "mpc"),
    ):
        runs[(policy, controller)] = sim(
            f"controller.release_policy={policy}", f"controller.grip_controller={controller}"
        ).metrics
    return runs


def test_holding_on_is_a_tug_the_simulation_sees(policies):
    """hold: the taker pulls harder the longer it is held; the baton is not handed over."""
    default, hold = policies[("lstm", "mpc")], policies[("hold", "mpc")]
    assert hold["outcome"] in ("stuck", "yanked") and not hold["ok"]
    assert hold["taker_pull_peak_n"] >= 3.0 * default["taker_pull_peak_n"]


def test_opening_at_the_trigger_is_a_jolt_unless_the_mpc_keeps_the_floor(policies):
    """threshold straight to the actuator opens at the trigger, once the taker has taken the first 0.8 N of
    the load: the rest of the weight steps onto the taker's compliant hand (>= 3x the default's jerk); through
    the MPC the no-slip floor holds it until the taker carries it, so it behaves like the default."""
    default, opened = policies[("lstm", "mpc")], policies[("threshold", "direct")]
    assert opened["baton_jerk_peak"] >= 3.0 * default["baton_jerk_peak"]
    assert opened["release_duration_ms"] < 0.3 * default["release_duration_ms"]
    assert policies[("threshold", "mpc")]["outcome"] == "transferred"


@pytest.mark.parametrize("scenario", ["heavy_baton", "slow_taker"])
def test_a_taker_who_withdraws_while_held_does_not_lunge_when_let_go(scenario):
    """Heavy baton and slow taker: the default giver lets go late, after the taker has begun to withdraw and
    pull. The taker's plan waits for a held hand, so once let go it moves on from there instead of catching
    up with a plan that ran ahead: the baton's jerk peak stays that of the let-go, and opening at the trigger
    (the weight stepped onto the taker's compliant hand) still gives >= 3x it."""
    default = sim(scenario=scenario).metrics
    opened = sim(
        "controller.release_policy=threshold", "controller.grip_controller=direct", scenario=scenario
    ).metrics
    assert default["outcome"] == opened["outcome"] == "transferred"
    assert opened["baton_jerk_peak"] >= 3.0 * default["baton_jerk_peak"]


def test_the_mpc_matters_the_learned_release_without_it_drags_the_baton_through_the_fingers_at_low_friction():
    """At μ 0.2 (very_low_friction) the learned release, sent straight to the actuator, lowers the grip
    below what the load the giver still carries needs: the baton slides through the fingers (yanked: 8.0 mm).
    Through the MPC the no-slip floor of that load holds it until the taker carries it (0.01 mm). And when
    the taker aborts mid-transfer (taker_abort), the release without the MPC goes on opening, so the baton
    is left in the hand of a taker who wanted to give it back; through the MPC the giver re-grips and keeps
    it."""
    direct = sim("controller.grip_controller=direct", scenario="very_low_friction").metrics
    mpc = sim("controller.grip_controller=mpc", scenario="very_low_friction").metrics
    assert direct["outcome"] == "yanked" and not direct["ok"] and direct["max_slip_mm"] > 2.0
    assert mpc["outcome"] == "transferred" and mpc["ok"] and mpc["max_slip_mm"] < 0.1
    direct = sim("controller.grip_controller=direct", scenario="taker_abort").metrics
    mpc = sim("controller.grip_controller=mpc", scenario="taker_abort").metrics
    assert direct["outcome"] == "transferred" and direct["expected_outcome"] == "transferred"  # it held on
    assert mpc["outcome"] == "kept" and mpc["ok"] and mpc["lowest_baton_drop_m"] < 0.01


def test_the_streamed_forecast_hands_over_without_the_mpc(policies):
    """Streamed through the transfer, the learned forecast falls as the taker takes the load: straight to the
    actuator it transfers, as smoothly as through the MPC (the frozen profile is yanked, above)."""
    streamed, default = policies[("lstm", "direct")], policies[("lstm", "mpc")]
    assert streamed["outcome"] == "transferred" and streamed["max_slip_mm"] < 0.5
    assert streamed["baton_jerk_peak"] <= 1.5 * default["baton_jerk_peak"]


def test_the_forecasters_output_changes_the_handover():
    """Ablation with the human taker: the shipped forecaster against the same LSTM state with its forecast
    replaced by zeros, its grip reference sent straight to the actuator: the learned profile stretches the
    release over the transfer and cuts the baton's jerk peak; with zeros the fingers open at the trigger."""
    real = load_forecaster()
    learned = sim("controller.grip_controller=direct", forecaster=real).metrics
    zeroed = sim("controller.grip_controller=direct", forecaster=ConstantForecast(real, 0.0)).metrics
    assert learned["outcome"] == "transferred"
    assert learned["release_duration_ms"] > 3 * zeroed["release_duration_ms"]
    assert zeroed["baton_jerk_peak"] > 3 * learned["baton_jerk_peak"]


def test_in_closed_loop_the_trained_model_beats_the_constant_mean_forecaster(policies):
    """Ablation of the learned model in the default closed loop (same predictor, MPC and taker): the constant-
    mean forecaster's receding reference always shows the mean fall one horizon ahead and never at the
    current tick, so the release waits for the controller's let-go; the trained model's forecast falls as
    the taker takes the load. Measured: jerk peak 40.9 vs 10.6 m/s^3, transfer 625 vs 533 ms."""
    learned, constant = policies[("lstm", "mpc")], policies[("constant_forecast", "mpc")]
    assert learned["outcome"] == constant["outcome"] == "transferred"
    assert constant["baton_jerk_peak"] > 1.8 * learned["baton_jerk_peak"]
    assert constant["transfer_time_ms"] >= learned["transfer_time_ms"] + 40.0
    assert constant["release_duration_ms"] >= learned["release_duration_ms"] + 40.0


# -- faults and bad input ------------------------------------------------------------------------------------
def test_dropped_wrench_samples_never_cause_a_release():
    """The giver holds alone (the taker never comes) with 20 % dropped and noisy wrist samples."""
    r = sim(
        "simulation_duration=1.2",
        "sensor.dropout_probability=0.2",
        "sensor.noise_std=0.1",
        "random_seed=3",
        "taker.human.reach_start=10",
    )
    s = r.signals
    assert np.isnan(s["wrench_G"]).any(axis=1).sum() > 20  # faults really happened
    assert np.all(s["release"] == 0.0)
    assert np.isfinite(s["grip_command"]).all() and s["grip_command"][12:].min() >= 0.8 * G / (2 * 0.5)
    assert r.metrics["outcome"] == "kept" and r.metrics["max_slip_mm"] <= 2.0


def test_a_drop_exits_1(tmp_path):
    """A weak taker and a giver that opens at the trigger without the MPC: the baton falls; exit status 1."""
    code = cli_main(
        [
            "simulate",
            "--out",
            str(tmp_path),
            "--set",
            "output.replay=false",
            "--scenario",
            "weak_taker",
            "--set",
            "controller.release_policy=threshold",
            "--set",
            "controller.grip_controller=direct",
            "--set",
            "expected_outcome=null",
        ]
    )
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["outcome"] == "dropped" and metrics["lowest_baton_drop_m"] > 0.1
    assert code == 1


@pytest.mark.parametrize(
    "item, named",
    [
        ("controller.release_policy=nope", "scenario.controller.release_policy"),
        ("controller.grip_controller=pid", "scenario.controller.grip_controller"),
        ("taker.model=robot", "scenario.taker.model"),
        ("taker.human.stiffness=-5", "taker.human.stiffness"),
        ("taker.human.rise_time=0", "taker.human.rise_time"),
        ("taker.human=fast", "scenario.taker.human"),
        ("taker.human.style=fast", "taker.human.style"),
        ("expected_outcome=won", "expected_outcome"),
        ("controller.let_go.share=-1", "scenario.controller.let_go.share"),
        ("controller.load_lead=-0.01", "scenario.controller.load_lead"),
        ("controller.load_lead=0.5", "scenario.controller.load_lead"),
    ],
)
def test_bad_scenario_input_is_a_clear_error_with_exit_2(tmp_path, capsys, item, named):
    code = cli_main(["simulate", "--out", str(tmp_path), "--set", "output.replay=false", "--set", item])
    err = capsys.readouterr().err
    assert code == 2
    assert named in err and "Traceback" not in err


def test_a_short_run_writes_a_self_contained_replay(tmp_path):
    """output.replay=true (the CLI default) records Meshcat into replay.html: one file, scripts inlined."""
    from gripmpc.sim.run import run

    metrics = run(load_scenario(overrides=["simulation_duration=0.2"]), tmp_path)
    html = (tmp_path / "replay.html").read_text()
    assert metrics["outputs"]["replay"].endswith("replay.html") and len(html) > 100_000
    assert '<script src="http' not in html  # nothing to fetch: viewable offline
    assert html.count("handle_command_bytearray(") > 20  # the scene's geometry and the animation, inlined


SNATCHED = Path(__file__).parents[1] / "fixtures" / "cases" / "snatched_by_a_fast_stiff_lift.yaml"


def test_a_fast_stiff_lift_is_let_go_before_it_drags_the_baton_through_the_fingers():
    """A campaign run: a stiff arm lifts a 0.66 kg baton 26 mm in 0.20 s as soon as its grip is firm, its pull
    rising at about 390 N/s. Three wrist samples of the lift (25 ms) and the giver lets go: transferred. The
    ablation, a giver that waits for six samples (50 ms) as it once did, drags the baton more than 2 mm
    through its opening fingers: yanked."""
    m = sim(scenario=str(SNATCHED)).metrics
    assert m["outcome"] == "transferred" and m["ok"], m["reason"]
    assert m["max_slip_mm"] <= 1.0
    late = sim("controller.let_go.lifted_samples=6", scenario=str(SNATCHED)).metrics
    assert late["outcome"] == "yanked" and late["max_slip_mm"] > 2.0, late["reason"]


NOISY_LIFT = Path(__file__).parents[1] / "fixtures" / "cases" / "lifted_fast_off_a_noisy_sensor.yaml"


def test_a_fast_lift_of_a_light_baton_on_a_noisy_sensor_releases_before_it_drags_the_baton():
    """A wider population's run: a stiff arm lifts a 0.47 kg baton (4.6 N) off a sensor with 0.37 N of noise
    and 16 % dropped samples. The trigger's threshold, capped at 0.35 of the weight (1.6 N), fires as the
    lift takes the weight, and the giver lets go of the lift: transferred. The ablation, the cap lifted (k
    times the window's largest deviation: 3.3 N, 70 % of the weight), fires only once the lift has reversed
    the load, and the fingers drag the baton more than 2 mm: yanked."""
    m = sim(scenario=str(NOISY_LIFT)).metrics
    assert m["outcome"] == "transferred" and m["ok"], m["reason"]
    assert m["max_slip_mm"] <= 0.5
    late = sim("controller.trigger.weight_fraction=10", scenario=str(NOISY_LIFT)).metrics
    assert late["outcome"] == "yanked" and late["max_slip_mm"] > 2.0, late["reason"]
    assert late["release_start_s"] > m["release_start_s"]
