"""What the commands share: argument types, ``--json``, and the closing lines a person reads.

Every command ends with a short summary on stdout (the outcome and its reason, or a table of outcomes, and
the files written); with ``--json`` it prints the full record instead, exactly one JSON object on stdout.
Notices while a command runs (a live view's address, progress) go to stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from collections.abc import Iterable
from pathlib import Path


def int_list(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None


def masses(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected masses in kg, e.g. 0.8 or 0.8,1.4, got {text!r}"
        ) from None


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a number of seconds >= 0, got {text!r}")
    return value


def add_json_option(parser: argparse.ArgumentParser, what: str) -> None:
    """``--json``: print ``what`` as one JSON object on stdout instead of the summary."""
    parser.add_argument(
        "--json",
        action="store_true",
        help=f"print {what} as one JSON object on stdout (for scripts) instead of the summary",
    )


def print_json(record: dict) -> None:
    """The one JSON object of ``--json`` (indented by two)."""
    print(json.dumps(record, indent=2, default=str))


def wrote_line(paths: Iterable[str | Path]) -> str:
    """``wrote DIR/: a, b, c`` when the paths share a folder, else ``wrote a, b, c`` (full paths)."""
    paths = [Path(p) for p in paths]
    if not paths:
        return "wrote nothing"
    folders = {p.parent for p in paths}
    if len(folders) == 1:
        folder = next(iter(folders))
        names = [p.name + ("/" if p.is_dir() else "") for p in paths]
        return f"wrote {folder}{os.sep}: {', '.join(names)}"
    return "wrote " + ", ".join(str(p) for p in paths)


def percent(x: float) -> str:
    """A share as a percentage with one decimal: 0.0312 -> ``3.1 %``."""
    return f"{100 * x:.1f} %"


def interval(lo: float, hi: float) -> str:
    """A 95 % interval of a share: ``[0.0 %, 3.7 %]``."""
    return f"[{percent(lo)}, {percent(hi)}]"


def text_table(
    rows: list[list], header: list[str], *, right: tuple[int, ...] = (), indent: str = "  "
) -> list[str]:
    """Lines of a plain-text table, two spaces between columns: the columns ``right`` (indices) right-aligned
    (counts), the others left-aligned."""
    cells = [[str(c) for c in header], *[[str(c) for c in row] for row in rows]]
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]
    lines = []
    for row in cells:
        parts = [
            c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths, strict=True))
        ]
        lines.append(indent + "  ".join(parts).rstrip())
    return lines
