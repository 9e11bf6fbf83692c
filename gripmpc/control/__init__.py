"""Grip-force control: actuator models, grasp contacts and friction cones, and the grip MPC (OSQP or DAQP).

Pure numpy/scipy/osqp/daqp/python-control: this package imports neither pydrake nor torch.

    from gripmpc.control import GripMPC, GripMPCConfig
    mpc = GripMPC(GripMPCConfig())       # QP built once; the parallel jaw's condensed QP on DAQP ('auto')
    plan = mpc.solve(reference, load=[0, 0, 7.85], last_command=u)   # reference (70,) [N], load in G [N]
    u = plan.command[0]
    sparse = GripMPC(GripMPCConfig(solver="osqp"))     # the sparse QP on OSQP (any contact layout)
"""

from gripmpc.control.actuator import (
    actuator_observer_gain,
    as_discrete_actuator,
    dc_gain,
    grip_actuator,
    state_from_grip,
    steady_state,
)
from gripmpc.control.grasp import (
    Contact,
    GraspContacts,
    min_no_slip_grip,
    no_slip_floor,
    parallel_jaw,
    pyramid_directions,
)
from gripmpc.control.mpc import GripMPC, GripMPCConfig, GripPlan

__all__ = [
    "Contact",
    "GraspContacts",
    "GripMPC",
    "GripMPCConfig",
    "GripPlan",
    "actuator_observer_gain",
    "as_discrete_actuator",
    "dc_gain",
    "grip_actuator",
    "min_no_slip_grip",
    "no_slip_floor",
    "parallel_jaw",
    "pyramid_directions",
    "state_from_grip",
    "steady_state",
]
