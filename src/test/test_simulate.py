"""The simulation kernel: a hand-computed steady state, effects, the one-step API, bad input."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from sma_core.drive import InvalidCommand
from sma_core.effects import EFFECTS, resolve_effect
from sma_core.model import Model
from sma_core.phase import BAND_SLOPE
from sma_core.simulate import Stepper, simulate, steady_temperature, uniform_time


def sig(x):
    return 1.0 / (1.0 + math.exp(x))


def test_hand_computed_steady_state():
    """u = 2 held for 60 s from 30 degC: eq. 5 and eq. 1 at rest, computed by hand here."""
    t = uniform_time(60.0, 100.0)
    traj = simulate(Model(), t, np.full(t.size, 2.0), T0=(30.0, 30.0))
    i_a, i_b = 0.4 + 0.2, 0.4 - 0.2
    hA = 7.0 * math.pi * 0.2e-3              # h * pi d, W/(m degC)
    T_a = (i_a ** 2 * 30.0 + hA * 24.0 + 0.2 * 15.0) / (hA + 0.2)
    T_b = (i_b ** 2 * 30.0 + hA * 24.0 + 0.2 * 15.0) / (hA + 0.2)
    assert traj["T_a"][-1] == pytest.approx(T_a, abs=1e-6)
    assert traj["T_b"][-1] == pytest.approx(T_b, abs=1e-6)
    # Wire a heats from cold: heating branch with xi_M = 1.
    ka, am = 6.2 / (143.0 - 62.23), (62.23 + 143.0) / 2
    km, mm = 6.2 / (107.49 - 29.86), (107.49 + 29.86) / 2
    xi_a = sig(ka * (T_a - am))
    # Wire b cools from 30 degC: reversal at 30 degC, xi_A set for continuity.
    xi_r, sm_r = sig(ka * (30.0 - am)), sig(km * (30.0 - mm))
    xi_A = (xi_r - sm_r) / (1 - sm_r)
    xi_b = (1 - xi_A) * sig(km * (T_b - mm)) + xi_A
    assert traj["xi_a"][-1] == pytest.approx(xi_a, abs=1e-9)
    assert traj["xi_b"][-1] == pytest.approx(xi_b, abs=1e-9)
    # Eq. 1 at rest: r (T_a - T_b) = m g l sin(theta), tensions of eqs. 2-3.
    K0 = 75e9 * math.pi * (0.2e-3) ** 2 / 4 / 0.15
    r, e0 = 4.5e-3, 0.02 * 0.15
    mgl = 0.045 * 9.81 * 0.045

    def balance(th):
        Fa = K0 * (1 - xi_a) * (e0 - r * th)
        Fb = K0 * (1 - xi_b) * (e0 + r * th)
        return r * (Fa - Fb) - mgl * math.sin(th)

    theta = brentq(balance, -1.0, 1.0)
    assert traj["theta"][-1] == pytest.approx(theta, abs=1e-7)
    assert traj["tension_a"][-1] == pytest.approx(K0 * (1 - xi_a) * (e0 - r * theta), rel=1e-6)


def test_steady_temperature_formula():
    m = Model()
    assert steady_temperature(m, 0.4) == pytest.approx((0.16 * 30 + 7 * math.pi * 2e-4 * 24 + 3.0)
                                                       / (7 * math.pi * 2e-4 + 0.2))


def test_a_tablet_starts_in_steady_state_with_its_wire():
    """tablet_dynamics starts at rest, C (T - T_tab) = G (T_tab - T_tablet): a wire started at
    the steady temperature of eq. 5 with the tablet in series (C G / (C + G) to the cold plate)
    stays there. A tablet started at the cold plate pulls it down (the kernel before
    2026-12-25)."""
    m = Model(effects=["tablet_dynamics"])
    C, G = m["C"], m["tablet_dynamics.conductance"]
    C_series = C * G / (C + G)  # W/(m degC)
    hA = m["h"] * math.pi * m["wire_diameter"]
    i = 0.4  # A
    T_ss = (i ** 2 * m["R"] + hA * m["T_amb"] + C_series * m["T_tablet"]) / (hA + C_series)
    t = uniform_time(5.0, 500.0)
    tr = simulate(m, t, currents=(np.full(t.size, i), np.full(t.size, i)), T0=(T_ss, T_ss))
    assert np.max(np.abs(tr["T_a"] - T_ss)) < 1e-6


def test_a_band_moved_by_stress_does_not_turn_the_branch():
    """Eq. 4 turns the branch with dT/dt; Clausius-Clapeyron moves the band, not the branch.

    Wire a is held at a constant temperature inside its band while wire b is heated and
    cooled through its own (temperatures forced): a's stress rises and falls, its phase
    temperature T - shift sigma with it, and its fraction must stay on the heating curve read
    at that phase temperature. A branch turned by the phase temperature leaves that curve
    (by 0.28 in fraction here, the kernel before 2026-12-25).
    """
    shift = 0.02  # degC/MPa
    m = Model(effects=["stress_dependent_transformation"]).with_parameters(
        {"stress_dependent_transformation.shift": shift})
    t = uniform_time(20.0, 500.0)
    T_a = np.full(t.size, 0.5 * (m["A_s"] + m["A_f"]))
    T_b = 40.0 + 90.0 * (0.5 - 0.5 * np.cos(2 * np.pi * t / 10.0))
    tr = simulate(m, t, np.zeros(t.size), temperatures=(T_a, T_b))
    stress = tr["tension_a"] / (math.pi * m["wire_diameter"] ** 2 / 4) * 1e-6  # MPa
    assert np.ptp(stress) > 400.0
    T_phase = T_a - shift * stress
    heating = 1.0 / (1.0 + np.exp(BAND_SLOPE / (m["A_f"] - m["A_s"])
                                  * (T_phase - 0.5 * (m["A_s"] + m["A_f"]))))
    settled = t > 0.5
    assert np.max(np.abs(tr["xi_a"] - heating)[settled]) < 1e-3


def test_phase_continuous_in_closed_simulation():
    t = uniform_time(40.0, 500.0)
    u = 4 * np.sin(2 * np.pi * 0.3 * t) * np.exp(-t / 20) + 1.5 * np.sin(2 * np.pi * 1.7 * t)
    traj = simulate(Model(), t, u, T0=(60.0, 60.0))
    for w in "ab":
        T, xi = traj[f"T_{w}"], traj[f"xi_{w}"]
        reversals = np.count_nonzero(np.diff(np.sign(np.diff(T))) != 0)
        assert reversals > 20
        step_bound = 6.2 / (4 * (107.49 - 29.86)) * np.abs(np.diff(T))
        assert np.max(np.abs(np.diff(xi)) - step_bound) < 1e-10


def test_stepper_equals_whole_record():
    t = uniform_time(5.0, 500.0)
    u = 3 * np.sin(2 * np.pi * 0.5 * t)
    model = Model(effects=["latent_heat", "tablet_dynamics"])
    whole = simulate(model, t, u)
    stepper = Stepper(model)
    rows = [stepper.observe()]
    for k in range(t.size - 1):
        stepper.advance(t[k + 1] - t[k], u=u[k])
        rows.append(stepper.observe())
    for ch in ("theta", "T_a", "T_b", "xi_a", "T_a_meas"):
        np.testing.assert_allclose([r[ch] for r in rows], whole[ch], rtol=1e-10, atol=1e-12)


def test_internal_step_converges():
    t = uniform_time(10.0, 50.0)
    u = 4 * np.sign(np.sin(2 * np.pi * 0.4 * t))
    fine = simulate(Model(), t, u, dt_max=1e-4)["theta"]
    coarse = simulate(Model(), t, u, dt_max=1e-3)["theta"]
    assert np.max(np.abs(fine - coarse)) < 1e-5


@pytest.mark.parametrize("name, values, channel", [
    ("latent_heat", {}, "T_a_meas"),
    ("stress_dependent_transformation", {"shift": 0.01}, "theta_meas"),
    ("martensite_stiffness", {}, "theta_meas"),
    ("phase_dependent_resistance", {}, "T_a_meas"),
    ("tablet_dynamics", {}, "T_a_meas"),
    ("convection_temperature_dependence", {}, "T_a_meas"),
    ("coulomb_friction", {}, "theta_meas"),
    ("temperature_sensor_lag", {}, "T_a_meas"),
    ("sensor_offset", {"theta_offset": 0.01}, "theta_meas"),
    ("thermal_expansion", {}, "theta_meas"),
    ("tension_saturation", {"plateau_stress": 300e6}, "theta_meas"),
])
def test_each_effect_changes_what_it_claims(name, values, channel):
    t = uniform_time(20.0, 100.0)
    u = 4 * np.sin(2 * np.pi * 0.2 * t)
    base = simulate(Model(), t, u)
    model = Model(effects=[EFFECTS[name](**values)])
    with_effect = simulate(model, t, u)
    assert np.max(np.abs(with_effect[channel] - base[channel])) > 1e-3
    assert np.all(np.isfinite(with_effect.data))


def test_effects_at_null_values_reproduce_the_baseline():
    t = uniform_time(10.0, 100.0)
    u = 4 * np.sin(2 * np.pi * 0.3 * t)
    base = simulate(Model(), t, u)
    nulls = {}
    names = []
    for cls in EFFECTS.values():
        if cls.parameters and all(p.null is not None for p in cls.parameters):
            names.append(cls.name)
            nulls.update({f"{cls.name}.{p.name}": p.null for p in cls.parameters})
    model = Model(effects=names, parameters=nulls)
    np.testing.assert_allclose(simulate(model, t, u).data, base.data, rtol=1e-12, atol=1e-12)


def test_wire_slack_keeps_tension_non_negative():
    # Released from theta = -1 rad, past the pre-stretch e0 / r = 0.67 rad of wire b.
    t = uniform_time(2.0, 500.0)
    u = np.zeros(t.size)
    slack = simulate(Model(effects=["wire_slack"]), t, u, theta0=-1.0, xi0=(0.5, 0.5))
    assert slack["tension_b"].min() == 0.0
    assert simulate(Model(), t, u, theta0=-1.0, xi0=(0.5, 0.5))["tension_b"].min() < -1.0


def test_temperature_forcing_drives_phase_and_mechanics():
    t = uniform_time(10.0, 100.0)
    u = 3 * np.sin(2 * np.pi * 0.3 * t)
    free = simulate(Model(), t, u)
    forced = simulate(Model(), t, u, temperatures=(free["T_a"], free["T_b"]))
    np.testing.assert_allclose(forced["T_a"], free["T_a"], atol=1e-9)
    assert np.max(np.abs(forced["theta"] - free["theta"])) < 2e-3


def test_user_effect_runs_in_the_kernel(shaft_spring_spec):
    t = uniform_time(20.0, 100.0)
    u = np.full(t.size, 3.0)
    base = simulate(Model(), t, u)["theta"][-1]
    sprung = simulate(Model(effects=[resolve_effect(shaft_spring_spec)]), t, u)["theta"][-1]
    assert 0 < sprung < base


def test_bad_inputs():
    m = Model()
    t = uniform_time(1.0, 100.0)
    u = np.zeros(t.size)
    u[17] = np.nan
    with pytest.raises(InvalidCommand, match=r"u\[17\]"):
        simulate(m, t, u)
    with pytest.raises(ValueError, match="strictly increasing"):
        simulate(m, t[::-1], np.zeros(t.size))
    with pytest.raises(ValueError, match="exactly one"):
        simulate(m, t)
    with pytest.raises(ValueError, match="shape"):
        simulate(m, t, np.zeros(3))
    s = Stepper(m)
    with pytest.raises(InvalidCommand):
        s.advance(0.002, u=float("nan"))
    with pytest.raises(ValueError, match="duration"):
        s.advance(-1.0, u=0.0)


REFERENCE_TOLERANCE = {  # per channel: within the integration tolerance of RK4 at 1 ms
    "theta": 1e-6, "omega": 1e-5, "T_a": 1e-6, "T_b": 1e-6, "xi_a": 1e-7, "xi_b": 1e-7,
    "tension_a": 1e-5, "tension_b": 1e-5, "i_a": 0.0, "i_b": 0.0, "theta_meas": 1e-6,
    "torque_meas": 1e-8, "T_a_meas": 1e-6, "T_b_meas": 1e-6}


def test_kernel_matches_the_reference():
    """The kernel's output equals the one of main before the kernel was made faster (7371a82),
    stored by test/bench/make_kernel_reference.py, within the integration tolerance."""
    import importlib.util
    from pathlib import Path

    from sma_core.simulate import CHANNELS
    here = Path(__file__).resolve()
    spec = importlib.util.spec_from_file_location(
        "make_kernel_reference", here.parents[2] / "test" / "bench" / "make_kernel_reference.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    ref = np.load(here.parent / "data" / "kernel_reference.npz")
    t, _, out = gen.cases()
    np.testing.assert_array_equal(t[::gen.KEEP], ref["t"])
    for case, data in out.items():
        for j, ch in enumerate(CHANNELS):
            np.testing.assert_allclose(data[::gen.KEEP, j], ref[case][:, j], rtol=1e-9,
                                       atol=REFERENCE_TOLERANCE[ch], err_msg=f"{case} {ch}")


def test_reordering_the_parameter_vector_does_not_rewire_the_physics(monkeypatch):
    """The kernel reads each parameter at the index the model gives its name: with the rig
    constants (and so the whole vector after the paper's seven) in another order, the same
    model simulates to the same numbers. With a fixed layout (R read as p[17]) the reordered
    vector would feed another constant's value into eq. 5 and this would fail."""
    import sma_core.model as model_module
    from sma_core.simulate import BASELINE_PARAMETERS, _generate_source
    t = uniform_time(5.0, 500.0)
    u = 3 * np.sin(2 * np.pi * 0.5 * t)
    effects = ["latent_heat", "tablet_dynamics", "stress_dependent_transformation"]
    values = {"R": 31.0, "h": 9.0, "k_load": 0.01, "stress_dependent_transformation.shift": 0.01}
    normal = Model(effects=effects, parameters=values)
    expected = simulate(normal, t, u).data
    reordered = tuple(reversed(model_module.RIG_CONSTANTS))
    monkeypatch.setattr(model_module, "RIG_CONSTANTS", reordered)
    monkeypatch.setattr(model_module, "RIG_KEYS", tuple(c.name for c in reordered))
    moved = Model(effects=effects, parameters=values)
    assert moved.names != normal.names and moved.index("R") != normal.index("R")
    assert moved.parameters() == normal.parameters()
    src, _ = _generate_source(moved)
    for name in BASELINE_PARAMETERS:
        assert f"{name}={moved.index(name)}" in src.splitlines()[1]
    np.testing.assert_array_equal(simulate(moved, t, u).data, expected)
