"""HandoverScenario / load_scenario: yaml_load_typed defaults, files, --set overrides, errors naming keys."""

import dataclasses as dc

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.common.yaml import yaml_dump_typed

from gripmpc.control import GripMPCConfig
from gripmpc.sim.scenario import (
    SCENARIOS,
    HandoverScenario,
    dump_scenario,
    expected_outcome,
    load_scenario,
    overrides_to_data,
    overrides_to_yaml,
    scenario_path,
)


def test_defaults_have_the_documented_field_names_and_the_shared_rates():
    s = load_scenario()
    names = [f.name for f in dc.fields(HandoverScenario)]
    assert names == [
        "random_seed",
        "simulation_duration",
        "baton",
        "sensor",
        "taker",
        "controller",
        "expected_outcome",
        "output",
        "plant_config",
        "simulator_config",
    ]
    assert s.baton.mass == 0.8 and s.taker.abort_time is None
    assert s.plant_config.time_step == 1e-3 and s.plant_config.discrete_contact_approximation == "sap"
    assert s.plant_config.contact_model == "point" and s.plant_config.sap_near_rigid_threshold == 0.0
    assert s.controller.mpc.dt == 1 / 120 and s.controller.mpc.horizon == 70
    assert (
        s.controller.mpc.dt > 8 * s.plant_config.time_step
    )  # the plant steps more than 8 times per control tick
    assert isinstance(s.controller.mpc, GripMPCConfig)


def _flat(tree: dict, prefix: str = "") -> dict:
    """Nested mapping -> {"dotted.key": leaf}."""
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _set(flat: dict) -> dict:
    """The entries that are set: yaml_dump_typed writes no key for a None (null) value."""
    return {k: v for k, v in flat.items() if v is not None}


def _dumped(scenario: HandoverScenario) -> dict:
    return _flat(yaml.safe_load(yaml_dump_typed(scenario)))


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_scenario_loads_its_values_over_the_defaults(path):
    """Each value the file sets (parsed independently with pyyaml) reaches the loaded scenario, and every
    field it does not set, nested ones too (heavy_baton sets only taker.grip of the taker), keeps its
    default."""
    in_file = _flat(yaml.safe_load(path.read_text()) or {})
    loaded = load_scenario(path)
    defaults = _dumped(HandoverScenario())
    expected = {**defaults, **in_file}
    # the nested copies the run does not read take the top-level value it uses (DUPLICATED_FIELDS)
    expected["controller.predictor.hold_grip"] = expected["controller.policy.hold_grip"] = expected[
        "controller.hold_grip"
    ]
    if expected["controller.knows_mu"]:
        expected["controller.mpc.mu"] = expected["baton.mu"]
    assert _dumped(loaded) == _set(expected)
    for key, value in in_file.items():  # the same, read through the attributes
        node = loaded
        for part in key.split("."):
            node = getattr(node, part)
        assert node == value, key
    if path.stem != "default":  # a variant that changes nothing is a broken file
        assert _set({**defaults, **in_file}) != _set(defaults)


def test_shipped_scenarios_by_name_and_their_values():
    assert load_scenario("heavy_baton").baton.mass == 1.8
    assert load_scenario("taker_abort.yaml").taker.abort_time == pytest.approx(0.45)
    with pytest.raises(ValueError, match="no_such_scenario"):
        scenario_path("no_such_scenario")


def test_overrides_nest_dotted_keys_and_accept_yaml_items():
    s = load_scenario(
        overrides=[
            "baton.mass=1.8",
            "controller.knows_mu=false",
            "controller.mpc.mu=0.4",
            "taker: {abort_time: 0.2}",
            "taker.scripted.grip=35",
            "controller.hold_grip=15",
        ]
    )
    assert (s.baton.mass, s.controller.mpc.mu, s.taker.abort_time, s.taker.scripted.grip) == (
        1.8,
        0.4,
        0.2,
        35.0,
    )
    assert s.controller.hold_grip == s.controller.predictor.hold_grip == 15.0
    assert s.controller.mpc.horizon == 70  # the rest of a nested config keeps its defaults
    assert load_scenario(overrides=["taker.abort_time=0.3", "taker.abort_time=null"]).taker.abort_time is None
    assert overrides_to_yaml(["a.b=1", "a.c=x"]) == "a:\n  b: 1\n  c: x\n"


def test_file_then_overrides_on_top(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("baton:\n  mass: 1.2\n  mu: 0.4\n")
    s = load_scenario(path, overrides=["baton.mu=0.3"])
    assert (s.baton.mass, s.baton.mu) == (1.2, 0.3)


@pytest.mark.parametrize(
    ("item", "key"),
    [
        ("bogus=1", "bogus"),
        ("controller.mpc.bogus=1", "controller.mpc.bogus"),
        ("taker.nope: 2", "taker.nope"),
        ("plant_config.foo=1", "foo"),
    ],
)
def test_unknown_keys_raise_naming_the_key(item, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        load_scenario(overrides=[item])


def test_a_file_loaded_again_is_a_new_scenario_and_its_edits_are_read(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("baton:\n  mass: 1.2\n")
    first = load_scenario(path)
    first.baton.mass = 5.0  # the caller's object: a later load must not see this
    first.plant_config.time_step = 0.5
    again = load_scenario(path)
    assert (again.baton.mass, again.plant_config.time_step) == (1.2, 1e-3)
    assert again is not first and again.baton is not first.baton
    assert yaml_dump_typed(again) == yaml_dump_typed(load_scenario(overrides=["baton.mass=1.2"]))
    path.write_text("baton:\n  mass: 1.4\n")  # an edited file is read anew
    assert load_scenario(path).baton.mass == 1.4


def test_overrides_as_data_are_what_their_yaml_loads_to():
    items = ["baton.mass=1.8", "taker: {abort_time: null}", "controller.mpc.contacts=[1, 2.5e-3]", "a.b=x y"]
    assert overrides_to_data(items) == yaml.safe_load(overrides_to_yaml(items))
    assert overrides_to_data(items)["controller"] == {"mpc": {"contacts": [1, 0.0025]}}


def test_unknown_key_in_a_file_names_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("baton_mas: 1.8\n")
    with pytest.raises(ValueError, match=r"bad\.yaml.*baton_mas"):
        load_scenario(path)


@pytest.mark.parametrize("item", ["baton.mass=heavy", "=3", "justtext"])
def test_bad_values_and_items_raise(item):
    with pytest.raises(ValueError):
        load_scenario(overrides=[item])


def test_missing_file_raises_naming_it(tmp_path):
    with pytest.raises(ValueError, match="missing"):
        load_scenario(tmp_path / "missing.yaml")


def test_dumped_scenario_loads_back_to_the_same_values(tmp_path):
    s = load_scenario(
        overrides=[
            "baton.mass=1.8",
            "controller.knows_mu=false",
            "controller.mpc.mu=0.4",
            "taker.abort_time=0.2",
        ]
    )
    again = load_scenario(dump_scenario(s, tmp_path / "scenario.yaml"))
    assert yaml_dump_typed(again) == yaml_dump_typed(s)
    assert again.baton.mass == 1.8 and again.taker.abort_time == 0.2


@settings(max_examples=60, deadline=None)
@given(mass=st.floats(0.05, 5.0), mu=st.floats(0.1, 1.5), abort=st.one_of(st.none(), st.floats(0.0, 2.0)))
def test_any_set_values_land_in_their_fields(mass, mu, abort):
    items = [
        f"baton.mass={mass!r}",
        "controller.knows_mu=false",
        f"controller.mpc.mu={mu!r}",
        f"taker.abort_time={'null' if abort is None else repr(abort)}",
    ]
    s = load_scenario(overrides=items)
    assert (s.baton.mass, s.controller.mpc.mu, s.taker.abort_time) == (mass, mu, abort)


@pytest.mark.parametrize(
    "phases, expected",
    [
        ([1, 2, 3, 6, 6, 6], "kept"),  # the abort completed (it let go)
        ([1, 2, 3, 6, 6, 7, 2, 3, 4, 8], "kept"),  # it let go and came back (no return_after here: by hand)
        ([1, 2, 3, 6, 6, 3, 4, 8], "transferred"),  # it held on: nobody took the load back
    ],
)
def test_an_aborting_taker_who_held_on_is_expected_to_end_with_the_baton(phases, expected):
    scenario = load_scenario(overrides=["taker.abort_time=0.3"])
    assert expected_outcome(scenario) == "kept"
    assert expected_outcome(scenario, {"taker_phase": np.array(phases, float)}) == expected
    assert expected_outcome(scenario, {}) == "kept"  # no phase log: the scenario's rule


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("sensor_bias=0.3", "sensor_bias moved to sensor.bias"),
        ("baton_mass: 1.8", "baton_mass moved to baton.mass"),
        ("mu=0.4", "mu moved to baton.mu"),
        ("seed=3", "seed moved to random_seed"),
        ("duration=4", "duration moved to simulation_duration"),
        ("human_taker.stiffness=900", "human_taker.stiffness moved to taker.human.stiffness"),
        ("taker.contact_time=1.2", "taker.contact_time moved to taker.scripted.contact_time"),
        ("taker_kp=1500", "taker_kp moved to taker.scripted.stiffness"),
        ("controller=direct", "controller moved to controller.grip_controller"),
        ("controller_knows_mu=false", "controller_knows_mu moved to controller.knows_mu"),
        ("finger_open_force=3", "finger_open_force moved to controller.fingers.open_force"),
        ("mpc.horizon=70", "mpc moved to controller.mpc"),
        ("replay=false", "replay moved to output.replay"),
    ],
)
def test_an_old_flat_key_fails_with_one_line_naming_where_it_moved(item, message):
    """The flat keys of before the scenario came in parts are refused, never silently aliased: one line,
    the item and where the field is now."""
    with pytest.raises(ValueError) as error:
        load_scenario(overrides=[item])
    assert str(error.value) == f"--set {item!r}: {message}"


def test_an_old_flat_key_in_a_file_names_the_file_and_its_line(tmp_path):
    path = tmp_path / "old.yaml"
    path.write_text("# an old file\nbaton:\n  mass: 1.2\nsensor_bias: 0.8\n")
    with pytest.raises(ValueError) as error:
        load_scenario(path)
    assert str(error.value) == f"scenario {path}, line 4: sensor_bias moved to sensor.bias"
    assert "\n" not in str(error.value)


def test_the_parts_hold_what_the_flat_keys_held():
    """Every old flat key names a field of the scenario in parts (the moved message points somewhere real),
    and the old names are gone from the scenario's top level."""
    from gripmpc.config_yaml import MOVED_FIELDS

    top = {f.name for f in dc.fields(HandoverScenario)}
    for old, new in MOVED_FIELDS.items():
        node = HandoverScenario()
        for part in new.split("."):
            assert hasattr(node, part), (old, new)
            node = getattr(node, part)
        assert old not in top or old == new.split(".")[0], old
