"""Fixtures of the hardware tests: the controller station and the stand-in joined over two memq:// handles;
a network namespace of its own for tests that run processes over UDP multicast."""

import dataclasses as dc
import shutil
import subprocess
import uuid

import pytest
from pydrake.lcm import DrakeLcm

from gripmpc.hardware import ControllerStation, HardwareConfig
from gripmpc.hardware.loop import Link, run_lockstep
from gripmpc.models import load_forecaster
from gripmpc.sim.scenario import load_scenario
from gripmpc.sim.standin import StandIn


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
        scenario = load_scenario(overrides=["output.replay=false", *overrides])
        config = config or HardwareConfig(lcm_url="memq://")
        lc, lr = DrakeLcm("memq://"), DrakeLcm("memq://")
        station = ControllerStation(scenario.controller, config, lc, forecaster=forecaster, log_path=log_path)
        standin = StandIn(scenario, config, lr)
        up = Link(lr, lc, [config.wrench_channel, config.status_channel], fault=up_fault)
        down = Link(lc, lr, [config.command_channel])
        return Pair(station, standin, up, down, lc, lr)

    return make


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


@pytest.fixture
def netns():
    """A fresh network namespace with its loopback up and a multicast route on it; deleted afterwards.

    Its only interface is the loopback, so processes inside reach each other over ``udpm://...?ttl=0`` and
    nothing reaches the machine's network. Skipped where namespaces cannot be made (not root, no ``ip``).
    """
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command: network namespaces unavailable")
    name = f"gripmpc-{uuid.uuid4().hex[:8]}"
    made = _ip("netns", "add", name)
    if made.returncode != 0:
        pytest.skip(f"cannot create a network namespace (needs root): {made.stderr.strip()}")
    try:
        for cmd in (("link", "set", "lo", "up"), ("route", "add", "224.0.0.0/4", "dev", "lo")):
            step = _ip("netns", "exec", name, "ip", *cmd)
            if step.returncode != 0:
                pytest.skip(f"cannot set up the namespace's loopback: {step.stderr.strip()}")
        yield name
    finally:
        _ip("netns", "del", name)
