"""Measurement record CSVs of ``shared/spec/data-format.md``: read and write.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path

import numpy as np

from ..files import atomic_file
from .table import CHUNK_ROWS, csv_rows, parse_numbers, read_table
from .types import CHANNELS, GAP_PERIODS, ON_GAP, Record, RecordError, Segment, check_required, find_gaps


def _formatted(a: np.ndarray) -> list[str]:
    """Cells of a column: floats in their shortest round-trip form (repr)."""
    a = np.asarray(a)
    if a.dtype.kind == "f":
        return list(map(repr, a.astype(np.float64).tolist()))
    return list(map(str, a.tolist()))


def write_csv(record: Record, path: str | os.PathLike) -> Path:
    """Write ``record`` as the spec's CSV: ``t``, channels, extras; shortest
    round-trip decimal form of each float. Written to a temporary file in the
    same directory and renamed (:func:`sma_core.files.atomic_file`), so ``path``
    is either the old file or the whole new one, with the mode any new file gets
    (``0o666 & ~umask``).

    Refuses a record whose segments overlap in time (several files): one CSV
    has one time axis; write each piece."""
    path = Path(path)
    t = record.t
    if t.size and np.any(np.diff(t) <= 0):
        raise RecordError("time is not increasing across the record's segments (several files "
                          "of one experiment?); write each piece (record.pieces())", file=path)
    cols = record.to_columns()
    names = list(cols)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(names)
        for a in range(0, len(record), CHUNK_ROWS):
            w.writerows(zip(*(_formatted(cols[n][a:a + CHUNK_ROWS]) for n in names)))
    return path


def _check_record_header(file: str):
    def check(names, line):
        seen = set()
        for k, n in enumerate(names):
            if not n:
                raise RecordError(f"header column {k + 1} has no name", file=file, line=line)
            if n in seen:
                raise RecordError("column name appears twice in the header", file=file,
                                  line=line, column=n)
            seen.add(n)
        if "t" not in names:
            raise RecordError("missing required column", file=file, line=line, column="t")
        check_required(set(names), file=file, line=line)
    return check


def read_csv(path: str | os.PathLike, on_gap: str = "refuse", *, rig=None) -> Record:
    """Load a measurement record CSV of ``shared/spec/data-format.md``.

    One header line, comma separated; column order free, names fixed; unknown
    columns kept as :attr:`Record.extra`. Raises :class:`RecordError` with
    file, line and column for a missing required column, an empty or
    non-numeric cell, NaN or inf in ``t`` or a channel, a row with too few or
    too many cells, time not strictly increasing, and (``on_gap="refuse"``) a
    step longer than :data:`GAP_PERIODS` median sample periods. With
    ``on_gap="split"`` the record is returned with one :class:`Segment` per
    gap-free piece, each segment's note naming the gap before it.

    A last line without a line end is read, with a :class:`RecordWarning`.
    """
    if on_gap not in ON_GAP:
        raise ValueError(f"on_gap must be one of {ON_GAP}, got {on_gap!r}")
    path = Path(path)
    file = str(path)

    def convert(names, cells, lines):
        return {n: (parse_numbers(c, lines, n, file, finite=True) if n == "t" or n in CHANNELS
                    else c) for n, c in cells.items()}

    names, cols, lines = read_table(path, csv_rows, _check_record_header(file), convert)
    t = cols["t"]
    d = np.diff(t)
    bad = np.flatnonzero(~(d > 0))
    if bad.size:
        k = int(bad[0]) + 1
        how = "repeats" if d[k - 1] == 0 else "goes backwards from"
        raise RecordError(f"time {how} the previous line's: t = {float(t[k])!r} s after "
                          f"{float(t[k - 1])!r} s (line {lines[k - 1]})", file=file,
                          line=int(lines[k]), column="t")
    segments = _split_at_gaps(t, lines, file, on_gap)
    return Record.from_columns(cols, segments=segments, sources=[file], rig=rig,
                               meta={"format": "csv"})


def _split_at_gaps(t, lines, source, on_gap) -> list[Segment]:
    gaps = find_gaps(t)
    period = float(np.median(np.diff(t))) if t.size > 1 else math.nan
    if gaps.size and on_gap == "refuse":
        k = int(gaps[0])
        raise RecordError(
            f"gap of {t[k] - t[k - 1]:.6g} s before this sample (longer than {GAP_PERIODS:g} "
            f"sample periods of {period:.6g} s); {gaps.size} gap(s) in all; load with "
            "on_gap='split' to use the pieces as segments", file=source,
            line=int(lines[k]) if lines is not None else None,
            index=None if lines is not None else k, column="t")
    bounds = [0, *map(int, gaps), t.size]
    segs = []
    for a, b in zip(bounds, bounds[1:]):
        note = "" if a == 0 else (f"after a gap of {t[a] - t[a - 1]:.6g} s")
        segs.append(Segment(a, b, source, float(t[a]), float(t[b - 1]),
                            int(lines[a]) if lines is not None else None, note))
    return segs
