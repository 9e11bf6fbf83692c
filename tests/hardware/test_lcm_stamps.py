"""The wrench stamps' unit across the boundary (lock step over memq://): the stand-in speaks the configured
unit, and a controller configured for the other one reports it at once and holds the grip."""

import re

import numpy as np
import pytest
from drake import lcmt_force_torque

from gripmpc.hardware import HardwareConfig
from gripmpc.hardware.lcm_interface import STAMP_UNITS, stamp_unit_report

DT = 1.0 / 120.0


class StampProbe:
    """A link fault on the wrench channel that keeps each message's stamp and, with ``scale``, re-stamps it
    (``scale`` 1000: a sensor stamping in µs, where the stand-in stamps in ms)."""

    def __init__(self, channel: str, scale: int = 1):
        self.channel, self.scale, self.stamps = channel, scale, []

    def __call__(self, channel: str, data: bytes) -> list:
        if channel != self.channel:
            return [data]
        msg = lcmt_force_torque.decode(data)
        self.stamps.append(msg.timestamp)
        msg.timestamp *= self.scale
        return [msg.encode()]


@pytest.mark.parametrize("unit", ["ms", "us"])
def test_the_stand_in_stamps_in_the_configured_unit_and_the_controller_takes_every_sample(make_pair, unit):
    config = HardwareConfig(lcm_url="memq://", wrench_stamp_unit=unit)
    probe = StampProbe(config.wrench_channel)
    pair = make_pair(["simulation_duration=1.0"], config, up_fault=probe)
    pair.run()
    # The stand-in publishes after each of its ticks: sample k at (k + 1) periods, in whole counts of unit.
    k = np.arange(len(probe.stamps))
    np.testing.assert_array_equal(probe.stamps, np.round((k + 1) * DT / STAMP_UNITS[unit]))
    m = pair.station.metrics()
    assert m["wrench_messages"] == {
        **dict.fromkeys(m["wrench_messages"], 0),
        "accepted": pair.station.ticks - 1,  # every sample but the last one sent
    }
    assert m["wrench_stamp_unit"] == unit and m["wrench_stamp_fault"] is None
    assert m["wrench_stamp_rate"] == pytest.approx(1.0, abs=0.05)
    s = pair.station.signals()
    np.testing.assert_allclose(
        s["wrench_timestamp_us"][1:], (k[:-1] + 1) * DT * 1e6, atol=0.5e3 if unit == "ms" else 1
    )
    assert not s["stamp_fault"].any() and not m["faulted"]


def test_a_sensor_stamping_in_microseconds_against_the_default_is_reported_and_the_grip_held(make_pair):
    """The stand-in's stamps ×1000 on the way (a driver that copies a µs utime into the field): the
    controller (default: ms) reports it at the fifth sample, 42 ms into the run, with the report naming the
    field and 'us'; it never releases and holds the hold grip; it ends faulted, its status line says so."""
    config = HardwareConfig(lcm_url="memq://")
    pair = make_pair(
        ["simulation_duration=2.5"], config, up_fault=StampProbe(config.wrench_channel, scale=1000)
    )
    pair.run()
    station = pair.station
    m, s = station.metrics(), station.signals()
    first = int(np.argmax(s["stamp_fault"]))
    assert s["stamp_fault"][first:].all() and s["t"][first] == pytest.approx(5 * DT)
    assert m["wrench_stamp_rate"] == pytest.approx(1000.0, rel=0.05)
    assert m["wrench_stamp_fault"] == stamp_unit_report(m["wrench_stamp_rate"], "ms")
    assert "set hardware.wrench_stamp_unit=us" in m["wrench_stamp_fault"]
    assert m["faulted"] and m["release_start_s"] is None and m["stale_wrench_events"] == 0
    assert np.all(s["wrench_valid"][first:] == 0.0)
    scenario = pair.standin.scenario
    np.testing.assert_array_equal(s["grip_command"], np.full(station.ticks, scenario.controller.hold_grip))
    assert re.match(r"t=\s+2\.49 s  STAMPS   grip  20\.00 N", station.status_line()), station.status_line()
