"""The record checks on records of the independent bench (test/independent_bench), not the suite's.

* No false alarm: records of another lab's simulation (its own plant, integrator,
  instruments and drive programs; commanded, sensed or no currents; its rig
  file off the truth by a lab's tolerances; open or closed loop) pass the units
  and plausibility checks and the stuck-sensor and clock checks as they are.
* Inputs are not sensors (issue 14.3): its open-loop records log the currents
  as commanded (the nominal drive law, piecewise constant over holds of
  0.4-5 s and 50 Hz ramps). The check before this change refused them as a
  stuck sensor on ``i_a`` (seeds 1-3, 20 s: runs of 0.5-3.1 s); they are
  accepted and fitted by ``sma-identify`` with its defaults.
* A unit error in one of two such files is blamed on that file (hypothesis).
"""

import json
import shutil

from hypothesis import given
from hypothesis import settings
from hypothesis import strategies as st
from independent_bench import make_record
import numpy as np
import pytest
from sma_core.cli import identify as identify_cli
from sma_core.record import load_record
from sma_core.record import read_csv
from sma_core.record_checks import check_for_fit
from sma_core.record_checks import find_implausible
from sma_core.record_checks import find_stuck
from sma_core.rig import load_rig

CASES = {
    'commanded-open-loop': dict(seed=2, currents='commanded'),
    'sensed-latent-heat-rig-off': dict(seed=3, currents='sensed', effects=['latent_heat'],
                                       rig_error=1.0),
    'u-only-friction': dict(seed=4, currents=None, effects=['coulomb_friction'],
                            rig_error=0.5),
    'commanded-closed-loop': dict(seed=5, currents='commanded', closed_loop=True),
}


@pytest.fixture(scope='module')
def records(tmp_path_factory):
    d = tmp_path_factory.mktemp('independent')
    return {k: make_record(d / k, duration=20.0, **kw) for k, kw in CASES.items()}


@pytest.mark.parametrize('case', sorted(CASES))
def test_independent_records_pass_every_check_as_they_are(records, case):
    rec = records[case]
    r, rig = read_csv(rec.csv), load_rig(rec.rig)
    assert find_implausible(r, rig) == []
    assert find_stuck(r, rig=rig) == []
    assert check_for_fit(r, rig=rig) is r


def test_commanded_currents_are_accepted_and_fitted_by_default(records, tmp_path, capsys):
    rec = records['commanded-open-loop']
    r = read_csv(rec.csv)
    i_a, u = np.asarray(r['i_a']), np.asarray(r['u'])
    # logged as commanded: exactly the nominal drive law, with holds of a second and more
    assert np.max(np.abs(i_a - (0.4 + 0.1 * u))) < 1e-9
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[np.nan], i_a, [np.nan]])) != 0))
    assert runs.max() >= 500                     # 1 s at 500 Hz
    out = tmp_path / 'report'
    code = identify_cli.main(['fit', str(rec.csv), '--rig', str(rec.rig), '--out', str(out),
                              '--workers', '1', '--no-diagnosis', '--free', 'C', '--quiet'])
    err = capsys.readouterr().err
    assert code == 0, err
    report = json.loads((out / 'report.json').read_text())
    assert report['baseline']['fit_percent']['theta'] is not None


DAMAGE = {
    'kelvin': ('T_b', lambda a: a + 273.15),
    'degrees': ('theta', np.degrees),
    'milliamperes': ('i_a', lambda a: 1000 * a),
    'ms': ('t', lambda a: 1000 * a),
}


@settings(max_examples=12, deadline=None)
@given(kind=st.sampled_from(sorted(DAMAGE)), bad_first=st.booleans())
def test_property_a_unit_error_in_one_of_two_independent_files_is_blamed_on_it(
        records, tmp_path_factory, kind, bad_first):
    d = tmp_path_factory.mktemp('pair')
    good = shutil.copy(records['commanded-open-loop'].csv, d / 'good.csv')
    r = read_csv(records['sensed-latent-heat-rig-off'].csv)
    column, f = DAMAGE[kind]
    cols = r.to_columns()
    cols[column] = f(np.asarray(cols[column]))
    bad = d / 'bad.csv'
    with open(bad, 'w') as fh:
        names = list(cols)
        fh.write(','.join(names) + '\n')
        for row in zip(*(np.asarray(cols[n], dtype=float).tolist() for n in names)):
            fh.write(','.join(map(repr, row)) + '\n')
    paths = [bad, good] if bad_first else [good, bad]
    found = find_implausible(load_record(paths), load_rig(records['commanded-open-loop'].rig))
    assert found and {x.source for x in found} == {str(bad)}, [x.describe() for x in found]
    assert found[0].column == column
