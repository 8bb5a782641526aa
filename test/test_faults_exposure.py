"""Exposure (issue 6 item 6, docs/security.md): what the suite's entry point lets nodes discover.

``./sma run``, ``shell``, ``env`` and ``bench`` set ROS_AUTOMATIC_DISCOVERY_RANGE
from SMA_DISCOVERY (default: this host only); the nodes never set it themselves.
"""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _sma(*args, env_extra=None, drop=()):
    env = {k: v for k, v in os.environ.items() if k not in drop}
    env.update({'SMA_SKIP_SETUP': '1', **(env_extra or {})})
    return subprocess.run([str(ROOT / 'sma'), *args], env=env, capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize('setting, inherited, expected', [
    (None, None, 'LOCALHOST'),
    (None, 'SUBNET', 'LOCALHOST'),          # a shell's own SUBNET does not widen it silently
    ('localhost', None, 'LOCALHOST'),
    ('subnet', None, 'SUBNET'),
    ('system', 'SUBNET', 'SUBNET'),
    ('system', None, ''),
])
def test_sma_shell_sets_the_discovery_range(setting, inherited, expected):
    extra = {}
    if setting is not None:
        extra['SMA_DISCOVERY'] = setting
    if inherited is not None:
        extra['ROS_AUTOMATIC_DISCOVERY_RANGE'] = inherited
    out = _sma('shell', 'bash', '-c', 'printf %s "${ROS_AUTOMATIC_DISCOVERY_RANGE:-}"',
               env_extra=extra, drop=('SMA_DISCOVERY', 'ROS_AUTOMATIC_DISCOVERY_RANGE'))
    assert out.returncode == 0, out.stderr
    assert out.stdout == expected


def test_sma_env_exports_localhost_and_keeps_static_peers():
    out = _sma('env', env_extra={'ROS_STATIC_PEERS': '192.168.1.30'},
               drop=('SMA_DISCOVERY', 'ROS_AUTOMATIC_DISCOVERY_RANGE'))
    assert out.returncode == 0, out.stderr
    assert 'export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST' in out.stdout
    check = _sma('shell', 'printenv', 'ROS_STATIC_PEERS',
                 env_extra={'ROS_STATIC_PEERS': '192.168.1.30'})
    assert check.stdout.strip() == '192.168.1.30'


def test_an_unknown_discovery_setting_is_refused_before_anything_runs():
    out = _sma('run', 'sma_plant', 'plant', env_extra={'SMA_DISCOVERY': 'everywhere'})
    assert out.returncode != 0
    assert "SMA_DISCOVERY must be 'localhost', 'subnet' or 'system', not 'everywhere'" in out.stderr
    assert 'publishing' not in out.stdout


def test_no_node_sets_the_discovery_range_itself():
    """The range is the environment's: a node that set it would defeat SMA_DISCOVERY."""
    offenders = []
    for package in ('sma_plant', 'sma_control', 'sma_identification', 'src/sma_core'):
        for path in (ROOT / package).rglob('*.py'):
            text = path.read_text(errors='replace')
            if 'ROS_AUTOMATIC_DISCOVERY_RANGE' in text or 'ROS_STATIC_PEERS' in text:
                offenders.append(str(path.relative_to(ROOT)))
    assert offenders == []
