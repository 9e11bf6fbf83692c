"""replay.html frames the handover: a headless-Chromium screenshot of a run's replay, compared pixel by pixel
with a screenshot of the same page with the scene's geometry hidden (same camera, grid and background), shows
the gripper, baton and hand filling a good part of the frame, with the (orange) baton near the middle.

Skipped when no Chromium is installed (``apt-get install chromium``). Meshcat's default camera, before the
replay was framed, showed the scene 40 x 36 px wide in the 800 x 600 frame (0.07 % of its pixels).
"""

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from gripmpc.sim.run import run
from gripmpc.sim.scenario import load_scenario

CHROMIUM = next(
    (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None
)
WIDTH, HEIGHT = 800, 600
CHANGED = (
    40  # a pixel belongs to the scene if a colour channel differs by more than this from the empty scene
)

pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="needs a headless Chromium (apt-get install chromium)"
)


def screenshot(html: Path, png: Path) -> np.ndarray:
    """(HEIGHT, WIDTH, 3) RGB screenshot of ``html`` after its replay has played (WebGL in software)."""
    subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--hide-scrollbars",
            f"--window-size={WIDTH},{HEIGHT}",
            "--virtual-time-budget=8000",  # [ms] of page time: the recorded run has played to its end
            f"--screenshot={png}",
            html.as_uri(),
        ],
        check=True,
        capture_output=True,
        timeout=180,
    )
    return np.asarray(Image.open(png).convert("RGB")).astype(int)


HIDE_GEOMETRY = (  # appended to a copy of the page: hides every drawn body once the replay has loaded
    '<script>setTimeout(() => viewer.handle_command({type: "set_property", path: "/drake", '
    'property: "visible", value: false}), 4000);</script>'
)


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    """Screenshots of a run's replay.html, ending just after the transfer (the frame the screenshot shows),
    and of the same page with the geometry hidden."""
    out = tmp_path_factory.mktemp("replay")
    run(load_scenario(overrides=["simulation_duration=1.8"]), out)
    page = (out / "replay.html").read_text()
    end = page.rindex("</body>")
    (out / "hidden.html").write_text(page[:end] + HIDE_GEOMETRY + page[end:])
    return screenshot(out / "replay.html", out / "output.replay.png"), screenshot(
        out / "hidden.html", out / "hidden.png"
    )


def test_the_handover_fills_a_good_part_of_the_frame(shots):
    replay, hidden = shots
    assert replay.shape == (HEIGHT, WIDTH, 3)
    scene = np.abs(replay - hidden).max(axis=2) > CHANGED
    assert scene.mean() > 0.04  # measured 0.054; the default camera: 0.0007
    rows, cols = np.nonzero(scene)
    assert cols.max() - cols.min() > 0.2 * WIDTH  # gripper to hand: measured 210 px; default camera 40 px
    assert rows.max() - rows.min() > 0.4 * HEIGHT  # the 0.30 m baton in the hand: 300 px; default 36 px


def test_the_camera_looks_at_the_baton(shots):
    replay, _ = shots
    r, g, b = replay[..., 0], replay[..., 1], replay[..., 2]
    orange = (r > 150) & (g > 50) & (g < 150) & (b < 70)  # the baton's colour
    assert orange.mean() > 0.005  # its lit half: measured 0.009
    rows, cols = np.nonzero(orange)
    assert 0.25 * WIDTH < cols.mean() < 0.75 * WIDTH and 0.2 * HEIGHT < rows.mean() < 0.8 * HEIGHT
