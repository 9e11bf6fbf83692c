"""``gripmpc hardware``: the grip controller on a robot over LCM (WSG 50 and F/T messages), in real time, or
``--replay`` of a recorded run through a fresh controller."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gripmpc.cli.catalog import resolve_named_file, scenario_folder, shipped_scenarios
from gripmpc.cli.common import add_json_option, print_json, wrote_line
from gripmpc.cli.simulate import add_hardware_options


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


def controller_and_hardware(args: argparse.Namespace):
    """The controller config and the hardware config of ``gripmpc hardware``: the ``controller`` part of
    ``--scenario`` (a shipped name or a file) with the ``controller.<field>`` and ``baton.mu`` ``--set``
    items on top, and the :class:`gripmpc.hardware.HardwareConfig` with the ``hardware.<field>`` ones. Reads
    nothing of the simulation (:func:`gripmpc.hardware.config.load_controller_config`)."""
    from gripmpc.hardware.config import load_controller_config, load_hardware_config

    mine = [item[len("hardware.") :] for item in args.set if item.startswith("hardware.")]
    rest = [item for item in args.set if not item.startswith("hardware.")]
    scenario = None
    if args.scenario is not None:
        scenario = resolve_named_file(args.scenario, "scenario", scenario_folder(), shipped_scenarios())
    return load_controller_config(scenario, overrides=rest), load_hardware_config(
        args.hardware_config, overrides=mine
    )


def run_hardware(args: argparse.Namespace) -> int:
    """``gripmpc hardware``: the controller over LCM in real time, or ``--replay`` of a recorded run.

    Returns:
        0 on a clean stop (Ctrl-C, SIGTERM or ``--duration``); 1 if the run ends faulted (stale wrench or a
        controller fault) or a replay differs.
    """
    import dataclasses as dc
    import signal

    import numpy as np

    from gripmpc.hardware.config import dump_controller_config, dump_hardware_config

    if args.replay is not None:
        return run_hardware_replay(args)
    controller, config = controller_and_hardware(args)
    if args.lcm:
        config = dc.replace(config, lcm_url=args.lcm)
    from pydrake.lcm import DrakeLcm

    from gripmpc.hardware import ControllerStation
    from gripmpc.hardware.loop import run_controller

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    written = {
        "controller": str(dump_controller_config(controller, out / "controller.yaml")),
        "hardware": str(dump_hardware_config(config, out / "hardware.yaml")),
    }
    lcm = DrakeLcm(config.lcm_url)
    station = ControllerStation(controller, config, lcm, log_path=out / "controller.lcmlog")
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
    controller.yaml and hardware.yaml; exit 0 if every command is reproduced exactly."""
    from gripmpc.hardware import load_controller_config, load_hardware_config, replay_log

    run_dir = args.replay
    controller = load_controller_config(run_dir / "controller.yaml")
    config = load_hardware_config(run_dir / "hardware.yaml")
    result = replay_log(run_dir / "controller.lcmlog", controller, config)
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
        help="scenario (shipped name or YAML) whose controller part (controller.*, and baton.mu) to run",
    )
    hardware.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a controller field (controller.<field>, baton.mu; the simulation's fields are "
        "passed over), or hardware.<field> of the hardware config (repeatable)",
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
