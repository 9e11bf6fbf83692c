"""Letting a finished diagram go (gripmpc.systems.lifetime): a released diagram and its Python systems are
freed, which pydrake 1.51 alone never does.

Each check holds only a weak reference to a system and asks whether it survives ``gc.collect()``. The
checks of pydrake's own behaviour say why the module exists: should they fail, pydrake frees such diagrams
itself and the module can go.
"""

import gc
import weakref

import pytest
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from gripmpc.sim.contact import TakerTouch
from gripmpc.sim.recording import HandoverMonitor
from gripmpc.sim.scene import add_handover_scene
from gripmpc.systems.lifetime import release_diagram, weak_callback


class _Source(LeafSystem):
    """One output y = value, computed by a bound method held weakly or strongly by the port."""

    def __init__(self, value: float, *, weak: bool):
        super().__init__()
        self.value = value
        self.DeclareVectorOutputPort("y", 1, weak_callback(self._calc) if weak else self._calc)

    def _calc(self, context, output):
        output.SetAtIndex(0, self.value)


def _built(*systems):
    builder = DiagramBuilder()
    for system in systems:
        builder.AddSystem(system)
    return builder.Build()


def test_a_weak_callback_computes_what_its_method_computes():
    source = _Source(2.5, weak=True)
    diagram = _built(source)
    context = source.GetMyContextFromRoot(diagram.CreateDefaultContext())
    assert source.GetOutputPort("y").Eval(context)[0] == 2.5


@pytest.mark.parametrize(("weak", "freed"), [(True, True), (False, False)], ids=["weak", "bound"])
def test_a_released_diagram_is_freed_when_its_ports_hold_their_systems_weakly(weak, freed):
    """With the bound method itself in the port (C++ holds it, out of the collector's sight) the system
    survives even a released diagram: pydrake 1.51's output-port callbacks keep their system alive."""
    source = _Source(1.0, weak=weak)
    alive = weakref.ref(source)
    diagram = _built(source)
    del source
    assert release_diagram(diagram) >= 2  # the diagram, its builder and the system had peers
    del diagram
    gc.collect()
    assert (alive() is None) is freed


def test_pydrake_keeps_an_unreleased_diagram_alive():
    source = _Source(1.0, weak=True)
    alive = weakref.ref(source)
    diagram = _built(source)
    del source, diagram
    gc.collect()
    assert alive() is not None  # fails once pydrake frees such diagrams itself (then lifetime.py can go)


def test_the_monitor_and_the_taker_touch_go_with_their_released_diagram():
    builder = DiagramBuilder()
    plant_config = MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="sap")
    plant, scene_graph = AddMultibodyPlant(plant_config, builder)
    scene = add_handover_scene(plant, scene_graph)
    plant.Finalize()
    touch = builder.AddSystem(TakerTouch(plant, scene))
    monitor = builder.AddSystem(HandoverMonitor(plant, scene))
    builder.Connect(plant.get_contact_results_output_port(), touch.GetInputPort("contact_results"))
    builder.Connect(plant.get_contact_results_output_port(), monitor.GetInputPort("contact_results"))
    builder.Connect(plant.get_body_poses_output_port(), monitor.GetInputPort("body_poses"))
    builder.Connect(
        plant.get_body_spatial_velocities_output_port(), monitor.GetInputPort("body_spatial_velocities")
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    assert touch.GetOutputPort("touch").Eval(touch.GetMyContextFromRoot(context)).shape == (4,)
    assert monitor.GetOutputPort("truth").Eval(monitor.GetMyContextFromRoot(context)).size > 0
    alive = [weakref.ref(touch), weakref.ref(monitor)]
    del touch, monitor, context, plant, scene_graph, scene, builder
    release_diagram(diagram)
    del diagram
    gc.collect()
    assert [ref() for ref in alive] == [None, None]


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="diagram: expected a pydrake Diagram, got LeafSystem"):
        release_diagram(LeafSystem())
    with pytest.raises(ValueError, match="method: expected a bound method"):
        weak_callback(len)
