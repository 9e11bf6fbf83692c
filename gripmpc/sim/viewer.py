"""Meshcat for a handover: where the server listens, the camera that frames the handover, the replay's
controls, and a live view kept up after the run.

``gripmpc simulate --meshcat`` serves on ``localhost`` (this machine alone) unless ``--meshcat-host`` names
another interface (``0.0.0.0``: every one, which is logged as a warning), and after the run keeps serving,
replaying the recording, until Ctrl-C or ``--linger SECONDS``. ``replay.html`` and the live view open with
the camera on the baton, in a three-quarter view from the squeeze side, so gripper, baton and hand fill it.

A headless run also records through a Meshcat server (the replay is drawn into one), but nobody is meant to
connect to it and it closes with the run: :func:`start_meshcat` keeps Drake's "listening for connections"
line to itself, and the command says where the replay went instead. ``replay.html`` carries a bar of its own
at the bottom, shown from the start: play/pause, a time slider, a loop switch, and the time and the phase of
the handover (reach, transfer, withdraw; :func:`handover_phases`) as text.

Frames: W world (z up); the giver's gripper sits at W's origin, the taker's hand comes in along +x_W, the
giver squeezes along y_W.
"""

import html
import json
import logging
import math
import socket
import time
from collections.abc import Callable, Mapping

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams

log = logging.getLogger(__name__)

LOCAL_HOST = "localhost"
"""Default interface of the live view: this machine alone."""

CAMERA_DIRECTION_W = (0.55, -1.0, 0.45)
"""From the target towards the camera, in W: from the squeeze side (-y_W), a little towards the taker (+x_W)
and from above, so neither the gripper nor the hand hides the baton (a three-quarter view)."""

CAMERA_DISTANCE = 0.42
"""Camera-to-target distance [m]: gripper, 0.30 m baton and hand fill Meshcat's 75 degree view (in an
800 x 600 screenshot of the default run's replay.html they span about 360 x 370 px)."""


class HandoverMeshcat(Meshcat):
    """A Meshcat whose :meth:`StaticHtml` also carries the replay's controls (:func:`replay_controls_html`)
    once :func:`frame_handover` has given it the run's signals; otherwise Drake's Meshcat unchanged."""

    def __init__(self, params: MeshcatParams):
        """Start the server as Drake's ``Meshcat(params)`` does (a RuntimeError if no port is free)."""
        super().__init__(params)
        self.replay_duration: float | None = None  # [s] the recorded run's length
        self.replay_phases: list[tuple[float, str]] = []

    def StaticHtml(self) -> str:  # noqa: N802 (Drake's name)
        """Drake's self-contained page of the scene and its recording, the replay bar before ``</body>``."""
        page = super().StaticHtml()
        if self.replay_duration is None:
            return page
        end = page.rindex("</body>")
        return page[:end] + replay_controls_html(self.replay_duration, self.replay_phases) + page[end:]


def start_meshcat(host: str = LOCAL_HOST, port: int | None = None) -> HandoverMeshcat:
    """Start a Meshcat server that listens on ``host`` only, without Drake's "listening" line (the caller
    says what the server is for: a live view's address, or where a recorded replay goes).

    Args:
        host: the interface to bind: ``localhost`` (this machine alone), an address of this machine, or
            ``0.0.0.0`` / ``*`` for every interface (anyone who reaches the port sees the view: logged as a
            warning).
        port: TCP port; None = the first free one from 7000 on.

    Raises:
        ValueError: if ``host`` is empty or ``port`` is not in 1..65535.
    """
    if not isinstance(host, str) or not host.strip():
        raise ValueError(f"meshcat host: expected an interface name or address, got {host!r}")
    if port is not None and not (isinstance(port, int) and 1 <= port <= 65535):
        raise ValueError(f"meshcat port: expected an integer in 1..65535, got {port!r}")
    params = MeshcatParams()
    params.host = host
    params.port = port
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(max(level, logging.WARNING))  # "Meshcat listening for connections at ..."
    try:
        meshcat = HandoverMeshcat(params)
    finally:
        drake_log.setLevel(level)
    if host in ("0.0.0.0", "*"):
        log.warning(
            "Meshcat listens on every interface (--meshcat-host %s): anyone who can reach this machine on "
            "port %d sees the view, e.g. at http://%s:%d",
            host,
            meshcat.port(),
            socket.gethostname(),
            meshcat.port(),
        )
    elif host != LOCAL_HOST:
        log.warning("Meshcat listens on %s (--meshcat-host): %s", host, meshcat.web_url())
    return meshcat


def handover_camera(signals: Mapping) -> tuple[np.ndarray, np.ndarray]:
    """Camera position and target [m] in W that frame one run's handover.

    The target is the baton's centre when the taker first touches it (the first sample if it never does);
    the camera sits :data:`CAMERA_DISTANCE` away along :data:`CAMERA_DIRECTION_W`.

    Args:
        signals: the run's signals (``t``, ``baton_position_W`` (n, 3) [m], ``taker_in_contact`` (n,)).

    Returns:
        (p_WC (3,), p_WT (3,)): camera and target positions in W [m].
    """
    touching = np.asarray(signals["taker_in_contact"], dtype=bool)
    k = int(np.argmax(touching)) if touching.any() else 0
    target = np.asarray(signals["baton_position_W"][k], dtype=float)
    direction = np.asarray(CAMERA_DIRECTION_W) / np.linalg.norm(CAMERA_DIRECTION_W)
    return target + CAMERA_DISTANCE * direction, target


def frame_handover(meshcat: Meshcat, signals: Mapping) -> None:
    """Point ``meshcat``'s camera at the run's handover (:func:`handover_camera`); StaticHtml() keeps it.

    A :class:`HandoverMeshcat` also gets the run's length and phases, for the replay's controls.
    """
    camera, target = handover_camera(signals)
    meshcat.SetCameraPose(camera, target)
    if isinstance(meshcat, HandoverMeshcat):
        meshcat.replay_duration = float(np.asarray(signals["t"], dtype=float)[-1])
        meshcat.replay_phases = handover_phases(signals)


PHASE_NAMES = {
    "reach": "reach",
    "transfer": "transfer",
    "withdraw": "withdraw",
    "taker_let_go": "the taker let go, the giver holds it",
    "free": "no hand holds it",
}
"""The phase labels of a handover (:func:`handover_phases`) as the replay shows them."""


def handover_phases(signals: Mapping) -> list[tuple[float, str]]:
    """The phases of a handover from the hands' contact flags: (start time [s], label) of each, in order.

    Per logged sample: ``reach`` until the taker first touches the baton; then ``transfer`` while both hands
    touch it; ``withdraw`` while the taker alone holds it (the giver has let go); while the giver alone holds
    it after the taker touched, the taker let go (an abort); while neither touches it, no hand holds it.
    Consecutive samples of one phase are one entry; labels are :data:`PHASE_NAMES` values.

    Args:
        signals: ``t`` (n,) [s], ``taker_in_contact`` and ``giver_in_contact`` (n,) flags.
    """
    t = np.asarray(signals["t"], dtype=float)
    taker = np.asarray(signals["taker_in_contact"], dtype=bool)
    giver = np.asarray(signals["giver_in_contact"], dtype=bool)
    touched = np.cumsum(taker) > 0
    phases: list[tuple[float, str]] = []
    for k in range(len(t)):
        if not touched[k]:
            key = "reach"
        elif taker[k] and giver[k]:
            key = "transfer"
        elif taker[k]:
            key = "withdraw"
        elif giver[k]:
            key = "taker_let_go"
        else:
            key = "free"
        if not phases or phases[-1][1] != PHASE_NAMES[key]:
            phases.append((float(t[k]), PHASE_NAMES[key]))
    return phases


REPLAY_BAR_ID = "gripmpc-replay"
"""``id`` of the replay bar's element in replay.html (its label: ``gripmpc-replay-label``)."""

_REPLAY_SCRIPT = """
(function () {
  const duration = %(duration)s, phases = %(phases)s;
  const bar = document.getElementById("%(bar)s");
  const play = bar.querySelector("button"), slider = bar.querySelector("input[type=range]");
  const loop = bar.querySelector("input[type=checkbox]"), label = document.getElementById("%(bar)s-label");
  let shown = 0, wasPlaying = false, paused = false;
  function phaseAt(t) {
    let name = phases.length ? phases[0][1] : "";
    for (const [start, label] of phases) if (t >= start - 1e-9) name = label;
    return name;
  }
  function show(t) {
    shown = Math.max(0, Math.min(duration, t));
    slider.value = shown;
    label.textContent =
      "t = " + shown.toFixed(2) + " s of " + duration.toFixed(2) + " s \u00b7 " + phaseAt(shown);
  }
  function tick() {
    const animator = (typeof viewer !== "undefined") ? viewer.animator : null;
    if (animator) {
      if (animator.playing) {
        show(animator.actions.reduce((m, a) => Math.max(m, a.time), 0));
      } else if (wasPlaying && !paused) {  // it played to the end (Meshcat rewinds its actions there)
        show(duration);
        if (loop.checked) { animator.reset(); animator.play(); }
      }
      wasPlaying = animator.playing;
      // At the clip's end Meshcat may still say "playing" for a frame: the bar already offers "play".
      play.textContent = animator.playing && (loop.checked || shown < duration - 1e-6) ? "pause" : "play";
    }
    requestAnimationFrame(tick);
  }
  play.addEventListener("click", () => {
    const animator = viewer.animator;
    if (animator.playing) { paused = true; animator.pause(); return; }
    paused = false;
    if (shown >= duration - 1e-3) { animator.reset(); } else { animator.seek(shown); }
    animator.play();
  });
  slider.addEventListener("input", () => {
    const animator = viewer.animator;
    paused = true;
    if (animator.playing) animator.pause();
    animator.seek(Number(slider.value));
    show(Number(slider.value));
  });
  show(0);
  tick();
})();
"""


def replay_controls_html(duration: float, phases: list[tuple[float, str]]) -> str:
    """The replay bar of replay.html: play/pause, a time slider over the run, a loop switch, and the time and
    phase as text (``t = 1.23 s of 3.00 s · transfer``), fixed at the bottom of the page.

    Args:
        duration: the recorded run's length [s] (the animation's time is the simulation time).
        phases: (start [s], label) of each phase, in order (:func:`handover_phases`).
    """
    if not (math.isfinite(duration) and duration >= 0):
        raise ValueError(f"replay duration: expected a finite time >= 0 [s], got {duration!r}")
    style = (
        "position:fixed;left:0;right:0;bottom:0;z-index:1000;display:flex;gap:10px;align-items:center;"
        "padding:6px 10px;background:rgba(255,255,255,0.85);font:14px sans-serif;color:#222"
    )
    script = _REPLAY_SCRIPT % {
        "duration": json.dumps(float(duration)),
        "phases": json.dumps([[float(t), str(name)] for t, name in phases]).replace("</", "<\\/"),
        "bar": REPLAY_BAR_ID,
    }
    return (
        f'<div id="{REPLAY_BAR_ID}" style="{style}">'
        '<button type="button" style="min-width:4.5em">pause</button>'
        f'<input type="range" min="0" max="{float(duration)!r}" step="0.001" value="0" style="flex:1" '
        'aria-label="time [s]">'
        f'<span id="{REPLAY_BAR_ID}-label" style="min-width:26em;font-variant-numeric:tabular-nums">'
        f"t = 0.00 s of {float(duration):.2f} s &middot; {html.escape(phases[0][1]) if phases else ''}</span>"
        '<label><input type="checkbox"> loop</label></div>'
        f"<script>{script}</script>"
    )


def linger(
    meshcat: Meshcat,
    seconds: float | None = None,
    *,
    sleep: Callable[[float], None] = time.sleep,
    clock: Callable[[], float] = time.monotonic,
) -> float:
    """Keep serving ``meshcat`` (the browser replays the published recording) ``seconds`` long or till Ctrl-C.

    Args:
        meshcat: the live view.
        seconds: how long [s] to serve; None = until Ctrl-C (KeyboardInterrupt), 0 = return at once.
        sleep, clock: time.sleep and time.monotonic (replaceable in tests).

    Returns:
        The time [s] served, by ``clock``.

    Raises:
        ValueError: if ``seconds`` is negative or not finite.
    """
    if seconds is not None and not (math.isfinite(seconds) and seconds >= 0):
        raise ValueError(f"--linger: expected a finite number of seconds >= 0, got {seconds!r}")
    start = clock()
    end = math.inf if seconds is None else start + seconds
    try:
        while (left := end - clock()) > 0:
            sleep(min(left, 0.5))
    except KeyboardInterrupt:
        log.info("Ctrl-C: closing the Meshcat view at %s", meshcat.web_url())
    return clock() - start
