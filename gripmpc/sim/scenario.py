"""HandoverScenario: everything one simulated handover needs, loadable from YAML (``yaml_load_typed``).

A scenario comes in parts, each a config (as Drake's ``hardware_sim`` and ``manipulation`` scenarios):
``random_seed``, ``simulation_duration``, ``baton`` (the object and its friction), ``sensor`` (the wrist
F/T sensor's faults), ``taker`` (which taker and each taker's style), ``controller`` (everything the robot's
controller runs: :class:`gripmpc.systems.builders.ControllerConfig`), ``expected_outcome``, ``output``
(replay and logging), ``plant_config`` and ``simulator_config``.

Examples:
    scenario = load_scenario()                                           # the built-in defaults
    scenario = load_scenario("heavy_baton.yaml")                         # a file (unknown keys fail)
    scenario = load_scenario(overrides=["baton.mass=1.8", "controller.mpc.mu=0.4"])  # ``--set`` items on top

Shipped scenario files live in ``gripmpc/sim/scenarios/`` (:func:`scenario_path` finds them by name).
"""

import copy
import dataclasses as dc
import difflib
import functools
import types
import typing
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.multibody.plant import ApplyMultibodyPlantConfig, MultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from gripmpc.config_fields import did_you_mean
from gripmpc.config_yaml import (
    MOVED_FIELDS,
    moved_field,
    overrides_to_data,
    overrides_to_yaml,
    resolve_field_types,
    safe_load_unique,
)
from gripmpc.data.handover import RATE_HZ
from gripmpc.outcome import OUTCOMES
from gripmpc.sim.human_taker import HumanTakerConfig, held_on_after_abort, validate_human_taker
from gripmpc.sim.scene import GIVER_FINGER_TRAVEL, baton_radius_range
from gripmpc.sim.sensors import check_sensor_faults
from gripmpc.sim.taker import TakerConfig, validate_taker
from gripmpc.systems.builders import ControllerConfig, validate_controller

SCENARIOS = Path(__file__).parent / "scenarios"
"""Folder of the shipped scenario files (default.yaml, heavy_baton.yaml, taker_abort.yaml, ...)."""


TAKER_MODELS = ("human", "scripted")
"""``taker.model`` values: a human taker that reacts to what it feels, or the omniscient script."""

PLANT_TIME_STEP = 1e-3
"""Default plant step [s]. ``benchmarks/bench_fidelity.py`` runs every shipped scenario and 20 drawn ones at
two steps: at 1 ms every outcome is the same as at 0.5 ms (32 of 32); at 1/480 s three drawn runs end
differently from 1 ms, and at 1/120 s the touch and the transfer come out too coarse (release times
~70 ms off)."""


def _plant_config() -> MultibodyPlantConfig:
    # Point contact + SAP with sphere-grid pads holds by friction (a box pad's one contact point rocks). The
    # SAP near-rigid regime is off (threshold 0): with it on (Drake's default 1.0) SAP softens these stiff pad
    # contacts and a held baton creeps at a rate that grows with the step (1.8 kg at 1.5x the no-slip grip:
    # 0.07 mm/s at 1 ms, 0.28 mm/s at 1/240 s). With it off, a 1.8 kg baton held for 1 s at 1/120 s settles
    # by 0.09 mm and stays (0.06 mm at 1 ms) at 0.95x, 1.05x, 1.5x and 3x the no-slip grip (the pads' tilted
    # normals add 6.7 % friction) and falls at 0.9x, as at 1 ms: the friction threshold does not move with the
    # step. The plant alone then simulates 3 s in about 0.13 s here (1.03 s at 1 ms); tests/sim/
    # test_scene.py checks holding and dropping at both steps.
    return MultibodyPlantConfig(
        time_step=PLANT_TIME_STEP,
        discrete_contact_approximation="sap",
        contact_model="point",
        sap_near_rigid_threshold=0.0,
    )


@dc.dataclass
class BatonConfig:
    """The handed object: a cylinder, and the friction of every contact in the plant."""

    mass: float = 0.8  # [kg] (the study's baton; its heavy setting is 1.8 kg)
    radius: float = 0.02  # [m]
    length: float = 0.30  # [m]
    grip_offset: float = 0.07  # height [m] of the giver's grasp centre above the baton's centre
    mu: float = 0.5  # Coulomb friction coefficient of every contact in the plant (static = dynamic)


@dc.dataclass
class WristSensorConfig:
    """The simulated wrist force/torque sensor's faults
    (:class:`gripmpc.sim.sensors.WristForceTorqueSensor`)."""

    noise_std: float = 0.05  # wrist F/T white noise [N] per force entry (torques x torque_scale)
    bias: float = 0.0  # wrist F/T constant offset [N] per force entry (torques x torque_scale)
    drift_rate: float = 0.0  # [N/s] the offset drifts at this rate from bias (torques x torque_scale)
    quantization: float = 0.0  # wrist F/T resolution [N]; 0 = none
    dropout_probability: float = 0.0  # chance that a wrist sample is dropped (NaN)
    torque_scale: float = 0.05  # [m]: torque noise/bias/quantum = this x the force figures


@dc.dataclass
class TakerModelConfig:
    """Which taker runs (``model``), and each taker's settings."""

    model: str = "human"  # "human" (reacts to what it feels) or "scripted" (knows the baton's weight)
    abort_time: float | None = None  # [s] after the taker's contact at which it lets go; null = never
    human: HumanTakerConfig = dc.field(default_factory=HumanTakerConfig)  # the human taker's style
    scripted: TakerConfig = dc.field(
        default_factory=TakerConfig
    )  # the scripted taker (times in sim time [s])


@dc.dataclass
class OutputConfig:
    """What a run records besides its verdict."""

    replay: bool = True  # record a Meshcat replay (replay.html); starts a local Meshcat server
    replay_period: float = 1.0 / 30.0  # [s] between recorded Meshcat frames
    log_period: float = 1.0 / 120.0  # [s] between logged samples (metrics, plots)


@dc.dataclass
class HandoverScenario:
    """One simulated robot-to-human handover; see :func:`load_scenario`.

    The true plant uses ``baton`` (its mass and ``baton.mu``); the controller believes
    ``controller.mpc.mu`` unless ``controller.knows_mu`` (the default), in which case it is given the true
    ``baton.mu``. ``controller.hold_grip`` is the giver's grip before release: it replaces
    ``controller.predictor.hold_grip`` and ``controller.policy.hold_grip``.

    The taker is ``taker.model``: ``human`` (the default; :class:`HumanTakerConfig` ``taker.human``, which
    feels the baton only through its fingers) or ``scripted`` (:class:`TakerConfig` ``taker.scripted``, told
    the baton's weight). ``taker.abort_time`` applies to both.
    """

    random_seed: int = 0  # seed of the sensor's noise and dropout streams
    simulation_duration: float = 3.0  # simulated time [s]
    baton: BatonConfig = dc.field(default_factory=BatonConfig)  # the handed object and the friction
    sensor: WristSensorConfig = dc.field(default_factory=WristSensorConfig)  # the wrist F/T sensor
    taker: TakerModelConfig = dc.field(default_factory=TakerModelConfig)  # who takes the baton, and how
    controller: ControllerConfig = dc.field(default_factory=ControllerConfig)  # the robot giver's controller
    # What the run must end in for its exit status to be 0 (one of gripmpc.outcome.OUTCOMES); null = derived:
    # "kept" when the taker aborts and does not come back, else "transferred".
    expected_outcome: str | None = None
    output: OutputConfig = dc.field(default_factory=OutputConfig)  # replay and logging
    plant_config: MultibodyPlantConfig = dc.field(default_factory=_plant_config)
    simulator_config: SimulatorConfig = dc.field(default_factory=SimulatorConfig)


def _choice(name: str, value, choices) -> None:
    if value not in choices:
        raise ValueError(f"scenario.{name}: expected one of {tuple(choices)}, got {value!r}")


def validate_scenario(scenario: HandoverScenario) -> None:
    """Check the scenario's own fields, the taker's and the controller's (the systems check the rest when
    they are built).

    Also that the grip controller ticks at the release policy's period and over its reference horizon
    (``controller.mpc.dt``, ``controller.mpc.horizon``; for the ``lstm`` policy this loads the forecaster
    checkpoint once); that the baton fits between the giver's fingers
    (:func:`gripmpc.sim.scene.baton_radius_range`); that the taker's abort falls inside the run; and the
    ``plant_config`` and ``simulator_config`` values Drake would otherwise abort the process on, or fail on
    deep inside the build.

    Raises:
        ValueError: naming the field (``scenario.<part>.<field>``, ``taker.human.<field>``,
            ``taker.<field>``); for a timing mismatch, both fields.
    """
    s = scenario
    if isinstance(s.random_seed, bool) or not isinstance(s.random_seed, int) or s.random_seed < 0:
        raise ValueError(f"scenario.random_seed: expected an integer >= 0, got {s.random_seed!r}")
    positive = {
        "simulation_duration": s.simulation_duration,
        "baton.mass": s.baton.mass,
        "baton.mu": s.baton.mu,
        "baton.radius": s.baton.radius,
        "baton.length": s.baton.length,
        "output.log_period": s.output.log_period,
        "output.replay_period": s.output.replay_period,
    }
    for name, value in positive.items():
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"scenario.{name}: expected a finite value > 0, got {value}")
    if not (0.0 <= s.baton.grip_offset < s.baton.length / 2):
        raise ValueError(
            f"scenario.baton.grip_offset: expected 0 <= offset < baton.length/2, got {s.baton.grip_offset}"
        )
    low, high = baton_radius_range()
    if not low <= s.baton.radius <= high:
        raise ValueError(
            f"scenario.baton.radius: expected a radius in [{low:.4g}, {high:.4g}] m, the giver's fingers' "
            f"travel (closed {GIVER_FINGER_TRAVEL[0]} m to open {GIVER_FINGER_TRAVEL[1]} m each), got "
            f"{s.baton.radius}"
        )
    check_sensor_faults(**dc.asdict(s.sensor), prefix="scenario.sensor.")
    _choice("taker.model", s.taker.model, TAKER_MODELS)
    if s.expected_outcome is not None:
        _choice("expected_outcome", s.expected_outcome, OUTCOMES)
    if s.taker.model == "human":
        validate_human_taker(s.taker.human, s.taker.abort_time)
    else:
        validate_taker(s.taker.scripted, s.taker.abort_time)
    if s.taker.abort_time is not None and s.taker.abort_time >= s.simulation_duration:
        raise ValueError(
            f"scenario.taker.abort_time = {s.taker.abort_time} s (after the taker's first contact) is not "
            f"before the end of the run (scenario.simulation_duration = {s.simulation_duration} s): the "
            "taker would never abort; set abort_time to null for a taker that does not"
        )
    validate_controller(s.controller, prefix="scenario.controller")
    _validate_plant_config(s.plant_config)
    _validate_simulator_config(s.simulator_config, s.simulation_duration)


def _validate_plant_config(config: MultibodyPlantConfig) -> None:
    """The plant config's numbers that Drake checks by aborting the process (``time_step``,
    ``stiction_tolerance``, ``sap_near_rigid_threshold``), the step against the wrist sensor's period, then
    the whole config applied to a throwaway plant (names such as ``contact_model``)."""
    c = config
    period = 1.0 / RATE_HZ
    if not (np.isfinite(c.time_step) and 0 < c.time_step <= period):
        raise ValueError(
            f"scenario.plant_config.time_step: expected a step in (0, {period:.6g}] s (a discrete plant, no "
            f"coarser than the wrist sensor's {RATE_HZ:g} Hz period), got {c.time_step}"
        )
    for name, low, strict in (
        ("penetration_allowance", 0.0, True),
        ("stiction_tolerance", 0.0, True),
        ("sap_near_rigid_threshold", 0.0, False),
    ):
        value = getattr(c, name)
        if not (np.isfinite(value) and (value > low if strict else value >= low)):
            bound = f"> {low:g}" if strict else f">= {low:g}"
            raise ValueError(f"scenario.plant_config.{name}: expected a finite value {bound}, got {value}")
    try:
        ApplyMultibodyPlantConfig(c, MultibodyPlant(time_step=c.time_step))
    except RuntimeError as e:  # e.g. "Unknown contact_model: 'foo'"
        raise ValueError(f"scenario.plant_config: {e}") from None


def _validate_simulator_config(config: SimulatorConfig, duration: float) -> None:
    """The simulator config's values Drake fails on in the run (or aborts the process on: a start time at or
    after the run's end)."""
    c = config
    _choice("simulator_config.integration_scheme", c.integration_scheme, GetIntegrationSchemes())
    for name, value in (("max_step_size", c.max_step_size), ("accuracy", c.accuracy)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"scenario.simulator_config.{name}: expected a finite value > 0, got {value}")
    if not (np.isfinite(c.target_realtime_rate) and c.target_realtime_rate >= 0):
        raise ValueError(
            "scenario.simulator_config.target_realtime_rate: expected a finite value >= 0 (0 = as fast as "
            f"possible), got {c.target_realtime_rate}"
        )
    if not (np.isfinite(c.start_time) and 0 <= c.start_time < duration):
        raise ValueError(
            f"scenario.simulator_config.start_time: expected a time in [0, simulation_duration = {duration}) "
            f"s, got {c.start_time}"
        )


def expected_outcome(scenario: HandoverScenario, signals: dict | None = None) -> str:
    """What the scenario should end in: ``expected_outcome`` if set, else ``kept`` when the taker aborts and
    does not come back (a human taker with ``return_after`` comes back), else ``transferred``.

    With the run's ``signals``, a taker (human or scripted) who aborted but held on (its ``taker_phase`` went
    from aborting back to taking: nobody took the load back,
    :func:`gripmpc.sim.human_taker.held_on_after_abort`) took the baton: ``transferred``.
    """
    if scenario.expected_outcome is not None:
        return scenario.expected_outcome
    if scenario.taker.abort_time is None:
        return "transferred"
    if signals is not None and "taker_phase" in signals and held_on_after_abort(signals["taker_phase"]):
        return "transferred"
    comes_back = scenario.taker.model == "human" and scenario.taker.human.return_after is not None
    return "transferred" if comes_back else "kept"


def shipped_scenarios() -> list[str]:
    """The shipped scenarios' names, sorted."""
    return sorted(p.stem for p in SCENARIOS.glob("*.yaml"))


def scenario_path(name: str) -> Path:
    """Path of a shipped scenario file by name (``"heavy_baton"`` or ``"heavy_baton.yaml"``).

    Raises:
        ValueError: if no such file is shipped (the message suggests the nearest shipped names and lists
            them all).
    """
    stem = name[: -len(".yaml")] if name.endswith(".yaml") else name
    path = SCENARIOS / f"{stem}.yaml"
    if not path.is_file():
        shipped = shipped_scenarios()
        raise ValueError(
            f"scenario {name!r}: not a file and not a shipped scenario{did_you_mean(stem, shipped)} "
            f"(shipped: {', '.join(shipped)})"
        )
    return path


def resolve_scenario_file(filename: str | Path) -> Path:
    """The file ``filename`` names: itself if it exists, else a shipped scenario of that name (a bare name,
    ``heavy_baton`` or ``heavy_baton.yaml``).

    Raises:
        ValueError: ``no such file`` for a path that does not exist (a file name of one's own, ``mine.yaml``,
            or one in a folder), ``not a file and not a shipped scenario`` for a bare name that is neither;
            both list the shipped scenarios.
    """
    path = Path(filename)
    if path.exists():
        return path
    bare = path.parent == Path(".")
    stem = path.stem if path.suffix in (".yaml", ".yml") else path.name
    if bare and (SCENARIOS / f"{stem}.yaml").is_file():
        return SCENARIOS / f"{stem}.yaml"
    if bare and path.suffix not in (".yaml", ".yml"):
        return scenario_path(str(filename))  # raises: not a file and not a shipped name
    hint = did_you_mean(stem, shipped_scenarios()) if bare else ""
    raise ValueError(
        f"scenario {filename}: no such file{hint} (shipped scenarios: {', '.join(shipped_scenarios())})"
    )


@functools.cache
def _fields(schema) -> types.MappingProxyType | None:
    """Field name -> type of a config class (a dataclass or a pydrake config's ``__fields__``), else None.

    Read-only, and worked out once per class: a campaign checks some 40 ``--set`` items a run, each a walk
    through the scenario's classes, and ``typing.get_type_hints`` costs about 0.5 ms a class.
    """
    if dc.is_dataclass(schema) and isinstance(schema, type):
        return types.MappingProxyType(typing.get_type_hints(schema))
    fields = getattr(schema, "__fields__", None) if isinstance(schema, type) else None
    return None if fields is None else types.MappingProxyType({f.name: f.type for f in fields})


def _key_lines(node, path: tuple = ()) -> dict:
    """(key, ...) path -> line (1-based, as an editor counts) of each value in a composed YAML node tree."""
    lines = {path: node.start_mark.line + 1}
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            lines.update(_key_lines(value, (*path, key.value)))
    elif isinstance(node, yaml.SequenceNode):
        for i, value in enumerate(node.value):
            lines.update(_key_lines(value, (*path, i)))
    return lines


def _dotted(path: tuple) -> str:
    """("controller", "mpc", "contacts", 0, "mu") -> "controller.mpc.contacts[0].mu"."""
    return "".join(f"[{part}]" if isinstance(part, int) else f".{part}" for part in path).lstrip(".")


def _is_number_text(value: str, kind: type) -> bool:
    """True if pydrake's YAML loader reads ``value`` (a string, e.g. ``1e3``) as a ``kind`` (float or int)."""
    try:
        kind(value)
    except ValueError:
        return False
    return True


def _check_value(value, hint, path: tuple, where: str, lines: dict) -> None:
    """Raise ValueError if ``value`` (parsed YAML) does not fit the type ``hint`` of the field at ``path``.

    The message names the source (``where``: the file or the ``--set`` item), the line in a file, the field
    (``scenario.baton.mu``), what was expected and what was given.

    Args:
        value: the parsed YAML value.
        hint: the field's type: a config class (dataclass or pydrake config), ``X | None``, ``list[X]``,
            float, int, bool or str (other types are left to yaml_load_typed).
        path: keys (and list indices) from the scenario's top to the field; () = the scenario itself.
        where: the file or ``--set`` item the value came from, for the message.
        lines: path -> line of the value in the file ({} for ``--set``).
    """

    def fail(expected: str) -> typing.NoReturn:
        line = f", line {lines[path]}" if path in lines else ""
        raise ValueError(f"{where}{line}: scenario.{_dotted(path)}: expected {expected}, got {value!r}")

    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return
        variants = [arg for arg in args if arg is not type(None)]
        if len(variants) > 1:  # a choice of configs (picked by YAML tag): left to yaml_load_typed
            return
        hint = variants[0]  # X | None
        args = typing.get_args(hint)
    fields = _fields(hint)
    if fields is not None:
        if not isinstance(value, dict):
            fail("a group of fields ('key: value' lines under it)")
        for key, item in value.items():
            if key not in fields:
                line = f", line {lines[(*path, key)]}" if (*path, key) in lines else ""
                raise ValueError(
                    f"{where}{line}: unknown scenario field '{_dotted((*path, key))}'"
                    + _suggest_field(path, key, fields)
                )
            _check_value(item, fields[key], (*path, key), where, lines)
    elif typing.get_origin(hint) is list:
        if not isinstance(value, list):
            fail("a list")
        for i, item in enumerate(value):
            _check_value(item, args[0], (*path, i), where, lines)
    elif hint is bool:
        if not (isinstance(value, bool) or str(value).lower() in ("true", "false")):
            fail("true or false")
    elif hint is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if not (ok or (isinstance(value, str) and _is_number_text(value, float))):
            fail("a number")
    elif hint is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
        if not (ok or (isinstance(value, str) and _is_number_text(value, int))):
            fail("an integer")
    elif hint is str and not isinstance(value, str):
        fail("a string")


def _nested_paths(key, fields: dict, prefix: str, depth: int = 3) -> list[str]:
    """Dotted paths (under ``prefix``) of the fields named ``key`` in the groups of ``fields``, ``depth``
    groups deep at most."""
    found = []
    for name, hint in fields.items():
        for inner in (hint, *typing.get_args(hint)):
            sub = _fields(inner) if dc.is_dataclass(inner) else None
            if sub is None:
                continue
            if key in sub:
                found.append(f"{prefix}{name}.{key}")
            elif depth > 1:
                found += _nested_paths(key, sub, f"{prefix}{name}.", depth - 1)
    return found


def _suggest_field(path: tuple, key, fields: dict) -> str:
    """``"; did you mean baton.mass?"`` for an unknown ``key`` among a group's ``fields``; for an unknown
    key that names a field of a nested group, that field (``taker.human.grip_strength``)."""
    prefix = _dotted(path) + "." if path else ""
    if not path:  # a misspelt old flat key (baton_mas): the field it moved to
        near = difflib.get_close_matches(str(key), [*fields, *MOVED_FIELDS], n=1, cutoff=0.6)
        if near and near[0] in MOVED_FIELDS:
            return f"; did you mean {MOVED_FIELDS[near[0]]}?"
    close = did_you_mean(key, fields, prefix)
    if close:
        return close
    nested = _nested_paths(key, fields, prefix)
    return (
        f"; did you mean {' or '.join(sorted(set(nested)))}?" if nested else ""
    )  # a leaf of two groups: both


def _set_paths(data, path: tuple = ()) -> set:
    """Dotted paths (``"controller.mpc.mu"``) of the leaves a parsed, checked YAML mapping sets."""
    if not isinstance(data, dict):
        return {_dotted(path)}
    return set().union(*(_set_paths(value, (*path, key)) for key, value in data.items()))


DUPLICATED_FIELDS = {
    "controller.predictor.hold_grip": "controller.hold_grip",
    "controller.policy.hold_grip": "controller.hold_grip",
    "controller.mpc.mu": "baton.mu",
}
"""Nested fields a run takes from another field instead: dotted path -> the field that replaces it
(``controller.mpc.mu`` only while ``controller.knows_mu``). :func:`load_scenario` refuses a file or ``--set``
that gives one a value other than the field that replaces it, and sets them equal; :func:`dump_scenario`
leaves them out."""


def _get(obj, dotted: str):
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def _with(obj, dotted: str, value):
    """A copy of the dataclass ``obj`` with the field at ``dotted`` set to ``value`` (copies along the
    path)."""
    head, _, rest = dotted.partition(".")
    return dc.replace(obj, **{head: _with(getattr(obj, head), rest, value) if rest else value})


def _replaced(scenario: HandoverScenario) -> dict:
    """The :data:`DUPLICATED_FIELDS` this scenario's run does not read: nested path -> the value it uses."""
    replaced = {path: _get(scenario, top) for path, top in DUPLICATED_FIELDS.items()}
    if not scenario.controller.knows_mu:
        del replaced["controller.mpc.mu"]
    return replaced


def _resolve_duplicates(scenario: HandoverScenario, given: dict) -> HandoverScenario:
    """Check the duplicated fields set in the sources and give the unread ones the values the run uses.

    Args:
        scenario: the loaded scenario.
        given: dotted path -> the source (file or ``--set`` item) that set it last.

    Raises:
        ValueError: naming the source and both fields if a source set a duplicated field the run does not
            read to a value other than the one it uses.
    """
    replaced = _replaced(scenario)
    for path, used in replaced.items():
        value = _get(scenario, path)
        if path in given and value != used:
            top = DUPLICATED_FIELDS[path]
            why = " while scenario.controller.knows_mu is true" if top == "baton.mu" else ""
            hint = ", or controller.knows_mu=false for a controller that believes another mu" if why else ""
            raise ValueError(
                f"{given[path]}: scenario.{path} = {value!r} is not used{why}: the run uses scenario.{top} = "
                f"{used!r}; set {top} instead{hint}"
            )
    for path, used in replaced.items():
        scenario = _with(scenario, path, used)
    return scenario


_SCRIPTED_FIELDS = tuple(f.name for f in dc.fields(TakerConfig))


def _refuse_moved(data, where: str, lines: dict) -> None:
    """Raise ValueError with one line if ``data`` uses a flat key of before the scenario came in parts."""
    moved = moved_field(data, _SCRIPTED_FIELDS)
    if moved is not None:
        key = (moved.split(" ", 1)[0].split(".")[0],)
        line = f", line {lines[key]}" if key in lines else ""
        raise ValueError(f"{where}{line}: {moved}")


def _load_file(path: Path) -> tuple[HandoverScenario, frozenset]:
    """The scenario file ``path`` loaded on the defaults (a new object), and the dotted fields it sets.

    The file is read every time; what its text parses to is kept (:func:`_parse_file`), as a campaign loads
    the same base file for each of its runs.

    Raises:
        ValueError: as :func:`load_scenario` does, naming the file.
    """
    where = f"scenario {path}"
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{where}: {e}") from e
    scenario, paths = _parse_file(where, text)
    return copy.deepcopy(scenario), paths


@functools.lru_cache(maxsize=32)
def _parse_file(where: str, text: str) -> tuple[HandoverScenario, frozenset]:
    """A scenario file's ``text`` checked and loaded on the defaults, and the dotted fields it sets; kept
    per (``where``, ``text``): never hand the scenario out, only copies of it (:func:`_load_file`)."""
    try:
        data = safe_load_unique(text)
        lines = _key_lines(yaml.compose(text)) if data is not None else {}
    except yaml.YAMLError as e:
        raise ValueError(f"{where}: {e}") from e
    if data is None:
        raise ValueError(f"{where}: the file is empty: expected scenario fields, e.g. 'baton: {{mass: 1.8}}'")
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping of scenario fields ('key: value' lines), got {data!r}")
    _refuse_moved(data, where, lines)
    _check_value(data, HandoverScenario, (), where, lines)
    try:
        scenario = yaml_load_typed(schema=HandoverScenario, data=text, defaults=HandoverScenario())
    except (KeyError, RuntimeError, TypeError, ValueError, yaml.YAMLError) as e:
        raise ValueError(f"{where}: {e}") from e
    return scenario, frozenset(_set_paths(data))


def load_scenario(
    filename: str | Path | None = None, *, overrides: list[str] | None = None
) -> HandoverScenario:
    """Load a scenario: the defaults, then ``filename`` (YAML) on top, then the ``--set`` ``overrides``.

    Every value is checked against its field's type before it is loaded. The nested fields the run takes
    from a top-level one (:data:`DUPLICATED_FIELDS`) are given that value.

    Args:
        filename: a YAML file with any subset of :class:`HandoverScenario`'s fields (None: defaults only).
            A bare name without a folder that is not a file here is looked up among the shipped scenarios
            (``heavy_baton`` or ``heavy_baton.yaml``).
        overrides: ``--set`` items, ``key=value`` or ``"key: value"`` (see :func:`overrides_to_yaml`).

    Returns:
        The resolved scenario (not yet checked by :func:`validate_scenario`).

    Raises:
        ValueError: naming the file (and line) or the ``--set`` item, and the field, when the file does not
            exist (``no such file``; a bare name that is not shipped either: ``not a file and not a shipped
            scenario``, with the nearest names), cannot be read, is empty or not a mapping, a key is unknown
            (with the nearest field names), a value has the wrong type, or a duplicated field is set to a
            value the run would not use.
    """
    resolve_field_types(HandoverScenario)
    scenario = HandoverScenario()
    given: dict = {}  # dotted path -> the source that set it last
    if filename is not None:
        path = resolve_scenario_file(filename)
        scenario, paths = _load_file(path)
        given.update(dict.fromkeys(paths, f"scenario {path}"))
    if overrides:
        for item in overrides:
            data = overrides_to_data([item])
            _refuse_moved(data, f"--set {item!r}", {})
            _check_value(data, HandoverScenario, (), f"--set {item!r}", {})
            given.update(dict.fromkeys(_set_paths(data), f"--set {item!r}"))
        text = overrides_to_yaml(list(overrides))
        try:
            scenario = yaml_load_typed(schema=HandoverScenario, data=text, defaults=scenario)
        except (KeyError, RuntimeError, TypeError, ValueError, yaml.YAMLError) as e:
            raise ValueError(f"scenario --set {' '.join(overrides)}: {e}") from e
    return _resolve_duplicates(scenario, given)


def dump_scenario(scenario: HandoverScenario, path: str | Path) -> Path:
    """Write the scenario as YAML (``yaml_dump_typed``), loadable again by :func:`load_scenario` to a scenario
    that runs the same.

    The nested fields this run does not read (:data:`DUPLICATED_FIELDS`: it uses the top-level field instead)
    are left out, so the file holds exactly what ran and a changed top-level field (``--set baton.mu=0.8``)
    cannot conflict with a stale copy.
    """
    resolve_field_types(HandoverScenario)
    root = yaml.compose(yaml_dump_typed(scenario))  # nodes, so any YAML tags pass through untouched
    for dotted in _replaced(scenario):
        *groups, name = dotted.split(".")
        node = root
        for group in groups:
            node = next(v for k, v in node.value if k.value == group)
        node.value = [(k, v) for k, v in node.value if k.value != name]
    left_out = ", ".join(f"{p} (= {DUPLICATED_FIELDS[p]})" for p in _replaced(scenario))
    header = f"# The scenario as run. Left out, as the run used the field after '=': {left_out}\n"
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + yaml.serialize(root))
    return path
