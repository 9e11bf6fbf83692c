"""Simulate one handover and judge it: metrics.json, signals.npz, handover.png, replay.html, scenario.yaml.

Used by ``gripmpc simulate`` and ``examples/handover_diagram.py`` through :func:`run`.

The verdict comes from the recorded signals alone (:func:`gripmpc.outcome.judge`, which sees the plant's
contacts and poses over the whole run); ``metrics.json`` holds its outcome, reason and metrics, plus:
    expected_outcome: what this scenario should end in (:func:`expected_outcome`); ``ok``: outcome ==
        expected.
    release_policy, controller, taker_model, taker_abort_time: what ran (``controller.release_policy``,
        ``controller.grip_controller``, ``taker.model``, ``taker.abort_time``).
    sim_time_s, wall_time_s (of the simulation alone), real_time_factor (= sim / wall); also cpu_time_s and
        real_time_factor_cpu (= sim / this process's CPU time), a figure less sensitive to other load.
    controller_tick_us: {median, p99} wall time of one 120 Hz control tick (release trigger + release policy +
        grip controller updates), measured after the run by replaying the logged wrench and grip through fresh
        copies of those systems (``EvalUniquePeriodicDiscreteUpdate``).
"""

import copy
import dataclasses as dc
import json
import math
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from gripmpc.outcome import Verdict, judge
from gripmpc.sim.diagram import HandoverDiagram, build_handover_diagram
from gripmpc.sim.recording import recorded_signals
from gripmpc.sim.scenario import HandoverScenario, dump_scenario, expected_outcome


@dc.dataclass
class HandoverResult:
    """What :func:`simulate` returns: the verdict's metrics (plus timing), the signals and the handles."""

    metrics: dict
    signals: dict[str, np.ndarray]
    verdict: Verdict
    handles: HandoverDiagram


def controller_tick_times(handles: HandoverDiagram, signals: dict) -> np.ndarray:
    """Wall times [s] of one control tick (trigger + policy + controller updates) on the logged inputs.

    Fresh copies of the three systems' contexts are driven with the run's logged wrench and applied grip,
    sample by sample, so the figures are the cost of the very ticks the run made.
    """
    trigger, policy, controller = handles.trigger, handles.policy, handles.controller
    c_trig, c_pol, c_ctrl = (s.CreateDefaultContext() for s in (trigger, policy, controller))
    wrench, measured = signals["wrench_G"], signals["grip_applied"][:, None]
    # Ports resolved once, outside the timed loop (a name lookup is not part of a tick).
    trigger_wrench, release = trigger.GetInputPort("wrench"), trigger.GetOutputPort("release")
    policy_wrench, policy_release = policy.GetInputPort("wrench"), policy.GetInputPort("release")
    reference = policy.GetOutputPort("grip_force_reference")
    controller_reference = controller.GetInputPort("grip_force_reference")
    closed = controller.HasInputPort("wrench")  # the MPC; the direct command reads the reference alone
    if closed:
        controller_wrench = controller.GetInputPort("wrench")
        controller_measured = controller.GetInputPort("grip_force_measured")
        controller_release = controller.GetInputPort("release")
    times = np.empty(len(wrench))
    for k in range(len(wrench)):
        start = time.perf_counter()
        trigger_wrench.FixValue(c_trig, wrench[k])
        c_trig.SetDiscreteState(trigger.EvalUniquePeriodicDiscreteUpdate(c_trig))
        policy_wrench.FixValue(c_pol, wrench[k])
        policy_release.FixValue(c_pol, release.Eval(c_trig))
        c_pol.SetDiscreteState(policy.EvalUniquePeriodicDiscreteUpdate(c_pol))
        controller_reference.FixValue(c_ctrl, reference.Eval(c_pol))
        if closed:
            controller_wrench.FixValue(c_ctrl, wrench[k])
            controller_measured.FixValue(c_ctrl, measured[k])
            controller_release.FixValue(c_ctrl, release.Eval(c_trig))
        c_ctrl.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(c_ctrl))
        times[k] = time.perf_counter() - start
    return times


def simulate(
    scenario: HandoverScenario, *, meshcat=None, tick_timing: bool = True, forecaster=None
) -> HandoverResult:
    """Build the diagram, simulate ``scenario.simulation_duration`` s, record the signals and judge them.

    Args:
        scenario: the handover.
        meshcat: a Meshcat instance to draw into, recording the run and publishing the recording (a replay in
            the browser); None = headless.
        tick_timing: also measure ``controller_tick_us`` (replays the run's ticks, ~0.5 s).
        forecaster: for the ``lstm`` policy, an already loaded forecaster (None: the scenario's checkpoint).
    """
    handles = build_handover_diagram(scenario, meshcat=meshcat, forecaster=forecaster)
    context = handles.create_context()
    simulator = Simulator(handles.diagram, context)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    if handles.visualizer is not None:
        handles.visualizer.StartRecording(set_transforms_while_recording=True)
    simulator.Initialize()
    start, start_cpu = time.perf_counter(), time.process_time()
    simulator.AdvanceTo(scenario.simulation_duration)
    wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    # AdvanceTo(T) leaves the events due exactly at T unrun; publish once so the loggers hold the last sample.
    handles.diagram.ForcedPublish(context)
    if handles.visualizer is not None:
        handles.visualizer.StopRecording()
        handles.visualizer.PublishRecording()
    g = float(np.linalg.norm(handles.plant.gravity_field().gravity_vector()))
    signals = recorded_signals(
        handles.recorder, context, baton_mass=scenario.baton.mass, mu=scenario.baton.mu, gravity=g
    )
    verdict = judge(signals)
    expected = expected_outcome(scenario, signals)
    sim_time = float(context.get_time())
    metrics = {
        **verdict.metrics,
        "reason": verdict.reason,
        "expected_outcome": expected,
        "ok": verdict.outcome == expected,
        "release_policy": scenario.controller.release_policy,
        "controller": scenario.controller.grip_controller,
        "taker_model": scenario.taker.model,
        "taker_abort_time": scenario.taker.abort_time,
        "plant_time_step": float(handles.plant.time_step()),
        "sim_time_s": sim_time,
        "wall_time_s": wall,
        "real_time_factor": sim_time / wall if wall > 0 else math.inf,
        "cpu_time_s": cpu,
        "real_time_factor_cpu": sim_time / cpu if cpu > 0 else math.inf,
        "controller_tick_us": None,
    }
    if tick_timing:
        ticks = controller_tick_times(handles, signals) * 1e6
        metrics["controller_tick_us"] = {
            "median": float(np.median(ticks)),
            "p99": float(np.percentile(ticks, 99)),
        }
    return HandoverResult(metrics=metrics, signals=signals, verdict=verdict, handles=handles)


def taker_abort_s(result: HandoverResult) -> float | None:
    """Time [s] of the taker's abort in the run, or None (no abort, or none within the run).

    The scripted taker aborts at its own ``abort_time``; the human taker ``taker.abort_time`` after it first
    touches the baton (the first logged sample with ``taker_in_contact``; it felt the touch within one log
    period of that).
    """
    s = result.handles.scenario
    if s.taker.abort_time is None:
        return None
    if s.taker.model == "scripted":
        when = result.handles.taker.abort_time
    else:
        touching = result.signals["taker_in_contact"]
        if not touching.any():
            return None
        when = float(result.signals["t"][np.argmax(touching)]) + s.taker.abort_time
    return when if when <= result.signals["t"][-1] else None


LIVE_REPETITIONS = 1000
"""Times a live view replays the run while ``gripmpc simulate --meshcat`` lingers (replay.html plays once)."""


def run(scenario: HandoverScenario, out_dir: Path, *, meshcat=None, save_signals: bool = False) -> dict:
    """Simulate ``scenario`` and write metrics.json, handover.png, scenario.yaml, and if asked signals.npz
    and replay.html.

    Args:
        scenario: the handover.
        out_dir: the folder written (created).
        meshcat: a live view (:func:`gripmpc.sim.viewer.start_meshcat`) to draw into: the run goes at real
            time and the view is left replaying it. None: if ``scenario.output.replay`` (the default,
            replay.html), a private server on localhost only, closed when the run returns;
            ``scenario.output.replay = False`` opens no port.
        save_signals: also write signals.npz.

    Returns:
        The metrics, plus ``outputs`` (paths written).
    """
    from gripmpc.sim.handover_plot import plot_handover
    from gripmpc.sim.viewer import frame_handover, start_meshcat

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = {"scenario": str(dump_scenario(scenario, out_dir / "scenario.yaml"))}
    viewer = meshcat if meshcat is not None or not scenario.output.replay else start_meshcat()
    if meshcat is not None and scenario.simulator_config.target_realtime_rate == 0:
        # A live view is for watching: run it at real time (the replay and the metrics are unaffected).
        simulator_config = copy.copy(scenario.simulator_config)  # a Drake config, not a dataclass
        simulator_config.target_realtime_rate = 1.0
        scenario = dc.replace(scenario, simulator_config=simulator_config)
    result = simulate(scenario, meshcat=viewer)
    metrics = dict(result.metrics)
    written["plot"] = str(
        plot_handover(
            result.signals,
            result.verdict,
            out_dir / "handover.png",
            title=_title(scenario),
            abort_s=taker_abort_s(result),
        )
    )
    if save_signals:
        path = out_dir / "signals.npz"
        np.savez_compressed(path, **result.signals)
        written["signals"] = str(path)
    if viewer is not None:
        frame_handover(viewer, result.signals)
    if viewer is not None and scenario.output.replay:
        path = out_dir / "replay.html"
        path.write_text(viewer.StaticHtml())
        written["replay"] = str(path)
    if meshcat is not None:  # the live view replays the run over and over while the command lingers
        result.handles.visualizer.get_mutable_recording().set_repetitions(LIVE_REPETITIONS)
        result.handles.visualizer.PublishRecording()
    written["metrics"] = str(out_dir / "metrics.json")
    metrics["outputs"] = written
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


def _title(s: HandoverScenario) -> str:
    return (
        f"{s.baton.mass} kg, mu {s.baton.mu}; policy {s.controller.release_policy}, "
        f"controller {s.controller.grip_controller}, taker {s.taker.model}"
    )
