"""The design card's commands as typed (issue 12 item 1), as separate processes over real DDS.

``plant`` with no argument, then ``controller --ros-args -p mode:=torque`` (and
``mode:=position``): the plant announces its rig (the shipped ``torque`` rig, the
paper's bench with its elastic load) on /sma/rig, the controller takes it as its model,
commands flow and the output tracks. The reference is then set live through the
controller's parameter service, as ``ros2 param set`` does, so the command lines stay
exactly the documented ones. A controller whose mode cannot run on the announced rig
exits 2 naming why; one started before any driver waits for the driver's rig.

Tracking is judged against the in-process bench on the same rig (``controller_point``:
SMC at 0.5 Hz, position 10 deg ratio 0.988, torque 0.0035 N*m ratio 1.049): a loop that
does not command (ratio 0), or commands wrongly, is far outside.
"""

import math
import os
import re
import signal
import threading
import time

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import SetParametersAtomically
import rclpy
from rclpy.executors import SingleThreadedExecutor

pytestmark = pytest.mark.ros

FREQUENCY = 0.5                       # Hz
AMPLITUDE = {'position': math.radians(10.0), 'torque': 0.0035}
LEAD_IN = 2.0                         # s after the reference starts, left out
PERIODS = 3                           # periods measured


class ParameterClient:
    """A node in the test process that sets the controller's parameters, as ``ros2 param set``."""

    def __init__(self):
        rclpy.init()
        self.node = rclpy.create_node('default_bench_client')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def set_reference(self, **values):
        """SetParametersAtomically on the controller: reference.<name> := value."""
        client = self.node.create_client(SetParametersAtomically,
                                         '/controller/set_parameters_atomically')
        assert client.wait_for_service(timeout_sec=30.0), 'the controller parameter service'
        request = SetParametersAtomically.Request()
        for key, value in values.items():
            v = (ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
                 if isinstance(value, str) else
                 ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value)))
            request.parameters.append(ParameterMsg(name=f'reference.{key}', value=v))
        future = client.call_async(request)
        deadline = time.monotonic() + 30.0
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.02)
        self.node.destroy_client(client)
        assert future.done(), 'set_parameters_atomically reply'
        result = future.result().result
        assert result.successful, result.reason

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture
def client():
    c = ParameterClient()
    yield c
    c.close()


def _newest_stamp(log):
    """The newest sample stamp (s) the recorder's progress lines report; 0 before any."""
    found = re.findall(r'newest sample stamp (\d+)\.(\d{9})', log)
    return int(found[-1][0]) + int(found[-1][1]) * 1e-9 if found else 0.0


def _states(bag):
    """The controller states of a bag: (stamp s, reference, measured, safe_state) rows."""
    from sma_core.bag import bag_messages
    return np.array([(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.reference,
                      m.measured, float(m.safe_state))
                     for _, m in bag_messages(bag, lambda t: t == '/sma/controller/state')])


def _fundamental(t, y, f):
    """Amplitude of y's component at f (least squares on sin, cos and a constant)."""
    w = 2 * np.pi * f * t
    M = np.column_stack([np.sin(w), np.cos(w), np.ones_like(w)])
    (a, b, _), *_ = np.linalg.lstsq(M, y, rcond=None)
    return math.hypot(a, b)


def _in_process(mode):
    from sma_core.bench import DEFAULT_RIG
    from sma_core.experiments.frequency_response import controller_point
    from sma_core.experiments.frequency_response import ControllerSpec
    from sma_core.experiments.frequency_response import Window
    from sma_core.model import Model
    from sma_core.rig import load_rig
    return controller_point(Model(load_rig(DEFAULT_RIG)), ControllerSpec('smc', mode),
                            AMPLITUDE[mode], FREQUENCY, window=Window(), seed=0)


#: SCHED_FIFO priority of the plant and the controller in these tests (conftest ``favour``):
#: at nice -10, load 6-8, every run had stale-sample episodes (the old nodes as the new: 12-26
#: a minute); the 500 Hz loop of a bench is given the CPU it needs.
LOOP_PRIORITY = 10
#: The recorder's, below the loop's (it writes what it got whenever it can).
RECORDER_PRIORITY = 5

#: Runs tried per mode; a run whose window the machine starved (a watchdog cut in the plant,
#: or a stale-sample safe state in the controller: both the guards working as designed) is
#: not a measurement of tracking, as in test_daq_driver_process.
ATTEMPTS = 3


def _run_once(start_executable, client, favour, tmp_path, mode, attempt):
    """Recorder, plant and controller as typed, the reference set live; the window's figures."""
    from sma_core.bag import read_bag
    # The suite's recorder keeps what this test checks (a Python reader of two 500 Hz topics
    # in the test process loses messages on a loaded machine); started first, as a user
    # records a run from its start.
    bag = tmp_path / f'bag{attempt}'
    procs = [favour(start_executable('sma_identification', 'recorder', '--ros-args',
                                     '-p', 'autostart:=true', '-p', f'bag_path:={bag}',
                                     '-p', 'stats_period:=0.5',
                                     '-p', 'topics:=[/sma/sample, /sma/controller/state]'),
                   realtime=RECORDER_PRIORITY)]
    recorder = procs[0]
    recorder.wait_for_log(r'recording to', timeout=60)
    if mode == 'position':
        # the controller first: it waits for a driver's rig, then takes the plant's
        ctrl = favour(start_executable('sma_control', 'controller', '--ros-args',
                                       '-p', f'mode:={mode}'), realtime=LOOP_PRIORITY)
        ctrl.wait_for_log(r"waiting for the driver's rig on /sma/rig", timeout=60)
        procs += [ctrl, favour(start_executable('sma_plant', 'plant'), realtime=LOOP_PRIORITY)]
    else:
        procs.append(favour(start_executable('sma_plant', 'plant'), realtime=LOOP_PRIORITY))
        ctrl = favour(start_executable('sma_control', 'controller', '--ros-args',
                                       '-p', f'mode:={mode}'), realtime=LOOP_PRIORITY)
        procs.append(ctrl)
    started = ctrl.wait_for_log(rf'smc {mode} control at 500 Hz.*model on the rig (\S+) '
                                r'\(announced by the driver\)', timeout=120)
    assert started.group(1).endswith('torque.yaml'), started.group(0)
    recorder.wait_for_log(r'first message on /sma/controller/state', timeout=60)
    amplitude = AMPLITUDE[mode]
    client.set_reference(kind='sine', amplitude=amplitude, frequency=FREQUENCY)
    # stop the recorder once it has written samples past the window (0.5 s to spare)
    end = time.time() + LEAD_IN + PERIODS / FREQUENCY + 0.5
    deadline = time.monotonic() + 300
    while _newest_stamp(recorder.read_log()) < end:
        assert time.monotonic() < deadline, 'the recorder reached the end of the window'
        assert recorder.poll() is None, recorder.read_log()
        time.sleep(0.2)
    recorder.send_signal(signal.SIGINT)
    assert recorder.wait(timeout=60) == 0
    for proc in procs[1:]:
        proc.stop()
    states = _states(bag)
    moving = np.flatnonzero(states[:, 1] != 0.0)
    assert moving.size, 'the controller follows the new reference'
    t_ref = states[moving[0], 0]
    t0, t1 = t_ref + LEAD_IN, t_ref + LEAD_IN + PERIODS / FREQUENCY
    window = states[(states[:, 0] >= t0) & (states[:, 0] < t1)]
    assert window.size and window[-1, 0] > t1 - 0.1, 'states to the end of the window'
    rec = read_bag(bag, on_gap='split')
    ts = rec.meta['t0_ns'] * 1e-9 + rec.t
    inside = (ts >= t0) & (ts < t1)
    assert inside.sum() >= 0.99 * 500 * (t1 - t0), 'the plant sampled the whole window'
    u = rec['u_applied' if 'u_applied' in rec.extra else 'u'][inside]
    t, ref, y = window[:, 0] - t_ref, window[:, 1], window[:, 2]
    return {'safe': float(window[:, 3].mean()),
            'enabled': float(np.mean(rec['safety'][inside] == 0)),
            'u_span': float(np.nanmax(u) - np.nanmin(u)),
            'ratio': _fundamental(t, y, FREQUENCY) / amplitude,
            'rms': float(np.sqrt(np.mean((y - ref) ** 2))) / amplitude,
            'states': len(window), 'load': os.getloadavg()[0]}


@pytest.mark.slow
@pytest.mark.parametrize('mode', ['torque', 'position'])
def test_plant_then_controller_as_typed_commands_flow_and_the_output_tracks(start_executable,
                                                                             client, tmp_path,
                                                                             favour, mode):
    expected = _in_process(mode)
    runs = []
    for attempt in range(ATTEMPTS):
        r = _run_once(start_executable, client, favour, tmp_path, mode, attempt)
        runs.append(r)
        starved = r['safe'] > 0 or r['enabled'] < 1.0
        print(f'{mode} as typed, run {attempt + 1}: controller safe in {r["safe"]:.1%} of its '
              f'{r["states"]} states, drive enabled in {r["enabled"]:.1%} of the samples, ratio '
              f'{r["ratio"]:.3f} (in-process {expected.amplitude_ratio:.3f}), rms error '
              f'{r["rms"]:.1%} of the amplitude (in-process '
              f'{expected.rms_error / AMPLITUDE[mode]:.1%}), load {r["load"]:.1f}'
              + ('  (starved: not a measurement)' if starved else ''))
        if not starved:
            break
    else:
        pytest.fail(f'every one of {ATTEMPTS} runs was starved by the machine (load '
                    f'{[round(r["load"], 1) for r in runs]}): a watchdog cut or a stale sample '
                    'in each window; nothing measured')
    # commands flow: the drive was enabled through the window and applied changing commands
    assert r['u_span'] > 0.1, 'the commands change'
    # the output tracks the reference
    assert r['ratio'] == pytest.approx(expected.amplitude_ratio, abs=0.15)
    assert r['rms'] < 0.2


def test_torque_on_an_announced_rig_without_a_load_exits_2_naming_why(start_executable):
    start_executable('sma_plant', 'plant', '--ros-args', '-p', 'rig:=default')
    ctrl = start_executable('sma_control', 'controller', '--ros-args', '-p', 'mode:=torque')
    assert ctrl.wait(timeout=120) == 2
    log = ctrl.read_log()
    assert "mode torque needs an elastic load, and the driver's rig" in log, log
    assert 'default.yaml' in log and 'k_load = 0' in log and 'Traceback' not in log, log


def test_a_controller_waiting_for_a_rig_stops_cleanly_on_sigint(start_executable):
    ctrl = start_executable('sma_control', 'controller')
    ctrl.wait_for_log(r"waiting for the driver's rig on /sma/rig", timeout=60)
    ctrl.send_signal(signal.SIGINT)
    assert ctrl.wait(timeout=20) == 0
    assert 'Traceback' not in ctrl.read_log()
