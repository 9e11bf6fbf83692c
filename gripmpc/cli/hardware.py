"""``gripmpc hardware``: the grip controller on a robot over LCM (WSG 50 and F/T messages), in real time, or
``--replay`` of a recorded run through a fresh controller."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gripmpc.cli.common import add_json_option, print_json, wrote_line
from gripmpc.cli.simulate import add_hardware_options, scenario_and_hardware


def hardware_summary(metrics: dict) -> list[str]:
    """The closing lines of ``gripmpc hardware``: how the run ended, then the files written."""
    if metrics["faulted"]:
        end = "faulted (the wrench went stale or the controller reported a fault)"
    else:
        end = "no fault"
    release = metrics["release_start_s"]
    released = f"release started at {release:.2f} s" if release is not None else "release never started"
    grip = metrics["final_grip_command_n"]
    last = f", last grip command {grip:.1f} N" if grip is not None else ""
    return [
        f"controller: stopped after {metrics['duration_s']:.2f} s ({metrics['ticks']} ticks), {end}; "
        f"{released}{last}; {metrics['deadline_misses']} deadline misses, "
        f"{metrics['stale_ticks']} stale ticks",
        wrote_line(metrics["outputs"].values()),
    ]


def run_hardware(args: argparse.Namespace) -> int:
    """``gripmpc hardware``: the controller over LCM in real time, or ``--replay`` of a recorded run.

    Returns:
        0 on a clean stop (Ctrl-C, SIGTERM or ``--duration``); 1 if the run ends faulted (stale wrench or a
        controller fault) or a replay differs.
    """
    import dataclasses as dc
    import signal

    import numpy as np

    from gripmpc.hardware.config import dump_hardware_config

    if args.replay is not None:
        return run_hardware_replay(args)
    scenario, config = scenario_and_hardware(args)
    if args.lcm:
        config = dc.replace(config, lcm_url=args.lcm)
    from pydrake.lcm import DrakeLcm

    from gripmpc.hardware import ControllerStation
    from gripmpc.hardware.loop import run_controller
    from gripmpc.sim.scenario import dump_scenario

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    written = {
        "scenario": str(dump_scenario(scenario, out / "scenario.yaml")),
        "hardware": str(dump_hardware_config(config, out / "hardware.yaml")),
    }
    lcm = DrakeLcm(config.lcm_url)
    station = ControllerStation(scenario, config, lcm, log_path=out / "controller.lcmlog")
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))  # a clean stop, as Ctrl-C
    print(f"controller: {config.lcm_url}, commands on {config.command_channel}", file=sys.stderr, flush=True)
    run_controller(
        station,
        lcm,
        duration=args.duration,
        should_stop=lambda: bool(stop),
        status_stream=None if args.quiet else sys.stderr,
    )
    np.savez_compressed(out / "signals.npz", **station.signals())
    written["signals"] = str(out / "signals.npz")
    written["log"] = str(out / "controller.lcmlog")
    written["metrics"] = str(out / "metrics.json")
    metrics = {**station.metrics(), "outputs": written}
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    if args.json:
        print_json(metrics)
    else:
        print("\n".join(hardware_summary(metrics)))
    return 1 if metrics["faulted"] else 0


def run_hardware_replay(args: argparse.Namespace) -> int:
    """``gripmpc hardware --replay DIR``: DIR's controller.lcmlog through a fresh controller with DIR's
    scenario.yaml and hardware.yaml; exit 0 if every command is reproduced exactly."""
    from gripmpc.hardware import load_hardware_config, replay_log
    from gripmpc.sim.scenario import load_scenario

    run_dir = args.replay
    scenario = load_scenario(run_dir / "scenario.yaml")
    config = load_hardware_config(run_dir / "hardware.yaml")
    result = replay_log(run_dir / "controller.lcmlog", scenario, config)
    same = result["identical"] == result["ticks"]
    if args.json:
        print_json(result)
    else:
        line = (
            f"replay of {run_dir / 'controller.lcmlog'}: {result['identical']} of {result['ticks']} commands "
        )
        line += (
            "reproduced exactly"
            if same
            else f"identical; first mismatch at tick {result['first_mismatch_tick']}"
        )
        print(line)
    return 0 if same else 1


def add_hardware_parser(commands) -> None:
    """``gripmpc hardware``."""
    hardware = commands.add_parser(
        "hardware", help="run the grip controller on a robot over LCM (WSG 50 and F/T messages), in real time"
    )
    hardware.add_argument("--lcm", metavar="URL", help="LCM URL (default: the hardware config's lcm_url)")
    hardware.add_argument("--duration", type=float, help="stop after this many seconds (default: Ctrl-C)")
    hardware.add_argument("--out", type=Path, default=Path("out/hardware"), help="output folder")
    hardware.add_argument(
        "--scenario",
        type=Path,
        metavar="NAME|FILE",
        help="scenario (shipped name or YAML) with the controller's settings",
    )
    hardware.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario field, or hardware.<field> of the hardware config (repeatable)",
    )
    add_hardware_options(hardware)
    hardware.add_argument(
        "--replay",
        type=Path,
        metavar="DIR",
        help="replay DIR/controller.lcmlog through a fresh controller and check its commands (offline)",
    )
    hardware.add_argument("--quiet", action="store_true", help="no status line")
    add_json_option(hardware, "metrics.json (with the paths written), or the replay's result")
    hardware.set_defaults(run=run_hardware)
