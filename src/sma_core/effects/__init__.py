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
from collections.abc import Iterable
from pathlib import Path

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

EffectLike = str | Effect | type


class UnknownEffectError(ValueError):
    """An effect name that is neither a candidate nor a loadable user class."""


def _user_frame(exc: BaseException, path: Path) -> int | None:
    """The line of ``path`` where ``exc`` passed last (None when it never did)."""
    line = None
    tb = exc.__traceback__
    target = str(path.resolve())
    while tb is not None:
        if str(Path(tb.tb_frame.f_code.co_filename).resolve()) == target:
            line = tb.tb_lineno
        tb = tb.tb_next
    return line


def _import_failure(spec: str, path: Path | None, target: str, exc: BaseException) -> str:
    """One line: which file and line failed to import, and why."""
    if isinstance(exc, SyntaxError) and exc.filename:
        where = f"{exc.filename}, line {exc.lineno}"
        return f"effect {spec!r}: {where}: syntax error: {exc.msg}"
    line = _user_frame(exc, path) if path is not None else None
    where = f"{path}, line {line}" if line is not None else str(path or target)
    what = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return f"effect {spec!r}: {where}: importing it raised {what}"


def _load_user_class(spec: str) -> type[Effect]:
    """The class named by ``"path/to/file.py:Class"`` or ``"package.module:Class"``.

    Every way the file can fail is an :class:`UnknownEffectError` of one line naming
    the file, the line and what is wrong: missing file, syntax error, an exception
    while importing (the file's own line it passed through), no such class, a class
    that is not an Effect."""
    target, _, cls_name = spec.rpartition(":")
    path = None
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
            except (Exception, SystemExit) as exc:
                del sys.modules[mod_name]
                raise UnknownEffectError(_import_failure(spec, path, target, exc)) from None
            except BaseException:
                del sys.modules[mod_name]
                raise
    else:
        try:
            module = importlib.import_module(target)
        except ImportError as exc:
            raise UnknownEffectError(f"effect {spec!r}: cannot import module {target!r}: "
                                     f"{exc}") from None
        except (Exception, SystemExit) as exc:
            raise UnknownEffectError(_import_failure(spec, None, target, exc)) from None
    where = str(path) if path is not None else target
    cls = getattr(module, cls_name, None)
    if cls is None:
        found = sorted(n for n, v in vars(module).items()
                       if isinstance(v, type) and issubclass(v, Effect) and v is not Effect
                       and v.__module__ == module.__name__)
        raise UnknownEffectError(f"effect {spec!r}: {where} defines no {cls_name!r}"
                                 + (f"; its Effect classes: {', '.join(found)}" if found
                                    else "; it defines no Effect class"))
    if not (isinstance(cls, type) and issubclass(cls, Effect)):
        raise UnknownEffectError(f"effect {spec!r}: {where}{_line_of(cls)}: {cls_name!r} is not "
                                 "an Effect subclass (class Name(sma_core.effects.Effect))")
    return cls


def _line_of(obj) -> str:
    """``", line N"`` of where ``obj`` is defined, when inspect can tell."""
    import inspect
    try:
        return f", line {inspect.getsourcelines(obj)[1]}"
    except (OSError, TypeError):
        return ""


def _user_effect(spec: str) -> Effect:
    """An instance of the user's class, checked against the contract (one-line errors: a
    class that breaks the contract is a TypeError, as :meth:`Effect.validate_class` raises)."""
    cls = _load_user_class(spec)
    where = f"{spec.rpartition(':')[0]}{_line_of(cls)}"
    try:
        cls.validate_class()
    except TypeError as exc:
        why = str(exc).removeprefix(f"effect class {cls.__module__}.{cls.__qualname__}: ")
        raise TypeError(f"effect {spec!r}: {where}: {cls.__name__} is not a valid effect: "
                        f"{why}") from None
    try:
        return cls()
    except Exception as exc:
        raise UnknownEffectError(f"effect {spec!r}: {where}: making an instance raised "
                                 f"{type(exc).__name__}: {exc}") from None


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
            return _user_effect(effect)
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
