"""Configs from YAML, shared by the simulation's scenario and the robot's controller (no Drake, no torch).

* :func:`overrides_to_yaml`: ``--set`` items (``key=value``, dotted keys nest) as one YAML document;
* :func:`resolve_field_types`: nested dataclass fields with their types resolved, as pydrake's
  ``yaml_load_typed`` needs them;
* :func:`safe_load_unique`: ``yaml.safe_load`` that refuses a key given twice in one mapping (PyYAML and
  Drake's loader keep the last one silently);
* :data:`MOVED_FIELDS` and :func:`moved_field`: the scenario's flat keys of before it came in parts, each
  refused with one line naming where it moved (``sensor_bias moved to sensor.bias``).
"""

import dataclasses as dc
import typing

import yaml

MOVED_FIELDS = {
    "seed": "random_seed",
    "duration": "simulation_duration",
    "baton_mass": "baton.mass",
    "baton_radius": "baton.radius",
    "baton_length": "baton.length",
    "baton_grip_offset": "baton.grip_offset",
    "mu": "baton.mu",
    "taker_model": "taker.model",
    "taker_abort_time": "taker.abort_time",
    "human_taker": "taker.human",
    "taker_kp": "taker.scripted.stiffness",
    "taker_kd": "taker.scripted.damping",
    "sensor_noise_std": "sensor.noise_std",
    "sensor_bias": "sensor.bias",
    "sensor_drift_rate": "sensor.drift_rate",
    "sensor_quantization": "sensor.quantization",
    "sensor_dropout_probability": "sensor.dropout_probability",
    "sensor_torque_scale": "sensor.torque_scale",
    "hold_grip": "controller.hold_grip",
    "controller_knows_mu": "controller.knows_mu",
    "finger_open_delay": "controller.fingers.open_delay",
    "finger_regrip_threshold": "controller.fingers.regrip_threshold",
    "finger_open_force": "controller.fingers.open_force",
    "release_policy": "controller.release_policy",
    "policy": "controller.policy",
    "predictor": "controller.predictor",
    "mpc": "controller.mpc",
    "let_go": "controller.let_go",
    "load_lead": "controller.load_lead",
    "trigger": "controller.trigger",
    "replay": "output.replay",
    "replay_period": "output.replay_period",
    "log_period": "output.log_period",
}
"""A scenario's top-level key of before the scenario came in parts -> the dotted field it is now. Two old
names are new groups and are recognised by what they hold: ``controller: mpc`` (a value, now
``controller.grip_controller``) and ``taker:`` holding the scripted taker's fields (now
``taker.scripted``)."""


class DuplicateKeyError(yaml.YAMLError):
    """A mapping key given twice in one YAML document (the message names the key and both lines)."""


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that raises on a mapping key given twice (a merge ``<<`` may still override)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.setdefault(key, key_node)
                except TypeError:  # an unhashable key: SafeLoader's own error follows
                    continue
                if first is not key_node:
                    raise DuplicateKeyError(
                        f"line {key_node.start_mark.line + 1}: key {key!r} given a second time (first on "
                        f"line {first.start_mark.line + 1}); the second would silently replace the first"
                    )
        return super().construct_mapping(node, deep=deep)


def safe_load_unique(text: str):
    """``yaml.safe_load(text)``, but a key given twice in one mapping is an error.

    Raises:
        yaml.YAMLError: for text that is not YAML; :class:`DuplicateKeyError` for a repeated key (naming it
            and both lines).
    """
    return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 (a SafeLoader subclass)


_TAKER_GROUP_KEYS = ("model", "abort_time", "human", "scripted")


def moved_field(data: dict, scripted_fields=()) -> str | None:
    """``"sensor_bias moved to sensor.bias"`` for the first old flat key in a parsed scenario mapping (a file
    or a ``--set`` item), else None.

    Args:
        data: the parsed mapping.
        scripted_fields: the scripted taker's field names (``TakerConfig``'s): under ``taker``, one of them
            is an old key (now under ``taker.scripted``); other unknown keys there are left to the loader.
    """
    if not isinstance(data, dict):
        return None
    for key, value in data.items():
        if key == "controller" and not isinstance(value, dict):
            return "controller moved to controller.grip_controller"
        if key == "taker" and isinstance(value, dict):
            old = [k for k in value if k not in _TAKER_GROUP_KEYS and k in scripted_fields]
            if old:
                return f"taker.{old[0]} moved to taker.scripted.{old[0]}"
        if key in MOVED_FIELDS:
            inner = value if isinstance(value, dict) and key == "human_taker" else {}
            tail = next(iter(inner), None)
            if tail is not None:
                return f"{key}.{tail} moved to {MOVED_FIELDS[key]}.{tail}"
            return f"{key} moved to {MOVED_FIELDS[key]}"
    return None


def resolve_field_types(schema, seen: set | None = None) -> None:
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
                    resolve_field_types(inner, seen)


def overrides_to_yaml(overrides: list[str]) -> str:
    """Turn ``--set`` items into one YAML document: :func:`overrides_to_data` dumped.

    Raises:
        ValueError: naming the item that is neither form or whose value is not valid YAML.
    """
    return yaml.safe_dump(overrides_to_data(overrides), default_flow_style=False, sort_keys=False)


def overrides_to_data(overrides: list[str]) -> dict:
    """Turn ``--set`` items into one nested mapping (what loading :func:`overrides_to_yaml`'s text gives).

    Each item is ``key=value`` (dotted keys nest: ``baton.mass=1.8`` -> ``baton: {mass: 1.8}``) or a YAML
    mapping such as ``"baton: {mass: 1.8}"``. Values are parsed as YAML (``null``, numbers, lists, strings).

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
    return merged
