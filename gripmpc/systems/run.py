"""Simulate one handover and write its outputs: metrics.json, handover.png, replay.html, scenario.yaml.

Used by ``gripmpc simulate`` and ``examples/handover_diagram.py`` through :func:`run`.

Metrics (``metrics.json``; the giver "carries load" while the net force of its fingers on the baton, from
the plant's contact results, exceeds 5 % of the baton's weight):
    transferred: at the end the taker's fingers touch the baton and carry at least half its weight, the
        giver's fingers are off it, and it was not dropped.
    dropped: the baton fell (its centre sank > 0.1 m below its start) or at the end touches neither hand.
    max_slip_mm: largest displacement, in the x_G-z_G plane, of the baton's material point that sat at the
        grasp centre G at t = 0.1 s (after the initial settling), over the samples where the giver carries
        load. Motion along the squeeze axis y_G is not slip.
    min_no_slip_margin_n: smallest applied grip minus the grip the TRUE load needs without slip,
        ``min_no_slip_grip(F_giver, mu_true)`` (safety factor 1), with F_giver the net contact force of the
        giver's fingers on the baton in G from the plant's contact results, while the giver carries load.
    release_duration_ms: from the release trigger's firing to the first sample with the applied grip below
        GRIP_THRESHOLD (null if either never happens).
    sim_time_s, wall_time_s (of the simulation alone), real_time_factor (= sim / wall); also cpu_time_s and
        real_time_factor_cpu (= sim / this process's CPU time), a figure less sensitive to other load.
    controller_tick_us: {median, p99} wall time of one 120 Hz control tick (release trigger + predictor +
        MPC controller updates), measured after the run by replaying the logged wrench and grip through fresh
        copies of those systems (``EvalUniquePeriodicDiscreteUpdate``).
"""

import copy
import dataclasses as dc
import json
import logging
import math
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from gripmpc.control import no_slip_floor, parallel_jaw
from gripmpc.data.handover import GRIP_THRESHOLD
from gripmpc.systems.diagram import MONITOR_NAMES, HandoverDiagram, build_handover_diagram, controller_config
from gripmpc.systems.scenario import HandoverScenario, dump_scenario

log = logging.getLogger(__name__)

_I = {name: i for i, name in enumerate(MONITOR_NAMES)}
CARRY_FRACTION = 0.05
"""The giver carries load while its fingers' net force on the baton exceeds this fraction of m g."""
SETTLE_TIME = 0.1
"""[s] the slip reference is taken at this time (after the initial contact settling)."""


@dc.dataclass
class HandoverResult:
    """What :func:`simulate` returns: the metrics and the logged signals (time (n,), values (n, k))."""

    metrics: dict
    signals: dict[str, tuple[np.ndarray, np.ndarray]]
    handles: HandoverDiagram


def _logs(handles: HandoverDiagram, context) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    out = {}
    for name, sink in handles.loggers.items():
        entry = sink.FindLog(context)
        out[name] = (entry.sample_times().copy(), entry.data().T.copy())
    return out


def compute_metrics(scenario: HandoverScenario, signals: dict, *, g: float = 9.81) -> dict:
    """The handover metrics (see the module docstring) from the logged signals of one run."""
    t, truth = signals["truth"]
    weight = scenario.baton_mass * g
    F_giver = truth[:, [_I["F_giver_x"], _I["F_giver_y"], _I["F_giver_z"]]]
    F_taker = truth[:, [_I["F_taker_x"], _I["F_taker_y"], _I["F_taker_z"]]]
    carrying = np.linalg.norm(F_giver[:, [0, 2]], axis=1) > CARRY_FRACTION * weight
    t_grip, grip = signals["grip_force"]
    grip = np.interp(t, t_grip, grip[:, 0])

    # Slip: the baton point that sat at G at SETTLE_TIME, tracked in G.
    k_ref = int(np.searchsorted(t, SETTLE_TIME))
    p_GB = truth[:, 0:3]
    R_GB = truth[:, 3:12].reshape(-1, 3, 3)
    p_BQ = R_GB[k_ref].T @ (np.zeros(3) - p_GB[k_ref])
    p_GQ = p_GB + np.einsum("kij,j->ki", R_GB, p_BQ)
    slip = np.linalg.norm((p_GQ - p_GQ[k_ref])[:, [0, 2]], axis=1)
    in_hold = carrying & (np.arange(len(t)) >= k_ref)
    max_slip_mm = float(slip[in_hold].max() * 1e3) if in_hold.any() else 0.0

    required = no_slip_floor(F_giver, parallel_jaw(mu=scenario.mu), 1.0)  # min_no_slip_grip, row by row
    margin = grip - required
    min_margin = float(margin[carrying].min()) if carrying.any() else None

    z = truth[:, _I["p_WB_z"]]
    n_giver, n_taker = truth[-1, _I["n_giver"]], truth[-1, _I["n_taker"]]
    dropped = bool(z.min() < z[0] - 0.1 or (n_giver == 0 and n_taker == 0))
    transferred = bool(not dropped and n_taker > 0 and n_giver == 0 and F_taker[-1, 2] >= 0.5 * weight)

    t_rel, release = signals["release"]
    fired = np.flatnonzero(release[:, 0] >= 0.5)
    release_ms = None
    if fired.size:
        t_fire = t_rel[fired[0]]
        low = np.flatnonzero((t > t_fire) & (grip < GRIP_THRESHOLD))
        if low.size:
            release_ms = float((t[low[0]] - t_fire) * 1e3)
    return {
        "transferred": transferred,
        "dropped": dropped,
        "max_slip_mm": max_slip_mm,
        "min_no_slip_margin_n": min_margin,
        "release_start_s": float(t_rel[fired[0]]) if fired.size else None,
        "release_duration_ms": release_ms,
        "final_baton_height_m": float(z[-1]),
        "taker_abort_time": scenario.taker_abort_time,
        "baton_mass": scenario.baton_mass,
        "mu": scenario.mu,
    }


def controller_tick_times(handles: HandoverDiagram, signals: dict) -> np.ndarray:
    """Wall times [s] of one control tick (trigger + predictor + controller updates) on the logged inputs.

    Fresh copies of the three systems' contexts are driven with the run's logged wrench and applied grip,
    sample by sample at 120 Hz, so the figures are the cost of the very ticks the run made.
    """
    systems = (handles.trigger, handles.predictor, handles.controller)
    contexts = [s.CreateDefaultContext() for s in systems]
    trigger, predictor, controller = systems
    c_trig, c_pred, c_ctrl = contexts
    t_w, wrench = signals["wrench"]
    t_g, grip = signals["grip_force"]
    measured = np.interp(t_w, t_g, grip[:, 0])[:, None]  # (n, 1) applied grip at the wrench samples
    # Ports resolved once, outside the timed loop (a name lookup is not part of a tick).
    trigger_wrench, release = trigger.GetInputPort("wrench"), trigger.GetOutputPort("release")
    predictor_wrench, predictor_release = predictor.GetInputPort("wrench"), predictor.GetInputPort("release")
    reference = predictor.GetOutputPort("grip_force_reference")
    controller_reference = controller.GetInputPort("grip_force_reference")
    controller_wrench = controller.GetInputPort("wrench")
    controller_measured = controller.GetInputPort("grip_force_measured")
    times = np.empty(len(t_w))
    for k in range(len(t_w)):
        start = time.perf_counter()
        trigger_wrench.FixValue(c_trig, wrench[k])
        c_trig.SetDiscreteState(trigger.EvalUniquePeriodicDiscreteUpdate(c_trig))
        predictor_wrench.FixValue(c_pred, wrench[k])
        predictor_release.FixValue(c_pred, release.Eval(c_trig))
        c_pred.SetDiscreteState(predictor.EvalUniquePeriodicDiscreteUpdate(c_pred))
        controller_reference.FixValue(c_ctrl, reference.Eval(c_pred))
        controller_wrench.FixValue(c_ctrl, wrench[k])
        controller_measured.FixValue(c_ctrl, measured[k])
        c_ctrl.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(c_ctrl))
        times[k] = time.perf_counter() - start
    return times


def simulate(scenario: HandoverScenario, *, meshcat=None, tick_timing: bool = True) -> HandoverResult:
    """Build the diagram, simulate ``scenario.duration`` s, and compute the metrics.

    Args:
        scenario: the handover.
        meshcat: a Meshcat instance to draw (and record, if ``scenario.replay``) into; None = headless.
        tick_timing: also measure ``controller_tick_us`` (replays the run's ticks, ~0.5 s).
    """
    handles = build_handover_diagram(scenario, meshcat=meshcat)
    context = handles.create_context()
    simulator = Simulator(handles.diagram, context)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    if handles.visualizer is not None and scenario.replay:
        handles.visualizer.StartRecording(set_transforms_while_recording=True)
    simulator.Initialize()
    start, start_cpu = time.perf_counter(), time.process_time()
    simulator.AdvanceTo(scenario.duration)
    wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    # AdvanceTo(T) leaves the events due exactly at T unrun; publish once so the loggers hold the last sample.
    handles.diagram.ForcedPublish(context)
    if handles.visualizer is not None and scenario.replay:
        handles.visualizer.StopRecording()
        handles.visualizer.PublishRecording()
    signals = _logs(handles, context)
    g = float(np.linalg.norm(handles.plant.gravity_field().gravity_vector()))
    metrics = compute_metrics(scenario, signals, g=g)
    metrics.update(
        sim_time_s=float(context.get_time()),
        wall_time_s=wall,
        real_time_factor=float(context.get_time()) / wall if wall > 0 else math.inf,
        cpu_time_s=cpu,
        real_time_factor_cpu=float(context.get_time()) / cpu if cpu > 0 else math.inf,
    )
    if tick_timing:
        ticks = controller_tick_times(handles, signals) * 1e6
        metrics["controller_tick_us"] = {
            "median": float(np.median(ticks)),
            "p99": float(np.percentile(ticks, 99)),
        }
    else:
        metrics["controller_tick_us"] = None
    return HandoverResult(metrics=metrics, signals=signals, handles=handles)


def plot_handover(result: HandoverResult, path: Path) -> Path:
    """handover.png: grips (reference, command, applied, taker, no-slip floors), wrench, baton height."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, sig = result.handles.scenario, result.signals
    t, truth = sig["truth"]
    F_giver = truth[:, [_I["F_giver_x"], _I["F_giver_y"], _I["F_giver_z"]]]
    floor_true = no_slip_floor(F_giver, parallel_jaw(mu=s.mu), 1.0)
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    ax = axes[0]
    tr, ref = sig["grip_force_reference"]
    ax.plot(tr, ref[:, 0], label="reference (predictor)", lw=1.5)
    ax.plot(*_series(sig["grip_force_command"]), label="command (MPC)", lw=1.2)
    ax.plot(*_series(sig["grip_force"]), label="applied grip (actuator)", lw=1.2)
    ax.plot(*_series(sig["taker_grip"]), label="taker grip", lw=1.2, ls="--")
    ts, status = sig["controller_status"]
    ax.plot(
        ts, status[:, 1], label=f"MPC no-slip floor (s = {controller_config(s).safety_factor})", lw=1, ls=":"
    )
    ax.plot(t, floor_true, label="true no-slip grip (plant contacts)", lw=1, color="k", ls=":")
    ax.set_ylabel("grip per finger [N]")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    ax = axes[1]
    tw, w = sig["wrench"]
    for i, name in enumerate(("f_x", "f_y", "f_z")):
        ax.plot(tw, w[:, i], label=f"wrist {name} (G)", lw=1.2)
    ax.set_ylabel("wrist force [N]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax = axes[2]
    ax.plot(t, truth[:, _I["p_WB_z"]] * 1e3, label="baton centre height", lw=1.2)
    ax.set_ylabel("z_W [mm]")
    ax.set_xlabel("time [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    m = result.metrics
    if m.get("release_start_s") is not None:
        for a in axes:
            a.axvline(m["release_start_s"], color="gray", lw=0.8, ls="--")
    fig.suptitle(
        f"handover: {s.baton_mass} kg, mu {s.mu}; transferred={m['transferred']}, dropped={m['dropped']}, "
        f"max slip {m['max_slip_mm']:.2f} mm"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _series(signal):
    t, values = signal
    return t, values[:, 0]


def run(scenario: HandoverScenario, out_dir: Path, *, meshcat: bool = False) -> dict:
    """Simulate ``scenario`` and write metrics.json, handover.png, scenario.yaml and (if asked) replay.html.

    Meshcat starts only if ``scenario.replay`` (the default: replay.html, a server on localhost only) or
    ``meshcat`` (a live view on all interfaces) is asked for; ``scenario.replay = False`` opens no port.

    Returns:
        The metrics, plus ``outputs`` (paths written).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = {"scenario": str(dump_scenario(scenario, out_dir / "scenario.yaml"))}
    viewer = None
    if scenario.replay or meshcat:
        from pydrake.geometry import Meshcat, MeshcatParams

        # Recording a replay needs a Meshcat instance, i.e. a local server; without --meshcat it listens on
        # localhost only and is closed when the run returns. ``--set replay=false`` opens no port at all.
        params = MeshcatParams()
        if not meshcat:
            params.host = "localhost"
        viewer = Meshcat(params)
        if meshcat:
            log.warning("Meshcat is serving the live view at %s", viewer.web_url())
    if meshcat and scenario.simulator_config.target_realtime_rate == 0:
        # A live view is for watching: run it at real time (the replay and the metrics are unaffected).
        simulator_config = copy.copy(scenario.simulator_config)  # a Drake config, not a dataclass
        simulator_config.target_realtime_rate = 1.0
        scenario = dc.replace(scenario, simulator_config=simulator_config)
    result = simulate(scenario, meshcat=viewer)
    metrics = dict(result.metrics)
    written["plot"] = str(plot_handover(result, out_dir / "handover.png"))
    if viewer is not None and scenario.replay:
        path = out_dir / "replay.html"
        path.write_text(viewer.StaticHtml())
        written["replay"] = str(path)
    metrics["outputs"] = written
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2))
    written["metrics"] = str(out_dir / "metrics.json")
    return metrics
