"""The one-header text table both file forms share (measurement CSV, wire test).

Cells are read a chunk of :data:`CHUNK_ROWS` rows at a time and parsed by the
number grammar :data:`NUMBER`, stricter than ``float()`` on purpose (``"1_0"``
and ``"0x1"`` are refused); every bad cell is a :class:`RecordError` with its
file, line and column.
"""

from __future__ import annotations

import csv
import math
import os
import re
import warnings
from pathlib import Path

import numpy as np

from .types import RecordError, RecordWarning

# A number as the spec's CSV writes it: decimal, optional exponent, or the
# tokens nan / inf. Stricter than float() on purpose: "1_0" or "0x1" are refused.
_NUM = r"[ \t]*[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity)[ \t]*"
NUMBER = re.compile(_NUM, re.IGNORECASE)

CHUNK_ROWS = 65536


def parse_numbers(cells: list[str], lines: np.ndarray, column: str, file: str,
                   finite: bool) -> np.ndarray:
    """Cells of one column as float64; RecordError at the first bad cell."""
    if not all_numbers(cells):
        match = NUMBER.fullmatch
        for k, s in enumerate(cells):
            if match(s) is None:
                what = "empty cell" if not s.strip() else f"not a number: {s!r}"
                raise RecordError(what, file=file, line=int(lines[k]), column=column)
    a = np.array(cells, dtype=np.float64)
    if finite:
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            k = int(bad[0])
            what = "NaN" if math.isnan(a[k]) else "infinite value"
            raise RecordError(f"{what} ({cells[k].strip()!r})",
                              file=file, line=int(lines[k]), column=column)
    return a


def read_table(path: Path, split_rows, header_names_check, convert):
    """Read a one-header table: (names, {name: array}, line numbers).

    Rows are gathered ``CHUNK_ROWS`` at a time and handed to
    ``convert(names, {name: [cells]}, lines) -> {name: array or list}`` so that a
    huge file never holds all its cells as strings at once."""
    file = str(path)
    try:
        f = open(path, encoding="utf-8-sig", newline="")
    except OSError as exc:
        raise RecordError(f"cannot read: {exc.strerror}", file=file) from exc
    parts: list[dict] = []
    line_parts: list[np.ndarray] = []
    last_line = None
    with f:
        try:
            rows = split_rows(f)
            try:
                header, header_line = next(rows)
            except StopIteration:
                raise RecordError("empty file: no header line", file=file, line=1) from None
            names = [h.strip() for h in header]
            header_names_check(names, header_line)
            ncol = len(names)
            cells = [[] for _ in names]
            lines: list[int] = []
            blank_at = None

            def flush():
                nonlocal cells, lines
                if lines:
                    ln = np.asarray(lines, dtype=np.int64)
                    parts.append(convert(names, dict(zip(names, cells)), ln))
                    line_parts.append(ln)
                cells, lines = [[] for _ in names], []

            for row, line in rows:
                if not row or (len(row) == 1 and not row[0].strip()):
                    if blank_at is None:
                        blank_at = line
                    continue
                if blank_at is not None:
                    raise RecordError("empty line inside the data", file=file, line=blank_at)
                if len(row) != ncol:
                    hint = " (truncated line?)" if len(row) < ncol else ""
                    raise RecordError(f"{len(row)} cells, the header has {ncol}{hint}",
                                      file=file, line=line,
                                      column=names[len(row)] if len(row) < ncol else None)
                for column, c in zip(cells, row):
                    column.append(c)
                lines.append(line)
                last_line = line
                if len(lines) >= CHUNK_ROWS:
                    flush()
            flush()
        except UnicodeDecodeError as exc:
            raise RecordError(f"not a text file in UTF-8: {exc.reason} at byte {exc.start}",
                              file=file) from None
        except csv.Error as exc:
            raise RecordError(f"not readable as CSV: {exc}", file=file) from None
    if not parts:
        raise RecordError("header only: no data rows", file=file, line=2)
    with open(path, "rb") as fb:
        fb.seek(0, os.SEEK_END)
        size = fb.tell()
        fb.seek(max(size - 1, 0))
        last = fb.read(1)
    if last not in (b"\n", b"\r") and blank_at is None:
        warnings.warn(f"{file}: line {last_line} (the last) has no line end: if the file was "
                      "cut while being written, its last values may be incomplete",
                      RecordWarning, stacklevel=3)
    out = {}
    for n in names:
        chunks = [p[n] for p in parts]
        if all(isinstance(c, np.ndarray) for c in chunks):
            out[n] = np.concatenate(chunks)
        else:                                      # an extra column of raw cells
            out[n] = extra_column([x for c in chunks for x in c])
    return names, out, np.concatenate(line_parts)


def csv_rows(f):
    reader = csv.reader(f)
    for row in reader:
        yield row, reader.line_num


def all_numbers(cells: list[str]) -> bool:
    """True when every cell is a number of the CSV grammar."""
    match = NUMBER.fullmatch
    return all(match(c) is not None for c in cells)


def extra_column(cells: list[str]) -> np.ndarray:
    """An extra column: float64 when every cell is a number (NaN allowed), else strings."""
    if all_numbers(cells):
        return np.array(cells, dtype=np.float64)
    return np.array(cells, dtype=object)


def sniff_delimiter(path: Path) -> str | None:
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:
            first = f.readline()
    except OSError as exc:
        raise RecordError(f"cannot read: {exc.strerror}", file=path) from exc
    except UnicodeDecodeError as exc:
        raise RecordError(f"not a text file in UTF-8: {exc.reason}", file=path) from None
    return "," if "," in first else None
