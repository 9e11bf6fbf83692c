"""report.html and replay.html in a headless Chromium: every section of a campaign report, at 8 runs and at
1000, shows something (a table, a figure or its one line), checked on the rendered page and its screenshot;
the replay's bar shows the time and the phase, follows the slider and loops when asked.

The static report is read after a budget of virtual time. The animated replay is driven in real time over the
DevTools protocol (tests/devtools.py), each test waiting for what it expects: under virtual time, timers race
ahead of the frames that move the clip, so on a loaded machine it had moved a random amount when read.

Skipped when no Chromium is installed (Debian: ``apt-get install -y chromium``).
"""

import html
import json
import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from devtools import HeadlessPage, headless_chromium  # tests/devtools.py
from PIL import Image

from gripmpc.campaigns import engine
from gripmpc.campaigns.report import write_report
from gripmpc.campaigns.spec import parse_spec

CHROMIUM = next(
    (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None
)
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="needs a headless Chromium (apt-get install chromium)"
)

WIDTH = 1200
SECTIONS = ("outcomes", "not-feasible", "worst", "extreme", "where-failures", "where-not-feasible", "metrics")

PROBE = """<script>
window.addEventListener("load", () => setTimeout(() => {
  const sections = [...document.querySelectorAll("section")].map((s) => {
    const box = s.getBoundingClientRect();
    const body = [...s.children].filter((c) => c.tagName !== "H2");
    return {id: s.id, top: box.top + window.scrollY, height: box.height,
            text: body.map((c) => c.innerText).join(" ").trim().length,
            images: [...s.querySelectorAll("img")].map((i) => [i.naturalWidth, i.naturalHeight])};
  });
  const pre = document.createElement("pre");
  pre.id = "probe";
  pre.textContent = JSON.stringify({sections, height: document.documentElement.scrollHeight});
  document.body.appendChild(pre);
}, 100));
</script>"""


def chromium(page: Path, *extra: str, budget_ms: int = 3000) -> subprocess.CompletedProcess:
    profile = page.parent / f"profile-{page.stem}-{len(extra)}"
    return subprocess.run(
        [
            *headless_chromium(CHROMIUM, profile),
            "--hide-scrollbars",
            f"--virtual-time-budget={budget_ms}",
            *extra,
            page.as_uri(),
        ],
        check=True,
        capture_output=True,
        text=True,
        timeout=180,
    )


def rendered(page: Path, script: str, *, budget_ms: int = 3000) -> str:
    """The DOM of ``page`` with ``script`` added before ``</body>``, after ``budget_ms`` of page time."""
    text = page.read_text()
    end = text.rindex("</body>")
    probe = page.with_name(page.stem + "-probe.html")
    probe.write_text(text[:end] + script + text[end:])
    return chromium(probe, "--dump-dom", budget_ms=budget_ms).stdout


def _record(index, outcome, ok=True, feasible=True, reason="weak", **metrics):
    m = {
        "outcome": outcome,
        "ok": ok,
        "feasible": feasible,
        "infeasible_reason": None if feasible else reason,
    }
    return {
        "index": index,
        "values": {"random_seed": index},
        "metrics": {**m, **metrics},
        "outcome": outcome,
        "error": None,
    }


def campaign_records(n: int, rng: np.random.Generator) -> list[dict]:
    """n runs over baton mass and taker grip: heavy batons with weak takers are not feasible, the heaviest
    feasible ones sometimes drop."""
    records = []
    for i in range(n):
        mass, grip = float(rng.uniform(0.3, 2.0)), float(rng.uniform(8.0, 100.0))
        feasible = 2 * 0.5 * grip * 1.05 >= mass * 9.81
        dropped = feasible and mass > 1.8 and rng.random() < 0.3
        outcome = "dropped" if dropped or not feasible else "transferred"
        r = _record(
            i,
            outcome,
            ok=outcome == "transferred",
            feasible=feasible,
            reason=f"taker's grip holds {2 * 0.5 * grip * 1.05:.1f} N < weight {mass * 9.81:.1f} N",
            max_slip_mm=float(rng.gamma(2.0, 0.3)),
            taker_slip_mm=float(rng.gamma(2.0, 0.5)),
            taker_pull_peak_n=float(rng.gamma(3.0, 2.0)),
            baton_jerk_peak=float(rng.gamma(3.0, 50.0)),
            transfer_time_ms=float(rng.normal(600, 80)),
            lowest_baton_drop_m=1.9 if outcome == "dropped" else 0.001,
        )
        r["values"].update({"baton.mass": mass, "taker.human.grip_strength": grip})
        records.append(r)
    return records


SAMPLE = {"baton.mass": {"uniform": [0.3, 2.0]}, "taker.human.grip_strength": {"uniform": [8.0, 100.0]}}


@pytest.fixture(scope="module", params=[8, 1000], ids=["8-runs", "1000-runs"])
def report(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"report{request.param}")
    records = campaign_records(request.param, np.random.default_rng(3))
    campaign = engine.Campaign(records=records, wall_s=10.0, ran=len(records), engine="local", workers=2)
    write_report(parse_spec({"sample": SAMPLE}, source="t"), campaign, out)
    return out / "report.html", records


def test_every_section_of_the_report_has_content_on_the_rendered_page(report, tmp_path):
    page, records = report
    dom = rendered(page, PROBE)
    probe = json.loads(html.unescape(re.search(r'<pre id="probe">(.*?)</pre>', dom, re.S).group(1)))
    sections = {s["id"]: s for s in probe["sections"]}
    assert tuple(sections) == SECTIONS
    for s in sections.values():
        assert s["text"] > 20 or s["images"], s  # a table, a figure or its one line, never an empty heading
        assert all(w > 100 and h > 100 for w, h in s["images"]), s  # every figure decoded
    shot = page.with_name("shot.png")
    height = min(int(probe["height"]) + 10, 16000)
    chromium(page, f"--window-size={WIDTH},{height}", f"--screenshot={shot}")
    pixels = np.asarray(Image.open(shot).convert("L")).astype(int)
    for s in sections.values():
        top, bottom = int(s["top"]), min(int(s["top"] + s["height"]), pixels.shape[0])
        assert bottom - top > 30, s
        ink = (pixels[top:bottom] < 200).mean()
        assert ink > 0.004, (s["id"], ink)  # drawn: text, table rules or a figure


def test_the_report_reads_the_same_at_8_runs_and_at_1000(report):
    page, records = report
    text = page.read_text()
    failures = sum(not r["metrics"]["ok"] and r["metrics"]["feasible"] for r in records)
    infeasible = sum(not r["metrics"]["feasible"] for r in records)
    assert text.count("<section") == len(SECTIONS)
    if failures:
        assert "fell 1.9 m" in text
    else:
        assert "no failures in" in text
    assert ("none: every one of the" in text) == (infeasible == 0)


REPLAY_CONTACTS = {"taker": "0011111", "giver": "1111000"}  # reach, transfer from 0.2 s, withdraw from 0.4 s


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    """A replay page of a box moving for 0.6 s, framed as a handover whose contacts give its phases."""
    from pydrake.geometry import Box, MeshcatAnimation, Rgba
    from pydrake.math import RigidTransform

    from gripmpc.sim.viewer import frame_handover, start_meshcat

    meshcat = start_meshcat()
    meshcat.SetObject("/drake/box", Box(0.05, 0.05, 0.3), Rgba(1.0, 0.5, 0.1, 1.0))
    animation = MeshcatAnimation(10)
    for k in range(7):
        animation.SetTransform(k, "/drake/box", RigidTransform([0.02 * k, 0.0, 0.0]))
    meshcat.SetAnimation(animation)
    signals = {
        "t": np.arange(7) / 10,
        "taker_in_contact": np.array([c == "1" for c in REPLAY_CONTACTS["taker"]]),
        "giver_in_contact": np.array([c == "1" for c in REPLAY_CONTACTS["giver"]]),
        "baton_position_W": np.zeros((7, 3)),
    }
    frame_handover(meshcat, signals)
    out = tmp_path_factory.mktemp("replay") / "replay.html"
    out.write_text(meshcat.StaticHtml())
    return out


LABEL = "document.getElementById('gripmpc-replay-label').textContent"
BUTTON = "document.querySelector('#gripmpc-replay button').textContent"
LOADED = "typeof viewer !== 'undefined' && !!viewer.animator && viewer.animator.actions.length > 0"
WATCH_LABEL = """document.addEventListener("DOMContentLoaded", () => {
  window.shownTimes = [];  // every time the bar's label shows, in order [s]
  const label = document.getElementById("gripmpc-replay-label");
  new MutationObserver(() => window.shownTimes.push(parseFloat(label.textContent.slice(4))))
    .observe(label, {childList: true, characterData: true, subtree: true});
  %s
});"""


def open_replay(page: Path, tmp_path: Path, on_load: str = "") -> HeadlessPage:
    """``page`` in a headless Chromium in real time, its label's times recorded in ``window.shownTimes``."""
    return HeadlessPage(CHROMIUM, page.as_uri(), tmp_path / "profile", init_script=WATCH_LABEL % on_load)


def test_the_replay_shows_its_time_and_phase_and_stops_at_the_end(replay, tmp_path):
    with open_replay(replay, tmp_path) as page:
        end = page.wait_for(f"{LABEL}.startsWith('t = 0.60') && {LABEL}", timeout_s=60)
        time.sleep(0.5)  # 80 % of the clip again: it must not have started over
        assert end == page.evaluate(LABEL) == "t = 0.60 s of 0.60 s · withdraw"
        assert page.evaluate(BUTTON) == "play"  # played once to the end; play starts it again
        shown = page.evaluate("window.shownTimes")
    assert len(shown) > 2 and shown == sorted(shown), shown  # the clock ran forward, once


def test_the_replay_follows_the_slider(replay, tmp_path):
    """Dragging the slider to 0.3 s pauses the replay there: the label says so and the scene's animation is
    at 0.3 s (read from Meshcat's animator)."""
    with open_replay(replay, tmp_path) as page:
        page.wait_for(LOADED, timeout_s=60)
        page.evaluate(
            "(() => { const s = document.querySelector('#gripmpc-replay input[type=range]');"
            " s.value = 0.3; s.dispatchEvent(new Event('input')); })()"
        )
        time.sleep(0.3)  # half the clip: a replay that kept playing would be elsewhere
        assert page.evaluate(LABEL) == "t = 0.30 s of 0.60 s · transfer"
        assert page.evaluate(BUTTON) == "play"
        assert page.evaluate("viewer.animator.actions[0].time") == pytest.approx(0.3)


def test_the_replay_loops_when_asked(replay, tmp_path):
    loop = "document.querySelector('#gripmpc-replay input[type=checkbox]').checked = true;"
    with open_replay(replay, tmp_path, on_load=loop) as page:
        page.wait_for(LOADED, timeout_s=60)
        # started over at least twice: a time shown after a later one, twice
        page.wait_for(
            "window.shownTimes.filter((t, k, a) => k > 0 && t < a[k - 1]).length >= 2", timeout_s=60
        )
        assert page.evaluate(BUTTON) == "pause"  # still playing, past two ends of the clip
        label = page.evaluate(LABEL)
    assert re.fullmatch(r"t = 0\.\d\d s of 0\.60 s · (reach|transfer|withdraw)", label), label
