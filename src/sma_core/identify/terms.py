"""The library of candidate terms for term discovery, and the effect source written from them.

Each :class:`Term` is one physically meaningful correction to one link of the
causal chain, written as a change of one effect hook of
:mod:`sma_core.effects.base` with one coefficient ``a`` (0: the term does
nothing). Because every term is a hook expression, any combination of terms
is an :class:`~sma_core.effects.Effect` in the catalogue's contract, and
:func:`effect_source` writes it as a readable Python file that
``--effects file.py:Class`` loads like any user effect.

The library (:data:`LIBRARY`), by link (``T`` wire temperature degC, ``xi``
martensite fraction, ``omega`` shaft speed rad/s, ``sigma`` wire stress Pa,
``sigma_ref`` the kernel's reference stress, 0 Pa: the band is the unloaded wire's, ``e`` wire
elongation m):

* heat balance (eq. 5): ``h + a |T - T_amb|``, ``h + a |T - T_amb|^(1/4)``,
  radiation ``h + a sigma_SB (T_K^2 + T_amb,K^2)(T_K + T_amb,K)``,
  ``R (1 + a)``, ``R (1 + a xi)``, ``R (1 + a (T - 20))``,
  ``m_w c_p - a m_w dxi/dT`` (a heat ``a m_w dxi/dt``),
  ``m_w c_p (1 + a)``, ``T_tablet + a``;
* phase law (eq. 4): the law sees ``T - a (sigma - sigma_ref)``,
  ``T - a (sigma - sigma_ref)(T - T_c)``, ``T - a (sigma - sigma_ref)^2``;
* tension (eqs. 2-3): ``K + a K0 xi``, ``F (1 + a F / A)``, ``e - a l0 (T - T_ref)``,
  ``e - a l0 xi``;
* mechanics (eq. 1): ``tau - a tanh(omega / w)`` for three widths ``w``, Stribeck
  ``tau - a tanh(omega / 0.005) exp(-(omega / 0.05)^2)``,
  ``tau - a omega |omega|``, ``tau - a theta``, ``tau - a sin(theta)``, ``tau - a``;
  a written effect holds a friction term in its exact form, the Stribeck curve
  ``tau - (a + s exp(-(omega / v_s)^2)) tanh(omega / v_c)`` with its *shape parameters*
  (``s``, ``v_s``, ``v_c``) fitted beside ``a`` (a dry friction's sticking is far from
  linear in its velocities: their values at the library's widths left theta 1.6 points
  under the noise floor on the independent bench's Stribeck bearings);
* sensors: temperature reading ``T - a dT/dt`` (first-order lag; ``dT/dt``
  from a fast internal filter of time constant :data:`LAG_FILTER_S`),
  ``T + a``, ``T + a (T - 25)``; angle reading ``theta + a``, ``theta (1 + a)``.

Where a term has the form of a catalogue effect its ``known_as`` says so (the
heat ``a m_w dxi/dt`` is latent heat, ``tanh(omega / w)`` is Coulomb friction,
...), so that a discovered term is named when it is a known physical form.
"""

from __future__ import annotations

import dataclasses
import hashlib
import re
import textwrap
from collections.abc import Mapping, Sequence

from ..effects.base import HOOKS, LINKS, Parameter
from ..effects.stress_dependent_transformation import StressDependentTransformation

#: Time constant of the internal filter whose output gives dT/dt to the sensor-lag term, s.
LAG_FILTER_S = 0.02
#: Centre of the stress x temperature term's scaling, degC.
T_CENTRE = 80.0

#: The quantity each hook returns (the first argument of the hook).
HOOK_VAR = {hook: args[0] for hook, args in HOOKS.items()}
#: Hooks a term may change, and the links of each.
TERM_HOOKS = ("resistance", "convection", "tablet_temperature", "heat_capacity",
              "phase_temperature", "elongation", "stiffness", "tension", "shaft_torque",
              "theta_reading", "temperature_reading")
#: Link groups of the link tests (sma_core.identify.localise): a failing group selects terms.
THERMAL_LINKS = ("heat", "temperature")
DOWNSTREAM_LINKS = ("phase", "tension", "mechanics")


@dataclasses.dataclass(frozen=True)
class Term:
    """One candidate term: ``hook`` returns ``expr`` (in the hook's arguments and ``a``).

    ``key``: identifier (the coefficient's name in a written effect); ``link``:
    where it acts (:data:`sma_core.effects.base.LINKS`); ``form``: the term as
    a person reads it; ``unit``, ``lower``, ``upper``: the coefficient's unit
    and bounds; ``probe``: the small coefficient of the sensitivity (a finite
    difference at 0); ``known_as``: the known physical form it is, if any;
    ``channels``: measured channels it changes first; ``stateful``: it uses the
    effect's per-wire state (the lag filter).
    """

    key: str
    link: str
    hook: str
    expr: str
    form: str
    unit: str
    lower: float
    upper: float
    probe: float
    known_as: str | None
    channels: tuple[str, ...]
    regimes: tuple[str, ...] = ()
    stateful: bool = False
    #: the exact form a written effect uses where ``expr`` is its first-order (small ``a``)
    #: expansion: hook expression, state rate and the coefficient's lower bound (no null)
    exact_expr: str | None = None
    exact_state: str | None = None
    exact_lower: float | None = None
    #: parameters of the exact form beyond ``a`` (its velocity scales, ...), named in
    #: ``exact_expr`` by their names and fitted with ``a`` in the confirmation refit; the
    #: linearised library holds each at its default
    shape: tuple[Parameter, ...] = ()

    def __post_init__(self) -> None:
        if self.link not in LINKS:
            raise ValueError(f"term {self.key}: link {self.link!r} not in {LINKS}")
        if self.hook not in TERM_HOOKS:
            raise ValueError(f"term {self.key}: hook {self.hook!r} not in {TERM_HOOKS}")
        if not self.lower <= 0.0 <= self.upper or not self.lower < self.probe <= self.upper:
            raise ValueError(f"term {self.key}: 0 and the probe must lie in the bounds")
        names = set(re.findall(r"(?<![.\w])([A-Za-z_]\w*)", self.expr)) - {"a", "math", "abs"}
        unknown = names - set(HOOKS[self.hook])
        if unknown:
            raise ValueError(f"term {self.key}: {sorted(unknown)} are not arguments of the "
                             f"{self.hook} hook {HOOKS[self.hook]}")
        if self.shape and self.exact_expr is None:
            raise ValueError(f"term {self.key}: shape parameters belong to an exact form")
        if self.exact_expr is not None:
            names = set(re.findall(r"(?<![.\w])([A-Za-z_]\w*)", self.exact_expr)) - {
                "a", "math", "abs"} - {q.name for q in self.shape}
            unknown = names - set(HOOKS[self.hook])
            if unknown:
                raise ValueError(f"term {self.key}: exact form names {sorted(unknown)}, neither "
                                 f"arguments of the {self.hook} hook nor shape parameters")

    def parameter(self, value: float | None = None, exact: bool = False) -> Parameter:
        lower = self.exact_lower if exact and self.exact_lower is not None else self.lower
        default = self.probe if value is None else min(max(value, lower), self.upper)
        return Parameter(self.key, float(default), lower, self.upper, self.unit,
                         self.form + (f"; the form of {self.known_as}" if self.known_as else ""),
                         null=None if lower > 0 else 0.0)

    def expression(self, exact: bool = False) -> str:
        return self.exact_expr if exact and self.exact_expr is not None else self.expr

    def shape_parameters(self, exact: bool = False) -> tuple[Parameter, ...]:
        """The shape parameters a written effect holds after ``a``, named ``<key>_<name>``
        (none in the linearised form)."""
        if not exact:
            return ()
        return tuple(dataclasses.replace(q, name=f"{self.key}_{q.name}") for q in self.shape)

    @property
    def group(self) -> tuple[str, ...]:
        """The link group of the link tests this term answers."""
        if self.link in THERMAL_LINKS:
            return THERMAL_LINKS
        if self.link in DOWNSTREAM_LINKS:
            return DOWNSTREAM_LINKS
        return ("sensor",)


_T = ("T_a", "T_b")
_TH = ("theta", "torque")


def _creep(velocity: float) -> Parameter:
    """A friction's creep velocity v_c (rad/s), the smoothed sign's scale tanh(omega / v_c):
    fitted in the exact form from the library's fixed ``velocity``."""
    return Parameter("v_c", velocity, 2e-3, 1.0, "rad/s",
                     "the creep velocity of the smoothed sign tanh(omega / v_c)")


#: The exact form of a dry friction term: the Stribeck curve (Armstrong-Helouvry), the Coulomb
#: torque a, the breakaway excess s over it falling off over v_s, smoothed by v_c; at s = 0 the
#: library's tanh term with its velocity freed.
_STRIBECK = "tau - (a + s * math.exp(-(omega / v_s) ** 2)) * math.tanh(omega / v_c)"


def _stribeck_velocity(velocity: float) -> Parameter:
    """A friction's Stribeck velocity v_s (rad/s), starting at ``velocity``."""
    return Parameter("v_s", velocity, 2e-3, 1.0, "rad/s",
                     "the Stribeck velocity: the speed over which the excess falls off")


def _stribeck(velocity: float) -> tuple[Parameter, ...]:
    """The shape parameters of :data:`_STRIBECK`, the creep velocity starting at ``velocity``."""
    return (Parameter("s", 0.0, -0.05, 0.05, "N*m",
                      "the breakaway torque above the Coulomb torque (Stribeck peak)", null=0.0),
            _stribeck_velocity(0.1), _creep(velocity))


def _dry_friction(key: str, width: float, smoothed: str = "") -> Term:
    """The library's tanh friction term of velocity ``width`` (rad/s), written as the Stribeck
    curve :data:`_STRIBECK`."""
    return Term(key, "mechanics", "shaft_torque", f"tau - a * math.tanh(omega / {width})",
                f"a dry friction torque a tanh(omega / {width} rad/s) against the motion (written "
                "as the Stribeck curve, its velocities fitted)", "N*m", -0.05, 0.05, 1e-4,
                f"Coulomb (dry) friction, {smoothed}with its Stribeck peak (the catalogue's "
                "coulomb_friction)", ("theta",), ("slow_motion", "reversal"),
                exact_expr=_STRIBECK, shape=_stribeck(width))


LIBRARY: tuple[Term, ...] = (
    # --- heat balance, eq. 5 ---------------------------------------------------------------
    Term("convection_linear", "temperature", "convection", "h + a * abs(T - T_amb)",
         "h A (T - T_amb) with h + a |T - T_amb|: convection growing linearly with overheat",
         "W/(m^2*degC^2)", -1.0, 5.0, 0.02, None, _T, ("high_temperature",)),
    Term("convection_quarter", "temperature", "convection",
         "h + a * math.sqrt(math.sqrt(abs(T - T_amb)))",
         "h + a |T - T_amb|^(1/4): laminar free convection",
         "W/(m^2*degC^1.25)", -50.0, 200.0, 0.5,
         "laminar free convection, h ~ (T - T_amb)^(1/4) (the catalogue's "
         "convection_temperature_dependence)", _T, ("high_temperature",)),
    Term("radiation", "temperature", "convection",
         "h + a * 5.670374e-8 * ((T + 273.15) ** 2 + (T_amb + 273.15) ** 2) * "
         "((T + 273.15) + (T_amb + 273.15))",
         "radiation a sigma_SB (T_K^4 - T_amb,K^4) per unit area (a: emissivity)",
         "-", -1.0, 1.0, 0.05, "thermal radiation (Stefan-Boltzmann, a = emissivity)", _T,
         ("high_temperature",)),
    Term("resistance_scale", "heat", "resistance", "R * (1.0 + a)",
         "i^2 R (1 + a): the wire's resistance differs from the rig's", "-", -0.5, 0.5, 0.01,
         None, _T, ("heating",)),
    Term("resistance_phase", "heat", "resistance", "R * (1.0 + a * xi)",
         "i^2 R (1 + a xi): resistance depends on the phase", "-", -0.5, 0.5, 0.01,
         "phase-dependent resistivity (the catalogue's phase_dependent_resistance)", _T,
         ("heating", "low_temperature")),
    Term("resistance_temperature", "heat", "resistance", "R * (1.0 + a * (T - 20.0))",
         "i^2 R (1 + a (T - 20 degC)): temperature coefficient of resistance", "1/degC",
         -0.01, 0.01, 1e-4, "a temperature coefficient of resistance", _T, ("heating",)),
    Term("heat_dxi_dt", "temperature", "heat_capacity", "mc - a * m_w * dxi_dT",
         "a heat a m_w dxi/dt in eq. 5: absorbed as austenite forms, released as martensite "
         "forms", "J/kg", -60e3, 60e3, 500.0,
         "latent heat of transformation (the catalogue's latent_heat; a = Delta H)", _T,
         ("inside_band",)),
    Term("capacity_scale", "temperature", "heat_capacity", "mc * (1.0 + a)",
         "m_w c_p (1 + a): the wire's heat capacity differs from the rig's", "-", -0.5, 2.0,
         0.01, None, _T, ("heating", "cooling")),
    Term("sink_offset", "temperature", "tablet_temperature", "T_tab + a",
         "C (T - T_tablet - a): the tablet is warmer than the rig says", "degC", -30.0, 30.0,
         0.2, None, _T, ("cooling",)),
    # --- phase law, eq. 4 ------------------------------------------------------------------
    Term("phase_stress_shift", "phase", "phase_temperature",
         "T - a * (stress - stress_ref) * 1e-6",
         "the band moves by a (sigma - sigma_ref): transformation temperatures rise with "
         "stress", "degC/MPa", -0.5, 0.5, 2e-3,
         "Clausius-Clapeyron stress dependence of the transformation temperatures (the "
         "catalogue's stress_dependent_transformation)", _TH,
         StressDependentTransformation.signature.regimes),
    Term("phase_stress_width", "phase", "phase_temperature",
         f"T - a * (stress - stress_ref) * 1e-9 * (T - {T_CENTRE})",
         f"the band's width scales by 1 + a (sigma - sigma_ref) about {T_CENTRE:g} degC",
         "1/GPa", -2.0, 2.0, 0.01, "a stress-dependent width of the transformation band", _TH,
         ("high_load", "inside_band")),
    Term("phase_stress_square", "phase", "phase_temperature",
         "T - a * ((stress - stress_ref) * 1e-9) ** 2",
         "the band moves by a (sigma - sigma_ref)^2", "degC/GPa^2", -200.0, 200.0, 0.5, None,
         _TH, ("high_load",)),
    # --- tension, eqs. 2-3 -----------------------------------------------------------------
    Term("stiffness_martensite", "tension", "stiffness", "K + a * K0 * xi",
         "K0 ((1 - xi) + a xi): martensite pulls too", "-", -1.0, 1.0, 0.01,
         "martensite stiffness, a = E_m / E_a (the catalogue's martensite_stiffness)", _TH,
         ("low_temperature",)),
    Term("tension_quadratic", "tension", "tension", "F * (1.0 + a * F / area * 1e-9)",
         "F (1 + a F / A): the tension grows nonlinearly with stretch (a < 0: it saturates)",
         "1/GPa", -5.0, 5.0, 0.01,
         "tension saturation when a < 0 (the catalogue's tension_saturation)", _TH,
         ("high_load",)),
    Term("elongation_thermal", "tension", "elongation", "e - a * l0 * (T - T_ref)",
         "the wire lengthens by a l0 (T - T_ref)", "1/degC", -2e-4, 2e-4, 1e-6,
         "thermal expansion (the catalogue's thermal_expansion)", _TH, ("high_temperature",)),
    Term("elongation_phase", "tension", "elongation", "e - a * l0 * xi",
         "the wire lengthens by a l0 xi: martensite is longer at rest", "-", -0.05, 0.05, 1e-4,
         "a transformation strain of the unloaded wire (two-way memory)", _TH,
         ("low_temperature",)),
    # --- mechanics, eq. 1 ------------------------------------------------------------------
    _dry_friction("friction_tanh_005", 0.005),
    _dry_friction("friction_tanh_02", 0.02),
    _dry_friction("friction_tanh_1", 0.1, "smoothed, "),
    Term("friction_stribeck", "mechanics", "shaft_torque",
         "tau - a * math.tanh(omega / 0.005) * math.exp(-(omega / 0.05) ** 2)",
         "a torque a tanh(omega / 0.005 rad/s) exp(-(omega / 0.05 rad/s)^2) against slow "
         "motion: the bearings stick harder than they slide", "N*m", -0.05, 0.05, 1e-4,
         "Stribeck friction (static friction above the Coulomb level at low speed; with a "
         "tanh term: the catalogue's coulomb_friction plus stiction)", ("theta",),
         ("slow_motion", "reversal"),
         exact_expr="tau - a * math.tanh(omega / v_c) * math.exp(-(omega / v_s) ** 2)",
         shape=(_creep(0.005), _stribeck_velocity(0.05))),
    Term("drag_quadratic", "mechanics", "shaft_torque", "tau - a * omega * abs(omega)",
         "a torque a omega |omega| against the motion: quadratic (air) drag", "N*m*s^2",
         -0.05, 0.05, 1e-4, "quadratic drag", ("theta",), ("fast_motion",)),
    Term("spring", "mechanics", "shaft_torque", "tau - a * theta",
         "a torque a theta toward zero: a spring on the shaft", "N*m/rad", -0.05, 0.05, 1e-4,
         "an elastic load or a cable's stiffness", ("theta",), ("large_angle",)),
    Term("gravity", "mechanics", "shaft_torque", "tau - a * math.sin(theta)",
         "a torque a sin(theta): a pendulum torque the rig's m g l does not hold", "N*m",
         -0.05, 0.05, 1e-4, "an unbalanced mass (m g l error)", ("theta",), ("large_angle",)),
    Term("bias_torque", "mechanics", "shaft_torque", "tau - a",
         "a constant torque a on the shaft", "N*m", -0.05, 0.05, 1e-4, None, ("theta",),
         ("steady",)),
    # --- sensors ---------------------------------------------------------------------------
    Term("temperature_lag", "sensor", "temperature_reading",
         f"T - a * (T - s) / {LAG_FILTER_S}",
         "the reading is T - a dT/dt: it lags the wire by a", "s", -0.5, 5.0, 0.01,
         "first-order sensor lag (the catalogue's temperature_sensor_lag; a = time constant)",
         _T, ("heating", "cooling"), stateful=True,
         exact_expr="s", exact_state="(T - s) / a", exact_lower=2e-3),
    Term("temperature_offset", "sensor", "temperature_reading", "T + a",
         "the temperature reads a too high", "degC", -20.0, 20.0, 0.1, "a thermocouple offset",
         _T, ("steady",)),
    Term("temperature_gain", "sensor", "temperature_reading", "T + a * (T - 25.0)",
         "the temperature reading's gain is 1 + a about 25 degC", "-", -0.5, 0.5, 1e-3,
         "a thermocouple gain error", _T, ("high_temperature",)),
    Term("theta_offset", "sensor", "theta_reading", "theta + a",
         "the angle reads a too high", "rad", -0.2, 0.2, 1e-3,
         "a potentiometer offset (the catalogue's sensor_offset)", ("theta",), ("steady",)),
    Term("theta_gain", "sensor", "theta_reading", "theta * (1.0 + a)",
         "the angle reading's gain is 1 + a", "-", -0.2, 0.2, 1e-3,
         "a potentiometer gain error (the catalogue's sensor_offset)", ("theta",),
         ("large_angle",)),
)
TERMS: dict[str, Term] = {t.key: t for t in LIBRARY}


def terms_for(groups: Sequence[str]) -> list[Term]:
    """The library terms that answer the failing links ``groups`` (link names): a thermal
    failure selects heat terms and temperature-sensor terms (a lagging sensor fails the
    thermal link test too), a downstream one phase, tension, mechanics and angle-sensor terms."""
    want = set(groups)
    out = []
    for t in LIBRARY:
        if t.link == "sensor":
            if (set(t.channels) & set(_T) and want & set(THERMAL_LINKS)) or \
                    ("theta" in t.channels and want & set(DOWNSTREAM_LINKS)):
                out.append(t)
        elif want & set(t.group):
            out.append(t)
    return out


def effect_source(class_name: str, effect_name: str, terms: Sequence[Term],
                  values: Sequence[float] | None = None, *, story: str | None = None,
                  header: str = "", stds: Sequence[float | None] | None = None,
                  exact: bool = False, shapes: Mapping[str, float] | None = None,
                  shape_stds: Mapping[str, float | None] | None = None) -> str:
    """The Python source of one Effect class holding ``terms`` (coefficients ``values``,
    default each term's probe), readable and in the catalogue's contract. ``exact``: each
    term in its exact form (a discovered effect) rather than the first-order expansion the
    sensitivities use (the library); its shape parameters follow its coefficient, valued by
    ``shapes`` (written name -> value, default each one's default)."""
    terms = list(terms)
    if not terms:
        raise ValueError("an effect needs at least one term")
    if len({t.key for t in terms}) != len(terms):
        raise ValueError("terms must be distinct")
    if sum(t.stateful for t in terms) > 1:
        raise ValueError("at most one stateful term per effect")
    values = [t.probe for t in terms] if values is None else list(values)
    shapes, shape_stds = dict(shapes or {}), dict(shape_stds or {})
    # every parameter in the written order, (Parameter at its value, std); index by name
    written = []
    for k, (t, v) in enumerate(zip(terms, values)):
        written.append((t.parameter(v, exact), stds[k] if stds is not None else None))
        for q in t.shape_parameters(exact):
            v_q = min(max(shapes.get(q.name, q.default), q.lower), q.upper)
            written.append((dataclasses.replace(q, default=float(v_q)), shape_stds.get(q.name)))
    index = {p.name: k for k, (p, _) in enumerate(written)}
    links = [t.link for t in terms]
    link = max(set(links), key=links.count)
    channels = tuple(dict.fromkeys(c for t in terms for c in t.channels))
    regimes = tuple(dict.fromkeys(r for t in terms for r in t.regimes))
    forms = "; ".join(t.form for t in terms)
    story = story or f"found by term discovery at the {link} link: {forms}"
    lines = [f'"""{effect_name}: {header or "an effect found by sma-identify term discovery"}.',
             "", "Terms (each a change of one hook of sma_core.effects.base; a = its coefficient):"]
    for t, v in zip(terms, values):
        lines.append(f"  {t.key} = {v:.6g} {t.unit}: {t.hook} -> {t.expression(exact)}"
                     + (f", ds/dt = {t.exact_state}" if exact and t.exact_state else ""))
        for q, q_w in zip(t.shape, t.shape_parameters(exact)):
            lines.append(f"      {q.name} = {written[index[q_w.name]][0].default:.6g} {q.unit}: "
                         f"{q.doc}")
        lines.append(f"      {t.form}" + (f" [{t.known_as}]" if t.known_as else ""))
    lines += ['"""', "", "import math", "", "from sma_core.effects import Effect, Parameter, Signature",
              "", "", f"class {class_name}(Effect):", f"    name = {effect_name!r}",
              f"    story = {story!r}"]
    if any(t.stateful for t in terms):
        lines.append("    has_state = True")
    lines.append("    parameters = (")
    for p, std in written:
        doc = p.doc
        if std is not None:
            doc += f"; fitted {p.default:.4g} +- {std:.2g} {p.unit}"
        lines.append(f"        Parameter({p.name!r}, {p.default!r}, {p.lower!r}, {p.upper!r}, "
                     f"{p.unit!r},")
        lines.append(f"                  {doc!r}, null={p.null!r}),")
    lines.append("    )")
    text = f"the error this effect removes is in {', '.join(channels)}: {forms}"
    lines.append(f"    signature = Signature(link={link!r}, channels={channels!r},")
    lines.append(f"                          regimes={regimes!r},")
    lines.append(f"                          text={text!r})")
    by_hook: dict[str, list[Term]] = {}
    for t in terms:
        by_hook.setdefault(t.hook, []).append(t)
    for hook, items in by_hook.items():
        args = HOOKS[hook]
        var = HOOK_VAR[hook]
        body = []
        for t in items:
            # every parameter read first, then the expression (sma_core.effects.base: hooks)
            names = {"a": t.key, **{q.name: q_w.name for q, q_w in
                                     zip(t.shape, t.shape_parameters(exact))}}
            local = {n: f"{t.key}_{n}" for n in names}
            body.append(f"# {t.form}")
            expr = t.expression(exact)
            for n, w in names.items():
                if len(names) > 1:
                    body.append(f"{local[n]} = p[{index[w]}]")
                expr = re.sub(rf"\b{n}\b", local[n] if len(names) > 1 else f"p[{index[w]}]",
                              expr)
            body.append(f"{var} = " + expr)
        body.append(f"return {var}")
        lines += ["", "    @staticmethod", f"    def {hook}({', '.join(args)}):",
                  textwrap.indent("\n".join(body), " " * 8)]
    stateful = [t for t in terms if t.stateful]
    if stateful and exact and stateful[0].exact_state:
        t = stateful[0]
        lines += ["", "    @staticmethod", "    def state_rate(s, T, T_tablet, C, p):",
                  f"        # {t.form}",
                  "        return " + re.sub(r"\ba\b", f"p[{index[t.key]}]", t.exact_state), "",
                  "    @staticmethod", "    def state_initial(T, T_tablet, C, p):", "        return T"]
    elif stateful:
        lines += ["", "    @staticmethod", "    def state_rate(s, T, T_tablet, C, p):",
                  f"        # a fast first-order filter of the wire temperature: (T - s) / tau_f "
                  f"= dT/dt, tau_f = {LAG_FILTER_S} s",
                  f"        return (T - s) / {LAG_FILTER_S}", "", "    @staticmethod",
                  "    def state_initial(T, T_tablet, C, p):", "        return T"]
    return "\n".join(lines) + "\n"


def library_source(terms: Sequence[Term] = LIBRARY) -> str:
    """Every term of ``terms`` in one effect (all coefficients 0): the sensitivity kernel."""
    stateful = [t for t in terms if t.stateful]
    terms = [t for t in terms if not t.stateful] + stateful[:1]
    return effect_source("TermLibrary", "term_library", terms, [0.0] * len(terms),
                         story="every candidate term of the discovery library, each with its "
                               "own coefficient (0: the baseline)",
                         header="the library of candidate terms (all at 0: the baseline)")


def source_digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:12]


__all__ = ["DOWNSTREAM_LINKS", "LIBRARY", "TERMS", "THERMAL_LINKS", "Term", "effect_source",
           "library_source", "terms_for"]
