"""The seam the CLI and the recorder node call: a record in, a report directory out.

``diagnose(record, out_dir, rig=None, progress=None)`` fits the baseline (or
the given effects), shows where it fails, names the missing effect, adds it,
refits and diagnoses again (the ladder), and writes ``out_dir/report.json``
(shared/spec/data-format.md), the PNGs and ``report.html``; it returns the
report dict. ``fit(record, out_dir, effects=...)`` fits a chosen model and
writes the same report for it (its diagnosis included unless
``diagnosis=False``). Wire test records (isobaric cycles) go to
:mod:`sma_core.identify.wire_test`.

Everything the user gave is checked before any work starts (the record, the
rig file, the effect names, the free parameter names), so bad input fails in
a second with a message naming what is wrong, and nothing is written. A file
too large for the memory available is refused before it is read
(:func:`sma_core.record_checks.check_size`). With ``on_stuck`` / ``on_jump``
given (sma-identify always gives them, default ``"refuse"``), a measurement
record goes through :func:`sma_core.record_checks.check_for_fit`: stuck
sensors and clock jumps refused unless the caller chose ``on_stuck="split"`` /
``"ignore"`` or ``on_jump="split"``; without them those two are not looked
for. Values in the wrong units or absurd ones
(:mod:`sma_core.records.plausibility`, judged file by file) are refused
always, for measurement records and wire tests alike. The report directory is written atomically
(:func:`sma_core.identify.report.write_report`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .. import record_checks
from ..effects import EffectLike, resolve_effect, resolve_effects
from ..files import replaceable_output
from ..model import Model
from ..record import Record, WireExperiment, load_record
from ..rig import Rig, load_rig
from .ladder import candidates_for, climb
from .parallel import Pool
from .problem import Data
from .progress import Progress as Line
from .progress import timed
from .report import build_report, write_report

Progress = Callable[[str], None]


def _rig(rig, record) -> Rig:
    if rig is None:
        rig = getattr(record, "rig", None)
    if rig is None:
        return Rig()
    if isinstance(rig, Rig):
        return rig
    return load_rig(rig)


def check_sizes(paths) -> None:
    """:func:`~sma_core.record_checks.check_size` of each path that exists (a missing one
    is left to the loader, whose message names it)."""
    for p in paths:
        if Path(p).exists():
            record_checks.check_size(p)


def _record(record, rig):
    if isinstance(record, (Record, WireExperiment)):
        return record
    paths = [record] if isinstance(record, (str, os.PathLike)) else list(record)
    check_sizes(paths)
    return load_record(paths, rig=rig)


def _name(record) -> str:
    srcs = list(getattr(record, "sources", ()) or [])
    if not srcs:
        return "<record>"
    names = [Path(s).name or str(s) for s in srcs]
    return names[0] if len(names) == 1 else f"{names[0]} (+{len(names) - 1} more)"


def _check_out(out_dir, marker: str = "report.json") -> Path:
    return replaceable_output(out_dir, marker)


def _check_exclude(exclude: Sequence[str]) -> None:
    """Every withheld candidate must be a catalogue effect (a typo would withhold nothing)."""
    from ..effects import EFFECTS, UnknownEffectError
    bad = [e for e in exclude if e not in EFFECTS]
    if bad:
        raise UnknownEffectError(f"--exclude: unknown effect(s) {', '.join(bad)}; candidates are "
                                 f"{', '.join(EFFECTS)}")


@dataclass
class Checked:
    """A record that passed every check of :func:`check`, with the rig it is fitted with
    and the lines the checks have for the user (a stuck stretch cut out or kept)."""

    record: Record | WireExperiment
    rig: Rig
    notes: list[str] = field(default_factory=list)


def check(record, rig=None, *, effects: Sequence[EffectLike] = (),
          extra_candidates: Sequence[EffectLike] = (), free: Sequence[str] | None = None,
          exclude: Sequence[str] = (), on_stuck: str | None = None,
          on_jump: str | None = None) -> Checked:
    """Load ``record`` (unless given loaded) and check everything the user gave before any
    work: the record (:mod:`sma_core.record_checks`, see :func:`run`), the rig, the effect
    names, the withheld candidates and the free parameter names. Raises
    :class:`~sma_core.record.RecordError`, :class:`~sma_core.rig.RigError`,
    :class:`~sma_core.effects.UnknownEffectError` or :class:`KeyError`."""
    rig_obj = _rig(rig, record if isinstance(record, (Record, WireExperiment)) else None)
    # no rig given: the loader keeps the record's own (a bag holds the one its driver announced)
    rec = _record(record, rig_obj if rig is not None else None)
    resolve_effects(list(effects) + list(extra_candidates))
    _check_exclude(exclude)
    if isinstance(rec, WireExperiment):
        record_checks.raise_first(record_checks.find_implausible_wire(rec))
        return Checked(rec, rig_obj)
    if rig is None and rec.rig is not None:
        rig_obj = rec.rig if isinstance(rec.rig, Rig) else load_rig(rec.rig)
    notes = []
    if on_stuck is not None or on_jump is not None:
        on_stuck, on_jump = on_stuck or "refuse", on_jump or "refuse"
        rec = record_checks.check_for_fit(rec, on_stuck=on_stuck, on_jump=on_jump, rig=rig_obj)
        notes = [("stuck sensor, cut out: " if on_stuck == "split"
                  else "stuck sensor, kept as it is: ") + line for line in rec.meta.get("stuck", [])]
    else:
        record_checks.raise_first(record_checks.find_implausible(rec, rig_obj))
    model = Model(rig_obj, list(effects))
    for n in free or ():
        model.index(n)
    return Checked(rec, rig_obj, notes)


def run(record, out_dir, rig=None, progress: Progress | None = None, *,
        effects: Sequence[EffectLike] = (), extra_candidates: Sequence[EffectLike] = (),
        free: Sequence[str] | None = None, max_steps: int = 2, fraction: float = 0.7,
        workers: int | None = None, on_stuck: str | None = None, on_jump: str | None = None,
        mode: str = "diagnose", exclude: Sequence[str] = (), discovery: bool = True,
        design: bool = True, design_duration: float | None = None, cancel=None,
        engine=None) -> dict:
    """Fit, diagnose and climb (``max_steps`` additions; 0: diagnose the given model only);
    ``max_steps < 0``: fit only, no diagnosis. Writes the report; returns it.

    ``record``: as for :func:`diagnose`, or a :class:`Checked` record (checked already).
    When ``on_stuck`` (one of ``record_checks.ON_STUCK``) or ``on_jump`` (one of
    ``record_checks.ON_JUMP``) is given, a measurement record is first checked by
    :func:`~sma_core.record_checks.check_for_fit` (the one not given: its default,
    ``"refuse"``); a refusal is a :class:`~sma_core.record.RecordError`, raised
    before anything is written. Neither given (default): no stuck-sensor or clock-jump
    checks. Implausible values (wrong units, an absurd reading) are refused always.

    ``progress`` is called with :class:`~sma_core.identify.progress.Progress` lines (str,
    with stage, candidate k of N, elapsed and estimated time left as fields). ``cancel``
    (a :class:`threading.Event` or a callable returning True) stops the work: the worker
    pool is terminated and :class:`~sma_core.identify.parallel.Cancelled` raised; nothing
    is written. ``engine``: a :class:`~sma_core.identify.parallel.DaskEngine` that runs the
    tasks (default: a local process pool of ``workers``)."""
    t0 = time.perf_counter()
    say = timed(progress)
    out = _check_out(out_dir)
    checked = record if isinstance(record, Checked) else check(
        record, rig, effects=effects, extra_candidates=extra_candidates, free=free,
        exclude=exclude, on_stuck=on_stuck, on_jump=on_jump)
    rec, rig_obj = checked.record, checked.rig
    for line in checked.notes:
        say(line)
    if isinstance(rec, WireExperiment):
        from .wire_test import wire_report
        # the same candidates and steps as a record's ladder; a wire test's fits take seconds,
        # so "fit only" (max_steps < 0) still ranks the candidates once
        gone = {resolve_effect(x).name for x in exclude}
        offered = candidates_for(Model(rig_obj, list(effects)), exclude) + [
            x for x in extra_candidates if resolve_effect(x).name not in gone]
        return wire_report(rec, out, effects=effects, progress=say, fraction=fraction,
                           candidates=offered, max_steps=max(max_steps, 0))
    model = Model(rig_obj, list(effects))
    data = Data(rec, fraction)
    say(Line(f"record {_name(rec)}: {len(rec)} samples, {len(data.pieces)} segment(s), "
             f"channels {', '.join(data.channels)}"
             + (f" (not used: {', '.join(data.skipped)})" if data.skipped else ""), stage="load"))
    with Pool(rec, fraction, data.channels, workers=workers, cancel=cancel,
              engine=engine) as pool:
        if max_steps < 0:
            from .compare import compare
            from .fit import fit as fit_model
            from .ladder import Ladder, free_for
            result = fit_model(data, model, free_for(model, free), pool=pool, progress=say)
            ladder = Ladder([])
            ladder.add(result, compare(data, result.model), None)
        else:
            ladder = climb(data, model, free=free, max_steps=max_steps, extra=extra_candidates,
                           pool=pool, progress=say, exclude=exclude)
        beyond = None
        if max_steps >= 0 and mode == "diagnose":
            from .unexplained import beyond_catalogue
            beyond = beyond_catalogue(data, ladder, pool=pool, progress=say, record=_name(rec),
                                      discovery=discovery, design=design,
                                      design_duration=design_duration)
    report = build_report(ladder, data, _name(rec), seconds=time.perf_counter() - t0, mode=mode,
                          beyond=beyond, exclude=exclude)
    say(Line("writing the report", stage="report"))
    write_report(out, report, ladder, files=beyond.files if beyond is not None else None)
    say(Line(f"report in {out}", stage="report"))
    return report


def diagnose(record, out_dir, rig=None, progress: Progress | None = None, **kw) -> dict:
    """Fit the baseline, show where it fails, name the missing effect, add it, diagnose again.

    ``record``: a :class:`~sma_core.record.Record`, a wire experiment, a path
    (CSV, bag directory, wire test file) or a list of paths forming one
    experiment. ``rig``: a :class:`~sma_core.rig.Rig` or a rig YAML path
    (default: the record's, else the documented defaults). ``progress``:
    called with one line at a time. Keywords: ``effects`` (start model),
    ``extra_candidates`` (user effects to try), ``free``, ``max_steps``
    (default 2), ``fraction`` (fit share, default 0.7), ``workers``,
    ``on_stuck`` / ``on_jump`` (the record checks' choices; default: no checks), ``cancel``
    (see :func:`run`).
    Returns the report dict (also written to ``out_dir/report.json``).
    """
    return run(record, out_dir, rig, progress, **kw)


def fit(record, out_dir, rig=None, progress: Progress | None = None, *,
        effects: Sequence[EffectLike] = (), diagnosis: bool = True, **kw) -> dict:
    """Fit the model with ``effects`` and write the same report for it (its diagnosis too,
    without adding anything, unless ``diagnosis=False``)."""
    return run(record, out_dir, rig, progress, effects=effects,
               max_steps=0 if diagnosis else -1, mode="fit", **kw)





def design(record, out_dir, rig=None, progress: Progress | None = None, *,
           between: Sequence[str] | None = None, parameter: str | None = None,
           duration: float = 30.0, temperature_limit: float | None = None,
           effects: Sequence[EffectLike] = (), free: Sequence[str] | None = None,
           fraction: float = 0.7, workers: int | None = None, on_stuck: str | None = None,
           on_jump: str | None = None) -> dict:
    """The experiment alone (:mod:`sma_core.identify.design`): fit the model, refit the two
    candidates ``between`` (or take ``parameter``), design the profile of ``duration`` s;
    writes ``out_dir/experiment_profile.csv`` and ``out_dir/design.json`` atomically and
    returns the design dict (its ``experiment`` section as in report.json)."""
    from .compare import compare
    from .design import design_between, design_parameter
    from .diagnose import diagnose as diagnose_candidates
    from .fit import fit as fit_model
    from .ladder import free_for
    from .report import clean, write_files
    say = timed(progress)
    if (between is None) == (parameter is None):
        raise ValueError("give --between A,B or --parameter NAME")
    if between is not None:
        if len(between) != 2 or between[0] == between[1]:
            raise ValueError(f"--between needs two different effects, got {','.join(between)}")
        resolve_effects(list(between))
    out = _check_out(out_dir, "design.json")
    checked = check(record, rig, effects=effects, free=free, on_stuck=on_stuck, on_jump=on_jump)
    rec, rig_obj = checked.record, checked.rig
    if isinstance(rec, WireExperiment):
        raise ValueError("a wire test has no drive command to design; give an actuator record")
    model = Model(rig_obj, list(effects))
    if parameter is not None:
        model.index(parameter)
    data = Data(rec, fraction)
    with Pool(rec, fraction, data.channels, workers=workers) as pool:
        res = fit_model(data, model, free_for(model, free), pool=pool, progress=say)
        if between is not None:
            dg = diagnose_candidates(data, res, candidates=list(between), pool=pool, progress=say)
            a, b = dg.candidate(resolve_effects([between[0]])[0].name), \
                dg.candidate(resolve_effects([between[1]])[0].name)
            first, second = sorted((a, b), key=lambda c: c.delta_bic)
            why = (f"{first.effect} (delta BIC {first.delta_bic:+.1f}) and {second.effect} "
                   f"({second.delta_bic:+.1f}) on {_name(rec)}: "
                   + ("within" if second.delta_bic - first.delta_bic < 10 else "apart by")
                   + f" {second.delta_bic - first.delta_bic:.1f}")
            d = design_between(data, first.model, second.model, [first.effect, second.effect],
                               compare(data, first.model), dg.scorer, duration=duration,
                               temperature_limit=temperature_limit, pool=pool, progress=say,
                               why=why)
            cands = [{"effect": c.effect, "delta_bic": c.delta_bic, "fit_percent": c.fit_percent,
                      "parameters": {n: c.model[n] for n in c.model.names
                                     if n.startswith(c.effect + ".")}} for c in dg.candidates]
        else:
            from .scoring import Scorer
            comp = compare(data, res.model)
            d = design_parameter(data, res.model, parameter, comp, Scorer(comp),
                                 duration=duration, temperature_limit=temperature_limit,
                                 pool=pool, progress=say)
            cands = []
    report = clean({"record": _name(rec), "experiment": d.to_dict("experiment_profile.csv"),
                    "candidates": cands, "model": list(model.effect_names),
                    "parameters": res.parameters(),
                    "warnings": list(res.warnings)})
    import json
    write_files(out, {"experiment_profile.csv": d.csv(),
                      "design.json": json.dumps(report, indent=2, allow_nan=False)}, "design.json")
    say(f"design in {out}")
    return report


__all__ = ["design", "diagnose", "fit", "run"]
