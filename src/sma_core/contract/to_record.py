"""Samples -> Record: the one set of rules for gaps, restarts and cut drives.

Every path from a driver's samples to a :class:`sma_core.records.types.Record`
comes here: a bag of the recorder or of ``ros2 bag record`` (:func:`sma_core.bag.read_bag`
decodes it into columns), the in-process bench (``BenchRecord.to_record``) and
``./sma bench``. The rules, in order:

1. Stamps (``header.stamp``) strictly increase, except where the driver restarted
   (its ``sequence`` back to 0 may restart a sim-time clock too); else a
   :class:`RecordError` naming the sample. ``t`` is s from the first stamp (or
   from ``origin_ns``); ``meta["t0_ns"]`` keeps that origin.
2. A channel (``CHANNEL_FIELDS``) NaN in every sample is absent (no load cell:
   ``torque``). ``u`` NaN exactly where a safety bit is set, the measured currents
   finite everywhere, is the drive cut (docs/driver-contract.md): the record's
   input is then the currents, and ``u`` is kept as the extra column
   ``u_applied`` (a note says so). Any other non-finite value is an error naming
   the sample and the channel.
3. ``sequence``: a step of 0 or a step back that does not restart the run (the
   stamps fall, or the old run resumes) is a duplicated or reordered sample, an
   error; a step back otherwise is a driver restart, and each run is a segment of
   its own (its first ``sequence[k]`` samples lost, when the reader matched it
   late). Missing sequence numbers are counted in ``meta["lost_samples"]`` with
   a :class:`RecordWarning`.
4. Inside each run, a step longer than ``GAP_PERIODS`` sample periods is refused
   (``on_gap="refuse"``, naming the sample) or splits the run (``"split"``).

Every other field (``sequence``, ``u_requested``, ``safety``, the receive time
``t_log`` when given) is an extra column.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping

import numpy as np

from ..records.types import GAP_PERIODS, ON_GAP, Record, RecordError, RecordWarning, Segment, find_gaps
from .sample import CHANNEL_FIELDS


def samples_to_record(columns: Mapping[str, np.ndarray], *, source: str = "", on_gap: str = "refuse",
                      rig=None, log_ns=None, origin_ns: int | None = None,
                      meta: Mapping | None = None) -> Record:
    """A Record of samples given as columns: ``stamp_ns`` (int ns) and Sample fields by name.

    Parameters
    ----------
    columns : ``stamp_ns`` and any of the Sample's fields (``theta``, ``temperature_a``,
        ..., ``sequence``, ``safety``); fields it does not know are kept as extras.
    source : where the samples came from (named in errors and in the segments).
    on_gap : "refuse" or "split" (rule 4).
    rig : the bench's rig, attached to the record.
    log_ns : receive times, ns (a bag's log time), kept as the extra ``t_log`` (s).
    origin_ns : the stamp of t = 0 (default: the first stamp).
    meta : entries added to the record's ``meta``.
    """
    if on_gap not in ON_GAP:
        raise ValueError(f"on_gap must be one of {ON_GAP}, got {on_gap!r}")
    stamp = np.asarray(columns["stamp_ns"], dtype=np.int64)
    if stamp.size < 2:
        raise RecordError(f"{stamp.size} sample(s): a record needs at least 2", file=source)
    fields = {n: np.asarray(v) for n, v in columns.items() if n != "stamp_ns"}
    seq = np.asarray(fields["sequence"], dtype=np.int64) if "sequence" in fields else None
    _check_stamps(stamp, seq, source)
    t0 = int(stamp[0]) if origin_ns is None else int(origin_ns)
    t = (stamp - t0) * 1e-9
    channels, absent, moved, notes = _channels(fields, source)
    extra = {n: v for n, v in fields.items() if n not in CHANNEL_FIELDS.values()}
    extra.update(moved)
    if log_ns is not None:
        extra["t_log"] = (np.asarray(log_ns, dtype=np.int64) - t0) * 1e-9
    info = {"t0_ns": t0, "absent_channels": absent, "notes": notes, **dict(meta or {})}
    restarts = _restarts(seq, stamp, source) if seq is not None else []
    if restarts:
        notes.append(f"the driver restarted {len(restarts)} time(s) (sequence starting again at "
                     f"sample(s) {restarts}): each run is its own segment")
    if seq is not None:
        steps = np.delete(np.diff(seq), np.asarray(restarts, dtype=np.int64) - 1)
        lost = int(np.sum(steps - 1)) + int(sum(seq[k] for k in restarts))
        info["lost_samples"] = lost
        if lost:
            warnings.warn(f"{source}: {lost} sample(s) missing by sequence number (lost between "
                          "driver and recorder)", RecordWarning, stacklevel=2)
    segments = _segments(t, restarts, source, on_gap)
    return Record(t, channels, extra, segments=segments, sources=[source] if source else [],
                  rig=rig, meta=info)


def _check_stamps(stamp: np.ndarray, seq, source: str) -> None:
    """Rule 1."""
    d = np.diff(stamp)
    bad = np.flatnonzero(d <= 0)
    if bad.size and seq is not None:
        bad = bad[seq[bad + 1] != 0]       # a restart may restart a sim-time clock
    if bad.size:
        k = int(bad[0]) + 1
        how = "repeats" if d[k - 1] == 0 else "goes backwards from"
        raise RecordError(f"header.stamp {how} the previous sample's ({stamp[k]} ns after "
                          f"{stamp[k - 1]} ns)", file=source, index=k, column="t")


def _channels(fields: dict, source: str):
    """Rule 2: (channels, absent names, moved extras, notes)."""
    channels, absent, moved, notes = {}, [], {}, []
    for ch, name in CHANNEL_FIELDS.items():
        if name not in fields:
            continue
        a = np.asarray(fields[name], dtype=np.float64)
        nonfinite = ~np.isfinite(a)
        if nonfinite.all():
            absent.append(ch)
            continue
        if ch == "u" and nonfinite.any() and _drive_cut_only(fields, nonfinite):
            moved["u_applied"] = a
            notes.append(f"u is NaN in {int(nonfinite.sum())} samples where the drive was cut "
                         "(safety != 0): the input is the measured currents i_a, i_b; u is kept "
                         "as the extra column u_applied")
            continue
        if nonfinite.any():
            k = int(np.flatnonzero(nonfinite)[0])
            raise RecordError(f"{name} = {float(a[k])!r} in {int(nonfinite.sum())} of {a.size} "
                              "samples (a channel must be finite in every sample, or NaN in all "
                              "when the bench does not have it)", file=source, index=k, column=ch)
        channels[ch] = a
    return channels, absent, moved, notes


def _drive_cut_only(fields: dict, nonfinite: np.ndarray) -> bool:
    """True when every non-finite u falls on a sample with a safety bit set and
    both measured currents are finite in every sample."""
    names = ("safety", CHANNEL_FIELDS["i_a"], CHANNEL_FIELDS["i_b"])
    if not all(n in fields for n in names):
        return False
    safety = np.asarray(fields["safety"])
    return bool(np.all(safety[nonfinite] != 0)
                and all(np.all(np.isfinite(np.asarray(fields[n], dtype=np.float64)))
                        for n in names[1:]))


def _restarts(seq: np.ndarray, stamp: np.ndarray, source: str) -> list[int]:
    """Rule 3: the samples where a run starts again; RecordError for a duplicate or reorder."""
    ds = np.diff(seq)
    restarts = []
    for k in map(int, np.flatnonzero(ds <= 0) + 1):
        resumes_old_run = k + 1 < seq.size and seq[k + 1] > seq[k - 1]
        if ds[k - 1] == 0 or (seq[k] != 0 and (stamp[k] <= stamp[k - 1] or resumes_old_run)):
            raise RecordError(f"sequence {seq[k]} after {seq[k - 1]}: duplicated or reordered "
                              "sample", file=source, index=k, column="sequence")
        restarts.append(k)
    return restarts


def _segments(t: np.ndarray, restarts: list[int], source: str, on_gap: str) -> list[Segment]:
    """Rule 4: one segment per run, each split (or refused) at its gaps."""
    period = float(np.median(np.diff(t)))
    bounds = [0, *restarts, t.size]
    out = []
    for a, b in zip(bounds, bounds[1:]):
        gaps = [a + int(k) for k in find_gaps(t[a:b], period)]
        if gaps and on_gap == "refuse":
            k = gaps[0]
            raise RecordError(
                f"gap of {t[k] - t[k - 1]:.6g} s before this sample (longer than {GAP_PERIODS:g} "
                f"sample periods of {period:.6g} s); load with on_gap='split' to use the pieces as "
                "segments", file=source, index=k, column="t")
        cuts = [a, *gaps, b]
        for c, d in zip(cuts, cuts[1:]):
            note = ("" if c == 0 else "driver restart" if c == a
                    else f"after a gap of {t[c] - t[c - 1]:.6g} s")
            out.append(Segment(c, d, source, float(t[c]), float(t[d - 1]), None, note))
    return out
