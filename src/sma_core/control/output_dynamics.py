"""The controlled outputs' input-affine-quadratic form (eqs. 15-19 and 33-37).

The control laws need the first derivative of the output in which the drive
command ``u`` appears, written as ``f + g u + h u^2``. The terms are derived
here from the baseline equations of :mod:`sma_core.model`, with the constants
taken from a :class:`~sma_core.model.Model`'s parameters (so the controller's
internal model is the same type the simulator and the fitter use; a model's
effects are not in these analytic terms, only its baseline parameters).

Notation (SI, temperatures in degC)::

    I = J + m l^2 (kg m^2), c (N m s), mgl = m g l (N m), k = k_load (N m/rad)
    K0 = E_a (pi d^2/4) / l0 (N/m), e0 = eps0 l_max (m), r (m)
    mc = m_w c_p (J/(m degC)), R (ohm/m), hA = h pi d (W/(m degC)), C (W/(m degC))
    i_a = i0 + gi u, i_b = i0 - gi u (A)                    drive law
    D_w = dxi_w/dT_w (1/degC)                                slope of the phase law (eq. 4)
                                                             on the wire's current branch
    Q_w = i0^2 R - hA (T_w - T_amb) - C (T_w - T_tablet)     heat into wire w at u = 0 (W/m)

Position: relative degree 3 (eqs. 15-19)
----------------------------------------
Differentiate eq. (1), ``I th'' + c th' + mgl sin th = r (T_a - T_b) - k th``, once::

    I th''' = -c th'' - (mgl cos th + k) th' + r (dT_a/dt - dT_b/dt)             (15)

and eqs. (2, 3), ``T_a = K0 (1 - xi_a)(e0 - r th)``, ``T_b = K0 (1 - xi_b)(e0 + r th)``::

    dT_a/dt = -K0 (e0 - r th) D_a dT_a/dt|_wire - K0 (1 - xi_a) r th'
    dT_b/dt = -K0 (e0 + r th) D_b dT_b/dt|_wire + K0 (1 - xi_b) r th'            (16)

with the wire temperatures' rate from eq. (5), ``mc dT_w/dt = i_w^2 R - hA (T_w -
T_amb) - C (T_w - T_tablet)``. Since ``i_a^2 = i0^2 + 2 i0 gi u + gi^2 u^2`` and
``i_b^2 = i0^2 - 2 i0 gi u + gi^2 u^2``, with::

    b_a = -r K0 (e0 - r th) D_a / (I mc) >= 0,   b_b = r K0 (e0 + r th) D_b / (I mc) <= 0

(rad/s^3 per W/m; ``D_w <= 0`` on both branches) the third derivative is
``th''' = f' + g' u + h' u^2`` with::

    f' = [-c th'' - (mgl cos th + k + r^2 K0 (2 - xi_a - xi_b)) th'] / I
         + b_a Q_a + b_b Q_b                                                      (17)
    g' = 2 i0 gi R (b_a - b_b)                                                    (18)
    h' = gi^2 R (b_a + b_b)                                                       (19)

Torque: relative degree 1 (eqs. 33-37)
--------------------------------------
The load torque is that of the elastic load, ``T_l = k th``. Its derivative
``k th'`` does not contain ``u``; the paper's relative-degree-1 law follows
from the *quasi-static* balance of eq. (1) (``th'' = th' = 0`` in the
mechanics, which settle faster than the wires' heat)::

    r (T_a - T_b) = mgl sin th + k th                                             (33)

Differentiating (33) along its solution ``th(xi_a, xi_b)``::

    k_tot th' = r K0 [-(e0 - r th) dxi_a/dt + (e0 + r th) dxi_b/dt]
    k_tot = mgl cos th + k + r^2 K0 (2 - xi_a - xi_b)   (N m/rad, the total stiffness)

so that ``dT_l/dt = k th' = f'' + g'' u + h'' u^2`` with
``c_a = -k r K0 (e0 - r th) D_a / (k_tot mc)``, ``c_b = k r K0 (e0 + r th) D_b / (k_tot mc)``::

    f'' = c_a Q_a + c_b Q_b                                                       (35)
    g'' = 2 i0 gi R (c_a - c_b)                                                   (36)
    h'' = gi^2 R (c_a + c_b)                                                      (37)

The mechanical lag ``c / k_tot`` this neglects (0.1-0.3 s on the default rig) is
what limits the torque loop's gain (docs/control.md).

Equation numbers follow the ranges the spec gives for the paper's terms
(15-19, 33-37); the intermediate steps are numbered here, not in the paper.
"""

from __future__ import annotations

import math

from ..model import Model


class OutputDynamics:
    """Evaluate (f, g, h) of eqs. 17-19 (position) and 35-37 (torque) from a model's parameters.

    Parameters
    ----------
    model : Model
        The controller's internal model (its baseline parameters are used).

    All methods take plain floats (rad, rad/s, rad/s^2, degC, -, 1/degC) and
    return plain floats, for use in a 500 Hz loop.
    """

    def __init__(self, model: Model):
        if not isinstance(model, Model):
            raise TypeError(f"OutputDynamics needs a sma_core.model.Model, got {type(model).__name__}")
        self.model = model
        p = model.parameters()
        d = p["wire_diameter"]
        area = math.pi * d * d / 4.0
        self.inertia = p["J"] + p["mass"] * p["beam_length"] ** 2      # kg m^2
        self.damping = p["c"]                                          # N m s
        self.mgl = p["mass"] * p["g"] * p["beam_length"]               # N m
        self.k_load = p["k_load"]                                      # N m/rad
        self.r = p["r"]                                                # m
        self.K0 = p["E_a"] * area / p["wire_length"]                   # N/m, eqs. 2-3
        self.e0 = p["prestrain"] * p["wire_length"]                    # m, eps0 l_max
        self.mc = p["rho"] * area * p["c_p"]                           # J/(m degC), m_w c_p
        self.R = p["R"]                                                # ohm/m
        self.hA = p["h"] * math.pi * d                                 # W/(m degC)
        self.C = p["C"]                                                # W/(m degC)
        self.T_amb = p["T_amb"]
        self.T_tablet = p["T_tablet"]
        self.i0 = p["i_bias"]
        self.gi = p["i_gain"]
        self.u_max = p["u_max"]

    def heat_at_zero_command(self, T: float) -> float:
        """Q_w = i0^2 R - hA (T - T_amb) - C (T - T_tablet), W/m (eq. 5 at u = 0)."""
        return self.i0 * self.i0 * self.R - self.hA * (T - self.T_amb) - self.C * (T - self.T_tablet)

    def stiffness(self, theta: float, xi_a: float, xi_b: float) -> float:
        """k_tot = mgl cos th + k + r^2 K0 (2 - xi_a - xi_b), N m/rad."""
        return (self.mgl * math.cos(theta) + self.k_load
                + self.r * self.r * self.K0 * (2.0 - xi_a - xi_b))

    def wire_torque(self, theta: float, xi_a: float, xi_b: float) -> float:
        """r (T_a - T_b), N m (eqs. 2-3)."""
        return self.r * self.K0 * ((1.0 - xi_a) * (self.e0 - self.r * theta)
                                   - (1.0 - xi_b) * (self.e0 + self.r * theta))

    def position(self, theta: float, omega: float, alpha: float, T_a: float, T_b: float,
                 xi_a: float, xi_b: float, dxi_a: float, dxi_b: float) -> tuple[float, float, float]:
        """(f', g', h') of th''' = f' + g' u + h' u^2 (eqs. 17-19), rad/s^3.

        ``omega``, ``alpha``: th' (rad/s) and th'' (rad/s^2); ``dxi_a``, ``dxi_b``: dxi/dT (1/degC).
        """
        rK0 = self.r * self.K0
        scale = rK0 / (self.inertia * self.mc)
        b_a = -scale * (self.e0 - self.r * theta) * dxi_a
        b_b = scale * (self.e0 + self.r * theta) * dxi_b
        f = ((-self.damping * alpha - self.stiffness(theta, xi_a, xi_b) * omega) / self.inertia
             + b_a * self.heat_at_zero_command(T_a) + b_b * self.heat_at_zero_command(T_b))
        g = 2.0 * self.i0 * self.gi * self.R * (b_a - b_b)
        h = self.gi * self.gi * self.R * (b_a + b_b)
        return f, g, h

    def torque(self, theta: float, T_a: float, T_b: float, xi_a: float, xi_b: float,
               dxi_a: float, dxi_b: float) -> tuple[float, float, float]:
        """(f'', g'', h'') of dT_l/dt = f'' + g'' u + h'' u^2 (eqs. 35-37), N m/s."""
        k_tot = self.stiffness(theta, xi_a, xi_b)
        scale = self.k_load * self.r * self.K0 / (k_tot * self.mc)
        c_a = -scale * (self.e0 - self.r * theta) * dxi_a
        c_b = scale * (self.e0 + self.r * theta) * dxi_b
        f = c_a * self.heat_at_zero_command(T_a) + c_b * self.heat_at_zero_command(T_b)
        g = 2.0 * self.i0 * self.gi * self.R * (c_a - c_b)
        h = self.gi * self.gi * self.R * (c_a + c_b)
        return f, g, h


__all__ = ["OutputDynamics"]
