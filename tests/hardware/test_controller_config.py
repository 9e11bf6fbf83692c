"""The robot's process reads only a scenario file's controller part (hardware.config.load_controller_config),
and gets exactly the controller the simulation of that file runs."""

import pytest

from gripmpc.hardware.config import dump_controller_config, load_controller_config
from gripmpc.sim.scenario import SCENARIOS, load_scenario


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.stem)
def test_the_robot_runs_the_controller_the_simulation_of_the_same_file_runs(path):
    """Field for field (dataclass equality, the resolved copies and the true mu included)."""
    assert load_controller_config(path) == load_scenario(path).controller


def test_without_a_baton_mu_the_robot_assumes_the_scenarios_default_baton():
    """The robot's reader knows nothing of the simulation's BatonConfig: it takes the MPC's nominal mu for
    the default baton's, which holds only while the two defaults agree."""
    from gripmpc.sim.scenario import BatonConfig
    from gripmpc.systems.builders import ControllerConfig

    assert BatonConfig().mu == ControllerConfig().mpc.mu
    assert load_controller_config() == load_scenario().controller


def test_the_baton_friction_reaches_a_controller_that_knows_it_and_hold_grip_its_copies(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(
        "baton:\n  mu: 0.35\n  mass: 1.8\ncontroller:\n  hold_grip: 25.0\ntaker:\n  model: human\n"
    )
    c = load_controller_config(path)
    assert (c.mpc.mu, c.hold_grip, c.policy.hold_grip, c.predictor.hold_grip) == (0.35, 25.0, 25.0, 25.0)
    assert c == load_scenario(path).controller
    believes = load_controller_config(path, overrides=["controller.knows_mu=false", "controller.mpc.mu=0.6"])
    assert believes.mpc.mu == 0.6  # its own belief, not the baton's
    assert load_controller_config(path, overrides=["baton.mu=0.5"]).mpc.mu == 0.5


def test_the_written_controller_loads_back_the_same_in_both_readers(tmp_path):
    c = load_controller_config(overrides=["controller.release_policy=ramp", "controller.policy.horizon=70"])
    path = dump_controller_config(c, tmp_path / "controller.yaml")
    assert load_controller_config(path) == c
    assert load_scenario(path).controller == c


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("hold_grip=25", "hold_grip moved to controller.hold_grip"),
        ("controller.bogus=1", "controller: "),
        ("controller.mpc.mu=0.3", "controller.mpc.mu = 0.3 is not used while controller.knows_mu is true"),
    ],
)
def test_a_field_the_controller_does_not_run_is_refused_naming_the_item(item, message):
    with pytest.raises(ValueError) as error:
        load_controller_config(overrides=[item])
    assert str(error.value).startswith(f"--set {item!r}: ") and message in str(error.value)


def test_the_simulations_fields_are_passed_over_so_both_halves_take_one_list_of_items():
    items = ["output.replay=false", "baton.mass=1.8", "taker.human.stiffness=900", "controller.hold_grip=22"]
    assert load_controller_config(overrides=items) == load_scenario(overrides=items).controller
    assert load_controller_config(overrides=items).hold_grip == 22.0


def test_an_old_flat_key_in_the_file_names_where_it_moved(tmp_path):
    path = tmp_path / "old.yaml"
    path.write_text("release_policy: ramp\n")
    with pytest.raises(ValueError, match=r"old\.yaml: release_policy moved to controller\.release_policy$"):
        load_controller_config(path)
