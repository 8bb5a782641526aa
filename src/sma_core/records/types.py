"""The measurement record type: the one in-memory form every source becomes.

A bag of the suite's recorder, a stock ``ros2 bag record`` of the same topics,
the suite's CSV and any CSV another program writes to
``shared/spec/data-format.md`` all load into a :class:`Record`; every analysis
(fit, compare, where it fails, diagnosis) takes one. Wire material tests
(isobaric / isothermal cycles of one wire) load into :class:`WireTest`, several
files into one :class:`WireExperiment` (:mod:`sma_core.records.wire`).

A :class:`Record` holds

* ``t``: time, s (float64). Strictly increasing inside each segment.
* channels by the spec's names (:data:`CHANNELS`): ``u`` (-), ``i_a``, ``i_b``
  (A), ``theta`` (rad), ``torque`` (N*m), ``T_a``, ``T_b`` (degC). A channel the
  source does not have is absent, never NaN-filled. Channels are finite.
* ``extra``: any other column, kept as it came (numeric columns as float64, NaN
  allowed there; others as strings) and ignored by the analyses.
* ``segments``: the contiguous pieces (:class:`Segment`) the record is made of.
  A piece has no gap longer than :data:`GAP_PERIODS` sample periods and its
  time strictly increases. One file without gaps is one segment; a file split
  at its gaps (``on_gap="split"``) or several files of one experiment are
  several. Times of different segments may overlap (files that each start at
  t = 0), so an analysis that integrates in time must run per segment
  (:meth:`Record.pieces`) from each segment's own initial state.
* ``sources`` (files or bag directories), ``rig`` (a :class:`sma_core.rig.Rig`
  or None) and ``role`` (None, ``"fit"`` or ``"held-out"``) with
  :meth:`Record.describe` stating which data it is.

Bad input raises :class:`RecordError` (a ValueError) with ``file``, ``line`` and
``column`` attributes; nothing is silently dropped or repaired.
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings
from collections.abc import Mapping, Sequence

import numpy as np

#: The spec's channel names, in the order the writer puts them after ``t``.
CHANNELS: tuple[str, ...] = ("u", "i_a", "i_b", "theta", "torque", "T_a", "T_b")

#: Unit of ``t`` and of each channel.
UNITS: dict[str, str] = {
    "t": "s", "u": "-", "i_a": "A", "i_b": "A", "theta": "rad",
    "torque": "N*m", "T_a": "degC", "T_b": "degC",
}

#: A step in time longer than this many sample periods is a gap.
GAP_PERIODS: float = 10.0

#: ``on_gap`` choices of the loaders.
ON_GAP = ("refuse", "split")


class RecordError(ValueError):
    """A record is wrong. ``file``, ``line`` (1-based, the header is line 1) and
    ``column`` (name) locate it when known; ``index`` is the sample or message
    number (0-based) for sources without lines, such as bags."""

    def __init__(self, reason: str, *, file: str | os.PathLike | None = None,
                 line: int | None = None, column: str | None = None,
                 index: int | None = None):
        self.reason = reason
        self.file = None if file is None else str(file)
        self.line = line
        self.column = column
        self.index = index
        where = []
        if self.file is not None:
            where.append(self.file)
        if line is not None:
            where.append(f"line {line}")
        if index is not None:
            where.append(f"sample {index}")
        if column is not None:
            where.append(f"column {column!r}")
        super().__init__(f"{', '.join(where)}: {reason}" if where else reason)


class RecordWarning(UserWarning):
    """Something in a record a person should look at that is not an error."""


@dataclasses.dataclass(frozen=True)
class Segment:
    """One contiguous piece of a record: samples ``start:stop`` of its arrays.

    ``source`` is the file or bag it came from, ``t0``/``t1`` its first and last
    time (s), ``first_line`` the file line of its first sample (None for bags),
    ``note`` why it starts where it does (e.g. the gap it was split at)."""

    start: int
    stop: int
    source: str
    t0: float
    t1: float
    first_line: int | None = None
    note: str = ""

    def __len__(self) -> int:
        return self.stop - self.start

    @property
    def duration(self) -> float:
        """t1 - t0, s."""
        return self.t1 - self.t0

    def describe(self) -> str:
        """One line: source and time span."""
        text = f"{self.source} t in [{self.t0:.6g}, {self.t1:.6g}] s ({len(self)} samples)"
        return f"{text}; {self.note}" if self.note else text


def readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


class Record:
    """Time, channels, extra columns and metadata of one experiment.

    Parameters
    ----------
    t : array, s
    channels : mapping of spec channel name -> array (same length as ``t``).
        Required: ``theta`` and either ``u`` or both ``i_a`` and ``i_b``.
    extra : mapping of other column name -> array, kept and ignored.
    segments : the contiguous pieces; default: one segment of all samples.
    sources : files or directories the record came from.
    rig : :class:`sma_core.rig.Rig` of the bench, when known.
    role : None, "fit" or "held-out".
    meta : free metadata (e.g. lost samples of a bag, command stream).

    Raises :class:`RecordError` for an unknown channel name, a missing required
    channel, arrays of different lengths, non-finite channel values or time not
    strictly increasing inside a segment.
    """

    def __init__(self, t, channels: Mapping[str, Sequence[float]], extra: Mapping | None = None, *,
                 segments: Sequence[Segment] | None = None, sources: Sequence[str] = (),
                 rig=None, role: str | None = None, meta: Mapping | None = None):
        t = np.asarray(t, dtype=np.float64)
        if t.ndim != 1:
            raise RecordError("t must be one-dimensional", column="t")
        n = t.size
        source = sources[0] if sources else None
        chans: dict[str, np.ndarray] = {}
        for name in CHANNELS:
            if name not in channels:
                continue
            a = np.asarray(channels[name], dtype=np.float64)
            if a.shape != (n,):
                raise RecordError(f"has {a.size} values, t has {n}", file=source, column=name)
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise RecordError(f"non-finite value {float(a[bad[0]])!r}", file=source,
                                  column=name, index=int(bad[0]))
            chans[name] = readonly(a)
        unknown = sorted(set(channels) - set(CHANNELS))
        if unknown:
            raise RecordError(f"unknown channel(s) {unknown}; channels are {list(CHANNELS)} "
                              "(pass other columns as extra)", file=source)
        check_required(set(chans), file=source)
        if not np.all(np.isfinite(t)):
            k = int(np.flatnonzero(~np.isfinite(t))[0])
            raise RecordError(f"non-finite time {float(t[k])!r}", file=source, column="t", index=k)
        ext: dict[str, np.ndarray] = {}
        for name, values in (extra or {}).items():
            if name in CHANNELS or name == "t":
                raise RecordError("is a channel, not an extra column", file=source, column=name)
            a = np.asarray(values)
            if a.shape != (n,):
                raise RecordError(f"has {a.size} values, t has {n}", file=source, column=name)
            ext[str(name)] = readonly(a)
        if segments is None:
            segments = (Segment(0, n, source or "<arrays>", float(t[0]) if n else math.nan,
                                float(t[-1]) if n else math.nan),)
        segments = tuple(segments)
        pos = 0
        for seg in segments:
            if seg.start != pos or seg.stop <= seg.start:
                raise RecordError(f"segments must tile the samples in order; got {segments}",
                                  file=source)
            d = np.diff(t[seg.start:seg.stop])
            if d.size and not np.all(d > 0):
                k = seg.start + int(np.flatnonzero(~(d > 0))[0]) + 1
                raise RecordError(f"time not strictly increasing: t = {float(t[k])!r} s after "
                                  f"{float(t[k - 1])!r} s", file=seg.source, column="t", index=k)
            pos = seg.stop
        if pos != n:
            raise RecordError(f"segments cover {pos} of {n} samples", file=source)
        if role not in (None, "fit", "held-out"):
            raise ValueError(f"role must be None, 'fit' or 'held-out', got {role!r}")
        self._t = readonly(t)
        self._channels = chans
        self._extra = ext
        self.segments: tuple[Segment, ...] = segments
        self.sources: tuple[str, ...] = tuple(str(s) for s in sources) or tuple(
            dict.fromkeys(s.source for s in segments))
        self.rig = rig
        self.role = role
        self.meta: dict = dict(meta or {})

    # --- access ---------------------------------------------------------------
    @property
    def t(self) -> np.ndarray:
        """Time, s (read-only)."""
        return self._t

    @property
    def channels(self) -> dict[str, np.ndarray]:
        """Spec channels present, name -> read-only array, in :data:`CHANNELS` order."""
        return dict(self._channels)

    @property
    def extra(self) -> dict[str, np.ndarray]:
        """Extra columns, name -> read-only array."""
        return dict(self._extra)

    @property
    def channel_names(self) -> tuple[str, ...]:
        return tuple(self._channels)

    def has(self, name: str) -> bool:
        """True when spec channel (or extra column) ``name`` is present."""
        return name in self._channels or name in self._extra or name == "t"

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self._t
        if name in self._channels:
            return self._channels[name]
        if name in self._extra:
            return self._extra[name]
        raise KeyError(f"{name!r} is not in this record; it has t, {', '.join(self._channels)}"
                       + (f" and extra {', '.join(self._extra)}" if self._extra else ""))

    def __contains__(self, name: str) -> bool:
        return self.has(name)

    def __len__(self) -> int:
        return self._t.size

    def __repr__(self) -> str:
        return (f"Record({len(self)} samples, {len(self.segments)} segment(s), "
                f"channels={list(self._channels)}, extra={list(self._extra)}, "
                f"sources={list(self.sources)}, role={self.role!r})")

    @property
    def duration(self) -> float:
        """Sum of the segments' durations, s."""
        return float(sum(s.duration for s in self.segments))

    @property
    def sample_period(self) -> float:
        """Median time step inside the segments, s (NaN with no step)."""
        steps = [np.diff(self._t[s.start:s.stop]) for s in self.segments]
        steps = np.concatenate(steps) if steps else np.empty(0)
        return float(np.median(steps)) if steps.size else math.nan

    @property
    def is_contiguous(self) -> bool:
        return len(self.segments) == 1

    def inputs(self, prefer: str = "currents") -> dict:
        """The drive input as keyword arguments of :func:`sma_core.simulate.simulate`.

        ``{"currents": (i_a, i_b)}`` when both currents are recorded and
        ``prefer == "currents"`` (they are what heats the wires, after the
        driver's clipping and safety cut), else ``{"u": u}``."""
        if prefer not in ("currents", "u"):
            raise ValueError(f"prefer must be 'currents' or 'u', got {prefer!r}")
        has_i = "i_a" in self._channels and "i_b" in self._channels
        if has_i and (prefer == "currents" or "u" not in self._channels):
            return {"currents": (self._channels["i_a"], self._channels["i_b"])}
        return {"u": self._channels["u"]}

    def initial(self) -> dict[str, float]:
        """First value of every channel (and t), e.g. theta0 and T0 of a simulation."""
        out = {"t": float(self._t[0])}
        out.update({k: float(v[0]) for k, v in self._channels.items()})
        return out

    def describe(self) -> str:
        """Which data this is: role and every segment, one line each."""
        head = {None: "record", "fit": "fit segment", "held-out": "held-out segment"}[self.role]
        lines = [f"{head}: {len(self)} samples, {self.duration:.6g} s, "
                 f"sample period {self.sample_period:.6g} s"]
        lines += ["  " + s.describe() for s in self.segments]
        return "\n".join(lines)

    # --- selection ------------------------------------------------------------
    def _take(self, index: np.ndarray, segments: Sequence[Segment], role=None) -> Record:
        return Record(self._t[index], {k: v[index] for k, v in self._channels.items()},
                      {k: v[index] for k, v in self._extra.items()}, segments=segments,
                      sources=self.sources, rig=self.rig, role=role if role else self.role,
                      meta=self.meta)

    def _select(self, ranges: Sequence[tuple[Segment, int, int, str]], role=None) -> Record:
        """Keep samples ``a:b`` of each listed segment (absolute indices)."""
        index, segs, pos = [], [], 0
        for seg, a, b, note in ranges:
            if b <= a:
                continue
            index.append(np.arange(a, b))
            first_line = None if seg.first_line is None else seg.first_line + (a - seg.start)
            segs.append(Segment(pos, pos + b - a, seg.source, float(self._t[a]),
                                float(self._t[b - 1]), first_line, note or seg.note))
            pos += b - a
        if not segs:
            raise RecordError("selection holds no sample",
                              file=self.sources[0] if self.sources else None)
        return self._take(np.concatenate(index), segs, role)

    def piece(self, k: int) -> Record:
        """Segment ``k`` as a contiguous record."""
        seg = self.segments[k]
        return self._select([(seg, seg.start, seg.stop, "")])

    def pieces(self) -> list[Record]:
        """Every segment as its own contiguous record."""
        return [self.piece(k) for k in range(len(self.segments))]

    def segment(self, t0: float, t1: float, piece: int | None = None) -> Record:
        """Samples with ``t0 <= t < t1`` (s), in every segment or in segment ``piece``.

        Refuses (ValueError) when ``piece`` is None and segments overlap in time
        (several files each starting at 0): a time window would then mean
        different instants."""
        segs = list(enumerate(self.segments)) if piece is None else [(piece, self.segments[piece])]
        if piece is None and self._segments_overlap():
            raise ValueError("the segments of this record overlap in time (several files); "
                             "pass piece=k to window one of them")
        ranges = []
        for _, seg in segs:
            tt = self._t[seg.start:seg.stop]
            a = seg.start + int(np.searchsorted(tt, t0, side="left"))
            b = seg.start + int(np.searchsorted(tt, t1, side="left"))
            ranges.append((seg, a, b, f"window t in [{t0:.6g}, {t1:.6g}) s"))
        return self._select(ranges)

    def _segments_overlap(self) -> bool:
        spans = sorted((s.t0, s.t1) for s in self.segments)
        return any(b[0] <= a[1] for a, b in zip(spans, spans[1:]))

    def split(self, fraction: float = 0.7, *, at: float | None = None) -> tuple[Record, Record]:
        """Fit and held-out segments: ``(fit, held_out)``.

        Each segment is cut in time: its first ``fraction`` of duration goes to
        the fit record, the rest to the held-out record (or, with ``at``, the
        samples before / from ``at`` s). The held-out record's segments start
        where the fit ends: simulate the whole segment and score on the held-out
        part, or start a simulation from the held-out segment's first sample.
        Both records say which data they hold (:meth:`describe`)."""
        if at is None and not 0.0 < fraction < 1.0:
            raise ValueError(f"fraction must be in (0, 1), got {fraction!r}")
        fit, held = [], []
        for seg in self.segments:
            cut_t = at if at is not None else seg.t0 + fraction * (seg.t1 - seg.t0)
            tt = self._t[seg.start:seg.stop]
            c = seg.start + int(np.searchsorted(tt, cut_t, side="left"))
            how = f"t < {cut_t:.6g} s" if at is not None else f"first {fraction:.0%} of duration"
            fit.append((seg, seg.start, c, f"fit: {how}"))
            held.append((seg, c, seg.stop, f"held-out: after the fit ({how} is fit)"))
        if not any(b > a for _, a, b, _ in fit) or not any(b > a for _, a, b, _ in held):
            raise ValueError(f"split at fraction={fraction}, at={at} leaves the fit or the "
                             "held-out segment empty")
        return self._select(fit, "fit"), self._select(held, "held-out")

    # --- building -------------------------------------------------------------
    def with_rig(self, rig) -> Record:
        out = self._take(np.arange(len(self)), self.segments)
        out.rig = rig
        return out

    def to_columns(self) -> dict[str, np.ndarray]:
        """``t``, channels, then extras, as one mapping (the CSV's columns)."""
        out = {"t": self._t}
        out.update(self._channels)
        out.update(self._extra)
        return out

    @classmethod
    def from_columns(cls, columns: Mapping[str, Sequence], **kwargs) -> Record:
        """A record from one mapping of ``t``, channels and extra columns."""
        if "t" not in columns:
            raise RecordError("missing required column", column="t")
        chans = {k: v for k, v in columns.items() if k in CHANNELS}
        extra = {k: v for k, v in columns.items() if k not in CHANNELS and k != "t"}
        return cls(columns["t"], chans, extra, **kwargs)


def check_required(names: set[str], file=None, line=None) -> None:
    if "theta" not in names:
        raise RecordError("missing required column", file=file, line=line, column="theta")
    if "u" not in names:
        for c in ("i_a", "i_b"):
            if c not in names:
                raise RecordError("missing required column: the record needs u or both i_a "
                                  "and i_b", file=file, line=line, column=c)


def concat(records: Sequence[Record], *, rig=None) -> Record:
    """Several records of one experiment as one record, one segment per piece.

    Every record must have the same channels (a fitter cannot mix a record
    with a load cell and one without); extra columns are kept where all
    records have them and dropped otherwise (with a :class:`RecordWarning`)."""
    records = list(records)
    if not records:
        raise ValueError("concat needs at least one record")
    names = records[0].channel_names
    for r in records[1:]:
        if set(r.channel_names) != set(names):
            raise RecordError(f"channels {sorted(r.channel_names)} differ from "
                              f"{sorted(names)} of {records[0].sources[0]}: one experiment "
                              "needs the same channels in every file", file=r.sources[0])
    common = [k for k in records[0].extra if all(k in r.extra for r in records)]
    dropped = sorted({k for r in records for k in r.extra} - set(common))
    if dropped:
        warnings.warn(f"extra column(s) {dropped} are not in every file and are left out of "
                      "the joined record", RecordWarning, stacklevel=2)
    segs, pos = [], 0
    for r in records:
        for s in r.segments:
            segs.append(dataclasses.replace(s, start=pos + s.start, stop=pos + s.stop))
        pos += len(r)
    meta = {"parts": [r.meta for r in records]}
    return Record(np.concatenate([r.t for r in records]),
                  {k: np.concatenate([r[k] for r in records]) for k in names},
                  {k: np.concatenate([np.asarray(r[k]) for r in records]) for k in common},
                  segments=segs, sources=[s for r in records for s in r.sources],
                  rig=rig if rig is not None else records[0].rig, meta=meta)


def find_gaps(t: np.ndarray, period: float | None = None) -> np.ndarray:
    """Indices k where ``t[k] - t[k-1] > GAP_PERIODS * period`` (period: median step)."""
    d = np.diff(t)
    if d.size == 0:
        return np.empty(0, dtype=np.int64)
    period = float(np.median(d)) if period is None else period
    return np.flatnonzero(d > GAP_PERIODS * period) + 1
