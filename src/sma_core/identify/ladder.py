"""The ladder: model versions of one record, each with one more effect, and the error falling.

Rung 0 is the baseline (the paper's model, plus any effects the user started
with). Each diagnosis that names a missing effect adds a rung: the effect is
added, the model refitted (a whole staged multi-start fit from the
candidate's refit: every free parameter and the effect's), compared
on the held-out segment, and diagnosed again, so a second missing effect is
found after the first. The climb stops when the verdict is ``null`` or after
``max_steps`` additions.

Every rung is scored with the **same** :class:`~sma_core.identify.scoring.Scorer`
(effective sample counts from rung 0's held-out residuals), so the BIC values
of the rungs are comparable and their differences are the ``delta BIC`` of
each step.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

from ..effects import CANDIDATES, EffectLike, resolve_effect
from ..model import Model
from .compare import Comparison, compare
from .diagnose import Diagnosis, diagnose
from .fit import FitResult, fit
from .parallel import Pool
from .problem import Data
from .scoring import Scorer

Progress = Callable[[str], None]


@dataclasses.dataclass
class Rung:
    """One model version: its effects, fitted parameters, held-out fit %, BIC."""

    effects: list[str]
    added: str | None
    parameters: dict[str, float]
    fit_percent: dict[str, float]
    bic: float
    k: int
    fit: FitResult
    comparison: Comparison
    diagnosis: Diagnosis | None = None

    def to_dict(self) -> dict:
        return {"effects": list(self.effects), "added": self.added,
                "parameters": dict(self.parameters), "fit_percent": dict(self.fit_percent),
                "bic": self.bic, "k": self.k,
                "verdict": None if self.diagnosis is None else dict(self.diagnosis.verdict)}


@dataclasses.dataclass
class Ladder:
    """The rungs of one record and the scorer that makes their BIC comparable."""

    rungs: list[Rung]
    scorer: Scorer | None = None

    def add(self, fit_result: FitResult, comparison: Comparison, added: str | None) -> Rung:
        if self.scorer is None:
            self.scorer = Scorer(comparison)
        k = len(fit_result.free)
        rung = Rung(effects=list(fit_result.model.effect_names), added=added,
                    parameters=fit_result.parameters(), fit_percent=comparison.fit_percent,
                    bic=self.scorer.bic(comparison, k), k=k, fit=fit_result, comparison=comparison)
        self.rungs.append(rung)
        return rung

    def to_list(self) -> list[dict]:
        out = []
        for i, r in enumerate(self.rungs):
            d = r.to_dict()
            d["step"] = i
            d["delta_bic"] = None if i == 0 else r.bic - self.rungs[i - 1].bic
            out.append(d)
        return out


def free_for(model: Model, free: Sequence[str] | None = None) -> list[str]:
    """The free set of a fit: the given names (default: :meth:`Model.default_free`, the paper's
    seven and the rig constants known to a tolerance) and every effect parameter of the model."""
    base = list(free) if free is not None else list(model.default_free())
    return base + [n for n in model.names if "." in n and n not in base]


def candidates_for(model: Model, exclude: Sequence[str]):
    """The catalogue's candidates not in ``model`` and not withheld."""
    return [c for c in CANDIDATES if c.name not in model.effect_names and c.name not in exclude]


def climb(data: Data, model: Model, *, free: Sequence[str] | None = None, max_steps: int = 3,
          extra: Sequence[EffectLike] = (), pool: Pool | None = None,
          progress: Progress | None = None, first_fit: FitResult | None = None,
          exclude: Sequence[str] = ()) -> Ladder:
    """Fit, diagnose, add the verdict, refit, diagnose again ... (see the module docstring).

    ``max_steps=0`` fits and diagnoses the start model only. ``exclude``: effect ids withheld
    from the candidates (ruled out by the user, or hidden by a test).
    """
    say = progress or (lambda _m: None)
    ladder = Ladder([])
    say(f"fit of the start model {list(model.effect_names) or '(baseline)'}")
    result = first_fit if first_fit is not None else fit(data, model, free_for(model, free),
                                                         pool=pool, progress=say)
    added = None
    extra_left = list(extra)
    for step in range(max_steps + 1):
        comp = compare(data, result.model)
        rung = ladder.add(result, comp, added)
        say(f"rung {step}: effects {rung.effects or '(baseline)'}, held-out fit % "
            + ", ".join(f"{c} {v:.2f}" for c, v in rung.fit_percent.items()))
        rung.diagnosis = diagnose(data, result, candidates=candidates_for(result.model, exclude),
                                  extra=[x for x in extra_left
                                         if resolve_effect(x).name not in set(exclude)],
                                  pool=pool, progress=say)
        name = rung.diagnosis.verdict["missing_effect"]
        say(f"verdict: {name or 'nothing is missing'}"
            + (f" ({rung.diagnosis.verdict['confidence']})" if name else ""))
        if name is None or step == max_steps:
            break
        cand = rung.diagnosis.candidate(name)
        effect = next(e for e in cand.model.effects if e.name == name)
        extra_left = [x for x in extra_left if resolve_effect(x).name != name]
        start = cand.model
        say(f"adding {name} and refitting")
        result = fit(data, start, free_for(start, free), pool=pool, progress=say)
        added = effect.name
    return ladder


__all__ = ["Ladder", "Rung", "climb", "free_for"]
