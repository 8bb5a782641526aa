"""Test helper (imported by test/test_faults_*.py): watch the loop's topics from the test process.

``Probe()`` reads /sma/sample, /sma/command and /sma/controller/state in a thread
of its own (polled subscriptions, the contract's QoS) and keeps every message
with the system-clock time (ns) it was taken, so a test can compare the
drivers' stamps (sample instants) with when things happened on the wall.
"""

import threading
import time

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from sma_core.contract import COMMAND_TOPIC
from sma_core.contract import SAMPLE_TOPIC
from sma_msgs.msg import ControllerState
from sma_msgs.msg import DriveCommand
from sma_msgs.msg import Sample
from sma_ros.messages import stamp_to_ns
from sma_ros.polled import PolledSubscription
from sma_ros.profiles import SAMPLE_QOS

STATE_TOPIC = '/sma/controller/state'
#: As the controller's state publisher (depth 1000, reliable, volatile).
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: A deep reader of the commands, so none is lost to this probe (the driver's is depth 10).
COMMAND_READER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.VOLATILE)


class Probe:
    """Every sample, command and controller state, with its arrival time (``time.time_ns()``)."""

    def __init__(self, name='fault_probe'):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self._subs = {
            'sample': PolledSubscription(self.node, Sample, SAMPLE_TOPIC, SAMPLE_QOS),
            'command': PolledSubscription(self.node, DriveCommand, COMMAND_TOPIC,
                                          COMMAND_READER_QOS),
            'state': PolledSubscription(self.node, ControllerState, STATE_TOPIC, STATE_QOS),
        }
        self.got = {k: [] for k in self._subs}
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            busy = False
            for key, sub in self._subs.items():
                got = sub.take_all()
                if got:
                    now = time.time_ns()
                    with self.lock:
                        self.got[key] += [(m, now) for m in got]
                    busy = True
            if not busy:
                time.sleep(5e-4)

    def messages(self, key, since_ns=None):
        """(message, arrival ns) pairs of one topic, optionally only those after ``since_ns``."""
        with self.lock:
            out = list(self.got[key])
        return out if since_ns is None else [(m, t) for m, t in out if t >= since_ns]

    def wait_for(self, predicate, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.02)
        raise AssertionError(f'timed out after {timeout} s waiting for {what}')

    def enabled_for(self, seconds, since_ns=None):
        """The driver's last ``seconds`` of samples (after ``since_ns``) all enabled."""
        got = self.messages('sample', since_ns)
        if not got:
            return False
        last = stamp_to_ns(got[-1][0].header.stamp)
        recent = [m for m, _ in got if stamp_to_ns(m.header.stamp) >= last - seconds * 1e9]
        first = stamp_to_ns(got[0][0].header.stamp)
        return last - first >= seconds * 1e9 and all(m.safety == 0 for m in recent)

    def close(self):
        self._stop.set()
        self._thread.join(5)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def sample_arrays(got):
    """Arrays of the samples' fields (stamp, arrival in ns)."""
    samples = [m for m, _ in got]
    f = lambda name: np.array([getattr(s, name) for s in samples], dtype=float)  # noqa: E731
    return {'seq': np.array([s.sequence for s in samples], dtype=np.int64),
            'stamp': np.array([stamp_to_ns(s.header.stamp) for s in samples], dtype=np.int64),
            'arrival': np.array([t for _, t in got], dtype=np.int64),
            'safety': np.array([s.safety for s in samples], dtype=np.int64),
            'u': f('u'), 'u_requested': f('u_requested'), 'i_a': f('current_a'),
            'i_b': f('current_b'), 'theta': f('theta'), 'T_a': f('temperature_a'),
            'T_b': f('temperature_b')}


def state_arrays(got):
    states = [m for m, _ in got]
    f = lambda name: np.array([getattr(s, name) for s in states], dtype=float)  # noqa: E731
    return {'stamp': np.array([stamp_to_ns(s.header.stamp) for s in states], dtype=np.int64),
            'arrival': np.array([t for _, t in got], dtype=np.int64),
            'safe': np.array([s.safe_state for s in states], dtype=bool),
            'reason': [s.reason for s in states], 'u': f('u'), 'error': f('error'),
            'measured': f('measured'), 'virtual_input': f('virtual_input')}
