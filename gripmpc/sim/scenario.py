"""HandoverScenario: everything one simulated handover needs, loadable from YAML (``yaml_load_typed``).

Examples:
    scenario = load_scenario()                                           # the built-in defaults
    scenario = load_scenario("heavy_baton.yaml")                         # a file (unknown keys fail)
    scenario = load_scenario(overrides=["baton_mass=1.8", "mpc.mu=0.4"])  # ``--set`` items on top

Shipped scenario files live in ``gripmpc/sim/scenarios/`` (:func:`scenario_path` finds them by name).
"""

import dataclasses as dc
import functools
import math
import types
import typing
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig

from gripmpc.config_fields import did_you_mean
from gripmpc.control import GripMPCConfig
from gripmpc.data.handover import RATE_HZ
from gripmpc.outcome import OUTCOMES
from gripmpc.sim.human_taker import HumanTakerConfig, held_on_after_abort, validate_human_taker
from gripmpc.sim.taker import TakerConfig, validate_taker
from gripmpc.systems.controller import LetGoConfig
from gripmpc.systems.policies import FORECASTING_POLICIES, POLICIES, ReleasePolicyConfig
from gripmpc.systems.predictor import PredictorConfig
from gripmpc.systems.release import ReleaseTriggerConfig

SCENARIOS = Path(__file__).parent / "scenarios"
"""Folder of the shipped scenario files (default.yaml, heavy_baton.yaml, taker_abort.yaml, ...)."""


TAKER_MODELS = ("human", "scripted")
"""``taker_model`` values: a human taker that reacts to what it feels, or the omniscient script."""

CONTROLLERS = ("mpc", "direct")
"""``controller`` values: the grip MPC tracks the reference (no-slip floor), or the reference goes straight
to the actuator (an ablation: what the MPC adds)."""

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
class HandoverScenario:
    """One simulated robot-to-human handover; see :func:`load_scenario`.

    The true plant uses ``baton_mass`` and ``mu``; the controller believes ``mpc.mu`` unless
    ``controller_knows_mu`` (the default), in which case it is given the true ``mu``. ``hold_grip`` is the
    giver's grip before release: it replaces ``predictor.hold_grip`` and ``policy.hold_grip`` and sets the
    actuator's and controller's initial grip.

    The taker is ``taker_model``: ``human`` (the default; :class:`HumanTakerConfig` ``human_taker``, which
    feels the baton only through its fingers) or ``scripted`` (:class:`TakerConfig` ``taker``, told the
    baton's weight). ``taker_abort_time`` applies to both. The giver's grip reference comes from
    ``release_policy`` (``lstm``: the learned forecast, :class:`PredictorConfig` ``predictor``; ``threshold``,
    ``loadshare``, ``ramp``, ``hold``: :class:`ReleasePolicyConfig` ``policy``), tracked by ``controller``
    (``mpc`` or ``direct``).
    """

    seed: int = 0  # seed of the sensor's noise and dropout streams
    duration: float = 3.0  # simulated time [s]

    baton_mass: float = 0.8  # [kg] (the study's baton; its heavy setting is 1.8 kg)
    baton_radius: float = 0.02  # [m]
    baton_length: float = 0.30  # [m]
    baton_grip_offset: float = 0.07  # height [m] of the giver's grasp centre above the baton's centre
    mu: float = 0.5  # Coulomb friction coefficient of every contact in the plant (static = dynamic)

    taker_model: str = "human"  # "human" (reacts to what it feels) or "scripted" (knows the baton's weight)
    taker_abort_time: float | None = None  # [s] after the taker's contact at which it lets go; null = never
    human_taker: HumanTakerConfig = dc.field(default_factory=HumanTakerConfig)  # the human taker's style
    taker: TakerConfig = dc.field(default_factory=TakerConfig)  # the scripted taker (times in sim time [s])
    taker_kp: float = 2000.0  # stiffness [N/m] of the scripted taker carriage's PD
    taker_kd: float = 100.0  # damping [N s/m] of the scripted taker carriage's PD
    # What the run must end in for its exit status to be 0 (one of gripmpc.outcome.OUTCOMES); null = derived:
    # "kept" when the taker aborts and does not come back, else "transferred".
    expected_outcome: str | None = None

    sensor_noise_std: float = (
        0.05  # wrist F/T white noise [N] per force entry (torques x sensor_torque_scale)
    )
    sensor_bias: float = 0.0  # wrist F/T constant offset [N] per force entry (torques x sensor_torque_scale)
    sensor_drift_rate: float = 0.0  # [N/s] the offset drifts at this rate from sensor_bias (torques x scale)
    sensor_quantization: float = 0.0  # wrist F/T resolution [N]; 0 = none
    sensor_dropout_probability: float = 0.0  # chance that a wrist sample is dropped (NaN)
    sensor_torque_scale: float = 0.05  # [m]: torque noise/bias/quantum = this x the force figures

    hold_grip: float = 20.0  # the giver's grip [N] per finger before release
    controller_knows_mu: bool = True  # the controller's MPC uses the true mu (else mpc.mu)
    finger_open_delay: float = 0.05  # [s] of command below GRIP_THRESHOLD after which the giver opens
    finger_regrip_threshold: float = 2.0  # command [N] at or above which the giver's fingers close again
    finger_open_force: float = 2.0  # force [N] per finger that opens the giver's fingers

    release_policy: str = "lstm"  # the grip reference: one of policies.POLICIES ("lstm", "lstm_frozen", ...)
    policy: ReleasePolicyConfig = dc.field(default_factory=ReleasePolicyConfig)  # the hand-written policies
    predictor: PredictorConfig = dc.field(default_factory=PredictorConfig)  # the LSTM reference
    controller: str = "mpc"  # "mpc" (tracks the reference above the no-slip floor) or "direct" (ablation)
    # The grip MPC (dt 1/120 s, horizon 70). The parallel jaw's QP is solved exactly by DAQP (the control
    # layer's default, OSQP, is the one for general contact layouts): 3.5x faster at the median and 14x at the
    # p99 of the binding-rate loop, whose active set changes (benchmarks/bench_mpc.py): what the robot needs.
    mpc: GripMPCConfig = dc.field(default_factory=lambda: GripMPCConfig(solver="daqp"))
    let_go: LetGoConfig = dc.field(default_factory=LetGoConfig)  # when the MPC giver stops holding on
    # [s] the MPC giver's no-slip floor of a rising load anticipates its rise over this long: the loop's
    # latency from a load to the grip that holds it (the wrist sensor's mean over its 8.3 ms period, the
    # tick, the actuator's lag: about three ticks); 0 = the floor of the load as sensed. In [0, 0.1].
    load_lead: float = 0.025
    trigger: ReleaseTriggerConfig = dc.field(default_factory=ReleaseTriggerConfig)  # release detection

    replay: bool = True  # record a Meshcat replay (replay.html); starts a local Meshcat server
    replay_period: float = 1.0 / 30.0  # [s] between recorded Meshcat frames
    log_period: float = 1.0 / 120.0  # [s] between logged samples (metrics, plots)

    plant_config: MultibodyPlantConfig = dc.field(default_factory=_plant_config)
    simulator_config: SimulatorConfig = dc.field(default_factory=SimulatorConfig)


def _resolve_field_types(schema, seen: set | None = None) -> None:
    """Give every (nested) dataclass field of ``schema`` its resolved type instead of a string annotation.

    pydrake's ``yaml_load_typed`` reads ``dataclasses.fields(...)[i].type``; in modules with
    ``from __future__ import annotations`` (GripMPCConfig, PredictorConfig, ...) that is a string such as
    ``'float'``, which makes yaml_load_typed fail on nested configs. Resolving the strings with
    ``typing.get_type_hints`` once is idempotent and changes nothing else.
    """
    seen = set() if seen is None else seen
    if not dc.is_dataclass(schema) or schema in seen:
        return
    seen.add(schema)
    hints = typing.get_type_hints(schema)
    for f in dc.fields(schema):
        if isinstance(f.type, str):
            f.type = hints[f.name]
        for arg in (f.type, *typing.get_args(f.type)):
            for inner in (arg, *typing.get_args(arg)):
                if isinstance(inner, type) and dc.is_dataclass(inner):
                    _resolve_field_types(inner, seen)


def _choice(name: str, value, choices) -> None:
    if value not in choices:
        raise ValueError(f"scenario.{name}: expected one of {tuple(choices)}, got {value!r}")


def validate_scenario(scenario: HandoverScenario) -> None:
    """Check the scenario's own fields and the taker's (the systems check the rest when they are built).

    Also that the grip controller ticks at the release policy's period and over its reference horizon
    (``mpc.dt``, ``mpc.horizon``; for the ``lstm`` policy this loads the forecaster checkpoint once).

    Raises:
        ValueError: naming the field (``scenario.<field>``, ``human_taker.<field>``, ``taker.<field>``); for a
            timing mismatch, both fields.
    """
    s = scenario
    for name in ("duration", "baton_mass", "mu", "log_period", "replay_period", "hold_grip"):
        value = getattr(s, name)
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"scenario.{name}: expected a finite value > 0, got {value}")
    if not (0.0 <= s.baton_grip_offset < s.baton_length / 2):
        raise ValueError(
            f"scenario.baton_grip_offset: expected 0 <= offset < baton_length/2, got {s.baton_grip_offset}"
        )
    if not (isinstance(s.load_lead, int | float) and math.isfinite(s.load_lead) and 0 <= s.load_lead <= 0.1):
        raise ValueError(f"scenario.load_lead: expected a finite time in [0, 0.1] [s], got {s.load_lead!r}")
    _choice("taker_model", s.taker_model, TAKER_MODELS)
    _choice("release_policy", s.release_policy, POLICIES)
    _choice("controller", s.controller, CONTROLLERS)
    if s.expected_outcome is not None:
        _choice("expected_outcome", s.expected_outcome, OUTCOMES)
    if s.taker_model == "human":
        validate_human_taker(s.human_taker, s.taker_abort_time)
    else:
        validate_taker(s.taker, s.taker_abort_time)
    _check_reference_timing(s)


@functools.cache
def _forecast_horizon(checkpoint: str | None) -> int:
    """Forecast horizon [samples] of a forecaster checkpoint (None = the shipped one); loaded once."""
    from gripmpc.models.forecaster import load_forecaster

    return int(load_forecaster(checkpoint).horizon)


def _check_reference_timing(s: HandoverScenario) -> None:
    """The grip controller (``mpc``) must tick at the release policy's period and over its horizon: the
    reference it tracks is one sample per tick."""
    if not math.isclose(s.mpc.dt, 1.0 / RATE_HZ, rel_tol=1e-9):
        raise ValueError(
            f"scenario.mpc.dt = {s.mpc.dt!r} s does not match the release policy's period 1/{RATE_HZ:g} s "
            f"(scenario.release_policy = {s.release_policy!r} updates its reference at {RATE_HZ:g} Hz): "
            f"set mpc.dt to {1.0 / RATE_HZ!r}"
        )
    if s.release_policy in FORECASTING_POLICIES:
        source = "the forecast horizon of scenario.predictor.checkpoint"
        source += f" ({s.predictor.checkpoint})" if s.predictor.checkpoint else " (the shipped forecaster)"
        horizon = _forecast_horizon(s.predictor.checkpoint)
    else:
        source, horizon = "scenario.policy.horizon", s.policy.horizon
    if s.mpc.horizon != horizon:
        raise ValueError(
            f"scenario.mpc.horizon = {s.mpc.horizon!r} does not match {source} = {horizon!r}: the controller "
            f"tracks the release policy's reference, one sample per tick"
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
    if scenario.taker_abort_time is None:
        return "transferred"
    if signals is not None and "taker_phase" in signals and held_on_after_abort(signals["taker_phase"]):
        return "transferred"
    comes_back = scenario.taker_model == "human" and scenario.human_taker.return_after is not None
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


def _fields(schema) -> dict | None:
    """Field name -> type of a config class (a dataclass or a pydrake config's ``__fields__``), else None."""
    if dc.is_dataclass(schema) and isinstance(schema, type):
        return typing.get_type_hints(schema)
    fields = getattr(schema, "__fields__", None) if isinstance(schema, type) else None
    return None if fields is None else {f.name: f.type for f in fields}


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
    """("mpc", "contacts", 0, "mu") -> "mpc.contacts[0].mu"."""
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
    (``scenario.mu``), what was expected and what was given.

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


def _suggest_field(path: tuple, key, fields: dict) -> str:
    """``"; did you mean baton_mass?"`` for an unknown ``key`` among a group's ``fields``; for an unknown
    top-level key that names a field of a nested group, that field (``human_taker.grip_strength``)."""
    prefix = _dotted(path) + "." if path else ""
    close = did_you_mean(key, fields, prefix)
    if close:
        return close
    nested = [
        f"{prefix}{name}.{key}"
        for name, hint in fields.items()
        for inner in (hint, *typing.get_args(hint))
        if key in (_fields(inner) or {})
    ]
    return (
        f"; did you mean {' or '.join(sorted(set(nested)))}?" if nested else ""
    )  # a leaf of two groups: both


def _set_paths(data, path: tuple = ()) -> set:
    """Dotted paths (``"mpc.mu"``) of the leaves a parsed, checked YAML mapping sets."""
    if not isinstance(data, dict):
        return {_dotted(path)}
    return set().union(*(_set_paths(value, (*path, key)) for key, value in data.items()))


def overrides_to_yaml(overrides: list[str]) -> str:
    """Turn ``--set`` items into one YAML document.

    Each item is ``key=value`` (dotted keys nest: ``mpc.mu=0.4`` -> ``mpc: {mu: 0.4}``) or a YAML mapping
    such as ``"baton_mass: 1.8"``. Values are parsed as YAML (``null``, numbers, lists, strings).

    Raises:
        ValueError: naming the item that is neither form or whose value is not valid YAML.
    """
    merged: dict = {}
    for item in overrides:
        key, sep, text = item.partition("=")
        try:
            if sep and ":" not in key and "{" not in key:
                value = yaml.safe_load(text) if text.strip() else None
                parsed = {key.strip(): value}
            else:
                parsed = yaml.safe_load(item)
        except yaml.YAMLError as e:
            raise ValueError(f"--set {item!r}: not valid YAML: {e}") from e
        if not isinstance(parsed, dict) or not parsed:
            raise ValueError(f"--set {item!r}: expected key=value or 'key: value'")
        for dotted, value in parsed.items():
            parts = str(dotted).split(".")
            if not all(parts):
                raise ValueError(f"--set {item!r}: empty key in {dotted!r}")
            node = merged
            for part in parts[:-1]:
                node = node.setdefault(part, {})
                if not isinstance(node, dict):
                    raise ValueError(f"--set {item!r}: {part!r} is set both as a value and as a group")
            node[parts[-1]] = value
    return yaml.safe_dump(merged, default_flow_style=False, sort_keys=False)


DUPLICATED_FIELDS = {
    "predictor.hold_grip": "hold_grip",
    "policy.hold_grip": "hold_grip",
    "mpc.mu": "mu",
}
"""Nested fields a run takes from a top-level one instead: nested path -> the top-level field that replaces it
(``mpc.mu`` only while ``controller_knows_mu``). :func:`load_scenario` refuses a file or ``--set`` that gives
one a value other than the field that replaces it, and sets them equal; :func:`dump_scenario` leaves them out.
"""


def _replaced(scenario: HandoverScenario) -> dict:
    """The :data:`DUPLICATED_FIELDS` this scenario's run does not read: nested path -> the value it uses."""
    replaced = {path: getattr(scenario, top) for path, top in DUPLICATED_FIELDS.items()}
    if not scenario.controller_knows_mu:
        del replaced["mpc.mu"]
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
        group, name = path.split(".")
        value = getattr(getattr(scenario, group), name)
        if path in given and value != used:
            top = DUPLICATED_FIELDS[path]
            why = " while scenario.controller_knows_mu is true" if top == "mu" else ""
            hint = ", or controller_knows_mu=false for a controller that believes another mu" if why else ""
            raise ValueError(
                f"{given[path]}: scenario.{path} = {value!r} is not used{why}: the run uses scenario.{top} = "
                f"{used!r}; set {top} instead{hint}"
            )
    nested = {}
    for path, used in replaced.items():
        group, name = path.split(".")
        nested.setdefault(group, {})[name] = used
    return dc.replace(
        scenario, **{group: dc.replace(getattr(scenario, group), **kw) for group, kw in nested.items()}
    )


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
    _resolve_field_types(HandoverScenario)
    scenario = HandoverScenario()
    given: dict = {}  # dotted path -> the source that set it last
    if filename is not None:
        path = resolve_scenario_file(filename)
        where = f"scenario {path}"
        try:
            text = path.read_text()
            data = yaml.safe_load(text)
            lines = _key_lines(yaml.compose(text)) if data is not None else {}
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
            raise ValueError(f"{where}: {e}") from e
        if data is None:
            raise ValueError(f"{where}: the file is empty: expected scenario fields, e.g. 'baton_mass: 1.8'")
        if not isinstance(data, dict):
            raise ValueError(
                f"{where}: expected a mapping of scenario fields ('key: value' lines), got {data!r}"
            )
        _check_value(data, HandoverScenario, (), where, lines)
        given.update(dict.fromkeys(_set_paths(data), where))
        try:
            scenario = yaml_load_typed(schema=HandoverScenario, data=text, defaults=scenario)
        except (KeyError, RuntimeError, TypeError, ValueError, yaml.YAMLError) as e:
            raise ValueError(f"{where}: {e}") from e
    if overrides:
        for item in overrides:
            data = yaml.safe_load(overrides_to_yaml([item]))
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
    are left out, so the file holds exactly what ran and a changed top-level field (``--set mu=0.8``) cannot
    conflict with a stale copy.
    """
    _resolve_field_types(HandoverScenario)
    root = yaml.compose(yaml_dump_typed(scenario))  # nodes, so any YAML tags pass through untouched
    for dotted in _replaced(scenario):
        group, name = dotted.split(".")
        for key, value in root.value:
            if key.value == group:
                value.value = [(k, v) for k, v in value.value if k.value != name]
    left_out = ", ".join(f"{p} (= {DUPLICATED_FIELDS[p]})" for p in _replaced(scenario))
    header = f"# The scenario as run. Left out, as the run used the field after '=': {left_out}\n"
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + yaml.serialize(root))
    return path
