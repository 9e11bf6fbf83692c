"""The README's Python examples run as written, so a renamed API breaks a test before it breaks a reader.

Every fenced ```python block of README.md is executed in a fresh namespace (tracebacks name the README line).
The block that drives GripMPC must also print a plan whose first command respects the no-slip floor that the
README's own numbers give by hand.
"""

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
_FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.DOTALL | re.MULTILINE)


def python_blocks(text: str) -> list[tuple[int, str, str]]:
    """(line of the block's first code line, the heading above it, the code) for every ```python block."""
    blocks = []
    for match in _FENCE.finditer(text):
        line = text.count("\n", 0, match.start(1)) + 1
        headings = re.findall(r"^#+ (.+)$", text[: match.start()], re.MULTILINE)
        blocks.append((line, headings[-1] if headings else "top", match.group(1)))
    return blocks


BLOCKS = python_blocks(README.read_text(encoding="utf-8"))


def run_block(line: int, code: str) -> tuple[dict, str]:
    """Execute one block in a fresh namespace; returns (namespace, what it printed)."""
    namespace: dict = {"__name__": "__readme__"}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        # Offset the code so a traceback's line number is the README's.
        exec(compile("\n" * (line - 1) + code, str(README), "exec"), namespace)  # noqa: S102
    return namespace, out.getvalue()


def test_the_extractor_finds_blocks_and_their_lines():
    text = "# A\n\n```bash\nls\n```\n\n## B\n```python\nx = 1\n```\n```python\ny = 2\n```\n"
    assert python_blocks(text) == [(9, "B", "x = 1\n"), (12, "B", "y = 2\n")]
    assert BLOCKS, "README.md has no ```python block"


@pytest.mark.parametrize(("line", "heading", "code"), BLOCKS, ids=[f"{h} (line {n})" for n, h, _ in BLOCKS])
def test_readme_block_runs(line, heading, code):
    run_block(line, code)  # raises (and fails) on any error: the assertion is the block's own code


def test_the_mpc_example_prints_a_plan_above_the_no_slip_floor():
    """The GripMPC block (README "Using the pieces"): the 7.85 N load held by two pads at mu = 0.5 with safety
    factor 1.3 needs a grip of at least s L / (2 mu) = 10.205 N per finger; starting from 15 N, the first
    command and the planned grip at every step must stay above it. Must not pass by printing nothing: the
    printed line is parsed."""
    blocks = [(line, code) for line, _, code in BLOCKS if "GripMPC(" in code]
    assert blocks, "README.md no longer shows GripMPC in a ```python block"
    namespace, printed = run_block(*blocks[0])
    forecast, plan = namespace["forecast"], namespace["plan"]
    assert np.shape(forecast) == (70,) and np.isfinite(forecast).all()  # 583 ms at 120 Hz
    status, command, floor = printed.split()
    floor_by_hand = 1.3 * 7.85 / (2 * 0.5)
    assert status == "optimal"
    assert float(floor) == pytest.approx(floor_by_hand, abs=1e-6)
    assert float(command) >= floor_by_hand - 1e-6
    assert float(command) == plan.command[0]
    assert np.all(plan.grip >= floor_by_hand - 1e-6)  # the planned grip (actuator output) at every step
