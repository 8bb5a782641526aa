"""The candidate physical effects, one file each, and the registry of names.

``resolve_effect`` turns what a user gives (an id, an Effect class or instance,
or ``"path/to/file.py:ClassName"`` / ``"package.module:ClassName"``) into an
Effect instance; an unknown name is an error listing the known ones.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Iterable, Union

from .base import HOOKS, LINKS, REGIMES, Effect, Parameter, Signature, qualified
from .convection_temperature_dependence import ConvectionTemperatureDependence
from .coulomb_friction import CoulombFriction
from .latent_heat import LatentHeat
from .martensite_stiffness import MartensiteStiffness
from .phase_dependent_resistance import PhaseDependentResistance
from .sensor_offset import SensorOffset
from .stress_dependent_transformation import StressDependentTransformation
from .tablet_dynamics import TabletDynamics
from .temperature_sensor_lag import TemperatureSensorLag
from .tension_saturation import TensionSaturation
from .thermal_expansion import ThermalExpansion
from .wire_slack import WireSlack

#: The candidate table of shared/spec/model.md, in its order.
CANDIDATES: tuple[type[Effect], ...] = (
    LatentHeat, StressDependentTransformation, MartensiteStiffness, PhaseDependentResistance,
    TabletDynamics, ConvectionTemperatureDependence, CoulombFriction, TemperatureSensorLag,
    WireSlack, SensorOffset, ThermalExpansion, TensionSaturation,
)
EFFECTS: dict[str, type[Effect]] = {cls.name: cls for cls in CANDIDATES}

EffectLike = Union[str, Effect, type]


class UnknownEffectError(ValueError):
    """An effect name that is neither a candidate nor a loadable user class."""


def _load_user_class(spec: str) -> type[Effect]:
    target, _, cls_name = spec.rpartition(":")
    if target.endswith(".py"):
        path = Path(target)
        if not path.is_file():
            raise UnknownEffectError(f"effect {spec!r}: file {path} does not exist")
        # A unique, registered module name: numba's disk cache finds hooks by module name.
        digest = hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:10]
        mod_name = f"sma_user_effect_{path.stem}_{digest}"
        module = sys.modules.get(mod_name)
        if module is None:
            mod_spec = importlib.util.spec_from_file_location(mod_name, path)
            module = importlib.util.module_from_spec(mod_spec)
            sys.modules[mod_name] = module
            try:
                mod_spec.loader.exec_module(module)
            except BaseException:
                del sys.modules[mod_name]
                raise
    else:
        try:
            module = importlib.import_module(target)
        except ImportError as exc:
            raise UnknownEffectError(f"effect {spec!r}: cannot import module {target!r}: {exc}") from exc
    cls = getattr(module, cls_name, None)
    if not (isinstance(cls, type) and issubclass(cls, Effect)):
        raise UnknownEffectError(f"effect {spec!r}: {cls_name!r} is not an Effect subclass in {target}")
    return cls


def resolve_effect(effect: EffectLike) -> Effect:
    """An Effect instance for a name, class, instance or ``"file.py:Class"`` spec."""
    if isinstance(effect, Effect):
        type(effect).validate_class()
        return effect
    if isinstance(effect, type):
        if not issubclass(effect, Effect):
            raise UnknownEffectError(f"{effect!r} is not an Effect subclass")
        effect.validate_class()
        return effect()
    if isinstance(effect, str):
        if effect in EFFECTS:
            return EFFECTS[effect]()
        if ":" in effect:
            cls = _load_user_class(effect)
            cls.validate_class()
            return cls()
        raise UnknownEffectError(f"unknown effect {effect!r}; known effects: {', '.join(EFFECTS)} "
                                 f"(or give your own as 'path/to/file.py:ClassName')")
    raise UnknownEffectError(f"cannot make an effect from {effect!r}")


def resolve_effects(effects: Iterable[EffectLike]) -> list[Effect]:
    """Resolve several effects; names must be unique."""
    out = [resolve_effect(e) for e in effects]
    names = [e.name for e in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UnknownEffectError(f"effect(s) given twice: {dup}")
    return out


__all__ = ["CANDIDATES", "EFFECTS", "Effect", "HOOKS", "LINKS", "Parameter", "REGIMES",
           "Signature", "UnknownEffectError", "qualified", "resolve_effect", "resolve_effects"]
