"""Faults at the LCM boundary, injected into the link between the stand-in and the controller (memq://).

Each test runs a handover in lock step with one kind of fault and asserts what the controller did with it:
what it counted, which data it used, and the grip it kept.
"""

import math

import numpy as np
import pytest
from drake import lcmt_force_torque, lcmt_schunk_wsg_command, lcmt_schunk_wsg_status

from gripmpc.hardware import HardwareConfig, StandInConfig
from gripmpc.hardware.lcm_interface import STAMP_CHECK_SAMPLES, STAMP_CHECK_SPAN, STAMP_UNITS

STALE_AFTER = 0.05
DT = 1.0 / 120.0
STAMP_S = STAMP_UNITS[HardwareConfig().wrench_stamp_unit]  # [s] per count of the stand-in's stamps


class WrenchFault:
    """A link fault on the wrench channel, by message index; keeps every sample the stand-in sent."""

    def __init__(self, channel: str, plan):
        self.channel, self.plan = channel, plan
        self.sent: dict[int, np.ndarray] = {}  # timestamp [counts of STAMP_S] -> (6,) wrench as sent
        self.held: list[bytes] = []
        self.i = -1

    def __call__(self, channel: str, data: bytes) -> list:
        if channel != self.channel:
            return [data]
        self.i += 1
        msg = lcmt_force_torque.decode(data)
        self.sent[msg.timestamp] = np.array([msg.fx, msg.fy, msg.fz, msg.tx, msg.ty, msg.tz])
        return self.plan(self, self.i, msg, data)


def used_timestamps(signals, sent):
    """The timestamp of the sample each valid tick used (matched by value: noisy samples are unique)."""
    by_value = {tuple(v): ts for ts, v in sent.items()}
    valid = signals["wrench_valid"] > 0.5
    return signals["t"][valid], np.array([by_value[tuple(w)] for w in signals["wrench_G"][valid]])


def test_a_wrench_that_stops_holds_the_grip_never_releases_further_says_so_and_resumes(make_pair):
    """The wrench stops for 0.3 s just after release started: the grip may not fall while it is stale."""
    fault = WrenchFault(
        "WRIST_FORCE_TORQUE", lambda f, i, msg, data: [] if 1.45 <= msg.timestamp * STAMP_S < 1.75 else [data]
    )
    pair = make_pair(["simulation_duration=2.0"], up_fault=fault)
    pair.run()
    m, s = pair.station.metrics(), pair.station.signals()
    assert m["stale_wrench_events"] == 1
    stale = s["wrench_valid"] < 0.5
    ticks = np.flatnonzero(stale[1:]) + 1  # tick 0 has had no message yet
    last_before = max(ts for ts in fault.sent if ts * STAMP_S < 1.45) * STAMP_S
    first_after = min(ts for ts in fault.sent if ts * STAMP_S >= 1.75) * STAMP_S
    assert s["t"][ticks[0]] - last_before == pytest.approx(STALE_AFTER, abs=DT)  # stale after 50 ms
    assert s["t"][ticks[-1]] < first_after  # fresh with the first message back
    assert s["release"][ticks[0]] == 1.0  # release had started
    grip = s["grip_command"]
    held = grip[ticks[0] - 1 : ticks[-1] + 1]
    assert np.all(np.diff(held) >= -1e-12)  # never lower while stale: it holds
    assert held.min() > 1.0  # still gripping: the stall did not let go
    assert np.all(s["controller_status"][ticks, 3] == 2)  # the controller's fault: non-finite wrench
    assert s["wrench_valid"][ticks[-1] + 1 :].min() == 1.0  # fresh again once messages return
    assert not m["faulted"]


def test_a_sensor_driver_restart_recovers_the_wrench_and_the_grip_stays_on_the_floor(make_pair):
    """The sensor's driver is away from 1.0 s to 1.2 s (during the hold), then stamps from 0 again: stale
    once, then the wrench of the new clock is used from its message STAMP_CHECK_SAMPLES and STAMP_CHECK_SPAN
    s after its first (one a tick: the ticks counted by hand from the constants), one restart; no sample
    older than stale_after is ever used, and the grip never drops below the no-slip floor."""
    gone, back = round(1.0 / STAMP_S), round(1.2 / STAMP_S)  # [counts of the sender's stamps]

    def restart(f, i, msg, data):
        if msg.timestamp < gone:
            return [data]
        if msg.timestamp < back:
            return []
        msg.timestamp -= back  # the new clock: 0 at 1.2 s
        return [msg.encode()]

    fault = WrenchFault("WRIST_FORCE_TORQUE", restart)
    pair = make_pair(["simulation_duration=2.0"], up_fault=fault)
    pair.run()
    m, s = pair.station.metrics(), pair.station.signals()
    assert (m["wrench_clock_restarts"], m["stale_wrench_events"]) == (1, 1)
    assert m["wrench_messages"]["restarts"] == 1
    bound = max(STAMP_CHECK_SAMPLES - 1, math.ceil(STAMP_CHECK_SPAN / DT - 1e-9))  # ticks: 4
    first_new = min(ts for ts in fault.sent if ts >= back) * STAMP_S  # sent then, on the robot's clock
    arrival = min(s["t"][s["t"] > first_new - 1e-9])  # lock step: the next tick of the controller
    stale = (s["wrench_valid"] < 0.5) & (s["t"] > 0.5)
    assert s["t"][stale][-1] == pytest.approx(arrival + (bound - 1) * DT)  # fresh at arrival + bound ticks
    assert m["wrench_messages"]["out_of_order"] == bound  # the run before the message that restarts
    t, used = used_timestamps(s, fault.sent)  # the stamps as sent, before the fault rewrote them
    assert np.all(np.diff(used) >= 0)  # never an old clock's sample after a new one
    assert np.all(t - used * STAMP_S <= STALE_AFTER + 1e-6)  # never one older than stale_after
    assert np.any(used * STAMP_S >= 1.2) and m["release_start_s"] is not None and not m["faulted"]
    before = s["release"] < 0.5
    assert np.all(s["grip_command"][before] >= 1.3 * 0.8 * 9.81 / (2 * 0.5))  # s m g / (2 mu), by hand
    assert np.all(s["grip_command"][before] >= s["controller_status"][before, 1] - 1e-9)
    assert pair.standin.result()["metrics"]["outcome"] == "transferred"


def _mixed_plan(f: WrenchFault, i: int, msg, data: bytes) -> list:
    """Duplicates, swapped pairs, NaN and absurd samples, and a burst of delayed ones (disjoint indices)."""
    if 100 <= i < 110:  # held back, then delivered in order with message 110: a burst of old samples
        f.held.append(data)
        return []
    if i == 110:
        burst, f.held = [*f.held, data], []
        return burst
    if i % 20 == 2:
        return [data, data]  # duplicated
    if i % 20 == 6:
        f.held.append(data)  # delivered after the next one: out of order
        return []
    if i % 20 == 7:
        late, f.held = f.held, []
        return [data, *late]
    if i % 20 in (11, 15):
        bad = lcmt_force_torque.decode(data)
        bad.fz = float("nan") if i % 20 == 11 else 5000.0  # non-finite / absurd
        return [bad.encode()]
    return [data]


def test_late_reordered_duplicated_nan_and_absurd_samples_are_counted_and_never_used(make_pair):
    fault = WrenchFault("WRIST_FORCE_TORQUE", _mixed_plan)
    pair = make_pair(["simulation_duration=2.0"], up_fault=fault)
    pair.run()
    n = fault.i + 1
    outside = [i for i in range(n) if not 100 <= i <= 110]
    counts = pair.station.metrics()["wrench_messages"]
    assert counts["duplicated"] == sum(i % 20 == 2 for i in outside)
    assert counts["out_of_order"] == sum(i % 20 == 6 for i in outside if i + 1 < n)
    assert counts["rejected"] == sum(i % 20 in (11, 15) for i in outside)
    assert counts["late"] >= 3  # the burst's samples older than stale_after on arrival
    s = pair.station.signals()
    t, used = used_timestamps(s, fault.sent)
    assert np.all(np.diff(used) >= 0)  # never an older sample after a newer one
    assert np.all(t - used * STAMP_S <= STALE_AFTER + 1e-6)  # never one older than stale_after
    assert np.all(np.abs(s["wrench_G"][s["wrench_valid"] > 0.5, :3]) < 200.0)
    before = s["release"] < 0.5
    assert np.all(s["grip_command"][before] >= s["controller_status"][before, 1] - 1e-9)


def test_a_gripper_short_of_force_and_fingers_that_move_are_reported(make_pair):
    """The simulated WSG squeezes with 60 % of the commanded force; two status messages report 30 mm/s."""

    def moving(channel, data):
        if channel != "SCHUNK_WSG_STATUS":
            return [data]
        msg = lcmt_schunk_wsg_status.decode(data)
        if 0.5e6 <= msg.utime < 0.6e6:
            msg.actual_speed_mm_per_s = 30.0
        return [msg.encode()]

    config = HardwareConfig(lcm_url="memq://", stand_in=StandInConfig(force_scale=0.6))
    pair = make_pair(["simulation_duration=1.0"], config, up_fault=moving)
    pair.run()
    m, s = pair.station.metrics(), pair.station.signals()
    assert (m["force_not_reached_events"], m["slip_events"]) == (1, 1)
    hold = (s["t"] > 0.5) & (s["t"] < 0.9)  # steady hold: the status reads 60 % of what the model expects
    ratio = s["gripper"][hold, 1] / (2.0 * s["grip_applied"][hold])
    np.testing.assert_allclose(ratio, 0.6, atol=0.02)


def test_missed_deadlines_are_counted_and_the_grip_never_drops_below_the_floor(make_pair):
    """Every 40th tick the controller stalls for three periods: the robot runs on, the controller catches
    up with the newest sample, and every tick (the caught-up ones too) keeps the no-slip floor."""
    pair = make_pair(["simulation_duration=1.6"])
    station, standin = pair.station, pair.standin
    stalls = 0
    while not standin.done():
        stall = station.ticks > 0 and station.ticks % 40 == 0
        pair.lcm_controller.HandleSubscriptions(0)
        station.tick(deadline=float("-inf") if stall else None, catch_up=2 if stall else 0)
        stalls += stall
        pair.lcm_controller.HandleSubscriptions(0)
        pair.down.relay()
        for _ in range(3 if stall else 1):
            pair.lcm_robot.HandleSubscriptions(0)
            standin.tick()
            pair.lcm_robot.HandleSubscriptions(0)
        pair.up.relay()
    station.hold_and_close()
    m, s = station.metrics(), station.signals()
    assert stalls >= 4 and m["deadline_misses"] == 3 * stalls
    assert int(s["late"].sum()) == 3 * stalls
    before = s["release"] < 0.5
    assert np.all(s["grip_command"][before] >= s["controller_status"][before, 1] - 1e-9)
    assert m["stale_wrench_events"] == 0  # a stall of 25 ms is within stale_after


def test_the_stand_in_skips_a_command_cut_short_and_takes_the_next(make_pair, caplog):
    """A WSG command cut short by 8 bytes (its fingerprint intact: ``struct.error`` in decoding) reaches the
    stand-in robot, then a whole one: the first is logged and skipped, the second taken (it stopped the
    stand-in before)."""
    pair = make_pair()
    channel = pair.station.config.command_channel
    whole = lcmt_schunk_wsg_command()
    whole.utime, whole.target_position_mm, whole.force = 1, 0.0, 10.0
    pair.lcm_robot.Publish(channel, whole.encode()[:-8])
    pair.lcm_robot.HandleSubscriptions(0)
    assert pair.standin.tick() is False  # nothing taken: still waiting for a first command
    pair.lcm_robot.Publish(channel, whole.encode())
    pair.lcm_robot.HandleSubscriptions(0)
    assert pair.standin.tick() is True and pair.standin.commands == 1
    assert [r.getMessage().split(":")[0] for r in caplog.records if r.levelname == "WARNING"] == [channel]


def test_a_truncated_message_is_counted_malformed_and_the_loop_runs_on(make_pair):
    """Two wrench messages and one status message cut short by 8 bytes (their fingerprints intact, so
    decoding fails in ``struct.unpack``, not with the wrong-fingerprint ValueError), and one of another
    type: each is counted as malformed and skipped, the handover goes on, and before release the command
    never drops below the baton's no-slip grip, s m g / (2 mu) = 1.3 * 0.8 * 9.81 / (2 * 0.5) N by hand."""
    seen = {"wrench": -1, "status": -1}

    def truncate(channel, data):
        kind = "wrench" if channel == "WRIST_FORCE_TORQUE" else "status"
        seen[kind] += 1
        if (kind, seen[kind]) in (("wrench", 40), ("wrench", 41), ("status", 3)):
            return [data[:-8]]
        if (kind, seen[kind]) == ("wrench", 60):
            return [lcmt_schunk_wsg_status().encode()]  # the wrong type on the wrench channel
        return [data]

    pair = make_pair(["simulation_duration=2.0"], up_fault=truncate)
    pair.run()  # raised struct.error out of HandleSubscriptions before: the loop stopped
    m, s = pair.station.metrics(), pair.station.signals()
    assert m["malformed_messages"] == 4
    assert m["release_start_s"] is not None
    before = s["release"] < 0.5
    assert np.all(s["grip_command"][before] >= 1.3 * 0.8 * 9.81 / (2 * 0.5))
    assert np.all(s["grip_command"][before] >= s["controller_status"][before, 1] - 1e-9)
