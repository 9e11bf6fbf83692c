"""gripmpc: human-like, model-predictive grip-force control for robot-to-human handovers.

Subpackages (import them explicitly; this module imports none of them):
    gripmpc.data     handover recordings: readers, CSV, alignment, tare, synthetic generator (numpy)
    gripmpc.models   learned grip-force forecasters, baselines, training, evaluation (torch)
    gripmpc.control  actuator models, friction cones, the grip MPC (numpy, osqp, python-control)
    gripmpc.systems  Drake LeafSystems that run on the robot, and the builders that wire them (pydrake)
    gripmpc.hardware the controller behind LCM on a robot, its drivers and replay (pydrake)
    gripmpc.sim      the simulated handover: scene, scenario, diagram, takers, stand-in robot (pydrake)
"""

__version__ = "0.1.0"
