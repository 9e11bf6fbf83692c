"""gripmpc on a robot: the controller behind LCM (Drake's WSG and F/T messages) and a simulated stand-in.

* :func:`build_controller_diagram` / :class:`ControllerStation`: the controller half (``gripmpc hardware``);
* :func:`build_standin_diagram` / :class:`StandIn`: the robot half (``gripmpc simulate --as-hardware``);
* :mod:`gripmpc.hardware.loop`: real-time and lock-step drivers; :func:`replay_log`: a recorded run's
  messages back through a fresh controller.

Nothing in :mod:`gripmpc.systems` imports this package.
"""

from gripmpc.hardware.config import HardwareConfig, StandInConfig, load_hardware_config
from gripmpc.hardware.replay import replay_log
from gripmpc.hardware.standin import StandIn, build_standin_diagram
from gripmpc.hardware.station import ControllerStation, build_controller_diagram

__all__ = [
    "ControllerStation",
    "HardwareConfig",
    "StandIn",
    "StandInConfig",
    "build_controller_diagram",
    "build_standin_diagram",
    "load_hardware_config",
    "replay_log",
]
