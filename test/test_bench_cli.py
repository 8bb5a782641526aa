"""./sma bench (sma_core.cli.bench): plant and sine recorder as processes over DDS, record and plot."""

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


def test_bad_effect_fails_before_starting_anything(ros_env, tmp_path):
    out = tmp_path / 'run'
    done = run_bench(ros_env, '--out', str(out), '--effects', 'no_such_effect', timeout=60)
    assert done.returncode == 2
    assert 'no_such_effect' in done.stderr and 'latent_heat' in done.stderr
    assert not out.exists()
