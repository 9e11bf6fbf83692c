"""gripmpc on a robot: the controller behind LCM (Drake's WSG and F/T messages), its drivers and replay.

* :func:`build_controller_diagram` / :class:`ControllerStation`: the controller half (``gripmpc hardware``);
* :mod:`gripmpc.hardware.loop`: real-time and lock-step drivers; :func:`replay_log`: a recorded run's
  messages back through a fresh controller.

The robot half for tests without a robot, the simulated stand-in (``gripmpc simulate --as-hardware``), is
:class:`gripmpc.sim.standin.StandIn`. Nothing in :mod:`gripmpc.systems` imports this package, and this
package imports nothing of :mod:`gripmpc.sim`.
"""

from gripmpc.hardware.config import (
    HardwareConfig,
    StandInConfig,
    load_controller_config,
    load_hardware_config,
)
from gripmpc.hardware.replay import replay_log
from gripmpc.hardware.station import ControllerStation, build_controller_diagram

__all__ = [
    "ControllerStation",
    "HardwareConfig",
    "StandInConfig",
    "build_controller_diagram",
    "load_controller_config",
    "load_hardware_config",
    "replay_log",
]
