"""Command profiles: a drive command as a function of time, read from a ``t,u`` CSV and played.

The format (what ``sma-identify design`` writes and the command source plays):
one header line naming the columns ``t`` (s, strictly increasing, from any
start) and ``u`` (drive command, [-u_max, u_max]), comma separated, one row
per breakpoint; ``u`` is held from its ``t`` until the next row's (zero-order
hold), the last value until the end. Extra columns are ignored. A bad file is
refused with its file, line and column named (:class:`ProfileError`).

:func:`play_profile` plays a profile open-loop on the in-process simulated
bench (:func:`sma_core.bench.run_open_loop`: the plant node's tick, sensors
and driver safety) and returns the run as a record in the spec's columns.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np

from ..model import Model


class ProfileError(ValueError):
    """A command profile that cannot be played; the message names file, line and column."""


@dataclasses.dataclass(frozen=True)
class Profile:
    """Breakpoints ``t`` (s, from 0) and commands ``u``, held between breakpoints."""

    t: np.ndarray
    u: np.ndarray
    source: str = "<profile>"

    @property
    def duration(self) -> float:
        """Up to the last breakpoint plus one median step (its value is held that long)."""
        step = float(np.median(np.diff(self.t))) if self.t.size > 1 else 1.0
        return float(self.t[-1] + step)

    def at(self, times) -> np.ndarray:
        """u at each time (zero-order hold; before the first breakpoint its value)."""
        k = np.searchsorted(self.t, np.asarray(times, dtype=float), side="right") - 1
        return self.u[np.clip(k, 0, self.u.size - 1)]


def load_profile(path: str | Path, u_max: float | None = None) -> Profile:
    """Read a ``t,u`` CSV (module docstring); ``u_max``: refuse commands beyond it."""
    path = Path(path)
    if not path.is_file():
        raise ProfileError(f"{path}: no such profile file")
    with open(path, newline="", encoding="utf-8-sig") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ProfileError(f"{path}: empty; a profile has a header line 't,u' and rows")
    header = [h.strip() for h in rows[0]]
    cols = {}
    for name in ("t", "u"):
        if name not in header:
            raise ProfileError(f"{path}, line 1: no column {name!r} (columns: {', '.join(header)})")
        cols[name] = header.index(name)
    t, u = [], []
    for line, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        vals = []
        for name in ("t", "u"):
            j = cols[name]
            cell = row[j].strip() if j < len(row) else ""
            try:
                v = float(cell)
            except ValueError:
                raise ProfileError(f"{path}, line {line}, column {j + 1} ({name}): {cell!r} is not "
                                   "a number") from None
            if not math.isfinite(v):
                raise ProfileError(f"{path}, line {line}, column {j + 1} ({name}): {cell!r} is "
                                   "not finite")
            vals.append(v)
        if t and vals[0] <= t[-1]:
            raise ProfileError(f"{path}, line {line}, column {cols['t'] + 1} (t): {vals[0]:g} s "
                               f"does not come after {t[-1]:g} s")
        if u_max is not None and abs(vals[1]) > u_max:
            raise ProfileError(f"{path}, line {line}, column {cols['u'] + 1} (u): {vals[1]:g} is "
                               f"beyond the drive limit u_max = {u_max:g}")
        t.append(vals[0])
        u.append(vals[1])
    if not t:
        raise ProfileError(f"{path}: no rows after the header")
    t_arr = np.array(t)
    return Profile(t_arr - t_arr[0], np.array(u), str(path))


def play_profile(model: Model, profile: Profile, rate_hz: float = 500.0, *, seed: int = 0,
                 noise: bool = True):
    """Play ``profile`` open-loop on the simulated bench of ``model``; a Record of the run."""
    from ..bench import run_open_loop
    from ..sensors import Sensors
    n = int(round(profile.duration * rate_hz))
    times = np.arange(n) / rate_hz
    sensors = Sensors(seed=seed, noise=noise, load_cell=model["k_load"] > 0)
    run = run_open_loop(model, profile.at(times), n / rate_hz, rate_hz, sensors=sensors)
    return run.to_record(rig=model.rig_with_values())


__all__ = ["Profile", "ProfileError", "load_profile", "play_profile"]
