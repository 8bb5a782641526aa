"""The discovery's term library, its sparse regression and the command profiles: fast checks.

No diagnosis here (those are in test_identify_discovery.py): the library's
effect must be the baseline at zero coefficients, every written effect must
load through the same path as a user's ``file.py:Class``, the sparse
regression must pick the term that made a residual (and not one a baseline
parameter can mimic), and a profile must round-trip and refuse bad files
with file, line and column.
"""

import dataclasses

import numpy as np
import pytest

from sma_core.effects import Effect, resolve_effect
from sma_core.experiments.profile import ProfileError, load_profile
from sma_core.identify.discovery import library_effect, sparse_supports
from sma_core.identify.terms import LIBRARY, TERMS, effect_source, terms_for
from sma_core.model import Model
from sma_core.simulate import simulate, uniform_time


def test_every_term_is_a_hook_expression_with_zero_inside_its_bounds():
    keys = [t.key for t in LIBRARY]
    assert len(set(keys)) == len(keys)
    for t in LIBRARY:
        assert t.lower <= 0.0 <= t.upper and t.lower < t.probe <= t.upper
        assert t.unit and t.form


def test_link_groups_select_their_terms():
    thermal = {t.key for t in terms_for(["heat", "temperature"])}
    down = {t.key for t in terms_for(["phase", "tension", "mechanics"])}
    assert "heat_dxi_dt" in thermal and "temperature_lag" in thermal
    assert "friction_tanh_02" in down and "phase_stress_shift" in down and "theta_offset" in down
    assert not thermal & down


def test_the_library_at_zero_is_the_baseline():
    t = uniform_time(4.0, 500.0)
    u = 3.0 * np.sign(np.sin(2 * np.pi * 0.5 * t))
    base = simulate(Model(), t, u)
    lib = simulate(Model(effects=[library_effect()]), t, u)
    for c in ("theta", "T_a", "T_b", "theta_meas", "T_a_meas"):
        assert np.array_equal(base[c], lib[c]), c


def test_a_written_effect_loads_as_a_user_effect_and_acts(tmp_path):
    terms = [TERMS["heat_dxi_dt"], TERMS["temperature_lag"]]
    src = effect_source("DiscoveredHeat", "discovered_heat", terms, [20e3, 0.2])
    path = tmp_path / "discovered.py"
    path.write_text(src)
    eff = resolve_effect(f"{path}:DiscoveredHeat")
    assert isinstance(eff, Effect) and eff.name == "discovered_heat"
    assert [p.name for p in eff.parameters] == ["heat_dxi_dt", "temperature_lag"]
    assert eff.parameter("heat_dxi_dt").unit == "J/kg" and eff.has_state
    assert "latent heat" in src
    t = uniform_time(6.0, 500.0)
    u = np.where(t < 3.0, 4.0, -4.0)
    on = simulate(Model(effects=[eff]), t, u)
    off = simulate(Model(effects=[eff]).with_parameters(
        {"discovered_heat.heat_dxi_dt": 0.0, "discovered_heat.temperature_lag": 0.0}), t, u)
    base = simulate(Model(), t, u)
    assert np.allclose(off["T_a_meas"], base["T_a_meas"])
    assert np.max(np.abs(on["T_a_meas"] - base["T_a_meas"])) > 0.5


def test_a_friction_term_is_written_as_the_stribeck_curve_with_its_shape_fitted(tmp_path):
    """The exact form of a friction term holds its shape parameters after its coefficient,
    named <key>_<name>; at its library velocity and no stiction it is the linearised term."""
    from sma_core.effects import CoulombFriction
    t_ = TERMS["friction_tanh_02"]
    shapes = {"friction_tanh_02_s": 1e-3, "friction_tanh_02_v_s": 0.05,
              "friction_tanh_02_v_c": 0.01}
    src = effect_source("Friction", "friction", [t_], [3e-3], exact=True, shapes=shapes)
    path = tmp_path / "friction.py"
    path.write_text(src)
    eff = resolve_effect(f"{path}:Friction")
    assert [p.name for p in eff.parameters] == ["friction_tanh_02", *shapes]
    assert [p.default for p in eff.parameters] == [3e-3, *shapes.values()]
    fn, ref = type(eff).shaft_torque, CoulombFriction.shaft_torque
    p = np.array([3e-3, *shapes.values()])
    lib = np.array([3e-3, 0.0, 0.1, 0.02])
    for omega in (-0.3, -0.02, -1e-3, 0.0, 4e-3, 0.05, 2.0):
        # the catalogue's Stribeck law with the same four values
        assert fn(0.0, 0.0, omega, p) == pytest.approx(ref(0.0, 0.0, omega, p), abs=1e-15)
        assert fn(0.0, 0.0, omega, lib) == pytest.approx(-3e-3 * np.tanh(omega / 0.02), abs=1e-15)
    with pytest.raises(ValueError, match="shape parameters belong to an exact form"):
        dataclasses.replace(t_, exact_expr=None)
    with pytest.raises(ValueError, match=r"\['w'\]"):
        dataclasses.replace(t_, exact_expr="tau - a * math.tanh(omega / w)")


def test_sparse_regression_finds_the_term_that_made_the_residual():
    rng = np.random.default_rng(3)
    n = 3000
    terms = [TERMS[k] for k in ("heat_dxi_dt", "capacity_scale", "convection_linear",
                                "resistance_phase", "sink_offset")]
    F = rng.standard_normal((n, len(terms)))
    B = rng.standard_normal((n, 3))
    # term 0 made the residual, plus what a baseline parameter would absorb, plus noise
    r0 = -(F[:, 0] * 2.0 + B @ np.array([1.0, -0.5, 0.2])) + 0.05 * rng.standard_normal(n)
    # term 4 only mimics a baseline parameter: its column lies in span(B)
    F[:, 4] = B[:, 1]
    supports, rows = sparse_supports(r0, F, B, terms, n_eff=n / 5.0)
    best = supports[0]
    assert [t.key for t in best.terms] == ["heat_dxi_dt"]
    assert best.coefficients[0] == pytest.approx(2.0, rel=0.02)
    assert best.linear_bic < -100
    assert rows[4]["column_norm"] == 0.0 or rows[4]["alone_explained"] < 1e-6


def test_sparse_regression_of_noise_keeps_nothing_worth_it():
    rng = np.random.default_rng(4)
    n = 2000
    terms = [TERMS[k] for k in ("heat_dxi_dt", "capacity_scale", "convection_linear")]
    F = rng.standard_normal((n, 3))
    supports, _ = sparse_supports(rng.standard_normal(n), F, None, terms, n_eff=n / 20.0)
    assert all(s.linear_bic > -10 for s in supports)


def test_a_profile_round_trips_and_bad_ones_name_line_and_column(tmp_path):
    p = tmp_path / "p.csv"
    p.write_text("t,u\n0,1.5\n0.5,-2\n1.0,0\n")
    prof = load_profile(p, u_max=4.0)
    assert prof.at([0.0, 0.49, 0.5, 2.0]).tolist() == [1.5, 1.5, -2.0, 0.0]
    assert prof.duration == pytest.approx(1.5)
    cases = {"t,u\n0,1\n0,2\n": "line 3, column 1",
             "t,u\n0,1\n1,abc\n": "line 3, column 2",
             "t,u\n0,1\n1,9\n": "beyond the drive limit",
             "time,u\n0,1\n": "no column 't'"}
    for text, msg in cases.items():
        p.write_text(text)
        with pytest.raises(ProfileError, match=msg):
            load_profile(p, u_max=4.0)
