"""gripmpc's release detector, learned grip forecaster and grip MPC in a diagram of your own.

No scene, no simulated person: the wrist wrench comes from a source of your own (here a C++
``TrajectorySource`` playing a 0.5 kg object that a taker takes over 0.5 s, with sensor noise; on a robot,
your F/T driver) and the grip command goes to an actuator of your own (here the gripper model as a C++
discrete ``LinearSystem``, built from gripmpc's python-control model; on a robot, your gripper driver).
The three gripmpc systems are wired by port name, as in any Drake diagram:

    wrench ──► ReleaseTrigger ──release──► GripForcePredictor ──grip_force_reference──► GripController
      └──────────────────────────────────────────┴──────────────────────────────────────────┘ │
                          actuator (LinearSystem) ◄──────────────grip_force_command───────────┘
                              └──grip_force_measured──► GripController

It prints when release started, when the controller let go, and the lowest margin of the command over the
no-slip grip while the giver still held the object.

Examples:
    python examples/own_diagram.py
    python examples/own_diagram.py --mass 1.2 --mu 0.6
"""

import argparse

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from gripmpc.control import GripMPCConfig, grip_actuator
from gripmpc.systems import GripController, GripForcePredictor, ReleaseTrigger

RATE_HZ = 120.0  # the wrist sensor's rate and the controller's [Hz]
HOLD_GRIP = 20.0  # the giver's grip [N] per finger before release


def wrist_wrench(mass: float, *, take_start: float = 1.0, take_duration: float = 0.5, seed: int = 0):
    """(6, n) wrist wrench [N, N m] in the gripper frame G (z up) at 120 Hz over 3 s, and its times [s]: the
    object's weight, the share the giver carries falling from 1 to 0 from ``take_start``, the taker's pull,
    0.1 N noise."""
    t = np.arange(0.0, 3.0, 1.0 / RATE_HZ)
    share = np.clip(1.0 - (t - take_start) / take_duration, 0.0, 1.0)
    wrench = np.zeros((6, t.size))
    wrench[2] = mass * 9.81 * share  # the load the jaws carry, up in G
    # The taker pulls towards itself (+x_G) while it takes: the jaws hold the object back (-x_G).
    wrench[0] = -1.5 * np.sin(np.pi * np.clip((t - take_start) / take_duration, 0, 1))
    wrench[:3] += np.random.default_rng(seed).normal(0.0, 0.1, (3, t.size))
    return t, wrench


def build(mass: float, mu: float):
    """The diagram and the loggers of command, status and release."""
    builder = DiagramBuilder()
    t, wrench = wrist_wrench(mass)
    sensor = builder.AddNamedSystem(
        "wrist_sensor", TrajectorySource(PiecewisePolynomial.ZeroOrderHold(t, wrench))
    )
    mpc = GripMPCConfig(mu=mu)  # the default solver: DAQP for this parallel jaw
    trigger = builder.AddNamedSystem("release_trigger", ReleaseTrigger())
    predictor = builder.AddNamedSystem("grip_force_predictor", GripForcePredictor())
    controller = builder.AddNamedSystem("grip_controller", GripController(mpc, initial_grip=HOLD_GRIP))
    lag = grip_actuator(mpc.dt, mpc.actuator_bandwidth_hz, mpc.actuator_damping)  # python-control, discrete
    x0 = np.linalg.solve(np.eye(lag.nstates) - lag.A, lag.B[:, 0] * HOLD_GRIP)  # at rest at the hold grip
    actuator = builder.AddNamedSystem("actuator", LinearSystem(lag.A, lag.B, lag.C, lag.D, mpc.dt))

    wrench_port = sensor.get_output_port()
    builder.Connect(wrench_port, trigger.GetInputPort("wrench"))
    builder.Connect(wrench_port, predictor.GetInputPort("wrench"))
    builder.Connect(wrench_port, controller.GetInputPort("wrench"))
    builder.Connect(trigger.GetOutputPort("release"), predictor.GetInputPort("release"))
    builder.Connect(trigger.GetOutputPort("release"), controller.GetInputPort("release"))
    builder.Connect(
        predictor.GetOutputPort("grip_force_reference"), controller.GetInputPort("grip_force_reference")
    )
    builder.Connect(controller.GetOutputPort("grip_force_command"), actuator.get_input_port())
    builder.Connect(actuator.get_output_port(), controller.GetInputPort("grip_force_measured"))

    logs = {}
    for name, port in (
        ("command", controller.GetOutputPort("grip_force_command")),
        ("status", controller.GetOutputPort("status")),
        ("release", trigger.GetOutputPort("release")),
    ):
        logs[name] = builder.AddNamedSystem(f"{name}_log", VectorLogSink(port.size(), 1.0 / RATE_HZ))
        builder.Connect(port, logs[name].get_input_port())
    diagram = builder.Build()
    return diagram, actuator, x0, logs


def run(mass: float = 0.5, mu: float = 0.5) -> dict:
    """Simulate 3 s. Returns release and let-go times [s], the command's lowest margin [N] over the no-slip
    grip (the controller's own floor) while it held, and the logs at 120 Hz: ``t`` [s], ``command`` [N],
    ``floor`` [N], ``release`` and ``let_go`` (0/1)."""
    diagram, actuator, x0, logs = build(mass, mu)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    actuator.GetMyMutableContextFromRoot(context).SetDiscreteState(x0)
    simulator.AdvanceTo(3.0)
    log = {name: sink.FindLog(context) for name, sink in logs.items()}
    t = log["command"].sample_times()
    command = log["command"].data()[0]
    floor, let_go = log["status"].data()[1], log["status"].data()[7]
    release = log["release"].data()[0]
    held = let_go < 0.5
    return {
        "release_s": float(t[np.argmax(release > 0.5)]) if release.max() > 0.5 else None,
        "let_go_s": float(t[np.argmax(let_go > 0.5)]) if let_go.max() > 0.5 else None,
        "margin_n": float(np.min(command[held] - floor[held])),
        **{"t": t, "command": command, "floor": floor, "release": release, "let_go": let_go},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--mass", type=float, default=0.5, help="the object's mass [kg] (default 0.5)")
    parser.add_argument("--mu", type=float, default=0.5, help="pad friction coefficient (default 0.5)")
    args = parser.parse_args(argv)
    result = run(args.mass, args.mu)
    print(f"release started at {result['release_s']} s; let go at {result['let_go_s']} s")
    print(f"lowest command above the no-slip grip while holding: {result['margin_n']:+.2f} N")
    return 0 if result["let_go_s"] is not None and result["margin_n"] >= -1e-6 else 1


if __name__ == "__main__":
    raise SystemExit(main())
