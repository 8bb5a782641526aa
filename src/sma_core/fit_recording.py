"""Fit or diagnose a recording (a bag or a CSV), as the recorder's ``~/fit`` asks. ROS-free.

:func:`fit_recording` loads the record (gaps split it into segments, a driver
restart starts a new one), runs the record checks as ``sma-identify`` does (a
stuck sensor or a clock jump refuses the record with a :class:`RecordError`
naming the place and the repair, unless ``on_stuck`` / ``on_jump`` choose one),
then ``sma_core.identify.api.diagnose`` (or ``api.fit`` of a chosen model,
``mode="fit"``) into ``out_dir``, and returns the report (``shared/spec/data-format.md``).
The recorder node's ``~/fit`` action only moves the goal, the progress (its
feedback), the cancel and the answer.
"""

from __future__ import annotations

import json
from pathlib import Path

MODES = ("diagnose", "fit")


def default_out_dir(path: str | Path) -> Path:
    """Where a fit of ``path`` goes when the request names no directory: ``<path>_fit``."""
    return Path(f"{str(path).rstrip('/')}_fit")


def fit_recording(path: str | Path, out_dir: str | Path | None = None, *, mode: str = "diagnose",
                  effects=(), rig=None, on_stuck: str = "refuse", on_jump: str = "refuse",
                  progress=None, cancel=None) -> tuple[dict, Path]:
    """(report, out_dir) of a diagnosis (or fit) of the recording at ``path``.

    ``progress`` gets :class:`~sma_core.identify.progress.Progress` lines (stage, candidate
    k of N, elapsed, time left); ``cancel`` (a :class:`threading.Event` or a callable
    returning True) stops the work: the worker pool is terminated and
    :class:`~sma_core.identify.parallel.Cancelled` raised, nothing written (``api.run``).
    ValueError for a mode that is not one of :data:`MODES`; RecordError when the record
    is refused; ImportError when the identification is not installed."""
    if mode not in MODES:
        raise ValueError(f"mode must be 'diagnose' or 'fit', got {mode!r}")
    from .identify import api
    from .record import load_record
    out = Path(out_dir) if out_dir else default_out_dir(path)
    record = load_record([str(path)], on_gap="split", rig=rig or None)
    kwargs = {"effects": list(effects), "on_stuck": on_stuck, "on_jump": on_jump,
              "cancel": cancel}
    if mode == "fit":
        kwargs["diagnosis"] = False
    run = api.diagnose if mode == "diagnose" else api.fit
    result = run(record, out, rig=record.rig, progress=progress, **kwargs)
    return report_of(result, out), out


def report_of(result, out_dir: Path) -> dict:
    """The report dict of a result (a dict, an object with ``to_dict``, a path or None ->
    ``out_dir/report.json``)."""
    if isinstance(result, dict):
        return result
    if hasattr(result, "to_dict"):
        return result.to_dict()
    path = Path(result) if isinstance(result, (str, Path)) else Path(out_dir)
    if path.is_dir():
        path = path / "report.json"
    return json.loads(path.read_text())


__all__ = ["MODES", "default_out_dir", "fit_recording", "report_of"]
