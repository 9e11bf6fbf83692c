"""Recording a handover: the plant's ground truth and the systems' signals, as the ``signals.npz`` schema.

:class:`HandoverMonitor` reads the plant (body poses and velocities, contact results) and outputs the truth
vector :data:`TRUTH_LAYOUT`; :func:`add_recorder` logs it beside the systems' outputs;
:func:`recorded_signals`
turns the logs of a finished run into the named arrays that :func:`gripmpc.outcome.judge` reads and
``gripmpc simulate --save-signals`` writes. Nothing here is fed back into the loop.

The schema (n samples every ``scenario.output.log_period`` s, the last one at the run's final time; W world, G
the giver's grasp frame, H the taker's). The time stamps increase by at least half a log period: stamps closer
than that are one sample (the newest values are kept), so a forced publish at the final time just after the
last periodic sample, or one that repeats it, does not leave a near-zero step for the judge to differentiate.

==========================  ========= ==============================================================
``t``                       (n,)      time [s]
``baton_position_W``        (n, 3)    baton centre (body origin = centre of mass) in W [m]
``baton_rotation_W``        (n, 3, 3) R_WB
``baton_velocity_W``        (n, 3)    baton centre velocity in W [m/s]
``gripper_position_W``      (n, 3)    origin of G in W [m]
``gripper_rotation_W``      (n, 3, 3) R_WG
``taker_hand_position_W``   (n, 3)    origin of H in W [m] (the hand only translates)
``giver_in_contact``        (n,)      bool: a giver pad touches the baton
``taker_in_contact``        (n,)      bool: a taker pad touches the baton
``giver_force_on_baton_W``  (n, 3)    net contact force of the giver's fingers on the baton, in W [N]
``taker_force_on_baton_W``  (n, 3)    net contact force of the taker's fingers on the baton, in W [N]
``giver_squeeze``           (n,)      mean |normal (y_G) force| of the giver's two fingers on the baton [N]
``grip_command``            (n,)      the giver's grip command [N]
``grip_applied``            (n,)      the giver actuator's applied grip [N]
``taker_grip``              (n,)      the taker's commanded grip [N]
``taker_phase``             (n,)      the taker's TakerPhase code
``wrench_G``                (n, 6)    the wrist sensor's output [N, N·m] (NaN: a dropped sample)
``release``                 (n,)      the release trigger's latched flag (0/1)
``grip_reference``          (n,)      the release policy's reference for the current tick [N]
``giver_load_share``        (n,)      share of the baton's weight the giver's fingers carry (plant)
``controller_status``       (n, 8)    the MPC controller's ``status`` output (absent with ``direct``)
``giver_pad_points_G``      (k, 3)    constant: centres of the giver's pad contact spheres in G at t = 0 [m]
``baton_mass``, ``mu``,     ()        the true baton mass [kg], friction coefficient, gravity [m/s²]
``gravity``
==========================  ========= ==============================================================
"""

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import ContactResults, MultibodyPlant
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem, OutputPort
from pydrake.systems.primitives import VectorLogSink

from gripmpc.control.layout import consecutive_slices
from gripmpc.sim.contact import baton_contact_sums
from gripmpc.sim.scene import HandoverScene
from gripmpc.systems.lifetime import weak_callback

TRUTH_LAYOUT = (
    ("baton_position_W", 3),
    ("baton_rotation_W", 9),
    ("baton_velocity_W", 3),
    ("gripper_position_W", 3),
    ("gripper_rotation_W", 9),
    ("taker_hand_position_W", 3),
    ("giver_force_on_baton_W", 3),
    ("taker_force_on_baton_W", 3),
    ("giver_contacts", 1),
    ("taker_contacts", 1),
    ("giver_squeeze", 1),
)
"""Entries of the ``truth`` output of :class:`HandoverMonitor`, in order (name, size); rotations row-major."""

TRUTH_SLICES = dict(
    zip((name for name, _ in TRUTH_LAYOUT), consecutive_slices(size for _, size in TRUTH_LAYOUT), strict=True)
)
"""Slice of each entry in the ``truth`` vector, by name."""
TRUTH_SIZE = TRUTH_SLICES[TRUTH_LAYOUT[-1][0]].stop
"""Length of the ``truth`` vector."""

_FIRST_ELEMENT = ("grip_reference",)  # logged horizons of which the signals keep the current element

GIVER_LEFT, GIVER_RIGHT, TAKER = 0, 1, 2
"""Roles of the finger bodies that touch the baton (see
:func:`gripmpc.sim.contact.baton_contact_forces`)."""


def finger_roles(plant: MultibodyPlant, scene: HandoverScene) -> dict[int, int]:
    """Body index -> role (:data:`GIVER_LEFT`, :data:`GIVER_RIGHT`, :data:`TAKER`) of every finger."""
    roles = {}
    for instance, names in ((scene.giver, (GIVER_LEFT, GIVER_RIGHT)), (scene.taker, (TAKER, TAKER))):
        for body_name, role in zip(("left_finger", "right_finger"), names, strict=True):
            roles[int(plant.GetBodyByName(body_name, instance).index())] = role
    return roles


class HandoverMonitor(LeafSystem):
    """Ground truth of the handover from the plant, for metrics and plots (never fed back).

    Input ports:
        contact_results: abstract ContactResults of the plant (point contact).
        body_poses: abstract std::vector<RigidTransform>, the plant's body poses in W.
        body_spatial_velocities: abstract std::vector<SpatialVelocity>, the plant's body velocities in W.
    Output ports:
        truth: (:data:`TRUTH_SIZE`,) see :data:`TRUTH_LAYOUT` (forces the fingers apply ON the baton, in W;
            the squeeze is the mean over the giver's two fingers of |force along y_G|).
    """

    def __init__(self, plant: MultibodyPlant, scene: HandoverScene):
        super().__init__()
        self._baton = int(scene.baton_body.index())
        self._gripper = int(plant.GetBodyByName("palm", scene.giver).index())
        self._hand = int(plant.GetBodyByName("palm", scene.taker).index())
        self._roles = finger_roles(plant, scene)
        self._contacts = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults())
        )
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()] * plant.num_bodies())
        )
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", AbstractValue.Make([SpatialVelocity()] * plant.num_bodies())
        )
        self.DeclareVectorOutputPort("truth", TRUTH_SIZE, weak_callback(self._calc))  # see lifetime.py

    def _calc(self, context, output: BasicVector):
        poses = self._poses.Eval(context)
        M_WB = poses[self._baton].GetAsMatrix34()  # (3, 4) [R_WB | p_WB]
        M_WG = poses[self._gripper].GetAsMatrix34()  # (3, 4) [R_WG | p_WG]
        p_WH = poses[self._hand].translation()
        v_WB = self._velocities.Eval(context)[self._baton].translational()
        sums, counts = baton_contact_sums(self._contacts.Eval(context), self._baton, self._roles, 3)
        forces = np.array(sums)  # (3, 3) by role
        y_G = M_WG[:, 1]
        squeeze = 0.5 * (abs(float(forces[GIVER_LEFT] @ y_G)) + abs(float(forces[GIVER_RIGHT] @ y_G)))
        (b0, b1, b2), (g0, g1, g2) = M_WB.tolist(), M_WG.tolist()  # rows [R_i0, R_i1, R_i2, p_i]
        left, right, taker = sums
        truth = [
            b0[3], b1[3], b2[3], *b0[:3], *b1[:3], *b2[:3], *v_WB.tolist(),
            g0[3], g1[3], g2[3], *g0[:3], *g1[:3], *g2[:3], *p_WH.tolist(),
            left[0] + right[0], left[1] + right[1], left[2] + right[2], *taker,
            counts[GIVER_LEFT] + counts[GIVER_RIGHT], counts[TAKER], squeeze,
        ]  # fmt: skip
        output.SetFromVector(np.array(truth))  # see TRUTH_LAYOUT


def giver_pad_points(plant: MultibodyPlant, scene_graph, scene: HandoverScene) -> np.ndarray:
    """(k, 3) centres [m] of the giver's finger collision geometries (the pad spheres), in G, at the plant's
    default state (fingers closed on the baton)."""
    context = plant.CreateDefaultContext()
    inspector = scene_graph.model_inspector()
    X_GW = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName("palm", scene.giver)).inverse()
    points = []
    for name in ("left_finger", "right_finger"):
        body = plant.GetBodyByName(name, scene.giver)
        X_GF = X_GW @ plant.EvalBodyPoseInWorld(context, body)
        for geometry in plant.GetCollisionGeometriesForBody(body):
            points.append((X_GF @ inspector.GetPoseInFrame(geometry)).translation())
    return np.array(points)


@dc.dataclass
class Recorder:
    """What :func:`add_recorder` added: the monitor and one VectorLogSink per signal name."""

    monitor: HandoverMonitor
    loggers: dict[str, VectorLogSink]
    pad_points_G: np.ndarray
    period: float  # [s] the loggers' period


def add_recorder(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    scene_graph,
    scene: HandoverScene,
    *,
    signals: dict[str, OutputPort],
    period: float,
) -> Recorder:
    """Add the ground-truth monitor and loggers of the monitor's truth and of ``signals`` (name -> port).

    Args:
        builder: the diagram builder holding ``plant``.
        plant, scene_graph, scene: the handover plant and its handles (finalized).
        signals: the system outputs to log by name, e.g. ``{"grip_command": controller.GetOutputPort(...)}``.
        period: logging period [s].
    """
    monitor = builder.AddNamedSystem("handover_monitor", HandoverMonitor(plant, scene))
    builder.Connect(plant.get_contact_results_output_port(), monitor.GetInputPort("contact_results"))
    builder.Connect(plant.get_body_poses_output_port(), monitor.GetInputPort("body_poses"))
    builder.Connect(
        plant.get_body_spatial_velocities_output_port(), monitor.GetInputPort("body_spatial_velocities")
    )
    loggers = {}
    for name, port in {"truth": monitor.GetOutputPort("truth"), **signals}.items():
        sink = builder.AddNamedSystem(f"log_{name}", VectorLogSink(port.size(), period))
        builder.Connect(port, sink.get_input_port())
        loggers[name] = sink
    return Recorder(
        monitor=monitor,
        loggers=loggers,
        pad_points_G=giver_pad_points(plant, scene_graph, scene),
        period=float(period),
    )


def taker_signals(taker) -> dict:
    """The taker's ports that :func:`add_recorder` logs: ``taker_grip``, and ``taker_phase`` if it has one."""
    ports = {"taker_grip": taker.GetOutputPort("grip_force")}
    if taker.HasOutputPort("phase"):
        ports["taker_phase"] = taker.GetOutputPort("phase")
    return ports


def recorded_signals(recorder: Recorder, context, *, baton_mass: float, mu: float, gravity: float) -> dict:
    """The finished run's logs as the ``signals.npz`` schema (see the module docstring and
    :func:`signals_from_logs`).

    Expects the loggers ``grip_command``, ``grip_applied``, ``taker_grip``, ``wrench_G``, ``release`` and
    ``grip_reference`` (the first element of a reference horizon) besides ``truth``.
    """
    logs = {}
    for name, sink in recorder.loggers.items():
        entry = sink.FindLog(context)  # the root context
        logs[name] = (entry.sample_times().copy(), entry.data().T.copy())
    return signals_from_logs(
        logs,
        pad_points_G=recorder.pad_points_G,
        period=recorder.period,
        baton_mass=baton_mass,
        mu=mu,
        gravity=gravity,
    )


def distinct_samples(t: np.ndarray, tolerance: float) -> np.ndarray:
    """(n,) bool: the samples to keep so that the kept stamps increase by more than ``tolerance`` [s].

    Of samples closer than that, or out of order, the newest (the last logged) is kept: walking back from
    the last sample, a sample is kept only if its stamp lies more than ``tolerance`` before the earliest
    stamp kept so far.
    """
    keep = np.zeros(len(t), bool)
    earliest = np.inf
    for i in range(len(t) - 1, -1, -1):
        if t[i] < earliest - tolerance:
            keep[i], earliest = True, t[i]
    return keep


def signals_from_logs(
    logs: dict[str, tuple[np.ndarray, np.ndarray]],
    *,
    pad_points_G: np.ndarray,
    period: float,
    baton_mass: float,
    mu: float,
    gravity: float,
) -> dict:
    """The ``signals.npz`` schema from the logs of a run.

    The truth's samples closer than half a log period are one sample, with the newest values
    (:func:`distinct_samples`): a forced publish at the final time repeats the last periodic sample, or
    follows it by a rounding error (a 3.7 s run at 120 Hz logs 3.6999999999999997 and 3.7), and a step of
    4e-16 s would make any derivative of the signals meaningless. Every other logged signal is resampled
    (zero-order hold, newest value at a repeated stamp) at the kept times.

    Args:
        logs: name -> (sample times (m,) [s], values (m, size)), with ``truth`` (:data:`TRUTH_LAYOUT`).
        pad_points_G: (k, 3) the giver's pad points in G [m].
        period: the loggers' period [s], > 0.
        baton_mass, mu, gravity: the run's constants [kg, -, m/s²].

    Raises:
        ValueError: if ``period`` is not > 0 or ``truth`` is missing.
    """
    if not (np.isfinite(period) and period > 0):
        raise ValueError(f"period: expected a finite log period > 0 [s], got {period!r}")
    if "truth" not in logs:
        raise ValueError("logs: no 'truth' log (the HandoverMonitor's output)")
    logs = dict(logs)
    t, truth = logs.pop("truth")
    tolerance = 0.5 * period
    keep = distinct_samples(t, tolerance)
    t, truth = t[keep], truth[keep]
    n = len(t)
    out = {"t": t}
    for name, cut in TRUTH_SLICES.items():
        out[name] = truth[:, cut]
    for name in ("baton_rotation_W", "gripper_rotation_W"):
        out[name] = out[name].reshape(n, 3, 3)
    out["giver_in_contact"] = out.pop("giver_contacts")[:, 0] > 0
    out["taker_in_contact"] = out.pop("taker_contacts")[:, 0] > 0
    out["giver_squeeze"] = out["giver_squeeze"][:, 0]
    for name, (t_log, values) in logs.items():
        # the newest sample at each kept time (1 ns allowed for rounding)
        k = np.clip(np.searchsorted(t_log, t + 1e-9, side="right") - 1, 0, len(t_log) - 1)
        held = values[k]
        out[name] = held[:, 0] if name in _FIRST_ELEMENT or held.shape[1] == 1 else held
    weight = baton_mass * gravity
    out["giver_load_share"] = out["giver_force_on_baton_W"][:, 2] / weight
    out["giver_pad_points_G"] = np.array(pad_points_G, dtype=float)
    out["baton_mass"], out["mu"], out["gravity"] = np.float64(baton_mass), np.float64(mu), np.float64(gravity)
    return out
