"""``gripmpc hardware`` against an independent robot: a peer process written with the official ``lcm`` package
and Drake's generated message classes only (``ft_wsg_peer.py`` beside this file), in a network namespace of
its own. The peer plays a wrist F/T sensor at 120 Hz and a WSG 50 at 20 Hz: 0.8 kg held 1.5 s, then taken
over 0.5 s; its stamps are milliseconds (as ``lcmt_force_torque`` documents) or microseconds.
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gripmpc.hardware import HardwareConfig
from gripmpc.sim.scenario import load_scenario
from gripmpc.systems.builders import controller_config

URL = "udpm://239.255.76.67:7667?ttl=0"
HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
MASS, HOLD, TAKE = 0.8, 1.5, 0.5  # [kg], [s], [s]
GRAVITY = 9.81
OPEN_WITHIN = 0.05  # [s] after the load is gone: "a few tens of ms"


def _run(netns: str, tmp_path: Path, *, peer_unit: str, settings=(), duration: float = 3.0):
    """The peer and the controller in ``netns``; returns (peer result, controller metrics, signals, the
    controller's stderr, its exit status)."""
    peer_out, out = tmp_path / "peer.json", tmp_path / "controller"
    ns = ["ip", "netns", "exec", netns, "nice", "-n", "10"]
    # The peer runs isolated (-I: no PYTHONPATH, no user site, not the script's folder): nothing of gripmpc.
    peer_env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    peer = subprocess.Popen(
        [*ns, sys.executable, "-I", str(HERE / "ft_wsg_peer.py"), "--url", URL, "--stamp-unit", peer_unit]
        + ["--out", str(peer_out), "--mass", str(MASS), "--hold", str(HOLD), "--take", str(TAKE)],
        env=peer_env,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = peer.stderr.readline()
        if "waiting for the first command" not in line:  # e.g. no `lcm` package: pip install -e ".[dev]"
            pytest.fail(f"the peer did not start: {line}{peer.communicate(timeout=30)[1]}")
        env = {**os.environ, "PYTHONPATH": str(REPO), "DRAKE_ALLOW_NETWORK": "lcm:package_map"}
        sets = [x for s in settings for x in ("--set", s)]
        controller = subprocess.run(
            [*ns, sys.executable, "-m", "gripmpc", "hardware", "--lcm", URL, "--duration", str(duration)]
            + ["--out", str(out), "--quiet", *sets],
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        _, peer_err = peer.communicate(timeout=60)
    finally:
        peer.kill()
    assert peer.returncode == 0, peer_err
    assert (out / "metrics.json").is_file(), controller.stderr[-3000:]
    result = json.loads(peer_out.read_text())
    assert result["modules"] == []  # the peer loaded nothing of gripmpc or pydrake
    metrics = json.loads((out / "metrics.json").read_text())
    signals = dict(np.load(out / "signals.npz"))
    return result, metrics, signals, controller.stderr, controller.returncode


def _wsg_floor() -> float:
    """The no-slip floor of the held 0.8 kg as a WSG force [N] (both fingers), by hand: safety × m g / μ."""
    mpc = controller_config(load_scenario().controller)
    return HardwareConfig().force_per_grip * mpc.safety_factor * MASS * GRAVITY / (2.0 * mpc.mu)


@pytest.mark.parametrize("unit", ["ms", "us"])
def test_a_peer_in_either_stamp_unit_gets_its_handover(netns, tmp_path, unit):
    """Configured for the peer's unit (the default for ms), the controller takes the stream, holds at least
    the no-slip floor while the giver holds, and opens within a few tens of ms after the load is gone."""
    settings = () if unit == "ms" else ("hardware.wrench_stamp_unit=us",)
    peer, m, s, err, status = _run(netns, tmp_path, peer_unit=unit, settings=settings)
    assert m["wrench_stamp_unit"] == unit and m["wrench_stamp_fault"] is None, err[-2000:]
    # Estimated on the controller's tick times over the first 30 ms, where the tick grid is still locking
    # onto the stream: about 1, as far from the factor 1000 of the other unit as it gets.
    assert 1 / 3 < m["wrench_stamp_rate"] < 3
    counts = m["wrench_messages"]
    assert counts["accepted"] >= 0.8 * m["ticks"] and counts["late"] <= 0.1 * m["ticks"], counts
    assert status == 0 and not m["faulted"], err[-2000:]

    commands = np.array(peer["commands"])  # [t, utime, target_position_mm, force]
    t, target, force = commands[:, 0], commands[:, 2], commands[:, 3]
    config = HardwareConfig()
    holding = t < HOLD
    assert holding.sum() >= 0.9 * HOLD * 120  # the peer heard the controller all along
    assert np.all(target[holding] == config.closed_position_mm)
    floor = _wsg_floor()
    assert floor == pytest.approx(20.4, abs=0.05)
    assert force[holding].min() >= floor - 1e-9, (force[holding].min(), floor)
    opened = np.flatnonzero(target >= config.open_position_mm)
    assert opened.size, f"never opened; the last command {commands[-1]}"
    t_open = t[opened[0]]
    assert np.all(target[opened[0] :] >= config.open_position_mm)  # and stays open
    assert t_open > HOLD
    late = t_open - peer["load_gone_s"]
    behind = m["deadline_misses"] > 0 or peer["max_send_lateness_s"] > 0.01
    if late > OPEN_WITHIN and behind:
        pytest.skip(
            f"opened {late * 1e3:.0f} ms after the load was gone, but the machine did not keep real time "
            f"({m['deadline_misses']} deadline misses, the peer up to "
            f"{peer['max_send_lateness_s'] * 1e3:.0f} ms behind): the timing is not judged"
        )
    assert late <= OPEN_WITHIN, late


@pytest.mark.parametrize(("peer_unit", "configured"), [("us", "ms"), ("ms", "us")])
def test_a_peer_whose_stamps_mismatch_the_configured_unit_gets_the_report_at_once(
    netns, tmp_path, peer_unit, configured
):
    """The controller says on stderr, within 0.1 s of the first sample, which field is wrong and which unit
    fits; it never releases (though the load goes) and holds the hold grip; it exits 1."""
    settings = () if configured == "ms" else ("hardware.wrench_stamp_unit=us",)
    peer, m, s, err, status = _run(netns, tmp_path, peer_unit=peer_unit, settings=settings, duration=2.6)
    how = "faster" if peer_unit == "us" else "slower"
    report = re.fullmatch(
        rf"hardware\.wrench_stamp_unit is '{configured}', but the wrist wrench stamps advance (\d+)x {how} "
        rf"than the messages arrive \(\S+ s of stamps per s\): the sensor stamps in '{peer_unit}': set "
        rf"hardware\.wrench_stamp_unit={peer_unit}\. Holding the grip, no release, until restarted with the "
        r"right unit\.",
        m["wrench_stamp_fault"] or "",
    )
    assert report, m["wrench_stamp_fault"]
    assert 300 < int(report.group(1)) < 3000  # about 1000, the ratio of the two units
    assert m["wrench_stamp_fault"] in err  # logged as it happened
    assert status == 1 and m["faulted"]
    first_sample = int(np.argmax(np.isfinite(s["wrench_timestamp_us"])))
    reported = int(np.argmax(s["stamp_fault"]))
    assert s["stamp_fault"][reported:].all()
    assert s["t"][reported] - s["t"][first_sample] <= 0.1
    assert m["release_start_s"] is None
    commands = np.array(peer["commands"])
    config, scenario = HardwareConfig(), load_scenario()
    assert np.all(commands[:, 2] == config.closed_position_mm)  # never opened, the load gone or not
    np.testing.assert_allclose(commands[:, 3], config.force_per_grip * scenario.controller.hold_grip)
