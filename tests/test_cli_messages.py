"""What a person reads from the command line, word for word: --version, what --help lists, the scenario
listing, and the errors for a misspelt field, a missing file and an unknown shipped name (scenarios and
campaign specs alike). The lists the messages name are read here from the code's own constants, so a new
policy, scenario or spec that the messages miss fails a test."""

import subprocess
from pathlib import Path

import pytest

import gripmpc
from gripmpc.cli import main
from gripmpc.cli.catalog import release_policies, shipped_scenarios, shipped_specs, version
from gripmpc.config_fields import describe_fields
from gripmpc.sim.scenario import SCENARIOS, HandoverScenario
from gripmpc.systems.policies import POLICIES

SPECS = Path(gripmpc.__file__).parent / "campaigns"
SCENARIO_NAMES = sorted(p.stem for p in SCENARIOS.glob("*.yaml"))
SPEC_NAMES = sorted(p.stem for p in SPECS.glob("*.yaml"))


def error_of(argv, capsys) -> str:
    """Run ``gripmpc ARGV``; assert exit 2, nothing on stdout and exactly one stderr line; return it."""
    status = main(argv)
    out, err = capsys.readouterr()
    assert status == 2, err
    assert out == "" and err.count("\n") == 1, err
    return err.rstrip("\n")


def test_the_catalog_reads_the_code_s_own_lists():
    """The policies from the literal in gripmpc.systems.policies, the scenarios and specs from their folders
    (so the lists cannot drift, and a moved folder fails here)."""
    assert release_policies() == POLICIES and len(POLICIES) == 7
    assert shipped_scenarios() == SCENARIO_NAMES and "heavy_baton" in SCENARIO_NAMES
    assert shipped_specs() == SPEC_NAMES == ["population", "robustness"]


def test_help_lists_every_policy_scenario_and_spec(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # unwrapped
    assert f"release policies ({len(POLICIES)}, scenario field release_policy): {', '.join(POLICIES)}" in text
    assert f"shipped scenarios (simulate --scenario NAME): {', '.join(SCENARIO_NAMES)}" in text
    assert f"campaign specs (campaign NAME, benchmark NAME): {', '.join(SPEC_NAMES)}" in text
    assert "five" not in text


def test_benchmark_help_names_all_seven_policies_and_the_default(capsys):
    with pytest.raises(SystemExit):
        main(["benchmark", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"any of the 7: {', '.join(POLICIES)} (default: lstm,threshold,loadshare,ramp,hold)" in text


def test_version_names_the_package_and_the_commit_of_the_checkout(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    printed = capsys.readouterr().out.strip()
    root = Path(gripmpc.__file__).resolve().parents[1]
    head = subprocess.run(
        ["git", "-C", str(root), "rev-parse", "--short=10", "HEAD"], capture_output=True, text=True
    )
    if head.returncode != 0:
        assert printed == f"gripmpc {gripmpc.__version__}"
        return
    changed = subprocess.run(
        ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
        capture_output=True,
        text=True,
    ).stdout.strip()
    local = " + local changes" if changed else ""
    assert printed == f"gripmpc {gripmpc.__version__} (commit {head.stdout.strip()}{local})"


def test_version_outside_a_checkout_is_the_package_version_alone(tmp_path, monkeypatch):
    monkeypatch.setattr(gripmpc, "__file__", str(tmp_path / "site-packages" / "gripmpc" / "__init__.py"))
    assert version() == f"gripmpc {gripmpc.__version__}"


@pytest.mark.parametrize(
    ("item", "hint"),
    [
        ("baton_mas=1", "unknown scenario field 'baton_mas'; did you mean baton.mass?"),
        ("taker.human.stifness=600", "unknown scenario field 'taker.human.stifness'; did you mean "
         "taker.human.stiffness?"),
        ("grip_strength=30", "unknown scenario field 'grip_strength'; did you mean "
         "taker.human.grip_strength?"),
        ("grasp_height=0", "unknown scenario field 'grasp_height'; did you mean taker.human.grasp_height or "
         "taker.scripted.grasp_height?"),
        ("zzz=1", "unknown scenario field 'zzz'"),
    ],
)  # fmt: skip
def test_an_unknown_field_suggests_the_nearest_names(item, hint, tmp_path, capsys):
    error = error_of(["simulate", "--set", item, "--out", str(tmp_path / "o")], capsys)
    assert error == f"gripmpc: error: --set {item!r}: {hint}"
    assert not (tmp_path / "o").exists()


def test_an_unknown_field_in_a_file_names_the_line_and_suggests(tmp_path, capsys):
    path = tmp_path / "mine.yaml"
    path.write_text("taker:\n  human:\n    grip_strenght: 30\n")
    error = error_of(["simulate", "--scenario", str(path), "--out", str(tmp_path / "o")], capsys)
    assert error == (
        f"gripmpc: error: scenario {path}, line 3: unknown scenario field 'taker.human.grip_strenght'; "
        "did you mean taker.human.grip_strength?"
    )


def test_a_missing_scenario_file_and_an_unknown_shipped_name_are_told_apart(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shipped = ", ".join(SCENARIO_NAMES)
    assert error_of(["simulate", "--scenario", "mine.yaml"], capsys) == (
        f"gripmpc: error: scenario mine.yaml: no such file (shipped scenarios: {shipped})"
    )
    assert error_of(["simulate", "--scenario", "runs/mine.yaml"], capsys) == (
        f"gripmpc: error: scenario runs/mine.yaml: no such file (shipped scenarios: {shipped})"
    )
    assert error_of(["simulate", "--scenario", "heavy_batn"], capsys) == (
        "gripmpc: error: scenario 'heavy_batn': not a file and not a shipped scenario; did you mean "
        f"heavy_baton? (shipped: {shipped})"
    )
    assert error_of(["simulate", "--scenario", "heavy_batn.yaml"], capsys) == (
        "gripmpc: error: scenario heavy_batn.yaml: no such file; did you mean heavy_baton? (shipped "
        f"scenarios: {shipped})"
    )
    assert not (tmp_path / "out").exists()


def test_a_shipped_scenario_is_found_by_name_with_or_without_yaml(tmp_path, monkeypatch):
    from gripmpc.sim.scenario import resolve_scenario_file

    monkeypatch.chdir(tmp_path)
    assert resolve_scenario_file("heavy_baton") == SCENARIOS / "heavy_baton.yaml"
    assert resolve_scenario_file("heavy_baton.yaml") == SCENARIOS / "heavy_baton.yaml"
    (tmp_path / "heavy_baton.yaml").write_text("baton:\n  mu: 0.4\n")  # a file of one's own comes first
    assert resolve_scenario_file("heavy_baton.yaml") == Path("heavy_baton.yaml")


@pytest.mark.parametrize("command", ["campaign", "benchmark"])
def test_a_missing_spec_file_and_an_unknown_spec_name_are_told_apart(command, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ["--runs", "2", "--out", str(tmp_path / "o")]
    assert error_of([command, "robustnes", *argv], capsys) == (
        "gripmpc: error: campaign spec 'robustnes': not a file and not a shipped campaign spec; did you mean "
        "robustness? (shipped: population, robustness)"
    )
    assert error_of([command, "mine.yaml", *argv], capsys) == (
        "gripmpc: error: campaign spec mine.yaml: no such file (shipped campaign specs: population, "
        "robustness)"
    )
    assert error_of([command, "specs/robustness.yaml", *argv], capsys) == (
        "gripmpc: error: campaign spec specs/robustness.yaml: no such file (shipped campaign specs: "
        "population, robustness)"
    )
    assert not (tmp_path / "o").exists()


def test_a_bad_value_prints_nothing_before_the_error(tmp_path, capsys):
    """--set baton.mu=-1: refused by the scenario's checks before any server starts, file is written or line
    is printed (Drake's "Meshcat listening" line included: it would be logged to stderr)."""
    error = error_of(["simulate", "--set", "baton.mu=-1", "--out", str(tmp_path / "o")], capsys)
    assert error == "gripmpc: error: scenario.baton.mu: expected a finite value > 0, got -1.0"
    assert not (tmp_path / "o").exists()


def test_scenario_list_names_every_shipped_scenario_with_what_it_is(capsys):
    assert main(["scenario", "list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"{len(SCENARIO_NAMES)} shipped scenarios (gripmpc simulate --scenario NAME):"
    assert lines[1].split() == ["name", "what", "it", "is"]
    width = max(map(len, SCENARIO_NAMES))
    assert lines[2 + SCENARIO_NAMES.index("heavy_baton")] == (
        "  " + "heavy_baton".ljust(width) + "  The study's heavy setting: a 1.8 kg baton."
    )
    assert [line.split()[0] for line in lines[2 : 2 + len(SCENARIO_NAMES)]] == SCENARIO_NAMES
    assert lines[-2:] == [
        "gripmpc scenario show NAME lists every field of one: value, default, unit, documented range",
        "campaign specs (gripmpc campaign NAME): population, robustness",
    ]


def test_scenario_show_lists_every_field_and_marks_what_the_scenario_sets(capsys):
    assert main(["scenario", "show", "heavy_baton"]) == 0
    lines = capsys.readouterr().out.splitlines()
    n = len(describe_fields(HandoverScenario))
    count = next(line for line in lines if line.endswith("(a dotted FIELD for a nested one)"))
    assert count.startswith(
        f"{n} fields, 2 set other than the default (*)"
    )  # simulation_duration 3.5, baton.mass 1.8
    header = next(i for i, line in enumerate(lines) if line.split()[:2] == ["field", "value"])
    rows = {
        line.split()[0]: [c.strip() for c in line.split("  ") if c.strip()] for line in lines[header + 1 :]
    }
    assert len(rows) == len(lines) - header - 1 == n  # one row per field, no other line
    assert [f.path for f in describe_fields(HandoverScenario)] == list(rows)
    assert rows["taker.human.stiffness"][:5] == ["taker.human.stiffness", "500", "500", "N/m", "200-2000"]
    assert rows["baton.mass"][:5] == ["baton.mass", "1.8 *", "0.8", "kg", "-"]
    assert rows["simulation_duration"][:5] == ["simulation_duration", "3.5 *", "3", "s", "-"]
    assert sum(row[1].endswith(" *") for row in rows.values()) == 2


def test_scenario_show_of_chosen_fields_gives_their_whole_description(capsys):
    assert (
        main(
            [
                "scenario",
                "show",
                "default",
                "taker.human.grip_strength",
                "--set",
                "taker.human.grip_strength=30",
            ]
        )
        == 0
    )
    lines = capsys.readouterr().out.splitlines()
    row = [c for c in lines[-2].split("  ") if c]
    assert [c.strip() for c in row] == ["taker.human.grip_strength", "30 *", "60", "N", "8-100"]
    assert lines[-1] == "      most the fingers squeeze [N]; 8-100 (weak takers ~8, strong 60-100)"
    assert lines[-3].split() == ["field", "value", "default", "unit", "range"]


def test_scenario_show_json_is_one_object_with_each_field(capsys):
    import json

    assert main(["scenario", "show", "weak_taker", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    field = next(f for f in record["fields"] if f["path"] == "taker.human.grip_strength")
    assert field == {
        "path": "taker.human.grip_strength",
        "type": "float",
        "value": 5.0,
        "default": 60.0,
        "unit": "N",
        "range": "8-100",
        "doc": "most the fingers squeeze [N]; 8-100 (weak takers ~8, strong 60-100)",
    }
    assert record["description"].startswith("A taker too weak to hold the baton")


def test_scenario_show_of_an_unknown_field_suggests_one(capsys):
    assert error_of(["scenario", "show", "default", "taker.human.stifness"], capsys) == (
        "gripmpc: error: scenario show: no field taker.human.stifness; did you mean taker.human.stiffness?"
    )
