"""The live twin's core (issue 12 item 5): one sample at a time, the offline simulation.

The record comes from the independent bench (test/independent_bench: its own
plant, integrator and instruments, no sma_core code), as a lab's CSV and rig.
The twin, fed its samples one by one as a driver would publish them, must give
what ``sma_core.simulate`` gives for the whole record from the same initial
state. Measured: the difference is exactly 0 (same kernel, same steps, same
order of operations), for the baseline and for models with effects, so the
stated tolerance is 1e-12 (rad, degC), a bound any floating-point reordering
of the kernel would still meet and a changed hold, step or initial state
(errors of 1e-6 and more) would not. The running fit % must be the
data-format.md formula over the window, computed afresh with numpy.
"""

import json
import math

from independent_bench import make_record
import numpy as np
import pytest
from sma_core.identify.compare import fit_percent
from sma_core.identify.report import load_model
from sma_core.model import Model
from sma_core.record import read_csv
from sma_core.rig import load_rig
from sma_core.simulate import simulate
from sma_core.twin import PREDICTED_BY
from sma_core.twin import SlidingFit
from sma_core.twin import Twin

TOLERANCE = 1e-12


@pytest.fixture(scope='module')
def bench(tmp_path_factory):
    """12 s at 500 Hz of the independent bench with latent heat, sensed currents."""
    b = make_record(tmp_path_factory.mktemp('twin'), effects=['latent_heat'], seed=3,
                    duration=12.0, currents='sensed')
    return read_csv(b.csv), load_rig(b.rig)


def _offline(model, rec, sl=slice(None)):
    t, ia, ib = rec.t[sl], rec['i_a'][sl], rec['i_b'][sl]
    return simulate(model, t, currents=(ia, ib), theta0=rec['theta'][sl][0],
                    T0=(rec['T_a'][sl][0], rec['T_b'][sl][0]))


@pytest.mark.parametrize('effects', [
    [], ['latent_heat'],
    # a phase temperature that depends on the stress, a sensor with a state, a tablet state
    ['stress_dependent_transformation', 'temperature_sensor_lag', 'tablet_dynamics']])
def test_twin_equals_offline_simulation(bench, effects):
    rec, rig = bench
    model = Model(rig, effects)
    twin = Twin(model, window=len(rec))
    out = twin.replay(rec.t, rec['i_a'], rec['i_b'], rec['theta'], None, rec['T_a'], rec['T_b'])
    tr = _offline(model, rec)
    for c in ('theta', 'T_a', 'T_b'):
        diff = np.max(np.abs(out[f'{c}_hat'] - tr[PREDICTED_BY[c]]))
        assert diff <= TOLERANCE, f'{effects} {c}: twin differs from simulate by {diff:g}'
        err = rec[c] - out[f'{c}_hat']
        assert np.array_equal(out[f'{c}_error'], err)
        # over the whole record (window = its length) the fit % is the offline comparison's
        assert out[f'{c}_fit_percent'][-1] == pytest.approx(fit_percent(rec[c], tr[PREDICTED_BY[c]]),
                                                           abs=1e-9)
    assert np.all(np.isnan(out['torque_fit_percent'])), 'no load cell: no torque fit'
    assert twin.run == 0 and twin.samples == len(rec) and twin.invalid == 0


def test_a_changed_hold_would_be_seen(bench):
    """The tolerance is not vacuous: holding each sample's own currents over the
    period before it (instead of after) moves the prediction far beyond it."""
    rec, rig = bench
    model = Model(rig)
    tr = _offline(model, rec)
    shifted = simulate(model, rec.t, currents=(np.r_[rec['i_a'][1:], rec['i_a'][-1]],
                                               np.r_[rec['i_b'][1:], rec['i_b'][-1]]),
                       theta0=rec['theta'][0], T0=(rec['T_a'][0], rec['T_b'][0]))
    assert np.max(np.abs(shifted['T_a_meas'] - tr['T_a_meas'])) > 1e6 * TOLERANCE


def test_sliding_fit_is_the_formula_over_the_window(bench):
    rec, rig = bench
    window = 1500
    twin = Twin(Model(rig), window=window)
    out = twin.replay(rec.t, rec['i_a'], rec['i_b'], rec['theta'], None, rec['T_a'], rec['T_b'])
    for c in ('theta', 'T_a'):
        y, yhat = rec[c], out[f'{c}_hat']
        for k in (1, 700, window - 1, window, 4321, len(rec) - 1):
            lo = max(0, k + 1 - window)
            want = fit_percent(y[lo:k + 1], yhat[lo:k + 1])
            assert out[f'{c}_fit_percent'][k] == pytest.approx(want, abs=1e-7), (c, k)
    assert math.isnan(out['theta_fit_percent'][0]), 'one sample: no fit'


def test_sliding_fit_many_windows_no_drift():
    rng = np.random.default_rng(1)
    y = 40.0 + np.cumsum(rng.standard_normal(20000)) * 0.01
    e = 0.05 * rng.standard_normal(20000)
    f = SlidingFit(333)
    got = [f.add(a, b) for a, b in zip(y, e)]
    for k in (332, 9999, 19999):
        want = fit_percent(y[k - 332:k + 1], y[k - 332:k + 1] - e[k - 332:k + 1])
        assert got[k] == pytest.approx(want, abs=1e-9)
    f.add(float('nan'), 0.0)
    assert math.isnan(f.add(1.0, 0.0)), 'a NaN in the window: no fit'


def test_restart_and_gap_start_new_free_runs(bench):
    """A driver restart (stamp back) or a gap starts a new run from that sample,
    as an offline segment does."""
    rec, rig = bench
    model = Model(rig)
    n = len(rec)
    a, b = n // 3, 2 * n // 3
    t = rec.t.copy()
    t[a:b] -= t[a] - 0.5            # restart: the stamps go back
    t[b:] += 5.0                    # then a 5 s gap
    twin = Twin(model)
    out = twin.replay(t, rec['i_a'], rec['i_b'], rec['theta'], None, rec['T_a'], rec['T_b'])
    assert twin.run == 2
    for sl in (slice(0, a), slice(a, b), slice(b, n)):
        tr = simulate(model, t[sl], currents=(rec['i_a'][sl], rec['i_b'][sl]),
                      theta0=rec['theta'][sl][0], T0=(rec['T_a'][sl][0], rec['T_b'][sl][0]))
        assert np.max(np.abs(out['theta_hat'][sl] - tr['theta_meas'])) <= TOLERANCE
    assert out['index'][a] == 0 and out['index'][b] == 0 and out['run'][-1] == 2


def test_invalid_samples_are_skipped_not_guessed():
    twin = Twin(Model())
    assert twin.step(0.0, math.nan, 0.4, 0.0) is None
    assert twin.step(0.0, 0.4, 0.4) is None, 'a free run starts from a measured angle'
    s = twin.step(0.0, 0.4, 0.4, 0.01, math.nan, 40.0, 41.0)
    assert s.predicted[0] == pytest.approx(0.01) and s.run == 0
    assert twin.invalid == 2


def test_ambient_change_carries_the_state():
    """T_amb given with the samples: the same as simulating with it changed at that sample."""
    model = Model()
    n = 1000
    t = np.arange(n) * 0.002
    ia = np.full(n, 0.6)
    ib = np.full(n, 0.3)
    twin = Twin(model)
    pred = []
    for k in range(n):
        s = twin.step(t[k], ia[k], ib[k], 0.0, math.nan, 30.0 if k == 0 else math.nan,
                      30.0 if k == 0 else math.nan, T_amb=model['T_amb'] if k < 500 else 40.0)
        pred.append(s.predicted[2])
    first = simulate(model, t[:501], currents=(ia[:501], ib[:501]), theta0=0.0, T0=(30.0, 30.0))
    assert np.max(np.abs(np.array(pred[:500]) - first['T_a_meas'][:500])) <= TOLERANCE
    # a warmer room heats the wire less slowly away: the prediction rises above the old one
    assert pred[-1] > simulate(model, t, currents=(ia, ib), theta0=0.0,
                               T0=(30.0, 30.0))['T_a_meas'][-1] + 0.1


def test_load_model_of_a_report(tmp_path):
    """The ladder's last rung (effects and fitted parameters) on the report's rig."""
    rig = Model().rig_with_values().to_mapping()
    rig['R'] = 33.0
    report = {'baseline': {'rig': rig, 'effects': []},
              'ladder': [{'effects': [], 'parameters': {'A_s': 60.0}},
                         {'effects': ['latent_heat'],
                          'parameters': {'A_s': 61.0, 'latent_heat.delta_H': 20000.0}}]}
    (tmp_path / 'report.json').write_text(json.dumps(report))
    m = load_model(tmp_path)
    assert m.effect_names == ('latent_heat',)
    assert m['A_s'] == 61.0 and m['latent_heat.delta_H'] == 20000.0 and m['R'] == 33.0
    m0 = load_model(tmp_path / 'report.json', rung=0)
    assert m0.effect_names == () and m0['A_s'] == 60.0
    (tmp_path / 'bad.json').write_text(json.dumps({'ladder': []}))
    with pytest.raises(ValueError, match='bad.json: not a diagnosis report'):
        load_model(tmp_path / 'bad.json')
    (tmp_path / 'broken.json').write_text('{"ladder": [')
    with pytest.raises(ValueError, match=r'broken.json:1:\d+: not JSON'):
        load_model(tmp_path / 'broken.json')
    report['ladder'][1]['effects'] = ['no_such_effect']
    (tmp_path / 'unknown.json').write_text(json.dumps(report))
    with pytest.raises(ValueError, match='unknown.json: ladder step -1'):
        load_model(tmp_path / 'unknown.json')
