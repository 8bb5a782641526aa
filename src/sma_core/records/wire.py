"""Wire material tests: isobaric or isothermal cycles of one wire, one file each.

Columns ``T``/``Temperature`` (degC), ``strain``/``Strain`` (-), ``stress``/``Stress``
(MPa), comma- or whitespace-separated, one header line (``shared/spec/data-format.md``).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from .table import csv_rows, parse_numbers, read_table, sniff_delimiter
from .types import RecordError, readonly

#: Accepted header names of a wire test, per quantity.
WIRE_COLUMNS: dict[str, tuple[str, ...]] = {
    "T": ("T", "Temperature"), "strain": ("strain", "Strain"), "stress": ("stress", "Stress"),
}


@dataclasses.dataclass(frozen=True)
class WireTest:
    """One material test of a single wire (one file).

    ``T`` temperature, degC; ``strain`` (-, 0 = austenite length); ``stress``,
    MPa (as the files give it; multiply by 1e6 for Pa). ``kind`` is
    ``"isobaric"`` when stress is held (5-95 % percentile spread under 25 % of
    its median or 10 MPa) while temperature is cycled (spread over 5 degC),
    ``"isothermal"`` the other way round, else ``"mixed"``. Rows are in file order (a
    cycle is not monotonic)."""

    T: np.ndarray
    strain: np.ndarray
    stress: np.ndarray
    source: str
    extra: dict = dataclasses.field(default_factory=dict)
    first_line: int = 2
    #: quantity (``T``, ``strain``, ``stress``) -> the header name the file used
    columns: dict = dataclasses.field(default_factory=dict)

    def __len__(self) -> int:
        return self.T.size

    @property
    def nominal_stress(self) -> float:
        """Median stress, MPa."""
        return float(np.median(self.stress))

    @property
    def nominal_temperature(self) -> float:
        """Median temperature, degC."""
        return float(np.median(self.T))

    @property
    def kind(self) -> str:
        s_lo, s_hi = np.percentile(self.stress, [5.0, 95.0])
        t_lo, t_hi = np.percentile(self.T, [5.0, 95.0])
        held_stress = s_hi - s_lo < max(0.25 * abs(self.nominal_stress), 10.0)
        held_T = t_hi - t_lo < 5.0
        if held_stress and not held_T:
            return "isobaric"
        if held_T and not held_stress:
            return "isothermal"
        return "mixed"


@dataclasses.dataclass(frozen=True)
class WireExperiment:
    """Several wire tests forming one experiment (e.g. one file per stress level)."""

    tests: tuple[WireTest, ...]

    def __len__(self) -> int:
        return len(self.tests)

    def __iter__(self):
        return iter(self.tests)

    def __getitem__(self, k) -> WireTest:
        return self.tests[k]

    @property
    def sources(self) -> tuple[str, ...]:
        return tuple(w.source for w in self.tests)

    def stress_levels(self) -> np.ndarray:
        """Nominal stress of each test, MPa."""
        return np.array([w.nominal_stress for w in self.tests])

    def describe(self) -> str:
        return "\n".join(f"{w.source}: {w.kind}, {len(w)} rows, "
                         f"stress ~{w.nominal_stress:.4g} MPa, "
                         f"T in [{w.T.min():.4g}, {w.T.max():.4g}] degC" for w in self.tests)


def _wire_rows_factory(delimiter: str | None):
    def rows(f):
        if delimiter == ",":
            yield from csv_rows(f)
            return
        for k, line in enumerate(f, start=1):
            yield line.split(), k
    return rows


def _wire_header_check(file):
    def check(names, line):
        for k, n in enumerate(names):
            if not n:
                raise RecordError(f"header column {k + 1} has no name", file=file, line=line)
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise RecordError("column name appears twice in the header", file=file, line=line,
                              column=dup)
        for q, options in WIRE_COLUMNS.items():
            found = [n for n in names if n in options]
            if not found:
                raise RecordError(f"missing required column (one of {', '.join(options)})",
                                  file=file, line=line, column=options[-1])
            if len(found) > 1:
                raise RecordError(f"two columns for {q}: {found}", file=file, line=line,
                                  column=found[1])
    return check


def read_wire_test_file(path: str | os.PathLike) -> WireTest:
    """Load one wire test file (``T``/``Temperature``, ``strain``/``Strain``,
    ``stress``/``Stress``; comma- or whitespace-separated, one header line).
    Bad cells raise :class:`RecordError` with file, line and column."""
    path = Path(path)
    file = str(path)
    delim = sniff_delimiter(path)

    def wanted_of(names):       # header column -> quantity (the header check ran first)
        return {next(n for n in names if n in options): q for q, options in WIRE_COLUMNS.items()}

    def convert(names, cells, lines):
        wanted = wanted_of(names)
        return {n: (parse_numbers(c, lines, n, file, finite=True) if n in wanted else c)
                for n, c in cells.items()}

    names, cols, lines = read_table(path, _wire_rows_factory(delim), _wire_header_check(file),
                                     convert)
    wanted = wanted_of(names)
    out = {q: readonly(cols[n]) for n, q in wanted.items()}
    extra = {n: readonly(a) for n, a in cols.items() if n not in wanted}
    return WireTest(out["T"], out["strain"], out["stress"], file, extra, int(lines[0]),
                    {q: n for n, q in wanted.items()})


def read_wire_test(*paths: str | os.PathLike) -> WireExperiment:
    """Load one or several wire test files as one :class:`WireExperiment`."""
    flat = [p for item in paths for p in ([item] if isinstance(item, (str, os.PathLike)) else item)]
    if not flat:
        raise ValueError("read_wire_test needs at least one file")
    return WireExperiment(tuple(read_wire_test_file(p) for p in flat))
