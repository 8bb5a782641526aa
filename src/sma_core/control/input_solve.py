"""The quadratic input solve of the paper's control laws (eqs. 21-25).

The controlled output's highest derivative is affine-quadratic in the drive
command ``u`` (eqs. 15-19 and 33-37)::

    y^(rho) = f + g u + h u^2

A law asks for a *virtual input* ``U`` (the value it wants ``g u + h u^2`` to
take, eqs. 22/34); the drive command is a root of

    h u^2 + g u - U = 0                                                   (23)

Which root, and what when there is none:

* The root of smallest magnitude, written without dividing by ``h``::

      u = 2 U / (g + sgn(g) sqrt(g^2 + 4 h U))                            (24)

  It is continuous in ``U``, tends to the affine solution ``U / g`` as
  ``h -> 0`` (no division by zero), and it is the root inside
  ``[-u_max, u_max]`` whenever any root is (``|u1| <= |u2|`` because
  ``u1 u2 = -U/h`` and ``(|g| + sqrt(D))^2 >= 4 |h U|``).
* When ``g = 0`` the two roots are ``+-sqrt(U/h)``: the one nearest the last
  command is taken, so the command does not jump when ``g`` changes sign.
* A negative discriminant ``D = g^2 + 4 h U < 0`` means no ``u`` gives ``U``:
  the command is the vertex ``u = -g / (2 h)`` (eq. 25), the ``u`` whose
  ``g u + h u^2`` comes closest to ``U``.
* The result is clipped to ``[-u_max, u_max]`` (the driver's range).

For the model's terms (``sma_core.control.output_derivatives``) the vertex lies
at ``|u| >= u_max`` (each wire current is monotone in ``u`` on the range, so
``g u + h u^2`` is monotone there): the root in range is unique, and a negative
discriminant means the demand is beyond what the wires can give, where the
command saturates.
"""

from __future__ import annotations

import math
from typing import NamedTuple


class InputSolution(NamedTuple):
    """The drive command for a virtual input, and how it was found."""

    u: float
    """command, clipped to [-u_max, u_max] (-)"""
    saturated: bool
    """True when the command was clipped or the discriminant was negative"""
    exact: bool
    """True when g u + h u^2 = U holds for the returned u (a root in range)"""


def solve_input(U: float, g: float, h: float, u_last: float = 0.0,
                u_max: float = 4.0) -> InputSolution:
    """Solve ``g u + h u^2 = U`` for the drive command ``u`` (eqs. 23-25), clipped to ``+-u_max``.

    Parameters
    ----------
    U : virtual input (units of the output's highest derivative).
    g, h : the affine and quadratic input gains of eqs. 17-18 / 35-36.
    u_last : the previous command, used only to choose between ``+-sqrt(U/h)`` when ``g = 0``.
    u_max : half-range of the driver (default 4).

    Raises ValueError when an argument is not finite or ``u_max <= 0``.
    """
    for name, value in (("U", U), ("g", g), ("h", h), ("u_last", u_last), ("u_max", u_max)):
        if not math.isfinite(value):
            raise ValueError(f"solve_input: {name}={value!r} is not a finite number")
    if u_max <= 0.0:
        raise ValueError(f"solve_input: u_max must be > 0, got {u_max}")
    scale = max(abs(g), abs(h), abs(U))
    if scale > 0.0:
        # the roots of h u^2 + g u - U are those of (h u^2 + g u - U) / scale:
        # with the largest coefficient 1, g^2 + 4 h U neither overflows nor underflows
        g, h, U = g / scale, h / scale, U / scale
    disc = g * g + 4.0 * h * U
    if disc < 0.0:
        # eq. 25: no root; the vertex -g/(2h) (h != 0 here since disc >= g^2 when h = 0).
        # Clip without forming -g/(2h) when it is beyond the range.
        if abs(g) >= 2.0 * abs(h) * u_max:
            u = -math.copysign(u_max, g) * math.copysign(1.0, h)
        else:
            u = -g / (2.0 * h)
        return InputSolution(u, True, False)
    if g == 0.0:
        if h == 0.0:
            # the input has no effect: keep the last command; U is reached only if it is 0
            u, exact = u_last, U == 0.0
            if not exact:
                return InputSolution(min(max(u, -u_max), u_max), True, False)
        else:
            # roots +-sqrt(U/h) (U/h >= 0 here): the one nearest the last command
            u, exact = math.copysign(math.sqrt(max(U / h, 0.0)), u_last), True
    else:
        u = 2.0 * U / (g + math.copysign(math.sqrt(disc), g))  # eq. 24
        exact = True
    if u > u_max:
        return InputSolution(u_max, True, False)
    if u < -u_max:
        return InputSolution(-u_max, True, False)
    return InputSolution(u, False, exact)


__all__ = ["InputSolution", "solve_input"]
