"""A handover over memq:// between the controller station and the stand-in, against the in-process run."""

import numpy as np
import pytest

from gripmpc.hardware import replay_log
from gripmpc.sim.run import simulate

TICK_MS = 1e3 / 120


@pytest.fixture(scope="module")
def clean(tmp_path_factory, make_pair, forecaster):
    """The default handover over LCM (lock step) with its controller log, and the same scenario in process."""
    log_path = tmp_path_factory.mktemp("lcm") / "controller.lcmlog"
    pair = make_pair(log_path=log_path)
    pair.run()
    in_process = simulate(pair.standin.scenario, tick_timing=False, forecaster=forecaster)
    return pair, pair.standin.result()["metrics"], in_process.metrics, log_path


def test_the_lcm_handover_ends_as_the_in_process_one_with_metrics_within_a_tick(clean):
    pair, over_lcm, in_process = clean[:3]
    assert over_lcm["outcome"] == in_process["outcome"] == "transferred"
    assert pair.standin.commands == pair.station.ticks  # every command arrived
    for key in ("release_start_s", "last_giver_contact_s", "first_taker_contact_s"):
        assert over_lcm[key] == pytest.approx(in_process[key], abs=TICK_MS * 1e-3 + 1e-9), key
    assert over_lcm["transfer_time_ms"] == pytest.approx(in_process["transfer_time_ms"], abs=TICK_MS + 1e-6)
    assert over_lcm["max_slip_mm"] == pytest.approx(in_process["max_slip_mm"], abs=0.05)
    assert over_lcm["min_no_slip_margin_n"] == pytest.approx(in_process["min_no_slip_margin_n"], abs=0.2)


def test_a_clean_link_counts_no_boundary_event_and_the_grip_stays_on_the_floor(clean):
    station = clean[0].station
    m = station.metrics()
    assert m["wrench_messages"]["accepted"] == station.ticks - 1  # every sample but the last one sent
    assert {k: v for k, v in m["wrench_messages"].items() if k != "accepted"} == dict.fromkeys(
        ("duplicated", "out_of_order", "late", "rejected", "stale_events", "restarts"), 0
    )
    assert (m["force_not_reached_events"], m["slip_events"], m["deadline_misses"]) == (0, 0, 0)
    s = station.signals()
    before = s["release"] < 0.5
    assert np.all(s["grip_command"][before] >= s["controller_status"][before, 1] - 1e-9)
    assert not m["faulted"]


def test_the_recorded_log_replayed_offline_reproduces_every_command(clean, forecaster):
    pair, _, _, log_path = clean
    replay = replay_log(log_path, pair.station.controller, pair.station.config, forecaster=forecaster)
    assert replay == {
        "ticks": pair.station.ticks,
        "identical": pair.station.ticks,
        "first_mismatch_tick": None,
    }


def test_a_replay_with_one_wrench_changed_differs_from_that_tick_on(clean, forecaster, tmp_path):
    """The replay check must be able to fail: one wrench sample changed during the release (where the grip
    follows the load) changes the command of the tick that used it."""
    from drake import lcmt_force_torque

    from gripmpc.hardware.lcmlog import LcmLogWriter, read_log

    pair, _, _, log_path = clean
    altered, changed_at = tmp_path / "altered.lcmlog", None
    with LcmLogWriter(altered) as out:
        for event in read_log(log_path):
            data = event.data
            if (
                event.channel == pair.station.config.wrench_channel
                and changed_at is None
                and event.utime > 1.5e6
            ):
                msg = lcmt_force_torque.decode(data)
                msg.fz += 2.0
                data, changed_at = msg.encode(), round(event.utime / (1e6 / 120))
            out.write(event.utime, event.channel, data)
    replay = replay_log(altered, pair.station.controller, pair.station.config, forecaster=forecaster)
    assert replay["first_mismatch_tick"] == changed_at
