"""The live Meshcat view (gripmpc.sim.viewer, ``gripmpc simulate --meshcat``): the interface it binds, as
the kernel reports it, and how long it stays up after the run. No browser needed."""

import socket
from pathlib import Path

import numpy as np
import pytest

from gripmpc.cli import main
from gripmpc.sim import viewer
from gripmpc.sim.viewer import handover_camera, linger, start_meshcat

PROC_TCP = Path("/proc/net/tcp")


def listening_addresses(port: int) -> set[str]:
    """IPv4 addresses on which this machine has a socket listening on ``port`` (from /proc/net/tcp)."""
    found = set()
    for line in PROC_TCP.read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        address, port_hex = local.split(":")
        if state == "0A" and int(port_hex, 16) == port:  # 0A = LISTEN
            found.add(socket.inet_ntoa(bytes.fromhex(address)[::-1]))  # little-endian hex
    return found


needs_proc = pytest.mark.skipif(not PROC_TCP.exists(), reason="reads listening sockets from Linux /proc")


@needs_proc
def test_the_default_live_view_listens_on_localhost_only():
    meshcat = start_meshcat()
    assert meshcat.web_url() == f"http://localhost:{meshcat.port()}"
    assert listening_addresses(meshcat.port()) == {"127.0.0.1"}  # not 0.0.0.0: no other machine reaches it


@needs_proc
def test_every_interface_only_when_asked_and_it_is_logged(caplog):
    meshcat = start_meshcat("0.0.0.0")
    assert listening_addresses(meshcat.port()) == {"0.0.0.0"}
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any("every interface" in w and str(meshcat.port()) in w for w in warnings), warnings


@pytest.mark.parametrize(("host", "port"), [("", None), ("localhost", 0), ("localhost", 70000)])
def test_bad_host_or_port_is_a_value_error(host, port):
    with pytest.raises(ValueError, match="meshcat"):
        start_meshcat(host, port)


class FakeTime:
    """A clock that sleep() advances, so lingering is checked without waiting and without timing."""

    def __init__(self, interrupt_at: float | None = None):
        self.now, self.naps, self.interrupt_at = 100.0, [], interrupt_at

    def clock(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        if self.interrupt_at is not None and self.now >= self.interrupt_at:
            raise KeyboardInterrupt
        self.naps.append(seconds)
        self.now += seconds


def test_linger_serves_the_given_seconds_then_returns():
    meshcat, fake = start_meshcat(), FakeTime()
    served = []

    def sleep(seconds):  # the server must answer while the command lingers
        with socket.create_connection(("127.0.0.1", meshcat.port()), timeout=5):
            served.append(True)
        fake.sleep(seconds)

    assert linger(meshcat, 2.2, sleep=sleep, clock=fake.clock) == pytest.approx(2.2)
    assert fake.naps == pytest.approx([0.5, 0.5, 0.5, 0.5, 0.2])  # short naps, so Ctrl-C is prompt
    assert len(served) == 5
    assert linger(meshcat, 0.0, sleep=fake.sleep, clock=fake.clock) == 0.0


def test_linger_without_seconds_lasts_until_ctrl_c():
    fake = FakeTime(interrupt_at=100.0 + 7.0)
    assert linger(start_meshcat(), None, sleep=fake.sleep, clock=fake.clock) == pytest.approx(7.0)


@pytest.mark.parametrize("seconds", [-1.0, float("nan"), float("inf")])
def test_linger_refuses_a_bad_duration(seconds):
    with pytest.raises(ValueError, match="--linger"):
        linger(start_meshcat(), seconds, sleep=FakeTime().sleep, clock=FakeTime().clock)


def test_the_camera_targets_the_baton_at_the_taker_s_first_touch():
    n = 5
    signals = {
        "t": np.arange(n) / 120,
        "baton_position_W": np.array([[0.0, 0.0, -0.07 - 0.01 * k] for k in range(n)]),
        "taker_in_contact": np.array([False, False, True, True, False]),
    }
    camera, target = handover_camera(signals)
    np.testing.assert_array_equal(target, signals["baton_position_W"][2])  # the first touch
    offset = camera - target
    assert np.linalg.norm(offset) == pytest.approx(viewer.CAMERA_DISTANCE)
    assert offset[0] > 0 and offset[1] < 0 and offset[2] > 0  # the taker's side, the squeeze side, above
    signals["taker_in_contact"][:] = False
    np.testing.assert_array_equal(handover_camera(signals)[1], signals["baton_position_W"][0])  # no touch


@pytest.mark.parametrize(
    "argv", [["--linger", "1"], ["--meshcat-host", "0.0.0.0"], ["--meshcat-port", "7100"]]
)
def test_viewer_options_without_meshcat_exit_2(argv, tmp_path, capsys):
    assert main(["simulate", *argv, "--out", str(tmp_path / "out")]) == 2
    assert f"{argv[0]}: only with --meshcat" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_negative_linger_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "--meshcat", "--linger", "-1", "--out", str(tmp_path)])
    assert exit_info.value.code == 2
    assert "--linger: expected a number of seconds >= 0, got '-1'" in capsys.readouterr().err


@needs_proc
def test_simulate_meshcat_serves_localhost_and_lingers_as_asked(tmp_path, capsys, monkeypatch):
    """The command's own server: bound to 127.0.0.1 while it lingers, for the --linger seconds given."""
    calls = []

    def fake_linger(meshcat, seconds):
        calls.append((seconds, listening_addresses(meshcat.port()), meshcat.web_url()))

    monkeypatch.setattr(viewer, "linger", fake_linger)
    argv = [
        "simulate",
        "--meshcat",
        "--linger",
        "2.5",
        "--set",
        "simulation_duration=0.2",
        "--out",
        str(tmp_path),
    ]
    assert main(argv) in (0, 1)  # a 0.2 s run does not hand over; the viewer is what is checked here
    ((seconds, bound, url),) = calls
    assert seconds == 2.5 and bound == {"127.0.0.1"}
    err = capsys.readouterr().err
    assert f"Meshcat live view: {url}" in err and url.startswith("http://localhost:")
    assert f"Meshcat replays the run at {url} until 2.5 s" in err
    assert (tmp_path / "replay.html").is_file()


def test_a_headless_server_keeps_drakes_listening_line_to_itself(caplog):
    """Nobody is meant to open the URL of the server a headless run records through: no "listening" line."""
    import logging

    with caplog.at_level(logging.DEBUG, logger="drake"):
        meshcat = start_meshcat()
    assert meshcat.port() >= 7000
    assert not [r for r in caplog.records if "listening" in r.getMessage().lower()]
    assert logging.getLogger("drake").level == logging.NOTSET or logging.getLogger("drake").level < 30


def _contacts(taker: str, giver: str) -> dict:
    """Signals of one sample per character ('1' touching) at 0.1 s apart."""
    return {
        "t": np.arange(len(taker)) / 10,
        "taker_in_contact": np.array([c == "1" for c in taker]),
        "giver_in_contact": np.array([c == "1" for c in giver]),
    }


def test_the_phases_of_a_handover_follow_the_hands_contacts():
    from gripmpc.sim.viewer import handover_phases

    handed_over = _contacts("0011110", "1111000")
    assert handover_phases(handed_over) == [
        (0.0, "reach"),
        (0.2, "transfer"),
        (0.4, "withdraw"),
        (0.6, "no hand holds it"),
    ]
    aborted = _contacts("001100", "111111")  # the taker touches, lets go; the giver keeps it
    assert handover_phases(aborted) == [
        (0.0, "reach"),
        (0.2, "transfer"),
        (0.4, "the taker let go, the giver holds it"),
    ]
    never = _contacts("000", "111")
    assert handover_phases(never) == [(0.0, "reach")]


def test_the_replay_page_carries_the_bar_with_the_run_s_length_and_phases():
    """frame_handover gives the page the run's length and phases; the bar is shown from the start."""
    from gripmpc.sim.viewer import REPLAY_BAR_ID, frame_handover

    meshcat = start_meshcat()
    signals = {**_contacts("0011110", "1111000"), "baton_position_W": np.zeros((7, 3))}
    assert REPLAY_BAR_ID not in meshcat.StaticHtml()  # not framed yet: Drake's page as it is
    frame_handover(meshcat, signals)
    page = meshcat.StaticHtml()
    bar = page[page.index(f'<div id="{REPLAY_BAR_ID}"') :]
    assert 'max="0.6"' in bar and "t = 0.00 s of 0.60 s &middot; reach</span>" in bar
    assert '[[0.0, "reach"], [0.2, "transfer"], [0.4, "withdraw"], [0.6, "no hand holds it"]]' in bar
    assert page.rindex("</body>") > page.index(REPLAY_BAR_ID)  # inside the body
    assert "display:none" not in bar  # shown by default


def test_replay_controls_refuse_a_bad_duration():
    from gripmpc.sim.viewer import replay_controls_html

    with pytest.raises(ValueError, match="replay duration"):
        replay_controls_html(float("nan"), [])
