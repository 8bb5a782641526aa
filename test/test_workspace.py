"""The workspace itself: packages installed, executables resolvable, messages usable, setup idempotent."""

import ast
import importlib.metadata
import math
import os
import pathlib
import subprocess

import pytest
import ros_executables  # tools/ros_executables.py, put on sys.path by conftest.py

ROOT = pathlib.Path(__file__).resolve().parent.parent
NODE_PACKAGES = ['sma_plant', 'sma_control', 'sma_identification']
ALL_PACKAGES = ['sma_msgs', 'sma_core', 'sma_ros', *NODE_PACKAGES]


def installed_console_scripts(package):
    """Console scripts of a package, as its installed metadata lists them."""
    dist = importlib.metadata.distribution(package)
    return sorted(ep.name for ep in dist.entry_points if ep.group == 'console_scripts')


def declared_console_scripts(package):
    """Console scripts written literally in the package's setup.py, or None if not literal."""
    tree = ast.parse((ROOT / package / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    try:
                        entries = ast.literal_eval(value)
                    except ValueError:
                        return None
                    return sorted(entry.split('=')[0].strip() for entry in entries)
    return []


@pytest.mark.parametrize('package', ALL_PACKAGES)
def test_package_prefix_is_this_workspace(package):
    prefix = pathlib.Path(ros_executables.package_prefix(package))
    assert prefix.is_dir()
    assert prefix.resolve() == (ROOT / 'install' / package).resolve()


@pytest.mark.parametrize('package', NODE_PACKAGES)
def test_every_console_script_resolves_as_ros2_run_does(package):
    scripts = installed_console_scripts(package)
    declared = declared_console_scripts(package)
    if declared is not None:
        assert scripts == declared, 'install/ is stale against setup.py: run ./sma setup'
    prefix = ros_executables.package_prefix(package)
    for name in scripts:
        path = ros_executables.executable_path(package, name)
        assert path == os.path.join(prefix, 'lib', package, name)
        assert os.path.isfile(path) and os.access(path, os.X_OK), path
    assert set(scripts) <= set(ros_executables.executable_names(package))


def test_core_console_scripts_are_in_bin():
    prefix = pathlib.Path(ros_executables.package_prefix('sma_core'))
    for name in installed_console_scripts('sma_core'):
        assert os.access(prefix / 'bin' / name, os.X_OK), name


def test_unknown_package_is_named_in_the_error():
    with pytest.raises(ros_executables.PackageNotFound) as caught:
        ros_executables.executable_path('no_such_package', 'node')
    message = str(caught.value)
    assert "package 'no_such_package' not found" in message
    assert 'sma_msgs' in message  # lists this workspace's packages


def test_unknown_executable_is_named_in_the_error():
    with pytest.raises(ros_executables.ExecutableNotFound) as caught:
        ros_executables.executable_path('sma_plant', 'no_such_executable')
    message = str(caught.value)
    assert "package 'sma_plant' has no executable 'no_such_executable'" in message
    for name in installed_console_scripts('sma_plant'):
        assert name in message


def test_sma_run_reports_a_missing_executable(ros_env):
    env = dict(ros_env, SMA_SKIP_SETUP='1')  # resolve only: no rebuild inside a test
    result = subprocess.run([str(ROOT / 'sma'), 'run', 'sma_msgs', 'nothing'], env=env,
                            capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert result.returncode == 1
    assert "package 'sma_msgs' has no executable 'nothing'" in result.stderr


def test_sample_round_trips_through_rclpy_serialization():
    from rclpy.serialization import deserialize_message
    from rclpy.serialization import serialize_message
    from sma_msgs.msg import Sample

    sample = Sample()
    sample.header.stamp.sec = 12
    sample.header.stamp.nanosec = 345_000_000
    sample.header.frame_id = 'sma_shaft'
    sample.sequence = 2**40 + 7
    sample.theta = 0.25
    sample.torque = math.nan
    sample.temperature_a = 61.5
    sample.temperature_b = 24.0
    sample.current_a = 0.7
    sample.current_b = 0.1
    sample.u = 3.0
    sample.u_requested = 5.0
    sample.safety = Sample.SAFETY_STALE_COMMAND | Sample.SAFETY_OVER_TEMPERATURE

    data = serialize_message(sample)
    assert isinstance(data, bytes) and len(data) > 0
    back = deserialize_message(data, Sample)

    assert back.header.stamp.sec == 12 and back.header.stamp.nanosec == 345_000_000
    assert back.header.frame_id == 'sma_shaft'
    assert back.sequence == 2**40 + 7
    assert math.isnan(back.torque)
    for field in ('theta', 'temperature_a', 'temperature_b', 'current_a', 'current_b',
                  'u', 'u_requested'):
        assert getattr(back, field) == getattr(sample, field), field
    assert back.safety == 3
    assert Sample.SAFETY_OK == 0 and Sample.SAFETY_DEVICE_FAULT == 8


def test_every_message_type_imports():
    import sma_msgs.msg

    for name in sorted(p.stem for p in (ROOT / 'sma_msgs' / 'msg').glob('*.msg')):
        message_type = getattr(sma_msgs.msg, name)
        assert message_type.__name__ == name
        message_type()  # constructs with defaults


def _mtimes(*roots):
    seen = {}
    for root in roots:
        for dirpath, dirnames, filenames in os.walk(root):
            for name in dirnames + filenames:
                path = os.path.join(dirpath, name)
                seen[path] = os.lstat(path).st_mtime_ns
    return seen


@pytest.mark.slow
def test_second_setup_changes_nothing(ros_env):
    sma = str(ROOT / 'sma')
    check = subprocess.run([sma, 'setup', '--check'], capture_output=True, text=True,
                           timeout=120, stdin=subprocess.DEVNULL)
    if check.returncode != 0:
        pytest.skip('workspace out of date (sources changed since ./sma setup): '
                    + check.stderr.strip())
    watched = [ROOT / 'install', ROOT / '.venv' / 'share', ROOT / '.venv' / 'bin']
    before = _mtimes(*watched)
    result = subprocess.run([sma, 'setup'], capture_output=True, text=True,
                            timeout=120, stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stderr
    assert 'nothing changed' in result.stderr
    assert 'colcon' not in result.stderr and 'pip' not in result.stderr
    after = _mtimes(*watched)
    changed = sorted(p for p in after if before.get(p) != after[p])
    assert not changed, changed[:20]
    assert set(before) == set(after)
