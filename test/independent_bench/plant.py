"""The lab's own model of the antagonistic SMA actuator, written from shared/spec/model.md.

Nothing here comes from ``sma_core``: the equations are typed again from the
spec and the physics, each effect is written in the lab's own parametrisation
(the one a materials paper or a datasheet gives), and the state and its memory
are organised for an adaptive integrator (:mod:`independent_bench.integrate`).

State ``y``: ``[theta (rad), omega (rad/s), T_a, T_b (degC)]``, then
``[T_tab_a, T_tab_b]`` with ``tablet_dynamics`` and ``[T_s_a, T_s_b]`` (the
thermocouple junctions) with ``temperature_sensor_lag``.

Branch memory per wire (eq. 4 of the spec): :class:`Branch` ``(heating, xi_M,
xi_A)``; it changes only at a reversal of the sign of dT/dt, which the
integrator locates as an event, never inside a step.

Equations (temperatures in degC, SI otherwise):

    (J + m l^2) th'' = r (F_a - F_b) - c th' - m g l sin th - k_load th - T_f(th')      (P1)
    F = K(xi) e,  K(xi) = K_A (1 - xi) + K_M xi,  K_A = E_a A / l0                       (P2)
    e_a = eps0 l0 - r th - l0 alpha(xi) (T - T_asm),  e_b = eps0 l0 + r th - ...          (P3)
    heating: xi = xi_M L(k_A (T - T_A(sigma))),  cooling: xi = (1 - xi_A) L(k_M (T - T_M(sigma))) + xi_A
             L(x) = 1/(1 + e^x), k_A = 6.2/(A_f - A_s), T_A = (A_s + A_f)/2 + sigma/C_A      (P4)
    m_w c_p T' = i^2 R(xi) - h(T) a_s (T - T_amb) - C (T - T_tab) + m_w dH xi'             (P5)

``K_M = 0`` (martensite carries no load), ``alpha = 0``, ``C_A = C_M = inf``,
``dH = 0``, ``R(xi) = R``, ``h(T) = h`` and ``T_f = 0`` unless an effect is on.
"""

from __future__ import annotations

import dataclasses
import math

from scipy.optimize import brentq

#: eq. 4's width constant: L(+-3.1) puts 4.3 % / 95.7 % at the band's ends.
BAND_WIDTH_CONSTANT = 6.2

#: The effects this bench can switch on, with their parameters in the lab's units and the
#: value each takes at ``size = 1`` (a realistic size on this bench; see EFFECT_NOTES).
EFFECTS: dict[str, dict[str, float]] = {
    # heat of transformation per mass, J/kg (Flexinol 24.2 J/g; DSC of NiTi 20-25 J/g)
    'latent_heat': {'delta_H': 22.0e3},
    # Clausius-Clapeyron slopes d(sigma)/dT of the austenite and martensite bands, MPa/degC
    'stress_dependent_transformation': {'C_A': 10.0, 'C_M': 10.0},
    # martensite (twinned) modulus, Pa
    'martensite_stiffness': {'E_m': 20e9},
    # resistivity of martensite over that of austenite (Flexinol datasheet 76/82 = 0.93)
    'phase_dependent_resistance': {'resistivity_ratio': 0.90},
    # Peltier tablet under each wire: heat capacity and conductance to its cold plate, per length
    'tablet_dynamics': {'capacity': 1.0, 'conductance': 1.0},
    # h(T) = h + h_rise (|T - T_amb| / 80)^n: the rise of h at 80 degC over ambient, W/(m^2 degC),
    # and the exponent (1/4 laminar, 1/3 turbulent free convection)
    'convection_temperature_dependence': {'h_rise': 38.0, 'exponent': 1.0 / 3.0},
    # Stribeck friction of the shaft bearings: kinetic and static torque, N m; velocities, rad/s
    'coulomb_friction': {'kinetic': 3e-3, 'static': 4e-3, 'stribeck_velocity': 0.05,
                         'regularisation': 0.01},
    # thermocouple junction glued to the wire: first-order time constant, s
    'temperature_sensor_lag': {'time_constant': 0.2},
    # a wire cannot push
    'wire_slack': {},
    # potentiometer zero and gain error
    'sensor_offset': {'theta_offset': 0.02, 'theta_gain': 0.03},
    # linear expansion of each phase, 1/degC, and the temperature at which the wires were set
    'thermal_expansion': {'alpha_austenite': 11e-6, 'alpha_martensite': 6.6e-6, 'T_assembly': 22.0},
    # detwinning plateau: tension saturates at plateau_stress (Pa); knee sharpness n
    'tension_saturation': {'plateau_stress': 150e6, 'sharpness': 4.0},
}

#: The null value of each parameter that has one (the effect does nothing there).
_NULL = {
    'latent_heat': {'delta_H': 0.0},
    'phase_dependent_resistance': {'resistivity_ratio': 1.0},
    'coulomb_friction': {'kinetic': 0.0, 'static': 0.0},
    'temperature_sensor_lag': {},
    'sensor_offset': {'theta_offset': 0.0, 'theta_gain': 0.0},
    'thermal_expansion': {'alpha_austenite': 0.0, 'alpha_martensite': 0.0},
    'convection_temperature_dependence': {'h_rise': 0.0},
    'martensite_stiffness': {'E_m': 0.0},
}


def effect_parameters(name: str, size: float = 1.0, **given: float) -> dict[str, float]:
    """An effect's parameters at ``size`` times its realistic strength (``given`` override).

    Strength scales the departure from the null: the latent heat, the friction torques,
    the offsets, the expansion coefficients, ``1 - resistivity_ratio``, ``E_m`` and the
    time constant, the tablet's capacity and ``h_rise`` scale with ``size``; the
    Clausius-Clapeyron slopes, the tablet's conductance and the plateau stress scale inversely (a stronger effect is a lower plateau, a smaller
    slope).
    """
    if name not in EFFECTS:
        raise ValueError(f"unknown effect {name!r}; the bench has {', '.join(EFFECTS)}")
    out = dict(EFFECTS[name])
    if size != 1.0:
        null = _NULL.get(name, {})
        for k, v in out.items():
            if k in null:
                out[k] = null[k] + size * (v - null[k])
        if name == 'stress_dependent_transformation':
            out = {k: v / size for k, v in out.items()}
        elif name == 'tension_saturation':
            out['plateau_stress'] /= size
        elif name == 'temperature_sensor_lag':
            out['time_constant'] *= size
        elif name == 'tablet_dynamics':
            # an ideal sink has no capacity and an infinite conductance
            out['capacity'] *= size
            out['conductance'] /= size
    unknown = set(given) - set(out)
    if unknown:
        raise ValueError(f'effect {name!r} has no parameter(s) {sorted(unknown)}; it has {sorted(out)}')
    out.update({k: float(v) for k, v in given.items()})
    return out


def logistic(x: float) -> float:
    """L(x) = 1 / (1 + e^x), eq. 4's sigmoid (decreasing)."""
    if x > 700.0:
        return 0.0
    if x < -700.0:
        return 1.0
    return 1.0 / (1.0 + math.exp(x))


@dataclasses.dataclass
class Branch:
    """Branch memory of one wire (eq. 4): direction and the two branch constants."""

    heating: bool = True
    xi_M: float = 1.0
    xi_A: float = 0.0


@dataclasses.dataclass
class Wire:
    """Algebraic quantities of one wire at one instant."""

    xi: float
    force: float
    stress: float
    dxi_dT: float
    heat: float       # the right-hand side of P5 without the latent term, W/m
    capacity: float   # m_w c_p - m_w dH dxi/dT, J/(m degC)


class Plant:
    """The true bench: constants (rig keys and material values) and switched-on effects.

    ``constants`` holds the rig keys of the spec (SI) and the material values
    ``A_s, A_f, M_s, M_f`` (degC, at zero stress), ``C`` (W/(m degC)),
    ``J`` (kg m^2), ``c`` (N m s). ``effects`` maps effect name -> parameters
    (see :data:`EFFECTS`).
    """

    def __init__(self, constants: dict[str, float], effects: dict[str, dict[str, float]]):
        self.k = dict(constants)
        self.effects = {n: dict(p) for n, p in effects.items()}
        unknown = set(self.effects) - set(EFFECTS)
        if unknown:
            raise ValueError(f"unknown effect(s) {sorted(unknown)}; the bench has {', '.join(EFFECTS)}")
        k = self.k
        d = k['wire_diameter']
        self.area = math.pi * d * d / 4.0                       # m^2
        self.m_w = k['rho'] * self.area                         # kg/m
        self.a_s = math.pi * d                                  # m^2/m, surface per length
        self.K_A = k['E_a'] * self.area / k['wire_length']      # N/m
        ms = self.effects.get('martensite_stiffness')
        self.K_M = ms['E_m'] * self.area / k['wire_length'] if ms else 0.0
        self.e_pre = k['prestrain'] * k['wire_length']          # m, eps0 l_max
        self.inertia = k['J'] + k['mass'] * k['beam_length'] ** 2
        self.k_A = BAND_WIDTH_CONSTANT / (k['A_f'] - k['A_s'])
        self.k_M = BAND_WIDTH_CONSTANT / (k['M_s'] - k['M_f'])
        self.mid_A = 0.5 * (k['A_s'] + k['A_f'])
        self.mid_M = 0.5 * (k['M_s'] + k['M_f'])
        sd = self.effects.get('stress_dependent_transformation')
        # band shift per Pa (degC/Pa): 1 / (C_X in Pa/degC)
        self.shift_A = 1.0 / (sd['C_A'] * 1e6) if sd else 0.0
        self.shift_M = 1.0 / (sd['C_M'] * 1e6) if sd else 0.0
        self.coupled = bool(sd)
        self.n_extra = 0
        self.i_tab = self.i_sensor = None
        if 'tablet_dynamics' in self.effects:
            self.i_tab = 4 + self.n_extra
            self.n_extra += 2
        if 'temperature_sensor_lag' in self.effects:
            self.i_sensor = 4 + self.n_extra
            self.n_extra += 2
        self.n_state = 4 + self.n_extra

    # ---------------------------------------------------------------- wire
    def elongation(self, wire: int, theta: float, T: float, xi: float) -> float:
        """P3: the wire's stretch, m; wire 0 (a) shortens with theta, wire 1 (b) lengthens."""
        e = self.e_pre - self.k['r'] * theta if wire == 0 else self.e_pre + self.k['r'] * theta
        te = self.effects.get('thermal_expansion')
        if te:
            alpha = te['alpha_austenite'] * (1.0 - xi) + te['alpha_martensite'] * xi
            e -= self.k['wire_length'] * alpha * (T - te['T_assembly'])
        return e

    def force(self, wire: int, theta: float, T: float, xi: float) -> float:
        """P2 with the tension-side effects: N."""
        F = (self.K_A * (1.0 - xi) + self.K_M * xi) * self.elongation(wire, theta, T, xi)
        ts = self.effects.get('tension_saturation')
        if ts and F > 0.0:
            # smooth elastic-plastic knee: F_p x / (1 + x^n)^(1/n), x = F / F_p
            F_p = ts['plateau_stress'] * self.area
            n = ts['sharpness']
            x = F / F_p
            F = F_p * x / (1.0 + x ** n) ** (1.0 / n)
        if 'wire_slack' in self.effects and F < 0.0:
            F = 0.0
        return F

    def branch_value(self, T: float, stress: float, br: Branch) -> tuple[float, float]:
        """P4 on the wire's branch at temperature T and stress (Pa): xi and dxi/dT at fixed stress."""
        if br.heating:
            s = logistic(self.k_A * (T - self.mid_A - self.shift_A * stress))
            xi = br.xi_M * s
            slope = -br.xi_M * self.k_A * s * (1.0 - s)
        else:
            s = logistic(self.k_M * (T - self.mid_M - self.shift_M * stress))
            xi = (1.0 - br.xi_A) * s + br.xi_A
            slope = -(1.0 - br.xi_A) * self.k_M * s * (1.0 - s)
        return min(max(xi, 0.0), 1.0), slope

    def fraction(self, wire: int, theta: float, T: float, br: Branch) -> tuple[float, float]:
        """xi of the wire and dxi/dT at fixed angle: P4 solved with the stress it sets (P2)."""
        if not self.coupled:
            return self.branch_value(T, 0.0, br)

        def gap(xi):
            return xi - self.branch_value(T, self.force(wire, theta, T, xi) / self.area, br)[0]

        xi = brentq(gap, 0.0, 1.0, xtol=1e-14, rtol=1e-14) if gap(0.0) < 0.0 < gap(1.0) else (
            0.0 if gap(0.0) >= 0.0 else 1.0)
        stress = self.force(wire, theta, T, xi) / self.area
        _, b_T = self.branch_value(T, stress, br)
        # implicit derivative at fixed theta: dxi/dT = b_T / (1 - b_sigma dsigma/dxi),
        # b_sigma = -shift b_T (the band moves with stress)
        h = 1e-6
        lo, hi = max(xi - h, 0.0), min(xi + h, 1.0)
        ds_dxi = (self.force(wire, theta, T, hi) - self.force(wire, theta, T, lo)) / (self.area * (hi - lo))
        shift = self.shift_A if br.heating else self.shift_M
        return xi, b_T / (1.0 + shift * b_T * ds_dxi)

    def wire(self, wire: int, theta: float, T: float, i: float, br: Branch, T_tab: float) -> Wire:
        """Everything P2-P5 say about one wire at one instant."""
        k = self.k
        xi, dxi_dT = self.fraction(wire, theta, T, br)
        F = self.force(wire, theta, T, xi)
        R = k['R']
        pr = self.effects.get('phase_dependent_resistance')
        if pr:
            # resistance per length of the two phases in proportion: R_A (1 - xi) + R_M xi
            R = k['R'] * ((1.0 - xi) + pr['resistivity_ratio'] * xi)
        h = k['h']
        cv = self.effects.get('convection_temperature_dependence')
        if cv:
            h = k['h'] + cv['h_rise'] * (abs(T - k['T_amb']) / 80.0) ** cv['exponent']
        # P5 without the latent term, W/m
        q = i * i * R - h * self.a_s * (T - k['T_amb']) - k['C'] * (T - T_tab)
        cap = self.m_w * k['c_p']
        lh = self.effects.get('latent_heat')
        if lh:
            # m_w c_p T' = q + m_w dH xi' with xi' = (dxi/dT) T'  =>  (m_w c_p - m_w dH dxi/dT) T' = q
            cap -= self.m_w * lh['delta_H'] * dxi_dT
        return Wire(xi=xi, force=F, stress=F / self.area, dxi_dT=dxi_dT, heat=q, capacity=cap)

    def friction(self, omega: float) -> float:
        """Stribeck friction torque of the bearings, N m, regularised near omega = 0."""
        cf = self.effects.get('coulomb_friction')
        if not cf:
            return 0.0
        level = cf['kinetic'] + (cf['static'] - cf['kinetic']) * math.exp(
            -(omega / cf['stribeck_velocity']) ** 2)
        return level * math.tanh(omega / cf['regularisation'])

    # ---------------------------------------------------------------- whole state
    def tablet(self, y, w: int) -> float:
        return y[self.i_tab + w] if self.i_tab is not None else self.k['T_tablet']

    def derivatives(self, y, i_a: float, i_b: float, branches) -> tuple[list, list]:
        """dy/dt and the two wires' :class:`Wire` at state y with currents i_a, i_b (A)."""
        k = self.k
        theta, omega = y[0], y[1]
        wires = [self.wire(w, theta, y[2 + w], (i_a, i_b)[w], branches[w], self.tablet(y, w))
                 for w in (0, 1)]
        torque = (k['r'] * (wires[0].force - wires[1].force) - k['c'] * omega
                  - k['mass'] * k['g'] * k['beam_length'] * math.sin(theta)
                  - k['k_load'] * theta - self.friction(omega))           # P1, N m
        dy = [omega, torque / self.inertia,
              wires[0].heat / wires[0].capacity, wires[1].heat / wires[1].capacity]
        if self.i_tab is not None:
            td = self.effects['tablet_dynamics']
            for w in (0, 1):
                # C_tab T_tab' = C (T - T_tab) - G (T_tab - T_cold), W/m
                Tt = y[self.i_tab + w]
                dy.append((k['C'] * (y[2 + w] - Tt) - td['conductance'] * (Tt - k['T_tablet']))
                          / td['capacity'])
        if self.i_sensor is not None:
            tau = self.effects['temperature_sensor_lag']['time_constant']
            for w in (0, 1):
                dy.append((y[2 + w] - y[self.i_sensor + w]) / tau)          # tau T_s' = T - T_s
        return dy, wires

    def reverse(self, y, w: int, br: Branch) -> Branch:
        """The branch after a reversal of wire w at state y: eq. 4's constants, xi continuous."""
        theta, T = y[0], y[2 + w]
        xi_r, _ = self.fraction(w, theta, T, br)
        stress = self.force(w, theta, T, xi_r) / self.area
        if br.heating:   # heating -> cooling: xi_A from xi_r = (1 - xi_A) s_M + xi_A
            s = logistic(self.k_M * (T - self.mid_M - self.shift_M * stress))
            xi_A = (xi_r - s) / (1.0 - s) if s < 1.0 else 1.0
            return Branch(False, br.xi_M, min(max(xi_A, 0.0), 1.0))
        s = logistic(self.k_A * (T - self.mid_A - self.shift_A * stress))
        xi_M = xi_r / s if s > 0.0 else 1.0
        return Branch(True, min(max(xi_M, 0.0), 1.0), br.xi_A)

    def initial_state(self, T0: float) -> list[float]:
        """At rest at angle 0, both wires and any tablet / junction at T0."""
        y = [0.0, 0.0, T0, T0]
        if self.i_tab is not None:
            y += [self.k['T_tablet'], self.k['T_tablet']]
        if self.i_sensor is not None:
            y += [T0, T0]
        return y

    def wire_temperature_reading(self, y, w: int) -> float:
        """What the thermocouple junction is at (before its noise), degC."""
        return y[self.i_sensor + w] if self.i_sensor is not None else y[2 + w]

    def theta_reading(self, theta: float) -> float:
        """What the potentiometer's track says (before its noise), rad."""
        so = self.effects.get('sensor_offset')
        return theta * (1.0 + so['theta_gain']) + so['theta_offset'] if so else theta


__all__ = ['BAND_WIDTH_CONSTANT', 'EFFECTS', 'Branch', 'Plant', 'Wire', 'effect_parameters',
           'logistic']
