"""Meshcat for a handover: where the server listens, the camera that frames the handover, and a live view
kept up after the run.

``gripmpc simulate --meshcat`` serves on ``localhost`` (this machine alone) unless ``--meshcat-host`` names
another interface (``0.0.0.0``: every one, which is logged as a warning), and after the run keeps serving,
replaying the recording, until Ctrl-C or ``--linger SECONDS``. ``replay.html`` and the live view open with
the camera on the baton, in a three-quarter view from the squeeze side, so gripper, baton and hand fill it.

Frames: W world (z up); the giver's gripper sits at W's origin, the taker's hand comes in along +x_W, the
giver squeezes along y_W.
"""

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


def start_meshcat(host: str = LOCAL_HOST, port: int | None = None) -> Meshcat:
    """Start a Meshcat server that listens on ``host`` only.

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
    meshcat = Meshcat(params)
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
    """Point ``meshcat``'s camera at the run's handover (:func:`handover_camera`); StaticHtml() keeps it."""
    camera, target = handover_camera(signals)
    meshcat.SetCameraPose(camera, target)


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
