"""The handover scene: giver gripper on a wrist weld, baton, taker hand, as one MultibodyPlant.

Frames (shared by the Drake systems):
    W: world, z up, gravity -z.
    G: the giver's grasp frame, origin at the grasp centre between the finger pads, x_G towards the taker
       (+x_W), y_G the squeeze axis, z_G up. The gripper's ``palm`` body frame is G; it is welded to the world
       at ``X_WG`` (default: identity). The reaction of that weld is the wrist force/torque reading.
    H: the taker's grasp frame (its ``palm`` body), at the carriage joint positions (x, y, z) in W.

Model files are loaded as ``package://gripmpc/<file>.sdf`` (see :func:`configure_parser`); the scenario's
baton size, baton mass and friction coefficient are applied through the SceneGraph / plant API, never by SDF
copies: size and friction by :func:`add_handover_scene` (before Finalize), mass and inertia by
:func:`set_baton_mass_properties` on a plant context.
"""

from __future__ import annotations

import dataclasses as dc
import functools
from pathlib import Path

import numpy as np
from pydrake.geometry import Cylinder, ProximityProperties, RoleAssign, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import (
    BodyIndex,
    JointActuatorIndex,
    ModelInstanceIndex,
    PdControllerGains,
    PrismaticJoint,
    RigidBody,
    SpatialInertia,
    UnitInertia,
    WeldJoint,
)

from gripmpc.systems.actuator import PAD_SPHERE_X

_MODELS = Path(__file__).parent / "models"

GIVER_URL = "package://gripmpc/gripper.sdf"
BATON_URL = "package://gripmpc/baton.sdf"
TAKER_URL = "package://gripmpc/taker_hand.sdf"

PAD_SPHERE_RADIUS = 0.002
"""Radius [m] of the finger pads' contact spheres (see the SDF files)."""

TAKER_CARRIAGE_JOINTS = ("x", "y", "z")
FINGER_JOINTS = ("left_finger_slider", "right_finger_slider")

GIVER_FINGER_TRAVEL = (0.004, 0.06)
"""(closed, open) position [m] of the giver's left finger joint: its pad face's |y_G|, the limits of
``left_finger_slider`` in ``gripmpc/sim/models/gripper.sdf`` (the right finger mirrors it)."""


def configure_parser(parser: Parser) -> Parser:
    """Make ``package://gripmpc/...`` resolve to the model files shipped inside the package.

    Args:
        parser: a Drake parser; its package map gains the ``gripmpc`` package (once).

    Returns:
        The same parser, e.g. ``configure_parser(Parser(plant)).AddModels(url=BATON_URL)``.
    """
    if not parser.package_map().Contains("gripmpc"):
        parser.package_map().AddPackageXml(filename=str(_MODELS / "package.xml"))
    return parser


def add_model(parser: Parser, url: str) -> list[ModelInstanceIndex]:
    """Add the models of one of the shipped SDF files, by its ``package://gripmpc/...`` URL.

    The same models as ``parser.AddModels(url=url)``: the file is resolved through the parser's package map
    (see :func:`configure_parser`) and read once per process, and its text is parsed. pydrake 1.51 parses
    these small files from text in about 1 ms, from the file itself in about 30 ms each: most of a handover
    diagram's build time, paid again by every run of a campaign. The shipped files refer to no other file.

    Args:
        parser: a Drake parser (configured here with :func:`configure_parser`).
        url: ``package://gripmpc/<file>.sdf``.

    Returns:
        The added model instances.

    Raises:
        ValueError: if ``url`` is not a ``package://gripmpc/`` URL of an ``.sdf`` file.
    """
    prefix = "package://gripmpc/"
    if not (url.startswith(prefix) and url.endswith(".sdf")):
        raise ValueError(f"url: expected {prefix}<file>.sdf, got {url!r}")
    path = Path(configure_parser(parser).package_map().GetPath("gripmpc")) / url.removeprefix(prefix)
    return parser.AddModelsFromString(_model_text(str(path)), "sdf")


@functools.cache
def _model_text(path: str) -> str:
    """The text of a shipped model file (read once per process)."""
    return Path(path).read_text()


def pad_contact_offset(radius: float) -> float:
    """Finger joint position [m] at which the pad spheres just touch a cylinder of ``radius`` [m].

    The spheres sit at x = +-PAD_SPHERE_X on the pad face, so they touch the cylinder where
    sqrt(x^2 + q^2) = radius + PAD_SPHERE_RADIUS.
    """
    return float(np.sqrt((radius + PAD_SPHERE_RADIUS) ** 2 - PAD_SPHERE_X**2))


def baton_radius_range() -> tuple[float, float]:
    """(smallest, largest) baton radius [m] the giver's fingers can hold: the radii at which the pad spheres
    touch the baton with the finger joints at the ends of their travel (:data:`GIVER_FINGER_TRAVEL`),
    ``r = sqrt(q^2 + PAD_SPHERE_X^2) - PAD_SPHERE_RADIUS``, the inverse of :func:`pad_contact_offset`."""
    low, high = (float(np.hypot(q, PAD_SPHERE_X)) - PAD_SPHERE_RADIUS for q in GIVER_FINGER_TRAVEL)
    return low, high


@dc.dataclass(frozen=True)
class HandoverScene:
    """Handles of the models that :func:`add_handover_scene` added.

    Attributes:
        giver: model instance of the giver gripper (actuators: left, right finger slider).
        baton: model instance of the baton (one free body, ``baton``).
        taker: model instance of the taker hand (actuators: x, y, z, left, right finger slider).
        wrist_weld: the weld joint world -> giver palm (child frame = G); its reaction is the F/T reading.
        X_WG: pose of the giver's grasp frame G in the world.
        baton_body: the baton's rigid body.
        giver_fingers: the giver's (left, right) finger joints; q = y_G of the pad face [m].
        taker_fingers: the taker's (left, right) finger joints.
        taker_carriage: the taker's (x, y, z) carriage joints; q = position of H in W [m].
    """

    giver: ModelInstanceIndex
    baton: ModelInstanceIndex
    taker: ModelInstanceIndex
    wrist_weld: WeldJoint
    X_WG: RigidTransform
    baton_body: RigidBody
    giver_fingers: tuple[PrismaticJoint, PrismaticJoint]
    taker_fingers: tuple[PrismaticJoint, PrismaticJoint]
    taker_carriage: tuple[PrismaticJoint, PrismaticJoint, PrismaticJoint]


def add_handover_scene(
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    *,
    baton_radius: float = 0.02,
    baton_length: float = 0.30,
    mu: float = 0.5,
    X_WG: RigidTransform | None = None,
    taker_kp: float = 2000.0,
    taker_kd: float = 100.0,
) -> HandoverScene:
    """Add the giver gripper (welded at ``X_WG``), the baton and the taker hand to an unfinalized plant.

    Sets the baton's geometry to the given size, every collision geometry's Coulomb friction to ``mu``
    (so the combined friction of any pair is ``mu``), and SAP PD gains on the taker's carriage actuators.
    Call :func:`set_default_poses` after this to place the baton and the joints, and
    :func:`set_baton_mass_properties` on each plant context to apply the baton mass.

    Args:
        plant: a discrete MultibodyPlant registered with ``scene_graph``, not finalized.
        scene_graph: its SceneGraph.
        baton_radius: baton cylinder radius [m], > 0.
        baton_length: baton cylinder length [m], > 0.
        mu: friction coefficient (static = dynamic) of every contact, > 0.
        X_WG: pose of the giver's grasp frame G in W (default: identity).
        taker_kp: stiffness [N/m] of the taker carriage's implicit PD, > 0.
        taker_kd: damping [N s/m] of the taker carriage's implicit PD, >= 0.

    Returns:
        The model handles.

    Raises:
        ValueError: if a size, mu or gain is out of range, or the plant is already finalized.
    """
    for name, value, low in (
        ("baton_radius", baton_radius, 0.0),
        ("baton_length", baton_length, 0.0),
        ("mu", mu, 0.0),
        ("taker_kp", taker_kp, 0.0),
    ):
        if not (np.isfinite(value) and value > low):
            raise ValueError(f"{name}: expected a finite value > {low}, got {value}")
    if not (np.isfinite(taker_kd) and taker_kd >= 0):
        raise ValueError(f"taker_kd: expected a finite value >= 0, got {taker_kd}")
    if plant.is_finalized():
        raise ValueError("plant: already finalized; add the handover scene before Finalize()")
    X_WG = RigidTransform() if X_WG is None else X_WG

    parser = configure_parser(Parser(plant))
    (giver,) = add_model(parser, GIVER_URL)
    (baton,) = add_model(parser, BATON_URL)
    (taker,) = add_model(parser, TAKER_URL)
    wrist_weld = plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("palm", giver), X_WG)

    baton_body = plant.GetBodyByName("baton", baton)
    source_id = plant.get_source_id()
    inspector = scene_graph.model_inspector()
    frame_id = plant.GetBodyFrameIdOrThrow(baton_body.index())
    for geometry_id in inspector.GetGeometries(frame_id):
        scene_graph.ChangeShape(source_id, geometry_id, Cylinder(baton_radius, baton_length))
    for body in (plant.get_body(BodyIndex(i)) for i in range(plant.num_bodies())):
        for geometry_id in plant.GetCollisionGeometriesForBody(body):
            props = ProximityProperties(inspector.GetProximityProperties(geometry_id))
            props.UpdateProperty("material", "coulomb_friction", CoulombFriction(mu, mu))
            scene_graph.AssignRole(source_id, geometry_id, props, RoleAssign.kReplace)

    for name in TAKER_CARRIAGE_JOINTS:
        actuator = plant.GetJointActuatorByName(name, taker)
        actuator.set_controller_gains(PdControllerGains(p=taker_kp, d=taker_kd))

    return HandoverScene(
        giver=giver,
        baton=baton,
        taker=taker,
        wrist_weld=wrist_weld,
        X_WG=X_WG,
        baton_body=baton_body,
        giver_fingers=tuple(plant.GetJointByName(n, giver) for n in FINGER_JOINTS),
        taker_fingers=tuple(plant.GetJointByName(n, taker) for n in FINGER_JOINTS),
        taker_carriage=tuple(plant.GetJointByName(n, taker) for n in TAKER_CARRIAGE_JOINTS),
    )


def set_default_poses(
    plant: MultibodyPlant,
    scene: HandoverScene,
    *,
    baton_radius: float,
    baton_grip_offset: float,
    taker_start: tuple[float, float, float],
    taker_open: float,
) -> None:
    """Set the default state: baton between the giver's closed fingers, the taker's hand open and away.

    Args:
        plant: the plant of ``scene`` (finalized or not).
        scene: handles from :func:`add_handover_scene`.
        baton_radius: baton radius [m] (the giver's pads start touching it).
        baton_grip_offset: height [m] of the giver's grasp centre above the baton's centre (the baton hangs
            with its centre at z_G = -baton_grip_offset).
        taker_start: (3,) initial position [m] of the taker's grasp frame H in W.
        taker_open: opening [m] of each taker finger (pad face |y| from H).
    """
    X_WB = scene.X_WG @ RigidTransform([0.0, 0.0, -baton_grip_offset])
    plant.SetDefaultFloatingBaseBodyPose(scene.baton_body, X_WB)
    q = pad_contact_offset(baton_radius)
    left, right = scene.giver_fingers
    left.set_default_translation(q)
    right.set_default_translation(-q)
    for joint, value in zip(scene.taker_carriage, taker_start, strict=True):
        joint.set_default_translation(float(value))
    left, right = scene.taker_fingers
    left.set_default_translation(taker_open)
    right.set_default_translation(-taker_open)


def cylinder_inertia(mass: float, radius: float, length: float) -> SpatialInertia:
    """Spatial inertia of a solid cylinder (axis z) about its centre.

    Ixx = Iyy = m (3 r^2 + L^2) / 12, Izz = m r^2 / 2.

    Raises:
        ValueError: if a value is not finite and > 0.
    """
    for name, value in (("baton_mass", mass), ("baton_radius", radius), ("baton_length", length)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name}: expected a finite value > 0, got {value}")
    return SpatialInertia(mass, np.zeros(3), UnitInertia.SolidCylinder(radius, length, [0.0, 0.0, 1.0]))


def set_baton_mass_properties(plant, plant_context, scene: HandoverScene, *, mass, radius, length) -> None:
    """Apply the scenario's baton mass [kg] and size [m] (solid cylinder inertia) to a plant context.

    Raises:
        ValueError: if a value is not finite and > 0.
    """
    scene.baton_body.SetSpatialInertiaInBodyFrame(plant_context, cylinder_inertia(mass, radius, length))


def model_mass(plant: MultibodyPlant, instance: ModelInstanceIndex, plant_context=None) -> float:
    """Total mass [kg] of one model instance (default context unless given)."""
    context = plant_context or plant.CreateDefaultContext()
    return float(plant.CalcTotalMass(context, [instance]))


def actuator_indices(plant: MultibodyPlant, instance: ModelInstanceIndex) -> list[JointActuatorIndex]:
    """Joint actuator indices of one model instance, in the order of its actuation input port."""
    return plant.GetJointActuatorIndices(instance)
