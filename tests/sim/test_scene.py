"""The handover scene: models load offline by package://, the gripper holds the baton by friction, the wrist
sensor reads the held weight. A constant grip source stands in for the controller here (test-only)."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from gripmpc.sim.scenario import HandoverScenario
from gripmpc.sim.scene import (
    BATON_URL,
    GIVER_FINGER_TRAVEL,
    GIVER_URL,
    TAKER_URL,
    add_handover_scene,
    add_model,
    baton_radius_range,
    configure_parser,
    model_mass,
    pad_contact_offset,
    set_baton_mass_properties,
    set_default_poses,
)
from gripmpc.sim.sensors import WristForceTorqueSensor
from gripmpc.systems.actuator import GripActuator

G = 9.81


# The scene's friction behaviour is checked both at a 1 ms step with Drake's default SAP settings and with the
# plant config the scenarios use by default (HandoverScenario().plant_config).
PLANT_CONFIGS = {
    "1ms": lambda: MultibodyPlantConfig(
        time_step=1e-3, discrete_contact_approximation="sap", contact_model="point"
    ),
    "scenario_default": lambda: HandoverScenario().plant_config,
}


def build_hold(
    mass: float, grip: float, mu: float = 0.5, *, taker_weight: float = 0.5 * G, plant_config: str = "1ms"
):
    """Giver holding the baton with a constant grip [N]; the taker waits open and away (PD holds it)."""
    builder = DiagramBuilder()
    config = PLANT_CONFIGS[plant_config]()
    plant, scene_graph = AddMultibodyPlant(config, builder)
    scene = add_handover_scene(plant, scene_graph, mu=mu)
    set_default_poses(
        plant,
        scene,
        baton_radius=0.02,
        baton_grip_offset=0.07,
        taker_start=(0.25, 0.0, -0.15),
        taker_open=0.045,
    )
    plant.Finalize()
    sensor = builder.AddNamedSystem(
        "wrist_sensor", WristForceTorqueSensor(plant, scene.wrist_weld, scene.giver)
    )
    actuator = builder.AddNamedSystem("grip_actuator", GripActuator(initial_grip=grip))
    command = builder.AddNamedSystem("stand_in_grip", ConstantVectorSource([grip]))
    taker_u = builder.AddSystem(ConstantVectorSource([0.0, 0.0, taker_weight, 5.0, -5.0]))
    taker_xd = builder.AddSystem(ConstantVectorSource([0.25, 0.0, -0.15, 0, 0, 0, 0, 0, 0, 0]))
    builder.Connect(plant.get_reaction_forces_output_port(), sensor.GetInputPort("reaction_forces"))
    builder.Connect(command.get_output_port(), actuator.GetInputPort("grip_force_command"))
    builder.Connect(actuator.GetOutputPort("finger_forces"), plant.get_actuation_input_port(scene.giver))
    builder.Connect(taker_u.get_output_port(), plant.get_actuation_input_port(scene.taker))
    builder.Connect(taker_xd.get_output_port(), plant.get_desired_state_input_port(scene.taker))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    set_baton_mass_properties(plant, plant_context, scene, mass=mass, radius=0.02, length=0.30)
    return simulator, plant, scene, sensor


def baton_z(simulator, plant, scene) -> float:
    context = plant.GetMyContextFromRoot(simulator.get_context())
    return float(plant.EvalBodyPoseInWorld(context, scene.baton_body).translation()[2])


def test_models_load_offline_by_package_url():
    plant = MultibodyPlant(1e-3)
    parser = configure_parser(Parser(plant))
    assert configure_parser(parser) is parser  # idempotent
    for name in ("gripper", "baton", "taker_hand"):
        assert len(parser.AddModels(url=f"package://gripmpc/{name}.sdf")) == 1


def test_scene_actuators_and_masses_are_as_designed():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    scene = add_handover_scene(plant, scene_graph)
    plant.Finalize()
    # SDF implicit actuators: 2 finger actuators on the giver, x/y/z carriage + 2 fingers on the taker.
    assert plant.get_actuation_input_port(scene.giver).size() == 2
    assert plant.get_actuation_input_port(scene.taker).size() == 5
    assert plant.get_desired_state_input_port(scene.taker).size() == 10
    assert model_mass(plant, scene.giver) == pytest.approx(0.6)  # palm 0.5 + 2 x 0.05 (SDF)
    assert model_mass(plant, scene.taker) == pytest.approx(0.9)


@pytest.mark.parametrize("bad", [dict(mu=0.0), dict(baton_radius=-0.01), dict(taker_kp=float("nan"))])
def test_bad_scene_arguments_raise_naming_them(bad):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    with pytest.raises(ValueError, match=next(iter(bad))):
        add_handover_scene(plant, scene_graph, **bad)


@pytest.mark.parametrize("plant_config", sorted(PLANT_CONFIGS))
@pytest.mark.parametrize("mass", [0.8, 1.8])
def test_gripper_holds_the_baton_by_friction_and_the_wrist_reads_its_weight(mass, plant_config):
    """Grip 1.5 x the no-slip minimum m g / (2 mu): the baton must not move and the sensor reads (0, 0, m g).

    Must not pass merely because gravity is off or the mass is not applied: the next test drops it."""
    grip = 1.5 * mass * G / (2 * 0.5)
    simulator, plant, scene, sensor = build_hold(mass, grip, plant_config=plant_config)
    z0 = baton_z(simulator, plant, scene)
    simulator.AdvanceTo(1.0)
    assert abs(baton_z(simulator, plant, scene) - z0) < 1e-4  # < 0.1 mm in 1 s
    wrench = sensor.GetOutputPort("wrench").Eval(sensor.GetMyContextFromRoot(simulator.get_context()))
    np.testing.assert_allclose(wrench[:3], [0.0, 0.0, mass * G], atol=0.01 * mass * G)
    np.testing.assert_allclose(wrench[3:], 0.0, atol=1e-3)  # zeroed: the gripper's own weight torque removed


@pytest.mark.parametrize("plant_config", sorted(PLANT_CONFIGS))
def test_too_weak_a_grip_drops_the_heavy_baton(plant_config):
    grip = 0.8 * 1.8 * G / (2 * 0.5)
    simulator, plant, scene, sensor = build_hold(1.8, grip, plant_config=plant_config)
    simulator.AdvanceTo(0.5)
    assert baton_z(simulator, plant, scene) < -0.2  # fell well below the fingers
    wrench = sensor.GetOutputPort("wrench").Eval(sensor.GetMyContextFromRoot(simulator.get_context()))
    np.testing.assert_allclose(wrench[:3], 0.0, atol=0.05)  # empty gripper reads zero


def _giver_pads(simulator, plant, scene):
    """(finger name, pad sphere centre in W (3,), radius [m]) of every giver pad, from SceneGraph's poses."""
    context = plant.GetMyContextFromRoot(simulator.get_context())
    query = plant.get_geometry_query_input_port().Eval(context)
    pads = []
    for joint in scene.giver_fingers:
        for geometry_id in plant.GetCollisionGeometriesForBody(joint.child_body()):
            shape = query.inspector().GetShape(geometry_id)
            pads.append(
                (joint.child_body().name(), query.GetPoseInWorld(geometry_id).translation(), shape.radius())
            )
    return pads


def _distance_from_baton_axis(simulator, plant, scene, p_W: np.ndarray) -> float:
    """Distance [m] of a point in W from the baton's axis (its body frame's z axis, through its centre)."""
    X_WB = plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(simulator.get_context()), scene.baton_body)
    axis, d = X_WB.rotation().matrix()[:, 2], p_W - X_WB.translation()
    return float(np.linalg.norm(d - (d @ axis) * axis))


def _giver_forces_on_baton(simulator, plant, scene) -> dict[str, list]:
    """Finger name -> [(contact point in W, force on the baton in W)] of the giver's pad contacts."""
    context = plant.GetMyContextFromRoot(simulator.get_context())
    results = plant.get_contact_results_output_port().Eval(context)
    fingers = {joint.child_body().index(): joint.child_body().name() for joint in scene.giver_fingers}
    baton = scene.baton_body.index()
    out = {name: [] for name in fingers.values()}
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        a, b = info.bodyA_index(), info.bodyB_index()
        if b == baton and a in fingers:  # contact_force() is the force on body B
            out[fingers[a]].append((info.contact_point(), info.contact_force()))
        elif a == baton and b in fingers:
            out[fingers[b]].append((info.contact_point(), -info.contact_force()))
    return out


def test_pads_start_touching_the_baton():
    """At t = 0 every giver pad sphere touches the r = 20 mm baton: its centre lies r + 2 mm from the baton's
    axis (read from SceneGraph, so a wrong finger offset, pad position or radius fails), and with no squeeze
    no pad presses on it (a pad set inside the baton would push with the contact stiffness)."""
    simulator, plant, scene, _ = build_hold(0.8, grip=0.0)
    simulator.Initialize()
    pads = _giver_pads(simulator, plant, scene)
    assert len(pads) == 8 and {name for name, _, _ in pads} == {"left_finger", "right_finger"}
    for _, centre, radius in pads:
        assert radius == pytest.approx(0.002)  # the SDF's pad spheres
        assert _distance_from_baton_axis(simulator, plant, scene, centre) == pytest.approx(0.022, abs=1e-9)
    forces = _giver_forces_on_baton(simulator, plant, scene)
    total = sum(np.linalg.norm(f) for contacts in forces.values() for _, f in contacts)
    assert total < 1e-6


@pytest.mark.parametrize("grip", [1.5 * 0.8 * G / (2 * 0.5), 25.0])
def test_a_squeeze_reaches_the_baton_through_every_pad(grip):
    """Held still with a constant grip F [N] per finger: force balance on each finger (its slider along y_G
    carries only the actuator force) makes its pads push the baton with F along the squeeze axis y_G = y_W,
    and their friction carries the 0.8 kg baton's weight m g along z. The contact points lie on the baton's
    surface (within the sub-millimetre penetration) and every pad takes a share."""
    simulator, plant, scene, _ = build_hold(0.8, grip)
    simulator.AdvanceTo(0.3)
    forces = _giver_forces_on_baton(simulator, plant, scene)
    assert [len(forces[name]) for name in ("left_finger", "right_finger")] == [4, 4]
    left = sum(f for _, f in forces["left_finger"])
    right = sum(f for _, f in forces["right_finger"])
    assert left[1] == pytest.approx(-grip, rel=1e-3)  # the left finger (+y) pushes the baton towards -y
    assert right[1] == pytest.approx(grip, rel=1e-3)
    assert (left + right)[2] == pytest.approx(0.8 * G, rel=1e-3)  # friction holds the weight
    assert (left + right)[0] == pytest.approx(0.0, abs=1e-6)
    for contacts in forces.values():
        for point, f in contacts:
            assert abs(_distance_from_baton_axis(simulator, plant, scene, point) - 0.02) < 2e-4
            assert abs(f[1]) > 0.2 * grip / 4  # no pad idle


@pytest.mark.parametrize("url", [GIVER_URL, BATON_URL, TAKER_URL])
def test_add_model_adds_what_the_file_parser_adds(url):
    """add_model parses the file's text: the same bodies (names, masses, inertias), joints, actuators and
    collision geometries (shapes, poses, friction) as Drake's own parse of the file."""
    from pydrake.geometry import SceneGraph
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plants = []
    for by_text in (True, False):
        plant = MultibodyPlant(1e-3)
        scene_graph = SceneGraph()
        plant.RegisterAsSourceForSceneGraph(scene_graph)
        parser = configure_parser(Parser(plant))
        (instance,) = add_model(parser, url) if by_text else parser.AddModels(url=url)
        plant.Finalize()
        plants.append((plant, scene_graph, instance))

    def summary(plant, scene_graph, instance):
        context = plant.CreateDefaultContext()
        inspector = scene_graph.model_inspector()
        bodies = []
        for index in plant.GetBodyIndices(instance):
            body = plant.get_body(index)
            geometries = [
                (
                    type(inspector.GetShape(g)).__name__,
                    inspector.GetPoseInFrame(g).GetAsMatrix4().round(12).tolist(),
                    inspector.GetProximityProperties(g)
                    .GetProperty("material", "coulomb_friction")
                    .static_friction(),
                )
                for g in plant.GetCollisionGeometriesForBody(body)
            ]
            inertia = body.CalcSpatialInertiaInBodyFrame(context).CopyToFullMatrix6()
            bodies.append((body.name(), body.get_mass(context), inertia.tolist(), geometries))
        joints = [plant.get_joint(j).name() for j in plant.GetJointIndices(instance)]
        actuators = [plant.get_joint_actuator(a).name() for a in plant.GetJointActuatorIndices(instance)]
        return plant.GetModelInstanceName(instance), bodies, joints, actuators

    by_text, by_file = (summary(*p) for p in plants)
    assert by_text == by_file
    assert by_text[1]  # it has bodies


def test_add_model_names_a_bad_url():
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    with pytest.raises(ValueError, match=r"url: expected package://gripmpc/<file>.sdf, got 'baton.sdf'"):
        add_model(Parser(MultibodyPlant(1e-3)), "baton.sdf")


def test_the_baton_radius_range_is_the_giver_fingers_travel_in_the_sdf():
    """GIVER_FINGER_TRAVEL is the finger joints' limits as the plant parses them; a baton at either end of
    baton_radius_range() is touched by the pads with a finger at that limit."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    scene = add_handover_scene(plant, scene_graph)
    plant.Finalize()
    left, right = scene.giver_fingers
    assert (left.position_lower_limits()[0], left.position_upper_limits()[0]) == GIVER_FINGER_TRAVEL
    assert (-right.position_upper_limits()[0], -right.position_lower_limits()[0]) == GIVER_FINGER_TRAVEL
    low, high = baton_radius_range()
    assert pad_contact_offset(low) == pytest.approx(GIVER_FINGER_TRAVEL[0], abs=1e-12)
    assert pad_contact_offset(high) == pytest.approx(GIVER_FINGER_TRAVEL[1], abs=1e-12)
    # by hand: r = sqrt(q^2 + 7 mm^2) - 2 mm
    assert (low, high) == pytest.approx((np.hypot(0.004, 0.007) - 0.002, np.hypot(0.06, 0.007) - 0.002))
