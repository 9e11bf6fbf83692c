"""``gripmpc simulate`` with a bad scenario: exit 2 and one line naming the source, the field and the value.

Exit 1 means a failed handover, so a configuration error must never produce it, nor a traceback; and nothing
is written or served before the scenario is known to be good. A setting the run does not read (a nested copy
of a top-level field) is refused rather than silently ignored, and the written ``scenario.yaml`` reloads to
the very scenario that ran.
"""

import numpy as np
import pytest
import yaml
from pydrake.common.yaml import yaml_dump_typed

from gripmpc.cli import main
from gripmpc.sim.run import simulate
from gripmpc.sim.scenario import DUPLICATED_FIELDS, dump_scenario, load_scenario, validate_scenario


def simulate_error(argv: list[str], tmp_path, capsys) -> str:
    """Run ``gripmpc simulate ARGV`` into tmp_path/out; assert exit 2, nothing written; return the error."""
    out = tmp_path / "out"
    status = main(["simulate", *argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert status == 2, err
    assert "Traceback" not in err
    assert not out.exists()  # refused before anything was written
    lines = [line for line in err.splitlines() if line.startswith("gripmpc: error: ")]
    assert len(lines) == 1, err
    return lines[0].removeprefix("gripmpc: error: ")


@pytest.mark.parametrize(
    ("item", "message"),
    [
        (
            "taker=1",
            "--set 'taker=1': scenario.taker: expected a group of fields ('key: value' lines under it)",
        ),
        ("baton.mu=abc", "--set 'baton.mu=abc': scenario.baton.mu: expected a number, got 'abc'"),
        (
            "output.replay=maybe",
            "--set 'output.replay=maybe': scenario.output.replay: expected true or false, got 'maybe'",
        ),
        ("random_seed=1.5", "--set 'random_seed=1.5': scenario.random_seed: expected an integer, got 1.5"),
        ("taker.model=1", "--set 'taker.model=1': scenario.taker.model: expected a string, got 1"),
        (
            "taker.abort_time=soon",
            "--set 'taker.abort_time=soon': scenario.taker.abort_time: expected a number",
        ),
        (
            "taker.scripted.grip=[1]",
            "--set 'taker.scripted.grip=[1]': scenario.taker.scripted.grip: expected a number, got [1]",
        ),
        (
            "controller.predictor.R_IG=3",
            "--set 'controller.predictor.R_IG=3': scenario.controller.predictor.R_IG: expected a list, got 3",
        ),
        (
            "plant_config.time_step=abc",
            "--set 'plant_config.time_step=abc': "
            "scenario.plant_config.time_step: expected a number, got 'abc'",
        ),
        ("simulator_config.bogus=1", "--set 'simulator_config.bogus=1': unknown scenario field"),
    ],
)
def test_a_bad_set_value_names_the_item_and_the_field(item, message, tmp_path, capsys):
    """Only the offending item is quoted (with two items, not the other one)."""
    error = simulate_error(["--set", "simulation_duration=0.5", "--set", item], tmp_path, capsys)
    assert error.startswith(message), error
    assert "duration" not in error


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("taker: 1\n", ", line 1: scenario.taker: expected a group of fields"),
        (
            "# heavy\nbaton:\n  mu: 0.4\n  mass: heavy\n",
            ", line 4: scenario.baton.mass: expected a number, got 'heavy'",
        ),
        (
            "controller:\n  mpc:\n    horizon: 70\n    contacts:\n      - {mu: abc}\n",
            ", line 5: scenario.controller.mpc.contacts[0].mu: expected",
        ),
        ("taker:\n  bogus: 1\n", ", line 2: unknown scenario field 'taker.bogus'"),
        ("", ": the file is empty: expected scenario fields"),
        ("# only a comment\n", ": the file is empty"),
        ("- baton: {mass: 1.8}\n", ": expected a mapping of scenario fields"),
        # both loaders kept the second silently: the run was a 1.8 kg baton at the default mu
        (
            "baton:\n  mu: 0.3\nbaton:\n  mass: 1.8\n",
            ": line 3: key 'baton' given a second time (first on line 1); the second would silently "
            "replace the first",
        ),
        ("baton:\n  mass: 0.8\n  mass: 1.8\n", ": line 3: key 'mass' given a second time (first on line 2)"),
    ],
)
def test_a_bad_scenario_file_names_the_file_the_line_and_the_field(text, message, tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    error = simulate_error(["--scenario", str(path)], tmp_path, capsys)
    assert error.startswith(f"scenario {path}{message}"), error


@pytest.mark.parametrize(
    ("items", "fields"),
    [
        (
            ["controller.mpc.horizon=30"],
            ("scenario.controller.mpc.horizon = 30", "scenario.controller.predictor.checkpoint", "= 70"),
        ),
        (
            ["controller.mpc.dt=0.004"],
            ("scenario.controller.mpc.dt = 0.004", "scenario.controller.release_policy", "1/120 s"),
        ),
        (
            ["controller.release_policy=ramp", "controller.mpc.horizon=30"],
            ("scenario.controller.mpc.horizon = 30", "scenario.controller.policy.horizon = 70"),
        ),
        (
            ["controller.release_policy=hold", "controller.policy.horizon=50"],
            ("scenario.controller.mpc.horizon = 70", "scenario.controller.policy.horizon = 50"),
        ),
        (
            ["controller.grip_controller=direct", "controller.mpc.dt=0.01"],
            ("scenario.controller.mpc.dt = 0.01",),
        ),
    ],
)
def test_a_horizon_or_period_mismatch_names_both_fields(items, fields, tmp_path, capsys):
    """Caught by scenario validation, not by Drake's Connect ("Mismatched vector sizes") at build time."""
    argv = [arg for item in items for arg in ("--set", item)]
    error = simulate_error(argv, tmp_path, capsys)
    for field in fields:
        assert field in error, error
    with pytest.raises(ValueError, match=r"scenario\.controller\.mpc\."):
        validate_scenario(load_scenario(overrides=items))


def test_matching_horizons_and_periods_pass_validation():
    """The check is not a blanket refusal: a hand-written policy with a 30-sample horizon on both sides."""
    validate_scenario(
        load_scenario(
            overrides=[
                "controller.release_policy=ramp",
                "controller.mpc.horizon=30",
                "controller.policy.horizon=30",
            ]
        )
    )
    validate_scenario(load_scenario(overrides=[f"controller.mpc.dt={1 / 120!r}"]))


@pytest.mark.parametrize(
    ("items", "message"),
    [
        (
            ["controller.mpc.mu=0.3"],
            "scenario.controller.mpc.mu = 0.3 is not used while scenario.controller.knows_mu is true",
        ),
        (
            ["controller.predictor.hold_grip=10"],
            "scenario.controller.predictor.hold_grip = 10.0 is not used: the run uses ",
        ),
        (
            ["controller.policy.hold_grip=10"],
            "scenario.controller.policy.hold_grip = 10.0 is not used: the run uses "
            "scenario.controller.hold_grip",
        ),
        (
            ["controller.mpc.mu=0.3", "controller.knows_mu=false", "controller.knows_mu=true"],
            "scenario.controller.mpc.mu = 0.3",
        ),
    ],
)
def test_a_setting_the_run_would_ignore_is_an_error(items, message, tmp_path, capsys):
    argv = [arg for item in items for arg in ("--set", item)]
    error = simulate_error(argv, tmp_path, capsys)
    assert error.startswith(f"--set {items[0]!r}: {message}"), error


def test_a_copy_equal_to_what_runs_and_an_own_controller_mu_are_accepted():
    """Setting a nested copy to the value the run uses is harmless (older scenario.yaml files do), and with
    controller_knows_mu false mpc.mu is the controller's belief."""
    s = load_scenario(
        overrides=[
            "controller.hold_grip=15",
            "controller.predictor.hold_grip=15",
            "baton.mu=0.7",
            "controller.mpc.mu=0.7",
        ]
    )
    assert (s.controller.predictor.hold_grip, s.controller.policy.hold_grip, s.controller.mpc.mu) == (
        15.0,
        15.0,
        0.7,
    )
    s = load_scenario(overrides=["controller.knows_mu=false", "controller.mpc.mu=0.3", "baton.mu=0.7"])
    assert (s.controller.mpc.mu, s.baton.mu) == (0.3, 0.7)


def test_the_written_scenario_is_what_ran_and_reruns_the_same(tmp_path):
    """hold_grip and mu set at the top: the loaded scenario carries them into the nested copies (what the
    run uses); the written file leaves those copies out (so a later --set baton.mu=... cannot clash with a
    stale copy), reloads to the same scenario, and reruns to the same signals sample for sample."""
    items = [
        "controller.hold_grip=15",
        "baton.mu=0.7",
        "baton.mass=1.2",
        "simulation_duration=0.6",
        "output.replay=false",
    ]
    s = load_scenario(overrides=items)
    assert (s.controller.predictor.hold_grip, s.controller.policy.hold_grip, s.controller.mpc.mu) == (
        15.0,
        15.0,
        0.7,
    )
    path = dump_scenario(s, tmp_path / "scenario.yaml")
    text = path.read_text()
    written = yaml.safe_load(text)
    for dotted in DUPLICATED_FIELDS:
        *groups, name = dotted.split(".")
        node = written
        for group in groups:
            node = node[group]
        assert node and name not in node, dotted  # the group is written, without the copy
    again = load_scenario(path)
    assert yaml_dump_typed(again) == yaml_dump_typed(s)
    assert (
        load_scenario(path, overrides=["baton.mu=0.4"]).controller.mpc.mu == 0.4
    )  # no stale copy to clash with
    first, second = (simulate(x, tick_timing=False).signals for x in (s, again))
    assert first.keys() == second.keys()
    first["controller_status"][:, 2] = second["controller_status"][:, 2] = 0.0  # the solver's wall time [s]
    for key in first:
        np.testing.assert_array_equal(first[key], second[key], err_msg=key)
    assert first["grip_command"][0] == pytest.approx(15.0, abs=0.5)  # the giver held with hold_grip = 15 N


@pytest.mark.parametrize(
    ("items", "message"),
    [
        # numpy's "expected non-negative integer", from the sensor's random streams in the run
        (["random_seed=-1"], "scenario.random_seed: expected an integer >= 0, got -1"),
        # the fingers cannot open that wide: the run "kept" a baton no gripper could hold
        (["baton.radius=0.1"], "scenario.baton.radius: expected a radius in [0.006062, 0.05841] m"),
        # the pads cannot reach it: a NaN finger position, and SceneGraph's traceback
        (["baton.radius=0.003"], "scenario.baton.radius: expected a radius in [0.006062, 0.05841] m"),
        # was reported as the grip offset's fault
        (["baton.length=-0.3"], "scenario.baton.length: expected a finite value > 0, got -0.3"),
        # the sensor's own check named "dropout_probability" / "noise_std" alone
        (
            ["sensor.dropout_probability=1.5"],
            "scenario.sensor.dropout_probability: expected a value in [0, 1), got 1.5",
        ),
        (["sensor.noise_std=-1"], "scenario.sensor.noise_std: expected a finite value >= 0, got -1.0"),
        # Drake aborted the process ("condition 'time_step >= 0' failed", exit status 1)
        (["plant_config.time_step=-0.001"], "scenario.plant_config.time_step: expected a step in (0,"),
        (["plant_config.time_step=.nan"], "scenario.plant_config.time_step: expected a step in (0,"),
        # was "internal_period: expected None or a value in (0, period = 0.00833...], got 0.5"
        (
            ["plant_config.time_step=0.5"],
            "scenario.plant_config.time_step: expected a step in (0, 0.00833333]",
        ),
        # Drake aborted the process ("condition 'v_stiction > 0' failed")
        (
            ["plant_config.stiction_tolerance=0"],
            "scenario.plant_config.stiction_tolerance: expected a finite value > 0, got 0.0",
        ),
        # a RuntimeError traceback from AddMultibodyPlant
        (["plant_config.contact_model=foo"], "scenario.plant_config: Unknown contact_model: 'foo'"),
        # a RuntimeError traceback from ApplySimulatorConfig, after the plant was built
        (
            ["simulator_config.integration_scheme=foo"],
            "scenario.simulator_config.integration_scheme: expected one of (",
        ),
        # Drake aborted the process in AdvanceTo ("boundary_time >= context_->get_time()")
        (
            ["simulator_config.start_time=5"],
            "scenario.simulator_config.start_time: expected a time in [0, simulation_duration = 3.0) s, "
            "got 5.0",
        ),
        # the taker never aborted, and the run failed for want of the "kept" its abort time promised
        (["taker.abort_time=3.5"], "scenario.taker.abort_time = 3.5 s (after the taker's first contact)"),
        # named "abort_time" alone
        (["taker.abort_time=-1"], "taker.abort_time: expected null or a finite value >= 0 [s], got -1.0"),
        # the actuator's check named "open_delay" alone
        (
            ["controller.fingers.open_delay=-1"],
            "scenario.controller.fingers.open_delay: expected a finite value >= 0.0, got -1.0",
        ),
        # passed a campaign's probe, failed in each run as "GripMPCConfig.mu: must be > 0.0"
        (
            ["controller.knows_mu=false", "controller.mpc.mu=0"],
            "scenario.controller.mpc: GripMPCConfig.mu: must be > 0.0, got 0.0",
        ),
    ],
)
def test_a_value_drake_or_a_system_would_choke_on_is_refused_naming_the_field(
    items, message, tmp_path, capsys
):
    """Each was accepted by validate_scenario and failed later: a traceback from deep inside Drake or numpy,
    Drake aborting the whole process (a campaign too), an error without the scenario field's name, or a run
    that is physically meaningless."""
    with pytest.raises(ValueError) as caught:
        validate_scenario(load_scenario(overrides=items))
    assert str(caught.value).startswith(message), caught.value
    argv = [arg for item in items for arg in ("--set", item)]
    assert simulate_error(argv, tmp_path, capsys).startswith(message)


def test_the_ends_of_the_fingers_travel_pass_validation():
    """The radius check refuses only batons the giver's fingers cannot hold (the ends are inclusive)."""
    from gripmpc.sim.scene import baton_radius_range

    low, high = baton_radius_range()
    for radius in (low, 0.02, high):
        validate_scenario(load_scenario(overrides=[f"baton.radius={radius!r}"]))
    for radius in (low * 0.99, high * 1.01):
        with pytest.raises(ValueError, match=r"scenario\.baton\.radius"):
            validate_scenario(load_scenario(overrides=[f"baton.radius={radius!r}"]))
