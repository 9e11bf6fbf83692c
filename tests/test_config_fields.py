"""describe_fields reads each field's default, unit and documented range from the config's own source."""

import dataclasses as dc
import subprocess
import sys

import pytest

from gripmpc.config_fields import describe_fields, documented_range, documented_unit


@dc.dataclass
class _Inner:
    # Endpoint stiffness of the arm [N/m]; people 200-2000 (a block above the field).
    stiffness: float = 500.0
    share: float = 0.2  # [-] the giver lets go below this share


@dc.dataclass
class _Outer:
    duration: float = 3.0  # simulated time [s]
    # A group comment that names 1-2 of something [kg].
    grip: float = 20.0  # [N] per finger; 10-25
    note: str = "x"
    """An attribute docstring with its unit [m] and range 0.1 ... 0.3."""
    inner: _Inner = dc.field(default_factory=lambda: _Inner(stiffness=800.0))
    optional: float | None = None  # [s]; null = never


def test_fields_paths_types_defaults_units_and_ranges():
    fields = {f.path: f for f in describe_fields(_Outer)}
    assert list(fields) == ["duration", "grip", "note", "inner.stiffness", "inner.share", "optional"]
    assert (fields["duration"].type, fields["duration"].default, fields["duration"].unit) == (
        "float",
        3.0,
        "s",
    )
    assert fields["duration"].bounds is None and fields["duration"].range == ""
    # The field's own comment wins over the group comment above it (which says [kg] and 1-2).
    assert (fields["grip"].unit, fields["grip"].range, fields["grip"].bounds) == ("N", "10-25", (10.0, 25.0))
    assert "group comment" in fields["grip"].doc
    assert (fields["note"].unit, fields["note"].bounds) == ("m", (0.1, 0.3))
    # A nested default set by the parent is the parent's, not the nested class's own.
    assert fields["inner.stiffness"].default == 800.0
    assert (fields["inner.stiffness"].unit, fields["inner.stiffness"].bounds) == ("N/m", (200.0, 2000.0))
    assert fields["inner.share"].unit == "-"
    assert (fields["optional"].type, fields["optional"].default) == ("float | None", None)


@pytest.mark.parametrize(
    "doc, expected",
    [
        ("fast 0.3 ... slow 0.8 (handovers last ~0.5 s)", (0.3, 0.8)),
        ("within ~0.1 s (Johansson & Westling 1984); 0.02-0.1.", (0.02, 0.1)),
        ("spans -2.55 ... +1.00 N", (-2.55, 1.0)),
        ("a year 1984 and 90 % are no range", None),
        ("3-1 runs the wrong way", None),
    ],
)
def test_documented_range(doc, expected):
    assert documented_range(doc)[1] == expected


def test_documented_unit_skips_numbers_intervals_and_citations():
    assert documented_unit("In [0, 0.1] of it [s]") == "s"
    assert documented_unit("see [Castro et al., 2021]") == ""
    assert documented_unit("[N s/m] damping") == "N s/m"


def test_the_scenario_lists_every_leaf_field_with_its_true_default():
    from pydrake.multibody.plant import MultibodyPlantConfig

    from gripmpc.sim.scenario import HandoverScenario

    scenario = HandoverScenario()
    fields = {f.path: f for f in describe_fields(HandoverScenario)}
    for f in dc.fields(HandoverScenario):  # every top-level field is there, itself or through its children
        assert f.name in fields or any(path.startswith(f.name + ".") for path in fields), f.name
    assert fields["baton.mass"].default == scenario.baton.mass and fields["baton.mass"].unit == "kg"
    assert fields["taker.human.stiffness"].bounds == (200.0, 2000.0)
    # pydrake's config structs are walked too, with the scenario's own default (not Drake's).
    threshold = fields["plant_config.sap_near_rigid_threshold"].default
    assert threshold == scenario.plant_config.sap_near_rigid_threshold == 0.0
    assert MultibodyPlantConfig().sap_near_rigid_threshold == 1.0
    assert "time_step" in fields["plant_config.time_step"].doc


def test_describe_fields_rejects_a_plain_class():
    with pytest.raises(ValueError, match="neither a dataclass"):
        describe_fields(int)


def test_config_fields_loads_neither_drake_nor_torch():
    code = "import sys, gripmpc.config_fields; print([m for m in ('pydrake', 'torch') if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_documented_range_reads_low_high_whatever_the_wording():
    assert documented_range("fast 0.3 ... slow 0.8")[0] == "0.3-0.8"
    assert documented_range("spans -2.55 ... +1.00 N")[0] == "-2.55 to 1.00"
