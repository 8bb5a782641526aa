"""The contract of an effect: a named, switchable physical part of the model.

An effect is a small class. It has an ``name`` (the id used by the simulator,
the fitter and every report), a one-line physical ``story``, ``parameters``
with units and bounds, the ``signature`` it explains in the residuals, and one
or more *hooks*: plain Python functions, compiled by numba into the simulation
kernel, each of which receives a quantity of the baseline model and returns it
modified. Hooks of several effects chain in the model's effect order.

Each hook's last argument ``p`` is the effect's own parameter vector, in the
order of ``parameters`` (SI units). ``s`` is the effect's own per-wire state
(0.0 when the effect has none). The hooks and their signatures:

==================== ===================================== ===============================
hook                 arguments -> returns                  where in the model
==================== ===================================== ===============================
resistance           (R, xi, T, s, p) -> R  [ohm/m]        Joule heat i^2 R of eq. 5
convection           (h, T, T_amb, s, p) -> h [W/m^2/degC]  h A (T - T_amb) of eq. 5
tablet_temperature   (T_tab, s, p) -> T_tab [degC]         C (T - T_tablet) of eq. 5
heat_capacity        (mc, dxi_dT, m_w, s, p) -> mc [J/m/degC] m_w c_p of eq. 5 (xi = xi(T))
phase_temperature    (T, stress, stress_ref, s, p) -> T    argument of the phase law, eq. 4
                     (stress_ref: PHASE_REFERENCE_STRESS, 0 Pa)
elongation           (e, T, xi, l0, T_ref, s, p) -> e [m]  eps0 l_max -+ r theta of eqs. 2-3
stiffness            (K, xi, K0, s, p) -> K [N/m]          K0 (1 - xi) of eqs. 2-3
tension              (F, xi, area, s, p) -> F [N]          T_a, T_b of eqs. 2-3
shaft_torque         (tau, theta, omega, p) -> tau [N*m]   right-hand side of eq. 1
theta_reading        (theta, p) -> theta [rad]             potentiometer reading
torque_reading       (torque, p) -> torque [N*m]           load-cell reading
temperature_reading  (T, s, p) -> T [degC]                 wire temperature reading
state_rate           (s, T, T_tablet, C, p) -> ds/dt       the effect's own per-wire state
state_initial        (T, T_tablet, C, p) -> s              its value at the start: the record
                     starts at rest, so its steady value
==================== ===================================== ===============================

A hook must be numba-compilable (scalars, ``math``, ``p[i]``); it is inlined into the
kernel. Read ``p[i]`` before any branch: a read inside a branch keeps numba from
dropping the reference counting of the parameter view (tension_saturation's kernel ran
2.3x slower so). To add an
effect, subclass :class:`Effect` in your own file and pass the class (or an
instance, or ``"path/to/file.py:ClassName"``) wherever an effect name is taken.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import ClassVar

#: Hook names and their argument lists (the order is part of the contract).
HOOKS: Mapping[str, tuple[str, ...]] = {
    "resistance": ("R", "xi", "T", "s", "p"),
    "convection": ("h", "T", "T_amb", "s", "p"),
    "tablet_temperature": ("T_tab", "s", "p"),
    "heat_capacity": ("mc", "dxi_dT", "m_w", "s", "p"),
    "phase_temperature": ("T", "stress", "stress_ref", "s", "p"),
    "elongation": ("e", "T", "xi", "l0", "T_ref", "s", "p"),
    "stiffness": ("K", "xi", "K0", "s", "p"),
    "tension": ("F", "xi", "area", "s", "p"),
    "shaft_torque": ("tau", "theta", "omega", "p"),
    "theta_reading": ("theta", "p"),
    "torque_reading": ("torque", "p"),
    "temperature_reading": ("T", "s", "p"),
    "state_rate": ("s", "T", "T_tablet", "C", "p"),
    "state_initial": ("T", "T_tablet", "C", "p"),
}

#: The ``stress_ref`` every ``phase_temperature`` hook is given, Pa: 0, so the band A_s, A_f,
#: M_s, M_f is the unloaded wire's (the datasheet's) and a stress effect moves it from there.
PHASE_REFERENCE_STRESS = 0.0

#: Links of the causal chain current -> heat -> temperature -> phase -> tension -> angle/torque,
#: plus the sensors. Each effect says which link it changes.
LINKS = ("heat", "temperature", "phase", "tension", "mechanics", "sensor")

#: Operating regimes the diagnosis splits the error by (see identify.regimes).
REGIMES = ("heating", "cooling", "inside_band", "outside_band", "high_temperature",
           "low_temperature", "fast_motion", "slow_motion", "reversal", "high_load",
           "low_load", "large_angle", "steady")


@dataclasses.dataclass(frozen=True)
class Parameter:
    """A parameter of an effect (or of the baseline): SI value, bounds, unit, source."""

    name: str
    default: float
    lower: float
    upper: float
    unit: str
    doc: str
    #: value at which the effect does nothing (the baseline), if there is one
    null: float | None = None

    def __post_init__(self) -> None:
        if self.null is not None and not self.lower <= self.null <= self.upper:
            raise ValueError(f"parameter {self.name!r}: null value {self.null} outside bounds")
        if not (math.isfinite(self.lower) and math.isfinite(self.upper) and self.lower < self.upper):
            raise ValueError(f"parameter {self.name!r}: bounds must be finite with lower < upper")
        if not self.lower <= self.default <= self.upper:
            raise ValueError(f"parameter {self.name!r}: default {self.default} outside "
                             f"[{self.lower}, {self.upper}]")


@dataclasses.dataclass(frozen=True)
class Signature:
    """The residual signature an effect explains, for the diagnosis.

    ``link``: the link of the causal chain where the effect acts (see LINKS).
    ``channels``: measured channels whose error it should explain.
    ``regimes``: operating regimes where that error should concentrate (see REGIMES).
    ``text``: one sentence a person can check on the plots.
    """

    link: str
    channels: tuple[str, ...]
    regimes: tuple[str, ...]
    text: str

    def __post_init__(self) -> None:
        if self.link not in LINKS:
            raise ValueError(f"signature link {self.link!r} is not one of {LINKS}")
        bad = [r for r in self.regimes if r not in REGIMES]
        if bad:
            raise ValueError(f"signature regime(s) {bad} not in {REGIMES}")


class Effect:
    """Base class of every effect. Subclasses set the class attributes and hooks.

    Hooks are static methods named after the entries of :data:`HOOKS`.
    ``has_state`` effects also define ``state_rate`` and ``state_initial``.
    """

    name: ClassVar[str] = ""
    story: ClassVar[str] = ""
    parameters: ClassVar[tuple[Parameter, ...]] = ()
    signature: ClassVar[Signature]
    has_state: ClassVar[bool] = False

    def __init__(self, **values: float):
        known = {p.name for p in self.parameters}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"effect {self.name!r} has no parameter(s) {unknown}; "
                             f"it has {sorted(known)}")
        for key, value in values.items():
            spec = self.parameter(key)
            if not (math.isfinite(value) and spec.lower <= value <= spec.upper):
                raise ValueError(f"effect {self.name!r}: {key}={value} outside "
                                 f"[{spec.lower}, {spec.upper}] {spec.unit}")
        self.values = {p.name: float(values.get(p.name, p.default)) for p in self.parameters}

    @classmethod
    def parameter(cls, name: str) -> Parameter:
        for p in cls.parameters:
            if p.name == name:
                return p
        raise KeyError(f"effect {cls.name!r} has no parameter {name!r}")

    @classmethod
    def hooks(cls) -> dict[str, Callable]:
        """The hooks this effect defines, by hook name."""
        found = {}
        for hook in HOOKS:
            fn = getattr(cls, hook, None)
            if fn is not None:
                found[hook] = fn
        return found

    @classmethod
    def validate_class(cls) -> None:
        """Check the class against the contract; raise TypeError naming what is wrong."""
        where = f"effect class {cls.__module__}.{cls.__qualname__}"
        if not cls.name or not cls.name.isidentifier():
            raise TypeError(f"{where}: 'name' must be a non-empty identifier, got {cls.name!r}")
        if not isinstance(getattr(cls, "signature", None), Signature):
            raise TypeError(f"{where}: 'signature' must be a Signature")
        if not cls.story:
            raise TypeError(f"{where}: 'story' (one line of physics) is missing")
        hooks = cls.hooks()
        if not hooks:
            raise TypeError(f"{where}: defines no hook; hooks are {', '.join(HOOKS)}")
        if cls.has_state != ("state_rate" in hooks):
            raise TypeError(f"{where}: has_state={cls.has_state} but state_rate is "
                            f"{'missing' if cls.has_state else 'defined'}")
        if cls.has_state and "state_initial" not in hooks:
            raise TypeError(f"{where}: a stateful effect needs state_initial")
        names = [p.name for p in cls.parameters]
        if len(set(names)) != len(names):
            raise TypeError(f"{where}: duplicate parameter names {names}")
        import inspect
        for hook, fn in hooks.items():
            args = tuple(inspect.signature(fn).parameters)
            if args != HOOKS[hook]:
                raise TypeError(f"{where}: hook {hook}{args} must take {HOOKS[hook]}")

    def __repr__(self) -> str:
        vals = ", ".join(f"{k}={v:g}" for k, v in self.values.items())
        return f"{type(self).__name__}({vals})"


def qualified(effect_name: str, parameter: str) -> str:
    """The model-wide name of an effect parameter: ``"<effect>.<parameter>"``."""
    return f"{effect_name}.{parameter}"


def parameter_table(effects: Sequence[Effect]) -> list[tuple[str, Parameter]]:
    """(qualified name, Parameter) for every parameter of ``effects``, in order."""
    return [(qualified(e.name, p.name), p) for e in effects for p in e.parameters]


def phase_offset(effect: Effect, values, stress: float) -> float:
    """How far the effect's ``phase_temperature`` hook moves the phase temperature at ``stress``
    (Pa), degC: the hook at T = 0 and :data:`PHASE_REFERENCE_STRESS` (0 without the hook).
    ``values``: the effect's parameter vector."""
    fn = type(effect).hooks().get("phase_temperature")
    if fn is None:
        return 0.0
    return float(fn(0.0, stress, PHASE_REFERENCE_STRESS, 0.0, values))
