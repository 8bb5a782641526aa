"""The recorder node as a real process over real DDS (issue 4 item 1, issue 6 item 3).

A test publisher process sends a known number of sma_msgs/Sample at 500 Hz;
the bag read back must hold every one of them (sequence 0..N-1, none twice),
be readable by rosbags, and be finalised by SIGINT or SIGTERM; after a SIGKILL
the chunks completed before it must still read back as an exact prefix.
"""

from pathlib import Path
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.ros

HERE = Path(__file__).resolve().parent
RATE = 500.0
#: Seconds of the sine the command source plays in the closed-loop test (it was 8 s; 4 s is
#: 2000 samples, four 1 s chunks of the bag, two periods of the 0.5 Hz sine).
LOOP_SECONDS = 4.0


@pytest.fixture
def publisher(gated_publisher):
    """``publisher(count, *extra)``: conftest's ``gated_publisher`` at this file's rate: it
    starts up and waits for the recorder while the test starts the recorder, and publishes
    only once ``_go`` lets it (after the recorder says it is recording)."""
    return lambda count, *extra, **kw: gated_publisher(count, '--rate', RATE, *extra, **kw)


def _published(out):
    m = re.search(r'published (\d+) (\d+) (\d+)', out)
    assert m, out
    return int(m.group(1)), int(m.group(2)), int(m.group(3))


def _go(pub):
    """Let a gated publisher (fixture ``publisher``) publish and run to the end; returns how
    many it published and its first and last stamps."""
    out, err = pub.communicate('go\n', timeout=120)
    assert pub.returncode == 0, out + err
    return _published(out)


def _publish(ros_env, count, cwd, *extra):
    """Start the test publisher now and run it to the end (ungated: for a test whose recorder
    must start with no publisher, test_recorder_bag_format); as ``_go``."""
    out = subprocess.run([sys.executable, str(HERE / 'sample_publisher.py'), '--count', str(count),
                          '--rate', str(RATE), *extra], env=ros_env, cwd=cwd,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    return _published(out.stdout)


def _start_recorder(start_executable, bag, *params):
    args = ['--ros-args', '-p', 'autostart:=true', '-p', f'bag_path:={bag}',
            '-p', 'stats_period:=2.0']
    for p in params:
        args += ['-p', p]
    proc = start_executable('sma_identification', 'recorder', *args)
    proc.wait_for_log(r'recording to', timeout=30)
    return proc


def _signal_and_wait(proc, sig, timeout=20):
    proc.send_signal(sig)
    return proc.wait(timeout)


def _check_finalised(bag, published):
    from rosbags.rosbag2 import Reader
    from sma_core.bag import read_bag
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    topics = {t['topic_metadata']['name']: t['message_count'] for t in meta['topics_with_message_count']}
    assert topics['/sma/sample'] == published
    assert meta['message_count'] == sum(topics.values())
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['custom_data']['sma.dropped'] == '0'
    with Reader(bag) as reader:
        counted = sum(1 for c, _, _ in reader.messages() if c.topic == '/sma/sample')
    assert counted == published
    rec = read_bag(bag, on_gap='split')
    assert np.array_equal(rec['sequence'], np.arange(published)), 'every sample exactly once'
    assert np.array_equal(rec['theta'], 1e-3 * np.arange(published))
    assert not rec.has('torque')
    return rec


def test_records_every_sample_and_sigint_finalises(start_executable, publisher, tmp_path):
    bag = tmp_path / 'bag_sigint'
    pub = publisher(2500)   # 5 s at 500 Hz: five of the recorder's 1 s chunks (it was 10 s)
    rec_proc = _start_recorder(start_executable, bag)
    published, first_ns, last_ns = _go(pub)
    assert published == 2500
    assert _signal_and_wait(rec_proc, signal.SIGINT) == 0
    rec = _check_finalised(bag, published)
    assert rec.meta['t0_ns'] == first_ns
    assert rec.t[-1] == pytest.approx((last_ns - first_ns) * 1e-9)
    assert 'dropped 0' in rec_proc.read_log()


def test_sigterm_finalises(start_executable, publisher, tmp_path):
    bag = tmp_path / 'bag_sigterm'
    pub = publisher(1000, '--linger', '0.5')
    rec_proc = _start_recorder(start_executable, bag)
    published, _, _ = _go(pub)
    assert _signal_and_wait(rec_proc, signal.SIGTERM) == 0
    _check_finalised(bag, published)


def test_sigkill_keeps_completed_chunks(start_executable, publisher, tmp_path, favour):
    """Kill the recorder mid-stream: what survives is an exact prefix and ends
    no more than one chunk (1 s) plus delivery slack before the kill. The recorder and the
    publisher run favoured (conftest ``favour``): at load 11 and nice 0 the writer fell
    2.7-4 s behind the publisher, a lag the kill loses with the chunk."""
    from sma_core.bag import bag_message_counts
    from sma_core.bag import read_bag
    bag = tmp_path / 'bag_sigkill'
    pub = favour(publisher(4000, '--linger', '0.5', stderr=subprocess.STDOUT))
    rec_proc = favour(_start_recorder(start_executable, bag, 'chunk_seconds:=1.0'))
    pub.stdin.write('go\n')
    pub.stdin.flush()
    rec_proc.wait_for_log(r'/sma/sample [1-9]\d{3}', timeout=60)   # >= 1000 written
    time.sleep(1.5)
    kill_ns = time.time_ns()
    rec_proc.send_signal(signal.SIGKILL)
    rec_proc.wait(10)
    out, _ = pub.communicate(timeout=60)
    assert 'published 4000' in out, out
    assert not (bag / 'metadata.yaml').exists()
    with pytest.warns(Warning):
        rec = read_bag(bag, on_gap='split')
    n = len(rec)
    assert n >= 1000
    assert np.array_equal(rec['sequence'], np.arange(n)), 'survivors are an exact prefix'
    last_ns = rec.meta['t0_ns'] + int(round(rec.t[-1] * 1e9))
    lost_s = (kill_ns - last_ns) * 1e-9
    print(f'SIGKILL: {n} samples survived, the last {lost_s:.3f} s before the kill lost')
    assert lost_s < 1.0 + 0.5, f'{lost_s:.3f} s lost: more than one 1 s chunk'
    assert bag_message_counts(bag)['/sma/sample'] == n


def test_sigkill_after_idle_loses_nothing(start_executable, publisher, tmp_path):
    """With no message for a chunk's time the writer puts the pending chunk on
    disk, so a recorder killed after the stream stopped loses nothing."""
    from sma_core.bag import read_bag
    bag = tmp_path / 'bag_idle'
    pub = publisher(1500, '--linger', '2.5')
    rec_proc = _start_recorder(start_executable, bag, 'chunk_seconds:=1.0')
    published, _, _ = _go(pub)
    rec_proc.send_signal(signal.SIGKILL)
    rec_proc.wait(10)
    with pytest.warns(Warning):
        rec = read_bag(bag, on_gap='split')
    assert np.array_equal(rec['sequence'], np.arange(published))


def test_services_start_stop_csv_and_fit(start_executable, ros_env, tmp_path):
    """~/start, ~/stop (with write_csv) over real service calls, then the ~/fit action of the
    last recording (an empty goal path); feedback and cancel: test_fit_action_process."""
    out_dir = tmp_path / 'recs'
    rec_proc = start_executable('sma_identification', 'recorder', '--ros-args',
                                '-p', f'output_dir:={out_dir}', '-p', 'write_csv:=true')
    rec_proc.wait_for_log(r'subscribed to', timeout=30)
    client = subprocess.run([sys.executable, '-c', SERVICE_CLIENT, str(HERE / 'sample_publisher.py')],
                            env=ros_env, cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert client.returncode == 0, client.stdout + client.stderr
    lines = dict(line.split('=', 1) for line in client.stdout.splitlines() if '=' in line)
    assert lines['start_again'].startswith('False'), 'a second start while recording is refused'
    assert lines['stop_success'] == 'True'
    assert int(lines['messages']) == int(lines['samples']) == 800 and lines['dropped'] == '0'
    bag = Path(lines['path'])
    assert bag.parent == out_dir and (bag / 'metadata.yaml').exists()
    from sma_core.record import read_csv
    rec = read_csv(lines['csv_path'], on_gap='split')
    assert len(rec) == int(lines['samples'])
    assert np.array_equal(rec['sequence'], np.arange(len(rec)))
    assert lines['stop_again'] == 'False'
    try:
        import sma_core.identify.api  # noqa: F401
        available = True
    except ImportError:
        available = False
    assert lines['bad_mode'].startswith('ABORTED False') and 'mode' in lines['bad_mode']
    if available:
        assert lines['fit_status'] == 'SUCCEEDED', lines['fit_message']
        assert lines['fit_success'] == 'True', lines['fit_message']
        report = Path(lines['report_path'])
        assert report == Path(str(bag) + '_fit') and (report / 'report.json').exists()
        import json
        base = json.loads((report / 'report.json').read_text())['baseline']
        assert lines['summary_report'] == str(report) and lines['summary_record'] == str(bag)
        assert lines['summary_params'].split(',') == list(base['parameters'])
        assert lines['summary_channels'].split(',') == list(base['fit_percent'])
    else:
        assert lines['fit_success'] == 'False'
        assert lines['fit_message'].startswith('not available')


#: The start of each client script: a node, call(srv, name, request) and
#: fit(goal) -> (status, result) of the recorder's ~/fit action (sma_ros.actions.send_goal).
CLIENT_PRELUDE = r"""
import rclpy
from sma_msgs.action import FitRecording
from sma_ros.actions import send_goal
rclpy.init()
node = rclpy.create_node('recorder_client')
def fit(**goal):
    return send_goal(node, FitRecording, '/recorder/fit', FitRecording.Goal(**goal))
def call(srv, name, req, timeout=120):
    cli = node.create_client(srv, name)
    assert cli.wait_for_service(timeout_sec=30), name
    fut = cli.call_async(req)
    rclpy.spin_until_future_complete(node, fut, timeout_sec=timeout)
    assert fut.done(), name
    return fut.result()
"""

SERVICE_CLIENT = CLIENT_PRELUDE + r"""
import subprocess, sys, time
from sma_msgs.srv import StartRecording, StopRecording
# the publisher starts up beside the service calls; it publishes once the recording started
pub = subprocess.Popen([sys.executable, sys.argv[1], '--count', '800', '--rate', '500',
                        '--linger', '0.5', '--go-on-stdin'], stdin=subprocess.PIPE,
                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
r = call(StartRecording, '/recorder/start', StartRecording.Request())
assert r.success, r.message
r2 = call(StartRecording, '/recorder/start', StartRecording.Request())
print(f'start_again={r2.success} {r2.message}')
pub_out, _ = pub.communicate('go\n', timeout=60)
print(pub_out.strip())
samples = int(pub_out.split()[1])
s = call(StopRecording, '/recorder/stop', StopRecording.Request())
print(f'stop_success={s.success}'); print(f'path={s.path}'); print(f'csv_path={s.csv_path}')
print(f'messages={s.messages}'); print(f'dropped={s.dropped}'); print(f'samples={samples}')
print(f'stop_message={s.message}')
s2 = call(StopRecording, '/recorder/stop', StopRecording.Request())
print(f'stop_again={s2.success}')
status, bad = fit(mode='guess')
print(f'bad_mode={status} {bad.success} {bad.message}')
status, f = fit(mode='fit')
print(f'fit_status={status}')
print(f'fit_success={f.success}'); print(f'fit_message={f.message}'); print(f'report_path={f.report_path}')
if f.success:
    from rclpy.qos import QoSProfile, DurabilityPolicy, ReliabilityPolicy
    from sma_msgs.msg import FitSummary
    got = []
    node.create_subscription(FitSummary, '/sma/identification/summary', got.append,
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    end = time.monotonic() + 30
    while not got and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    if got:
        m = got[0]
        print(f'summary_record={m.record}'); print(f'summary_report={m.report_path}')
        print(f'summary_params={",".join(m.parameter_names)}')
        print(f'summary_channels={",".join(m.channels)}')
"""


def test_records_the_simulated_plant_in_closed_loop(start_executable, tmp_path):
    """plant (500 Hz) + command_source (a sine) + recorder, and a reader in this process
    keeping its own copy of the samples it gets: the bag holds a gap-free run of the plant's
    sequence numbers, every sample the reader got is in it with the same values, the
    commands are in it (each stamped with a recorded sample's stamp), and it loads into a
    Record."""
    import threading

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sma_core.bag import read_bag
    from sma_msgs.msg import Sample
    from sma_ros.profiles import SAMPLE_QOS
    bag = tmp_path / 'bag_plant'
    rec_proc = _start_recorder(start_executable, bag)
    plant = start_executable('sma_plant', 'plant')
    # The claim below is about samples the recorder could hear: start the command source
    # once the recorder has matched the plant (discovery can take seconds).
    rec_proc.wait_for_log(r'first message on /sma/sample', timeout=60)
    rclpy.init()
    node = rclpy.create_node('sample_copy')
    got = []
    node.create_subscription(Sample, 'sma/sample', lambda m: got.append(
        (m.sequence, m.theta, m.current_a)), SAMPLE_QOS)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        # ... and once this reader hears the plant too: its discovery can also take seconds
        # (a fresh-clone CI run, 2026-12-24: the reader's first sample came 6.7 s into the
        # plant's run, so it heard 1 287 samples of the then 8 s profile)
        deadline = time.monotonic() + 60
        while not got:
            assert time.monotonic() < deadline, 'the reader never heard the plant'
            time.sleep(0.05)
        source = start_executable('sma_control', 'command_source', '--ros-args',
                                  '-p', 'profile:=sine', '-p', f'duration:={LOOP_SECONDS}',
                                  '-p', 'amplitude:=3.0', '-p', 'frequency:=0.5')
        assert source.wait(120) == 0, source.read_log()
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    plant.stop()
    assert _signal_and_wait(rec_proc, signal.SIGINT) == 0
    rec = read_bag(bag, on_gap='split')
    seq = np.asarray(rec['sequence'], dtype=np.int64)
    assert np.array_equal(seq, np.arange(seq[0], seq[0] + len(seq))), 'a sample of the plant is missing'
    assert len(rec.segments) == 1, 'plant stamps are exactly periodic: no gap'
    assert rec.sample_period == pytest.approx(1 / RATE, rel=1e-6)
    copy = np.array(got)
    assert len(copy) >= 0.5 * LOOP_SECONDS * RATE
    k = np.searchsorted(seq, copy[:, 0].astype(np.int64))
    assert np.array_equal(seq[k], copy[:, 0].astype(np.int64))
    assert np.array_equal(rec['theta'][k], copy[:, 1])
    assert np.array_equal(rec['i_a'][k], copy[:, 2])
    # The command source answers the latest waiting sample, stamped with its stamp:
    # every recorded command's stamp is one of the recorded samples' stamps.
    cmd_t = rec.meta['command']['t']
    assert cmd_t.size > 8.0
    inside = cmd_t[(cmd_t >= rec.t[0]) & (cmd_t <= rec.t[-1])]
    assert inside.size > 0.9 * cmd_t.size
    assert np.all(np.min(np.abs(inside[:, None] - rec.t[None, :]), axis=1) < 1e-9)
    assert rec.has('T_a') and 'currents' in rec.inputs()
    assert rec.rig is not None and rec.rig.k_load == 0.02, "the plant's rig, recorded"


def test_fit_refuses_a_stuck_sensor_naming_the_parameter_that_repairs_it(start_executable, ros_env,
                                                                          tmp_path):
    """~/fit runs the record checks as sma-identify does; the repair is the user's parameter
    (the goal ends aborted, its message naming it)."""
    from sma_core.bag import write_bag
    from sma_core.identify.synthetic import simulated_record
    from sma_core.model import Model
    from sma_core.record import Record
    rec = simulated_record(Model(), duration=6.0, seed=5)
    T = np.array(rec['T_b'])
    T[1500:2250] = T[1500] + 1.234567e-7      # 1.5 s frozen at one value: a stuck converter
    bag = write_bag(Record(rec.t, {**rec.channels, 'T_b': T}, rig=rec.rig), tmp_path / 'stuck')
    rec_proc = start_executable('sma_identification', 'recorder', '--ros-args',
                                '-p', f"output_dir:={tmp_path / 'recs'}")
    rec_proc.wait_for_log(r'subscribed to', timeout=30)
    client = subprocess.run([sys.executable, '-c', STUCK_CLIENT, str(bag)], env=ros_env,
                            cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert client.returncode == 0, client.stdout + client.stderr
    lines = dict(line.split('=', 1) for line in client.stdout.splitlines() if '=' in line)
    assert lines['fit_status'] == 'ABORTED' and lines['fit_success'] == 'False'
    assert lines['fit_message'].startswith('record refused:'), lines['fit_message']
    assert 'T_b' in lines['fit_message'] and 'fit_on_stuck:=split' in lines['fit_message']
    assert not (tmp_path / 'stuck_fit').exists()
    assert lines['bad_param'].startswith('False') and 'fit_on_stuck must be one of' in lines['bad_param']
    assert lines['good_param'] == 'True'
    assert 'refused' in rec_proc.read_log()


STUCK_CLIENT = CLIENT_PRELUDE + r"""
import sys
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
status, f = fit(path=sys.argv[1])
print(f'fit_status={status}'); print(f'fit_success={f.success}'); print(f'fit_message={f.message}')
def set_param(value):
    p = Parameter(name='fit_on_stuck', value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value=value))
    r = call(SetParameters, '/recorder/set_parameters', SetParameters.Request(parameters=[p]))
    return r.results[0]
bad = set_param('maybe')
print(f'bad_param={bad.successful} {bad.reason}')
print(f'good_param={set_param("split").successful}')
"""
