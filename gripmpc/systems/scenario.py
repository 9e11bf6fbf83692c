"""HandoverScenario: everything one simulated handover needs, loadable from YAML (``yaml_load_typed``).

Examples:
    scenario = load_scenario()                                           # the built-in defaults
    scenario = load_scenario("heavy_baton.yaml")                         # a file (unknown keys fail)
    scenario = load_scenario(overrides=["baton_mass=1.8", "mpc.mu=0.4"])  # ``--set`` items on top

Shipped scenario files live in ``gripmpc/systems/scenarios/`` (:func:`scenario_path` finds them by name).
"""

import dataclasses as dc
import types
import typing
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig

from gripmpc.control import GripMPCConfig
from gripmpc.outcome import OUTCOMES
from gripmpc.systems.controller import LetGoConfig
from gripmpc.systems.human_taker import HumanTakerConfig, validate_human_taker
from gripmpc.systems.policies import POLICIES, ReleasePolicyConfig
from gripmpc.systems.predictor import PredictorConfig
from gripmpc.systems.release import ReleaseTriggerConfig
from gripmpc.systems.taker import TakerConfig, validate_taker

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
    # step. The plant alone then simulates 3 s in about 0.13 s here (1.03 s at 1 ms); tests/systems/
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

    release_policy: str = "lstm"  # the grip reference: "lstm", "threshold", "loadshare", "ramp" or "hold"
    policy: ReleasePolicyConfig = dc.field(default_factory=ReleasePolicyConfig)  # the hand-written policies
    predictor: PredictorConfig = dc.field(default_factory=PredictorConfig)  # the LSTM reference
    controller: str = "mpc"  # "mpc" (tracks the reference above the no-slip floor) or "direct" (ablation)
    mpc: GripMPCConfig = dc.field(default_factory=GripMPCConfig)  # the grip MPC (dt 1/120 s, horizon 70)
    let_go: LetGoConfig = dc.field(default_factory=LetGoConfig)  # when the MPC giver stops holding on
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

    Raises:
        ValueError: naming the field (``scenario.<field>``, ``human_taker.<field>``, ``taker.<field>``).
    """
    s = scenario
    for name in ("duration", "baton_mass", "log_period", "replay_period", "hold_grip"):
        value = getattr(s, name)
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"scenario.{name}: expected a finite value > 0, got {value}")
    if not (0.0 <= s.baton_grip_offset < s.baton_length / 2):
        raise ValueError(
            f"scenario.baton_grip_offset: expected 0 <= offset < baton_length/2, got {s.baton_grip_offset}"
        )
    _choice("taker_model", s.taker_model, TAKER_MODELS)
    _choice("release_policy", s.release_policy, POLICIES)
    _choice("controller", s.controller, CONTROLLERS)
    if s.expected_outcome is not None:
        _choice("expected_outcome", s.expected_outcome, OUTCOMES)
    if s.taker_model == "human":
        validate_human_taker(s.human_taker, s.taker_abort_time)
    else:
        validate_taker(s.taker, s.taker_abort_time)


def expected_outcome(scenario: HandoverScenario) -> str:
    """What the scenario should end in: ``expected_outcome`` if set, else ``kept`` when the taker aborts and
    does not come back (a human taker with ``return_after`` comes back), else ``transferred``."""
    if scenario.expected_outcome is not None:
        return scenario.expected_outcome
    if scenario.taker_abort_time is None:
        return "transferred"
    comes_back = scenario.taker_model == "human" and scenario.human_taker.return_after is not None
    return "transferred" if comes_back else "kept"


def scenario_path(name: str) -> Path:
    """Path of a shipped scenario file by name (``"heavy_baton"`` or ``"heavy_baton.yaml"``).

    Raises:
        ValueError: if no such file is shipped (the message lists the shipped names).
    """
    path = SCENARIOS / (name if name.endswith(".yaml") else f"{name}.yaml")
    if not path.is_file():
        shipped = sorted(p.stem for p in SCENARIOS.glob("*.yaml"))
        raise ValueError(f"scenario {name!r}: not shipped; shipped scenarios: {shipped}")
    return path


def _check_keys(data, schema, prefix: str, where: str) -> None:
    """Raise ValueError naming the first dotted key of ``data`` that the dataclass ``schema`` lacks, or a
    group of fields (a nested config) given a plain value.

    Drake's own configs (plant_config, simulator_config) are left to yaml_load_typed, which rejects unknown
    keys itself.

    Args:
        data: the parsed YAML mapping.
        schema: the dataclass it fills.
        prefix: dotted path of ``schema`` in the scenario ("" at the top).
        where: the file or ``--set`` the data came from, for the message.
    """
    if not dc.is_dataclass(schema):
        return
    if not isinstance(data, dict):
        what = f"'{prefix[:-1]}'" if prefix else "the scenario"
        raise ValueError(f"{where}: {what} is a group of fields: expected a mapping, got {data!r}")
    hints = typing.get_type_hints(schema)
    for key, value in data.items():
        if key not in hints:
            raise ValueError(f"{where}: unknown scenario field '{prefix}{key}'")
        hint = hints[key]
        optional = typing.get_origin(hint) in (typing.Union, types.UnionType)  # X | None
        inner = [t for t in (hint, *(typing.get_args(hint) if optional else ())) if dc.is_dataclass(t)]
        if inner:
            _check_keys(value, inner[0], f"{prefix}{key}.", where)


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


def load_scenario(
    filename: str | Path | None = None, *, overrides: list[str] | None = None
) -> HandoverScenario:
    """Load a scenario: the defaults, then ``filename`` (YAML) on top, then the ``--set`` ``overrides``.

    Args:
        filename: a YAML file with any subset of :class:`HandoverScenario`'s fields (None: defaults only).
            A bare name without a folder that is not a file here is looked up among the shipped scenarios.
        overrides: ``--set`` items, ``key=value`` or ``"key: value"`` (see :func:`overrides_to_yaml`).

    Returns:
        The resolved scenario.

    Raises:
        ValueError: naming the file or ``--set`` item and the key when a key is unknown, a value has the
            wrong type, or the file cannot be read.
    """
    _resolve_field_types(HandoverScenario)
    scenario = HandoverScenario()
    if filename is not None:
        path = Path(filename)
        if not path.exists() and path.parent == Path("."):
            path = scenario_path(str(filename))
        try:
            data = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as e:
            raise ValueError(f"scenario {path}: {e}") from e
        if data is not None:
            _check_keys(data, HandoverScenario, "", f"scenario {path}")
        try:
            scenario = yaml_load_typed(schema=HandoverScenario, filename=str(path), defaults=scenario)
        except (OSError, KeyError, RuntimeError, TypeError, ValueError, yaml.YAMLError) as e:
            raise ValueError(f"scenario {path}: {e}") from e
    if overrides:
        text = overrides_to_yaml(list(overrides))
        _check_keys(yaml.safe_load(text), HandoverScenario, "", f"--set {' '.join(overrides)}")
        try:
            scenario = yaml_load_typed(schema=HandoverScenario, data=text, defaults=scenario)
        except (KeyError, RuntimeError, TypeError, ValueError, yaml.YAMLError) as e:
            raise ValueError(f"scenario --set {' '.join(overrides)}: {e}") from e
    return scenario


def dump_scenario(scenario: HandoverScenario, path: str | Path) -> Path:
    """Write the resolved scenario as YAML (``yaml_dump_typed``), loadable again by :func:`load_scenario`."""
    _resolve_field_types(HandoverScenario)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml_dump_typed(scenario))
    return path
