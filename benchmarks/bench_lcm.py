"""The controller over LCM: the memq:// handover against the in-process one, then latency and deadlines.

Usage:
    python benchmarks/bench_lcm.py [--duration S] [--scenario F] [--set KEY=VALUE ...] [--json OUT] [--check]

1. **Agreement.** The scenario (default: the built-in one) runs twice: in process (``gripmpc simulate``'s
   diagram) and over LCM, the controller station and the stand-in in one process on two ``memq://`` handles,
   one tick each in turn. Printed: both outcomes and the metrics side by side. Tolerance (stated, checked):
   same outcome; event times (release start, first taker / last giver contact) and the transfer time within
   one control tick (8.3 ms); max slip within 0.05 mm; no-slip margin within 0.2 N.
2. **Real time.** ``gripmpc simulate --as-hardware`` and ``gripmpc hardware`` as two processes over UDP
   multicast in a network namespace of their own (``ip netns``; loopback only, ``ttl=0``), for ``--duration``
   s of controller time (default 60; the stand-in simulates that long plus 1 s), each pinned to a core of
   its own (`hardware.cpus`) where there are two. Printed from the
   controller's metrics: wrench-to-command latency (a wrench message's arrival to the publish of the
   command that used it) median and p99, the tick's own wall time, deadline misses, stale wrench events.
   Skipped (with the reason) where namespaces cannot be made. Targets: p99 latency <= 2 ms, 0 deadline
   misses.
"""

import json
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

import numpy as np
from machine import BenchRun, bench_parser  # benchmarks/machine.py, beside this script
from targets import LCM_AGREEMENT_TOLERANCES as TOLERANCES
from targets import MAX_DEADLINE_MISSES, MAX_LATENCY_P99_US, Target

REPO = Path(__file__).resolve().parents[1]
URL = "udpm://239.255.76.67:7667?ttl=0"


def agreement(scenario_file, overrides: list[str]) -> dict:
    """Run the scenario in process and over memq://; the two metrics dicts and the comparison rows."""
    from pydrake.lcm import DrakeLcm

    from gripmpc.hardware import ControllerStation, HardwareConfig
    from gripmpc.hardware.loop import Link, run_lockstep
    from gripmpc.models import load_forecaster
    from gripmpc.sim import StandIn
    from gripmpc.sim.run import simulate
    from gripmpc.sim.scenario import load_scenario

    scenario = load_scenario(scenario_file, overrides=["output.replay=false", *overrides])
    forecaster = load_forecaster()
    in_process = simulate(scenario, tick_timing=False, forecaster=forecaster).metrics
    config = HardwareConfig(lcm_url="memq://")
    lc, lr = DrakeLcm("memq://"), DrakeLcm("memq://")
    station = ControllerStation(scenario.controller, config, lc, forecaster=forecaster)
    standin = StandIn(scenario, config, lr)
    run_lockstep(
        station,
        standin,
        up=Link(lr, lc, [config.wrench_channel, config.status_channel]),
        down=Link(lc, lr, [config.command_channel]),
        lcm_controller=lc,
        lcm_robot=lr,
    )
    over_lcm = standin.result()["metrics"]
    rows = []
    for key, tol in TOLERANCES.items():
        a, b = in_process.get(key), over_lcm.get(key)
        diff = None if a is None or b is None else abs(b - a)
        rows.append(
            (key, a, b, diff, tol, (a is None and b is None) or (diff is not None and diff <= tol + 1e-9))
        )
    return {"in_process": in_process, "over_lcm": over_lcm, "rows": rows}


def _ip(*args) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


def _cores() -> tuple[list[int], list[int]]:
    """CPUs for the stand-in and the controller: a core each, as on a robot whose control loop has its own
    (both may use all when there is only one)."""
    cpus = sorted(os.sched_getaffinity(0))
    return ([cpus[0]], [cpus[1]]) if len(cpus) >= 2 else (cpus, cpus)


def real_time(duration: float, scenario_file, overrides: list[str]) -> dict | str:
    """The two commands in a fresh network namespace; the controller's metrics and signals, or why not."""
    if shutil.which("ip") is None:
        return "no `ip` command"
    ns = f"gripmpc-bench-{uuid.uuid4().hex[:6]}"
    made = _ip("netns", "add", ns)
    if made.returncode != 0:
        return f"cannot create a network namespace: {made.stderr.strip()}"
    try:
        _ip("netns", "exec", ns, "ip", "link", "set", "lo", "up")
        _ip("netns", "exec", ns, "ip", "route", "add", "224.0.0.0/4", "dev", "lo")
        env = {**os.environ, "PYTHONPATH": str(REPO), "DRAKE_ALLOW_NETWORK": "lcm:package_map"}
        out = Path(tempfile.mkdtemp(prefix="bench_lcm_"))
        base = ["ip", "netns", "exec", ns, sys.executable, "-m", "gripmpc"]
        scenario = ["--scenario", str(scenario_file)] if scenario_file else []
        scenario += [arg for item in overrides for arg in ("--set", item)]
        robot_cpus, controller_cpus = _cores()
        robot = subprocess.Popen(
            [*base, "simulate", "--as-hardware", URL, "--out", str(out / "robot"), *scenario]
            + ["--set", "output.replay=false", "--set", f"simulation_duration={duration + 1.0}"]
            + ["--set", f"hardware.cpus={robot_cpus}"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        controller = subprocess.run(
            [*base, "hardware", "--lcm", URL, "--duration", str(duration), "--out", str(out / "controller")]
            + [*scenario, "--quiet", "--set", f"hardware.cpus={controller_cpus}"],
            env=env,
            capture_output=True,
            text=True,
            timeout=duration * 5 + 120,
        )
        robot.communicate(timeout=duration * 5 + 120)
        if controller.returncode not in (0, 1):
            return f"gripmpc hardware failed: {controller.stderr[-1000:]}"
        metrics = json.loads((out / "controller" / "metrics.json").read_text())
        signals = dict(np.load(out / "controller" / "signals.npz"))
        robot_metrics = json.loads((out / "robot" / "metrics.json").read_text())
        return {"metrics": metrics, "signals": signals, "robot": robot_metrics, "out": str(out)}
    finally:
        _ip("netns", "del", ns)


def _cell(value, width: int) -> str:
    return f"{value:{width}.4f}" if value is not None else f"{'-':>{width}}"


def main(argv=None) -> int:
    parser = bench_parser(__doc__)
    parser.add_argument("--duration", type=float, default=60.0, help="real-time run length [s] (default 60)")
    parser.add_argument("--scenario", type=Path, help="scenario YAML (default: the built-in one)")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override for both halves and the in-process run, e.g. mpc.solver=daqp",
    )
    args = parser.parse_args(argv)
    run = BenchRun(args, argv)

    a = agreement(args.scenario, args.set)
    outcomes = a["in_process"]["outcome"], a["over_lcm"]["outcome"]
    print(f"\n1. agreement: outcome in process {outcomes[0]!r}, over memq {outcomes[1]!r}")
    print(f"{'metric':<24}{'in process':>12}{'over LCM':>12}{'|diff|':>10}{'tolerance':>11}  ok")
    for key, x, y, diff, tol, ok in a["rows"]:
        print(f"{key:<24}{_cell(x, 12)}{_cell(y, 12)}{_cell(diff, 10)}{tol:11.4f}  {ok}")
    targets = [
        Target("same outcome", float(a["in_process"]["outcome"] == a["over_lcm"]["outcome"]), ">=", 1.0),
        Target("metrics within tolerance", float(sum(r[-1] for r in a["rows"])), ">=", len(a["rows"])),
    ]
    report = {
        "agreement": {"rows": a["rows"], "outcomes": [a["in_process"]["outcome"], a["over_lcm"]["outcome"]]}
    }

    rt = real_time(args.duration, args.scenario, args.set)
    if isinstance(rt, str):
        print(f"\n2. real time: skipped ({rt})")
        report["real_time_skipped"] = rt
    else:
        m, s = rt["metrics"], rt["signals"]
        tick = s["tick_us"]
        lat = m["wrench_to_command_latency_us"]
        print(f"\n2. real time, two processes over udpm in a network namespace, {m['duration_s']:.1f} s:")
        print(f"   stand-in outcome {rt['robot']['outcome']!r} ({rt['robot']['reason']})")
        print(f"{'figure':<44}{'median':>10}{'p99':>10}")
        print(f"{'wrench -> command latency [µs]':<44}{lat['median']:10.0f}{lat['p99']:10.0f}")
        print(f"{'tick wall time [µs]':<44}{np.median(tick):10.0f}{np.percentile(tick, 99):10.0f}")
        print(f"deadline misses: {m['deadline_misses']} of {m['ticks']} ticks")
        print(f"stale wrench events: {m['stale_wrench_events']}; wrench messages: {m['wrench_messages']}")
        targets += [
            Target("latency p99", lat["p99"], "<=", MAX_LATENCY_P99_US, "µs"),
            Target("deadline misses", float(m["deadline_misses"]), "<=", MAX_DEADLINE_MISSES),
        ]
        report["real_time"] = {k: v for k, v in m.items() if k != "outputs"} | {
            "robot_outcome": rt["robot"]["outcome"]
        }
    report["duration_s"] = args.duration
    return run.finish(report, targets)


if __name__ == "__main__":
    raise SystemExit(main())
