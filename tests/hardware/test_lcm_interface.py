"""The LCM boundary systems alone: frames and signs, watchdog, rejection, the WSG mapping, the log format."""

import ast
import importlib.util
import math
import struct
from pathlib import Path

import numpy as np
import pytest
from drake import lcmt_force_torque, lcmt_schunk_wsg_command, lcmt_schunk_wsg_status

from gripmpc.hardware.lcm_interface import (
    MONITOR_FLAGS,
    WRENCH_COUNTS,
    WrenchReceiver,
    WsgCommandReceiver,
    WsgCommandSender,
    WsgStatusMonitor,
    command_rows,
    force_torque_rows,
    status_rows,
)
from gripmpc.hardware.lcmlog import LcmLogWriter, read_log

DT = 1.0 / 120.0
PACKAGE = Path(__file__).resolve().parents[2] / "gripmpc"


def test_the_boundary_systems_live_in_hardware_and_nothing_in_systems_imports_hardware():
    """The LCM boundary is the robot process's: ``gripmpc.systems`` (the simulation's too) neither holds it nor
    imports anything of ``gripmpc.hardware``."""
    assert importlib.util.find_spec("gripmpc.systems.lcm_interface") is None
    assert (PACKAGE / "hardware" / "lcm_interface.py").is_file()
    for path in sorted((PACKAGE / "systems").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            for name in names:
                assert not name.startswith("gripmpc.hardware"), f"{path.name} imports {name}"


def ft(timestamp_us: int, f=(0.0, 0.0, 7.85), tau=(0.0, 0.0, 0.0)) -> lcmt_force_torque:
    msg = lcmt_force_torque()
    msg.timestamp = int(timestamp_us)
    msg.fx, msg.fy, msg.fz = f
    msg.tx, msg.ty, msg.tz = tau
    return msg


class Ticker:
    """Steps one system tick by tick: fix the tick's message list, read the outputs, store the update."""

    def __init__(self, system, port="wrench_messages", rows=force_torque_rows):
        self.system, self.context = system, system.CreateDefaultContext()
        self.port, self.rows = system.GetInputPort(port), rows
        self.k = 0

    def tick(self, messages=()):
        self.context.SetTime(self.k * DT)
        self.port.FixValue(self.context, self.rows(list(messages)))
        outputs = {
            p.get_name(): np.array(p.Eval(self.context), dtype=float)
            for p in (self.system.get_output_port(i) for i in range(self.system.num_output_ports()))
        }
        self.context.SetDiscreteState(self.system.EvalUniquePeriodicDiscreteUpdate(self.context))
        self.k += 1
        return outputs


def test_wrench_receiver_ports_and_a_static_hold_reads_m_g_up_in_G():
    receiver = WrenchReceiver()
    sizes = {receiver.get_output_port(i).get_name(): receiver.get_output_port(i).size() for i in range(4)}
    assert sizes == {"wrench": 6, "wrench_valid": 1, "wrench_age": 1, "counts": len(WRENCH_COUNTS)}
    out = Ticker(receiver).tick([ft(0, f=(0.0, 0.0, 0.8 * 9.81))])
    np.testing.assert_allclose(out["wrench"], [0, 0, 0.8 * 9.81, 0, 0, 0], atol=1e-12)
    assert out["wrench_valid"][0] == 1.0


def test_wrench_receiver_rotates_flips_and_moves_the_sensor_reading_into_G():
    # S rotated +90 deg about z_G (x_S = y_G, y_S = -x_G), 3 cm below G, reporting the wrench ON the sensor.
    R_GS = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    p_GS = np.array([0.0, 0.0, -0.03])
    receiver = WrenchReceiver(R_GS=np.ravel(R_GS), p_GS=p_GS, sign=-1.0, tare=[0, 0, 1.0, 0, 0, 0])
    f_S, tau_S = np.array([1.0, 2.0, -5.0]), np.array([0.1, 0.0, 0.2])
    out = Ticker(receiver).tick([ft(0, f=f_S, tau=tau_S)])
    f_G = np.array([-2.0, 1.0, -5.0])  # by hand: R_GS f_S
    tau_G = np.array([0.0, 0.1, 0.2]) + np.cross(p_GS, f_G)  # R_GS tau_S + p x f
    np.testing.assert_allclose(out["wrench"], np.r_[-f_G, -tau_G] - [0, 0, 1.0, 0, 0, 0], atol=1e-12)


def test_a_wrench_goes_stale_after_stale_after_and_comes_back_with_fresh_data():
    t = Ticker(WrenchReceiver(stale_after=0.05))
    t.tick([ft(0)])
    held = [t.tick()["wrench_valid"][0] for _ in range(6)]  # ticks 1..6: ages 8.3 .. 50 ms
    stale = t.tick()  # tick 7: 58 ms > 50 ms
    assert held == [1.0] * 6
    assert stale["wrench_valid"][0] == 0.0 and np.isnan(stale["wrench"]).all()
    assert stale["counts"][WRENCH_COUNTS.index("stale_events")] == 1
    t.tick()  # still stale: no second event
    back = t.tick([ft(round(9 * DT * 1e6), f=(0, 0, 3.0))])
    assert back["wrench_valid"][0] == 1.0 and back["wrench"][2] == 3.0
    assert back["counts"][WRENCH_COUNTS.index("stale_events")] == 1


def test_duplicated_out_of_order_late_nan_and_absurd_messages_are_never_used():
    t = Ticker(WrenchReceiver(stale_after=0.05, max_force=200.0))
    t.tick([ft(0, f=(0, 0, 1.0))])
    t.tick([ft(round(DT * 1e6), f=(0, 0, 2.0))])
    out = t.tick(
        [
            ft(round(DT * 1e6), f=(0, 0, 99.0)),  # duplicated timestamp
            ft(0, f=(0, 0, 98.0)),  # older: out of order
            ft(round(2 * DT * 1e6), f=(0, 0, math.nan)),  # non-finite
            ft(round(2 * DT * 1e6), f=(0, 0, 1e4)),  # absurd
        ]
    )
    assert out["wrench"][2] == 2.0  # the last good sample is held
    counts = dict(zip(WRENCH_COUNTS, out["counts"], strict=True))
    assert counts == {
        "accepted": 2,
        "duplicated": 1,
        "out_of_order": 1,
        "late": 0,
        "rejected": 2,
        "stale_events": 0,
    }
    # The link stalls for 10 ticks, then its backlog arrives at once, in order: the samples older than
    # stale_after on arrival (the clocks' offset was learnt from the prompt ones) are late and unused.
    for k in range(3, 20):
        t.tick([ft(round(k * DT * 1e6), f=(0, 0, 3.0))])
    for _ in range(10):
        t.tick()
    out = t.tick([ft(round(i * DT * 1e6), f=(0, 0, 50.0 + i)) for i in range(20, 31)])
    counts = dict(zip(WRENCH_COUNTS, out["counts"], strict=True))
    assert counts["late"] == 4  # ages 83, 75, 67, 58 ms; 50 ms and younger are taken
    assert counts["stale_events"] == 1
    assert out["wrench"][2] == 80.0 and out["wrench_valid"][0] == 1.0


def test_wsg_command_sender_maps_grip_to_a_force_limited_squeeze_and_open_to_the_open_target():
    sender = WsgCommandSender(
        force_per_grip=2.0, closed_position_mm=0.0, open_position_mm=110.0, open_force=2.0
    )
    context = sender.CreateDefaultContext()
    context.SetTime(0.5)
    sender.GetInputPort("grip_force_command").FixValue(context, [7.5])
    sender.GetInputPort("finger_forces").FixValue(context, [-7.5, 7.5])  # closed
    msg = sender.GetOutputPort("wsg_command").Eval(context)
    assert (msg.utime, msg.target_position_mm, msg.force) == (500000, 0.0, 15.0)
    sender.GetInputPort("finger_forces").FixValue(context, [2.0, -2.0])  # the model opened the fingers
    msg = sender.GetOutputPort("wsg_command").Eval(context)
    assert (msg.target_position_mm, msg.force) == (110.0, 4.0)


def command(utime, target, force):
    msg = lcmt_schunk_wsg_command()
    msg.utime, msg.target_position_mm, msg.force = utime, target, force
    return msg


def test_wsg_command_receiver_inverts_the_mapping_and_ignores_old_commands():
    t = Ticker(
        WsgCommandReceiver(force_per_grip=2.0, initial_grip=20.0), port="command_messages", rows=command_rows
    )
    assert t.tick()["grip_force_command"][0] == 20.0  # before the first command
    t.tick([command(10, 0.0, 15.0)])
    assert t.tick([command(5, 0.0, 40.0)])["grip_force_command"][0] == 7.5  # older: ignored
    t.tick([command(20, 110.0, 4.0)])
    assert t.tick()["grip_force_command"][0] == 0.0  # opening target: no squeeze


def status(utime, force, speed=0.0):
    msg = lcmt_schunk_wsg_status()
    msg.utime, msg.actual_position_mm, msg.actual_force, msg.actual_speed_mm_per_s = utime, 40.0, force, speed
    return msg


def test_status_monitor_reports_force_not_reached_after_the_settle_time_and_moving_fingers():
    monitor = WsgStatusMonitor(force_per_grip=2.0, force_tolerance=0.2, settle_time=0.15, slip_speed=5.0)
    t = Ticker(monitor, port="status_messages", rows=status_rows)
    monitor.GetInputPort("expected_grip").FixValue(t.context, [10.0])  # the WSG should read 20 N
    monitor.GetInputPort("finger_forces").FixValue(t.context, [-10.0, 10.0])
    flags = []
    for k in range(45):  # 17 N > 16 N (20 % short allowed) for 0.1 s, then 15 N; fingers moving once
        out = t.tick([status(k + 1, 17.0 if k < 12 else 15.0, speed=20.0 if k == 25 else 0.0)])
        flags.append(dict(zip(MONITOR_FLAGS, out["monitor"], strict=True)))
    # Outputs read the state before the tick's update. Checked from t = 0.15 s (closed at t = 0 for the
    # settle time: update 18); short from then on for more than 0.15 s (18 periods): after update 36, read
    # at tick 37.
    first_short = next(k for k, f in enumerate(flags) if f["force_short"])
    assert first_short == 37
    assert flags[26]["fingers_moving"] == 1 and flags[27]["fingers_moving"] == 0
    assert (flags[-1]["force_short_events"], flags[-1]["slip_events"]) == (1, 1)
    assert all(f["status_fresh"] == 1 for f in flags[1:])


def test_lcm_log_round_trip_and_the_event_header_by_hand(tmp_path):
    path = tmp_path / "x.lcmlog"
    with LcmLogWriter(path) as log:
        log.write(8333, "CH", b"\x01\x02")
        log.write(16667, "COMMAND", b"")
    blob = path.read_bytes()
    assert blob[:28] == struct.pack(">IqqII", 0xEDA1DA01, 0, 8333, 2, 2)
    events = list(read_log(path))
    assert [(e.number, e.utime, e.channel, e.data) for e in events] == [
        (0, 8333, "CH", b"\x01\x02"),
        (1, 16667, "COMMAND", b""),
    ]
    path.write_bytes(blob[:32] + b"zzzz" + blob[36:])  # the second event's sync word
    with pytest.raises(ValueError, match="byte 32: bad sync word"):
        list(read_log(path))
