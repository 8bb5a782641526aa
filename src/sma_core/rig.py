"""Rig constants: what a user knows or measures on their bench.

The keys and units are those of the rig YAML of ``shared/spec/data-format.md``.
Every default names its source. A key left out of a YAML file takes its
default; an unknown key, a non-numeric value or a value outside its physical
range is an error that names the key and the file.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path

import yaml


@dataclasses.dataclass(frozen=True)
class RigConstant:
    """One rig constant: its default, unit, admissible range and source."""

    name: str
    default: float
    unit: str
    lower: float
    upper: float
    source: str


#: The rig constants, in the order of the spec, with their sources.
RIG_CONSTANTS: tuple[RigConstant, ...] = (
    RigConstant("r", 4.5e-3, "m", 1e-4, 0.1, "shaft radius: 9 mm shaft of the paper's bench"),
    RigConstant("beam_length", 0.045, "m", 0.0, 1.0, "pendulum beam length l: 45 mm, paper"),
    RigConstant("mass", 0.045, "kg", 0.0, 5.0, "pendulum mass m: about 45 g, paper"),
    RigConstant("g", 9.81, "m/s^2", 0.0, 20.0, "standard gravity"),
    RigConstant("wire_length", 0.150, "m", 1e-3, 2.0, "wire length l0 = l_max: 150 mm, paper"),
    RigConstant("wire_diameter", 2.0e-4, "m", 1e-5, 5e-3, "Dynalloy Flexinol 0.2 mm (0.008 in) wire"),
    RigConstant("prestrain", 0.02, "-", 0.0, 0.1, "pre-strain eps0 = 2 %, paper eqs. 2-3"),
    RigConstant("E_a", 75e9, "Pa", 1e9, 200e9, "austenite modulus, datasheet-level value in the literature"),
    RigConstant("rho", 6450.0, "kg/m^3", 1000.0, 20000.0, "NiTi density, Flexinol datasheet"),
    RigConstant("c_p", 837.0, "J/(kg*degC)", 100.0, 5000.0, "specific heat, Romano & Tannuri 2009"),
    RigConstant("R", 30.0, "ohm/m", 1.0, 500.0, "resistance per length, Flexinol 0.2 mm: 29-32 ohm/m"),
    RigConstant("h", 7.0, "W/(m^2*degC)", 0.0, 1000.0,
                "natural convection, fitted by Romano & Tannuri 2009 on this bench's predecessor"),
    RigConstant("T_amb", 24.0, "degC", -40.0, 80.0, "ambient temperature, Romano & Tannuri 2009"),
    RigConstant("T_tablet", 15.0, "degC", -40.0, 80.0, "Peltier tablet temperature, Romano & Tannuri 2009"),
    RigConstant("i_bias", 0.4, "A", 0.0, 5.0, "drive law i = 0.4 +- u/10, paper"),
    RigConstant("i_gain", 0.1, "A", 0.0, 5.0, "drive law i = 0.4 +- u/10, paper"),
    RigConstant("u_max", 4.0, "-", 0.0, 100.0, "driver clips u to [-4, 4], paper"),
    RigConstant("k_load", 0.0, "N*m/rad", 0.0, 10.0,
                "elastic load stiffness; 0 = pendulum only (the paper's torque tests use 0.02)"),
)

RIG_KEYS: tuple[str, ...] = tuple(c.name for c in RIG_CONSTANTS)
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

    def __post_init__(self) -> None:
        for key in RIG_KEYS:
            check_rig_value(key, getattr(self, key), self.source)
        if self.i_gain * self.u_max > self.i_bias:
            raise RigError(f"{self.source}: i_gain * u_max = {self.i_gain * self.u_max:g} A exceeds "
                           f"i_bias = {self.i_bias:g} A: the drive law i = i_bias +- i_gain u would "
                           f"command a negative current at |u| = u_max")

    @classmethod
    def from_mapping(cls, values: Mapping[str, object], source: str = "<mapping>") -> Rig:
        """Build a rig from a mapping of rig keys; unknown keys are an error."""
        if not isinstance(values, Mapping):
            raise RigError(f"{source}: a rig file must be a mapping of keys to numbers, "
                           f"got {type(values).__name__}")
        unknown = sorted(set(values) - set(RIG_KEYS))
        if unknown:
            raise RigError(f"{source}: unknown rig key(s) {', '.join(map(repr, unknown))}; "
                           f"known keys: {', '.join(RIG_KEYS)}")
        parsed = {}
        for key, value in values.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise RigError(f"{source}: rig key {key!r} must be a number "
                               f"({_BY_NAME[key].unit}), got {value!r}")
            parsed[key] = float(value)
        return cls(**parsed, source=source)

    def to_mapping(self) -> dict[str, float]:
        """The rig keys and values, as a rig YAML holds them."""
        return {key: getattr(self, key) for key in RIG_KEYS}

    def replace(self, **changes: float) -> Rig:
        """A copy with some constants changed (checked as in a file)."""
        unknown = sorted(set(changes) - set(RIG_KEYS) - {"source"})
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
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise RigError(f"{path}: not valid YAML: {exc}") from exc
    if data is None:
        data = {}
    return Rig.from_mapping(data, source=str(path))


def dump_rig(rig: Rig, path: str | Path) -> None:
    """Write a rig YAML (every key, with its unit and source as a comment)."""
    lines = ["# SMA actuator rig constants (SI units, temperatures in degC)"]
    for const in RIG_CONSTANTS:
        lines.append(f"{const.name}: {getattr(rig, const.name)!r}  # {const.unit}; {const.source}")
    Path(path).write_text("\n".join(lines) + "\n")
