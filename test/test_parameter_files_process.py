"""Installed configuration (issue 12 item 3): one parameter file per node, shipped rigs by name.

Each node's ``config/<node>.yaml`` (``ros__parameters`` for any node and namespace) is
installed under ``share/<package>/config/``, holds exactly the defaults of the node's
parameter table (tools/parameter_files.py writes them), and starts the node with
``--params-file`` from any directory; a value changed in a copy of it is the value the
node runs with. The shipped rigs and channel maps are installed under
``share/sma_core/config/`` and found by name.
"""

import os
import pathlib
import subprocess
import sys
import time

import pytest
import yaml

pytestmark = pytest.mark.ros

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _share(package):
    from ament_index_python.packages import get_package_share_directory
    return pathlib.Path(get_package_share_directory(package))


def test_the_shipped_files_hold_the_tables_defaults_and_are_installed():
    sys.path.insert(0, str(ROOT / 'tools'))
    import parameter_files
    expected = parameter_files.expected()
    assert len(expected) == 5
    for path, text in expected.items():
        assert path.read_text() == text, f'{path} is stale: run tools/parameter_files.py'
        installed = _share(path.parent.parent.name) / 'config' / path.name
        assert installed.read_text() == text, f'{installed}: run ./sma setup'
        params = yaml.safe_load(text)['/**']['ros__parameters']
        assert params and all(v is not None for v in params.values())
    core = _share('sma_core') / 'config'
    assert {p.stem for p in (core / 'rigs').glob('*.yaml')} >= {'default', 'torque'}
    assert {p.stem for p in (core / 'maps').glob('*.yaml')} >= {'adam6024', 'bench_serial'}


def _file(package, node):
    return _share(package) / 'config' / f'{node}.yaml'


def _changed(tmp_path, package, node, **values):
    """A copy of the shipped file with some values changed."""
    data = yaml.safe_load(_file(package, node).read_text())
    data['/**']['ros__parameters'].update(values)
    path = tmp_path / f'{node}.yaml'
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_plant_and_controller_start_from_their_files_and_take_a_changed_value(start_executable,
                                                                               tmp_path):
    plant = start_executable('sma_plant', 'plant', '--ros-args', '--params-file',
                             _changed(tmp_path, 'sma_plant', 'plant', rate_hz=250.0,
                                      rig='default'), cwd=tmp_path)
    plant.wait_for_log(r'publishing /sma/sample at 250 Hz', timeout=90)
    ctrl = start_executable('sma_control', 'controller', '--ros-args', '--params-file',
                            str(_file('sma_control', 'controller')), '--params-file',
                            _changed(tmp_path, 'sma_control', 'controller', law='fl',
                                     **{'reference.offset': 0.1}), cwd=tmp_path)
    started = ctrl.wait_for_log(r'fl position control at 500 Hz.*reference constant 0.1, model '
                                r'on the rig (\S+) \(announced by the driver\)', timeout=120)
    assert started.group(1).endswith('default.yaml')     # the rig named in the plant's file


def test_every_other_node_starts_from_its_shipped_file(start_executable, tmp_path):
    from sma_core.identify.synthetic import simulated_record
    from sma_core.model import Model
    from sma_core.record import write_csv
    csv = write_csv(simulated_record(Model(), duration=1.0, seed=1), tmp_path / 'run.csv')
    recorder = start_executable('sma_identification', 'recorder', '--ros-args', '--params-file',
                                str(_file('sma_identification', 'recorder')), cwd=tmp_path)
    recorder.wait_for_log(r'subscribed to /sma/sample, /sma/command, /sma/controller/state, '
                          r'/sma/rig, /diagnostics', timeout=90)
    replay = start_executable('sma_plant', 'replay', '--ros-args', '--params-file',
                              str(_file('sma_plant', 'replay')), '-p', f'record:={csv}',
                              cwd=tmp_path)
    replay.wait_for_log(r'holding playback until /sma/sample has a subscriber', timeout=90)
    daq = start_executable('sma_plant', 'daq_driver', '--ros-args', '--params-file',
                           str(_file('sma_plant', 'daq_driver')), cwd=tmp_path)
    time.sleep(5.0)   # unconfigured (no channel map, no autostart), it waits for a lifecycle call
    assert daq.poll() is None, daq.read_log()
    for proc in (recorder, replay, daq):
        assert 'Traceback' not in proc.read_log()


def test_a_shipped_rig_is_found_by_name_from_any_directory(ros_env, tmp_path):
    out = subprocess.run([sys.executable, '-c', 'from sma_core.rig import load_rig; '
                          'print(load_rig("torque").k_load, load_rig("torque").source)'],
                         env=ros_env, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    k_load, source = out.stdout.split()
    assert float(k_load) == 0.02 and os.path.isfile(source)
