"""The real-time controller's tick schedule (:class:`gripmpc.hardware.loop.TickGrid`) against scripted wrench
streams: each command follows its sample by the compute time, whatever the sender's phase does, and the
ticks stay one period apart on the wall clock.

The streams are lists of ``(arrival, stamp)`` [s]; a driver polls the grid every 50 us, as the loop does
between LCM waits, and records each tick's time and the newest sample it took.
"""

import numpy as np
import pytest

from gripmpc.hardware.loop import TickGrid

DT = 1.0 / 120.0
POLL = 50e-6  # [s] how often the driver asks the grid


def drive(stream, seconds, *, start=0.0, restart_at=None):
    """Run a grid over ``stream`` for ``seconds``; (tick times, newest arrival each tick took or NaN). At
    the first tick from ``restart_at`` [s] on, the grid is told the sender's clock restarted, as the loop
    tells it when the wrench receiver counts a restart."""
    grid = TickGrid(start, DT, slack=0.25 * DT, grace=0.25 * DT, gain=0.1, clock_drift=1e-4)
    stream = sorted(stream)
    pending, i, ticks, took = [], 0, [], []
    for now in np.arange(start, start + seconds, POLL):
        while i < len(stream) and stream[i][0] <= now:
            pending.append(stream[i])
            i += 1
        if grid.ready(now, pending):
            ticks.append(now)
            took.append(max(a for a, _ in pending) if pending else np.nan)
            pending = []
            grid.advance(1 + grid.periods_past(now))
            if restart_at is not None and now >= restart_at:
                grid.restart_stream()
                restart_at = None
    return np.array(ticks), np.array(took)


def steady(n, *, offset=0.003, delay=2e-4, period=DT):
    """n samples stamped k * period, arriving ``offset + delay`` s after their stamp."""
    return [(k * period + offset + delay, k * period) for k in range(n)]


def latency(ticks, took):
    lat = ticks - took
    return lat[np.isfinite(lat)]


def test_a_sender_that_starts_late_and_catches_up_is_followed_and_no_sample_waits_a_period():
    # The first samples come 8 ms late and the lag shrinks to nothing over 30 samples (a simulated robot
    # still starting up): the grid set by the first sample would leave every later one waiting most of a
    # period for its tick.
    stream = [(a + max(0.0, 0.008 * (1 - k / 30)), u) for k, (a, u) in enumerate(steady(600))]
    ticks, took = drive(stream, 5.0)
    lat = latency(ticks, took)
    assert lat.size > 580
    assert np.percentile(lat, 99) <= 2 * POLL  # every sample ticks on its arrival
    assert lat.max() <= 0.25 * DT + POLL  # at worst, while catching up, the slack before a tick
    assert np.allclose(np.diff(ticks)[40:], DT, atol=1.5 * POLL)


def test_a_delayed_sample_does_not_move_the_grid_and_the_next_one_ticks_on_arrival():
    stream = steady(240)
    k = 100
    stream[k] = (stream[k][0] + 0.005, stream[k][1])  # 5 ms late: after its tick's grace
    ticks, took = drive(stream, 2.0)
    arrivals = np.array([a for a, _ in sorted(stream)])
    after = np.searchsorted(ticks, arrivals[k + 1])  # the tick that took sample k + 1
    assert ticks[after] - arrivals[k + 1] <= 2 * POLL
    assert took[after] == pytest.approx(arrivals[k + 1])
    on_time = np.delete(np.arange(240), k)
    lat = ticks[np.searchsorted(ticks, arrivals[on_time])] - arrivals[on_time]
    assert lat.max() <= 2 * POLL  # no other sample waited: the late one did not move the grid


def test_when_the_wrench_stops_the_watchdog_waits_the_grace_once_then_ticks_on_time():
    ticks, took = drive(steady(120), 2.0)
    last = 119 * DT + 0.0032  # the last sample's arrival, on which the grid was set
    silent = ticks[ticks > last + POLL]
    assert np.all(np.isnan(took[ticks > last + POLL]))
    assert silent[0] - last == pytest.approx(DT + 0.25 * DT, abs=1.5 * POLL)  # the next sample may be late
    assert silent[1] - last == pytest.approx(2 * DT + 0.25 * DT, abs=1.5 * POLL)  # one missing: still waits
    assert silent[2] - last == pytest.approx(3 * DT, abs=1.5 * POLL)  # two missing: the stream has stopped
    assert np.allclose(np.diff(silent[2:]), DT, atol=1.5 * POLL)


def test_after_the_sender_clock_restarts_the_grid_locks_onto_the_new_stream():
    # A second of samples, then the driver restarts: stamps from 0 again, in another phase (3.6 ms later in
    # the period). The receiver finds the restart a few ticks on (here at 1.05 s); from then on every sample
    # of the new clock ticks on its arrival again. Without being told, the grid sees only old stamps and
    # ticks on the wall clock, samples waiting up to a period.
    new = [(1.0 + 0.0036 + a, u) for a, u in steady(240)]
    stream = steady(120) + new
    arrivals = np.array([a for a, _ in new])
    for told, waits in ((True, False), (False, True)):
        ticks, took = drive(stream, 3.0, restart_at=1.05 if told else None)
        after = arrivals[(arrivals > 1.1) & (arrivals < 2.9)]
        lat = ticks[np.searchsorted(ticks, after)] - after
        assert (lat.max() > 0.25 * DT) == waits
        if told:
            assert lat.max() <= 2 * POLL


def test_before_the_first_sample_the_watchdog_ticks_on_time():
    ticks, took = drive(steady(60, offset=0.5), 1.0)  # the sensor starts streaming at 0.5 s
    before = ticks < 0.5
    assert np.all(np.isnan(took[before]))
    np.testing.assert_allclose(ticks[before], np.arange(before.sum()) * DT, atol=1.5 * POLL)


def test_a_sender_faster_than_the_tick_leaves_the_grid_on_the_wall_clock():
    ticks, _ = drive(steady(3000, period=1e-3, offset=0.0013), 3.0)
    assert len(ticks) == pytest.approx(3.0 / DT, abs=2)
    ticks = ticks[1:]  # from the tick the first sample set on
    drift = ticks - ticks[0] - np.arange(len(ticks)) * DT
    assert np.abs(drift).max() <= 0.25 * DT + 1.5 * POLL  # no more than the slack: it never walks away


def test_a_sender_clock_slower_by_100_ppm_is_followed_for_a_minute():
    slow = DT * (1 + 1e-4)
    ticks, took = drive(steady(7200, period=slow), 60.0)
    lat = latency(ticks, took)
    assert lat.size > 7150
    assert np.percentile(lat, 99) <= 2 * POLL


def test_the_real_time_loops_heap_is_frozen_so_full_collections_skip_it():
    import gc

    from gripmpc.hardware.loop import frozen_heap

    junk = [object() for _ in range(1000)]
    with frozen_heap():
        assert gc.get_freeze_count() >= len(junk)
    assert gc.get_freeze_count() == 0


def _locked_kb() -> int:
    from pathlib import Path

    status = Path("/proc/self/status").read_text()
    return int(status.split("VmLck:")[1].split()[0])


@pytest.mark.skipif(not __import__("sys").platform.startswith("linux"), reason="mlockall is Linux's")
def test_the_real_time_loops_memory_is_locked_or_it_says_why_not(caplog):
    from gripmpc.hardware.loop import locked_memory

    with caplog.at_level("WARNING", logger="gripmpc.hardware.loop"), locked_memory():
        locked = _locked_kb()
    if locked == 0:  # not permitted here: the loop runs unlocked and says so
        assert "memory not locked (mlockall" in caplog.text
    else:
        assert locked > 50_000  # Drake's and torch's libraries are in: tens of MB at least
        assert not caplog.text
    assert _locked_kb() == 0
    with locked_memory(False):
        assert _locked_kb() == 0
