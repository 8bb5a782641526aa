"""Rig constants: what a user knows or measures on their bench.

The keys and units are those of the rig YAML of ``shared/spec/data-format.md``.
Every default names its source. A key left out of a YAML file takes its
default; an unknown key, a non-numeric value or a value outside its physical
range is an error that names the key, the file and the line and column.

A lab knows its constants to a tolerance, not exactly. Every constant carries a
documented one (:attr:`RigConstant.tolerance`, in the key's unit, the size of
a lab's usual error on it); a rig file may state its own in an optional
``tolerances:`` mapping (key -> tolerance, same unit; 0 = exact)::

    R: 30.5
    h: 7.0
    tolerances:
      R: 0.3      # ohm/m: measured with a 4-wire ohmmeter
      h: 2.0

The constants marked ``fitted`` (those a lab rarely knows better than a few
percent and that move the fit: R, h, wire length, pre-strain) are fitted by
default with their tolerance as a Gaussian prior
(:mod:`sma_core.identify.rig_prior`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from pathlib import Path

import yaml


@dataclasses.dataclass(frozen=True)
class RigConstant:
    """One rig constant: its default, unit, admissible range, source, the tolerance a lab
    knows it to (same unit; 0: exact) and whether a fit frees it by default."""

    name: str
    default: float
    unit: str
    lower: float
    upper: float
    source: str
    tolerance: float = 0.0
    fitted: bool = False


#: The rig constants, in the order of the spec, with their sources and the tolerance a lab
#: knows each to (the comment says how).
RIG_CONSTANTS: tuple[RigConstant, ...] = (
    RigConstant("r", 4.5e-3, "m", 1e-4, 0.1, "shaft radius: 9 mm shaft of the paper's bench",
                2e-5),                      # caliper: 0.02 mm
    RigConstant("beam_length", 0.045, "m", 0.0, 1.0, "pendulum beam length l: 45 mm, paper",
                5e-4),                      # ruler: 0.5 mm
    RigConstant("mass", 0.045, "kg", 0.0, 5.0, "pendulum mass m: about 45 g, paper",
                5e-4),                      # scale: 0.5 g
    RigConstant("g", 9.81, "m/s^2", 0.0, 20.0, "standard gravity"),
    RigConstant("wire_length", 0.150, "m", 1e-3, 2.0, "wire length l0 = l_max: 150 mm, paper",
                1.5e-3, fitted=True),       # ruler on a crimped wire: 1 %
    RigConstant("wire_diameter", 2.0e-4, "m", 1e-5, 5e-3, "Dynalloy Flexinol 0.2 mm (0.008 in) wire",
                5e-6),                      # drawn wire: 2.5 %
    RigConstant("prestrain", 0.02, "-", 0.0, 0.1, "pre-strain eps0 = 2 %, paper eqs. 2-3",
                2e-3, fitted=True),         # set by a turnbuckle: 10 %
    RigConstant("E_a", 75e9, "Pa", 1e9, 200e9, "austenite modulus, datasheet-level value in the literature",
                10e9),                      # 70-83 GPa are quoted
    RigConstant("rho", 6450.0, "kg/m^3", 1000.0, 20000.0, "NiTi density, Flexinol datasheet",
                100.0),                     # 6400-6500 kg/m^3
    RigConstant("c_p", 837.0, "J/(kg*degC)", 100.0, 5000.0, "specific heat, Romano & Tannuri 2009",
                84.0),                      # 10 %
    RigConstant("R", 30.0, "ohm/m", 1.0, 500.0, "resistance per length, Flexinol 0.2 mm: 29-32 ohm/m",
                0.9, fitted=True),          # 3 %: the datasheet's spread
    RigConstant("h", 7.0, "W/(m^2*degC)", 0.0, 1000.0,
                "natural convection, fitted by Romano & Tannuri 2009 on this bench's predecessor",
                1.4, fitted=True),          # 20 %: natural-convection correlations
    RigConstant("T_amb", 24.0, "degC", -40.0, 80.0, "ambient temperature, Romano & Tannuri 2009",
                1.0),                       # a room thermometer
    RigConstant("T_tablet", 15.0, "degC", -40.0, 80.0, "Peltier tablet temperature, Romano & Tannuri 2009",
                1.0),                       # a thermocouple on the tablet
    RigConstant("i_bias", 0.4, "A", 0.0, 5.0, "drive law i = 0.4 +- u/10, paper",
                0.004),                     # the driver's current calibration: 1 %
    RigConstant("i_gain", 0.1, "A", 0.0, 5.0, "drive law i = 0.4 +- u/10, paper",
                0.001),                     # the driver's current calibration: 1 %
    RigConstant("u_max", 4.0, "-", 0.0, 100.0, "driver clips u to [-4, 4], paper"),
    RigConstant("k_load", 0.0, "N*m/rad", 0.0, 10.0,
                "elastic load stiffness; 0 = pendulum only (the paper's torque tests use 0.02)",
                1e-3),                      # a torsion spring: 5 % of 0.02 N m/rad
)

RIG_KEYS: tuple[str, ...] = tuple(c.name for c in RIG_CONSTANTS)
#: The rig constants a fit frees by default, each with its tolerance as a prior.
FITTED_RIG: tuple[str, ...] = tuple(c.name for c in RIG_CONSTANTS if c.fitted)
#: The optional section of a rig file that states the tolerances.
TOLERANCES_KEY = "tolerances"
_BY_NAME: dict[str, RigConstant] = {c.name: c for c in RIG_CONSTANTS}


class RigError(ValueError):
    """A rig file or rig value is wrong; the message names the key and the file."""


@dataclasses.dataclass(frozen=True)
class Rig:
    """Bench constants in SI units (temperatures in degC).

    Derived quantities follow the paper: wire cross-section ``area = pi d^2/4``,
    wire mass per length ``m_w = rho area``, surface per length ``A = pi d``,
    spring constant ``K0 = E_a area / l0`` and inertia ``J_load = m l^2``.
    """

    r: float = _BY_NAME["r"].default
    beam_length: float = _BY_NAME["beam_length"].default
    mass: float = _BY_NAME["mass"].default
    g: float = _BY_NAME["g"].default
    wire_length: float = _BY_NAME["wire_length"].default
    wire_diameter: float = _BY_NAME["wire_diameter"].default
    prestrain: float = _BY_NAME["prestrain"].default
    E_a: float = _BY_NAME["E_a"].default
    rho: float = _BY_NAME["rho"].default
    c_p: float = _BY_NAME["c_p"].default
    R: float = _BY_NAME["R"].default
    h: float = _BY_NAME["h"].default
    T_amb: float = _BY_NAME["T_amb"].default
    T_tablet: float = _BY_NAME["T_tablet"].default
    i_bias: float = _BY_NAME["i_bias"].default
    i_gain: float = _BY_NAME["i_gain"].default
    u_max: float = _BY_NAME["u_max"].default
    k_load: float = _BY_NAME["k_load"].default
    source: str = "defaults"
    #: tolerances the rig file states, ``((key, tolerance), ...)`` in the keys' units
    tolerances: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        for key in RIG_KEYS:
            check_rig_value(key, getattr(self, key), self.source)
        if self.i_gain * self.u_max > self.i_bias:
            raise RigError(f"{self.source}: i_gain * u_max = {self.i_gain * self.u_max:g} A exceeds "
                           f"i_bias = {self.i_bias:g} A: the drive law i = i_bias +- i_gain u would "
                           f"command a negative current at |u| = u_max")

    @classmethod
    def from_mapping(cls, values: Mapping[str, object], source: str = "<mapping>",
                     where: Callable[..., str] | None = None) -> Rig:
        """Build a rig from a mapping of rig keys (and an optional ``tolerances`` mapping);
        unknown keys are an error. ``where(key)`` / ``where("tolerances", key)``: the place
        of a key in its file (``file:line:column``), for the error messages."""
        at = where or (lambda *_keys: source)
        if not isinstance(values, Mapping):
            raise RigError(f"{source}: a rig file must be a mapping of keys to numbers, "
                           f"got {type(values).__name__}")
        values = dict(values)
        tolerances = values.pop(TOLERANCES_KEY, None)
        unknown = [k for k in values if k not in RIG_KEYS]
        if unknown:
            raise RigError(f"{at(unknown[0])}: unknown rig key(s) {', '.join(map(repr, unknown))}; "
                           f"known keys: {', '.join(RIG_KEYS)}, and {TOLERANCES_KEY!r}")
        parsed = {}
        for key, value in values.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise RigError(f"{at(key)}: rig key {key!r} must be a number "
                               f"({_BY_NAME[key].unit}), got {value!r}")
            parsed[key] = float(value)
        tol = _parse_tolerances(tolerances, source, at) if tolerances is not None else ()
        try:
            return cls(**parsed, source=source, tolerances=tol)
        except RigError as exc:
            bad = next((k for k in parsed if repr(k) in str(exc)), None)
            if bad is None or where is None:
                raise
            raise RigError(str(exc).replace(f"{source}:", f"{at(bad)}:", 1)) from None

    def tolerance(self, key: str) -> float:
        """The tolerance of a constant (its unit): the rig file's, else the documented one."""
        return dict(self.tolerances).get(key, _BY_NAME[key].tolerance)

    def to_mapping(self) -> dict[str, float]:
        """The rig keys and values, as a rig YAML holds them."""
        return {key: getattr(self, key) for key in RIG_KEYS}

    def replace(self, **changes: float) -> Rig:
        """A copy with some constants changed (checked as in a file)."""
        unknown = sorted(set(changes) - set(RIG_KEYS) - {"source", "tolerances"})
        if unknown:
            raise RigError(f"unknown rig key(s) {', '.join(map(repr, unknown))}")
        return dataclasses.replace(self, **changes)

    # Derived quantities -------------------------------------------------
    @property
    def wire_area(self) -> float:
        """Wire cross-section pi d^2 / 4, m^2."""
        return math.pi * self.wire_diameter ** 2 / 4.0

    @property
    def wire_mass_per_length(self) -> float:
        """m_w = rho * area, kg/m."""
        return self.rho * self.wire_area

    @property
    def wire_surface_per_length(self) -> float:
        """A = pi d, m^2/m."""
        return math.pi * self.wire_diameter

    @property
    def K0(self) -> float:
        """K0 = E_a * area / l0, N/m (eqs. 2-3)."""
        return self.E_a * self.wire_area / self.wire_length

    def current(self, u: float) -> tuple[float, float]:
        """Drive law: i_a = i_bias + i_gain u, i_b = i_bias - i_gain u, u clipped to +-u_max (A)."""
        uc = min(max(u, -self.u_max), self.u_max)
        return self.i_bias + self.i_gain * uc, self.i_bias - self.i_gain * uc


def _parse_tolerances(section: object, source: str, at: Callable[..., str]) -> tuple:
    """The ``tolerances:`` section: rig key -> a finite tolerance >= 0 in the key's unit."""
    if not isinstance(section, Mapping):
        raise RigError(f"{at(TOLERANCES_KEY)}: {TOLERANCES_KEY!r} must be a mapping of rig keys to "
                       f"tolerances (each in its key's unit), got {type(section).__name__}")
    out = []
    for key, value in section.items():
        if key not in _BY_NAME:
            raise RigError(f"{at(TOLERANCES_KEY, key)}: {TOLERANCES_KEY!r} names unknown rig key "
                           f"{key!r}; known keys: {', '.join(RIG_KEYS)}")
        if (isinstance(value, bool) or not isinstance(value, (int, float))
                or not math.isfinite(value) or value < 0):
            raise RigError(f"{at(TOLERANCES_KEY, key)}: the tolerance of {key!r} must be a number "
                           f">= 0 ({_BY_NAME[key].unit}; 0 = exact), got {value!r}")
        out.append((key, float(value)))
    return tuple(out)


def check_rig_value(key: str, value: float, source: str = "<rig>") -> None:
    """Raise :class:`RigError` when ``value`` is not finite or outside the key's range."""
    const = _BY_NAME[key]
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise RigError(f"{source}: rig key {key!r} must be a finite number, got {value!r}")
    if not const.lower <= value <= const.upper:
        raise RigError(f"{source}: rig key {key!r} = {value!r} {const.unit} is outside "
                       f"[{const.lower}, {const.upper}] {const.unit}")


#: The rigs shipped with the suite, found by name (``load_rig("torque")``).
SHIPPED_RIGS = Path(__file__).with_name("rigs")


def shipped_rigs() -> list[str]:
    """Names of the rigs shipped with the suite (``default``, ``torque``, ...)."""
    return sorted(p.stem for p in SHIPPED_RIGS.glob("*.yaml"))


def rig_path(name_or_path: str | Path) -> Path:
    """The file of a rig given by path, or by the name of a shipped rig (``torque``).

    An existing file wins; a bare name (no directory, no ``.yaml``/``.yml``) is
    looked up among the shipped rigs, an unknown one is a :class:`RigError`
    listing them; anything else is taken as a path."""
    path = Path(name_or_path)
    if path.is_file() or len(path.parts) != 1 or path.suffix in (".yaml", ".yml"):
        return path
    shipped = SHIPPED_RIGS / f"{path.name}.yaml"
    if not shipped.is_file():
        raise RigError(f"{name_or_path}: no such rig file, and no shipped rig of that name "
                       f"(shipped: {', '.join(shipped_rigs())})")
    return shipped


def load_rig(path: str | Path | None) -> Rig:
    """Load a rig YAML file, or a shipped rig by name (:func:`rig_path`); ``None`` gives
    the documented defaults."""
    if path is None:
        return Rig()
    path = rig_path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise RigError(f"{path}: cannot read rig file: {exc.strerror}") from exc
    try:
        node = yaml.compose(text)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        place = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark is not None else str(path)
        raise RigError(f"{place}: not valid YAML: {getattr(exc, 'problem', None) or exc}") from exc
    if data is None:
        data = {}
    return Rig.from_mapping(data, source=str(path), where=_places(node, path))


def _places(node, path) -> Callable[..., str]:
    """``where(key, ...)``: ``file:line:column`` of a key (nested keys: a path into the file)."""
    def where(*keys: str) -> str:
        place, n = None, node
        for key in keys:
            if not isinstance(n, yaml.MappingNode):
                break
            hit = next(((k, v) for k, v in n.value if k.value == key), None)
            if hit is None:
                break
            place, n = hit[0].start_mark, hit[1]
        return f"{path}:{place.line + 1}:{place.column + 1}" if place is not None else str(path)
    return where


def dump_rig(rig: Rig, path: str | Path) -> None:
    """Write a rig YAML (every key, with its unit and source as a comment)."""
    lines = ["# SMA actuator rig constants (SI units, temperatures in degC)"]
    for const in RIG_CONSTANTS:
        lines.append(f"{const.name}: {getattr(rig, const.name)!r}  # {const.unit}; {const.source}")
    if rig.tolerances:
        lines.append(f"{TOLERANCES_KEY}:")
        lines += [f"  {k}: {v!r}  # {_BY_NAME[k].unit}" for k, v in rig.tolerances]
    Path(path).write_text("\n".join(lines) + "\n")
