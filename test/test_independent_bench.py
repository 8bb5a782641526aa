"""The independent bench itself (test/independent_bench): its own code, physics that holds,
and files the suite reads as a lab's.

These tests check the bench against physics it must obey (steady heat balance, the
phase law's continuity at reversals, two integrators agreeing), not against sma_core:
the bench is what the suite's diagnosis is tested on (src/test/test_identify_truth.py).
"""

import math
import pathlib
import re

from independent_bench import fit_percent
from independent_bench import make_record
from independent_bench import material
from independent_bench import NOMINAL
from independent_bench.integrate import run
from independent_bench.integrate import settle
from independent_bench.plant import Branch
from independent_bench.plant import effect_parameters
from independent_bench.plant import EFFECTS
from independent_bench.plant import Plant
import numpy as np
import pytest

PACKAGE = pathlib.Path(__file__).resolve().parent / 'independent_bench'


def plant(effects=(), seed=1, **changes):
    k = dict(NOMINAL, **material(seed))
    k.update(changes)
    return Plant(k, {n: effect_parameters(n) for n in effects})


def test_the_bench_imports_nothing_of_sma_core():
    offenders = []
    for path in PACKAGE.glob('*.py'):
        for i, line in enumerate(path.read_text().splitlines(), 1):
            if re.match(r'\s*(import|from)\s+sma_core', line) or 'importlib' in line:
                offenders.append(f'{path.name}:{i}: {line.strip()}')
    assert offenders == []


def test_steady_heat_balance_at_constant_current():
    """m_w c_p dT/dt = 0: i^2 R = h a (T - T_amb) + C (T - T_tablet) at the end of a long hold."""
    p = plant()
    y, _ = settle(p, 30.0, 24.0, u=2.0)
    i = NOMINAL['i_bias'] + NOMINAL['i_gain'] * 2.0
    k = p.k
    T = (i * i * k['R'] + k['h'] * p.a_s * k['T_amb'] + k['C'] * k['T_tablet']) / (k['h'] * p.a_s + k['C'])
    assert y[2] == pytest.approx(T, abs=1e-5)


def test_two_integrators_agree_and_the_phase_memory_is_continuous():
    """LSODA and DOP853 on the same 8 s of steps with reversals inside the band agree to 1e-6;
    xi never jumps by more than the branch slope allows between two samples."""
    p = plant(['latent_heat', 'stress_dependent_transformation'])
    t = np.arange(4001) / 500.0
    u = np.where((t % 2.0) < 1.2, 4.0, -4.0) * np.where(t < 4.0, 1.0, -1.0)
    y0, br = settle(p, 3.0, 24.0)
    from independent_bench.drive import OpenLoop
    a = run(p, t, OpenLoop(u), y0, br, method='LSODA')
    b = run(p, t, OpenLoop(u), y0, br, method='DOP853')
    assert a.reversals >= 6 and a.reversals == b.reversals
    assert np.max(np.abs(a.y[:, 0] - b.y[:, 0])) < 1e-6
    assert np.max(np.abs(a.y[:, 2:4] - b.y[:, 2:4])) < 1e-5
    assert a.xi.min() < 0.95                                    # the band was entered
    dT = np.abs(np.diff(a.y[:, 2:4], axis=0))
    bound = BAND = 6.2 / 4.0 / min(p.k['A_f'] - p.k['A_s'], p.k['M_s'] - p.k['M_f'])
    # stress moves the band too: allow the Clausius-Clapeyron shift of the stress change
    dS = np.abs(np.diff(a.force, axis=0)) / p.area * p.shift_A
    assert np.all(np.abs(np.diff(a.xi, axis=0)) <= bound * (dT + dS) + 1e-9), BAND
    assert np.all((a.xi >= 0.0) & (a.xi <= 1.0))


def test_reversal_sets_the_branch_so_that_xi_is_continuous():
    p = plant()
    br = Branch(True, 1.0, 0.0)
    y = p.initial_state(95.0)
    xi_h, _ = p.fraction(0, 0.0, 95.0, br)
    cool = p.reverse(y, 0, br)
    xi_c, _ = p.fraction(0, 0.0, 95.0, cool)
    assert not cool.heating and xi_c == pytest.approx(xi_h, abs=1e-12)
    back = p.reverse(y, 0, cool)
    assert back.heating and p.fraction(0, 0.0, 95.0, back)[0] == pytest.approx(xi_h, abs=1e-12)


def test_latent_heat_slows_heating_inside_the_band():
    t = np.arange(1501) / 500.0
    from independent_bench.drive import OpenLoop
    out = {}
    for eff in ((), ('latent_heat',)):
        p = plant(eff)
        y0, br = settle(p, 3.0, 24.0)
        out[eff] = run(p, t, OpenLoop(np.full(t.size, 4.0)), y0, br)
    clean, lh = out[()], out[('latent_heat',)]
    inside = clean.xi[:, 0] < 0.95
    assert inside.any()
    assert np.all(lh.y[inside, 2] < clean.y[inside, 2])


@pytest.fixture(scope='module')
def short_record(tmp_path_factory):
    return make_record(tmp_path_factory.mktemp('bench'), effects=['coulomb_friction'], seed=5,
                       duration=12.0, currents='sensed', rig_error=1.0, tolerances=True)


def test_the_files_are_the_specs_csv_and_rig_yaml(short_record):
    import yaml
    head = short_record.csv.read_text().splitlines()[0].split(',')
    assert head == ['t', 'u', 'i_a', 'i_b', 'theta', 'T_a', 'T_b']
    rig = yaml.safe_load(short_record.rig.read_text())
    assert {k: rig[k] for k in NOMINAL} == NOMINAL
    assert set(rig['tolerances']) <= set(NOMINAL)
    data = np.loadtxt(short_record.csv, delimiter=',', skiprows=1)
    assert np.all(np.diff(data[:, 0]) > 0) and np.all(np.abs(data[:, 1]) <= 4.0)


def test_true_constants_are_off_the_rig_file_and_the_noise_floor_is_the_true_models_fit(short_record):
    truth = short_record.truth
    for key, err in truth['rig_error'].items():
        assert 0.0 < abs(err) <= {'R': 0.03, 'h': 0.2, 'wire_length': 0.01, 'prestrain': 0.1}[key] + 1e-12
    cut = int(np.searchsorted(short_record.trajectory.t, short_record.held_out_start))
    for c, floor in short_record.noise_floor.items():
        y = short_record.channels[c][cut:]
        assert floor == pytest.approx(fit_percent(y, short_record.exact[c][cut:]))
        assert floor < 100.0
    assert short_record.noise_floor['theta'] > 90.0
    # sensed currents carry the current sense's noise, commanded ones would not
    assert np.std(np.diff(short_record.channels['i_a'])) > 1e-4


def test_closed_loop_follows_its_reference(tmp_path):
    rec = make_record(tmp_path, seed=3, duration=15.0, closed_loop=True)
    th = rec.trajectory.y[:, 0]
    assert np.std(th) > 0.05
    assert len(np.unique(rec.channels['u'])) > 100          # a command every 10 ms, not holds


def test_every_effect_has_a_realistic_size_and_changes_the_record():
    assert set(EFFECTS) >= {'latent_heat', 'stress_dependent_transformation', 'coulomb_friction',
                            'temperature_sensor_lag', 'martensite_stiffness',
                            'phase_dependent_resistance', 'convection_temperature_dependence',
                            'tablet_dynamics', 'wire_slack', 'sensor_offset', 'thermal_expansion',
                            'tension_saturation'}
    for name in EFFECTS:
        half, full = effect_parameters(name, 0.5), effect_parameters(name, 1.0)
        assert set(half) == set(full)
        if full:
            assert half != full, name
    with pytest.raises(ValueError, match='no parameter'):
        effect_parameters('latent_heat', delta_h=1.0)
    assert math.isclose(effect_parameters('latent_heat', 2.0)['delta_H'], 44e3)
