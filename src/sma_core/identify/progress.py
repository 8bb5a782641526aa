"""Progress of a fit or a diagnosis: lines a person reads, with what they say as fields.

Every progress callback of :mod:`sma_core.identify` is called with a
:class:`Progress`: a ``str`` (the line, as callers always received) that also
carries ``stage`` (``"fit"``, ``"screening"``, ``"candidates"``, ...),
``done`` / ``total`` (candidate k of N, when the stage is a batch),
``candidate`` (the one just finished), ``elapsed`` (s since the job started)
and ``remaining`` (s, estimated from the batch's pace so far; None when
unknown). The recorder's fit action turns these fields into its feedback.

:class:`Display` shows them in a terminal: a tqdm progress bar with the counts
and the time left for each batch, the other lines printed above it; when the
stream is not a terminal (a log, a pipe, CI) it prints plain lines, one per
event, each candidate's result as soon as it finishes.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO


class Progress(str):
    """One progress line and its fields (see the module docstring)."""

    stage: str
    done: int | None
    total: int | None
    candidate: str | None
    elapsed: float
    remaining: float | None

    def __new__(cls, text: str, *, stage: str = "", done: int | None = None,
                total: int | None = None, candidate: str | None = None, elapsed: float = 0.0,
                remaining: float | None = None) -> Progress:
        obj = super().__new__(cls, text)
        obj.stage, obj.done, obj.total, obj.candidate = stage, done, total, candidate
        obj.elapsed, obj.remaining = float(elapsed), remaining
        return obj

    def fields(self) -> dict:
        """The fields as a dict (the line under ``"text"``)."""
        return {"text": str(self), "stage": self.stage, "done": self.done, "total": self.total,
                "candidate": self.candidate, "elapsed": self.elapsed, "remaining": self.remaining}


def line(text: str, **fields) -> Progress:
    """A :class:`Progress` (a plain line when no field is given)."""
    return text if isinstance(text, Progress) and not fields else Progress(str(text), **fields)


class Batch:
    """k of N of one stage, with the time left estimated from the pace so far."""

    def __init__(self, stage: str, total: int, say: Callable[[str], None]):
        self.stage, self.total, self.say = stage, int(total), say
        self.done = 0
        self.t0 = time.perf_counter()

    def step(self, text: str, candidate: str | None = None) -> None:
        self.done += 1
        spent = time.perf_counter() - self.t0
        left = spent / self.done * (self.total - self.done) if self.done else None
        self.say(Progress(f"{text} [{self.stage} {self.done}/{self.total}"
                          + (f", about {left:.0f} s left]" if left is not None else "]"),
                          stage=self.stage, done=self.done, total=self.total, candidate=candidate,
                          remaining=left))


def timed(progress: Callable[[str], None] | None) -> Callable[[str], None]:
    """A callback that prefixes each line with the seconds since now and fills ``elapsed``
    (``remaining`` and the other fields kept)."""
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        if progress is None:
            return
        elapsed = time.perf_counter() - t0
        f = msg.fields() if isinstance(msg, Progress) else {"text": str(msg)}
        f.pop("elapsed", None)
        text = f.pop("text")
        progress(Progress(f"[{elapsed:7.1f} s] {text}", elapsed=elapsed, **f))
    return say


class Display:
    """Show progress on ``stream`` (default stderr): a tqdm bar per batch in a terminal, plain
    lines otherwise. ``prefix`` starts every plain line (e.g. ``"sma bench: "``)."""

    def __init__(self, stream: TextIO | None = None, prefix: str = "", bar: bool | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.prefix = prefix
        tty = getattr(self.stream, "isatty", lambda: False)()
        self.use_bar = tty if bar is None else bar
        self._bar = None
        self._stage = None

    def __call__(self, msg: str) -> None:
        total = getattr(msg, "total", None)
        if not self.use_bar or total is None:
            self._write(f"{self.prefix}{msg}")
            return
        from tqdm import tqdm
        if self._bar is None or self._stage != (msg.stage, total):
            self.close()
            self._bar = tqdm(total=total, desc=msg.stage, unit="candidate", file=self.stream,
                             leave=True, dynamic_ncols=True)
            self._stage = (msg.stage, total)
        self._write(f"{self.prefix}{msg}")
        self._bar.update(msg.done - self._bar.n)
        if msg.candidate:
            self._bar.set_postfix_str(msg.candidate)
        if msg.done >= total:
            self.close()

    def _write(self, text: str) -> None:
        if self._bar is not None:
            self._bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
            self._stage = None


__all__ = ["Batch", "Display", "Progress", "line", "timed"]
