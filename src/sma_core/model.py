"""The model: baseline equations (1)-(5) of the paper plus a list of effects.

One :class:`Model` is what the simulator, the fitter, the diagnosis and the
controller's internal model all take, so an effect written once works
everywhere. A model is immutable; ``with_parameters`` and ``with_effects``
return new ones.

Baseline equations (temperatures in degC, SI otherwise)::

    (J + m l^2) theta'' + c theta' + m g l sin(theta) = r (T_a - T_b) - T_l        (1)
    T_a = K0 (1 - xi_a)(eps0 l_max - r theta),  T_b = K0 (1 - xi_b)(eps0 l_max + r theta)  (2, 3)
    xi = phase law with branch memory (sma_core.phase)                                (4)
    m_w c_p dT/dt = i^2 R - h A (T - T_amb) - C (T - T_tablet)                        (5)

with the elastic load ``T_l = k_load theta`` and the drive law of sma_core.drive.

The parameter vector holds, in order: the paper's identified parameters
(:data:`PAPER_PARAMETERS`), the rig constants (:data:`sma_core.rig.RIG_CONSTANTS`),
then each effect's parameters named ``"<effect>.<parameter>"``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from .effects import Effect, EffectLike, Parameter, resolve_effects
from .effects.base import parameter_table
from .phase import check_transformation_temperatures
from .rig import FITTED_RIG, RIG_CONSTANTS, RIG_KEYS, Rig, RigError

#: Speeds at which :meth:`Model.torque_slope` differences the shaft torque, rad/s (from a
#: tenth of the smallest creep velocity a catalogue friction allows to 10 rad/s).
SLOPE_SPEEDS = np.geomspace(2e-4, 10.0, 48)
#: The paper's identified parameters (values of the source paper, section 5).
PAPER_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("A_s", 62.23, 0.0, 250.0, "degC", "austenite start, paper"),
    Parameter("A_f", 143.0, 0.0, 250.0, "degC", "austenite finish, paper"),
    Parameter("M_s", 107.49, 0.0, 250.0, "degC", "martensite start, paper"),
    Parameter("M_f", 29.86, -20.0, 250.0, "degC", "martensite finish, paper"),
    Parameter("C", 0.2, 1e-3, 5.0, "W/(m*degC)", "tablet conduction per length, paper"),
    Parameter("J", 1.49e-8, 1e-10, 1e-3, "kg*m^2", "shaft inertia, paper"),
    Parameter("c", 0.0112, 1e-5, 1.0, "N*m*s", "shaft viscous damping, paper"),
)
PAPER_NAMES: tuple[str, ...] = tuple(p.name for p in PAPER_PARAMETERS)
#: The parameters a fit frees by default: the ones the paper identified, and the rig constants a
#: lab knows only to a few percent (:data:`sma_core.rig.FITTED_RIG`; each fitted with its
#: tolerance as a prior, :mod:`sma_core.identify.rig_prior`).
DEFAULT_FREE: tuple[str, ...] = PAPER_NAMES + FITTED_RIG
N_BASELINE = len(PAPER_PARAMETERS) + len(RIG_CONSTANTS)


def _rig_parameter(const) -> Parameter:
    return Parameter(const.name, const.default, const.lower, const.upper, const.unit, const.source)


class Model:
    """Baseline plus effects, with one value for every parameter.

    Parameters
    ----------
    rig : Rig, optional
        Bench constants (default: the documented defaults).
    effects : sequence of effect ids, classes, instances or ``"file.py:Class"`` specs.
    parameters : mapping, optional
        Values overriding the defaults, by name (``"A_s"``, ``"R"``,
        ``"latent_heat.delta_H"``, ...). An unknown name is an error.
    """

    def __init__(self, rig: Rig | None = None, effects: Sequence[EffectLike] = (),
                 parameters: Mapping[str, float] | None = None):
        self.rig = rig if rig is not None else Rig()
        self.effects: tuple[Effect, ...] = tuple(resolve_effects(effects))
        table: list[tuple[str, Parameter]] = [(p.name, p) for p in PAPER_PARAMETERS]
        table += [(c.name, _rig_parameter(c)) for c in RIG_CONSTANTS]
        table += parameter_table(self.effects)
        self._specs = dict(table)
        self.names: tuple[str, ...] = tuple(n for n, _ in table)
        values = [p.default for p in PAPER_PARAMETERS]
        values += [getattr(self.rig, k) for k in RIG_KEYS]
        values += [e.values[p.name] for e in self.effects for p in e.parameters]
        self._values = np.array(values, dtype=float)
        self._index = {n: i for i, n in enumerate(self.names)}
        if parameters:
            self._values = self._updated(parameters)
        self._check()

    # ------------------------------------------------------------------
    @property
    def values(self) -> np.ndarray:
        """The parameter vector (a copy), in the order of ``names``."""
        return self._values.copy()

    @property
    def effect_names(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.effects)

    def spec(self, name: str) -> Parameter:
        """Bounds, unit and source of a parameter."""
        try:
            return self._specs[name]
        except KeyError:
            raise KeyError(self._unknown(name)) from None

    def index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(self._unknown(name)) from None

    def __getitem__(self, name: str) -> float:
        return float(self._values[self.index(name)])

    def parameters(self) -> dict[str, float]:
        """Every parameter by name."""
        return {n: float(v) for n, v in zip(self.names, self._values)}

    @property
    def lower(self) -> np.ndarray:
        return np.array([self._specs[n].lower for n in self.names])

    @property
    def upper(self) -> np.ndarray:
        return np.array([self._specs[n].upper for n in self.names])

    def effect_slice(self, effect_name: str) -> slice:
        """Where an effect's parameters sit in the vector."""
        start = N_BASELINE
        for e in self.effects:
            if e.name == effect_name:
                return slice(start, start + len(e.parameters))
            start += len(e.parameters)
        raise KeyError(f"model has no effect {effect_name!r}; it has {list(self.effect_names)}")

    def torque_slope(self, speeds: np.ndarray = SLOPE_SPEEDS) -> float:
        """The steepest fall of the effects' shaft torque with speed, max -dtau/domega (N m s).

        The chain of ``shaft_torque`` hooks (eq. 1's right-hand side beyond the baseline's
        ``-c omega``) evaluated at ``theta = 0`` over ``+-speeds`` (rad/s), differenced
        between neighbours. A friction law's smoothed sign makes it large near omega = 0:
        the fast mechanical pole a fixed-step integrator must resolve. 0 without such hooks.
        """
        hooks = [(type(e).shaft_torque, self._values[self.effect_slice(e.name)])
                 for e in self.effects if "shaft_torque" in type(e).hooks()]
        if not hooks:
            return 0.0
        w = np.concatenate([-speeds[::-1], [0.0], speeds])
        tau = np.zeros_like(w)
        for k, omega in enumerate(w):
            for fn, p in hooks:
                tau[k] = fn(tau[k], 0.0, float(omega), p)
        return max(0.0, float(np.max(-np.diff(tau) / np.diff(w))))

    # ------------------------------------------------------------------
    def with_parameters(self, values: Mapping[str, float] | None = None, **kw: float) -> Model:
        """A copy with some parameters changed (checked against bounds and ordering)."""
        changes = dict(values or {}, **kw)
        new = self._copy()
        new._values = self._updated(changes)
        new._check()
        return new

    def with_vector(self, vector: Iterable[float]) -> Model:
        """A copy with the whole parameter vector replaced."""
        vec = np.array(vector, dtype=float)
        if vec.shape != self._values.shape:
            raise ValueError(f"parameter vector has {vec.size} values, model has {len(self.names)}")
        return self.with_parameters(dict(zip(self.names, vec)))

    def with_effects(self, effects: Sequence[EffectLike]) -> Model:
        """This model plus more effects (their parameters at their defaults)."""
        added = resolve_effects(effects)
        merged = list(self.effects) + added
        return Model(self.rig, merged, {n: self[n] for n in self.names})

    def without_effects(self, names: Iterable[str]) -> Model:
        drop = set(names)
        unknown = drop - set(self.effect_names)
        if unknown:
            raise KeyError(f"model has no effect(s) {sorted(unknown)}")
        kept = [e for e in self.effects if e.name not in drop]
        keep_values = {n: self[n] for n in self.names if n.split(".")[0] not in drop}
        return Model(self.rig, kept, keep_values)

    def default_free(self) -> tuple[str, ...]:
        """:data:`DEFAULT_FREE` less the rig constants the rig file states exact (tolerance 0)."""
        return tuple(n for n in DEFAULT_FREE if n not in RIG_KEYS or self.rig.tolerance(n) > 0)

    def rig_with_values(self) -> Rig:
        """The rig with the model's (possibly fitted) rig constants (source and tolerances kept)."""
        return self.rig.replace(**{k: self[k] for k in RIG_KEYS})

    # ------------------------------------------------------------------
    def _copy(self) -> Model:
        new = object.__new__(Model)
        new.__dict__.update(self.__dict__)
        return new

    def _unknown(self, name: str) -> str:
        return f"unknown parameter {name!r}; the model has {', '.join(self.names)}"

    def _updated(self, changes: Mapping[str, float]) -> np.ndarray:
        vec = self._values.copy()
        for name, value in changes.items():
            i = self.index(name)
            vec[i] = float(value)
        return vec

    def _check(self) -> None:
        for name, value in zip(self.names, self._values):
            spec = self._specs[name]
            if not np.isfinite(value):
                raise ValueError(f"parameter {name!r} must be finite, got {value}")
            if not spec.lower <= value <= spec.upper:
                kind = RigError if name in RIG_KEYS else ValueError
                raise kind(f"parameter {name!r} = {value:g} {spec.unit} outside "
                           f"[{spec.lower:g}, {spec.upper:g}]")
        check_transformation_temperatures(self["A_s"], self["A_f"], self["M_s"], self["M_f"])

    def __repr__(self) -> str:
        return f"Model(effects={list(self.effect_names)}, rig={self.rig.source!r})"
