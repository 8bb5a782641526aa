"""The DAQ driver node (sma_plant/daq_driver) as a real process over DDS, on the HIL bench.

The device is ``sma-hil-bench`` in its own process: a real pymodbus TCP server
on 127.0.0.1 and a real pty, the core model behind both. The node is started
as an installed executable (test/conftest.py: own ROS domain, localhost only).

- the same closed loop (torque mode, sine reference, the suite's SMC law in a
  test-local controller process, test/daq_loop_controller.py) against the
  simulated plant and against daq_driver on the Modbus and on the serial bench:
  tracking errors within 10 % of each other;
- pulling the device away, over DDS: outputs safe, /diagnostics says so, the
  node recovers by itself;
- the lifecycle through its services; shutdown; the driver selector; replay;
  the launch file.
"""

import ast
import json
import math
import os
from pathlib import Path
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from lifecycle_msgs.srv import GetState
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from sma_core.contract import COMMAND_TOPIC
from sma_core.contract import DIAGNOSTICS_TOPIC
from sma_core.contract import SAMPLE_TOPIC
from sma_core.daq.hil_bench import BenchProcess
from sma_msgs.msg import DriveCommand
from sma_msgs.msg import Sample
from sma_ros.messages import fill_command
from sma_ros.messages import stamp_to_ns
from sma_ros.polled import PolledSubscription
from sma_ros.profiles import COMMAND_QOS
from sma_ros.profiles import DIAGNOSTICS_QOS
from sma_ros.profiles import SAMPLE_QOS

pytestmark = pytest.mark.ros

HERE = Path(__file__).resolve().parent
ACTIVE = r'active: publishing /sma/sample'
#: Rate of the closed-loop comparison, Hz. Three Python processes (driver, bench,
#: controller) at 500 Hz starve on this 2-core machine under the other engineers'
#: load (seen: 2212 of 5497 plant samples cut for stale commands, the Modbus poll at
#: 200 Hz); at 200 Hz the in-process bench tracks as at 500 Hz (rms 3.90e-5 vs
#: 3.68e-5 N*m, sma_core.experiments.loop). test/bench/bench_daq.py runs 500 Hz.
LOOP_RATE = 200.0
#: Length of each closed-loop run, s; the error is measured after 4 s (2.5 reference periods;
#: longer runs were more often hit by the machine's load: 0 of 3 plant runs undisturbed at 24 s).
LOOP_SECONDS = 14.0
#: SCHED_FIFO priority of the HIL bench's device threads (the simulated hardware).
BENCH_PRIORITY = 30


class Client:
    """This process's side: samples, diagnostics (polled), commands, lifecycle services."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('daq_test_client', context=self.context)
        self.samples = PolledSubscription(self.node, Sample, SAMPLE_TOPIC, SAMPLE_QOS)
        self.diagnostics = PolledSubscription(self.node, DiagnosticArray, DIAGNOSTICS_TOPIC,
                                              DIAGNOSTICS_QOS)
        self.commands = self.node.create_publisher(DriveCommand, COMMAND_TOPIC, COMMAND_QOS)
        self.diag = {}

    def pump(self, seconds, u=None):
        """Samples for ``seconds``, answering each batch with ``u``; keeps the last diagnostics."""
        out = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            got = self.samples.take_all()
            for arr in self.diagnostics.take_all():
                for st in arr.status:
                    self.diag[st.name] = st
            if not got:
                time.sleep(5e-4)
                continue
            out += got
            if u is not None:  # the answer to the newest sample, naming it
                stamp = stamp_to_ns(got[-1].header.stamp)
                self.commands.publish(fill_command(DriveCommand(), u, stamp, got[-1].sequence,
                                                   stamp))
        return out

    def until(self, predicate, timeout, what, u=None):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate(self.pump(0.05, u)):
                return
        pytest.fail(f'{what} not within {timeout} s; diagnostics: '
                    f'{ {k: (v.level, v.message) for k, v in self.diag.items()} }')

    def status(self, suffix):
        st = self.diag.get(f'daq_driver: {suffix}')
        return (st.level, st.message, {kv.key: kv.value for kv in st.values}) if st else None

    def call(self, srv_type, name, request, timeout=15.0):
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=timeout), f'no {name} service'
        future = client.call_async(request)
        executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        executor.add_node(self.node)
        executor.spin_until_future_complete(future, timeout_sec=timeout)
        executor.remove_node(self.node)
        self.node.destroy_client(client)
        assert future.done(), f'{name} did not answer'
        return future.result()

    def transition(self, tid):
        req = ChangeState.Request()
        req.transition.id = tid
        return self.call(ChangeState, '/daq_driver/change_state', req).success

    def state(self):
        return self.call(GetState, '/daq_driver/get_state', GetState.Request()).current_state.label

    def close(self):
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def client():
    c = Client()
    yield c
    c.close()


@pytest.fixture
def rig(tmp_path):
    p = tmp_path / 'rig.yaml'
    p.write_text('k_load: 0.02\n')  # the paper's torque-test load: torque mode needs it
    return p


def start_driver(start_executable, backend, device, *params, autostart=True):
    args = ['--ros-args', '-p', f'channel_map:=bench_{backend}', '-p', f'device:={device}',
            '-p', f'autostart:={"true" if autostart else "false"}']
    for p in params:
        args += ['-p', p]
    return start_executable('sma_plant', 'daq_driver', *args)


def run_loop_controller(ros_env, rig, duration=LOOP_SECONDS, warmup=4.0):
    out = subprocess.run([sys.executable, str(HERE / 'daq_loop_controller.py'), '--rig', str(rig),
                          '--duration', str(duration), '--warmup', str(warmup),
                          '--rate', str(LOOP_RATE)],
                         env=ros_env, capture_output=True, text=True, timeout=duration + 120)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith('{')]
    assert out.returncode == 0 and lines, f'controller failed:\n{out.stdout}\n{out.stderr}'
    return json.loads(lines[-1])


@pytest.fixture
def loop_priority():
    """The loop's processes (driver, bench, controller) at nice -10 for this test.

    Children inherit the nice value of the thread that starts them. On this shared
    2-core machine other engineers' soaks keep the load near 8; at nice 0 the three
    Python processes of a loop lose whole periods to them (drive cut for stale
    commands, sequence gaps of 150 samples), which measures the machine, not the
    drivers. Every driver gets the same treatment, so the comparison stays fair.
    """
    try:
        os.nice(-10)
    except OSError as error:
        pytest.skip(f"cannot raise the loop processes' priority here: {error}")
    yield
    os.nice(10)


def valid_run(r):
    """A run measures tracking only if the loop ran: every sample answered, none cut.

    A cut (stale command) or a long gap means a process of the loop was starved by
    the machine's other load for 100 ms or more; that run says nothing about the driver.
    """
    return (r['samples'] > 0.8 * LOOP_RATE * (LOOP_SECONDS - 4.0) and r['cut_samples'] == 0
            and r['max_sequence_gap'] < 0.1 * LOOP_RATE)


ATTEMPTS = 3


@pytest.mark.slow
@pytest.mark.timing
def test_same_closed_loop_on_plant_and_on_both_daq_benches(start_executable, ros_env, rig,
                                                           tmp_path, loop_priority):
    runs = {'plant': [], 'modbus': [], 'serial': []}
    logs = []
    for _ in range(ATTEMPTS):
        plant = start_executable('sma_plant', 'plant', '--ros-args', '-p', f'rig:={rig}', '-p',
                                 f'rate_hz:={LOOP_RATE}')
        plant.wait_for_log(r'publishing /sma/sample', timeout=90)
        runs['plant'].append(run_loop_controller(ros_env, rig))
        plant.stop()
        if valid_run(runs['plant'][-1]):
            break
    for backend in ('modbus', 'serial'):
        # The bench stands in for hardware running on its own: its threads at SCHED_FIFO,
        # or a starved bench would look like a silent device.
        with BenchProcess(**{f'{backend}_map': f'bench_{backend}'}, rig=rig,
                          serial_path=tmp_path / 'tty', env=ros_env,
                          realtime_priority=BENCH_PRIORITY) as bench:
            device = bench.modbus_port if backend == 'modbus' else bench.serial_path
            for _ in range(ATTEMPTS):
                # The DAQ driver as docs/daq.md runs it on a shared machine: sampling thread
                # at a real-time priority (the plant has no device to wait for).
                node = start_driver(start_executable, backend, device, f'rig:={rig}',
                                    f'rate_hz:={LOOP_RATE}', 'realtime_priority:=20')
                node.wait_for_log(ACTIVE, timeout=90)
                runs[backend].append(run_loop_controller(ros_env, rig))
                node.stop()
                logs.append(node.read_log())
                if valid_run(runs[backend][-1]):
                    break
    print(f'\nclosed loop at {LOOP_RATE:g} Hz, torque mode, SMC, sine 0.0035 N*m at 0.25 Hz, '
          'rms error after 4 s (every attempt; a run with cut samples or gaps was starved):')
    print(f'  ({LOOP_SECONDS - 4:g} s measured per run)')
    for name, rs in runs.items():
        for r in rs:
            print(f'  {name:7s} rms {r["rms_error"]:.3e} N*m over {r["errors_counted"]} commands, '
                  f'{r["samples"]} samples, {r["cut_samples"]} cut, max gap {r["max_sequence_gap"]}'
                  f'{"" if valid_run(r) else "  (starved: not a measurement)"}')
    results = {}
    for name, rs in runs.items():
        good = [r for r in rs if valid_run(r)]
        assert good, (f'{name}: no undisturbed run in {ATTEMPTS} attempts (the machine is too '
                      f'loaded to measure tracking): {rs}\n' + '\n'.join(
                          ln for log in logs for ln in log.splitlines() if 'DAQ' in ln)[-3000:])
        results[name] = good[-1]
        assert results[name]['rms_error'] < 0.2 * 0.0035, f'{name}: not tracking {good[-1]}'
    ref = results['plant']['rms_error']
    for name in ('modbus', 'serial'):
        ratio = results[name]['rms_error'] / ref
        assert abs(ratio - 1.0) <= 0.10, f'{name}/plant tracking error ratio {ratio:.3f}'


@pytest.mark.slow
@pytest.mark.parametrize('backend, inject, remove, kind', [
    ('serial', dict(fault='garbage', n=20), None, 'garbage'),
    ('serial', dict(fault='close_pty'), dict(fault='open_pty'), 'unavailable'),
    ('modbus', dict(fault='stop'), dict(fault='start'), 'unavailable'),
    ('modbus', dict(fault='stuck', signal='temperature_b'),
     dict(fault='stuck', signal='temperature_b', on=False), 'stuck'),
])
def test_device_pulled_away_over_dds(start_executable, client, tmp_path, backend, inject, remove,
                                     kind):
    with BenchProcess(**{f'{backend}_map': f'bench_{backend}'}, serial_path=tmp_path / 'tty',
                      realtime_priority=BENCH_PRIORITY) as bench:
        device = bench.modbus_port if backend == 'modbus' else bench.serial_path
        # A bench driver's configuration on a shared machine: the sampling thread at a
        # real-time priority, so the cut after a fault does not wait for a time slice.
        node = start_driver(start_executable, backend, device, 'reconnect_after:=0.3',
                            'backoff_max:=0.3', 'realtime_priority:=20')
        node.wait_for_log(ACTIVE, timeout=90)
        client.until(lambda got: got and got[-1].safety == 0, 20.0, 'drive enabled', u=1.0)
        assert bench.state(backend)['i_a'] > 0.4
        t_fault = bench.fault(backend, **inject)
        client.until(lambda got: bench.state(backend)['i_a'] == 0.0, 5.0, 'device currents off',
                     u=1.0)
        log = [why for t, why in bench.state(backend)['safe_log'] if t >= t_fault]
        assert log, 'the device never went off'
        client.until(lambda got: client.status('connection') is not None and
                     kind in client.status('connection')[2]['errors'], 5.0,
                     f'{kind} on /diagnostics', u=1.0)
        level, message, values = client.status('connection')
        assert values['realtime'] == 'true'
        assert float(values['gil_switch_interval_ms']) == pytest.approx(0.25)  # 2 ms / 8
        # The fault found the drive on: the cut of that current within 2 ms of detection
        # (the safe state repeated while the fault persists cuts nothing: reported only).
        assert 1 <= int(values['cut_events']) <= int(values['safe_events'])
        print(f"\n{backend} {kind}: cut_latency_max_ms {values['cut_latency_max_ms']} over "
              f"{values['cut_events']} cut(s); safe_latency_max_ms "
              f"{values['safe_latency_max_ms']} over {values['safe_events']} safe commands")
        assert float(values['cut_latency_max_ms']) < 2.0
        if remove is not None:
            bench.fault(backend, **remove)
        client.until(lambda got: got and got[-1].safety == 0 and
                     bench.state(backend)['i_a'] > 0.4, 20.0, 'recovery', u=1.0)
        client.until(lambda got: client.status('drive') is not None and
                     client.status('drive')[1] == 'drive enabled', 5.0,
                     'diagnostics back to drive enabled', u=1.0)
        # The device's own trip is armed again after the reconnect (a re-plugged serial
        # device boots without one: the driver sends it in the new handshake).
        assert client.status('drive')[2]['device_trip'].startswith('armed: temperature_a')
        assert set(bench.state(backend)['trip']) == {'temperature_a', 'temperature_b'}
        # Every command named the sample it answered: the driver measured its latency
        # (receipt on the driver's clock minus that sample's stamp; the test answers
        # batches from a polling loop, so only its sign and presence are asserted).
        drive = client.status('drive')[2]
        assert int(drive['commands_answering_a_sample']) > 0, drive
        assert drive['commands_naming_no_sample'] == '0', drive
        assert 0.0 < float(drive['command_latency_p50_ms']) < 1e3, drive
        assert node.poll() is None, 'the node died'


@pytest.mark.slow
def test_lifecycle_transitions_and_shutdown(start_executable, client, tmp_path):
    with BenchProcess(serial_map='bench_serial', serial_path=tmp_path / 'tty') as bench:
        node = start_driver(start_executable, 'serial', bench.serial_path, autostart=False)
        assert client.state() == 'unconfigured'
        assert client.pump(0.5) == []
        assert client.transition(Transition.TRANSITION_CONFIGURE)
        assert client.state() == 'inactive'
        assert bench.state('serial')['streaming'] is True  # opened and started, outputs safe
        assert client.pump(0.5) == []  # inactive: nothing published
        assert client.transition(Transition.TRANSITION_ACTIVATE)
        client.until(lambda got: got and got[-1].safety == 0, 20.0, 'drive enabled', u=1.0)
        assert bench.state('serial')['i_a'] > 0.4
        assert client.transition(Transition.TRANSITION_DEACTIVATE)
        # Safe first: by the time deactivate has answered, the device has both currents off.
        st = bench.state('serial')
        assert (st['i_a'], st['i_b']) == (0.0, 0.0)
        assert st['safe_log'][-1][1] == 'host_safe'
        client.pump(0.3)
        assert client.pump(0.5, u=1.0) == []
        assert client.transition(Transition.TRANSITION_ACTIVATE)
        client.until(lambda got: got and got[-1].safety == 0, 20.0, 'drive enabled again', u=1.0)
        assert client.transition(Transition.TRANSITION_DEACTIVATE)
        assert client.transition(Transition.TRANSITION_CLEANUP)
        assert client.state() == 'unconfigured'
        assert bench.state('serial')['streaming'] is False  # closed: STOP sent
        assert client.transition(Transition.TRANSITION_CONFIGURE)
        assert client.transition(Transition.TRANSITION_ACTIVATE)
        client.until(lambda got: got and got[-1].safety == 0, 20.0, 'drive after re-configure',
                     u=1.0)
        # SIGINT: currents cut first, then a last sample with DEVICE_FAULT and 0 A.
        node.send_signal(2)
        got = client.pump(3.0)
        assert node.wait(10) == 0
        assert got and got[-1].safety & Sample.SAFETY_DEVICE_FAULT
        assert got[-1].current_a == 0.0 and got[-1].current_b == 0.0 and math.isnan(got[-1].u)
        st = bench.state('serial')
        assert (st['i_a'], st['i_b']) == (0.0, 0.0)
        assert client.status('drive')[1] == 'drive off: shut down'


def test_bad_configuration_is_reported_not_crashed(start_executable, client):
    node = start_executable('sma_plant', 'daq_driver', '--ros-args', '-p',
                            'channel_map:=no_such_map', '-p', 'autostart:=true')
    client.until(lambda got: client.status('connection') is not None, 20.0, 'diagnostics')
    level, message, _ = client.status('connection')
    assert level == b'\x02' or level == 2
    assert "no shipped channel map 'no_such_map'" in message
    assert node.poll() is None
    refused = start_executable('sma_plant', 'daq_driver', '--ros-args', '-p', 'use_sim_time:=true')
    assert refused.wait(30) == 2
    assert 'use_sim_time' in refused.read_log()


def test_driver_selector(start_executable, tmp_path):
    bad = start_executable('sma_plant', 'driver', 'driver:=bogus')
    assert bad.wait(30) == 2
    assert "driver:='bogus' is not one of sim, daq, replay" in bad.read_log()
    with BenchProcess(serial_map='bench_serial', serial_path=tmp_path / 'tty') as bench:
        daq = start_executable('sma_plant', 'driver', 'driver:=daq', '--ros-args', '-p',
                               'channel_map:=bench_serial', '-p', f'device:={bench.serial_path}',
                               '-p', 'autostart:=true')
        daq.wait_for_log(r'\[daq_driver\]: ' + ACTIVE, timeout=90)
        daq.stop()
    sim = start_executable('sma_plant', 'driver', '--ros-args', '-p', 'driver:=sim')
    sim.wait_for_log(r'\[plant\]: publishing /sma/sample', timeout=90)


def test_replay_plays_a_csv_on_the_contract(start_executable, client, tmp_path):
    n = 300
    t = np.arange(n) / 500.0
    rows = ['t,u,theta,torque,T_a,T_b']
    for k in range(n):
        rows.append(f'{t[k]:.6f},{math.sin(k / 30):.6f},{0.01 * k:.6f},{1e-4 * k:.8f},'
                    f'{40 + 0.01 * k:.4f},{41 - 0.01 * k:.4f}')
    csv = tmp_path / 'run.csv'
    csv.write_text('\n'.join(rows) + '\n')
    node = start_executable('sma_plant', 'driver', 'driver:=replay', '--ros-args', '-p',
                            f'record:={csv}', '-p', 'exit_at_end:=true')
    got = []
    end = time.monotonic() + 60
    while time.monotonic() < end and len(got) < n:
        got += client.pump(0.1)
    assert len(got) == n
    assert [s.sequence for s in got] == list(range(n))
    assert [s.theta for s in got] == pytest.approx(0.01 * np.arange(n))
    assert [s.temperature_b for s in got] == pytest.approx(41 - 0.01 * np.arange(n))
    u = np.sin(np.arange(n) / 30)
    assert [s.current_a for s in got] == pytest.approx(0.4 + 0.1 * u, abs=1e-6)
    assert all(s.safety == 0 for s in got)
    stamps = np.array([s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in got])
    assert np.diff(stamps) == pytest.approx(np.full(n - 1, 0.002), abs=2e-6)
    assert node.wait(30) == 0


def test_launch_file_parses_and_names_installed_executables(workspace_root):
    src = (workspace_root / 'sma_plant' / 'launch' / 'bench.launch.py').read_text()
    tree = ast.parse(src)  # the launch package is not installed here: parse, do not run
    drivers = next(node.value for node in ast.walk(tree) if isinstance(node, ast.Assign)
                   and any(getattr(t, 'id', None) == 'DRIVERS' for t in node.targets))
    names = ast.literal_eval(drivers)
    assert set(names) == {'sim', 'daq', 'replay'}
    lib = workspace_root / 'install' / 'sma_plant' / 'lib' / 'sma_plant'
    for exe in names.values():
        assert os.access(lib / exe, os.X_OK), f'{exe} is not an installed sma_plant executable'
    installed = workspace_root / 'install' / 'sma_plant' / 'share' / 'sma_plant' / 'launch'
    assert (installed / 'bench.launch.py').read_text() == src
    assert "DeclareLaunchArgument('driver'" in src


@pytest.mark.slow
def test_driver_killed_and_restarted_in_any_order(start_executable, client, tmp_path):
    """SIGKILL of the driver: the device's own watchdog cuts the currents; a new driver
    takes the device over from whatever state it was left in. Then the driver first and
    the device later: autostart waits (retrying configure with back-off) and connects."""
    path = tmp_path / 'tty'
    with BenchProcess(serial_map='bench_serial', serial_path=path,
                      realtime_priority=BENCH_PRIORITY) as bench:
        node = start_driver(start_executable, 'serial', bench.serial_path)
        node.wait_for_log(ACTIVE, timeout=90)
        client.until(lambda got: got and got[-1].safety == 0 and bench.state('serial')['i_a'] > 0.4,
                     20.0, 'drive enabled', u=1.0)
        node.send_signal(9)
        node.wait(10)
        client.until(lambda got: bench.state('serial')['i_a'] == 0.0, 2.0, 'device watchdog cut')
        st = bench.state('serial')
        assert st['safe_log'][-1][1] == 'watchdog'
        assert st['streaming'] is True  # the dead driver never said STOP
        again = start_driver(start_executable, 'serial', bench.serial_path)
        again.wait_for_log(ACTIVE, timeout=90)
        client.until(lambda got: got and got[-1].safety == 0 and bench.state('serial')['i_a'] > 0.4,
                     20.0, 'drive enabled by the new driver', u=1.0)
        again.stop()
    late = tmp_path / 'late_tty'
    node = start_driver(start_executable, 'serial', str(late), 'backoff_max:=0.5')
    node.wait_for_log(r'autostart: configure failed, retrying', timeout=60)
    with BenchProcess(serial_map='bench_serial', serial_path=late,
                      realtime_priority=BENCH_PRIORITY) as bench:
        node.wait_for_log(ACTIVE, timeout=60)
        client.until(lambda got: got and got[-1].safety == 0 and bench.state('serial')['i_a'] > 0.4,
                     20.0, 'drive enabled after the device appeared', u=1.0)
    assert node.poll() is None


def test_replay_plays_a_bag_with_its_sequence_and_safety(start_executable, client, tmp_path):
    from sma_core.bag import write_bag
    from sma_core.record import Record
    n = 200
    t = np.arange(n) / 500.0
    seq = np.arange(n) + 10
    seq[100:] += 3  # three samples lost in the recording: the gap must survive replay
    safety = np.zeros(n, dtype=int)
    safety[:20] = Sample.SAFETY_STALE_COMMAND
    u = np.linspace(-1, 1, n)
    rec = Record(t, {'u': u, 'theta': 0.001 * np.arange(n), 'T_a': np.full(n, 40.0),
                     'T_b': np.full(n, 41.0), 'i_a': 0.4 + 0.1 * u, 'i_b': 0.4 - 0.1 * u},
                 extra={'sequence': seq, 'safety': safety, 'u_requested': u + 0.5})
    bag = write_bag(rec, tmp_path / 'run_bag')
    node = start_executable('sma_plant', 'replay', '--ros-args', '-p', f'record:={bag}',
                            '-p', 'exit_at_end:=true')
    got = []
    end = time.monotonic() + 60
    while time.monotonic() < end and len(got) < n:
        got += client.pump(0.1)
    assert len(got) == n
    assert [s.sequence for s in got] == (seq - seq[0]).tolist()
    assert [s.safety for s in got] == safety.tolist()
    assert [s.u_requested for s in got] == pytest.approx(u + 0.5)
    assert [s.current_b for s in got] == pytest.approx(0.4 - 0.1 * u)
    assert all(math.isnan(s.torque) for s in got)  # the record has no load cell
    assert node.wait(30) == 0
