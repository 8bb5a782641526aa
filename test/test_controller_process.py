"""The controller node over real DDS: parameters refused with a reason, the safe state on
stale or invalid samples and the resume, and one frequency point against the in-process bench.

Run with ``./sma test`` (or in a shell prepared with ``eval "$(./sma env)"``); each
test process has its own ROS domain (test/conftest.py).
"""

import math
import os
import pathlib
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import GetParameters
from rcl_interfaces.srv import SetParameters
from rcl_interfaces.srv import SetParametersAtomically
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from sma_msgs.msg import ControllerState
from sma_msgs.msg import DriveCommand
from sma_msgs.msg import Sample

pytestmark = pytest.mark.ros

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
AMPLITUDE = math.radians(10.0)
HERE = pathlib.Path(__file__).resolve().parent


class Probe:
    """A node in the test process: records samples, commands and controller states (with the
    steady time each arrived), publishes samples, and calls the controller's parameter services."""

    def __init__(self, name='probe'):
        rclpy.init()
        self.node = rclpy.create_node(name)
        self.lock = threading.Lock()
        self.samples, self.commands, self.states = [], [], []
        self.node.create_subscription(Sample, '/sma/sample', self._keep(self.samples), QOS)
        self.readers = [
            self.node.create_subscription(DriveCommand, '/sma/command', self._keep(self.commands),
                                          QOS),
            self.node.create_subscription(ControllerState, '/sma/controller/state',
                                          self._keep(self.states), QOS)]
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _keep(self, store):
        def callback(msg):
            with self.lock:
                store.append((time.monotonic(), msg))
        return callback

    def wait_matched(self, timeout):
        """Until the controller's command and state writers are matched to this probe: the
        topics are volatile, so what is published before the match never arrives (a CI run
        of 2026-12-25 got no command of the first two seconds of samples)."""
        self.wait_for(lambda: all(r.get_publisher_count() > 0 for r in self.readers), timeout,
                      "the controller's /sma/command and /sma/controller/state matched")

    def snapshot(self, store):
        with self.lock:
            return list(store)

    def wait_for(self, predicate, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.02)
        pytest.fail(f'timed out after {timeout} s waiting for {what}')

    def set_parameters(self, atomically=False, **values):
        """SetParameters (one result per parameter) or SetParametersAtomically (one result)."""
        srv, name = ((SetParametersAtomically, 'set_parameters_atomically') if atomically
                     else (SetParameters, 'set_parameters'))
        client = self.node.create_client(srv, f'/controller/{name}')
        assert client.wait_for_service(timeout_sec=20.0), 'controller parameter service'
        request = srv.Request()
        for key, value in values.items():
            request.parameters.append(ParameterMsg(name=key, value=_value(value)))
        future = client.call_async(request)
        self.wait_for(future.done, 20.0, f'{name} reply')
        self.node.destroy_client(client)
        result = future.result()
        return [result.result] if atomically else result.results

    def get_parameter(self, name):
        client = self.node.create_client(GetParameters, '/controller/get_parameters')
        assert client.wait_for_service(timeout_sec=20.0)
        future = client.call_async(GetParameters.Request(names=[name]))
        self.wait_for(future.done, 20.0, 'get_parameters reply')
        self.node.destroy_client(client)
        v = future.result().values[0]
        return {ParameterType.PARAMETER_DOUBLE: v.double_value,
                ParameterType.PARAMETER_STRING: v.string_value}[v.type]

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()


def _value(value):
    if isinstance(value, str):
        return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))


@pytest.fixture
def probe():
    p = Probe()
    yield p
    p.close()


def test_bad_parameter_values_are_refused_with_their_reason(start_executable, probe):
    # no driver: the model's rig is named (rig:=default, no elastic load: torque is refused)
    ctrl = start_executable('sma_control', 'controller', '--ros-args', '-p', 'rig:=default')
    ctrl.wait_for_log(r'control at 500 Hz', timeout=60)
    cases = {
        'position.fl.K1': (-5.0, r'position\.fl\.K1|range|bound'),
        'law': ('pid', r'law'),
        'mode': ('torque', r'k_load'),
        'reference.kind': ('ramp', r'kind'),
        'differentiator_hz': (300.0, r'Nyquist'),
        'rate_hz': (250.0, r'read-only|read only'),
    }
    for name, (value, reason) in cases.items():
        before = probe.get_parameter(name)
        (result,) = probe.set_parameters(**{name: value})
        assert not result.successful, name
        assert result.reason and re.search(reason, result.reason), (name, result.reason)
        assert probe.get_parameter(name) == before, name
    (ok,) = probe.set_parameters(**{'position.smc.lambda': 45.0})
    assert ok.successful and probe.get_parameter('position.smc.lambda') == 45.0
    # set atomically, one bad value refuses the whole set, with its reason
    (result,) = probe.set_parameters(atomically=True,
                                     **{'position.smc.k_sm': 100.0, 'position.smc.phi': -1.0})
    assert not result.successful and 'position.smc.phi' in result.reason
    assert probe.get_parameter('position.smc.k_sm') != 100.0


@pytest.mark.parametrize('value, name', [('law:=pid', 'law'),
                                         ('cpu_affinity:=[4096]', 'cpu_affinity'),
                                         ('fifo_priority:=120', 'fifo_priority')])
def test_a_bad_start_up_value_stops_the_node_with_its_reason(start_executable, value, name):
    ctrl = start_executable('sma_control', 'controller', '--ros-args', '-p', 'rig:=default',
                            '-p', value)
    assert ctrl.wait(timeout=60) == 2
    log = ctrl.read_log()
    assert f'parameter {name}' in log and 'Traceback' not in log, log


def test_the_real_time_knobs_are_in_force_or_refused_with_the_reason(start_executable):
    """cpu_affinity, fifo_priority and lock_memory (sma_ros.realtime), as the kernel sees the
    running controller: its CPUs, the scheduler of every thread, its locked memory; or, where
    the system refuses one (no CAP_SYS_NICE, no memlock limit), the reason in the log."""
    cpu = sorted(os.sched_getaffinity(0))[-1]
    ctrl = start_executable('sma_control', 'controller', '--ros-args', '-p', 'rig:=default',
                            '-p', f'cpu_affinity:=[{cpu}]', '-p', 'fifo_priority:=2',
                            '-p', 'lock_memory:=true')
    ctrl.wait_for_log(r'control at 500 Hz', timeout=60)
    log = ctrl.read_log()
    status = dict(line.split(':', 1) for line in
                  pathlib.Path(f'/proc/{ctrl.pid}/status').read_text().splitlines() if ':' in line)
    assert status['Cpus_allowed_list'].strip() == str(cpu), status['Cpus_allowed_list']
    policies = {os.sched_getscheduler(int(t)) for t in os.listdir(f'/proc/{ctrl.pid}/task')}
    if 'real time: fifo_priority 2:' in log:
        assert policies == {os.SCHED_OTHER}, log
    else:
        assert 'SCHED_FIFO priority 2' in log and policies == {os.SCHED_FIFO}, (policies, log)
    if 'real time: lock_memory:' in log:
        assert int(status['VmLck'].split()[0]) == 0, log
    else:
        assert int(status['VmLck'].split()[0]) > 50_000, status['VmLck']  # kB: the whole process


def _publish_samples(probe, seconds, theta=0.0, T=38.7, rate=500.0):
    """Samples from the test process for ``seconds`` on the steady clock."""
    pub = getattr(probe, '_pub', None) or probe.node.create_publisher(Sample, '/sma/sample', QOS)
    probe._pub = pub
    msg = Sample()
    msg.torque = math.nan
    end = time.monotonic() + seconds
    k = getattr(probe, '_k', 0)
    period = 1.0 / rate
    next_t = time.monotonic()
    while time.monotonic() < end:
        msg.sequence = k
        msg.theta = theta
        msg.temperature_a = msg.temperature_b = T
        msg.header.stamp = probe.node.get_clock().now().to_msg()
        pub.publish(msg)
        k += 1
        next_t += period
        delay = next_t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    probe._k = k


def _stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _run_publisher(pub):
    """Let a gated publisher (conftest ``gated_publisher``) publish its ``count`` samples at 500 Hz;
    (first stamp, last stamp, system time the last was sent) s: on a loaded machine the last
    is sent after its stamp, and only then do the samples stop.

    It publishes once both readers of /sma/sample, this test's probe and the controller, are
    matched, and once it is let: the samples are volatile, so a reader matched late misses
    the first of them (in a CI run the controller matched after the probe's match and the
    0.5 s settle, and saw none of the first run)."""
    out, err = pub.communicate('go\n', timeout=120)
    assert pub.returncode == 0, out + err
    _, n, first, last, sent = out.split()[-5:]
    assert int(n) == pub.count
    return int(first) * 1e-9, int(last) * 1e-9, int(sent) * 1e-9


def test_stale_and_invalid_samples_put_the_output_in_the_safe_state(start_executable, probe,
                                                                      gated_publisher):
    # both sample runs' publishers start up beside the controller, each gated until its turn
    runs = [gated_publisher(1000, '--linger', '0.2', '--subscribers', '2')
            for _ in range(2)]   # 2 s of samples each
    ctrl = start_executable('sma_control', 'controller', '--ros-args', '-p', 'law:=smc',
                            '-p', 'rig:=default', '-p', 'reference.kind:=sine',
                            '-p', f'reference.amplitude:={AMPLITUDE}')
    ctrl.wait_for_log(r'control at 500 Hz', timeout=60)
    probe.wait_matched(30)
    first1, last1, sent1 = _run_publisher(runs[0])  # 2 s of samples, then they stop
    time.sleep(0.5)
    first2, last2, _ = _run_publisher(runs[1])      # and come back (0.5 s later)
    time.sleep(0.5)
    limit = 25 * 0.002                                  # stale_periods (default) x period
    states = [m for _, m in probe.snapshot(probe.states)]
    commands = [m for _, m in probe.snapshot(probe.commands)]
    assert [c for c in commands if first1 <= _stamp(c) <= last1], (
        'commands while samples came', first1, last1, len(commands),
        [_stamp(c) for c in commands[:1] + commands[-1:]], len(states))
    gap = [s for s in states if sent1 + limit + 0.1 < _stamp(s) < first2]
    assert gap, 'states published during the gap'
    assert all(s.safe_state and 'stale' in s.reason and math.isnan(s.u) for s in gap), \
        [s.reason for s in gap if not s.safe_state][:3]
    assert not [c for c in commands if sent1 + limit + 0.1 < _stamp(c) < first2], \
        'no command during the gap'
    back = [s for s in states if first2 + 0.1 < _stamp(s) <= last2]
    assert back and sum(not s.safe_state for s in back) > 0.5 * len(back), 'the loop resumed'
    assert [c for c in commands if first2 < _stamp(c) <= last2 + 0.02], 'commands again'
    log = ctrl.read_log()
    assert 'safe state: stale' in log and 'resumed' in log
    # an invalid sample (NaN angle) is the safe state too, with the channel in the reason
    _publish_samples(probe, 0.3, theta=math.nan)
    probe.wait_for(lambda: any(s.safe_state and 'theta' in s.reason
                               for _, s in probe.snapshot(probe.states)), 10,
                   'a safe state naming theta')


def _fundamental_ratio(t, y, f, periods=3.0, amplitude=AMPLITUDE):
    stop = t[-1]
    mask = t >= stop - periods / f
    w = 2 * np.pi * f * t[mask]
    M = np.column_stack([np.sin(w), np.cos(w), np.ones_like(w)])
    (a, b, _), *_ = np.linalg.lstsq(M, y[mask], rcond=None)
    return math.hypot(a, b) / amplitude


def _in_process_ratio(f, law='smc', mode='position', rig=None):
    from sma_core.experiments.frequency_response import controller_point
    from sma_core.experiments.frequency_response import ControllerSpec
    from sma_core.experiments.frequency_response import Window
    from sma_core.model import Model
    from sma_core.rig import load_rig
    amplitude = AMPLITUDE if mode == 'position' else TORQUE_AMPLITUDE
    return controller_point(Model(load_rig(rig)), ControllerSpec(law, mode), amplitude, f,
                            window=Window(), seed=0).amplitude_ratio


FREQUENCY = 1.0  # Hz: near the cut-off, where the loop saturates (the demanding point)
TORQUE_AMPLITUDE = 0.0035


@pytest.mark.parametrize('law, mode, frequency', [('smc', 'position', FREQUENCY),
                                                  ('fl', 'torque', 0.6)])
def test_lockstep_frequency_point_matches_the_in_process_experiment(start_executable, law, mode,
                                                                     frequency):
    """Plant (sim time, lockstep) and controller (use_sim_time) over DDS: same ratio as in-process.

    The test reads /sma/sample only, and is matched to the plant before the controller
    starts the clock, so it gets every sample.
    """
    from sma_core.experiments.frequency_response import Window
    duration = Window().duration(frequency)
    rig = 'default' if mode == 'position' else 'torque'   # shipped rigs, by name
    amplitude = AMPLITUDE if mode == 'position' else TORQUE_AMPLITUDE
    rclpy.init()
    node = rclpy.create_node('sample_reader')
    rows = []
    sub = node.create_subscription(Sample, '/sma/sample', lambda m: rows.append(
        (_stamp(m), m.theta, m.torque)), QOS)
    try:
        start_executable('sma_plant', 'plant', '--ros-args', '-p', 'real_time:=false',
                         '-p', 'seed:=0', '-p', 'lockstep:=true', '-p', f'rig:={rig}')
        deadline = time.monotonic() + 60
        while sub.get_publisher_count() == 0 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert sub.get_publisher_count() > 0, 'the plant is publishing samples'
        start_executable('sma_control', 'controller', '--ros-args', '-p', 'use_sim_time:=true',
                         '-p', f'law:={law}', '-p', f'mode:={mode}', '-p', f'rig:={rig}',
                         '-p', 'reference.kind:=sine', '-p', f'reference.amplitude:={amplitude}',
                         '-p', f'reference.frequency:={frequency}', '-p', 'reference.start:=0.5')
        deadline = time.monotonic() + 300
        while (not rows or rows[-1][0] < duration - 1e-3) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    data = np.array([r for r in rows if r[0] < duration - 1e-9])
    assert data.size and np.all(np.diff(data[:, 0]) > 0), 'samples in order'
    assert len(data) == round(duration * 500), 'every sample'
    y = data[:, 1] if mode == 'position' else data[:, 2]
    over_ros = _fundamental_ratio(data[:, 0], y, frequency, amplitude=amplitude)
    in_process = _in_process_ratio(frequency, law, mode, rig)
    print(f'lockstep over DDS, {law} {mode} {frequency} Hz: ratio {over_ros:.4f}, '
          f'in-process {in_process:.4f}')
    assert over_ros == pytest.approx(in_process, rel=0.05)
    assert 0.5 < over_ros < 1.2   # a working loop, not two equally broken ones


@pytest.mark.slow
@pytest.mark.timing
def test_real_time_frequency_point_matches_the_in_process_experiment(start_executable):
    """Plant (real time) and controller (steady-clock timer) over DDS: ratio within 5 %.

    The test process reads only /sma/controller/state (the angle the controller used, the
    reference, the safe state, stamped on the system clock), as a Python reader of three
    500 Hz topics falls behind on a loaded 2-core machine.
    """
    from sma_core.experiments.frequency_response import Window
    w = Window()
    plant = start_executable('sma_plant', 'plant', '--ros-args', '-p', 'seed:=0')
    plant.wait_for_log(r'publishing /sma/sample', timeout=60)
    ctrl = start_executable('sma_control', 'controller', '--ros-args', '-p', 'law:=smc',
                            '-p', 'reference.kind:=sine', '-p', f'reference.amplitude:={AMPLITUDE}',
                            '-p', f'reference.frequency:={FREQUENCY}',
                            '-p', f'reference.start:={w.lead_in}')
    rclpy.init()
    node = rclpy.create_node('state_reader')
    rows = []
    node.create_subscription(ControllerState, '/sma/controller/state', lambda m: rows.append(
        (_stamp(m), m.reference, m.measured, m.safe_state)), QOS)
    try:
        ctrl.wait_for_log(r'control at 500 Hz', timeout=60)
        deadline = time.monotonic() + 90
        t0 = hi = None
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
            if t0 is None:
                started = [r[0] for r in rows[-50:] if r[1] != 0.0]
                if started:
                    t0 = next(r[0] for r in rows if r[1] != 0.0) - 1.0 / 500
                    hi = t0 + w.duration(FREQUENCY) - w.lead_in
            elif rows[-1][0] > hi + 0.05:
                break
        assert hi is not None and rows[-1][0] > hi, 'the run reached the end of its window'
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    lo = hi - w.measure_periods / FREQUENCY
    data = np.array([r for r in rows if lo <= r[0] < hi])
    over_ros = _fundamental_ratio(data[:, 0] - t0, data[:, 2], FREQUENCY)
    # the plant's default rig, which the controller takes from the plant's announcement
    from sma_core.bench import DEFAULT_RIG
    in_process = _in_process_ratio(FREQUENCY, rig=DEFAULT_RIG)
    print(f'real time over DDS: ratio {over_ros:.4f}, in-process {in_process:.4f}, '
          f'{len(data)} states in the window, load average {os.getloadavg()[0]:.1f}')
    # the loop at its rate: a state every period of the window (a few lost to the reader allowed)
    assert len(data) > 0.95 * 500 * w.measure_periods / FREQUENCY, 'the loop at its rate'
    assert not data[:, 3].any(), 'no safe state while measuring'
    assert over_ros == pytest.approx(in_process, rel=0.05)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_the_node_shuts_down_cleanly_on_sigint_and_sigterm(start_executable, sig):
    ctrl = start_executable('sma_control', 'controller', '--ros-args', '-p', 'rig:=default')
    ctrl.wait_for_log(r'control at 500 Hz', timeout=60)
    time.sleep(1.0)
    os.killpg(ctrl.pid, sig)
    assert ctrl.wait(timeout=20) == 0
    text = ctrl.read_log()
    assert 'Traceback' not in text, text


@pytest.mark.slow
def test_the_loop_is_timed_from_outside_with_no_instrumentation_in_the_node(tmp_path, ros_env):
    """sma-experiment loop-timing: plant, controller and recorder as processes; the loop's
    instants are its state messages' stamps in the recorder's bag, its CPU time the process's
    own. The product node has no timing parameter any more."""
    import json

    from sma_control.parameters import CONTROLLER
    assert not [p.name for p in CONTROLLER if 'timing' in p.name]
    out = subprocess.run([sys.executable, '-m', 'sma_core.cli.experiment', 'loop-timing',
                          '--duration', '3', '--executor', 'events', '--out', str(tmp_path)],
                         env=ros_env, capture_output=True, text=True, timeout=400)
    assert out.returncode == 0, out.stdout + out.stderr
    r = json.loads((tmp_path / 'loop_timing.json').read_text())['runs']['events']
    print(f"loop timing from outside: {r['callbacks']} states in {r['duration_s']:.2f} s, "
          f"{r['mean_rate_hz']:.1f} Hz, CPU {r['cpu_share']:.1%}, load {os.getloadavg()[0]:.1f}")
    assert r['callbacks'] > 0.3 * 500 * 3 and 2.5 < r['duration_s'] <= 3.01
    assert 0.0 < r['cpu_share'] < 2.0
    assert (tmp_path / 'states_events' / 'metadata.yaml').is_file()
    # Computed on arrival (trigger:=sample): a period reuses a sample only when the watchdog
    # computed, 2.5 periods or more after the previous one by the node's steady clock; a free
    # timer repeats at ~1 period. The stamps are read beside that clock, not at it (two reads),
    # so a preemption between them shifts a stamp: at load 3-4 one repeat came 2.2 periods
    # after its predecessor (2026-12-25). Halfway between the two, 1.75, tells them apart.
    with np.load(tmp_path / 'timing_events.npz') as z:
        t, q = z['times_s'], z['sample_sequence']
    repeat = np.flatnonzero(np.diff(q) == 0) + 1
    print(f"samples: {r['samples']}; latency: {r['command_latency']}")
    assert r['samples']['periods'] == t.size and r['samples']['backwards'] == 0
    assert np.all(t[repeat] - t[repeat - 1] > 1.75 * 0.002), np.diff(t)[repeat - 1]
    # The plant measured every command's latency: each named the sample it answered.
    lat = r['command_latency']
    assert lat['naming_no_sample'] == 0 and lat['commands'] > 0.9 * t.size
    assert 0.0 < lat['p50_ms'] < lat['max_ms']
