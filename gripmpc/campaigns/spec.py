"""A campaign spec: a base scenario and a distribution per sampled field, loaded from YAML.

A spec file::

    base: default                # a shipped scenario name or a scenario file (optional; relative to the spec)
    scenario:                    # fields on top of the base, nested or dotted as in ``--set`` (optional)
      simulation_duration: 3.0
    seed: 0                      # the campaign seed (``--seed`` replaces it)
    sample:                      # dotted scenario field -> one distribution
      baton.mass: {uniform: [0.3, 2.0]}                       # [lo, hi]
      sensor.noise_std: {loguniform: [0.01, 0.3]}             # [lo, hi], 0 < lo
      taker.human.stiffness: {normal: {mean: 500, std: 150, min: 200, max: 2000}}   # truncated normal
      controller.release_policy: {choice: [lstm, threshold]}  # one of the values, each equally likely
      taker.abort_time: {uniform: [0.1, 0.5], probability: 0.2}   # set in 20 % of runs, else the base value

Run ``i`` draws from ``numpy.random.default_rng([seed, i])``: first the run's scenario ``random_seed`` (the
sensor's noise and dropout streams), then, in the order of ``sample``, for each field one uniform number that
decides whether it is set (``probability``) and one value (drawn whether or not it is used, so a field's
probability never shifts another field's value). Run ``i``'s scenario therefore follows from the campaign seed
and ``i`` alone, and any run is reproduced by itself.
"""

import dataclasses as dc
import difflib
import json
import math
import typing
from pathlib import Path

import numpy as np
import yaml

from gripmpc.config_fields import did_you_mean
from gripmpc.config_yaml import MOVED_FIELDS, moved_field, safe_load_unique
from gripmpc.sim.scenario import HandoverScenario, expected_outcome, load_scenario, validate_scenario
from gripmpc.sim.taker import TakerConfig

KINDS = ("uniform", "loguniform", "normal", "choice")
"""The distribution kinds a sampled field can have."""

SPEC_KEYS = ("base", "scenario", "seed", "sample")
"""The top-level keys of a spec file."""

_NORMAL_KEYS = ("mean", "std", "min", "max")
_NORMAL_TRIES = 1000  # draws of a truncated normal before it gives up (only if [min, max] lies far out)


@dc.dataclass(frozen=True)
class FieldDistribution:
    """How one scenario field is drawn.

    Attributes:
        key: dotted scenario field, e.g. ``taker.human.grip_strength``.
        kind: one of :data:`KINDS`.
        params: ``(lo, hi)`` for uniform and loguniform, ``(mean, std, min, max)`` for normal, the values for
            choice.
        probability: chance [0, 1] that the field is set at all (else it keeps the base scenario's value).
    """

    key: str
    kind: str
    params: tuple
    probability: float = 1.0

    def draw(self, rng: np.random.Generator) -> tuple[bool, object]:
        """One draw: (whether the field is set, its value as a plain Python value)."""
        use = bool(rng.random() < self.probability)
        if self.kind == "uniform":
            value = float(rng.uniform(*self.params))
        elif self.kind == "loguniform":
            lo, hi = self.params
            value = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        elif self.kind == "normal":
            mean, std, lo, hi = self.params
            for _ in range(_NORMAL_TRIES):
                value = float(rng.normal(mean, std))
                if lo <= value <= hi:
                    break
            else:
                value = float(min(max(value, lo), hi))
        else:
            value = self.params[int(rng.integers(len(self.params)))]
        return use, value


@dc.dataclass(frozen=True)
class CampaignSpec:
    """A base scenario and the distributions of the sampled fields; see the module docstring.

    Attributes:
        base: scenario file or shipped name, or None (the defaults).
        scenario: dotted field -> value set on top of the base in every run.
        distributions: the sampled fields, in draw order.
        seed: the campaign seed.
        source: where the spec came from (for messages).
        forced: dotted field -> value set over the drawn ones (:meth:`with_forced`).
    """

    base: str | None = None
    scenario: dict = dc.field(default_factory=dict)
    distributions: tuple[FieldDistribution, ...] = ()
    seed: int = 0
    source: str = "spec"
    forced: dict = dc.field(default_factory=dict)

    @property
    def sampled_keys(self) -> tuple[str, ...]:
        """The dotted fields this spec draws, ``random_seed`` first."""
        return ("random_seed", *(d.key for d in self.distributions))

    def with_seed(self, seed: int) -> "CampaignSpec":
        """The same spec with another campaign seed.

        Raises:
            ValueError: if ``seed`` is not an integer >= 0.
        """
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"--seed: expected an integer >= 0, got {seed!r}")
        return dc.replace(self, seed=int(seed))

    def with_forced(self, fields: dict) -> "CampaignSpec":
        """The same population (the same draws) with ``fields`` (dotted -> value) set over them, e.g. the
        release policy of a benchmark."""
        return dc.replace(self, forced={**self.forced, **fields})

    def draw(self, index: int) -> dict:
        """The fields run ``index`` sets: ``random_seed`` and every sampled field that is set (dotted ->
        value)."""
        if not (isinstance(index, int | np.integer) and index >= 0):
            raise ValueError(f"run index: expected an integer >= 0, got {index!r}")
        rng = np.random.default_rng([self.seed, int(index)])
        drawn = {"random_seed": int(rng.integers(0, 2**31 - 1))}
        for dist in self.distributions:
            use, value = dist.draw(rng)
            if use:
                drawn[dist.key] = value
        return drawn

    def overrides(self, index: int) -> list[str]:
        """Run ``index``'s ``--set`` items: inline fields, drawn ones, then forced ones (later win)."""
        fields = {**self.scenario, **self.draw(index), **self.forced}
        return [f"{k}={json.dumps(v)}" for k, v in fields.items()]

    def scenario_for(self, index: int) -> HandoverScenario:
        """Run ``index``'s resolved scenario.

        Raises:
            ValueError: naming the field when a drawn value is one the scenario rejects.
        """
        return load_scenario(self.base, overrides=self.overrides(index))

    def values(self, scenario: HandoverScenario) -> dict:
        """The sampled fields' values in a resolved scenario (dotted -> value; unset: the base's)."""
        return {key: _get(scenario, key) for key in self.sampled_keys}


def _get(obj, dotted: str):
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def _merge(out: dict, items: dict, where: str) -> None:
    """Add ``items`` (dotted -> value) to ``out``, refusing a field given twice (``baton.mass`` dotted and
    ``baton: {mass: ...}`` nested), which would silently keep the later one."""
    for key, value in items.items():
        if key in out:
            raise ValueError(f"{where}.{key}: given twice (dotted and nested); keep one")
        out[key] = value


def _flatten(data: dict, prefix: str = "", where: str = "scenario") -> dict:
    out: dict = {}
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict):
            _merge(out, _flatten(value, f"{dotted}.", where), where)
        else:
            _merge(out, {dotted: value}, where)
    return out


def _is_group(key: str) -> bool:
    """True if ``key`` names a nested config of HandoverScenario (taker.human, controller.mpc, ...)."""
    schema = HandoverScenario
    for part in key.split("."):
        hints = typing.get_type_hints(schema) if dc.is_dataclass(schema) else {}
        if part not in hints:
            return False
        schema = next((t for t in (hints[part], *typing.get_args(hints[part])) if isinstance(t, type)), None)
    return dc.is_dataclass(schema)


def _check_field(key: str, where: str) -> None:
    """Raise ValueError unless ``key`` is a dotted field of HandoverScenario (leaves of Drake configs are left
    to the probe load)."""
    parts = key.split(".")
    nested: object = None
    for part in reversed(parts):
        nested = {part: nested}
    moved = moved_field(nested, tuple(f.name for f in dc.fields(TakerConfig)))
    if moved is not None:
        raise ValueError(f"{where}: {moved}")
    schema = HandoverScenario
    for n, part in enumerate(parts):
        if not dc.is_dataclass(schema):
            return  # inside a Drake config (plant_config, simulator_config): yaml_load_typed checks it
        hints = typing.get_type_hints(schema)
        if part not in hints:
            prefix = ".".join(parts[:n]) + "." if n else ""
            hint = did_you_mean(part, hints, prefix)
            near = difflib.get_close_matches(part, [*hints, *MOVED_FIELDS], n=1, cutoff=0.6) if n == 0 else []
            if near and near[0] in MOVED_FIELDS:  # a misspelt old flat key: the field it moved to
                hint = f"; did you mean {MOVED_FIELDS[near[0]]}?"
            raise ValueError(f"{where}: unknown scenario field {key!r}{hint}")
        hint = hints[part]
        inner = [t for t in (hint, *typing.get_args(hint)) if isinstance(t, type)]
        schema = inner[0] if inner else None
        if n == len(parts) - 1 and dc.is_dataclass(schema):
            raise ValueError(f"{where}: {key!r} is a group of fields; sample its fields one by one")


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def parse_distribution(key: str, entry, where: str) -> FieldDistribution:
    """One ``sample`` entry -> :class:`FieldDistribution`.

    Raises:
        ValueError: naming ``where`` and the key for an unknown kind, none or two kinds, bad parameters or a
            probability outside [0, 1].
    """
    where = f"{where}: sample.{key}"
    if not isinstance(entry, dict):
        raise ValueError(f"{where}: expected a mapping such as {{uniform: [lo, hi]}}, got {entry!r}")
    unknown = [k for k in entry if k not in (*KINDS, "probability")]
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r} (expected one of {KINDS} and 'probability')")
    kinds = [k for k in entry if k in KINDS]
    if len(kinds) != 1:
        raise ValueError(f"{where}: expected exactly one of {KINDS}, got {kinds or 'none'}")
    kind, raw = kinds[0], entry[kinds[0]]
    probability = _number(entry.get("probability", 1.0), f"{where}.probability")
    if not 0.0 <= probability <= 1.0:
        raise ValueError(f"{where}.probability: expected a value in [0, 1], got {probability}")
    if kind in ("uniform", "loguniform"):
        if not (isinstance(raw, list) and len(raw) == 2):
            raise ValueError(f"{where}.{kind}: expected [lo, hi], got {raw!r}")
        lo, hi = (_number(v, f"{where}.{kind}") for v in raw)
        if not lo <= hi:
            raise ValueError(f"{where}.{kind}: expected lo <= hi, got [{lo}, {hi}]")
        if kind == "loguniform" and lo <= 0:
            raise ValueError(f"{where}.loguniform: expected 0 < lo, got {lo}")
        params = (lo, hi)
    elif kind == "normal":
        if not isinstance(raw, dict) or sorted(raw) != sorted(_NORMAL_KEYS):
            raise ValueError(f"{where}.normal: expected {{mean, std, min, max}}, got {raw!r}")
        mean, std, lo, hi = (_number(raw[k], f"{where}.normal.{k}") for k in _NORMAL_KEYS)
        if std <= 0 or not lo <= mean <= hi:
            raise ValueError(f"{where}.normal: expected std > 0 and min <= mean <= max, got {raw!r}")
        params = (mean, std, lo, hi)
    else:
        if not (isinstance(raw, list) and raw):
            raise ValueError(f"{where}.choice: expected a non-empty list, got {raw!r}")
        params = tuple(raw)
    return FieldDistribution(key=key, kind=kind, params=params, probability=probability)


def parse_spec(data, *, source: str = "spec", root: Path | None = None) -> CampaignSpec:
    """A parsed YAML mapping -> :class:`CampaignSpec`, every field and value checked.

    Each sampled value a distribution can give at its ends (lo, hi, min, max, every choice) is loaded once
    into the base scenario and validated (:func:`validate_scenario`), so a field of the wrong type or range
    fails here, not in run 517. (Values only a system checks when it is built fail in their run, which is
    recorded with its traceback.)

    Args:
        data: the mapping (see the module docstring).
        source: the file name, for messages.
        root: folder a relative ``base`` file is looked up in first (the spec file's).

    Raises:
        ValueError: naming ``source`` and the key: an unknown top-level key or scenario field, ``seed`` among
            the sampled fields, a bad distribution, or a value the scenario rejects.
    """
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a mapping with keys {SPEC_KEYS}, got {data!r}")
    unknown = [k for k in data if k not in SPEC_KEYS]
    if unknown:
        raise ValueError(f"{source}: unknown key {unknown[0]!r} (expected some of {SPEC_KEYS})")
    base = data.get("base")
    if base is not None:
        if not isinstance(base, str):
            raise ValueError(f"{source}: base: expected a scenario file or shipped name, got {base!r}")
        if root is not None and (root / base).is_file():
            base = str(root / base)
    inline = data.get("scenario") or {}
    if not isinstance(inline, dict):
        raise ValueError(f"{source}: scenario: expected a mapping of scenario fields, got {inline!r}")
    inline = _flatten(inline, where=f"{source}: scenario")
    for key in inline:
        _check_field(key, f"{source}: scenario")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"{source}: seed: expected an integer >= 0, got {seed!r}")
    sample = data.get("sample") or {}
    if not isinstance(sample, dict):
        raise ValueError(f"{source}: sample: expected a mapping of field -> distribution, got {sample!r}")
    distributions = []
    for key, entry in _flatten_sample(sample, where=f"{source}: sample").items():
        if key == "random_seed":
            raise ValueError(f"{source}: sample.random_seed: each run's seed is drawn from the campaign seed")
        _check_field(key, f"{source}: sample")
        distributions.append(parse_distribution(key, entry, source))
    spec = CampaignSpec(
        base=base, scenario=inline, distributions=tuple(distributions), seed=seed, source=source
    )
    _probe(spec)
    return spec


def _flatten_sample(sample: dict, prefix: str = "", where: str = "sample") -> dict:
    """Nested groups in ``sample`` (``taker: {human: {stiffness: {uniform: ...}}}``) -> dotted keys.

    Raises:
        ValueError: naming ``where`` and the field, if it is given twice (dotted and nested).
    """
    out: dict = {}
    for key, value in sample.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict) and _is_group(dotted):
            _merge(out, _flatten_sample(value, f"{dotted}.", where), where)
        else:
            _merge(out, {dotted: value}, where)
    return out


def _probe(spec: CampaignSpec) -> None:
    """Load and validate the base with the inline fields, then with each end value of each distribution."""
    fixed = [f"{k}={json.dumps(v)}" for k, v in spec.scenario.items()]
    try:
        validate_scenario(load_scenario(spec.base, overrides=fixed))
    except ValueError as e:
        raise ValueError(f"{spec.source}: base/scenario: {e}") from e
    for dist in spec.distributions:
        ends = dist.params if dist.kind in ("uniform", "loguniform", "choice") else dist.params[2:]
        for value in ends:
            try:
                validate_scenario(
                    load_scenario(spec.base, overrides=[*fixed, f"{dist.key}={json.dumps(value)}"])
                )
            except ValueError as e:
                raise ValueError(f"{spec.source}: sample.{dist.key}: value {value!r}: {e}") from e


def load_spec(path: str | Path, *, seed: int | None = None) -> CampaignSpec:
    """Read a spec file (a path, or the name of a shipped spec such as ``robustness``).

    Args:
        path: the YAML file, or a shipped spec's name (``gripmpc/campaigns/<name>.yaml``).
        seed: replaces the file's ``seed`` (``--seed``).

    Raises:
        ValueError: naming the file and the key for anything :func:`parse_spec` rejects, or if unreadable.
    """
    path = Path(path)
    shipped = SPECS / (path.name if path.suffix == ".yaml" else f"{path.name}.yaml")
    if not path.exists() and path.parent == Path(".") and shipped.is_file():
        path = shipped
    try:
        data = safe_load_unique(path.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise ValueError(f"spec {path}: {e}") from e
    spec = parse_spec(data, source=f"spec {path}", root=path.parent)
    return spec if seed is None else spec.with_seed(seed)


SPECS = Path(__file__).parent
"""Folder of the shipped specs (robustness.yaml, population.yaml)."""


TAKER_GRIP_MARGIN = 1.11
"""The most friction the pads give on the baton's axis, as a multiple of a flat pair's ``2 mu grip``: their
tilted normals add some (the plant holds a baton at 0.95 times the flat no-slip grip and drops it at 0.9
times, as the note on the plant config in gripmpc.sim.scenario says), so a grip more than 1 / 0.9 = 1.11
times short of the weight cannot hold it whatever the giver does; between that and the weight the carry
check decides (1.05, the lower bound, called runs infeasible that the campaign's giver transferred: 1.052
times short, run 34 of the robustness campaign)."""

CARRY_CHECK_BELOW = math.inf
"""The carry check (:func:`gripmpc.sim.carry_check.check_taker_carry`) runs when the taker's grip for the
baton's weight gives less than this multiple of the weight in friction (``2 mu grip < k m g``): for every
run (inf). A shortcut at 2x, measured with the giver's grasp 70 mm above the baton's centre (the taker's
pinch 80 mm below it), let drops through once the grasp is drawn: with the pinch 120-127 mm below the centre
a 0.47 kg baton in a 14 N pinch at mu 0.68 (four times the weight in friction) tips over it, its centre
0.15 m down in the handover and in the check."""

RULES = {
    "taker_grip": "the taker's strongest grip cannot hold the baton's weight by friction",
    "giver_grip": "the giver's strongest grip, at its safety factor, cannot hold the baton's weight by "
    "friction",
    "taker_carry": "handed the baton as gently as a giver can (held still until the taker carries half its "
    "weight), the taker's hand cannot carry it away, or never takes it before the run ends (a simulation of "
    "the plant with the same taker: gripmpc.sim.carry_check)",
}
"""Name -> what it means, of each reason a run can be infeasible. Every reason :func:`feasibility` gives
starts with its rule's name and a colon (``"taker_grip: ..."``), so a report can group runs by rule
(:func:`infeasible_rule`); the names are stable."""


def infeasible_rule(reason: str) -> str:
    """The rule name (a key of :data:`RULES`) that a :func:`feasibility` reason starts with.

    Raises:
        ValueError: if ``reason`` does not start with a rule name and a colon.
    """
    name = str(reason).split(":", 1)[0]
    if name not in RULES or ":" not in str(reason):
        raise ValueError(
            f"infeasible_reason: expected '<rule>: ...' with a rule of {tuple(RULES)}, got {reason!r}"
        )
    return name


def _decimals(less: float, more: float) -> int:
    """Decimals (1 to 3) at which ``less`` [N] prints below ``more`` [N], so a reason reads true."""
    return next((d for d in (1, 2) if round(less, d) < round(more, d)), 3)


def feasibility(scenario: HandoverScenario, gravity: float = 9.81) -> str | None:
    """Why a run cannot end well whatever the giver does, or None if it is physically feasible.

    A run is feasible when both hands can hold the baton alone by friction, two fingers each, and the taker
    can carry it away alone (each failing test gives its rule of :data:`RULES`, in this order):
    ``taker_grip`` (human model, where the run should end with the baton transferred):
    ``2 mu grip_strength * TAKER_GRIP_MARGIN >= m g``;
    ``giver_grip``: ``2 mu grip_max / safety_factor >= m g`` (the most the MPC may squeeze, at its safety
    factor);
    ``taker_carry`` (human model, where the run should end with the baton transferred): handed the baton as
    gently as a giver can, the same taker's hand lets it fall or slide out, or never takes half of its weight
    before the run ends (:func:`gripmpc.sim.carry_check.check_taker_carry`: a weak pinch off the baton's
    axis can let it slide down until it centres itself in the pinch, or, below a heavy baton's centre, tip out
    of the hand; an arm that holds up less than half the weight never takes it; a taker that comes back from
    an abort too late cannot take it in time). A taker
    who aborts and does not come back need hold or carry nothing: the giver that keeps the baton ends the run
    well (its expected outcome is ``kept``).
    Runs that are not feasible are reported apart (``feasibility.json``, the report), never dropped. A
    campaign asks this only of the runs that did not end as expected
    (:func:`gripmpc.campaigns.engine.run_one`): a run its giver ended well is feasible whatever a rule says
    (the carry check's gentle giver is not the only way to hand a baton over, and on a marginal pinch it
    can be the worse one).

    Args:
        scenario: the resolved scenario (``baton.mu`` and ``baton.mass`` are the plant's true values).
        gravity: [m/s^2].

    Returns:
        None, or one line ``"<rule>: <why, with the figures>"``.
    """
    weight = scenario.baton.mass * gravity
    mu = scenario.baton.mu
    taker_must_carry = scenario.taker.model == "human" and expected_outcome(scenario) == "transferred"
    if taker_must_carry:
        strength = scenario.taker.human.grip_strength
        taker = 2 * mu * strength
        if taker * TAKER_GRIP_MARGIN < weight:
            d = _decimals(taker * TAKER_GRIP_MARGIN, weight)
            return (
                f"taker_grip: the taker's strongest grip, {strength:.1f} N per finger at mu {mu:.2f}, holds "
                f"{taker:.{d}f} N in friction ({taker * TAKER_GRIP_MARGIN:.{d}f} N with the pads' "
                f"{TAKER_GRIP_MARGIN - 1:.0%} allowance), less than the baton's {weight:.{d}f} N weight"
            )
    grip_max, safety = scenario.controller.mpc.grip_max, scenario.controller.mpc.safety_factor
    giver = 2 * mu * grip_max / safety
    if giver < weight:
        d = _decimals(giver, weight)
        return (
            f"giver_grip: the giver's grip_max, {grip_max:.1f} N per finger at mu {mu:.2f} and safety factor "
            f"{safety:g}, holds {giver:.{d}f} N in friction, less than the baton's {weight:.{d}f} N weight"
        )
    if taker_must_carry:
        from gripmpc.sim.carry_check import check_taker_carry, taker_grip

        if 2 * mu * taker_grip(scenario, gravity) < CARRY_CHECK_BELOW * weight:
            check = check_taker_carry(scenario)
            if not check.carried:
                return (
                    f"taker_carry: {check.reason}, a {scenario.baton.mass:.2f} kg baton ({weight:.1f} N) at "
                    f"mu {mu:.2f}"
                )
    return None
