"""The long-form CSV: one row per sample, for labs whose rig is not the Handovers@RPL baton.

Columns (header required, any order, extra columns ignored)::

    pair,handover,t,fx,fy,fz,tx,ty,tz,grip_giver,grip_taker

``pair`` is an integer, ``handover`` any label without commas (rows of one (pair, handover) form one
handover), ``t`` the time [s] at any uniform rate (resampled to 120 Hz), the wrench [N, N·m] in the
interaction frame I of handover.py (not tared) and the two grip forces [N].
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from gripmpc.data.crossing import SkipHandover, make_handover
from gripmpc.data.handover import WRENCH_NAMES, DataError, Handover
from gripmpc.data.tables import column_indices, parse_cell, split_header

log = logging.getLogger(__name__)

CSV_COLUMNS = ("pair", "handover", "t", *WRENCH_NAMES, "grip_giver", "grip_taker")
"""Header of the long-form CSV."""

_NUMERIC = ("t", *WRENCH_NAMES, "grip_giver", "grip_taker")
_UNIFORM_TOLERANCE = 0.01  # relative deviation of one time step from the median step [-]

BAD_FILE = "unreadable file"


def _group_array(name: str, header: list[str], rows: list[tuple[int, list[str]]]) -> np.ndarray:
    """(N, 10) floats of the numeric columns of one handover's rows; DataError naming line and column."""
    idx = column_indices(name, header, _NUMERIC)
    try:
        table = np.array([[cells[i] for i in idx] for _, cells in rows], dtype=float)
        if np.isfinite(table).all():
            return table
    except ValueError:
        pass
    out = np.empty((len(rows), len(idx)))
    for r, (line_no, cells) in enumerate(rows):
        for c, (i, col) in enumerate(zip(idx, _NUMERIC, strict=True)):
            out[r, c] = parse_cell(name, line_no, col, cells[i])
    return out


def _check_time(name: str, t: np.ndarray, lines: list[int]) -> float:
    """Sample rate [Hz] of a strictly increasing, uniform time column; DataError naming the line otherwise."""
    if len(t) < 2:
        raise DataError(f"{name}: line {lines[0]}: a handover needs at least 2 rows, got {len(t)}")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if len(bad):
        i = bad[0] + 1
        what = "goes backwards" if dt[bad[0]] < 0 else "does not increase"
        raise DataError(
            f"{name}: line {lines[i]}, column 't': time {what} (t = {t[i]:g} s after {t[i - 1]:g} s)"
        )
    step = float(np.median(dt))
    off = np.flatnonzero(np.abs(dt - step) > _UNIFORM_TOLERANCE * step)
    if len(off):
        i = off[0] + 1
        raise DataError(
            f"{name}: line {lines[i]}, column 't': non-uniform sampling (step {dt[off[0]]:g} s, "
            f"expected {step:g} s ± {_UNIFORM_TOLERANCE:.0%})"
        )
    return (len(t) - 1) / float(t[-1] - t[0])  # the mean step: more digits than any single one


def _read_csv(path: Path, strict: bool, on_skip: Callable[[str, str, str], None]) -> list[Handover]:
    name = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise DataError(f"{name}: cannot read: {e}") from e
    header, lines = split_header(name, text)
    column_indices(name, header, CSV_COLUMNS)  # missing columns are fatal: nothing can be read
    width = len(header)
    i_pair, i_handover = header.index("pair"), header.index("handover")
    groups: dict[tuple[str, str], list[tuple[int, list[str]]]] = {}
    broken: dict[tuple[str, str], str] = {}
    for line_no, line in lines:
        cells = [c.strip() for c in line.split(",")]
        key = (
            (cells[i_pair], cells[i_handover])
            if len(cells) > max(i_pair, i_handover)
            else ("?", f"line {line_no}")
        )
        if len(cells) != width and key not in broken:
            broken[key] = (
                f"{name}: line {line_no}: expected {width} cells ({','.join(header)}), got {len(cells)}"
            )
        groups.setdefault(key, []).append((line_no, cells))
    out = []
    for key, rows in groups.items():
        source = f"{name}:pair={key[0]},handover={key[1]}"
        try:
            if key in broken:
                raise DataError(broken[key])
            try:
                pair = int(key[0])
            except ValueError:
                raise DataError(
                    f"{name}: line {rows[0][0]}, column 'pair': {key[0]!r} is not an integer"
                ) from None
            table = _group_array(name, header, rows)
            rate_hz = _check_time(name, table[:, 0], [ln for ln, _ in rows])
            h = make_handover(
                table[:, 1:7], table[:, 7], table[:, 8], rate_hz=rate_hz, pair=pair, source=source
            )
        except DataError as e:
            if strict:
                raise
            on_skip(source, BAD_FILE, str(e))
            continue
        except SkipHandover as e:
            if strict:
                raise DataError(f"{source}: {e}") from None
            on_skip(source, e.reason, e.detail)
            continue
        out.append(h)
    return out


def read_csv(
    path: str | Path, *, strict: bool = False, skipped: list[tuple[str, str]] | None = None
) -> list[Handover]:
    """Read a long-form CSV (:data:`CSV_COLUMNS`); each handover centred on its crossing, at 120 Hz.

    Args:
        path: the CSV file.
        strict: raise on the first unusable handover instead of skipping it.
        skipped: if given, (source, reason) of every skipped handover is appended to it.

    Returns:
        The usable handovers, in order of first appearance.

    Raises:
        DataError: file unreadable or empty, a missing column; with ``strict``, the first bad or unusable
            handover (non-numeric cell, NaN/inf, time going backwards or non-uniform, no valid crossing,
            too short), naming file, line and column.
    """

    def on_skip(source: str, reason: str, detail: str) -> None:
        log.warning("skipped %s: %s%s", source, reason, f": {detail}" if detail else "")
        if skipped is not None:
            skipped.append((source, f"{reason}: {detail}" if detail else reason))

    return _read_csv(Path(path), strict, on_skip)


def write_csv(path: str | Path, handovers: Iterable[Handover]) -> int:
    """Write handovers as one long-form CSV (t relative to each handover's crossing).

    Args:
        path: output file (parent folders are created).
        handovers: the records; their ``handover`` label is their position in this sequence.

    Returns:
        Number of rows written (without the header).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    parts = [",".join(CSV_COLUMNS) + "\n"]
    rows = 0
    for i, h in enumerate(handovers):
        table = np.column_stack([h.t, h.wrench, h.grip_giver, h.grip_taker])
        row = f"{int(h.pair)},{i}," + ",".join(["%.9g"] * table.shape[1]) + "\n"
        parts.append((row * len(table)) % tuple(table.ravel()))
        rows += len(table)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(parts))
    tmp.replace(path)
    return rows
