"""The LCM boundary systems alone: frames and signs, watchdog, rejection, the WSG mapping, the log format."""

import ast
import importlib.util
import logging
import math
import re
import struct
from pathlib import Path

import numpy as np
import pytest
from drake import lcmt_force_torque, lcmt_schunk_wsg_command, lcmt_schunk_wsg_status

from gripmpc.hardware.lcm_interface import (
    MONITOR_FLAGS,
    STAMP_UNITS,
    WRENCH_COUNTS,
    WrenchReceiver,
    WrenchSender,
    WsgCommandReceiver,
    WsgCommandSender,
    WsgStatusMonitor,
    WsgStatusSender,
    command_rows,
    force_torque_rows,
    stamp_unit_report,
    status_rows,
)
from gripmpc.hardware.lcmlog import LcmLogWriter, read_log

DT = 1.0 / 120.0
PACKAGE = Path(__file__).resolve().parents[2] / "gripmpc"


def test_the_boundary_systems_live_in_hardware_and_nothing_in_systems_imports_hardware():
    """The LCM boundary is the robot process's: ``gripmpc.systems`` neither holds it nor imports anything of
    ``gripmpc.hardware``."""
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


def ft(stamp: int, f=(0.0, 0.0, 7.85), tau=(0.0, 0.0, 0.0)) -> lcmt_force_torque:
    """A force/torque message stamped ``stamp`` (counts of whatever unit the test's receiver reads)."""
    msg = lcmt_force_torque()
    msg.timestamp = int(stamp)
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
    t = Ticker(WrenchReceiver(stale_after=0.05, stamp_unit="us"))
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
    t = Ticker(WrenchReceiver(stale_after=0.05, max_force=200.0, stamp_unit="us"))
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
        "restarts": 0,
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


# -- the absurd-sample limits at their edges ---------------------------------------------------------------
DOCUMENTED_MAX_FORCE, DOCUMENTED_MAX_TORQUE = 200.0, 20.0  # [N], [N·m]: HardwareConfig's documented defaults


def _edge_cases():
    """(force, torque, taken) just inside and just outside each limit, along an axis and a diagonal (the
    limits bound the vectors' norms, not their components)."""
    F, T = DOCUMENTED_MAX_FORCE, DOCUMENTED_MAX_TORQUE
    d = 1.0 / math.sqrt(2.0)
    return [
        ((0.0, 0.0, 0.995 * F), (0.0, 0.0, 0.0), True),
        ((0.0, 0.0, 1.005 * F), (0.0, 0.0, 0.0), False),
        ((0.0, 0.0, -1.005 * F), (0.0, 0.0, 0.0), False),
        ((0.995 * F * d, 0.995 * F * d, 0.0), (0.0, 0.0, 0.0), True),
        ((1.005 * F * d, 1.005 * F * d, 0.0), (0.0, 0.0, 0.0), False),  # each component well below F
        ((0.0, 0.0, 1.0), (0.995 * T, 0.0, 0.0), True),
        ((0.0, 0.0, 1.0), (1.005 * T, 0.0, 0.0), False),
        ((0.0, 0.0, 1.0), (0.0, -0.995 * T * d, 0.995 * T * d), True),
        ((0.0, 0.0, 1.0), (0.0, -1.005 * T * d, 1.005 * T * d), False),
        ((0.0, 0.0, 7.5 * F), (0.0, 0.0, 0.0), False),  # 1500 N
        ((0.0, 0.0, 1.0), (0.0, 0.0, 7.5 * T), False),  # 150 N·m
    ]


def _check_limits(receiver) -> None:
    """Each edge case after a plain sample, a tick apart; the receiver reads millisecond stamps."""
    t = Ticker(receiver)
    for f, tau, taken in _edge_cases():
        now_ms = round(t.k * DT * 1e3)  # millisecond stamps (the receivers' default) on the tick's clock
        before = t.tick([ft(now_ms, f=(0.0, 0.0, 5.0))])  # a plain sample first: the held one
        counts = dict(zip(WRENCH_COUNTS, before["counts"], strict=True))
        out = t.tick([ft(round(t.k * DT * 1e3), f=f, tau=tau)])
        after = dict(zip(WRENCH_COUNTS, out["counts"], strict=True))
        expected = np.r_[f, tau] if taken else np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0])
        np.testing.assert_allclose(out["wrench"], expected, atol=1e-12, err_msg=f"f={f}, tau={tau}")
        assert after["rejected"] - counts["rejected"] == (0 if taken else 1), (f, tau)
        assert after["accepted"] - counts["accepted"] == (1 if taken else 0), (f, tau)


def test_the_absurd_sample_limits_hold_at_their_documented_edges():
    """Just inside each limit a sample is used, just outside it is rejected (and the last good one held); a
    limit ten times too lax takes the 1.005x samples and fails here."""
    from gripmpc.hardware import HardwareConfig

    config = HardwareConfig()
    assert (config.max_force, config.max_torque) == (DOCUMENTED_MAX_FORCE, DOCUMENTED_MAX_TORQUE)
    _check_limits(WrenchReceiver())  # the receiver's own defaults
    _check_limits(WrenchReceiver(max_force=config.max_force, max_torque=config.max_torque))


def test_the_controller_station_applies_the_configured_limits():
    """The receiver the controller diagram builds from HardwareConfig() rejects at the same edges."""
    from gripmpc.hardware import HardwareConfig, build_controller_diagram
    from gripmpc.sim.scenario import load_scenario

    handles = build_controller_diagram(
        load_scenario(None, overrides=["controller.release_policy=hold"]).controller, HardwareConfig()
    )
    _check_limits(handles.wrench_receiver)


# -- the stamps' unit ----------------------------------------------------------------------------------------
EPOCH = 1.7e9  # [s] the sensor's clock reads like a wall clock: the stamps' absolute value does not matter


def _stream(unit: str, n: int, *, rate_hz: float = 120.0, arrival_ticks=None, keep=None):
    """Per tick, the messages of a ``rate_hz`` sensor stamped in ``unit``: sample k taken at k / rate_hz s
    (on the sensor's clock, EPOCH + that), arriving at tick ``arrival_ticks[k]`` (default: its own tick),
    unless ``keep[k]`` is False (dropped). Returns {tick: [messages]} and the samples' forces."""
    seconds = STAMP_UNITS[unit]
    arrival_ticks = np.arange(n) if arrival_ticks is None else arrival_ticks
    by_tick: dict[int, list] = {}
    for k in range(n):
        if keep is not None and not keep[k]:
            continue
        stamp = round((EPOCH + k / rate_hz) / seconds)
        by_tick.setdefault(int(arrival_ticks[k]), []).append(ft(stamp, f=(0.0, 0.0, 7.0 + 1e-3 * k)))
    return by_tick


def _run(receiver, by_tick, ticks: int):
    t = Ticker(receiver)
    return [t.tick(by_tick.get(k, [])) for k in range(ticks)]


@pytest.mark.parametrize("unit", ["ms", "us"])
def test_a_120_hz_stream_in_the_configured_unit_is_taken_whole(unit, caplog):
    """480 samples (4 s) in order, each on its tick: every one is used, none is late, never stale, and the
    stamps are found to advance as their arrivals do (to the stamps' rounding: 1 ms in 33 ms)."""
    outs = _run(WrenchReceiver(stamp_unit=unit), _stream(unit, 480), 480)
    counts = dict(zip(WRENCH_COUNTS, outs[-1]["counts"], strict=True))
    assert counts == {**dict.fromkeys(WRENCH_COUNTS, 0), "accepted": 480}
    assert all(o["wrench_valid"][0] == 1.0 for o in outs)
    np.testing.assert_allclose([o["wrench"][2] for o in outs], 7.0 + 1e-3 * np.arange(480))
    rate, mismatch = outs[-1]["stamp_check"]
    assert rate == pytest.approx(1.0, abs=0.05) and mismatch == 0.0
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]


def test_the_default_unit_is_the_messages_documented_millisecond():
    """Drake's generated type documents the field as milliseconds; the default follows it."""
    import inspect

    from gripmpc.hardware import HardwareConfig

    source = inspect.getsource(lcmt_force_torque.__init__)  # the generated class, with the field's comment
    assert re.search(r'self\.timestamp = 0\s+"""\s*The timestamp in milliseconds\.', source), source
    # The WSG's utime: microseconds (the .lcm's trailing comment, which lcm-gen puts under the next field).
    for wsg in (lcmt_schunk_wsg_command, lcmt_schunk_wsg_status):
        assert "The timestamp in microseconds." in inspect.getsource(wsg.__init__)
    assert HardwareConfig().wrench_stamp_unit == "ms"
    outs = _run(WrenchReceiver(), _stream("ms", 60), 60)  # the receiver's own default too
    assert outs[-1]["counts"][WRENCH_COUNTS.index("accepted")] == 60


@pytest.mark.parametrize(("configured", "sent"), [("ms", "us"), ("us", "ms")])
def test_stamps_in_the_other_unit_are_reported_within_the_first_samples_and_the_grip_held(
    configured, sent, caplog
):
    """The stamps advance 1000x faster (us read as ms) or slower (ms read as us) than they arrive: at the
    fifth sample (the first to arrive 30 ms after the first) the receiver logs one error naming the field
    and the unit that fits, and from then on gives no wrench (the controller holds; no stale event)."""
    receiver = WrenchReceiver(stamp_unit=configured)
    outs = _run(receiver, _stream(sent, 120), 120)
    flags = [o["stamp_check"][1] for o in outs]
    assert flags.index(1.0) == 4 and all(flags[4:])
    assert all(o["wrench_valid"][0] == 1.0 for o in outs[:4])  # the values before the check are right
    assert all(o["wrench_valid"][0] == 0.0 and np.isnan(o["wrench"]).all() for o in outs[4:])
    counts = dict(zip(WRENCH_COUNTS, outs[-1]["counts"], strict=True))
    assert counts["stale_events"] == 0 and counts["accepted"] == 4
    rate = outs[-1]["stamp_check"][0]
    assert rate == pytest.approx(STAMP_UNITS[configured] / STAMP_UNITS[sent], rel=0.05)
    errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert errors == [stamp_unit_report(rate, configured)]
    assert f"set hardware.wrench_stamp_unit={sent}." in errors[0]


def test_the_stamp_unit_report_says_what_is_wrong_and_what_fits():
    assert stamp_unit_report(1000.0, "ms") == (
        "hardware.wrench_stamp_unit is 'ms', but the wrist wrench stamps advance 1000x faster than the "
        "messages arrive (1000 s of stamps per s): the sensor stamps in 'us': set "
        "hardware.wrench_stamp_unit=us. Holding the grip, no release, until restarted with the right unit."
    )
    assert stamp_unit_report(0.001, "us") == (
        "hardware.wrench_stamp_unit is 'us', but the wrist wrench stamps advance 1000x slower than the "
        "messages arrive (0.001 s of stamps per s): the sensor stamps in 'ms': set "
        "hardware.wrench_stamp_unit=ms. Holding the grip, no release, until restarted with the right unit."
    )
    assert stamp_unit_report(1e6, "ms") == (  # nanoseconds read as milliseconds
        "hardware.wrench_stamp_unit is 'ms', but the wrist wrench stamps advance 1000000x faster than the "
        "messages arrive (1e+06 s of stamps per s): no unit of hardware.wrench_stamp_unit (ms, us) fits "
        "them. Holding the grip, no release, until restarted with the right unit."
    )
    for fits in (1.0, 0.04, 25.0, math.nan):  # within a factor 10^1.5 of 1, or not known yet
        assert stamp_unit_report(fits, "ms") is None
    assert stamp_unit_report(40.0, "ms") is not None and stamp_unit_report(0.025, "us") is not None


def _perturbed(unit: str, seed: int, n: int = 90):
    """A 120 Hz stream with its arrivals jittered (0-2 ticks), 30 % of it dropped, now and then a stall of
    10 ticks, and the first 6 samples held back into one burst (a slow start): {tick: messages}."""
    rng = np.random.default_rng(seed)
    delay = rng.integers(0, 3, n) + np.where(rng.random(n) < 0.05, 10, 0)
    arrival = np.arange(n) + delay
    arrival[:6] = 6
    keep = rng.random(n) > 0.3
    return _stream(unit, n, arrival_ticks=arrival, keep=keep), int(arrival[keep].min())


@pytest.mark.parametrize("seed", range(12))
def test_the_stamp_check_is_not_fooled_by_jitter_dropouts_bursts_or_stalls(seed):
    """The same perturbed streams: in the configured unit never reported (rate within a factor 3 of 1); in
    the other unit always, within 100 ms of the first arrival."""
    for configured, sent in (("ms", "ms"), ("us", "us"), ("ms", "us"), ("us", "ms")):
        by_tick, first = _perturbed(sent, seed)
        outs = _run(WrenchReceiver(stamp_unit=configured), by_tick, 110)
        rate, mismatch = outs[-1]["stamp_check"]
        flags = [o["stamp_check"][1] for o in outs]
        if configured == sent:
            assert not any(flags) and 1 / 3 < rate < 3, (configured, sent, rate)
        else:
            assert mismatch == 1.0, (configured, sent, rate)
            assert (flags.index(1.0) - first) * DT <= 0.1, (configured, sent)


def test_the_stamp_unit_must_be_one_of_the_two_naming_the_field():
    from gripmpc.hardware import HardwareConfig
    from gripmpc.hardware.config import validate_hardware_config

    for bad in ("s", "ns", "MS", "", 1000):
        with pytest.raises(ValueError, match=r"^stamp_unit: expected one of 'ms', 'us'"):
            WrenchReceiver(stamp_unit=bad)
        with pytest.raises(ValueError, match=r"^stamp_unit: expected one of 'ms', 'us'"):
            WrenchSender(stamp_unit=bad)
        with pytest.raises(ValueError, match=r"^hardware\.wrench_stamp_unit: expected one of 'ms', 'us'"):
            validate_hardware_config(HardwareConfig(wrench_stamp_unit=bad))


@pytest.mark.parametrize(("unit", "stamps"), [("ms", (8, 1500, 2917)), ("us", (8333, 1500000, 2916667))])
def test_the_stand_ins_sensor_stamps_its_clock_in_the_configured_unit(unit, stamps):
    sender = WrenchSender(stamp_unit=unit)
    context = sender.CreateDefaultContext()
    sender.GetInputPort("wrench").FixValue(context, [0.0, 0.0, 7.0, 0.0, 0.0, 0.0])
    got = []
    for t in (1 / 120, 1.5, 350 / 120):
        context.SetTime(t)
        got.append(sender.GetOutputPort("force_torque").Eval(context).timestamp)
    assert tuple(got) == stamps


@pytest.mark.parametrize(
    ("system", "kwargs", "message"),
    [
        (WrenchReceiver, {"period": 0.0}, r"^period: expected a finite number > 0, got 0\.0$"),
        (WrenchReceiver, {"stale_after": -1.0}, r"^stale_after: expected a finite number > 0, got -1\.0$"),
        (WrenchReceiver, {"max_force": math.inf}, r"^max_force: expected a finite number > 0, got inf$"),
        (WrenchReceiver, {"max_torque": True}, r"^max_torque: expected a finite number > 0, got True$"),
        (
            WrenchReceiver,
            {"clock_drift": -1e-4},
            r"^clock_drift: expected a finite number >= 0, got -0\.0001$",
        ),
        (WrenchReceiver, {"clock_drift": math.nan}, r"^clock_drift: expected a finite number >= 0, got nan$"),
        (WrenchReceiver, {"R_GS": (2.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0)}, r"^R_GS"),
        (
            WrenchReceiver,
            {"p_GS": (0.0, 0.0)},
            r"^p_GS: expected a finite \(3,\) position \[m\], got \(0\.0, 0\.0\)$",
        ),
        (WrenchReceiver, {"p_GS": (0.0, 0.0, math.nan)}, r"^p_GS: expected a finite \(3,\) position"),
        (WrenchReceiver, {"sign": 2.0}, r"^sign: expected \+1 or -1, got 2\.0$"),
        (WrenchReceiver, {"sign": 0}, r"^sign: expected \+1 or -1, got 0$"),
        (WrenchReceiver, {"tare": (0.0,) * 5}, r"^tare: expected a finite \(6,\) wrench \[N, N·m\], got"),
        (WrenchReceiver, {"tare": (0.0,) * 5 + (math.inf,)}, r"^tare: expected a finite \(6,\) wrench"),
        (WsgStatusMonitor, {"period": 0.0}, r"^period: expected a finite number > 0"),
        (WsgStatusMonitor, {"stale_after": 0.0}, r"^stale_after: expected a finite number > 0"),
        (WsgStatusMonitor, {"force_per_grip": 0.0}, r"^force_per_grip: expected a finite number > 0"),
        (WsgStatusMonitor, {"force_tolerance": 0.0}, r"^force_tolerance: expected a finite number > 0"),
        (
            WsgStatusMonitor,
            {"force_tolerance": 1.0},
            r"^force_tolerance: expected a fraction in \(0, 1\), got 1\.0$",
        ),
        (WsgStatusMonitor, {"settle_time": 0.0}, r"^settle_time: expected a finite number > 0"),
        (WsgStatusMonitor, {"slip_speed": 0.0}, r"^slip_speed: expected a finite number > 0"),
        (WsgCommandSender, {"force_per_grip": 0.0}, r"^force_per_grip: expected a finite number > 0"),
        (WsgCommandSender, {"open_force": 0.0}, r"^open_force: expected a finite number > 0"),
        (
            WsgCommandSender,
            {"closed_position_mm": 110.0},
            r"^open_position_mm: expected a finite target above closed_position_mm = 110\.0, got 110\.0$",
        ),
        (WsgCommandSender, {"closed_position_mm": math.nan}, r"^open_position_mm: expected a finite target"),
        (WsgCommandSender, {"open_position_mm": math.inf}, r"^open_position_mm: expected a finite target"),
        (WsgCommandReceiver, {"period": 0.0}, r"^period: expected a finite number > 0"),
        (WsgCommandReceiver, {"force_per_grip": 0.0}, r"^force_per_grip: expected a finite number > 0"),
        (WsgCommandReceiver, {"force_scale": 0.0}, r"^force_scale: expected a finite number > 0"),
        (WsgStatusSender, {"force_per_grip": 0.0}, r"^force_per_grip: expected a finite number > 0"),
    ],
)
def test_each_boundary_system_names_the_argument_that_is_out_of_range(system, kwargs, message):
    with pytest.raises(ValueError, match=message):
        system(**kwargs)


def test_the_edges_of_the_arguments_are_accepted():
    """A force tolerance just under 1, no clock drift, a sign of -1 or 1 as int or float, and an open target
    1e-9 mm above the closed one are valid."""
    WsgStatusMonitor(force_tolerance=math.nextafter(1.0, 0.0))
    for sign in (1, -1, 1.0, -1.0):
        WrenchReceiver(sign=sign, clock_drift=0.0)
    WsgCommandSender(closed_position_mm=0.0, open_position_mm=1e-9)


def test_the_message_rows_are_float_arrays_of_their_width_whatever_the_count():
    """No message: (0, width); one and two: one row each, float64 (the stamps arrive as ints)."""
    status = lcmt_schunk_wsg_status()
    status.utime, status.actual_position_mm, status.actual_force, status.actual_speed_mm_per_s = 7, 1, 2, 3
    command = lcmt_schunk_wsg_command()
    command.utime, command.target_position_mm, command.force = 9, 10, 11
    for rows, message, width, first in (
        (force_torque_rows, ft(5, f=(1, 2, 3), tau=(4, 5, 6)), 7, [5, 1, 2, 3, 4, 5, 6]),
        (status_rows, status, 4, [7, 1, 2, 3]),
        (command_rows, command, 3, [9, 10, 11]),
    ):
        assert rows([]).shape == (0, width)
        one, two = rows([message]), rows([message, message])
        assert one.shape == (1, width) and two.shape == (2, width)
        assert one.dtype == np.float64 and two.dtype == np.float64
        np.testing.assert_array_equal(one[0], first)


def test_the_receivers_stamp_check_and_newest_stamp_read_its_state():
    """Before any sample: no stamp (-inf), no rate (NaN), no report. A 120 Hz stream stamped in us against
    the default ms: after five samples over 33 ms the rate is 1000 s/s, a mismatch, and the report is the
    one :func:`stamp_unit_report` gives for that rate."""
    receiver = WrenchReceiver()
    t = Ticker(receiver)
    assert receiver.newest_timestamp(t.context) == -math.inf
    rate, mismatch = receiver.stamp_check(t.context)
    assert math.isnan(rate) and mismatch is False and receiver.stamp_report(t.context) is None
    for k in range(5):
        t.tick([ft(round(k * DT * 1e6))])
    assert receiver.newest_timestamp(t.context) == round(4 * DT * 1e6)
    rate, mismatch = receiver.stamp_check(t.context)
    assert rate == pytest.approx(1000.0, rel=1e-4) and mismatch is True
    assert receiver.stamp_report(t.context) == stamp_unit_report(rate, "ms")
    fine = WrenchReceiver(stamp_unit="us")
    good = Ticker(fine)
    for k in range(5):
        good.tick([ft(round(k * DT * 1e6))])
    assert fine.stamp_check(good.context)[1] is False and fine.stamp_report(good.context) is None


def test_the_stand_ins_gripper_status_by_hand():
    """Fingers at y = +21 mm and -19 mm closing at 3 and -2 mm/s, 6 N applied per finger, at t = 1.5 s: a
    40 mm separation, 5 mm/s, 12 N (both fingers), utime 1 500 000 us; force_per_grip 3 gives 18 N."""
    for ratio, force in ((2.0, 12.0), (3.0, 18.0)):
        sender = WsgStatusSender(force_per_grip=ratio) if ratio != 2.0 else WsgStatusSender()
        context = sender.CreateDefaultContext()
        context.SetTime(1.5)
        sender.GetInputPort("grip_force").FixValue(context, [6.0])
        sender.GetInputPort("finger_state").FixValue(context, [0.021, -0.019, 0.003, -0.002])
        msg = sender.GetOutputPort("wsg_status").Eval(context)
        assert msg.utime == 1_500_000
        assert msg.actual_position_mm == pytest.approx(40.0, abs=1e-12)
        assert msg.actual_speed_mm_per_s == pytest.approx(5.0, abs=1e-12)
        assert msg.actual_force == force


def test_the_stamp_unit_report_at_its_edges_and_for_stamps_that_do_not_advance():
    """The tolerance is inclusive at both ends; a rate of exactly 1 s/s fits; stamps that stand still (0 s/s)
    advance "not at all" and no unit fits them; 2 s/s is faster (2x) for the wording's sake, and a rate
    whose unit would fit only at an exact edge (us read as ms, 1000 / 10^1.5) still fits."""
    tol = 10**1.5
    assert stamp_unit_report(tol, "ms") is None and stamp_unit_report(1.0 / tol, "ms") is None
    assert stamp_unit_report(0.0, "ms") == (
        "hardware.wrench_stamp_unit is 'ms', but the wrist wrench stamps advance not at all than the "
        "messages arrive (0 s of stamps per s): no unit of hardware.wrench_stamp_unit (ms, us) fits them. "
        "Holding the grip, no release, until restarted with the right unit."
    )
    assert "advance 50x slower" in stamp_unit_report(0.02, "us") and "'ms'" in stamp_unit_report(0.02, "us")
    assert "advance 1000x slower" in stamp_unit_report(0.001, "ms")
    assert "no unit of hardware.wrench_stamp_unit" in stamp_unit_report(0.001, "ms")
    edge = 1000.0 * tol  # ms read where us are sent: 1000 x, at the edge of fitting 'us' (x 1e-3: tol)
    assert "set hardware.wrench_stamp_unit=us" in stamp_unit_report(math.nextafter(edge, 0.0), "ms")
    low = 1000.0 / tol  # just under 1 / tol would not be reported at all; at 1000 / tol 'us' fits at its edge
    assert "set hardware.wrench_stamp_unit=us" in stamp_unit_report(low * 1.0000001, "ms")


def test_the_receiver_logs_stale_fresh_again_and_a_wrong_unit_once_each(caplog):
    """50 ms without a usable sample: one warning naming 50 ms; the next sample: one info line with the
    gap (9 ticks since the held sample: 75 ms); a stream in us read as ms: one error, the report."""
    t = Ticker(WrenchReceiver(stale_after=0.05, stamp_unit="us"))
    with caplog.at_level(logging.INFO, logger="gripmpc.hardware.lcm_interface"):
        t.tick([ft(0)])
        for _ in range(8):
            t.tick()
        t.tick([ft(round(9 * DT * 1e6))])
        t.tick([ft(round(10 * DT * 1e6))])
    lines = [(r.levelname, r.getMessage()) for r in caplog.records]
    assert lines == [
        (
            "WARNING",
            "wrist wrench stale (no usable message for more than 50 ms): holding the grip, no release",
        ),
        ("INFO", "wrist wrench fresh again after 75 ms"),
    ]
    caplog.clear()
    receiver = WrenchReceiver()
    wrong = Ticker(receiver)
    with caplog.at_level(logging.INFO, logger="gripmpc.hardware.lcm_interface"):
        for k in range(12):
            wrong.tick([ft(round(k * DT * 1e6))])
    lines = [(r.levelname, r.getMessage()) for r in caplog.records]
    assert lines == [("ERROR", receiver.stamp_report(wrong.context))]


def test_a_sender_clock_restart_is_counted_logged_once_and_its_messages_used(caplog):
    """A 120 Hz stream in ms stops for 30 ticks (stale: one warning), then its driver stamps from 0 again:
    the fifth new message (4 ticks, 33 ms >= STAMP_CHECK_SPAN, after STAMP_CHECK_SAMPLES = 4) restarts the
    clock: one warning naming both stamps, the wrench of the new clock, one ``restarts``."""
    t = Ticker(WrenchReceiver(stale_after=0.05, stamp_unit="ms"))
    with caplog.at_level(logging.INFO, logger="gripmpc.hardware.lcm_interface"):
        for k in range(20):
            t.tick([ft(round(k * DT * 1e3) + 10**6, f=(0, 0, 1.0))])
        for _ in range(30):
            t.tick()
        outs = [t.tick([ft(round(i * DT * 1e3), f=(0, 0, 2.0))]) for i in range(40)]
    assert [o["wrench_valid"][0] for o in outs[:5]] == [0.0, 0.0, 0.0, 0.0, 1.0]
    assert all(o["wrench"][2] == 2.0 for o in outs[4:])
    counts = dict(zip(WRENCH_COUNTS, outs[-1]["counts"], strict=True))
    assert counts == {
        **dict.fromkeys(WRENCH_COUNTS, 0),
        "accepted": 20 + 36,
        "out_of_order": 4,
        "stale_events": 1,
        "restarts": 1,
    }
    levels = [(r.levelname, r.getMessage()) for r in caplog.records]
    assert [lv for lv, _ in levels] == ["WARNING", "WARNING", "INFO"]  # stale, restarted, fresh again
    assert levels[1][1].startswith(
        f"wrist wrench sensor's clock restarted: its stamps went back from {round(19 * DT * 1e3) + 10**6} "
        f"to {round(4 * DT * 1e3)} ms and run on"
    )


def test_the_command_receiver_counts_each_newer_finite_command_once_and_keeps_the_newest():
    """In one tick: a command, the same stamp again, an older one, a NaN force, a NaN target, then a newer
    one: two taken (the first and the last), the last one's grip (6 N / 2 = 3 N, scaled by 0.5: 1.5 N)."""
    t = Ticker(WsgCommandReceiver(force_scale=0.5), port="command_messages", rows=command_rows)
    assert t.tick()["grip_force_command"][0] == 0.0  # the default initial grip
    t.tick(
        [
            command(10, 0.0, 4.0),
            command(10, 0.0, 40.0),
            command(9, 0.0, 40.0),
            command(11, 0.0, math.nan),
            command(12, math.nan, 40.0),
            command(13, 0.0, 6.0),
        ]
    )
    out = t.tick([command(13, 0.0, 30.0)])  # the same stamp next tick: ignored
    assert out["commands_received"][0] == 2.0 and out["grip_force_command"][0] == 1.5
    out = t.tick([command(14, 0.0, -5.0)])  # a negative force limit squeezes nothing
    assert t.tick()["grip_force_command"][0] == 0.0 and t.tick()["commands_received"][0] == 3.0


def test_the_status_monitor_in_si_units_its_warnings_and_two_episodes_of_each(caplog):
    """The gripper output in SI (40 mm -> 0.04 m, -20 mm/s -> -0.02 m/s); each episode of force not reached
    and of moving fingers counts one event and logs one warning word for word; a second episode of each
    counts a second event. Open fingers (finger_forces[0] > 0) and an expected grip under the contact
    threshold check no motion; a status with the same utime again is ignored."""
    monitor = WsgStatusMonitor()
    t = Ticker(monitor, port="status_messages", rows=status_rows)
    monitor.GetInputPort("expected_grip").FixValue(t.context, [10.0])
    monitor.GetInputPort("finger_forces").FixValue(t.context, [-10.0, 10.0])
    forces = [20.0] * 20 + [15.0] * 25 + [20.0] * 5 + [15.0] * 25 + [20.0] * 5
    speeds = [0.0] * len(forces)
    speeds[30], speeds[60] = -20.0, 20.0
    with caplog.at_level(logging.WARNING, logger="gripmpc.hardware.lcm_interface"):
        for k, (force, speed) in enumerate(zip(forces, speeds, strict=True)):
            out = t.tick([status(k + 1, force, speed=speed), status(k + 1, 99.0, speed=99.0)])
        out = t.tick()
    np.testing.assert_allclose(out["gripper"], [0.04, 20.0, 0.0], atol=1e-15)
    flags = dict(zip(MONITOR_FLAGS, out["monitor"], strict=True))
    assert (flags["force_short_events"], flags["slip_events"]) == (2, 2)
    warnings = [r.getMessage() for r in caplog.records]
    assert warnings == [  # each slip comes 10 ticks into its short force, which counts after 0.15 s
        "gripper fingers moving at -20.0 mm/s while holding: the object may slip",
        "gripper force not reached: 15.00 N of 20.00 N for 0.15 s",
        "gripper fingers moving at 20.0 mm/s while holding: the object may slip",
        "gripper force not reached: 15.00 N of 20.00 N for 0.15 s",
    ]
    t.tick([status(200, 20.0, speed=-20.0)])
    moving = t.tick()  # the outputs read the state of the last update
    assert moving["gripper"][2] == pytest.approx(-0.02, abs=1e-15)
    for expected, fingers in ((10.0, [1e-3, 0.0]), (0.99, [-10.0, 10.0])):
        quiet = WsgStatusMonitor()
        q = Ticker(quiet, port="status_messages", rows=status_rows)
        quiet.GetInputPort("expected_grip").FixValue(q.context, [expected])
        quiet.GetInputPort("finger_forces").FixValue(q.context, fingers)
        for k in range(40):
            out = q.tick([status(k + 1, 2.0 * expected, speed=50.0)])
        assert out["monitor"][MONITOR_FLAGS.index("slip_events")] == 0


def test_the_receiver_moves_a_sensor_off_every_axis_into_G():
    """p_GS with all three components: tau_G = p × f (by hand), R_GS the identity, sign +1."""
    p, f = np.array([0.01, 0.02, 0.03]), np.array([1.0, -2.0, 3.0])
    out = Ticker(WrenchReceiver(p_GS=p)).tick([ft(0, f=f)])
    np.testing.assert_allclose(out["wrench"][3:], np.cross(p, f), atol=1e-15)


def test_the_boundary_systems_defaults_in_what_they_do():
    """The documented defaults: the receiver holds a wrench 50 ms (stale at 58 ms, stamps in ms); the
    sender squeezes with twice the grip towards 0 mm and opens to 110 mm with 2 x 2 N; the monitor counts a
    status fresh for 0.25 s and fingers faster than 5 mm/s as moving."""
    t = Ticker(WrenchReceiver())
    t.tick([ft(0)])
    valid = [t.tick()["wrench_valid"][0] for _ in range(7)]
    assert valid == [1.0] * 6 + [0.0]
    sender = WsgCommandSender()
    context = sender.CreateDefaultContext()
    sender.GetInputPort("grip_force_command").FixValue(context, [5.0])
    sender.GetInputPort("finger_forces").FixValue(context, [-5.0, 5.0])
    msg = sender.GetOutputPort("wsg_command").Eval(context)
    assert (msg.target_position_mm, msg.force) == (0.0, 10.0)
    sender.GetInputPort("finger_forces").FixValue(context, [1e-3, 0.0])
    msg = sender.GetOutputPort("wsg_command").Eval(context)
    assert (msg.target_position_mm, msg.force) == (110.0, 4.0)
    monitor = WsgStatusMonitor()
    m = Ticker(monitor, port="status_messages", rows=status_rows)
    monitor.GetInputPort("expected_grip").FixValue(m.context, [10.0])
    monitor.GetInputPort("finger_forces").FixValue(m.context, [-10.0, 10.0])
    for k in range(30):
        out = m.tick([status(k + 1, 20.0, speed=5.5 if k == 25 else 0.0)])
    out = m.tick()
    assert out["monitor"][MONITOR_FLAGS.index("slip_events")] == 1
    fresh = [m.tick()["monitor"][MONITOR_FLAGS.index("status_fresh")] for _ in range(32)]
    assert fresh[:29] == [1.0] * 29 and fresh[-1] == 0.0  # 0.25 s = 30 ticks after the last status
