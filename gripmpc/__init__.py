"""gripmpc: human-like, model-predictive grip-force control for robot-to-human handovers.

Subpackages (import them explicitly; this module imports none of them):
    gripmpc.data     handover recordings: readers, CSV, alignment, tare, synthetic generator (numpy)
    gripmpc.models   learned grip-force forecasters, baselines, training, evaluation (torch)
    gripmpc.control  actuator models, friction cones, the grip MPC (numpy, osqp, python-control)
    gripmpc.systems  Drake LeafSystems, the handover scene and diagram (pydrake)
"""

__version__ = "0.1.0"
