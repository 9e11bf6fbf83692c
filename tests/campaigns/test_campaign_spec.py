"""Campaign specs: parsing, every error naming its key, and run i's draws from (campaign seed, i) alone."""

import dataclasses as dc
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from gripmpc.campaigns.spec import SPECS, feasibility, load_spec, parse_spec
from gripmpc.sim.scenario import BatonConfig

SPEC = """
base: default
scenario:
  simulation_duration: 1.2
  taker: {human: {dwell: 0.15}}
seed: 7
sample:
  baton.mass: {uniform: [0.5, 1.5]}
  sensor.noise_std: {loguniform: [0.01, 0.3]}
  taker:
    human:
      stiffness: {normal: {mean: 500, std: 400, min: 300, max: 700}}
  controller.release_policy: {choice: [lstm, threshold]}
  taker.abort_time: {uniform: [0.1, 0.3], probability: 0.2}
"""


def _spec(text=SPEC, **changes):
    data = yaml.safe_load(text)
    data.update(changes)
    return parse_spec(data, source="test.yaml")


def test_parses_base_inline_fields_and_every_kind():
    spec = _spec()
    assert spec.base == "default" and spec.seed == 7
    assert spec.scenario == {"simulation_duration": 1.2, "taker.human.dwell": 0.15}
    assert [(d.key, d.kind) for d in spec.distributions] == [
        ("baton.mass", "uniform"),
        ("sensor.noise_std", "loguniform"),
        ("taker.human.stiffness", "normal"),
        ("controller.release_policy", "choice"),
        ("taker.abort_time", "uniform"),
    ]
    assert spec.distributions[2].params == (500.0, 400.0, 300.0, 700.0)
    assert spec.distributions[4].probability == 0.2
    scenario = spec.scenario_for(3)
    assert scenario.simulation_duration == 1.2 and scenario.taker.human.dwell == 0.15


def test_run_draws_follow_from_the_campaign_seed_and_index_alone():
    spec = _spec()
    # By hand, in the documented order: the run seed, then per field a use-draw and a value-draw.
    rng = np.random.default_rng([7, 5])
    seed = int(rng.integers(0, 2**31 - 1))
    use_mass, mass = rng.random() < 1.0, rng.uniform(0.5, 1.5)
    assert spec.draw(5)["random_seed"] == seed and use_mass
    assert spec.draw(5)["baton.mass"] == mass
    # Order of evaluation does not matter, a fresh spec gives the same, another seed or index does not.
    later = [spec.draw(i) for i in reversed(range(6))][::-1]
    assert later == [_spec().draw(i) for i in range(6)]
    assert spec.draw(5) != spec.draw(4) and spec.draw(5) != spec.with_seed(8).draw(5)
    overrides = spec.overrides(5)
    assert overrides[:2] == ["simulation_duration=1.2", "taker.human.dwell=0.15"]
    assert f"random_seed={seed}" in overrides and f"baton.mass={mass!r}" in overrides
    assert spec.scenario_for(5).random_seed == seed and spec.scenario_for(5).baton.mass == mass


def test_draws_stay_in_range_and_probability_is_the_share_of_runs_set():
    spec = _spec()
    draws = [spec.draw(i) for i in range(2000)]
    mass = np.array([d["baton.mass"] for d in draws])
    noise = np.array([d["sensor.noise_std"] for d in draws])
    stiffness = np.array([d["taker.human.stiffness"] for d in draws])
    assert mass.min() >= 0.5 and mass.max() <= 1.5
    assert noise.min() >= 0.01 and noise.max() <= 0.3
    # loguniform: log is uniform, so its median is the geometric mean sqrt(0.01 * 0.3) = 0.0548
    assert np.median(noise) == pytest.approx(math.sqrt(0.01 * 0.3), rel=0.1)
    # truncated (not clipped) normal: inside the bounds, no mass piled up at them
    assert stiffness.min() >= 300 and stiffness.max() <= 700 and np.mean(stiffness == 700) < 0.01
    share = np.mean(["taker.abort_time" in d for d in draws])
    assert abs(share - 0.2) < 3 * math.sqrt(0.2 * 0.8 / 2000)  # 3 sigma of a binomial share
    assert {d["controller.release_policy"] for d in draws} == {"lstm", "threshold"}


def test_a_fields_probability_does_not_shift_the_other_fields_draws():
    never = _spec()
    always = parse_spec(
        {
            **yaml.safe_load(SPEC),
            "sample": {**yaml.safe_load(SPEC)["sample"], "taker.abort_time": {"uniform": [0.1, 0.3]}},
        },
        source="t",
    )
    for i in range(20):
        a, b = never.draw(i), always.draw(i)
        assert a["baton.mass"] == b["baton.mass"] and a["taker.human.stiffness"] == b["taker.human.stiffness"]


def test_values_report_unset_fields_at_their_base_value():
    spec = _spec()
    index = next(i for i in range(50) if "taker.abort_time" not in spec.draw(i))
    values = spec.values(spec.scenario_for(index))
    assert values["taker.abort_time"] is None  # the default scenario's: never aborts
    assert list(values) == ["random_seed", *(d.key for d in spec.distributions)]


def test_forced_fields_win_over_drawn_ones_and_keep_the_draws():
    spec = _spec()
    forced = spec.with_forced({"controller.release_policy": "hold"})
    for i in range(5):
        assert forced.scenario_for(i).controller.release_policy == "hold"
        assert forced.draw(i) == spec.draw(i)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"bogus": 1}, "unknown key 'bogus'"),
        ({"sample": {"baton_mas": {"uniform": [0, 1]}}}, "unknown scenario field 'baton_mas'"),
        ({"sample": {"taker.human.nope": {"uniform": [0, 1]}}}, "unknown scenario field 'taker.human.nope'"),
        ({"sample": {"taker.human": {"uniform": [0, 1]}}}, "unknown scenario field 'taker.human.uniform'"),
        ({"sample": {"taker.human": 3}}, "'taker.human' is a group of fields"),
        ({"sample": {"baton_mass": {"uniform": [0.5, 1.0]}}}, "sample: baton_mass moved to baton.mass"),
        ({"scenario": {"duration": 3}}, "scenario: duration moved to simulation_duration"),
        (
            {"sample": {"human_taker.stiffness": {"uniform": [300, 900]}}},
            "human_taker.stiffness moved to taker.human.stiffness",
        ),
        ({"sample": {"baton.mu": {"gaussian": [0, 1]}}}, "sample.baton.mu: unknown key 'gaussian'"),
        (
            {"sample": {"baton.mu": {"uniform": [0.4, 0.8], "choice": [0.5]}}},
            "sample.baton.mu: expected exactly one of",
        ),
        ({"sample": {"baton.mu": {"probability": 0.5}}}, "sample.baton.mu: expected exactly one of"),
        ({"sample": {"baton.mu": {"uniform": [0.8, 0.4]}}}, "sample.baton.mu.uniform: expected lo <= hi"),
        ({"sample": {"baton.mu": {"uniform": [0.4]}}}, "sample.baton.mu.uniform: expected [lo, hi]"),
        (
            {"sample": {"baton.mu": {"uniform": ["a", 1]}}},
            "sample.baton.mu.uniform: expected a finite number",
        ),
        ({"sample": {"baton.mu": {"loguniform": [0.0, 1.0]}}}, "sample.baton.mu.loguniform: expected 0 < lo"),
        (
            {"sample": {"baton.mu": {"normal": {"mean": 0.5, "std": 0.1}}}},
            "sample.baton.mu.normal: expected {mean, std, min, max}",
        ),
        (
            {"sample": {"baton.mu": {"normal": {"mean": 0.5, "std": 0, "min": 0.1, "max": 1}}}},
            "sample.baton.mu.normal: expected std > 0",
        ),
        ({"sample": {"baton.mu": {"choice": []}}}, "sample.baton.mu.choice: expected a non-empty list"),
        (
            {"sample": {"baton.mu": {"uniform": [0.4, 0.8], "probability": 1.5}}},
            "sample.baton.mu.probability",
        ),
        ({"sample": {"baton.mu": 0.5}}, "sample.baton.mu: expected a mapping"),
        ({"sample": {"random_seed": {"choice": [1, 2]}}}, "sample.random_seed: each run's seed"),
        (
            {"sample": {"controller.release_policy": {"choice": ["lstm", "grab"]}}},
            "sample.controller.release_policy: value 'grab'",
        ),
        ({"sample": {"baton.mass": {"uniform": [-1.0, 1.0]}}}, "sample.baton.mass: value -1.0"),
        ({"sample": {"baton.mass": {"choice": ["heavy"]}}}, "sample.baton.mass: value 'heavy'"),
        ({"scenario": {"duratoin": 3}}, "scenario: unknown scenario field 'duratoin'"),
        ({"scenario": 3}, "scenario: expected a mapping"),
        ({"seed": -1}, "seed: expected an integer >= 0"),
        ({"base": "no_such_scenario"}, "no_such_scenario"),
        # passed the probe (the systems check these when built): every run failed instead
        (
            {"sample": {"baton.radius": {"uniform": [0.01, 0.2]}}},
            "sample.baton.radius: value 0.2: scenario.baton.radius: expected a radius in",
        ),
        (
            {"sample": {"sensor.dropout_probability": {"uniform": [0.0, 1.5]}}},
            "sample.sensor.dropout_probability: value 1.5: scenario.sensor.dropout_probability",
        ),
        # Drake aborted the whole campaign ("condition 'time_step >= 0' failed")
        (
            {"sample": {"plant_config.time_step": {"uniform": [-0.001, 0.001]}}},
            "sample.plant_config.time_step: value -0.001: scenario.plant_config.time_step: expected a step",
        ),
        # the later of the two silently won
        (
            {"sample": {"baton.mass": {"uniform": [0.5, 1.0]}, "baton": {"mass": {"uniform": [1.0, 2.0]}}}},
            "sample.baton.mass: given twice (dotted and nested)",
        ),
        (
            {"scenario": {"baton.mass": 1.0, "baton": {"mass": 2.0}}},
            "scenario.baton.mass: given twice (dotted and nested)",
        ),
    ],
)
def test_bad_specs_raise_naming_the_key(changes, message):
    with pytest.raises(ValueError, match=None) as info:
        _spec(**changes)
    assert message in str(info.value) and "test.yaml" in str(info.value)


def test_bad_run_index_and_unreadable_file(tmp_path):
    with pytest.raises(ValueError, match="run index"):
        _spec().draw(-1)
    with pytest.raises(ValueError, match="missing.yaml"):
        load_spec(tmp_path / "missing.yaml")
    (tmp_path / "bad.yaml").write_text("sample: [1, 2")
    with pytest.raises(ValueError, match="bad.yaml"):
        load_spec(tmp_path / "bad.yaml")


def test_a_key_given_twice_in_a_spec_file_names_it_and_both_lines(tmp_path):
    """yaml.safe_load kept the second ``baton.mass`` and dropped the first without a word."""
    path = tmp_path / "twice.yaml"
    path.write_text("sample:\n  baton.mass: {uniform: [0.5, 1.0]}\n  baton.mass: {uniform: [1.0, 2.0]}\n")
    with pytest.raises(ValueError) as info:
        load_spec(path)
    assert str(info.value) == (
        f"spec {path}: line 3: key 'baton.mass' given a second time (first on line 2); the second would "
        "silently replace the first"
    )


def test_shipped_specs_load_by_name_and_base_relative_to_the_spec(tmp_path):
    for name in ("robustness", "population"):
        spec = load_spec(name)
        assert spec.source.endswith(f"{name}.yaml") and (SPECS / f"{name}.yaml").is_file()
        assert spec.draw(0) == load_spec(SPECS / f"{name}.yaml").draw(0)
    (tmp_path / "mine.yaml").write_text("baton:\n  mass: 1.7\n")
    (tmp_path / "spec.yaml").write_text("base: mine.yaml\nsample: {baton.mu: {uniform: [0.4, 0.6]}}\n")
    spec = load_spec(tmp_path / "spec.yaml", seed=3)
    assert spec.seed == 3 and spec.scenario_for(0).baton.mass == 1.7


def test_feasibility_by_hand():
    spec = _spec()
    scenario = spec.scenario_for(0)
    g = 9.81
    # taker: 2 mu grip_strength 1.11 >= m g; at mu 0.5 and 1.0 kg the taker needs >= 8.84 N
    weak = scenario.__class__(baton=BatonConfig(mu=0.5, mass=1.0))
    weak.taker.human.grip_strength = 8.5
    assert feasibility(weak, g).startswith("taker_grip:")
    # At 9.5 N the static count passes and the plant decides: 3 % less friction than the weight off the axis,
    # but the baton held still lets the pinch centre on it, where both columns of pad spheres touch (about
    # 6.7 % more: 10.1 N for 9.81 N), and it keeps it. An arm that holds up 2 N, plus 1 N through its spring
    # over a 5 mm lift, never takes half of the weight.
    weak.taker.human.grip_strength = 9.5
    assert feasibility(weak, g) is None
    weak.taker.human.carry_max, weak.taker.human.stiffness, weak.taker.human.lift_height = 2.0, 200.0, 0.005
    assert feasibility(weak, g).startswith("taker_carry:") and "never took half" in feasibility(weak, g)
    # giver: 2 mu grip_max / 1.3 >= m g; grip_max 40 N at mu 0.35 holds 21.5 N, i.e. 2.19 kg
    heavy = scenario.__class__(baton=BatonConfig(mu=0.35, mass=2.3))
    heavy.taker.human.grip_strength = 100.0
    assert feasibility(heavy, g).startswith("giver_grip:")
    heavy.baton.mass = 2.1
    assert feasibility(heavy, g) is None


def test_a_taker_that_holds_the_weight_but_cannot_carry_it_away_alone_is_not_feasible(monkeypatch):
    from gripmpc.sim import carry_check
    from gripmpc.sim.scenario import load_scenario

    # Run 734 of the robustness campaign: the static count passes (15 % to spare), the hand-alone check not.
    cases = Path(__file__).parents[1] / "fixtures" / "cases"
    tipped = load_scenario(cases / "tipped_out_of_a_weak_pinch.yaml")
    assert 2 * tipped.baton.mu * tipped.taker.human.grip_strength > 1.1 * tipped.baton.mass * 9.81
    assert "as it withdrew" in feasibility(tipped)

    # The check runs whatever the friction to spare: a pinch with four times the weight in friction, 127 mm
    # below the centre of a baton the giver grasps 23 mm above it, lets it tip over and fall.
    far = load_scenario(cases / "tipped_over_a_pinch_far_below_its_centre.yaml")
    grip = carry_check.taker_grip(far)
    assert 2 * far.baton.mu * grip > 4 * far.baton.mass * 9.81
    assert feasibility(far).startswith("taker_carry:") and "dropped it" in feasibility(far)
    calls = []
    monkeypatch.setattr(
        carry_check,
        "check_taker_carry",
        lambda s: (
            calls.append(s)
            or carry_check.CarryCheck(dropped=False, sunk=False, grip_n=0.0, drop_m=0.0, slip_mm=0.0)
        ),
    )
    assert feasibility(load_scenario()) is None and len(calls) == 1  # the default taker: checked too


def _documented_ranges() -> dict[str, list[tuple[float, float]]]:
    """HumanTakerConfig field -> every numeric range ``lo-hi`` its comments (the block above it and its own
    line) name, parsed from the source."""
    import inspect
    import re

    from gripmpc.sim.human_taker import HumanTakerConfig

    number_range = re.compile(r"(?<![\w.])(\d+(?:\.\d+)?)-(\d+(?:\.\d+)?)(?!\w|\.\d)")
    field_line = re.compile(r"^\s{4}(\w+): [^=]+=[^#]*(?:#(.*))?$")
    ranges, block = {}, []
    for line in inspect.getsource(HumanTakerConfig).splitlines():
        stripped = line.strip()
        if stripped.startswith("#"):
            block.append(stripped[1:])
            continue
        match = field_line.match(line)
        if match:
            text = " ".join([*block, match.group(2) or ""])
            ranges[match.group(1)] = [(float(a), float(b)) for a, b in number_range.findall(text)]
            block = []
    return ranges


def test_the_style_ranges_are_the_ones_the_config_comments_document():
    from gripmpc.sim.human_taker import STYLE_RANGES, HumanTakerConfig

    documented = _documented_ranges()
    assert set(documented) == {f.name for f in dc.fields(HumanTakerConfig)}  # the parser saw every field
    for name, (lo, hi) in STYLE_RANGES.items():
        assert (lo, hi) in documented[name], f"{name}: {lo:g}-{hi:g} is not in its comment {documented[name]}"
        assert lo <= getattr(HumanTakerConfig(), name) <= hi, name  # the default style lies inside
    # Every field whose comment names a range has one in the table.
    assert {name for name, found in documented.items() if found} == set(STYLE_RANGES)


def test_the_robustness_campaign_draws_every_documented_range_over_the_whole_of_it():
    from gripmpc.sim.human_taker import STYLE_RANGES

    spec = load_spec("robustness")
    dists = {d.key: d for d in spec.distributions}
    wanted = {f"taker.human.{name}": bounds for name, bounds in STYLE_RANGES.items()}
    wanted["baton.grip_offset"] = (0.04, 0.10)  # the giver's grasp, above the baton's centre [m]
    for key, bounds in wanted.items():
        assert key in dists, f"robustness.yaml does not draw {key}"
        assert dists[key].kind in ("uniform", "loguniform") and dists[key].probability == 1.0, key
        assert dists[key].params == pytest.approx(bounds), key
    # And the drawn values do cover it: the extremes of 400 runs lie in the outer 5 % at both ends.
    draws = [spec.draw(i) for i in range(400)]
    for key, (lo, hi) in wanted.items():
        values = np.array([d[key] for d in draws])
        assert lo <= values.min() < lo + 0.05 * (hi - lo) and hi - 0.05 * (hi - lo) < values.max() <= hi, key
    # The shipped spec's sensor faults stay.
    for key in ("sensor.noise_std", "sensor.bias", "sensor.drift_rate", "sensor.dropout_probability"):
        assert key in dists
    # Each line of the spec names its unit (a bracket) or says it has none ([1]).
    text = (SPECS / "robustness.yaml").read_text()
    lines = [line for line in text.splitlines() if "{uniform" in line or "{loguniform" in line]
    assert lines and all("[" in line.split("#", 1)[-1] for line in lines if "#" in line)
    assert all("#" in line for line in lines), [line for line in lines if "#" not in line]


def test_every_infeasible_reason_names_its_rule_and_its_figures():
    from gripmpc.campaigns.spec import RULES, infeasible_rule
    from gripmpc.sim.scenario import BatonConfig, HandoverScenario, load_scenario

    assert set(RULES) == {"taker_grip", "giver_grip", "taker_carry"}  # stable: reports group by them
    # taker_grip: 8 N per finger at mu 0.4 holds 2 * 0.4 * 8 = 6.4 N, less than 1.6 kg * 9.81 = 15.7 N.
    weak = HandoverScenario(baton=BatonConfig(mu=0.4, mass=1.6))
    weak.taker.human.grip_strength = 8.0
    reason = feasibility(weak, 9.81)
    assert infeasible_rule(reason) == "taker_grip"
    assert "8.0 N per finger at mu 0.40, holds 6.4 N" in reason and "15.7 N weight" in reason
    # At the margin the figures get the decimals that show which is less: 2 * 0.5 * 8.83 * 1.11 = 9.801 N
    weak = HandoverScenario(baton=BatonConfig(mu=0.5, mass=1.0))
    weak.taker.human.grip_strength = 8.83
    assert "(9.80 N with the pads' 11% allowance), less than the baton's 9.81 N weight" in feasibility(
        weak, 9.81
    )
    # giver_grip: grip_max 40 N at mu 0.35 and safety factor 1.3 holds 2 * 0.35 * 40 / 1.3 = 21.5 N < 22.6 N.
    heavy = HandoverScenario(baton=BatonConfig(mu=0.35, mass=2.3))
    heavy.taker.human.grip_strength = 100.0
    reason = feasibility(heavy, 9.81)
    assert infeasible_rule(reason) == "giver_grip" and "holds 21.5 N" in reason and "22.6 N weight" in reason
    # taker_carry: the plant says the hand alone cannot keep it (here: it slides while held still).
    cases = Path(__file__).parents[1] / "fixtures" / "cases"
    reason = feasibility(load_scenario(cases / "slid_down_an_off_axis_pinch.yaml"))
    assert infeasible_rule(reason) == "taker_carry" and "before it withdrew" in reason
    assert "0.97 kg baton" in reason
    with pytest.raises(ValueError, match="infeasible_reason"):
        infeasible_rule("weak")
    with pytest.raises(ValueError, match="infeasible_reason"):
        infeasible_rule("taker grip too weak")


def test_a_taker_who_aborts_and_does_not_come_back_need_hold_nothing():
    """Its run should end with the giver keeping the baton (``kept``), which a giver that holds on achieves
    whatever the taker's strength: neither taker rule applies. Coming back, it must carry it again."""
    from gripmpc.sim.scenario import BatonConfig, HandoverScenario, TakerModelConfig

    weak = HandoverScenario(baton=BatonConfig(mu=0.4, mass=1.6), taker=TakerModelConfig(abort_time=0.3))
    weak.taker.human.grip_strength = 8.0
    assert feasibility(weak, 9.81) is None
    weak.taker.human.return_after = 0.5
    assert feasibility(weak, 9.81).startswith("taker_grip:")


def test_a_misspelt_spec_field_suggests_the_nearest_name_in_its_group():
    with pytest.raises(
        ValueError, match=r"'taker\.human\.grip_strenght'; did you mean taker\.human\.grip_strength\?$"
    ):
        parse_spec({"sample": {"taker.human.grip_strenght": {"choice": [30.0]}}})
    with pytest.raises(ValueError, match=r"unknown scenario field 'baton_mas'; did you mean baton\.mass\?$"):
        parse_spec({"sample": {"baton_mas": {"uniform": [0.5, 1.0]}}})


def test_a_grip_within_the_pads_on_axis_friction_of_the_weight_is_left_to_the_carry_check():
    """A campaign run the campaign's giver transferred: the taker's strongest grip gives 5 % less friction
    than the weight with flat pads (1.052 times short), more than the 1.05 a static count once allowed, less
    than the 1.11 the pads give on the baton's axis. The static count leaves it to the carry check, which
    carries it, as the campaign's giver did."""
    from gripmpc.campaigns.spec import TAKER_GRIP_MARGIN
    from gripmpc.sim.scenario import load_scenario

    cases = Path(__file__).parents[1] / "fixtures" / "cases"
    scenario = load_scenario(cases / "held_by_the_pads_on_axis_friction.yaml")
    flat = 2 * scenario.baton.mu * scenario.taker.human.grip_strength
    weight = scenario.baton.mass * 9.81
    assert flat * 1.05 < weight <= flat * TAKER_GRIP_MARGIN
    assert feasibility(scenario) is None
