"""The quadratic input solve (eqs. 21-25): roots, continuity, the affine limit, no root."""

import math
from decimal import Decimal, getcontext

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from sma_core.control.input_solve import solve_input

getcontext().prec = 80
U_MAX = 4.0
mag = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False,
                allow_subnormal=False)
u_prev = st.floats(min_value=-U_MAX, max_value=U_MAX)


def q(u, g, h):
    return g * u + h * u * u


def real_roots_in_range(U, g, h):
    """Roots of h u^2 + g u - U in [-U_MAX, U_MAX], in 80-digit decimals (the larger root by the
    textbook formula, the smaller from the product of the roots -U/h, so neither cancels)."""
    U, g, h = Decimal(U), Decimal(g), Decimal(h)
    if h == 0:
        return [float(U / g)] if g != 0 and abs(U / g) <= Decimal(U_MAX) else []
    d = g * g + 4 * h * U
    if d < 0:
        return []
    r = d.sqrt()
    big = (-g - r) / (2 * h) if g >= 0 else (-g + r) / (2 * h)
    roots = [big, -U / (h * big) if big != 0 else Decimal(0)]
    return [float(x) for x in roots if abs(x) <= Decimal(U_MAX) * (1 - Decimal("1e-9"))]


@settings(max_examples=800, deadline=None)
@given(U=mag, g=mag, h=mag, last=u_prev)
def test_returned_u_solves_the_equation_whenever_a_root_is_in_range(U, g, h, last):
    roots = real_roots_in_range(U, g, h)
    sol = solve_input(U, g, h, last, U_MAX)
    assert -U_MAX <= sol.u <= U_MAX
    if roots:
        scale = max(abs(U), abs(g) * U_MAX, abs(h) * U_MAX ** 2, 1e-300)
        assert abs(q(sol.u, g, h) - U) <= 1e-9 * scale
        assert sol.exact and not sol.saturated
        # it is the root of smallest magnitude, the one continuous with the affine limit
        assert abs(sol.u) == pytest.approx(min(abs(x) for x in roots), rel=1e-9, abs=1e-300)


@settings(max_examples=800, deadline=None)
@given(U=mag, g=mag, h=mag, last=u_prev,
       rel=st.floats(min_value=-1e-9, max_value=1e-9))
def test_command_is_continuous_in_U(U, g, h, last, rel):
    assume(g != 0.0 or h != 0.0)
    dU = rel * max(abs(U), abs(g) * U_MAX, abs(h) * U_MAX ** 2)
    a = solve_input(U, g, h, last, U_MAX).u
    b = solve_input(U + dU, g, h, last, U_MAX).u
    # a square-root branch point moves u by at most ~sqrt(dU/|h|) <= 1e-4 * U_MAX here
    assert abs(a - b) <= 1e-3


@pytest.mark.parametrize("k", [4, 6, 10, 30, 100, 300])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_affine_limit_as_h_goes_to_zero_without_dividing_by_zero(k, sign):
    g, U = 2.5, 3.0
    h = sign * 10.0 ** (-k)
    sol = solve_input(U, g, h, 0.0, U_MAX)
    assert math.isfinite(sol.u)
    # first-order correction: u = U/g - h U^2/g^3 + O(h^2)
    assert sol.u == pytest.approx(U / g - h * U * U / g ** 3, rel=1e-6, abs=1e-12)
    exact = solve_input(U, g, 0.0, 0.0, U_MAX)
    assert exact.u == U / g and exact.exact


def test_affine_demand_beyond_range_clips():
    sol = solve_input(100.0, 2.0, 0.0, 0.0, U_MAX)
    assert sol.u == U_MAX and sol.saturated and not sol.exact
    sol = solve_input(-100.0, 2.0, 1e-300, 0.0, U_MAX)
    assert sol.u == -U_MAX and sol.saturated


@settings(max_examples=500, deadline=None)
@given(g=mag, h=mag.filter(lambda x: abs(x) > 1e-12), last=u_prev,
       excess=st.floats(min_value=1e-6, max_value=1e6))
def test_negative_discriminant_gives_the_clipped_vertex(g, h, last, excess):
    # choose U so that g^2 + 4 h U = -excess * (g^2 + 1): no real root
    U = -(g * g + excess * (g * g + 1.0)) / (4.0 * h)
    assume(math.isfinite(U) and g * g + 4.0 * h * U < 0.0)
    sol = solve_input(U, g, h, last, U_MAX)
    assert sol.saturated and not sol.exact
    vertex = -g / (2.0 * h)
    assert sol.u == pytest.approx(min(max(vertex, -U_MAX), U_MAX), rel=1e-12, abs=1e-12)
    # the vertex is where g u + h u^2 comes closest to U over the range
    for u in (-U_MAX, -1.0, 0.0, 1.0, U_MAX):
        assert abs(q(sol.u, g, h) - U) <= abs(q(u, g, h) - U) * (1 + 1e-9) + 1e-9


def test_zero_g_picks_the_root_nearest_the_last_command():
    # h u^2 = U with g = 0: roots +-1
    assert solve_input(2.0, 0.0, 2.0, u_last=0.7).u == pytest.approx(1.0)
    assert solve_input(2.0, 0.0, 2.0, u_last=-0.7).u == pytest.approx(-1.0)
    assert solve_input(-2.0, 0.0, -2.0, u_last=-3.0).u == pytest.approx(-1.0)
    # no effect of u at all: the last command is kept, and the demand is flagged
    sol = solve_input(1.0, 0.0, 0.0, u_last=1.5)
    assert sol.u == 1.5 and sol.saturated and not sol.exact


def test_huge_terms_do_not_overflow():
    sol = solve_input(1e300, 1e300, 1e300, 0.0, U_MAX)
    assert math.isfinite(sol.u)
    assert abs(q(sol.u, 1.0, 1.0) - 1.0) < 1e-12   # same roots as u^2 + u - 1


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("which", ["U", "g", "h", "u_last"])
def test_non_finite_arguments_are_refused_by_name(bad, which):
    args = {"U": 1.0, "g": 1.0, "h": 0.1, "u_last": 0.0}
    args[which] = bad
    with pytest.raises(ValueError, match=which):
        solve_input(**args)


def test_bad_range_is_refused():
    with pytest.raises(ValueError, match="u_max"):
        solve_input(1.0, 1.0, 0.0, 0.0, 0.0)
