"""What the catalogue leaves unexplained: the "not in the catalogue" verdict, and what follows it.

Called after the ladder (:func:`sma_core.identify.ladder.climb`) on its best
model, the last rung. Its diagnosis has the link tests, the regime split and
the residual tests of that model (:mod:`sma_core.identify.localise`). The
verdict is **not in the catalogue** when the last diagnosis names no effect
(no candidate is worth its parameters) and yet

* a link's error beyond the noise stays above the link tests' resolution
  (:data:`sma_core.identify.localise.EXCESS_OK`): that link group is named; or
* the whole chain's error beyond the noise is above the resolution although no
  link can be named (the error is then "not placed"), or a held-out residual
  is not white (:data:`NOT_WHITE` of its lags outside the 99 % bounds) while
  its error beyond the noise is above half the resolution.

The verdict says which link, which regime holds most of the error, how much
of the error is left (fit % and the excess beyond the noise), and that no
candidate explains it. An effect the ladder added whose own link still fails
explained only part of the error: it may have bent the model toward the
error rather than explain it, so the first verdict's confidence is lowered to
``low`` and the reason says so.

:func:`beyond_catalogue` then runs term discovery at the failing link
(:mod:`sma_core.identify.discovery`) and, when two candidates are not told
apart or a parameter is not identifiable, the experiment design
(:mod:`sma_core.identify.design`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from ..effects import resolve_effect
from .ladder import Ladder
from .localise import EXCESS_OK, excess_by_channel
from .problem import Data
from .terms import DOWNSTREAM_LINKS, THERMAL_LINKS

#: Share of residual-test lags outside the 99 % bounds above which a residual is "not white".
NOT_WHITE = 0.2

Progress = Callable[[str], None]


def assess(ladder: Ladder) -> dict:
    """The "not in the catalogue" verdict of the ladder's best model (module docstring)."""
    last = ladder.rungs[-1]
    dg = last.diagnosis
    if dg is None:
        return {"not_in_catalogue": False, "reason": "no diagnosis was run"}
    if dg.verdict.get("missing_effect"):
        return {"not_in_catalogue": False,
                "reason": (f"the last diagnosis still names a catalogue effect "
                           f"({dg.verdict['missing_effect']}): the ladder stopped at its step "
                           "limit, not at the end of the catalogue")}
    loc = dg.localisation
    fits = dg.comparison.fit_percent
    ex = excess_by_channel(dg.comparison)
    faulty = list(loc.faulty)
    groups: list[str] = []
    if set(faulty) & set(THERMAL_LINKS):
        groups += list(THERMAL_LINKS)
    if set(faulty) & set(DOWNSTREAM_LINKS):
        groups += list(DOWNSTREAM_LINKS)
    not_white = [c for c, t in loc.residual_tests.items()
                 if t["share_outside"] > NOT_WHITE and ex.get(c, 0.0) > EXCESS_OK / 2]
    unplaced = [c for c, v in ex.items() if v > EXCESS_OK]
    if not groups and not unplaced and not not_white:
        return {"not_in_catalogue": False,
                "reason": ("every link is within the link tests' resolution "
                           f"({EXCESS_OK:.0%} beyond the noise) and the residuals are white "
                           "within what the noise explains: nothing is left to explain"),
                "error_left": ex}
    scores = {lk["link"]: lk["excess_error"] for lk in loc.links}
    chans = (("T_a", "T_b") if groups[:1] == ["heat"] else ("theta", "torque")) if groups \
        else tuple(unplaced or not_white)
    rows = [r for r in loc.regimes if r["channel"] in chans and r["concentration"] is not None
            and r["share_of_time"] >= 0.05]
    rows.sort(key=lambda r: -(r["share_of_error"] - r["share_of_time"]))
    regime = rows[0] if rows else None
    added = [r.added for r in ladder.rungs[1:] if r.added]
    partial = []
    for name in added:
        try:
            link = type(resolve_effect(name)).signature.link
        except Exception:
            continue
        if link in groups:
            partial.append(name)
    if groups:
        where = ("the heat/temperature link" if groups[0] == "heat"
                 else "the phase/tension/mechanics links")
        if set(THERMAL_LINKS) <= set(groups) and set(DOWNSTREAM_LINKS) <= set(groups):
            where = "both the heat/temperature and the phase/tension/mechanics links"
    elif unplaced:
        where = "no link that the link tests can name (the error is near their resolution)"
    else:
        where = "no link: the residual is not white"
    reason = (f"no catalogue candidate is worth its parameters, yet the best model "
              f"({', '.join(last.effects) or 'baseline'}) leaves "
              + ", ".join(f"{c} {ex[c]:.1%}" for c in ex)
              + " of the variation unexplained beyond the noise (held-out fit "
              + ", ".join(f"{c} {fits[c]:.2f} %" for c in fits) + f"); the error is in {where}")
    if regime:
        reason += (f", and {regime['share_of_error']:.0%} of the {regime['channel']} error falls "
                   f"in '{regime['region']}' ({regime['share_of_time']:.0%} of the time)")
    if partial:
        reason += (f"; {', '.join(partial)} was added by the ladder but its link still fails: it "
                   "explains only part of the error")
    return {"not_in_catalogue": True, "link": groups[0] if groups else None,
            "links": groups, "where": where,
            "regime": None if regime is None else {
                "region": regime["region"], "channel": regime["channel"],
                "share_of_error": regime["share_of_error"],
                "share_of_time": regime["share_of_time"], "fit_percent": regime["fit_percent"]},
            "error_left": ex, "link_excess": scores, "fit_percent": fits,
            "not_white": not_white, "added_but_link_still_fails": partial, "reason": reason}


@dataclasses.dataclass
class Beyond:
    """What follows the ladder: the verdict's extension, discovery, the experiment, files."""

    verdict: dict
    discovery: object | None = None
    experiment: dict | None = None
    files: dict[str, str] = dataclasses.field(default_factory=dict)

    def report_sections(self) -> dict:
        disc = None
        if self.discovery is not None:
            name = "discovered.py" if self.discovery.survived else None
            disc = self.discovery.to_dict(name)
        return {"discovery": disc, "experiment": self.experiment}


def beyond_catalogue(data: Data, ladder: Ladder, *, pool=None, progress: Progress | None = None,
                     record: str = "the record", discovery: bool = True,
                     design: bool = True, design_duration: float | None = None) -> Beyond:
    """The "not in the catalogue" verdict; discovery at the failing link; the next experiment."""
    say = progress or (lambda _m: None)
    verdict = assess(ladder)
    out = Beyond(verdict)
    last = ladder.rungs[-1]
    if verdict.get("not_in_catalogue"):
        say("not in the catalogue: " + verdict["reason"])
        if discovery:
            from .discovery import discover
            groups = verdict["links"] or list(THERMAL_LINKS + DOWNSTREAM_LINKS)
            found = discover(data, last.fit, groups, ladder.scorer, pool=pool, progress=say,
                             record=record)
            out.discovery = found
            if found.survived:
                out.files["discovered.py"] = found.source
    if design:
        from .design import propose
        exp = propose(data, ladder, pool=pool, progress=say, duration=design_duration)
        if exp is not None:
            out.experiment, files = exp
            out.files.update(files)
    return out


__all__ = ["Beyond", "NOT_WHITE", "assess", "beyond_catalogue"]
