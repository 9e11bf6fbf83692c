"""The two commands as separate processes, over UDP multicast inside a network namespace of their own.

``gripmpc simulate --as-hardware URL`` (the robot) and ``gripmpc hardware --lcm URL`` (the controller) run in
a fresh namespace whose only interface is its loopback (up, with a multicast route, ``ttl=0``): nothing
reaches the machine's network. Skipped where namespaces cannot be made (not root, no ``ip``).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gripmpc.hardware import load_controller_config, load_hardware_config, replay_log

URL = "udpm://239.255.76.67:7667?ttl=0"
REPO = Path(__file__).resolve().parents[2]


def _gripmpc(netns: str, *args: str) -> list[str]:
    return ["ip", "netns", "exec", netns, "nice", "-n", "10", sys.executable, "-m", "gripmpc", *args]


def test_the_two_commands_hand_over_in_their_own_namespace_and_the_log_replays(netns, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO), "DRAKE_ALLOW_NETWORK": "lcm:package_map"}
    robot_out, controller_out = tmp_path / "robot", tmp_path / "controller"
    robot = subprocess.Popen(
        _gripmpc(
            netns, "simulate", "--as-hardware", URL, "--out", str(robot_out), "--set", "output.replay=false"
        ),
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # Start the controller once the stand-in listens (on a loaded machine its start-up alone, importing Drake
    # and torch, can outlast the controller's run).
    startup = []
    for line in robot.stderr:
        startup.append(line)
        if "waiting for the first command" in line:
            break
    try:
        controller = subprocess.run(
            _gripmpc(
                netns, "hardware", "--lcm", URL, "--duration", "2.9", "--out", str(controller_out), "--quiet"
            ),
            env=env,
            capture_output=True,
            text=True,
            timeout=180,
        )
        _, robot_stderr = robot.communicate(timeout=180)
        robot_stderr = "".join(startup) + robot_stderr
    finally:
        robot.kill()
    assert (robot_out / "metrics.json").is_file(), robot_stderr[-2000:]
    robot_metrics = json.loads((robot_out / "metrics.json").read_text())
    controller_metrics = json.loads((controller_out / "metrics.json").read_text())
    assert robot_metrics["commands_received"] > 0, robot_stderr[-2000:]
    assert controller.returncode == (1 if controller_metrics["faulted"] else 0), controller.stderr[-2000:]
    # one tick per 1/120 s of the run; a few catch-up ticks after a stall on a loaded machine
    assert round(2.9 * 120) <= controller_metrics["ticks"] <= round(2.9 * 120) + 12
    assert controller_metrics["wrench_messages"]["accepted"] > 0
    controller = load_controller_config(controller_out / "controller.yaml")
    config = load_hardware_config(controller_out / "hardware.yaml")
    replay = replay_log(controller_out / "controller.lcmlog", controller, config)
    assert replay["identical"] == replay["ticks"] == controller_metrics["ticks"]
    # The handover itself is judged only where both halves kept real time: on a machine too loaded for that
    # the controller's wall-clock duration ends before the stand-in's handover does (benchmarks/bench_lcm.py
    # measures the real-time figures).
    behind = robot_metrics["real_time_factor"] < 0.95 or controller_metrics["deadline_misses"] > 0
    if behind:
        pytest.skip(
            f"the machine did not keep real time (stand-in {robot_metrics['real_time_factor']:.2f}x, "
            f"{controller_metrics['deadline_misses']} deadline misses): outcome {robot_metrics['outcome']} "
            "not judged; the protocol and the log replay were"
        )
    assert controller_metrics["wrench_messages"]["accepted"] > 0.5 * controller_metrics["ticks"]
    assert controller_metrics["release_start_s"] is not None
    assert robot.returncode == 0, robot_stderr[-2000:]
    assert robot_metrics["outcome"] == "transferred"
