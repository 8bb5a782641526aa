"""Command profiles: the drive command u(t) a command source plays, from a CSV or built in.

A profile is times ``t`` (s, from 0, strictly increasing) and commands ``u`` (-,
in [-u_max, u_max]) held from each time to the next (zero-order hold, as a
record's ``u``); after the last time the last command holds. Its length is
``duration``.

- A CSV file with the columns ``t,u`` (one header line, comma separated; other
  columns are ignored): what the discovery writes for an experiment it designs.
  A bad cell, a time not increasing, or a command outside the drive range is a
  :class:`ProfileError` naming the file, line and column.
- ``random_steps``: the identification excitation of
  :func:`sma_core.identify.excitation.random_steps` (multi-level holds 0.3-6 s,
  seeded), which excites every link the diagnosis tests.
- ``sine``: ``u = offset + amplitude sin(2 pi frequency t)``.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np

#: Names of the built-in profiles.
BUILT_IN = ("random_steps", "sine")
#: Time grid of the random_steps profile, s.
STEP_GRID = 1e-3


class ProfileError(ValueError):
    """A profile that cannot be played; the message names the file, line and column."""


@dataclasses.dataclass(frozen=True)
class CommandProfile:
    """Times ``t`` (s) and the commands ``u`` held from each; ``duration`` (s); ``source``."""

    t: np.ndarray
    u: np.ndarray
    duration: float
    source: str

    def __call__(self, t: float) -> float:
        """u at time ``t`` (s): the command of the last profile time <= t (the first before 0)."""
        k = int(np.searchsorted(self.t, t, side="right")) - 1
        return float(self.u[max(k, 0)])

    def describe(self) -> str:
        return f"{self.source} for {self.duration:g} s"


def read_profile_csv(path: str | Path, u_max: float = 4.0) -> CommandProfile:
    """A ``t,u`` CSV (see the module docstring); its duration is its last time."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except OSError as exc:
        raise ProfileError(f"{path}: cannot read: {exc.strerror}") from None
    if not rows:
        raise ProfileError(f"{path}: empty file: a profile has a header line 't,u'")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in ("t", "u") if c not in header]
    if missing:
        raise ProfileError(f"{path}, line 1: no column {' or '.join(missing)} in the header "
                           f"{header} (a profile has the columns t,u)")
    cols = {c: header.index(c) for c in ("t", "u")}
    t, u = [], []
    for line, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        values = {}
        for c, j in cols.items():
            cell = row[j].strip() if j < len(row) else ""
            try:
                values[c] = float(cell)
            except ValueError:
                raise ProfileError(f"{path}, line {line}, column {c}: not a number: "
                                   f"{cell!r}") from None
            if not math.isfinite(values[c]):
                raise ProfileError(f"{path}, line {line}, column {c}: {cell!r} is not finite")
        if not abs(values["u"]) <= u_max:
            raise ProfileError(f"{path}, line {line}, column u: {values['u']:g} is outside the "
                               f"drive range [-{u_max:g}, {u_max:g}]")
        if t and not values["t"] > t[-1]:
            raise ProfileError(f"{path}, line {line}, column t: {values['t']:g} s does not come "
                               f"after {t[-1]:g} s (times must increase)")
        if not t and values["t"] < 0:
            raise ProfileError(f"{path}, line {line}, column t: the first time is "
                               f"{values['t']:g} s; a profile starts at t >= 0")
        t.append(values["t"])
        u.append(values["u"])
    if not t:
        raise ProfileError(f"{path}: no rows after the header")
    return CommandProfile(np.asarray(t), np.asarray(u), float(t[-1]), str(path))


def built_in(name: str, duration: float, *, seed: int = 0, amplitude: float = 4.0,
             frequency: float = 0.1, offset: float = 0.0, u_max: float = 4.0) -> CommandProfile:
    """A built-in profile (:data:`BUILT_IN`) of ``duration`` s."""
    if not (math.isfinite(duration) and duration > 0):
        raise ProfileError(f"duration must be > 0 s, got {duration!r}")
    if name == "random_steps":
        from .identify.excitation import random_steps
        t = np.arange(0.0, duration + STEP_GRID, STEP_GRID)
        u = random_steps(t, seed=seed, u_max=min(abs(amplitude), u_max))
        return CommandProfile(t, u, float(duration),
                              f"random steps (seed {seed}, |u| <= {min(abs(amplitude), u_max):g})")
    if name == "sine":
        t = np.arange(0.0, duration + STEP_GRID, STEP_GRID)
        u = np.clip(offset + amplitude * np.sin(2 * np.pi * frequency * t), -u_max, u_max)
        return CommandProfile(t, u, float(duration),
                              f"u = {offset:g} + {amplitude:g} sin(2 pi {frequency:g} t)")
    raise ProfileError(f"no built-in profile {name!r}; built in: {', '.join(BUILT_IN)}, or a "
                       "t,u CSV file")


def load_profile(name_or_path: str, duration: float = 0.0, **kwargs) -> CommandProfile:
    """A built-in profile by name, or a ``t,u`` CSV; ``duration`` (s) > 0 overrides a CSV's."""
    if name_or_path in BUILT_IN:
        return built_in(name_or_path, duration, **kwargs)
    path = Path(name_or_path)
    if not path.exists() and len(path.parts) == 1 and not path.suffix:
        raise ProfileError(f"no built-in profile {name_or_path!r} and no such file; built in: "
                           f"{', '.join(BUILT_IN)}, or a t,u CSV file")
    profile = read_profile_csv(path, kwargs.get("u_max", 4.0))
    if duration > 0:
        profile = dataclasses.replace(profile, duration=float(duration))
    return profile


__all__ = ["BUILT_IN", "CommandProfile", "ProfileError", "built_in", "load_profile",
           "read_profile_csv"]
