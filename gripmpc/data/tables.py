"""Reading small numeric CSV tables with errors that name the file, line and column.

Used by the Handovers@RPL reader (``Fx,Fy,Fz,Tx,Ty,Tz`` files) and the long-form CSV reader. A fast path
converts the whole table at once; only when it fails is the table re-read cell by cell to say exactly where.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from gripmpc.data.handover import DataError


def split_header(name: str, text: str) -> tuple[list[str], list[tuple[int, str]]]:
    """Header cells and the non-blank data lines of a CSV text.

    Args:
        name: file name for messages.
        text: the file's text.

    Returns:
        (header cells, stripped and lower-cased; [(line number as an editor counts it, line), ...]).

    Raises:
        DataError: if the file is empty or has a header but no data rows.
    """
    lines = text.lstrip("\ufeff").splitlines()
    first = next((i for i, line in enumerate(lines) if line.strip()), None)
    if first is None:
        raise DataError(f"{name}: empty file (no header, no rows)")
    header = [c.strip().lower() for c in lines[first].split(",")]
    rows = [(i + 1, line) for i, line in enumerate(lines[first + 1 :], start=first + 1) if line.strip()]
    if not rows:
        raise DataError(f"{name}: line {first + 1}: header only, no data rows")
    return header, rows


def column_indices(name: str, header: list[str], required: Sequence[str], header_line: int = 1) -> list[int]:
    """Positions of ``required`` columns (case-insensitive) in ``header``.

    Raises:
        DataError: naming the first missing column and the header found.
    """
    out = []
    for col in required:
        if col.lower() not in header:
            raise DataError(
                f"{name}: line {header_line}: missing column {col!r} (header is {','.join(header)!r})"
            )
        out.append(header.index(col.lower()))
    return out


def parse_cell(name: str, line: int, column: str, text: str) -> float:
    """One finite float, or a DataError naming file, line and column."""
    try:
        value = float(text)
    except ValueError:
        raise DataError(f"{name}: line {line}, column {column!r}: {text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise DataError(f"{name}: line {line}, column {column!r}: {value} is not finite")
    return value


def numeric_rows(
    name: str, header: list[str], rows: list[tuple[int, str]], columns: Sequence[str]
) -> np.ndarray:
    """Convert data lines to a (N, len(columns)) float array of the named columns.

    Args:
        name: file name for messages.
        header: header cells (lower-case) from :func:`split_header`.
        rows: (line number, text) pairs.
        columns: the columns to return, in this order.

    Raises:
        DataError: wrong number of cells, a non-numeric cell, NaN or inf — naming file, line and column.
    """
    idx = column_indices(name, header, columns)
    width = len(header)
    all_numeric = len(idx) == width and idx == list(range(width))
    if all_numeric:
        cells = ",".join(line for _, line in rows).split(",")
        if len(cells) == width * len(rows):
            try:
                table = np.array(cells, dtype=float).reshape(len(rows), width)
            except ValueError:
                table = None
            if table is not None and np.isfinite(table).all():
                return table
    # Slow path: cell by cell, so the error names the exact place.
    out = np.empty((len(rows), len(idx)))
    for r, (line_no, line) in enumerate(rows):
        cells = line.split(",")
        if len(cells) != width:
            raise DataError(
                f"{name}: line {line_no}: expected {width} cells ({','.join(header)}), got {len(cells)}"
            )
        for c, (i, col) in enumerate(zip(idx, columns, strict=True)):
            out[r, c] = parse_cell(name, line_no, col, cells[i])
    return out


def read_table(name: str, text: str, columns: Sequence[str]) -> np.ndarray:
    """(N, len(columns)) float array of the named columns of a CSV text; see :func:`numeric_rows`."""
    header, rows = split_header(name, text)
    return numeric_rows(name, header, rows, columns)


def format_table(header: Sequence[str], table: np.ndarray, fmt: str = "%.9g") -> str:
    """CSV text of a 2-D float array under ``header`` (fast: one %-format over all cells)."""
    table = np.asarray(table, dtype=float)
    row = ",".join([fmt] * table.shape[1]) + "\n"
    return ",".join(header) + "\n" + (row * len(table)) % tuple(table.ravel().tolist())
