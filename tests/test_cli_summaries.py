"""The closing lines of ``gripmpc campaign`` and ``gripmpc hardware``, word for word, and their ``--json``:
one JSON object. The campaign runs a stand-in simulation in this process (its outcome follows from the drawn
taker's grip), so the counts are known by hand."""

import json
import math
import types

import pytest

from gripmpc.campaigns import engine
from gripmpc.campaigns.spec import parse_spec
from gripmpc.cli import main
from gripmpc.cli.hardware import hardware_summary

SAMPLE = {"taker.human.grip_strength": {"choice": [5.0, 60.0, 70.0]}}
SPEC_TEXT = "sample:\n  taker.human.grip_strength: {choice: [5.0, 60.0, 70.0]}\n"
REASON = (
    "taker_grip: the taker's strongest grip, … N per finger at mu …, holds … N in friction "
    "(… N with the pads' …% allowance), less than the baton's … N weight"
)


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    p = k / n
    centre = (2 * n * p + z**2) / (2 * (n + z**2))
    half = z * math.sqrt(z**2 + 4 * n * p * (1 - p)) / (2 * (n + z**2))
    return max(0.0, centre - half), min(1.0, centre + half)


@pytest.fixture
def stand_in(monkeypatch):
    """A 5 N taker drops the baton (and cannot hold it: not feasible), a 70 N one is kept (a failure of a
    feasible run: expected transferred), a 60 N one takes it."""

    def fake_simulate(scenario, tick_timing=False):
        grip = scenario.taker.human.grip_strength
        outcome = {5.0: "dropped", 60.0: "transferred", 70.0: "kept"}[grip]
        return types.SimpleNamespace(metrics={"outcome": outcome, "ok": outcome == "transferred"})

    monkeypatch.setattr("gripmpc.sim.run.simulate", fake_simulate)
    monkeypatch.setattr(
        engine, "iterate_runs", lambda spec, indices, **kw: (engine.run_one(spec, i) for i in indices)
    )


def drawn(runs: int) -> dict[float, int]:
    spec = parse_spec({"sample": SAMPLE})
    counts = {5.0: 0, 60.0: 0, 70.0: 0}
    for i in range(runs):
        counts[spec.draw(i)["taker.human.grip_strength"]] += 1
    return counts


def test_campaign_ends_with_the_feasible_outcomes_their_intervals_and_the_others_apart(
    stand_in, tmp_path, capsys
):
    spec = tmp_path / "grips.yaml"
    spec.write_text(SPEC_TEXT)
    out = tmp_path / "c"
    assert main(["campaign", str(spec), "--runs", "12", "--out", str(out), "--quiet"]) == 0
    counts = drawn(12)
    weak, took, kept = counts[5.0], counts[60.0], counts[70.0]
    assert weak and took and kept
    n = took + kept
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"campaign spec {spec}, seed 0: 12 runs, ") and lines[0].endswith(
        "(local, 2 workers)"
    )
    assert lines[1] == f"{n} feasible runs:"
    assert lines[2].split() == ["outcome", "runs", "share", "95", "%", "interval"]
    table = {line.split()[0]: line for line in lines[3:5]}
    lo, hi = wilson(took, n)
    share, lo, hi = (f"{100 * x:.1f}" for x in (took / n, lo, hi))
    assert table["transferred"].split() == ["transferred", str(took), share, "%", f"[{lo}", "%,", hi, "%]"]
    lo, hi = wilson(kept, n)
    assert lines[5] == (
        f"failures (not the expected outcome, or an error): {kept} of {n} feasible runs, "
        f"{100 * kept / n:.1f} % [{100 * lo:.1f} %, {100 * hi:.1f} %]"
    )
    assert lines[6] == f"{weak} runs not feasible (reported apart): {weak} {REASON}"
    assert lines[7] == f"wrote {out}/: report.html, summary.json, feasibility.json, runs.jsonl, cases/"
    assert len(lines) == 8


def test_campaign_json_is_one_object_with_the_summaries_and_paths(stand_in, tmp_path, capsys):
    spec = tmp_path / "grips.yaml"
    spec.write_text(SPEC_TEXT)
    out = tmp_path / "c"
    assert main(["campaign", str(spec), "--runs", "6", "--out", str(out), "--quiet", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert set(record) == {"summary", "feasibility", "outputs"}
    assert record["summary"] == json.loads((out / "summary.json").read_text())
    assert record["feasibility"] == json.loads((out / "feasibility.json").read_text())
    assert record["outputs"]["report"] == str(out / "report.html")
    assert record["summary"]["runs"] == 6


def test_campaign_of_feasible_runs_alone_says_none_apart(monkeypatch, tmp_path, capsys, stand_in):
    spec = tmp_path / "strong.yaml"
    spec.write_text("sample:\n  taker.human.grip_strength: {choice: [60.0]}\n")
    assert main(["campaign", str(spec), "--runs", "3", "--out", str(tmp_path / "c"), "--quiet"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert (
        lines[4]
        == "failures (not the expected outcome, or an error): 0 of 3 feasible runs, 0.0 % [0.0 %, 56.1 %]"
    )
    assert lines[5] == "runs not feasible: none"


HW = {
    "ticks": 480,
    "duration_s": 4.0,
    "deadline_misses": 0,
    "stale_ticks": 2,
    "release_start_s": 1.234,
    "final_grip_command_n": 0.0,
    "faulted": False,
    "outputs": {"metrics": "out/hw/metrics.json", "signals": "out/hw/signals.npz"},
}


def test_hardware_ends_with_how_the_run_ended_and_the_files():
    assert hardware_summary(HW) == [
        "controller: stopped after 4.00 s (480 ticks), no fault; release started at 1.23 s, last grip "
        "command 0.0 N; 0 deadline misses, 2 stale ticks",
        "wrote out/hw/: metrics.json, signals.npz",
    ]
    faulted = {**HW, "faulted": True, "release_start_s": None, "final_grip_command_n": 20.0}
    assert hardware_summary(faulted)[0] == (
        "controller: stopped after 4.00 s (480 ticks), faulted (the wrench went stale or the controller "
        "reported a fault); release never started, last grip command 20.0 N; 0 deadline misses, 2 stale ticks"
    )


@pytest.mark.parametrize(
    ("identical", "line", "status"),
    [
        (120, "120 of 120 commands reproduced exactly", 0),
        (37, "37 of 120 commands identical; first mismatch at tick 37", 1),
    ],
)
def test_hardware_replay_says_how_many_commands_it_reproduced(
    identical, line, status, tmp_path, monkeypatch, capsys
):
    import gripmpc.hardware
    from gripmpc.hardware.config import HardwareConfig, dump_controller_config, dump_hardware_config
    from gripmpc.systems.builders import ControllerConfig

    dump_controller_config(ControllerConfig(), tmp_path / "controller.yaml")
    dump_hardware_config(HardwareConfig(), tmp_path / "hardware.yaml")
    result = {"ticks": 120, "identical": identical, "first_mismatch_tick": None if identical == 120 else 37}
    monkeypatch.setattr(gripmpc.hardware, "replay_log", lambda log, controller, config: result)
    assert main(["hardware", "--replay", str(tmp_path)]) == status
    assert capsys.readouterr().out == f"replay of {tmp_path / 'controller.lcmlog'}: {line}\n"
    assert main(["hardware", "--replay", str(tmp_path), "--json"]) == status
    assert json.loads(capsys.readouterr().out) == result


def test_one_run_is_one_run():
    from gripmpc.cli.campaign import campaign_summary

    spec = parse_spec({}, source="spec s.yaml")
    one = {
        "runs": 1,
        "outcomes": {"transferred": 1},
        "failures": 0,
        "failure_rate": 0.0,
        "failure_rate_ci95": [0.0, 0.79],
    }
    feasibility = {
        "feasible": one,
        "infeasible": {**one, "outcomes": {"dropped": 1}},
        "infeasible_reasons": {
            "1": "taker_grip: the taker's strongest grip, 5.0 N per finger at mu 0.5, holds 5.0 N in "
            "friction (5.2 N with the pads' 5% allowance), less than the baton's 7.8 N weight"
        },
    }
    summary = {"runs": 2, "wall_s": 3.0, "runs_per_s": None, "engine": "local", "workers": 1}
    lines = campaign_summary(spec, feasibility, summary, [])
    assert lines[0] == "campaign spec s.yaml, seed 0: 2 runs, 3.0 s (local, 1 worker)"
    assert lines[1] == "1 feasible run:"
    assert lines[-2] == f"1 run not feasible (reported apart): 1 {REASON}"
