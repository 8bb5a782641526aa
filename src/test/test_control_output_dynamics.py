"""f, g, h of the outputs (eqs. 15-19, 33-37) against the simulation kernel, numerically."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from sma_core.control.output_dynamics import OutputDynamics
from sma_core.model import Model
from sma_core.phase import branch_fraction
from sma_core.rig import Rig
from sma_core.simulate import PH_PER_WIRE, Stepper, kernel


def _state_after(model, commands):
    """Stepper state after holding each (u, seconds) in turn: wires inside their bands."""
    s = Stepper(model)
    for u, seconds in commands:
        s.advance(seconds, u=u)
    return s


def _rhs(k, x, ph, i_a, i_b, p):
    dx = np.zeros_like(x)
    k.rhs(x, ph, i_a, i_b, p, False, 0.0, 0.0, dx)
    return dx


def _phase(x, ph, p):
    """Each wire's xi and dxi/dT on its branch (wire b's memory starts at PH_PER_WIRE)."""
    b = PH_PER_WIRE
    xa, da = branch_fraction(x[2], ph[0], ph[1], ph[2], p[0], p[1], p[2], p[3])
    xb, db = branch_fraction(x[3], ph[b], ph[b + 1], ph[b + 2], p[0], p[1], p[2], p[3])
    return xa, da, xb, db


HISTORIES = [
    [(4.0, 0.6)],                          # a heating into its band, b cooling
    [(4.0, 0.8), (-4.0, 0.3)],             # a cooling after a reversal, b heating
    [(-3.0, 0.7), (1.0, 0.2)],             # minor loops on both wires
]


@pytest.mark.parametrize("history", HISTORIES)
@pytest.mark.parametrize("k_load", [0.0, 0.02])
def test_third_derivative_of_theta_matches_the_kernel(history, k_load):
    model = Model(Rig(k_load=k_load))
    terms = OutputDynamics(model)
    k = kernel(model)
    p = model.values
    s = _state_after(model, history)
    x, ph = s.x.copy(), s.ph.copy()
    xa, da, xb, db = _phase(x, ph, p)
    assert da < 0 or db < 0, "the state must be inside a transformation band"
    rig = model.rig
    for u in (-4.0, -1.5, 0.0, 0.7, 4.0):
        i_a, i_b = rig.current(u)
        dx = _rhs(k, x, ph, i_a, i_b, p)
        eps = 1e-6
        jerk = (_rhs(k, x + eps * dx, ph, i_a, i_b, p)[1]
                - _rhs(k, x - eps * dx, ph, i_a, i_b, p)[1]) / (2 * eps)
        f, g, h = terms.position(x[0], x[1], dx[1], x[2], x[3], xa, xb, da, db)
        assert f + g * u + h * u * u == pytest.approx(jerk, rel=1e-5, abs=1e-6 * abs(f) + 1e-9)


def _equilibrium_angle(terms, xa, xb):
    """theta solving the quasi-static balance (33): r (T_a - T_b) = mgl sin th + k th."""
    def balance(th):
        return terms.wire_torque(th, xa, xb) - terms.mgl * math.sin(th) - terms.k_load * th
    return brentq(balance, -1.5, 1.5, xtol=1e-15)


@pytest.mark.parametrize("history", HISTORIES)
def test_torque_rate_is_the_derivative_of_the_quasi_static_load_torque(history):
    model = Model(Rig(k_load=0.02))
    terms = OutputDynamics(model)
    k = kernel(model)
    p = model.values
    s = _state_after(model, history)
    x, ph = s.x.copy(), s.ph.copy()
    xa, da, xb, db = _phase(x, ph, p)
    x[0] = _equilibrium_angle(terms, xa, xb)
    x[1] = 0.0
    rig = model.rig
    for u in (-4.0, -0.5, 0.0, 2.0, 4.0):
        i_a, i_b = rig.current(u)
        dx = _rhs(k, x, ph, i_a, i_b, p)
        dxa, dxb = da * dx[2], db * dx[3]           # dxi/dt = dxi/dT dT/dt
        eps = 1e-4
        th_p = _equilibrium_angle(terms, xa + eps * dxa, xb + eps * dxb)
        th_m = _equilibrium_angle(terms, xa - eps * dxa, xb - eps * dxb)
        numeric = terms.k_load * (th_p - th_m) / (2 * eps)
        f, g, h = terms.torque(x[0], x[2], x[3], xa, xb, da, db)
        assert f + g * u + h * u * u == pytest.approx(numeric, rel=1e-6, abs=1e-12)


def test_input_gains_have_the_physical_signs_and_the_vertex_is_outside_the_range():
    """Heating wire a turns theta positive: g > 0; |g/(2h)| >= u_max so g u + h u^2 is monotone."""
    model = Model(Rig(k_load=0.02))
    terms = OutputDynamics(model)
    p = model.values
    for history in HISTORIES:
        s = _state_after(model, history)
        x, ph = s.x, s.ph
        xa, da, xb, db = _phase(x, ph, p)
        for f, g, h in (terms.position(x[0], x[1], 0.0, x[2], x[3], xa, xb, da, db),
                        terms.torque(x[0], x[2], x[3], xa, xb, da, db)):
            assert g > 0
            assert abs(g) >= 2 * abs(h) * model["u_max"] * (1 - 1e-12)


def test_terms_come_from_the_model_parameters():
    base = OutputDynamics(Model())
    other = OutputDynamics(Model(parameters={"c": 0.02, "R": 40.0, "E_a": 60e9}))
    assert other.damping == 0.02 and other.R == 40.0
    assert other.K0 == pytest.approx(base.K0 * 60 / 75)
    args = (0.1, 0.5, 2.0, 70.0, 30.0, 0.8, 0.95, -0.01, -0.001)
    assert base.position(*args) != other.position(*args)


def test_not_a_model_is_refused():
    with pytest.raises(TypeError, match="Model"):
        OutputDynamics({"c": 1.0})
