"""Measurement records and wire tests, one module per job.

* :mod:`.types`: the in-memory :class:`~.types.Record`, its :class:`~.types.Segment`
  pieces, :class:`~.types.RecordError` / :class:`~.types.RecordWarning`, the
  spec's channel names and units, :func:`~.types.concat`, the gap rule.
* :mod:`.table`: the one-header text table both file forms share (number grammar,
  chunked reading, errors with file, line and column).
* :mod:`.csv_io`: the spec's measurement CSV, read and written.
* :mod:`.wire`: wire material tests (:class:`~.wire.WireTest`, :class:`~.wire.WireExperiment`).
* :mod:`.loading`: which kind a path is and :func:`~.loading.load_record`, the one
  entry the CLI and the nodes call (CSV, bag directory, wire tests).

Import the public names from :mod:`sma_core.record`; the bag reader
(:mod:`sma_core.bag`) uses :mod:`.types` only, so that :mod:`.loading` can
import it without a circle.
"""
