"""The measurement record's public names, in one place.

Every source of measurements (a bag of the suite's recorder, a stock
``ros2 bag record``, the spec's CSV written by any program) loads into a
:class:`Record`; wire material tests load into a :class:`WireExperiment`.
The implementation is :mod:`sma_core.records`, one module per job: the
record type (:mod:`~sma_core.records.types`), the shared text table
(:mod:`~sma_core.records.table`), the CSV (:mod:`~sma_core.records.csv_io`),
wire tests (:mod:`~sma_core.records.wire`) and the loader dispatch
(:mod:`~sma_core.records.loading`). Bad input raises :class:`RecordError`
with ``file``, ``line`` and ``column``.
"""

from __future__ import annotations

from .records.csv_io import read_csv, write_csv
from .records.loading import load_record, record_kind
from .records.types import (
    CHANNELS,
    GAP_PERIODS,
    ON_GAP,
    UNITS,
    Record,
    RecordError,
    RecordWarning,
    Segment,
    concat,
    find_gaps,
)
from .records.wire import WIRE_COLUMNS, WireExperiment, WireTest, read_wire_test, read_wire_test_file

__all__ = ["CHANNELS", "GAP_PERIODS", "ON_GAP", "UNITS", "WIRE_COLUMNS", "Record", "RecordError",
           "RecordWarning", "Segment", "WireExperiment", "WireTest", "concat", "find_gaps",
           "load_record", "read_csv", "read_wire_test", "read_wire_test_file", "record_kind",
           "write_csv"]
