"""The plant node (sma_plant/plant) as a separate process over real DDS.

Each test starts the installed executable (test/conftest.py: own ROS domain,
localhost discovery) and talks to it from this process with the contract's
QoS. Timing assertions are on the plant's own stamps and sequence numbers
(exact by design); wall-clock figures are printed, not asserted.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sma_core.contract import CLOCK_TOPIC
from sma_core.contract import COMMAND_TOPIC
from sma_core.contract import DIAGNOSTICS_TOPIC
from sma_core.contract import SAMPLE_TOPIC
from sma_msgs.msg import DriveCommand
from sma_msgs.msg import Sample
from sma_ros.messages import stamp_to_ns
from sma_ros.polled import PolledSubscription
from sma_ros.profiles import CLOCK_QOS
from sma_ros.profiles import COMMAND_QOS
from sma_ros.profiles import DIAGNOSTICS_QOS
from sma_ros.profiles import SAMPLE_QOS

pytestmark = pytest.mark.ros

RATE = 500.0
PERIOD = 1.0 / RATE
STALE = Sample.SAFETY_STALE_COMMAND
OVER_TEMPERATURE = Sample.SAFETY_OVER_TEMPERATURE
INVALID = Sample.SAFETY_INVALID_COMMAND
DEVICE_FAULT = Sample.SAFETY_DEVICE_FAULT
#: 5 sigma of the current sensors' noise (sma_core.sensors: 0.18 mA rms).
CURRENT_ZERO = 1e-3
READY = r'publishing /sma/sample'


class Client:
    """This process's side: reads samples (polled), sends commands, reads diagnostics."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('plant_test_client', context=self.context)
        self.samples = PolledSubscription(self.node, Sample, SAMPLE_TOPIC, SAMPLE_QOS)
        self.diagnostics = PolledSubscription(self.node, DiagnosticArray, DIAGNOSTICS_TOPIC,
                                              DIAGNOSTICS_QOS)
        self.clock = PolledSubscription(self.node, Clock, CLOCK_TOPIC, CLOCK_QOS)
        self.commands = self.node.create_publisher(DriveCommand, COMMAND_TOPIC, COMMAND_QOS)

    def take(self):
        return self.samples.take_all()

    def wait_for_samples(self, timeout=30.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            got = self.take()
            if got:
                return got
            time.sleep(0.005)
        pytest.fail(f'no sample on {SAMPLE_TOPIC} within {timeout} s')

    def send(self, u, stamp=None):
        msg = DriveCommand()
        if stamp is not None:
            msg.header.stamp = stamp
        msg.u = float(u)
        self.commands.publish(msg)

    def collect(self, seconds, reply=None):
        """Samples for ``seconds`` of wall time; ``reply(sample) -> u or None`` answers each."""
        out = []
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            got = self.take()
            if not got:
                time.sleep(1e-4)
                continue
            out += got
            if reply is not None:
                u = reply(got[-1])
                if u is not None:
                    self.send(u, got[-1].header.stamp)
        return out

    def set_parameters(self, **values):
        client = self.node.create_client(SetParameters, '/plant/set_parameters')
        assert client.wait_for_service(timeout_sec=10.0), 'no /plant/set_parameters service'
        request = SetParameters.Request()
        request.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        future = client.call_async(request)
        executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        executor.add_node(self.node)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        executor.remove_node(self.node)
        assert future.done(), 'set_parameters did not answer'
        return future.result().results

    def close(self):
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def client():
    c = Client()
    yield c
    c.close()


def start_plant(start_executable, *params):
    args = ['--ros-args']
    for p in params:
        args += ['-p', p]
    plant = start_executable('sma_plant', 'plant', *args)
    plant.wait_for_log(READY, timeout=90)
    return plant


def arrays(samples):
    return {
        'seq': np.array([s.sequence for s in samples], dtype=np.int64),
        'stamp': np.array([stamp_to_ns(s.header.stamp) for s in samples], dtype=np.int64),
        'safety': np.array([s.safety for s in samples]),
        'u': np.array([s.u for s in samples]),
        'u_requested': np.array([s.u_requested for s in samples]),
        'i_a': np.array([s.current_a for s in samples]),
        'i_b': np.array([s.current_b for s in samples]),
        'T_a': np.array([s.temperature_a for s in samples]),
    }


def test_samples_arrive_at_the_daq_rate_with_monotonic_stamps(start_executable, client):
    start_plant(start_executable)
    client.wait_for_samples()
    window = 10.0
    t0 = time.monotonic()
    samples = client.collect(window)
    wall = time.monotonic() - t0
    a = arrays(samples)
    expected = window * RATE
    print(f'{len(samples)} samples in {wall:.2f} s wall ({len(samples) / wall:.1f} Hz)')
    assert len(samples) >= 0.99 * expected, f'{len(samples)} of {expected:.0f} samples arrived'
    assert np.all(np.diff(a['seq']) == 1), 'sequence numbers not contiguous'
    np.testing.assert_array_equal(np.diff(a['stamp']), round(1e9 / RATE))
    # stamps are the system clock at the tick: within the window we listened in
    now_ns = time.time_ns()
    assert 0 < now_ns - a['stamp'][-1] < 1e9


def test_a_stale_command_cuts_both_currents_after_the_timeout(start_executable, client):
    timeout = 0.2
    start_plant(start_executable, f'command_timeout:={timeout}')
    client.wait_for_samples()
    sent = []

    def reply(sample):
        if len(sent) < 200:
            sent.append(1.0 + 1e-3 * len(sent))     # a distinct value each time
            return sent[-1]
        return None

    samples = []
    t0 = time.monotonic()
    while len(sent) < 200 and time.monotonic() - t0 < 10:
        samples += client.collect(0.05, reply)
    assert len(sent) == 200
    samples += client.collect(timeout + 0.5)
    a = arrays(samples)
    enabled = np.flatnonzero(a['safety'] == 0)
    assert enabled.size > 150, 'the drive never came on'
    k_rx = int(np.flatnonzero(a['u_requested'] == sent[-1])[0])     # tick that took it
    after = np.flatnonzero((a['safety'] & STALE) != 0)
    k_cut = int(after[after > k_rx][0])
    delay = (a['stamp'][k_cut] - a['stamp'][k_rx]) * 1e-9
    print(f'cut {delay * 1e3:.1f} ms after the last command reached the plant '
          f'(timeout {timeout * 1e3:.0f} ms)')
    assert abs(delay - timeout) <= PERIOD + 1e-9
    assert np.all(a['safety'][k_rx:k_cut] == 0)
    assert np.all(np.abs(a['i_a'][k_cut:]) < CURRENT_ZERO)
    assert np.all(np.abs(a['i_b'][k_cut:]) < CURRENT_ZERO)
    assert np.all(np.isnan(a['u'][k_cut:]))


def test_a_nan_command_is_refused_and_reported(start_executable, client):
    start_plant(start_executable)
    client.wait_for_samples()
    script = [0.5] * 100 + [math.nan] * 50 + [0.7] * 100
    it = iter(script)
    samples = client.collect(1.5, lambda s: next(it, None))
    a = arrays(samples)
    bad = (a['safety'] & INVALID) != 0
    assert bad.any(), 'no sample reported the invalid command'
    assert np.all(np.isnan(a['u_requested'][bad]))
    assert np.all(np.abs(a['i_a'][bad]) < CURRENT_ZERO) and np.all(np.isnan(a['u'][bad]))
    first, last = np.flatnonzero(bad)[[0, -1]]
    assert np.all(bad[first:last + 1]), 'the refusal must hold until a finite command'
    assert a['u_requested'][first - 1] == 0.5 and a['u'][first - 1] == 0.5
    assert a['u_requested'][last + 1] == 0.7 and a['u'][last + 1] == 0.7
    deadline = time.monotonic() + 5
    messages = []
    while time.monotonic() < deadline and not any('refused' in m for m in messages):
        client.send(math.nan)
        for arr in client.diagnostics.take_all():
            messages += [st.message for st in arr.status]
        time.sleep(0.05)
    assert any('refused' in m and 'not a finite number' in m for m in messages), messages


def test_over_temperature_cuts_and_the_hysteresis_restores(start_executable, client):
    limit, hysteresis = 50.0, 5.0
    start_plant(start_executable, f'temperature_limit:={limit}',
                f'temperature_hysteresis:={hysteresis}')
    client.wait_for_samples()
    samples = client.collect(3.0, lambda s: 4.0)
    a = arrays(samples)
    hot = (a['safety'] & OVER_TEMPERATURE) != 0
    assert hot.any(), f'never cut; hottest reading {a["T_a"].max():.1f} degC'
    k = int(np.flatnonzero(hot)[0])
    assert a['T_a'][k] > limit and np.all(a['T_a'][:k] <= limit)
    assert abs(a['i_a'][k]) < CURRENT_ZERO and abs(a['i_b'][k]) < CURRENT_ZERO
    back = k + int(np.flatnonzero(~hot[k:])[0])
    assert a['T_a'][back] < limit - hysteresis
    assert np.all(a['T_a'][k:back] >= limit - hysteresis)
    assert a['T_a'].max() < limit + 1.0, 'the cut must hold the wire at the limit'


def test_faster_than_real_time_lockstep_applies_every_reply_at_the_next_tick(
        start_executable, client):
    start_plant(start_executable, 'real_time:=false', 'publish_mirrors:=false')
    replies = {}

    def reply(sample):
        u = 2.0 * math.sin(sample.sequence * 0.01)
        replies[sample.sequence] = u
        return u

    t0 = time.monotonic()
    samples = []
    while len(samples) < 2000 and time.monotonic() - t0 < 60:
        samples += client.collect(0.2, reply)
    wall = time.monotonic() - t0
    a = arrays(samples)
    assert len(samples) >= 2000
    # sim time from 0, exactly one period per sample
    np.testing.assert_array_equal(a['stamp'], a['seq'] * round(1e9 / RATE))
    assert np.all(np.diff(a['seq']) == 1)
    # each sample carries the answer to the previous one, exactly (the first sample or two
    # may be published before this client's reader matched: they are not answered)
    answered = [s for s in samples[:2000] if s.sequence - 1 in replies]
    assert len(answered) >= 1990
    for s in answered:
        assert s.u_requested == replies[s.sequence - 1], s.sequence
        assert s.safety == 0
    clocks = [stamp_to_ns(c.clock) for c in client.clock.take_all()]
    assert clocks and max(clocks) <= a['stamp'][-1] + round(1e9 / RATE)
    print(f'2000 lockstep ticks (4 s sim) in {wall:.2f} s wall: '
          f'{4.0 / wall:.2f}x real time with this client')


def test_sigterm_cuts_the_currents_first_and_exits_zero(start_executable, client):
    plant = start_plant(start_executable)
    client.wait_for_samples()
    client.collect(0.5, lambda s: 1.0)
    plant.terminate()
    assert plant.wait(10) == 0
    last = client.take()[-1]
    assert last.safety & DEVICE_FAULT and last.current_a == pytest.approx(0.0, abs=CURRENT_ZERO)
    assert 'currents cut' in plant.read_log()


def test_live_parameters_refuse_bad_values_and_change_nothing(start_executable, client):
    start_plant(start_executable)
    client.wait_for_samples()
    results = client.set_parameters(rate_hz=1000.0)
    assert not results[0].successful and 'read-only' in results[0].reason.lower()
    results = client.set_parameters(command_timeout=-1.0)
    assert not results[0].successful and 'command_timeout' in results[0].reason
    results = client.set_parameters(use_sim_time=True)
    assert not results[0].successful and 'use_sim_time' in results[0].reason
    results = client.set_parameters(command_timeout=0.05)
    assert results[0].successful
    samples = client.collect(1.0, lambda s: 1.0 if s.sequence % 1000 < 500 else None)
    a = arrays(samples)
    # with 0.05 s, a 1 s pause cuts 25 ticks after the last command
    stale = (a['safety'] & STALE) != 0
    assert stale.any() and (~stale).any()


@pytest.mark.parametrize('params, expected', [
    (['effects:=[no_such_effect]'], ['no_such_effect', 'latent_heat']),
    (['effects:=[latent_heat]', 'effect_parameters:=[latent_heat.no_such=1.0]'],
     ['latent_heat.no_such']),
    (['effect_parameters:=[A_s]'], ["'A_s'", 'name=value']),
    (['rate_hz:=0.0'], ['rate_hz']),
    (['use_sim_time:=true'], ['use_sim_time', 'real_time']),
    (['temperature_limit:=400.0'], ['temperature_limit']),
])
def test_bad_configuration_exits_non_zero_naming_the_value(start_executable, params, expected):
    args = ['--ros-args']
    for p in params:
        args += ['-p', p]
    proc = start_executable('sma_plant', 'plant', *args)
    assert proc.wait(60) == 2
    log = proc.read_log()
    assert 'plant: error:' in log
    for word in expected:
        assert word in log, log
    assert 'publishing' not in log


def test_unknown_rig_key_exits_non_zero_naming_the_key(start_executable, tmp_path):
    rig = tmp_path / 'rig.yaml'
    rig.write_text('r: 0.0045\nwire_lenght: 0.15\n')
    proc = start_executable('sma_plant', 'plant', '--ros-args', '-p', f'rig:={rig}')
    assert proc.wait(60) == 2
    log = proc.read_log()
    assert "'wire_lenght'" in log and str(rig) in log and 'wire_length' in log
