"""The diagnosis report: ``report.json`` (schema of shared/spec/data-format.md), PNGs, one HTML page.

:func:`build_report` turns a :class:`~sma_core.identify.ladder.Ladder` (rung 0
carries the diagnosis of the start model) into the report dict: the spec's
keys (``record``, ``baseline``, ``where_it_fails``, ``candidates``,
``verdict``) and more (``segments``: which data were fitted and which held
out; ``links``; ``residual_tests``; ``ladder``; ``bic_method``; parameter
uncertainty and identifiability warnings). :func:`write_report` writes the
JSON, the figures of :mod:`sma_core.identify.plots` and ``report.html``
(:mod:`sma_core.identify.html`) into a directory **atomically**: everything
goes to a temporary sibling directory first, which replaces ``out_dir`` only
when complete, so a failure leaves either the old report or none, never half
of one.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..files import atomic_directory, replaceable_output
from . import plots
from .compare import compare
from .diagnose import BIC_VERDICT
from .ladder import Ladder
from .localise import EXCESS_OK
from .problem import OUTPUTS, Data
from .rig_prior import findings as rig_findings

REPORT_VERSION = 1


def clean(x: Any) -> Any:
    """JSON-safe copy: numpy scalars/arrays to Python, NaN and inf to None."""
    if isinstance(x, dict):
        return {str(k): clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return clean(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def _fit_dict(fits: dict[str, float]) -> dict[str, float | None]:
    """Every output channel of the spec, None where the record has none."""
    return {c: fits.get(c) for c in OUTPUTS}


def _candidate_rows(dg) -> list[dict]:
    return [{
        "effect": c.effect, "rank": c.rank, "fit_percent": _fit_dict(c.fit_percent),
        "fit_gain": c.fit_gain, "delta_bic": c.delta_bic, "bic": c.bic, "k": c.k,
        "evidence": c.evidence, "signature_present": c.signature["present"],
        "signature": c.signature, "refit": c.refit, "start": c.start, "solver": c.solver,
        "parameters": {n: c.model[n] for n in c.model.names if n.startswith(c.effect + ".")},
    } for c in dg.candidates]


def _uncertainty(fit_result) -> dict:
    m = fit_result.model
    return {n: {"value": m[n], "std": fit_result.std.get(n), "unit": m.spec(n).unit,
                "identifiable": fit_result.identifiable.get(n)} for n in fit_result.free}


def build_report(ladder: Ladder, data: Data, record_name: str, *, seconds: float | None = None,
                 mode: str = "diagnose", beyond=None, exclude=()) -> dict:
    """The report dict of a climbed ladder (see the module docstring); ``beyond``: the
    :class:`~sma_core.identify.unexplained.Beyond` of the ladder (the verdict's "not in the
    catalogue" keys, the ``discovery`` and ``experiment`` sections); ``exclude``: the
    candidates withheld."""
    r0 = ladder.rungs[0]
    dg = r0.diagnosis
    base_fit = r0.fit
    comp = dg.comparison if dg is not None else r0.comparison
    base_model = dg.baseline if dg is not None else base_fit.model
    free = base_fit.free
    rep: dict = {
        "report_version": REPORT_VERSION,
        "mode": mode,
        "record": record_name,
        "segments": data.describe_segments(),
        "channels": list(data.channels),
        "channels_not_used": dict(data.skipped),
        "noise_level": dict(data.noise),
        "baseline": {
            "effects": list(base_model.effect_names),
            "parameters": {n: base_model[n] for n in free},
            "fit_percent": _fit_dict(comp.fit_percent),
            "fit_percent_fit_segment": _fit_dict(comp.fit_percent_fit),
            "bic": dg.bic if dg is not None else r0.bic,
            "k": len(free),
            "uncertainty": _uncertainty(base_fit),
            "warnings": list(base_fit.warnings),
            "rig": base_model.rig_with_values().to_mapping(),
            "rig_constants": rig_findings(base_model, free, base_fit.std),
            "fit_stages": base_fit.stages,
            "fit_seconds": base_fit.seconds,
        },
    }
    if dg is not None:
        loc = dg.localisation
        rows = sorted(loc.regimes, key=lambda r: -(r["share_of_error"] - r["share_of_time"]))
        rep["where_it_fails"] = rows
        rep["links"] = loc.links
        rep["faulty_links"] = loc.faulty
        rep["summary"] = loc.summary
        rep["residual_tests"] = loc.residual_tests
        rep["candidates"] = _candidate_rows(dg)
        rep["verdict"] = dict(dg.verdict)
        rep["bic_method"] = dict(dg.scorer.describe(), verdict_threshold=BIC_VERDICT)
        rep["diagnosis_seconds"] = dg.seconds
    else:
        rep["where_it_fails"], rep["candidates"] = [], []
        rep["verdict"] = {"missing_effect": None, "confidence": "low",
                          "reason": "no diagnosis was run (fit only)"}
    rep["ladder"] = ladder.to_list()
    for step, rung in zip(rep["ladder"], ladder.rungs):
        step["fit_percent"] = _fit_dict(step["fit_percent"])
        step["warnings"] = list(rung.fit.warnings)
        step["uncertainty"] = _uncertainty(rung.fit)
        step["rig_constants"] = rig_findings(rung.fit.model, rung.fit.free, rung.fit.std)
        if rung.diagnosis is not None and step["step"] > 0:
            step["candidates"] = _candidate_rows(rung.diagnosis)
            step["summary"] = list(rung.diagnosis.localisation.summary)
    # the rig constants as the last model of the ladder (its effects found) fits them: a
    # missing effect can pull a constant off in the baseline's fit
    rep["rig_constants"] = rep["ladder"][-1]["rig_constants"]
    rep["verdict"]["rig_constants_off"] = [f["name"] for f in rep["rig_constants"] if f["off"]]
    rep["excluded_candidates"] = list(exclude)
    if beyond is not None:
        rep["verdict"].update({k: v for k, v in beyond.verdict.items() if k != "reason"})
        if beyond.verdict.get("not_in_catalogue"):
            rep["verdict"]["not_in_catalogue_reason"] = beyond.verdict["reason"]
            if beyond.verdict.get("added_but_link_still_fails") and rep["verdict"].get("missing_effect"):
                rep["verdict"]["confidence"] = "low"
                rep["verdict"]["reason"] = (rep["verdict"].get("reason", "") + "; confidence "
                                            "lowered: after the ladder its link still fails, so "
                                            "it explains only part of the error")
        else:
            rep["verdict"]["not_in_catalogue"] = False
        rep.update(beyond.report_sections())
    else:
        rep["discovery"], rep["experiment"] = None, None
    if seconds is not None:
        rep["seconds"] = seconds
    return clean(rep)


def _figures(directory: Path, ladder: Ladder, report: dict) -> list[str]:
    names = []
    r0 = ladder.rungs[0]
    dg = r0.diagnosis
    base = dg.comparison if dg is not None else r0.comparison
    improved, label = None, ""
    if len(ladder.rungs) > 1:
        improved, label = ladder.rungs[-1].comparison, "+ " + ", ".join(
            r.added for r in ladder.rungs[1:])
    elif dg is not None and dg.verdict.get("missing_effect"):
        name = dg.verdict["missing_effect"]
        improved, label = compare(base.data, dg.candidate(name).model), f"+ {name}"
    for k in range(len(base.data.pieces)):
        fname = "compare.png" if k == 0 else f"compare_{k}.png"
        plots.plot_compare(directory / fname, base, improved, label, piece=k)
        names.append(fname)
        if k >= 3:
            break
    if dg is not None:
        loc = dg.localisation
        if loc.links:
            plots.plot_links(directory / "links.png", loc.links, EXCESS_OK)
            names.append("links.png")
        plots.plot_regimes(directory / "regimes.png", loc.regimes, base.channels)
        plots.plot_residuals(directory / "residuals.png", loc.residual_tests)
        plots.plot_candidates(directory / "candidates.png", report["candidates"], BIC_VERDICT)
        names += ["regimes.png", "residuals.png", "candidates.png"]
    plots.plot_ladder(directory / "ladder.png", report["ladder"])
    names.append("ladder.png")
    return names


def write_report(out_dir: str | os.PathLike, report: dict, ladder: Ladder | None = None,
                 extra_figures: Callable[[Path], list[str]] | None = None,
                 files: dict[str, str] | None = None) -> Path:
    """Write report.json, the PNGs, report.html and ``files`` (name -> text: the discovered
    effect, the experiment's command profile) into ``out_dir`` atomically.

    ``out_dir`` may not exist yet, be empty, or hold an earlier report (it has
    a report.json); anything else is refused, to never delete a user's files.
    """
    out = replaceable_output(out_dir, "report.json")
    with atomic_directory(out) as tmp:
        figures = _figures(tmp, ladder, report) if ladder is not None else []
        if extra_figures is not None:
            figures += extra_figures(tmp)
        for name, text in (files or {}).items():
            (tmp / name).write_text(text)
        report = dict(report, figures=figures)
        (tmp / "report.json").write_text(json.dumps(clean(report), indent=2, allow_nan=False))
        from .html import render_html
        (tmp / "report.html").write_text(render_html(report, tmp))
    return out


def write_files(out_dir: str | os.PathLike, files: dict[str, str], marker: str) -> Path:
    """Write ``files`` (name -> text, ``marker`` among them) as the whole of ``out_dir``,
    atomically; an ``out_dir`` that holds other files and no ``marker`` is refused."""
    replaceable_output(out_dir, marker)
    with atomic_directory(out_dir) as tmp:
        for name, text in files.items():
            (tmp / name).write_text(text)
    return Path(out_dir)


def load_model(path: str | os.PathLike, *, rung: int = -1,
               effect_files: dict[str, str] | None = None):
    """The model a report.json describes, to simulate or run as a twin.

    ``rung`` picks a step of the report's ``ladder`` (default -1: the last, the model
    with every effect the diagnosis added; 0: the fitted start model): its
    ``effects`` and fitted ``parameters`` on the report's rig (``baseline.rig``,
    the bench constants with any fitted ones). ``path`` is the report.json or its
    directory. An effect that is not in the catalogue (a user's file) is found
    through ``effect_files`` ({effect name: "file.py:Class"}). ValueError naming
    the file and what is missing or wrong."""
    from ..model import Model
    from ..rig import Rig, RigError
    f = Path(path)
    if f.is_dir():
        f = f / "report.json"
    try:
        report = json.loads(f.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"{f}: cannot read the report: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{f}:{exc.lineno}:{exc.colno}: not JSON: {exc.msg}") from None
    try:
        steps = report["ladder"]
        step = steps[rung]
        effects, parameters = list(step["effects"]), dict(step["parameters"])
        rig_values = report["baseline"]["rig"]
    except (KeyError, IndexError, TypeError) as exc:
        raise ValueError(f"{f}: not a diagnosis report of this suite (ladder step {rung} with "
                         f"effects and parameters, baseline.rig): missing {exc}") from None
    files = dict(effect_files or {})
    try:
        rig = Rig.from_mapping(rig_values, source=f"{f} baseline.rig")
        return Model(rig, [files.get(e, e) for e in effects],
                     {k: v for k, v in parameters.items() if v is not None})
    except (KeyError, ValueError, RigError) as exc:
        msg = exc.args[0] if exc.args else exc
        raise ValueError(f"{f}: ladder step {rung} (effects {effects}): {msg}") from None


__all__ = ["REPORT_VERSION", "build_report", "clean", "load_model", "write_files", "write_report"]
