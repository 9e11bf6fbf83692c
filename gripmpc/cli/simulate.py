"""``gripmpc simulate``: one simulated robot-to-human handover in Drake, judged from the plant's truth; with
``--as-hardware``, the simulated robot over LCM for ``gripmpc hardware``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gripmpc.cli.catalog import shipped_scenarios
from gripmpc.cli.common import add_json_option, print_json, seconds, wrote_line

OUTPUT_ORDER = ("metrics", "plot", "scenario", "signals", "log", "hardware")
"""The order in which the written files are named (the replay has its own line)."""


def outcome_line(metrics: dict) -> str:
    """``outcome: dropped (expected transferred): the baton fell 0.41 m``, or ``(as expected)``."""
    verdict = "as expected" if metrics["ok"] else f"expected {metrics['expected_outcome']}"
    return f"outcome: {metrics['outcome']} ({verdict}): {metrics['reason']}"


def written_lines(outputs: dict) -> list[str]:
    """The replay's line (``recorded a replay → PATH``) and one ``wrote`` line for the other files."""
    lines = []
    if outputs.get("replay"):
        lines.append(f"recorded a replay → {outputs['replay']} (open it in a browser)")
    rest = [outputs[k] for k in OUTPUT_ORDER if outputs.get(k)]
    rest += [v for k, v in outputs.items() if k not in (*OUTPUT_ORDER, "replay") and v]
    lines.append(wrote_line(rest))
    return lines


def simulation_summary(metrics: dict) -> list[str]:
    """The closing lines of ``gripmpc simulate``: the outcome and its reason, then the files written."""
    return [outcome_line(metrics), *written_lines(metrics.get("outputs", {}))]


def simulate_command(args: argparse.Namespace) -> int:
    """``gripmpc simulate`` and ``examples/handover_diagram.py``: load and check the scenario, run it, print
    the outcome and the files written (``--json``: the metrics); with ``--meshcat``, keep the live view up
    afterwards.

    Nothing is printed, written or served before the scenario has passed its checks.

    Returns:
        0 if the run ended in the scenario's expected outcome (``transferred``; ``kept`` when the taker aborts
        and does not come back; or the scenario's ``expected_outcome``), else 1.

    Raises:
        ValueError: for a bad scenario file, ``--set`` item or viewer option (exit status 2).
    """
    if getattr(args, "as_hardware", None):
        return simulate_as_hardware(args)
    from gripmpc.sim.run import run
    from gripmpc.sim.scenario import load_scenario, validate_scenario

    viewer_options = {
        "--linger": args.linger,
        "--meshcat-host": args.meshcat_host,
        "--meshcat-port": args.meshcat_port,
    }
    given = [name for name, value in viewer_options.items() if value is not None]
    if given and not args.meshcat:
        raise ValueError(f"{', '.join(given)}: only with --meshcat")
    scenario = load_scenario(args.scenario, overrides=args.set)
    validate_scenario(scenario)  # before anything is written, served or printed
    live = None
    if args.meshcat:
        from gripmpc.sim.viewer import LOCAL_HOST, start_meshcat

        live = start_meshcat(args.meshcat_host or LOCAL_HOST, args.meshcat_port)
        print(f"Meshcat live view: {live.web_url()} (open it to watch the run)", file=sys.stderr, flush=True)
    metrics = run(scenario, args.out, meshcat=live, save_signals=args.save_signals)
    if getattr(args, "json", False):
        print_json(metrics)
    else:
        print("\n".join(simulation_summary(metrics)), flush=True)
    if live is not None:
        from gripmpc.sim.viewer import linger

        until = "Ctrl-C" if args.linger is None else f"{args.linger:g} s"
        print(f"Meshcat replays the run at {live.web_url()} until {until}", file=sys.stderr, flush=True)
        linger(live, args.linger)
    return 0 if metrics["ok"] else 1


def add_simulate_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``gripmpc simulate`` and ``examples/handover_diagram.py``."""
    parser.add_argument(
        "--scenario",
        type=Path,
        metavar="NAME|FILE",
        help="a shipped scenario (" + ", ".join(shipped_scenarios()) + ") or a scenario YAML file "
        "(default: the built-in defaults); `gripmpc scenario show NAME` lists its fields",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one scenario field, e.g. --set baton.mass=1.8 or --set taker.human.grip_strength=30 "
        "(repeatable; `gripmpc scenario show` lists every field, its default, unit and range)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("out/handover"),
        help="output folder for metrics.json, handover.png, replay.html, scenario.yaml (and signals.npz); "
        "default: out/handover under the current directory, overwritten by the next run",
    )
    parser.add_argument(
        "--meshcat",
        action="store_true",
        help="also serve a live Meshcat view on localhost; after the run it replays the run until Ctrl-C "
        "(or --linger). Without it no server is left running: the run records replay.html",
    )
    parser.add_argument(
        "--meshcat-host",
        metavar="HOST",
        help="with --meshcat: the interface to listen on (default localhost, this machine alone; 0.0.0.0 = "
        "every interface, so other machines can watch)",
    )
    parser.add_argument(
        "--meshcat-port",
        type=int,
        metavar="PORT",
        help="with --meshcat: TCP port (default: first free from 7000)",
    )
    parser.add_argument(
        "--linger",
        type=seconds,
        metavar="SECONDS",
        help="with --meshcat: keep the view up this long after the run, then exit (default: until Ctrl-C)",
    )
    parser.add_argument(
        "--save-signals",
        action="store_true",
        help="also write signals.npz: the run's raw signals (poses, contacts, forces, grips, wrench)",
    )
    add_json_option(parser, "metrics.json (with the paths written)")


def add_hardware_options(parser: argparse.ArgumentParser) -> None:
    """``--hardware-config``, shared by ``hardware`` and ``simulate --as-hardware``."""
    parser.add_argument(
        "--hardware-config",
        type=Path,
        help="HardwareConfig YAML (channels, watchdog, WSG mapping); --set hardware.<field>=... on top",
    )


def scenario_and_hardware(args: argparse.Namespace):
    """The scenario and the hardware config of ``simulate --as-hardware`` and ``hardware``: ``--set`` items
    named ``hardware.<field>`` go to the :class:`gripmpc.hardware.HardwareConfig`, the others to the
    scenario."""
    from gripmpc.hardware import load_hardware_config
    from gripmpc.sim.scenario import load_scenario

    mine = [item[len("hardware.") :] for item in args.set if item.startswith("hardware.")]
    rest = [item for item in args.set if not item.startswith("hardware.")]
    return load_scenario(args.scenario, overrides=rest), load_hardware_config(
        args.hardware_config, overrides=mine
    )


def simulate_as_hardware(args: argparse.Namespace) -> int:
    """``gripmpc simulate --as-hardware URL``: the simulated robot over LCM, in real time; judged as a plain
    simulation (metrics.json with its outcome). Exit 0 if the outcome is the scenario's expected one."""
    import dataclasses as dc

    from pydrake.lcm import DrakeLcm

    from gripmpc.hardware.loop import run_standin
    from gripmpc.sim.standin import StandIn

    scenario, config = scenario_and_hardware(args)
    config = dc.replace(config, lcm_url=args.as_hardware)
    lcm = DrakeLcm(config.lcm_url)
    standin = StandIn(scenario, config, lcm)
    print(
        f"stand-in: waiting for the first command on {config.command_channel} ({config.lcm_url})",
        file=sys.stderr,
        flush=True,
    )
    run_standin(standin, lcm)
    metrics = standin.write(args.out)
    if args.json:
        print_json(metrics)
    else:
        print("\n".join(simulation_summary(metrics)))
    return 0 if metrics["ok"] else 1


def add_simulate_parser(commands) -> None:
    """``gripmpc simulate``."""
    simulate = commands.add_parser(
        "simulate",
        help="simulate a robot-to-human handover in Drake",
        description="Simulate one robot-to-human handover in Drake and judge it from the plant's truth. "
        "Writes metrics.json, handover.png, replay.html and scenario.yaml (with --save-signals also "
        "signals.npz) into --out, by default out/handover under the current directory, and ends with the "
        "outcome and its reason. Shipped scenarios: " + ", ".join(shipped_scenarios()) + ".",
    )
    add_simulate_options(simulate)
    simulate.add_argument(
        "--as-hardware",
        metavar="URL",
        help="be the robot for `gripmpc hardware`: speak its LCM messages at URL in real time (the clock "
        "starts with the first command)",
    )
    add_hardware_options(simulate)
    simulate.set_defaults(run=simulate_command)
