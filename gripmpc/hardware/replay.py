"""Replay a recorded controller run: its logged messages, tick by tick, through a fresh controller.

The station logs, for every tick, the wrench and status messages it used (stamped with the tick's time) and
then the command it sent. Replaying feeds each tick's messages to a new station (over ``memq://``, no
network) and compares the command it publishes with the logged one, byte for byte (utime included).
"""

from pathlib import Path

from gripmpc.hardware.config import HardwareConfig
from gripmpc.hardware.lcmlog import read_log
from gripmpc.systems.builders import ControllerConfig


def replay_log(
    path: str | Path, controller: ControllerConfig, config: HardwareConfig, *, forecaster=None
) -> dict:
    """Feed a controller log back through :class:`~gripmpc.hardware.station.ControllerStation`.

    Args:
        path: the LCM log the station wrote (``log_path``).
        controller, config: the run's controller and hardware configs (its ``controller.yaml`` and
            ``hardware.yaml``).
        forecaster: for the ``lstm`` policy, an already loaded forecaster.

    Returns:
        ``{"ticks", "identical", "first_mismatch_tick"}``: commands replayed, how many are identical to the
        logged ones, and the first tick that differs (None if none).

    Raises:
        ValueError: if the file is not an LCM log (names the file and byte).
    """
    from pydrake.lcm import DrakeLcm

    from gripmpc.hardware.station import ControllerStation

    lcm = DrakeLcm("memq://")
    station = ControllerStation(controller, config, lcm, forecaster=forecaster)
    replayed: list[bytes] = []
    lcm.Subscribe(config.command_channel, replayed.append)
    ticks = identical = 0
    first = None
    for event in read_log(path):
        if event.channel != config.command_channel:
            lcm.Publish(event.channel, event.data)
            continue
        lcm.HandleSubscriptions(0)  # this tick's inputs reach the station
        station.tick()
        lcm.HandleSubscriptions(0)  # its command reaches `replayed`
        same = bool(replayed) and replayed[-1] == event.data
        identical += same
        if not same and first is None:
            first = ticks
        ticks += 1
    return {"ticks": ticks, "identical": identical, "first_mismatch_tick": first}
