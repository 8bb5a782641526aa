"""./sma bench (sma_core.cli.bench): recorder, plant and command source as processes over DDS,
a bag, the record and plot from it, the diagnosis from the bag."""

import subprocess
import sys

import numpy as np
import pytest
from sma_core.record import read_csv

pytestmark = pytest.mark.ros


def run_bench(ros_env, *args, timeout=240):
    return subprocess.run([sys.executable, '-m', 'sma_core.cli.bench', *args], env=ros_env,
                          capture_output=True, text=True, timeout=timeout)


def test_fast_bench_writes_the_record_and_the_plot(ros_env, tmp_path):
    out = tmp_path / 'run'
    done = run_bench(ros_env, '--out', str(out), '--fast', '--duration', '4', '--profile', 'sine',
                     '--amplitude', '2', '--frequency', '0.5', '--no-diagnosis')
    assert done.returncode == 0, done.stderr
    from sma_core.bag import read_bag
    bag = read_bag(out / 'bag', on_gap='split')     # the recording, as ros2 bag and a user read it
    assert bag.meta['lost_samples'] == 0 and len(bag) >= 2000
    assert bag.rig is not None and bag.rig.k_load == 0.02, 'the rig the plant announced'
    assert (out / 'bag' / 'metadata.yaml').is_file()
    record = read_csv(out / 'record.csv')
    assert len(record) == 2000
    np.testing.assert_allclose(np.diff(record.t), 0.002, atol=1e-12)
    assert set(record.channel_names) == {'u', 'i_a', 'i_b', 'theta', 'torque', 'T_a', 'T_b'}
    u = record['u']
    assert u.max() == pytest.approx(2.0, abs=0.01) and u.min() == pytest.approx(-2.0, abs=0.01)
    # the applied currents follow the drive law of the applied u (plus the current sensor's noise)
    np.testing.assert_allclose(record['i_a'], 0.4 + 0.1 * u, atol=1.5e-3)
    assert np.ptp(record['theta']) > 0.05
    png = (out / 'channels.png').read_bytes()
    assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 20000
    assert not list(out.glob('.bench-*')), 'the work directory must be removed'


def test_identification_profile_drives_random_holds(ros_env, tmp_path):
    out = tmp_path / 'steps'
    done = run_bench(ros_env, '--out', str(out), '--fast', '--duration', '6', '--no-diagnosis',
                     '--profile-seed', '3')
    assert done.returncode == 0, done.stderr
    u = read_csv(out / 'record.csv')['u']
    assert np.abs(u).max() <= 4.0 + 1e-9
    levels = np.unique(np.round(u, 6))
    assert 2 <= levels.size < 60, 'holds of a few levels, not a continuous signal'
    assert 'random steps (seed 3' in done.stderr
    assert "effects ['latent_heat'] (hidden from the fitter)" in done.stderr


def test_a_csv_profile_is_played_as_the_discovery_writes_it(ros_env, tmp_path):
    profile = tmp_path / 'experiment.csv'
    profile.write_text('t,u\n0,1.5\n1.0,-2.5\n2.0,3\n3.0,3\n')
    out = tmp_path / 'csv'
    done = run_bench(ros_env, '--out', str(out), '--fast', '--no-diagnosis',
                     '--profile', str(profile))
    assert done.returncode == 0, done.stderr
    record = read_csv(out / 'record.csv')
    assert len(record) == 1500                     # the CSV's length, 3 s at 500 Hz
    t, u = record.t, record['u']
    # the plant applies each answer at its next tick: one sample after the profile's time
    for lo, hi, level in ((0.01, 0.99, 1.5), (1.01, 1.99, -2.5), (2.01, 2.99, 3.0)):
        assert np.allclose(u[(t >= lo) & (t <= hi)], level), (lo, hi)


def test_a_bad_csv_profile_is_refused_naming_the_line_before_anything_starts(ros_env, tmp_path):
    profile = tmp_path / 'bad.csv'
    profile.write_text('t,u\n0,1\n1,9\n')
    out = tmp_path / 'bad'
    done = run_bench(ros_env, '--out', str(out), '--profile', str(profile), timeout=60)
    assert done.returncode == 2
    assert f'{profile}, line 3, column u' in done.stderr and 'outside the drive range' in done.stderr
    assert not out.exists()


def test_bad_effect_fails_before_starting_anything(ros_env, tmp_path):
    out = tmp_path / 'run'
    done = run_bench(ros_env, '--out', str(out), '--effects', 'no_such_effect', timeout=60)
    assert done.returncode == 2
    assert 'no_such_effect' in done.stderr and 'latent_heat' in done.stderr
    assert not out.exists()
