"""examples/handover_diagram.py runs through main(argv), writes its outputs and reports failure honestly."""

import importlib.util
import json
from pathlib import Path

import matplotlib.image

from gripmpc.sim.scenario import load_scenario

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "handover_diagram.py"


def load_example():
    spec = importlib.util.spec_from_file_location("handover_diagram", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_too_short_handover_writes_its_outputs_and_exits_1(tmp_path, capsys):
    """0.6 s of the default scenario: the taker has not even reached the baton, so nothing is handed over.

    The run must say so (exit status 1, ``transferred`` false) rather than report a success, and still write
    the metrics, the plot and the resolved scenario it ran."""
    status = load_example().main(
        ["--set", "simulation_duration=0.6", "--set", "output.replay=false", "--out", str(tmp_path)]
    )
    printed = capsys.readouterr().out
    assert status == 1
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["transferred"] is False
    assert metrics["dropped"] is False  # the giver still holds it: not transferred is not a drop
    assert load_scenario(tmp_path / "scenario.yaml").simulation_duration == 0.6
    image = matplotlib.image.imread(tmp_path / "handover.png")
    assert image.ndim == 3 and min(image.shape[:2]) > 100
    assert printed.splitlines() == [  # the outcome with its reason, then the paths written
        f"outcome: {metrics['outcome']} (expected transferred): {metrics['reason']}",
        f"wrote {tmp_path}/: metrics.json, handover.png, scenario.yaml",
    ]
    assert not (tmp_path / "replay.html").exists()  # replay=false records no Meshcat replay


def test_a_bad_set_item_exits_2_naming_it(tmp_path, capsys):
    status = load_example().main(
        ["--set", "baton_mas=1.8", "--set", "output.replay=false", "--out", str(tmp_path)]
    )
    assert status == 2
    assert capsys.readouterr().err == (
        "handover_diagram: error: --set 'baton_mas=1.8': unknown scenario field 'baton_mas'; did you mean "
        "baton.mass?\n"
    )
