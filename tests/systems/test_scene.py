"""The handover scene: models load offline by package://, the gripper holds the baton by friction, the wrist
sensor reads the held weight. A constant grip source stands in for the controller here (test-only)."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from gripmpc.systems.actuator import GripActuator
from gripmpc.systems.scenario import HandoverScenario
from gripmpc.systems.scene import (
    add_handover_scene,
    configure_parser,
    model_mass,
    pad_contact_offset,
    set_baton_mass_properties,
    set_default_poses,
)
from gripmpc.systems.sensors import WristForceTorqueSensor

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


def test_pads_start_touching_the_baton():
    # Spheres of r = 2 mm at x = +-7 mm just touch an r = 20 mm cylinder: sqrt(7^2 + q^2) = 22 mm.
    assert pad_contact_offset(0.02) == pytest.approx(np.sqrt(0.022**2 - 0.007**2))
