"""Benchmark: real-time factor of the nominal 3 s closed-loop handover, and the 120 Hz controller tick.

Runs the default scenario headless (no Meshcat) ``--runs`` times after one warm-up run, and reports the
real-time factor (simulated s per wall s, AdvanceTo only; also per CPU s of this process, which depends
less on other load) and the controller tick (release trigger +
predictor + MPC controller updates, replayed on each run's logged inputs) median and p99.

The same command also times the plant alone, ``--runs`` times: the same plant at the same step, its inputs
from C++ constant sources (the giver's fingers squeezing ``hold_grip``, the taker's hand held at its start),
no Python system, so the baton stays held by the giver's eight pad contacts. That is the ceiling of the
closed loop's real-time factor at this plant step, whatever the Python systems cost. To show that the
ceiling is the physics the closed loop simulates, it also times the plant replaying the closed loop's own
inputs (recorded at every plant step in one untimed run, then fed from C++ zero-order-hold trajectory
sources): the taker's grasp, the transfer and the carry, no Python system; the replayed baton ends where the
closed loop's did (the distance is printed). And it times that replay beside as many Python systems as the
closed loop has, each doing nothing at 120 Hz: what the framework charges for Python systems before they do
any work (per system and plant step, and as a ceiling against the plant alone). Closed-loop runs, plant-alone
runs and the replays alternate, so a change of the machine's speed during the command moves them all.

Then one more closed-loop run says where its time goes, by wall clock and with no profiler in the way: each
Python system's callbacks (their exclusive time, by class: ``callback_times.py``), the rest Drake's C++,
and of that the physics (the replay's median) and what is left: the framework's event dispatch, the C++
primitives and the loggers. From these it gives closed loop / plant alone if every Python callback cost
nothing (physics / Drake's C++ of the run, times plant replaying / plant alone): the most that making the
Python cheaper could reach, with the same systems in the diagram.

Targets (benchmarks/targets.py), judged by a ratio measured in this run because this machine's absolute
speed drifts: closed-loop real-time factor >= 0.8x the plant alone's (medians), tick p99 <= 1 ms.
``--check`` exits 1 when one is missed.

``--profile`` adds where the time of one run's AdvanceTo goes, by cProfile's own time per function grouped
by where it lives: the plant (Drake's C++ under AdvanceTo: the SAP contact solve, contact detection, the
framework's event dispatch and the loggers, which cProfile cannot tell apart), each Python system's module,
the MPC, the forecaster, and the C++ that the Python systems call (port Eval, state access). cProfile slows
Python calls more than C++, so the Python shares are upper bounds; for the native split (SAP vs contact
pairs vs framework) sample with py-spy and pass its raw output to ``--split-py-spy``:

    python benchmarks/bench_handover.py [--runs 3] [--set key=value ...] [--json OUT] [--check] [--profile]
    py-spy record --native -r 500 -f raw -o out/spy.txt -- python benchmarks/bench_handover.py --runs 3
    python benchmarks/bench_handover.py --split-py-spy out/spy.txt
"""

import collections
import cProfile
import pstats
import re
import sys
import time
from pathlib import Path

import numpy as np
from callback_times import CallbackTimes  # benchmarks/callback_times.py, beside this script
from machine import BenchRun, bench_parser, machine_line
from targets import MAX_TICK_P99_US, MIN_CLOSED_LOOP_TO_PLANT, Target

_PLANT = "plant + framework + loggers (Drake C++ under AdvanceTo)"


def _where(filename: str, function: str) -> str:
    """The group of one profiled function (see the module docstring)."""
    if "AdvanceTo" in function:
        return _PLANT
    if "pydrake" in function:
        return "Drake C++ called from Python systems (Eval, state access)"
    match = re.search(r"gripmpc/(systems|control|models)/(\w+)\.py", filename)
    if match:
        package, module = match.groups()
        if package == "systems":
            return f"Python system: systems/{module}.py"
        return "MPC (gripmpc.control)" if package == "control" else "forecaster (gripmpc.models)"
    if "osqp" in function or "daqp" in function or "/osqp/" in filename:
        return "MPC (gripmpc.control)"
    if "torch" in filename or "torch" in function:
        return "forecaster (gripmpc.models)"
    return "numpy, scipy and Python built-ins (called by the systems)"


def profile_run(scenario) -> tuple[list[tuple[str, float]], float]:
    """(group, seconds) of one run's AdvanceTo under cProfile, largest first; and its total [s]."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    from gripmpc.sim.diagram import build_handover_diagram

    handles = build_handover_diagram(scenario)
    simulator = Simulator(handles.diagram, handles.create_context())
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    simulator.Initialize()
    profiler = cProfile.Profile()
    start = time.perf_counter()
    profiler.runcall(simulator.AdvanceTo, scenario.simulation_duration)
    total = time.perf_counter() - start
    groups: dict[str, float] = collections.defaultdict(float)
    for (filename, _, function), (_, _, own, _, _) in pstats.Stats(profiler).stats.items():
        groups[_where(filename, function)] += own
    # AdvanceTo itself is called from C (runcall), so cProfile records no entry for it: its own time is the
    # rest of the wall time, the C++ that no Python function called.
    groups[_PLANT] += max(total - sum(groups.values()), 0.0)
    return sorted(groups.items(), key=lambda item: -item[1]), total


def plant_alone(scenario) -> tuple[float, float]:
    """Wall time [s] of ``scenario.simulation_duration`` s of the scenario's plant alone (see the module
    docstring), and how far [mm] the held baton sank in the giver's fingers meanwhile."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from gripmpc.sim.diagram import add_handover_plant
    from gripmpc.sim.scene import set_baton_mass_properties

    builder = DiagramBuilder()
    plant, _, scene = add_handover_plant(builder, scenario)
    grip = scenario.controller.hold_grip
    ports = {
        plant.get_actuation_input_port(scene.giver): [-grip, grip],
        plant.get_actuation_input_port(scene.taker): np.zeros(plant.num_actuated_dofs(scene.taker)),
        plant.get_desired_state_input_port(scene.taker): plant.GetPositionsAndVelocities(
            plant.CreateDefaultContext(), scene.taker
        ),
    }
    for port, value in ports.items():
        source = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
        builder.Connect(source.get_output_port(), port)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    set_baton_mass_properties(
        plant,
        plant.GetMyMutableContextFromRoot(context),
        scene,
        mass=scenario.baton.mass,
        radius=scenario.baton.radius,
        length=scenario.baton.length,
    )
    plant_context = plant.GetMyContextFromRoot(context)
    height = plant.EvalBodyPoseInWorld(plant_context, scene.baton_body).translation()[2]
    simulator = Simulator(diagram, context)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(scenario.simulation_duration)
    wall = time.perf_counter() - start
    sunk = height - plant.EvalBodyPoseInWorld(plant_context, scene.baton_body).translation()[2]
    return wall, 1e3 * float(sunk)


def recorded_plant_inputs(scenario) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """The closed loop's plant inputs at every plant step, from one untimed run of ``scenario``.

    Returns:
        (times (n,) [s], the giver's actuation, the taker's actuation and the taker's desired state, each
        (n, size), as the plant read them at each step; the baton's final position (3,) in W [m]).
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    from gripmpc.sim.diagram import build_handover_diagram

    handles = build_handover_diagram(scenario)
    context = handles.create_context()
    simulator = Simulator(handles.diagram, context)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    simulator.Initialize()
    plant, scene = handles.plant, handles.scene
    plant_context = plant.GetMyContextFromRoot(context)
    ports = _plant_input_ports(plant, scene)
    dt = plant.time_step()
    times = dt * np.arange(round(scenario.simulation_duration / dt))
    inputs = [np.empty((times.size, port.size())) for port in ports]
    for k, t in enumerate(times):
        simulator.AdvanceTo(t)  # the events at t are still to run: the inputs the step at t reads
        for values, port in zip(inputs, ports, strict=True):
            values[k] = port.Eval(plant_context)
    simulator.AdvanceTo(scenario.simulation_duration)
    end = plant.EvalBodyPoseInWorld(plant_context, scene.baton_body).translation()
    return times, inputs, end


def _plant_input_ports(plant, scene) -> list:
    """The plant's inputs that the closed loop drives: giver actuation, taker actuation and desired state."""
    return [
        plant.get_actuation_input_port(scene.giver),
        plant.get_actuation_input_port(scene.taker),
        plant.get_desired_state_input_port(scene.taker),
    ]


def plant_replaying(
    scenario, times: np.ndarray, inputs: list[np.ndarray], idle_python_systems: int = 0
) -> tuple[float, np.ndarray]:
    """Wall time [s] of the scenario's plant alone replaying the closed loop's recorded inputs (C++
    zero-order-hold trajectory sources, no Python system): the physics the closed loop simulates, the
    taker's grasp and carry included. Also the baton's final position (3,) in W [m].

    With ``idle_python_systems`` = n, n Python systems that do nothing sit beside it (``_idle_system``):
    what the framework charges for Python systems before they do any work."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from gripmpc.sim.diagram import add_handover_plant
    from gripmpc.sim.scene import set_baton_mass_properties

    builder = DiagramBuilder()
    plant, _, scene = add_handover_plant(builder, scenario)
    breaks = np.append(times, scenario.simulation_duration)
    for port, values in zip(_plant_input_ports(plant, scene), inputs, strict=True):
        held = PiecewisePolynomial.ZeroOrderHold(breaks, np.vstack([values, values[-1]]).T)
        builder.Connect(builder.AddSystem(TrajectorySource(held)).get_output_port(), port)
    for _ in range(idle_python_systems):
        builder.AddSystem(_idle_system())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    b = scenario.baton
    set_baton_mass_properties(plant, plant_context, scene, mass=b.mass, radius=b.radius, length=b.length)
    simulator = Simulator(diagram, context)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(scenario.simulation_duration)
    wall = time.perf_counter() - start
    return wall, plant.EvalBodyPoseInWorld(plant_context, scene.baton_body).translation()


def _idle_system():
    """A Python LeafSystem that does nothing, at the control rate: one discrete state and a periodic update
    at 120 Hz that changes nothing (as the closed loop's Python systems are declared, without their work)."""
    from pydrake.systems.framework import LeafSystem

    from gripmpc.data.handover import RATE_HZ

    class IdleSystem(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareDiscreteState(1)
            self.DeclarePeriodicDiscreteUpdateEvent(1.0 / RATE_HZ, 0.0, self._update)

        def _update(self, context, discrete_state):
            pass

    return IdleSystem()


def python_systems(scenario) -> int:
    """How many Python LeafSystems the scenario's closed-loop diagram holds (at any depth)."""
    from pydrake.systems.framework import Diagram

    from gripmpc.sim.diagram import build_handover_diagram

    def leaves(diagram):
        for system in diagram.GetSystems():
            yield from leaves(system) if isinstance(system, Diagram) else [system]

    diagram = build_handover_diagram(scenario).diagram
    return sum(not type(s).__module__.startswith("pydrake") for s in leaves(diagram))


def split_py_spy(path: Path) -> list[tuple[str, float]]:
    """(group, share) of the samples under AdvanceTo in a ``py-spy record --native -f raw`` file."""
    groups: dict[str, int] = collections.defaultdict(int)
    for line in path.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        frames = stack.split(";")
        inside = [i for i, frame in enumerate(frames) if "AdvanceTo" in frame]
        if not inside:
            continue
        below = frames[inside[0] + 1 :]
        module = next((m.group(1) for f in below if (m := re.search(r"\((gripmpc/[\w/]+)\.py:", f))), None)
        text = ";".join(below)
        if module is not None:
            group = f"Python: {module.removeprefix('gripmpc/')}.py (with what it calls)"
        elif "EvalDiscreteContactPairs" in text:
            group = "plant: contact detection and pairs"
        elif "SapSolver<double>::" in text or "SapModel<double>::" in text:
            group = "plant: SAP solve"
        elif "SapDriver" in text or "DiscreteUpdateManager" in text or "multibody" in text:
            group = "plant: SAP problem set-up (free motion, mass matrix, constraints)"
        elif "VectorLogSink" in text:
            group = "loggers"
        else:
            group = "framework (events, witness queries, caching)"
        groups[group] += int(count)
    total = sum(groups.values())
    if not total:
        raise ValueError(f"{path}: no samples under AdvanceTo (record with py-spy --native -f raw)")
    return sorted(((g, n / total) for g, n in groups.items()), key=lambda item: -item[1])


def callback_split(scenario) -> tuple[list[tuple[str, float, int]], float]:
    """Where one closed-loop run's AdvanceTo goes, by wall clock: (system class, seconds, calls) of each
    Python system's callbacks (exclusive, see ``callback_times.py``), largest first; and the AdvanceTo's
    wall time [s]. The rest of it is Drake's C++."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    from gripmpc.sim.diagram import build_handover_diagram

    with CallbackTimes() as times:
        handles = build_handover_diagram(scenario)
    simulator = Simulator(handles.diagram, handles.create_context())
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    simulator.Initialize()
    times.reset()  # the initialization's calls are not the loop's
    start = time.perf_counter()
    simulator.AdvanceTo(scenario.simulation_duration)
    return times.rows(), time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = bench_parser(__doc__)
    parser.add_argument("--runs", type=int, default=3, help="timed runs after one warm-up run (default 3)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    parser.add_argument("--profile", action="store_true", help="also profile one run (see above)")
    parser.add_argument(
        "--split-py-spy", type=Path, metavar="RAW", help="only print the split of a py-spy raw profile"
    )
    args = parser.parse_args(argv)
    if args.split_py_spy:
        print(f"{'where (py-spy samples under AdvanceTo)':<70}{'share':>7}")
        for group, share in split_py_spy(args.split_py_spy):
            print(f"{group:<70}{share * 100:6.1f} %")
        return 0
    if args.runs < 1:
        parser.error(f"--runs: must be >= 1, got {args.runs}")

    from gripmpc.sim.run import simulate
    from gripmpc.sim.scenario import load_scenario

    scenario = load_scenario(overrides=["output.replay=false", *args.set])
    run = BenchRun(args, argv, threads=1)
    simulate(scenario, tick_timing=False)  # warm-up (imports, first solves)
    plant_alone(scenario)  # and the plant alone's first build
    times, inputs, closed_end = recorded_plant_inputs(scenario)
    replayed_end = plant_replaying(scenario, times, inputs)[1]  # and the replay's (untimed)
    n_python = python_systems(scenario)
    plant_replaying(scenario, times, inputs, n_python)  # and the idle systems' (untimed)
    rows, alone, replayed, idle = [], [], [], []
    for _ in range(args.runs):
        result = simulate(scenario, tick_timing=True)
        m = result.metrics
        rows.append(
            {
                "real_time_factor": m["real_time_factor"],
                "real_time_factor_cpu": m["real_time_factor_cpu"],
                "wall_time_s": m["wall_time_s"],
                "tick_median_us": m["controller_tick_us"]["median"],
                "tick_p99_us": m["controller_tick_us"]["p99"],
                "transferred": m["transferred"],
                "dropped": m["dropped"],
            }
        )
        del result
        alone.append(plant_alone(scenario))
        replayed.append(plant_replaying(scenario, times, inputs)[0])
        idle.append(plant_replaying(scenario, times, inputs, n_python)[0])
    print(
        f"{'run':<5}{'sim s':>7}{'wall s':>9}{'RTF':>7}{'RTF cpu':>9}{'tick median µs':>16}"
        f"{'tick p99 µs':>13}{'transferred':>13}{'plant alone RTF':>17}"
    )
    for i, (r, (wall, _)) in enumerate(zip(rows, alone, strict=True)):
        print(
            f"{i:<5}{scenario.simulation_duration:7.2f}{r['wall_time_s']:9.3f}{r['real_time_factor']:7.2f}"
            f"{r['real_time_factor_cpu']:9.2f}{r['tick_median_us']:16.0f}{r['tick_p99_us']:13.0f}"
            f"{r['transferred']!s:>13}{scenario.simulation_duration / wall:17.2f}"
        )
    plant_rtf = float(np.median([scenario.simulation_duration / wall for wall, _ in alone]))
    plant_sunk_mm = alone[-1][1]
    closed_rtf = float(np.median([r["real_time_factor"] for r in rows]))
    ratio = closed_rtf / plant_rtf
    replayed_rtf = float(np.median([scenario.simulation_duration / wall for wall in replayed]))
    replay_off_mm = 1e3 * float(np.linalg.norm(replayed_end - closed_end))
    figures = {
        "scenario_overrides": args.set,
        "sim_time_s": scenario.simulation_duration,
        "real_time_factor_median": closed_rtf,
        "real_time_factor_cpu_median": float(np.median([r["real_time_factor_cpu"] for r in rows])),
        "tick_median_us": float(np.median([r["tick_median_us"] for r in rows])),
        "tick_p99_us": float(np.median([r["tick_p99_us"] for r in rows])),
        "plant_alone_real_time_factor_median": plant_rtf,
        "closed_loop_to_plant_alone": ratio,
        "plant_alone_wall_s": [wall for wall, _ in alone],
        "plant_alone_baton_sunk_mm": plant_sunk_mm,
        "plant_replaying_real_time_factor_median": replayed_rtf,
        "closed_loop_to_plant_replaying": closed_rtf / replayed_rtf,
        "plant_replaying_to_plant_alone": replayed_rtf / plant_rtf,
        "plant_replaying_wall_s": replayed,
        "plant_replaying_baton_end_off_mm": replay_off_mm,
        "idle_python_systems": n_python,
        "idle_python_wall_s": idle,
        "idle_python_to_plant_alone": float(np.median([scenario.simulation_duration / w for w in idle]))
        / plant_rtf,
        # what one Python system that does nothing costs per plant step [µs], medians of this run
        "idle_python_us_per_system_step": (float(np.median(idle)) - float(np.median(replayed)))
        / (n_python * round(scenario.simulation_duration / scenario.plant_config.time_step))
        * 1e6,
        "runs": rows,
    }
    print(
        f"median RTF {closed_rtf:.2f} (per CPU second {figures['real_time_factor_cpu_median']:.2f}); "
        f"tick median {figures['tick_median_us']:.0f} µs"
    )
    print(
        f"plant alone (same plant and step, C++ constant inputs, no Python system): median RTF "
        f"{plant_rtf:.2f} over {args.runs} runs: the ceiling of the closed loop's real-time factor here "
        f"(the baton sank {plant_sunk_mm:.3f} mm in the fingers in {scenario.simulation_duration:g} s)"
    )
    print(
        f"plant replaying the closed loop's inputs (C++ trajectory sources: the taker's grasp and carry "
        f"included): median RTF {replayed_rtf:.2f}; its baton ends {replay_off_mm:.3f} mm from the closed "
        f"loop's"
    )
    print(
        f"plant replaying beside {n_python} Python systems that do nothing at 120 Hz (as many as the closed "
        f"loop has) / plant alone: {figures['idle_python_to_plant_alone']:.2f}; each such system costs "
        f"{figures['idle_python_us_per_system_step']:.1f} µs per plant step"
    )
    print(f"closed loop / plant alone: {ratio:.2f} (real-time factors, medians of this run)")
    print(f"closed loop / plant replaying its inputs: {closed_rtf / replayed_rtf:.2f}")
    print(
        f"plant replaying / plant alone: {replayed_rtf / plant_rtf:.2f}: what closed loop / plant alone "
        f"would be if the loop cost nothing beyond the physics it simulates"
    )
    targets = [
        Target("closed loop / plant alone real-time factor", ratio, ">=", MIN_CLOSED_LOOP_TO_PLANT),
        Target("controller tick p99 (median of runs)", figures["tick_p99_us"], "<=", MAX_TICK_P99_US, "µs"),
    ]
    split, split_wall = callback_split(scenario)
    python_s = sum(seconds for _, seconds, _ in split)
    physics_s = float(np.median(replayed))
    figures["split"] = {
        "wall_s": split_wall,
        "python": [{"system": name, "s": s, "calls": n} for name, s, n in split],
        "python_s": python_s,
        "cpp_s": split_wall - python_s,
        "physics_s": physics_s,
        # The same run with every Python callback free (the Python systems still there, their dispatch,
        # the C++ primitives, the loggers and what the callbacks ask of the plant still paid): the best
        # closed loop / plant alone that a loop of these systems could reach by making its Python cheaper.
        "python_free_to_plant_alone": physics_s / (split_wall - python_s) * replayed_rtf / plant_rtf,
    }
    print(f"\nwhere one closed-loop run's AdvanceTo goes ({split_wall:.3f} s, wall clock):")
    print(f"{'where':<58}{'ms':>8}{'calls':>7}{'µs/call':>9}{'share':>8}")
    for name, seconds, calls in split:
        print(
            f"{'Python: ' + name:<58}{seconds * 1e3:8.1f}{calls:7d}{seconds / calls * 1e6:9.1f}"
            f"{seconds / split_wall * 100:7.1f} %"
        )
    for label, seconds in (
        ("all Python systems", python_s),
        ("Drake C++: the rest", split_wall - python_s),
        ("  of which the physics (the replay's median)", physics_s),
        ("  of which the framework, primitives and loggers", split_wall - python_s - physics_s),
    ):
        print(f"{label:<58}{seconds * 1e3:8.1f}{'':16}{seconds / split_wall * 100:7.1f} %")
    print(
        f"closed loop / plant alone if every Python callback cost nothing: "
        f"{figures['split']['python_free_to_plant_alone']:.2f} (physics / Drake's C++ of the run, times "
        f"plant replaying / plant alone)"
    )
    if args.profile:
        groups, total = profile_run(scenario)
        print(f"\nprofile of one run's AdvanceTo: {total:.2f} s under cProfile ({machine_line()})")
        print(f"{'where':<62}{'own s':>8}{'share':>8}")
        for group, seconds in groups:
            print(f"{group:<62}{seconds:8.3f}{seconds / total * 100:7.1f} %")
        figures["profile_s"] = dict(groups)
    return run.finish(figures, targets)


if __name__ == "__main__":
    sys.exit(main())
