"""One entry for the CLI and the nodes: which kind a path is, and loading it.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable
from pathlib import Path

from ..bag import read_bag
from ..rig import load_rig
from .csv_io import read_csv
from .table import sniff_delimiter
from .types import Record, RecordError, concat
from .wire import WIRE_COLUMNS, WireExperiment, read_wire_test


def _looks_like_bag(path: Path) -> bool:
    return path.is_dir() and ((path / "metadata.yaml").exists()
                              or any(path.glob("*.mcap")) or any(path.glob("*.db3")))


def _header_names(path: Path) -> list[str]:
    delim = sniff_delimiter(path)
    with open(path, encoding="utf-8-sig", newline="") as f:
        first = f.readline()
    if delim == ",":
        return [h.strip() for h in next(csv.reader([first]), [])]
    return first.split()


def record_kind(path: str | os.PathLike) -> str:
    """``"bag"``, ``"record"`` (measurement CSV) or ``"wire"`` for one path."""
    path = Path(path)
    if not path.exists():
        raise RecordError("no such file or directory", file=path)
    if path.is_dir():
        if _looks_like_bag(path):
            return "bag"
        raise RecordError("a directory that is not a rosbag2 bag (no metadata.yaml, .mcap or "
                          ".db3 in it)", file=path)
    if path.suffix in (".mcap", ".db3"):
        return "bag"
    names = set(_header_names(path))
    if "t" in names and "theta" in names:
        return "record"
    if all(names & set(opts) for opts in WIRE_COLUMNS.values()):
        return "wire"
    raise RecordError(
        f"header {sorted(names)} is neither a measurement record (t, theta, u or i_a/i_b, ...) "
        "nor a wire test (T/Temperature, strain/Strain, stress/Stress)", file=path, line=1)


def load_record(paths: str | os.PathLike | Iterable[str | os.PathLike], *, on_gap: str = "refuse",
                rig=None) -> Record | WireExperiment:
    """Load the RECORD arguments of the CLI: one file, a bag directory, or several
    files (or bags) forming one experiment.

    Measurement CSVs and bags give a :class:`Record` (several: joined with
    :func:`concat`, one segment per piece); wire test files give a
    :class:`WireExperiment`. Mixing the two kinds is an error. ``rig`` (a Rig
    or a path to a rig YAML) is attached to the record."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("no record given")
    if rig is not None and not hasattr(rig, "current"):
        rig = load_rig(rig)
    kinds = [record_kind(p) for p in paths]
    if "wire" in kinds:
        if set(kinds) != {"wire"}:
            mixed = next(p for p, k in zip(paths, kinds) if k != "wire")
            raise RecordError("a wire test cannot be in one experiment with a measurement record",
                              file=mixed)
        return read_wire_test(*paths)
    records = []
    for p, k in zip(paths, kinds):
        if k == "bag":
            records.append(read_bag(p, on_gap=on_gap, rig=rig))
        else:
            records.append(read_csv(p, on_gap=on_gap, rig=rig))
    return records[0] if len(records) == 1 else concat(records, rig=rig)
