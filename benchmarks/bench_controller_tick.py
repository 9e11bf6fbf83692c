"""Per-tick wall time of the 120 Hz grip-control systems: predictor update + controller update.

Usage:
    python benchmarks/bench_controller_tick.py [--checkpoint PT] [--repeats R] [--solver daqp|osqp]
                                               [--json OUT] [--check]

The real Handovers@RPL sample handover (tests/fixtures) is replayed as the wrist wrench a robot giver would
read (0.8 kg hold, frame G), R times with fresh contexts, through ReleaseTrigger -> GripForcePredictor ->
GripController, each updated with ``EvalUniquePeriodicDiscreteUpdate`` + ``SetDiscreteState`` (what the
Simulator does per event, without the diagram's scheduling). The grip actuator is the MPC's own model in
numpy. Warm-up ticks (the first 20 of each replay) are dropped. Rows (µs per tick, median and p99):

    predictor              GripForcePredictor update (two LSTM lanes before release, one after)
    controller             GripController update (observer + GripMPC.solve + state writes)
    predictor + controller the tick the target is about (p99 <= 1 ms; --check exits 1 when missed)
    trigger                ReleaseTrigger update (for completeness)
    GripMPC.solve alone    the solver call inside the controller, from GripPlan.solve_time_s
    ... CPU                the same tick in thread CPU time (time.thread_time): the tick's cost without the
                           waits a loaded machine adds to wall time (a less load-sensitive p99)
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from machine import BenchRun, bench_parser  # benchmarks/machine.py, beside this script
from targets import MAX_TICK_P99_US, Target

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SAMPLE = ROOT / "tests" / "fixtures" / "handovers_rpl_sample" / "handover_sample"
WARMUP = 20


def recorded_wrench() -> np.ndarray:
    """(T, 6) wrist wrench in G from the sample handover (see tests/systems/test_reuse.py)."""
    from gripmpc.data.handover import giver_hold_tare
    from gripmpc.systems.frames import wrist_wrench

    def read(name):
        return np.loadtxt(SAMPLE / name, delimiter=",", skiprows=1)

    interaction = read("Wrench_interaction_saved.csv")
    taker = -read("Wrench_taker_saved.csv")[:, 2]
    hold_end = int(np.argmax(taker[260:] > 1.0)) + 260
    hold = np.array([0.0, 0.0, 0.8 * 9.81, 0.0, 0.0, 0.0])
    return wrist_wrench(interaction[260:600] - giver_hold_tare(interaction, hold_end), hold)


def replay(wrench, trigger, predictor, controller) -> dict[str, np.ndarray]:
    """One replay with fresh contexts; per-tick wall times [s] of each update (warm-up dropped)."""
    ct, cp, cc = (s.CreateDefaultContext() for s in (trigger, predictor, controller))
    act = controller.mpc.actuator
    A, B, C = np.asarray(act.A), np.asarray(act.B)[:, 0], np.asarray(act.C)[0]
    x = controller.mpc.state_from_grip(20.0)
    clock, cpu = time.perf_counter, time.thread_time
    times = {
        "trigger": [],
        "predictor": [],
        "controller": [],
        "solve": [],
        "predictor cpu": [],
        "controller cpu": [],
    }
    release_port, reference_port = (
        trigger.GetOutputPort("release"),
        predictor.GetOutputPort("grip_force_reference"),
    )
    plan_port = controller.GetOutputPort("plan")
    for w in wrench:
        release = release_port.Eval(ct).copy()
        reference = reference_port.Eval(cp).copy()
        trigger.GetInputPort("wrench").FixValue(ct, w)
        predictor.GetInputPort("wrench").FixValue(cp, w)
        predictor.GetInputPort("release").FixValue(cp, release)
        controller.GetInputPort("wrench").FixValue(cc, w)
        controller.GetInputPort("grip_force_reference").FixValue(cc, reference)
        controller.GetInputPort("grip_force_measured").FixValue(cc, [C @ x])
        for name, system, context in (
            ("trigger", trigger, ct),
            ("predictor", predictor, cp),
            ("controller", controller, cc),
        ):
            t0, c0 = clock(), cpu()
            context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
            c1, t1 = cpu(), clock()
            times[name].append(t1 - t0)
            if name != "trigger":
                times[f"{name} cpu"].append(c1 - c0)
        times["solve"].append(plan_port.Eval(cc).plan.solve_time_s)
        u = controller.GetOutputPort("grip_force_command").Eval(cc)[0]
        x = A @ x + B * u
    return {k: np.asarray(v[WARMUP:]) for k, v in times.items()}


def main(argv: list[str] | None = None) -> int:
    parser = bench_parser(__doc__)
    parser.add_argument("--checkpoint", help="forecaster checkpoint (default: the shipped forecaster.npz)")
    parser.add_argument("--repeats", type=int, default=3, help="replays of the sample handover (default 3)")
    parser.add_argument(
        "--solver", choices=("osqp", "daqp"), default="osqp", help="GripMPCConfig.solver (default osqp)"
    )
    args = parser.parse_args(argv)

    from gripmpc.control import GripMPCConfig
    from gripmpc.systems.controller import GripController
    from gripmpc.systems.predictor import GripForcePredictor, PredictorConfig
    from gripmpc.systems.release import ReleaseTrigger

    run = BenchRun(args, argv, threads=1)
    wrench = recorded_wrench()
    trigger, predictor, controller = (
        ReleaseTrigger(),
        GripForcePredictor(PredictorConfig(checkpoint=args.checkpoint)),
        GripController(GripMPCConfig(solver=args.solver), initial_grip=20.0),
    )
    runs = [replay(wrench, trigger, predictor, controller) for _ in range(args.repeats)]
    t = {k: np.concatenate([r[k] for r in runs]) for k in runs[0]}
    t["predictor + controller"] = t["predictor"] + t["controller"]
    t["predictor + controller cpu"] = t["predictor cpu"] + t["controller cpu"]
    rows = [
        ("predictor", t["predictor"]),
        ("controller", t["controller"]),
        ("predictor + controller", t["predictor + controller"]),
        ("trigger", t["trigger"]),
        ("GripMPC.solve alone", t["solve"]),
        ("predictor + controller CPU", t["predictor + controller cpu"]),
    ]
    print(
        f"{len(wrench)} ticks per replay x {args.repeats} replays, first {WARMUP} of each dropped; "
        f"MPC solver {args.solver}"
    )
    print(f"{'update':<26}{'median µs':>11}{'p99 µs':>9}{'max µs':>9}")
    for name, v in rows:
        print(f"{name:<26}{np.median(v) * 1e6:11.0f}{np.percentile(v, 99) * 1e6:9.0f}{v.max() * 1e6:9.0f}")
    p99_us = float(np.percentile(t["predictor + controller"], 99) * 1e6)
    targets = [Target("predictor + controller p99 (wall)", p99_us, "<=", MAX_TICK_P99_US, "µs")]
    figures = {
        "solver": args.solver,
        "ticks": int(len(t["predictor"])),
        "us": {
            name: {
                "median": float(np.median(v) * 1e6),
                "p99": float(np.percentile(v, 99) * 1e6),
                "max": float(v.max() * 1e6),
            }
            for name, v in rows
        },
    }
    return run.finish(figures, targets)


if __name__ == "__main__":
    raise SystemExit(main())
