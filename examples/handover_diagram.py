"""A robot hands a baton to a simulated person the human way, in Drake, judged by the plant's truth.

Load a scenario, build its diagram, simulate it, judge it, one step each. The giver's wrist force/torque
sensor detects the load the taker takes, the release policy (by default the LSTM's human-like grip forecast)
gives the grip reference, and the MPC follows it above the no-slip grip of the load the giver still carries,
letting go once the simulated person carries the baton. Writes into --out: metrics.json (the outcome and its
reason, the metrics), handover.png, replay.html (a Meshcat replay, open it in a browser), scenario.yaml.
``gripmpc simulate`` runs the same with a live view (--meshcat), signals.npz and --json.

Examples:
    python examples/handover_diagram.py --out out/demo                   # the default 0.8 kg handover
    python examples/handover_diagram.py --scenario heavy_baton            # `gripmpc scenario list` lists them
    python examples/handover_diagram.py --set controller.release_policy=hold  # a giver that never lets go

Exit status: 0 when the run ends in its scenario's expected outcome, 1 otherwise, 2 on a bad scenario.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from gripmpc.cli.simulate import simulation_summary
from gripmpc.outcome import judge
from gripmpc.sim.diagram import build_handover_diagram
from gripmpc.sim.handover_plot import plot_handover
from gripmpc.sim.recording import recorded_signals
from gripmpc.sim.scenario import dump_scenario, expected_outcome, load_scenario, validate_scenario
from gripmpc.sim.viewer import frame_handover, start_meshcat


def run(scenario, out: Path) -> dict:
    """Simulate ``scenario``, judge it and write its files into ``out``; returns the metrics."""
    out.mkdir(parents=True, exist_ok=True)
    # 1. The diagram: the plant (gripper, baton, the person's hand), the wrist sensor, the release trigger
    #    and policy, the grip MPC and actuator, the simulated person, and the recorder of the plant's truth.
    meshcat = start_meshcat() if scenario.output.replay else None  # on localhost: records replay.html
    handles = build_handover_diagram(scenario, meshcat=meshcat)
    # 2. Simulate it as any Drake diagram.
    context = handles.create_context()
    simulator = Simulator(handles.diagram, context)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    if meshcat is not None:
        handles.visualizer.StartRecording(set_transforms_while_recording=True)
    simulator.AdvanceTo(scenario.simulation_duration)
    handles.diagram.ForcedPublish(context)  # the loggers' sample at t = duration
    # 3. Judge the run from the plant's contacts and poses over the whole run.
    g = float(np.linalg.norm(handles.plant.gravity_field().gravity_vector()))
    signals = recorded_signals(
        handles.recorder, context, baton_mass=scenario.baton.mass, mu=scenario.baton.mu, gravity=g
    )
    verdict = judge(signals)
    expected = expected_outcome(scenario, signals)
    # 4. Write what a person looks at.
    outputs = {"metrics": out / "metrics.json", "plot": plot_handover(signals, verdict, out / "handover.png")}
    outputs["scenario"] = dump_scenario(scenario, out / "scenario.yaml")
    if meshcat is not None:
        handles.visualizer.StopRecording()
        handles.visualizer.PublishRecording()
        frame_handover(meshcat, signals)
        outputs["replay"] = out / "replay.html"
        outputs["replay"].write_text(meshcat.StaticHtml())
    metrics = {**verdict.metrics, "reason": verdict.reason, "expected_outcome": expected}
    metrics |= {"ok": verdict.outcome == expected, "outputs": {k: str(v) for k, v in outputs.items()}}
    outputs["metrics"].write_text(json.dumps(metrics, indent=2))
    return metrics


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", metavar="NAME|FILE", help="a shipped scenario or a YAML file")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a field")
    parser.add_argument("--out", type=Path, default=Path("out/handover"), help="output folder")
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario, overrides=args.set)
        validate_scenario(scenario)
    except ValueError as e:  # our errors name the file, field or item
        print(f"handover_diagram: error: {e}", file=sys.stderr)
        return 2
    metrics = run(scenario, args.out)
    print("\n".join(simulation_summary(metrics)))
    return 0 if metrics["ok"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
