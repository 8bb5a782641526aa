"""Record -> samples: a record as the columns of the Sample's fields (the inverse of
:mod:`.to_record`), for replay and for writing a record as a bag.

Fields: ``theta``; ``torque`` and the temperatures (NaN when the record has none);
the currents (recorded; else the drive law of ``rig`` from ``u``; NaN without a
rig); ``u`` (recorded; else ``u_applied``, a record read from a bag with drive
cuts; else from the currents with ``rig``); ``u_requested``, ``safety`` and
``sequence`` from the record's extra columns when it has them (a bag of
sma/sample does), else ``u``, 0, and the sample index, which jumps over the
sample periods of each gap between segments so that a gap stays a gap.
"""

from __future__ import annotations

import math

import numpy as np

from ..drive import command_from_currents
from .sample import CHANNEL_FIELDS


def record_columns(rec, rig=None) -> dict[str, np.ndarray]:
    """``{field: array}`` for every Sample field but the stamp (see the module docstring)."""
    n = len(rec)
    nan = np.full(n, math.nan)
    extra = rec.extra
    cols = {f: np.asarray(rec[ch], dtype=float) if rec.has(ch) else nan
            for ch, f in CHANNEL_FIELDS.items()}
    if not rec.has("u") and "u_applied" in extra:
        cols["u"] = np.asarray(extra["u_applied"], dtype=float)
    if rig is not None:
        if not (rec.has("i_a") and rec.has("i_b")) and rec.has("u"):
            u = np.clip(cols["u"], -rig.u_max, rig.u_max)
            cols["current_a"], cols["current_b"] = rig.i_bias + rig.i_gain * u, rig.i_bias - rig.i_gain * u
        if not rec.has("u") and "u_applied" not in extra and rec.has("i_a") and rec.has("i_b"):
            cols["u"] = command_from_currents(cols["current_a"], cols["current_b"], rig)
    cols["u_requested"] = (np.asarray(extra["u_requested"], dtype=float)
                           if "u_requested" in extra else cols["u"])
    cols["safety"] = (np.asarray(extra["safety"], dtype=float).astype(np.uint8)
                      if "safety" in extra else np.zeros(n, dtype=np.uint8))
    if "sequence" in extra:
        cols["sequence"] = np.asarray(extra["sequence"], dtype=np.int64)
    else:
        seq = np.arange(n, dtype=np.int64)
        t = np.asarray(rec.t, dtype=float)
        period = rec.sample_period if n > 1 else 1.0
        for a, b in zip(rec.segments[:-1], rec.segments[1:]):
            jump = max(1, int(round((t[b.start] - t[a.stop - 1]) / period))) - 1
            seq[b.start:] += max(jump, 0)
        cols["sequence"] = seq
    return cols
