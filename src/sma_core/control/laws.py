"""The four control laws: the virtual input U each one asks for (paper section 6).

With the tracking error ``e = y - y_d`` and its derivatives, and ``f`` the drift
term of the output's input-affine-quadratic form (``th''' = f' + g' u + h' u^2``
or ``dT_l/dt = f'' + g'' u + h'' u^2``, see ``output_dynamics``)::

    FL position    U = -f' + th_d''' - K1 e'' - K2 e' - K3 e                   (22)
                   -> e''' + K1 e'' + K2 e' + K3 e = 0
    SMC position   s = e'' + 2 lambda e' + lambda^2 e
                   U = -f' + th_d''' - 2 lambda e'' - lambda^2 e' - K_SM sat(s / (lambda^2 phi))
                   -> s' = -K_SM sat(.): s reaches the layer, then e'' + 2 lambda e' + lambda^2 e -> 0
    FL torque      U = -f'' + T_ld' - K1 e                                     (34)
                   -> e' + K1 e = 0
    SMC torque     s = e,  U = -f'' + T_ld' - K_SM sat(s / phi)

Equation numbers are the paper's where the spec gives them (U of eqs. 22 and
34); the SMC laws are written as shared/spec/model.md states them. ``phi`` of
the position SMC is read as an angle: the layer is ``|s| < lambda^2 phi``
(``s / lambda^2`` is the angle error that s stands for in steady sliding).

``sat(x) = min(max(x, -1), 1)``. The drive command then solves ``g u + h u^2 = U``
(:func:`sma_core.control.input_solve.solve_input`, eqs. 23-25).
"""

from __future__ import annotations


def sat(x: float) -> float:
    """Saturation: x clipped to [-1, 1]."""
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


def fl_position(f: float, ref3: float, e: float, e1: float, e2: float,
                K1: float, K2: float, K3: float) -> float:
    """U of feedback linearisation, position (eq. 22), rad/s^3."""
    return -f + ref3 - K1 * e2 - K2 * e1 - K3 * e


def smc_position(f: float, ref3: float, e: float, e1: float, e2: float,
                 lam: float, k_sm: float, phi: float) -> tuple[float, float]:
    """(U, s) of sliding mode, position; s in rad/s^2, phi in rad."""
    s = e2 + 2.0 * lam * e1 + lam * lam * e
    U = -f + ref3 - 2.0 * lam * e2 - lam * lam * e1 - k_sm * sat(s / (lam * lam * phi))
    return U, s


def fl_torque(f: float, ref1: float, e: float, K1: float) -> float:
    """U of feedback linearisation, torque (eq. 34), N m/s."""
    return -f + ref1 - K1 * e


def smc_torque(f: float, ref1: float, e: float, k_sm: float, phi: float) -> tuple[float, float]:
    """(U, s) of sliding mode, torque; s = e in N m."""
    return -f + ref1 - k_sm * sat(e / phi), e


__all__ = ["fl_position", "fl_torque", "sat", "smc_position", "smc_torque"]
