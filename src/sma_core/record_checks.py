"""Checks of what a record's numbers say about its sensors, before identification.

A loader (:mod:`sma_core.record`, :mod:`sma_core.bag`) checks the *form* of a
record: numbers, finite, time strictly increasing, gaps. A record can pass all
of that and still make a wrong fit look right. These checks look for the
faults a loader cannot see:

* **stuck sensor** (:func:`find_stuck`): a channel that repeats exactly the
  same value for at least ``min_seconds`` while, elsewhere in the record, it
  changes from sample to sample as a live noisy or moving signal does: a frozen
  converter, a thermocouple that came loose and holds its last reading, an
  input pinned at a rail. Inputs are not sensors: a current logged as
  commanded (piecewise constant between commands, exactly the drive law
  ``i_bias +- i_gain u``) holds still because its command does, and is not
  reported; a current frozen while its command moves is. How long a run must
  be is taken from the channel's own behaviour: with ``p`` the share of
  consecutive samples that repeat outside long runs, a run of ``L`` repeats
  happens by chance with probability about ``p**L`` per start, so a run is reported when
  ``n * p**L < false_alarm`` (``n`` samples) and it lasts ``min_seconds`` or
  more. A quantised, quiet channel (``p`` near 1) needs very long runs; a noisy
  one a fraction of a second.
* **clock jumps** (:func:`find_clock_jumps`): in a record that carries the
  driver's ``sequence`` (a bag of the suite's recorder), a step in time that
  does not match the samples counted: the clock's offset against the count,
  ``t[k] - seq[k] * period``, median-filtered over ``JUMP_WINDOW`` samples,
  steps by more than half a period. Lost samples (a sequence gap) are not a
  jump, nor is the stamp jitter of a host-stamped driver (it does not last);
  a clock set forward or back while recording is, even when it is shorter
  than a gap (10 periods), which the loader lets through.
* **implausible values** (:func:`find_implausible`, from
  :mod:`sma_core.records.plausibility`): numbers that cannot be in the spec's
  units, or one absurd reading, judged file by file against the rig's physics
  (temperatures in kelvin or absurd, theta in degrees against the geometry and
  the temperatures the currents allow, currents in mA, a drive beyond
  ``u_max``, torque in N*mm, time in ms or ks against the wire's thermal time
  constant), each naming its file, column and line (or bag sample).
* **too large to load** (:func:`check_size`): a file whose load would need more
  memory than the machine has available, refused before reading with the
  figures, instead of a MemoryError or the kernel's OOM killer part-way through.

:func:`check_for_fit` runs the record checks and either raises
:class:`~sma_core.record.RecordError` naming the channel, the time range and
(for a CSV) the file lines, or applies the repair the caller chose:
``on_stuck="split"`` cuts each stuck stretch out, the pieces before and after
becoming segments of their own (each simulated from its own initial state,
as a gap split is), the notes saying what was cut; ``on_jump="split"`` starts
a new segment at each clock jump. Nothing is ever repaired by default.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from scipy.ndimage import median_filter

from .records.plausibility import Implausible, find_implausible, find_implausible_wire, raise_first
from .records.types import CHANNELS, Record, RecordError, Segment
from .rig import Rig

#: Shortest stuck stretch reported, s (250 samples at 500 Hz).
STUCK_SECONDS = 0.5
#: Expected number of chance runs as long as a reported one, per channel and record.
STUCK_FALSE_ALARM = 1e-6
#: Runs at least this long (samples) are left out when estimating the repeat share ``p``.
_LONG_RUN = 20
#: A current within this (A, relative above 1 A) of the drive law is the commanded one.
DRIVE_LAW_TOLERANCE = 1e-6
#: ``on_stuck`` choices of :func:`check_for_fit`.
ON_STUCK = ("refuse", "split", "ignore")
#: ``on_jump`` choices of :func:`check_for_fit`.
ON_JUMP = ("refuse", "split")
#: The repairs a refusal names, as ``key='value'`` in its message.
REPAIRS = (("on_stuck", "split"), ("on_stuck", "ignore"), ("on_jump", "split"))


def name_repairs(message: str, spell) -> str:
    """``message`` with each repair it names (``on_stuck='split'``, ...) spelled
    ``spell(key, value)``: the option or parameter that chooses it where the user is."""
    for key, value in REPAIRS:
        message = message.replace(f"{key}='{value}'", spell(key, value))
    return message
#: A step of the clock against the sample count by more than this share of a period,
#: lasting longer than half of JUMP_WINDOW samples, is a clock jump.
JUMP_PERIODS = 0.5
#: Samples of the median filter that separates a clock jump from stamp jitter (odd).
JUMP_WINDOW = 25
#: Peak memory growth of loading a file, (bytes per byte of file, fixed bytes): measured
#: peak resident growth, in a fresh process, 51 / 76 MB for CSVs of 14 / 58 MB (the
#: 65 536-row chunk of cells is the fixed part) and 39 / 110 MB for bags of 15 / 59 MB;
#: these bounds lie above both points (docs/faults.md).
LOAD_MEMORY = {"csv": (0.75, 64e6), "bag": (2.0, 64e6)}


@dataclasses.dataclass(frozen=True)
class StuckRun:
    """Samples ``start:stop`` (record indices) of ``channel`` all equal to ``value``."""

    channel: str
    start: int
    stop: int
    t0: float
    t1: float
    value: float
    source: str
    first_line: int | None
    at_rail: bool

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def describe(self) -> str:
        where = (f"lines {self.first_line}-{self.first_line + self.stop - self.start - 1}"
                 if self.first_line is not None else f"samples {self.start}-{self.stop - 1}")
        rail = " (the channel's extreme value: an input at its rail?)" if self.at_rail else ""
        return (f"{self.source}: channel {self.channel!r} stuck at {self.value!r} for "
                f"{self.duration:.3f} s, t = {self.t0:.6g} to {self.t1:.6g} s ({where}){rail}")


def _runs(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start indices and lengths of runs of exactly equal consecutive values."""
    change = np.flatnonzero(y[1:] != y[:-1]) + 1
    starts = np.concatenate(([0], change))
    lengths = np.diff(np.concatenate((starts, [y.size])))
    return starts, lengths


def _repeat_share(lengths: np.ndarray) -> float:
    """Share of consecutive pairs that repeat, counted in runs shorter than ``_LONG_RUN``."""
    short = lengths[lengths < _LONG_RUN]
    pairs = float(np.sum(short)) - short.size
    total = pairs + short.size
    return pairs / total if total > 0 else 1.0


def _command(record: Record) -> np.ndarray | None:
    """The drive command of the record: ``u``, or a bag's ``u_applied`` (NaN while cut)."""
    if record.has("u"):
        return np.asarray(record["u"], dtype=float)
    if "u_applied" in record.extra and record.extra["u_applied"].dtype.kind == "f":
        return np.asarray(record.extra["u_applied"], dtype=float)
    return None


def _commanded(record: Record, name: str, a: int, b: int, rig: Rig) -> str | None:
    """Why the run ``a:b`` of current ``name`` is an input logged as commanded, not a
    frozen sensor (None when it is not): the command held still over the run too (a
    commanded current changes only when its command does), the current equals the
    drive law i = i_bias +- i_gain clip(u) on every sample of the run (a command beyond
    u_max moves, the clipped current does not), or the drive was cut (the ``safety``
    column set) and the current is 0 A."""
    u = _command(record)
    value = float(record[name][a])
    if u is not None:
        run = u[a:b]
        if np.all(np.isfinite(run)) and np.all(run == run[0]):
            return f"the command u holds {float(run[0])!r} over the same samples"
        if np.all(np.isfinite(run)):
            sign = 1.0 if name == "i_a" else -1.0
            law = rig.i_bias + sign * rig.i_gain * np.clip(run, -rig.u_max, rig.u_max)
            if np.all(np.abs(law - value) <= DRIVE_LAW_TOLERANCE * max(1.0, abs(value))):
                return "it equals the drive law i = i_bias +- i_gain clip(u) on every sample"
    safety = record.extra.get("safety")
    if (safety is not None and safety.dtype.kind == "f" and value == 0.0
            and np.all(np.nan_to_num(safety[a:b]) != 0)):
        return "the drive is cut (safety bits set) and the current is 0 A"
    return None


def find_stuck(record: Record, channels: Sequence[str] | None = None, *,
               min_seconds: float = STUCK_SECONDS,
               false_alarm: float = STUCK_FALSE_ALARM, rig: Rig | None = None) -> list[StuckRun]:
    """Stuck stretches of the record's channels (see the module docstring), in time order.

    ``channels`` defaults to every measured channel (``theta``, ``torque``,
    ``T_a``, ``T_b``, ``i_a``, ``i_b``); ``u`` is a command, which may hold
    still by design. A channel constant over a whole segment of at least
    ``min_seconds`` is reported too (a sensor stuck from the start).

    Inputs are not sensors: a run of ``i_a`` or ``i_b`` is not reported when the
    current is an input logged as commanded (:func:`_commanded`: its command held
    still over the run, or it equals the drive law of ``rig``, default the
    record's or the documented one, or the drive was cut). A current sensor frozen
    while the command it follows moves is reported.
    """
    if not (math.isfinite(min_seconds) and min_seconds > 0):
        raise ValueError(f"min_seconds must be a positive number of seconds, got {min_seconds!r}")
    if not (0 < false_alarm < 1):
        raise ValueError(f"false_alarm must be in (0, 1), got {false_alarm!r}")
    names = [c for c in (channels if channels is not None else CHANNELS)
             if c != "u" and record.has(c)]
    if channels is not None:
        unknown = [c for c in channels if c not in CHANNELS]
        if unknown:
            raise ValueError(f"unknown channel(s) {unknown}; channels are {list(CHANNELS)}")
    t = record.t
    rig = rig if rig is not None else (record.rig if isinstance(record.rig, Rig) else Rig())
    found: list[StuckRun] = []
    for name in names:
        y = record[name]
        lo, hi = float(np.min(y)), float(np.max(y))
        per_segment = []
        for seg in record.segments:
            s, n = _runs(y[seg.start:seg.stop])
            per_segment.append((seg, s + seg.start, n))
        p = _repeat_share(np.concatenate([n for _, _, n in per_segment]))
        # Shortest run of repeats that chance would give with probability false_alarm.
        if p <= 0.0:
            need = 2
        elif p >= 1.0:
            need = 2
        else:
            need = 1 + int(math.ceil(math.log(false_alarm / max(len(y), 1)) / math.log(p)))
        for seg, starts, lengths in per_segment:
            for a, n in zip(starts, lengths):
                b = int(a + n)
                if n < max(need, 2) or t[b - 1] - t[a] < min_seconds:
                    continue
                if name in ("i_a", "i_b") and _commanded(record, name, int(a), b, rig):
                    continue
                first_line = None if seg.first_line is None else seg.first_line + int(a - seg.start)
                value = float(y[a])
                found.append(StuckRun(name, int(a), b, float(t[a]), float(t[b - 1]), value,
                                      seg.source, first_line, value in (lo, hi) and lo != hi))
    found.sort(key=lambda r: (r.start, r.channel))
    return found


@dataclasses.dataclass(frozen=True)
class ClockJump:
    """At sample ``index`` time stepped ``step`` s where the sequence says ``expected`` s."""

    index: int
    t: float
    step: float
    expected: float
    source: str

    def describe(self) -> str:
        return (f"{self.source}: sample {self.index} (t = {self.t:.6g} s): time stepped "
                f"{self.step:.6g} s where the driver's sequence counts {self.expected:.6g} s: "
                "the clock jumped")


def find_clock_jumps(record: Record) -> list[ClockJump]:
    """Clock jumps of a record with a ``sequence`` extra column (see the module docstring)."""
    if "sequence" not in record.extra:
        return []
    seq = np.asarray(record.extra["sequence"], dtype=float)
    t = record.t
    out = []
    for seg in record.segments:
        ts, ss = t[seg.start:seg.stop], seq[seg.start:seg.stop]
        if ts.size < 3:
            continue
        ds = np.diff(ss)
        if not (ds > 0).any():
            continue
        lag = min(JUMP_WINDOW, ts.size - 1)
        dl = ss[lag:] - ss[:-lag]
        period = float(np.median((ts[lag:] - ts[:-lag])[dl > 0] / dl[dl > 0]))
        # Clock offset against the sample count, s: r = t - seq * period. A jump is a step
        # in r that stays; the jitter of a host-stamped driver (a polled DAQ) is not. The
        # step across a window, d[k] = med(r after k) - med(r before k), is compared with
        # half a period, or with 6 standard deviations of d where the stamps jitter (a
        # step smaller than that cannot be told from jitter). Late stamps delay the next
        # ones (stamped in the order received), so the jitter comes in runs and d spreads
        # more than independent jitter would give: its own robust spread bounds it too.
        r = ts - ss * period
        w = min(JUMP_WINDOW, r.size | 1)
        h = w // 2
        rf = median_filter(r, size=w, mode="nearest")
        sigma = 1.4826 * float(np.median(np.abs(r - rf)))
        d = np.zeros(r.size)
        d[h:r.size - h] = rf[2 * h:] - rf[:r.size - 2 * h]
        core = d[h:r.size - h]
        sigma_d = 1.4826 * float(np.median(np.abs(core - np.median(core)))) if core.size else 0.0
        limit = max(JUMP_PERIODS * period, 6.0 * math.sqrt(2.0) * 1.2533 * sigma / math.sqrt(w),
                    6.0 * sigma_d)
        over = np.abs(d) > limit
        edges = np.flatnonzero(np.diff(np.concatenate([[0], over.astype(np.int8), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            # the edge of the step: where the filtered offset moves most within the run
            k = a + int(np.argmax(np.abs(rf[a:b] - rf[a - 1:b - 1]))) if a > 0 else a
            if h > 0 and not w <= k < r.size - w:
                # within a window of the segment's ends, where the filtered offset stands on
                # the edge's padding: a start-up, not a jump
                continue
            i = seg.start + k
            expected = float((ss[k] - ss[k - 1]) * period) if k > 0 else period
            out.append(ClockJump(i, float(t[i]), expected + float(rf[k] - rf[k - 1]), expected,
                                 seg.source))
    return out


def _without(record: Record, runs: Iterable[StuckRun]) -> Record:
    """The record with the samples of ``runs`` removed; each remaining piece a segment."""
    drop = np.zeros(len(record), dtype=bool)
    why = {}
    for r in runs:
        drop[r.start:r.stop] = True
        why[r.stop] = r
    keep_idx, segs, pos = [], [], 0
    t = record.t
    for seg in record.segments:
        k = seg.start
        note = seg.note
        while k < seg.stop:
            if drop[k]:
                j = k
                while j < seg.stop and drop[j]:
                    j += 1
                cut = why.get(j)
                note = (f"after {j - k} sample(s) cut out: {cut.channel!r} stuck at {cut.value!r}"
                        if cut is not None else f"after {j - k} sample(s) cut out (stuck sensor)")
                k = j
                continue
            j = k
            while j < seg.stop and not drop[j]:
                j += 1
            first_line = None if seg.first_line is None else seg.first_line + (k - seg.start)
            segs.append(Segment(pos, pos + j - k, seg.source, float(t[k]), float(t[j - 1]),
                                first_line, note))
            keep_idx.append(np.arange(k, j))
            pos += j - k
            note = ""
            k = j
    if not segs:
        raise RecordError("every sample is in a stuck stretch: nothing left to fit",
                          file=record.sources[0] if record.sources else None)
    idx = np.concatenate(keep_idx)
    meta = dict(record.meta)
    meta.setdefault("notes", [])
    meta["notes"] = list(meta["notes"]) + [f"cut out: {r.describe()}" for r in runs]
    return Record(t[idx], {k: v[idx] for k, v in record.channels.items()},
                  {k: v[idx] for k, v in record.extra.items()}, segments=segs,
                  sources=record.sources, rig=record.rig, role=record.role, meta=meta)


def _split_at(record: Record, jumps: Sequence[ClockJump]) -> Record:
    """The record with a new segment starting at each jump."""
    at = {j.index: j for j in jumps}
    segs, t = [], record.t
    for seg in record.segments:
        bounds = [seg.start] + sorted(i for i in at if seg.start < i < seg.stop) + [seg.stop]
        for a, b in zip(bounds, bounds[1:]):
            first_line = None if seg.first_line is None else seg.first_line + (a - seg.start)
            note = (f"after a clock jump of {at[a].step:.6g} s (sequence: {at[a].expected:.6g} s)"
                    if a in at else seg.note)
            segs.append(Segment(a, b, seg.source, float(t[a]), float(t[b - 1]), first_line, note))
    return Record(t, record.channels, record.extra, segments=segs, sources=record.sources,
                  rig=record.rig, role=record.role, meta=record.meta)


def check_for_fit(record: Record, *, on_stuck: str = "refuse", on_jump: str = "refuse",
                  rig=None, min_seconds: float = STUCK_SECONDS) -> Record:
    """The record, checked for identification; a repaired copy when the caller chose one.

    Raises :class:`RecordError` for implausible values (always), for clock
    jumps with ``on_jump="refuse"`` (default; ``"split"`` starts a segment at
    each) and for stuck stretches with ``on_stuck="refuse"`` (default), naming
    every one (channel, value, time range, lines or sample indices). ``on_stuck="split"`` returns
    the record without them (see :func:`_without`); ``"ignore"`` returns it as
    it is. Stuck stretches found are listed in the returned record's
    ``meta["stuck"]`` in every case.
    """
    if on_stuck not in ON_STUCK:
        raise ValueError(f"on_stuck must be one of {ON_STUCK}, got {on_stuck!r}")
    if on_jump not in ON_JUMP:
        raise ValueError(f"on_jump must be one of {ON_JUMP}, got {on_jump!r}")
    raise_first(find_implausible(record, rig))
    jumps = find_clock_jumps(record)
    if jumps and on_jump == "refuse":
        raise RecordError(f"{len(jumps)} clock jump(s): " + "; ".join(j.describe() for j in jumps)
                          + "; the simulation would hold the inputs for the wrong time. Split "
                          "the record there (on_jump='split')", file=jumps[0].source,
                          index=jumps[0].index, column="t")
    if jumps:
        record = _split_at(record, jumps)
    runs = find_stuck(record, min_seconds=min_seconds, rig=rig)
    if runs and on_stuck == "refuse":
        first = runs[0]
        raise RecordError(
            f"{len(runs)} stuck sensor stretch(es): " + "; ".join(r.describe() for r in runs)
            + "; a frozen or disconnected sensor would be fitted as if it measured the wire. "
            "Fix the sensor, cut the stretches out (on_stuck='split') or keep them "
            "(on_stuck='ignore')", file=first.source, line=first.first_line, column=first.channel)
    out = _without(record, runs) if runs and on_stuck == "split" else record
    out.meta["stuck"] = [r.describe() for r in runs]
    return out


def available_memory() -> int:
    """Bytes of memory available to a new allocation (MemAvailable of /proc/meminfo)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def load_memory(path: str | os.PathLike) -> tuple[int, int]:
    """(bytes on disk, estimated peak bytes to load) of a CSV file or a bag directory."""
    path = Path(path)
    if path.is_dir():
        size = sum(f.stat().st_size for f in path.iterdir() if f.is_file())
        kind = "bag"
    else:
        size = path.stat().st_size
        kind = "bag" if path.suffix in (".mcap", ".db3") else "csv"
    per_byte, fixed = LOAD_MEMORY[kind]
    return size, int(per_byte * size + fixed)


def check_size(path: str | os.PathLike, available: int | None = None) -> int:
    """Refuse (RecordError) a file whose load would need more memory than is available.

    Returns the estimated peak bytes. ``available`` defaults to
    :func:`available_memory`.
    """
    size, need = load_memory(path)
    have = available_memory() if available is None else int(available)
    if need > have:
        raise RecordError(
            f"{size / 1e9:.2f} GB on disk: loading it needs about {need / 1e9:.1f} GB of memory, "
            f"only {have / 1e9:.1f} GB are available; load it on a larger machine or split it into "
            "several files of one experiment (each piece is then a segment)", file=path)
    return need


__all__ = ["ClockJump", "Implausible", "JUMP_PERIODS", "LOAD_MEMORY", "ON_JUMP", "ON_STUCK",
           "REPAIRS", "STUCK_FALSE_ALARM", "STUCK_SECONDS", "StuckRun", "available_memory",
           "check_for_fit", "check_size", "find_clock_jumps", "find_implausible",
           "find_implausible_wire", "find_stuck", "load_memory", "name_repairs", "raise_first"]
