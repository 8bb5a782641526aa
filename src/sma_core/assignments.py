"""A model as a user types it: a rig, effects, and ``name=value`` parameter settings.

The plant's ``effect_parameters``, the controller's ``model_parameters`` and
``./sma bench --set`` all parse with :func:`parse_assignments`: each entry is
``name=value`` with a non-empty name and a finite number, and a name is given
once. What the names mean is the model's business (``Model.with_parameters``
refuses an unknown one, naming the known ones); :func:`build_model` puts the
three together with errors that name what the user gave.
"""

from __future__ import annotations

import math
from collections.abc import Iterable


class AssignmentError(ValueError):
    """A ``name=value`` entry that is not one; the message names it."""


def parse_assignments(entries: Iterable[str], what: str = "parameters",
                      example: str = "latent_heat.delta_H=20000") -> dict[str, float]:
    """``["name=value", ...]`` -> ``{name: value}``; AssignmentError naming a bad entry."""
    values: dict[str, float] = {}
    for entry in entries:
        name, sep, text = str(entry).partition("=")
        name = name.strip()
        if not sep or not name:
            raise AssignmentError(f"{what}: {entry!r} is not of the form name=value "
                                  f"(e.g. {example})")
        try:
            value = float(text)
        except ValueError:
            raise AssignmentError(f"{what}: {entry!r}: {text.strip()!r} is not a number") from None
        if not math.isfinite(value):
            raise AssignmentError(f"{what}: {entry!r}: the value must be finite")
        if name in values:
            raise AssignmentError(f"{what}: {name!r} given twice")
        values[name] = value
    return values


def build_model(rig=None, effects=(), parameters=(),
                names=("rig", "effects", "effect_parameters")):
    """A :class:`sma_core.model.Model` from ``rig`` (a shipped rig's name, a rig file, a
    Rig, or None: the documented defaults), ``effects`` (ids or ``file.py:Class``) and
    ``parameters`` (``"name=value"`` entries, or a mapping).

    ValueError ``<name>: <reason>``, with ``names`` naming the three as the caller's user
    knows them (the plant's parameters, ``./sma bench``'s options)."""
    from .effects import UnknownEffectError
    from .model import Model
    from .rig import Rig, load_rig
    try:
        rig = rig if isinstance(rig, Rig) else load_rig(rig or None)
    except ValueError as error:
        raise ValueError(f"{names[0]}: {error}") from None
    values = (dict(parameters) if isinstance(parameters, dict)
              else parse_assignments(parameters, names[2]))
    try:
        model = Model(rig, list(effects))
    except (UnknownEffectError, TypeError, ValueError) as error:
        raise ValueError(f"{names[1]}: {error}") from None
    try:
        return model.with_parameters(values)
    except KeyError as error:
        raise ValueError(f"{names[2]}: {error.args[0]}") from None
    except ValueError as error:
        raise ValueError(f"{names[2]}: {error}") from None


__all__ = ["AssignmentError", "build_model", "parse_assignments"]
