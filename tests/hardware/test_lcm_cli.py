"""``gripmpc hardware`` alone: a robot that never answers, and bad hardware settings."""

import json

import numpy as np

from gripmpc.cli import main


def test_hardware_without_a_robot_holds_the_hold_grip_reports_stale_and_exits_1(tmp_path, capsys):
    out = tmp_path / "hw"
    status = main(["hardware", "--lcm", "memq://", "--duration", "0.25", "--out", str(out), "--quiet"])
    assert status == 1  # it ends faulted: no wrench ever came
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["ticks"] == 30 and metrics["stale_ticks"] == 30 and metrics["faulted"] is True
    assert metrics["wrench_to_command_latency_us"]["samples"] == 0
    signals = np.load(out / "signals.npz")
    np.testing.assert_array_equal(signals["grip_command"], np.full(30, 20.0))  # the scenario's hold_grip
    assert signals["release"].max() == 0.0
    assert {p.name for p in out.iterdir()} >= {"controller.yaml", "hardware.yaml", "controller.lcmlog"}
    assert capsys.readouterr().out.startswith("controller: stopped after 0.25 s (30 ticks), faulted")
    assert metrics["stale_wrench_events"] == 0  # never fresh, so it never went stale: no event


def test_an_unknown_hardware_setting_exits_2_naming_it(tmp_path, capsys):
    status = main(
        ["hardware", "--lcm", "memq://", "--out", str(tmp_path), "--set", "hardware.stale_aftr=0.1"]
    )
    assert status == 2
    assert "stale_aftr" in capsys.readouterr().err


def test_a_bad_watchdog_setting_exits_2_naming_the_field(tmp_path, capsys):
    status = main(
        ["hardware", "--lcm", "memq://", "--out", str(tmp_path), "--set", "hardware.stale_after=-1"]
    )
    assert status == 2
    assert "stale_after" in capsys.readouterr().err


def test_a_cpu_the_process_may_not_run_on_exits_2_naming_the_field(tmp_path, capsys):
    status = main(["hardware", "--lcm", "memq://", "--out", str(tmp_path), "--set", "hardware.cpus=[4096]"])
    assert status == 2
    assert "hardware.cpus: 4096 is not a CPU" in capsys.readouterr().err


def test_the_real_time_loop_runs_on_the_cpus_it_is_given_and_gives_them_back():
    import os

    from pydrake.lcm import DrakeLcm

    from gripmpc.hardware import ControllerStation, HardwareConfig
    from gripmpc.hardware.loop import run_controller
    from gripmpc.sim.scenario import load_scenario

    before = os.sched_getaffinity(0)
    cpu = min(before)
    lcm = DrakeLcm("memq://")
    config = HardwareConfig(lcm_url="memq://", cpus=[cpu])
    station = ControllerStation(
        load_scenario(None, overrides=["controller.release_policy=hold"]).controller, config, lcm
    )
    seen = []
    run_controller(station, lcm, should_stop=lambda: seen.append(os.sched_getaffinity(0)) or len(seen) > 3)
    assert seen and all(s == {cpu} for s in seen)
    assert os.sched_getaffinity(0) == before


def test_a_wrench_stamp_unit_other_than_ms_or_us_exits_2_naming_the_field(tmp_path, capsys):
    status = main(
        ["hardware", "--lcm", "memq://", "--out", str(tmp_path), "--set", "hardware.wrench_stamp_unit=ns"]
    )
    assert status == 2
    assert "hardware.wrench_stamp_unit: expected one of 'ms', 'us'" in capsys.readouterr().err
