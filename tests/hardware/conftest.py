"""Fixtures of the hardware tests: the controller station and the stand-in joined over two memq:// handles."""

import dataclasses as dc

import pytest
from pydrake.lcm import DrakeLcm

from gripmpc.hardware import ControllerStation, HardwareConfig, StandIn
from gripmpc.hardware.loop import Link, run_lockstep
from gripmpc.models import load_forecaster
from gripmpc.systems.scenario import load_scenario


@pytest.fixture(scope="session")
def forecaster():
    """The shipped forecaster, loaded once for every controller built here."""
    return load_forecaster()


@dc.dataclass
class Pair:
    """A controller station and a stand-in, each on its own memq:// handle, joined by two links."""

    station: ControllerStation
    standin: StandIn
    up: Link  # robot -> controller: wrench, status
    down: Link  # controller -> robot: commands
    lcm_controller: DrakeLcm
    lcm_robot: DrakeLcm

    def run(self) -> None:
        run_lockstep(
            self.station,
            self.standin,
            up=self.up,
            down=self.down,
            lcm_controller=self.lcm_controller,
            lcm_robot=self.lcm_robot,
        )
        self.station.hold_and_close()


@pytest.fixture(scope="session")
def make_pair(forecaster):
    """``make_pair(overrides, config=None, up_fault=None, log_path=None)`` -> :class:`Pair`."""

    def make(overrides=(), config=None, *, up_fault=None, log_path=None) -> Pair:
        scenario = load_scenario(overrides=["replay=false", *overrides])
        config = config or HardwareConfig(lcm_url="memq://")
        lc, lr = DrakeLcm("memq://"), DrakeLcm("memq://")
        station = ControllerStation(scenario, config, lc, forecaster=forecaster, log_path=log_path)
        standin = StandIn(scenario, config, lr)
        up = Link(lr, lc, [config.wrench_channel, config.status_channel], fault=up_fault)
        down = Link(lc, lr, [config.command_channel])
        return Pair(station, standin, up, down, lc, lr)

    return make
