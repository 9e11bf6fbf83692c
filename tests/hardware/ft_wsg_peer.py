"""An independent robot for ``gripmpc hardware``: a wrist F/T sensor and a Schunk WSG 50 on LCM.

Written with the official ``lcm`` package and Drake's generated message classes (the ``drake`` package of
lcmtypes in the pydrake wheel: pure Python, no pydrake) only; nothing of gripmpc::

    python ft_wsg_peer.py --url URL --stamp-unit ms|us --out peer.json [--mass 0.8] [--hold 1.5] [--take 0.5]

It waits for the controller's first command, then, on the wall clock:

* the sensor at 120 Hz publishes ``lcmt_force_torque`` ``(0, 0, m g c(t), 0, 0, 0)`` in the gripper frame
  (z up, the wrench the gripper applies to what it holds), where the giver carries ``c(t) = 1`` of the
  object for ``hold`` s, then the taker takes it over ``take`` s (c falls linearly to 0) and it is gone; each
  message is stamped with the wall clock (``time.time()``) in ``--stamp-unit``;
* the WSG at 20 Hz publishes ``lcmt_schunk_wsg_status`` (``utime`` in microseconds) from the last command: a
  closing target holds the 40 mm object with the commanded force; an opening target moves the fingers
  there at 200 mm/s with no force;
* every ``lcmt_schunk_wsg_command`` is recorded with its arrival time.

It stops once the controller has been silent for ``--quiet`` s (or after ``--limit`` s) and writes JSON:
``commands`` ([t, utime, target_position_mm, force] with t [s] since the first command), ``load_gone_s``,
``sensor_samples``, ``status_messages``, ``max_send_lateness_s`` (how far behind its schedule a message went
out) and ``modules`` (which of gripmpc and pydrake the process loaded: none).
"""

import argparse
import json
import sys
import time

import lcm
from drake import lcmt_force_torque, lcmt_schunk_wsg_command, lcmt_schunk_wsg_status

SECONDS_PER_COUNT = {"ms": 1e-3, "us": 1e-6}
GRAVITY = 9.81  # [m/s^2]
OBJECT_WIDTH_MM = 40.0
FINGER_SPEED_MM_S = 200.0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--url", required=True)
    p.add_argument("--stamp-unit", choices=sorted(SECONDS_PER_COUNT), required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--mass", type=float, default=0.8)  # [kg]
    p.add_argument("--hold", type=float, default=1.5)  # [s] the giver carries it all
    p.add_argument("--take", type=float, default=0.5)  # [s] the taker takes it over
    p.add_argument("--rate", type=float, default=120.0)  # [Hz] sensor
    p.add_argument("--status-rate", type=float, default=20.0)  # [Hz] WSG
    p.add_argument("--open-mm", type=float, default=110.0)  # targets at or above this open the fingers
    p.add_argument("--wait", type=float, default=180.0)  # [s] for the first command
    p.add_argument("--quiet", type=float, default=0.3)  # [s] of no command that ends the run
    p.add_argument("--limit", type=float, default=30.0)  # [s] longest run
    p.add_argument(
        "--channels", nargs=3, default=["WRIST_FORCE_TORQUE", "SCHUNK_WSG_STATUS", "SCHUNK_WSG_COMMAND"]
    )
    a = p.parse_args(argv)
    wrench_channel, status_channel, command_channel = a.channels
    per_count = SECONDS_PER_COUNT[a.stamp_unit]

    bus = lcm.LCM(a.url)
    commands: list[list[float]] = []
    start: list[float] = []  # monotonic time of the first command

    def on_command(channel, data):
        now = time.monotonic()
        if not start:
            start.append(now)
        msg = lcmt_schunk_wsg_command.decode(data)
        commands.append([now - start[0], msg.utime, msg.target_position_mm, msg.force])

    bus.subscribe(command_channel, on_command)
    print(f"peer: waiting for the first command on {command_channel}", file=sys.stderr, flush=True)
    deadline = time.monotonic() + a.wait
    while not start:
        if time.monotonic() > deadline:
            print(f"peer: no command within {a.wait} s", file=sys.stderr)
            return 2
        bus.handle_timeout(50)

    t0 = start[0]
    period, status_period = 1.0 / a.rate, 1.0 / a.status_rate
    load_gone = a.hold + a.take
    width, last_status_t = OBJECT_WIDTH_MM, 0.0
    k = j = 0
    lateness = 0.0
    while True:
        due = min(t0 + k * period, t0 + j * status_period)
        while (now := time.monotonic()) < due:
            bus.handle_timeout(max(1, int((due - now) * 1e3)))
        t = now - t0
        if t > a.limit or (t > load_gone and now - (t0 + commands[-1][0]) > a.quiet):
            break
        lateness = max(lateness, now - due)
        if now >= t0 + k * period:
            carried = 1.0 if t < a.hold else max(0.0, 1.0 - (t - a.hold) / a.take)
            ft = lcmt_force_torque()
            ft.timestamp = round(time.time() / per_count)
            ft.fx = ft.fy = ft.tx = ft.ty = ft.tz = 0.0
            ft.fz = a.mass * GRAVITY * carried
            bus.publish(wrench_channel, ft.encode())
            k += 1
        if now >= t0 + j * status_period:
            target, force = (commands[-1][2], commands[-1][3]) if commands else (0.0, 0.0)
            status = lcmt_schunk_wsg_status()
            status.utime = round(time.time() * 1e6)
            if target < a.open_mm:  # closing on the object: it stops the fingers, the force limit presses
                speed = 0.0
                width, status.actual_force = OBJECT_WIDTH_MM, force
            else:
                step = min(FINGER_SPEED_MM_S * (t - last_status_t), max(target - width, 0.0))
                speed = step / max(t - last_status_t, 1e-9)
                width, status.actual_force = width + step, 0.0
            status.actual_position_mm, status.actual_speed_mm_per_s = width, speed
            bus.publish(status_channel, status.encode())
            last_status_t = t
            j += 1

    result = {
        "stamp_unit": a.stamp_unit,
        "mass_kg": a.mass,
        "hold_s": a.hold,
        "load_gone_s": load_gone,
        "commands": commands,
        "sensor_samples": k,
        "status_messages": j,
        "max_send_lateness_s": lateness,
        "modules": sorted(m for m in sys.modules if m.split(".")[0] in ("gripmpc", "pydrake")),
    }
    with open(a.out, "w") as f:
        json.dump(result, f)
    print(f"peer: done, {k} wrench and {j} status messages, {len(commands)} commands", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
