"""The closed-loop handover: the diagram's structure, and one simulation per scenario shared by its asserts
(nominal transfer, no drop, slip <= 2 mm, no-slip margin >= 0 along the whole run, taker abort -> the giver
keeps the baton, 1.8 kg and lower mu transfer, NaN/dropped wrench samples never cause a release)."""

import json

import numpy as np
import pytest
import torch

from gripmpc.cli import main as cli_main
from gripmpc.control import min_no_slip_grip
from gripmpc.systems.diagram import MONITOR_NAMES, build_handover_diagram
from gripmpc.systems.run import compute_metrics, simulate
from gripmpc.systems.scenario import load_scenario

torch.set_num_threads(1)
G = 9.81
_I = {n: i for i, n in enumerate(MONITOR_NAMES)}


def sim(*overrides, scenario=None):
    """Simulate a shipped scenario (None = the defaults) headless, with ``--set``-style overrides."""
    return simulate(load_scenario(scenario, overrides=["replay=false", *overrides]), tick_timing=False)


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    """The default scenario through the CLI (``gripmpc simulate``), headless: exit code, metrics, files."""
    out = tmp_path_factory.mktemp("nominal")
    code = cli_main(["simulate", "--out", str(out), "--set", "replay=false"])
    return code, json.loads((out / "metrics.json").read_text()), out


@pytest.fixture(scope="module")
def nominal_signals():
    return sim()


@pytest.fixture(scope="module")
def abort():
    return sim(scenario="taker_abort")


@pytest.fixture(scope="module")
def heavy():
    return sim(scenario="heavy_baton")


@pytest.fixture(scope="module")
def pulling():
    return sim(scenario="taker_pulls")


@pytest.fixture(scope="module")
def slippery():
    return sim(scenario="low_friction")


@pytest.fixture(scope="module")
def dropouts():
    """The giver holds alone (the taker never comes) with 20 % dropped and noisy wrist samples."""
    return sim(
        "duration=1.2",
        "sensor_dropout_probability=0.2",
        "sensor_noise_std=0.1",
        "seed=3",
        "taker.reach_start=10",
        "taker.contact_time=10",
        "taker.lift_time=10",
    )


def test_diagram_is_named_and_wired_by_name():
    handles = build_handover_diagram(load_scenario(overrides=["replay=false"]))
    assert handles.diagram.get_name() == "handover"
    names = {s.get_name() for s in handles.diagram.GetSystems()}
    assert {
        "wrist_sensor",
        "release_trigger",
        "grip_force_predictor",
        "grip_controller",
        "grip_actuator",
        "scripted_taker",
        "handover_monitor",
    } <= names
    assert handles.visualizer is None  # no Meshcat unless asked
    connections = {
        (src.get_name(), src.get_output_port(i).get_name(), dst.get_name(), dst.get_input_port(j).get_name())
        for (dst, j), (src, i) in handles.diagram.connection_map().items()
    }
    for edge in [
        ("wrist_sensor", "wrench", "grip_controller", "wrench"),
        ("release_trigger", "release", "grip_force_predictor", "release"),
        ("grip_force_predictor", "grip_force_reference", "grip_controller", "grip_force_reference"),
        ("grip_actuator", "grip_force", "grip_controller", "grip_force_measured"),
        ("grip_controller", "grip_force_command", "grip_actuator", "grip_force_command"),
    ]:
        assert edge in connections
    context = handles.create_context()
    plant_context = handles.plant.GetMyContextFromRoot(context)
    assert handles.scene.baton_body.get_mass(plant_context) == pytest.approx(0.8)
    # The simulated actuator is the MPC's own discrete actuator model (same period, same matrices).
    ours, mpcs = handles.actuator.model, handles.controller.mpc.actuator
    assert ours.dt == mpcs.dt == 1 / 120
    for a, b in ((ours.A, mpcs.A), (ours.B, mpcs.B), (ours.C, mpcs.C), (ours.D, mpcs.D)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_scenario_mass_reaches_the_plant():
    handles = build_handover_diagram(load_scenario(overrides=["replay=false", "baton_mass=1.8"]))
    plant_context = handles.plant.GetMyContextFromRoot(handles.create_context())
    assert handles.scene.baton_body.get_mass(plant_context) == pytest.approx(1.8)


def test_nominal_handover_transfers_through_the_cli(nominal):
    code, metrics, out = nominal
    assert metrics["transferred"] and not metrics["dropped"]
    assert code == 0
    assert metrics["release_duration_ms"] is not None and 0 < metrics["release_duration_ms"] < 1500
    assert metrics["real_time_factor"] > 0 and metrics["controller_tick_us"]["p99"] > 0
    assert (out / "handover.png").stat().st_size > 10_000
    assert not (out / "replay.html").exists()  # replay=false: Meshcat never started
    assert load_scenario(out / "scenario.yaml").baton_mass == 0.8  # the resolved scenario, loadable


def test_nominal_handover_slips_at_most_2_mm(nominal):
    assert nominal[1]["max_slip_mm"] <= 2.0


def test_no_slip_margin_stays_non_negative_along_the_whole_run(nominal_signals):
    """Recomputed here from the plant's contact forces (not the controller's estimate) at every sample."""
    s = nominal_signals
    t, truth = s.signals["truth"]
    F = truth[:, [_I["F_giver_x"], _I["F_giver_y"], _I["F_giver_z"]]]
    grip = np.interp(t, s.signals["grip_force"][0], s.signals["grip_force"][1][:, 0])
    carrying = np.linalg.norm(F[:, [0, 2]], axis=1) > 0.05 * 0.8 * G
    assert carrying.sum() > 60  # the giver carried load for > 0.5 s: the check is not vacuous
    required = np.array([min_no_slip_grip(f, 0.5, 1.0) for f in F[carrying]])
    assert np.all(grip[carrying] - required >= 0.0)
    assert s.metrics["min_no_slip_margin_n"] >= 0.0


def test_taker_abort_leaves_the_baton_in_the_givers_hand(abort):
    m, truth = abort.metrics, abort.signals["truth"][1]
    assert m["release_start_s"] is not None  # the giver had started to release: the abort is mid-transfer
    assert not m["dropped"] and not m["transferred"]
    assert truth[-1, _I["n_giver"]] > 0 and truth[-1, _I["n_taker"]] == 0
    assert truth[-1, _I["F_giver_z"]] == pytest.approx(0.8 * G, rel=0.05)  # the giver carries it all again
    assert abs(truth[-1, _I["p_WB_z"]] - truth[0, _I["p_WB_z"]]) < 0.01  # still where it was held
    # The giver re-gripped: its applied grip ends above the true no-slip grip of the full weight.
    assert abort.signals["grip_force"][1][-1, 0] > 0.8 * G / (2 * 0.5)


def test_heavy_baton_transfers_without_a_drop(heavy):
    assert heavy.metrics["transferred"] and not heavy.metrics["dropped"]


def test_lower_friction_transfers_without_a_drop(slippery):
    assert slippery.metrics["transferred"] and not slippery.metrics["dropped"]


def test_a_pulling_taker_gets_the_baton_without_a_tug_of_war(pulling):
    """The giver yields to the taker's pull once release has started: the baton is handed over and slides
    less than 2 mm in the giver's fingers (without the yield: not transferred, pulled 27 mm through them)."""
    m = pulling.metrics
    assert m["transferred"] and not m["dropped"]
    assert m["max_slip_mm"] <= 2.0


def test_dropped_wrench_samples_never_cause_a_release(dropouts):
    wrench = dropouts.signals["wrench"][1]
    assert np.isnan(wrench).any(axis=1).sum() > 20  # faults really happened
    assert np.all(dropouts.signals["release"][1] == 0.0)
    command = dropouts.signals["grip_force_command"][1][:, 0]
    assert np.isfinite(command).all() and command[12:].min() >= 0.8 * G / (2 * 0.5)  # never below no-slip
    assert not dropouts.metrics["dropped"] and dropouts.metrics["max_slip_mm"] <= 2.0


def test_metrics_flag_a_drop_from_the_signals():
    """compute_metrics on hand-made signals: the baton sinks 0.3 m and touches nothing -> dropped."""
    scenario = load_scenario()
    t = np.arange(0, 1, 1 / 120)
    truth = np.zeros((len(t), len(MONITOR_NAMES)))
    truth[:, 3:12] = np.eye(3).ravel()
    truth[:, _I["p_WB_z"]] = np.linspace(-0.07, -0.37, len(t))
    signals = {
        "truth": (t, truth),
        "grip_force": (t, np.zeros((len(t), 1))),
        "release": (t, np.zeros((len(t), 1))),
    }
    m = compute_metrics(scenario, signals)
    assert m["dropped"] and not m["transferred"] and m["release_duration_ms"] is None


def test_a_short_run_writes_a_self_contained_replay(tmp_path):
    """replay=true (the CLI default) records Meshcat into replay.html: one file, scripts inlined."""
    from gripmpc.systems.run import run

    metrics = run(load_scenario(overrides=["duration=0.2"]), tmp_path)
    html = (tmp_path / "replay.html").read_text()
    assert metrics["outputs"]["replay"].endswith("replay.html") and len(html) > 100_000
    assert '<script src="http' not in html  # nothing to fetch: viewable offline
    assert html.count("handle_command_bytearray(") > 20  # the scene's geometry and the animation, inlined
