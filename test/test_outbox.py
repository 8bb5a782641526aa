"""The drivers' outbox (sma_plant/outbox.py): in order, never blocking the loop, over real DDS.

The blocked-sender cases hold the outbox's sending thread on an event (in a
driver it is a reader process stopped while it holds a shared-memory port lock,
docs/faults.md); every message still goes through a real rclpy publisher and
subscription in this process (its own ROS_DOMAIN_ID, localhost, from conftest).
"""
import threading
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from sma_ros.outbox import Outbox
from std_msgs.msg import Float64

pytestmark = pytest.mark.ros

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


class Wire:
    """A node with a publisher on /outbox_test and a subscription that keeps what arrives."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('outbox_test', context=self.context)
        self.pub = self.node.create_publisher(Float64, 'outbox_test', QOS)
        self.got = []
        self.node.create_subscription(Float64, 'outbox_test', lambda m: self.got.append(m.data),
                                      QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        deadline = time.monotonic() + 10.0
        while self.pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, 'the subscription never matched'
            self.executor.spin_once(timeout_sec=0.05)

    def receive(self, n, timeout=5.0):
        deadline = time.monotonic() + timeout
        while len(self.got) < n and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        self.executor.spin_once(timeout_sec=0.2)  # anything beyond n, too
        return self.got

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def wire():
    w = Wire()
    yield w
    w.close()


def hold_sender(outbox):
    """Make the outbox's thread block inside its next send until the event is set."""
    release, entered = threading.Event(), threading.Event()
    send = outbox._send

    def blocked(publisher, data):
        entered.set()
        release.wait()
        send(publisher, data)

    outbox._send = blocked
    return release, entered


def test_messages_go_out_in_order_with_the_values_they_had_when_published(wire):
    box = Outbox()
    msg = Float64()
    for k in range(300):
        msg.data = float(k)  # one message object, reused as the drivers do
        box.publish(wire.pub, msg)
    assert box.flush(5.0)
    assert wire.receive(300) == [float(k) for k in range(300)]
    st = box.stats()
    assert (st['published'], st['dropped'], st['errors'], st['queued']) == (300, 0, 0, 0)
    assert box.close()


def test_a_blocked_send_never_blocks_the_caller_and_drops_the_oldest(wire):
    box = Outbox(capacity=50)
    release, entered = hold_sender(box)
    box.publish(wire.pub, Float64(data=-1.0))
    assert entered.wait(2.0)
    t0 = time.monotonic()
    for k in range(500):
        box.publish(wire.pub, Float64(data=float(k)))
    took = time.monotonic() - t0
    assert took < 0.5, f'500 publishes behind a blocked send took {took:.3f} s'
    time.sleep(0.15)
    st = box.stats()
    assert st['queued'] == 50 and st['dropped'] == 450
    assert st['stall_max'] >= 0.15  # the send still blocked is counted
    values, warning = box.diagnostics()
    assert dict(values)['publish_dropped'] == '450'
    assert warning is not None and '450 messages dropped' in warning
    # Drops are reported once; a send still blocked keeps the warning up.
    assert 'one publish took' in box.diagnostics()[1]
    release.set()
    assert box.flush(5.0)
    box.diagnostics()  # the held send's full length, reported once
    assert box.diagnostics()[1] is None
    # The send that was held, then the newest 50; nothing in between, nothing twice.
    assert wire.receive(51) == [-1.0] + [float(k) for k in range(450, 500)]
    assert box.close()


def test_unthreaded_publishes_at_once_in_the_callers_thread(wire):
    box = Outbox(threaded=False)
    release, entered = hold_sender(box)  # not used: nothing goes through the thread
    box.publish(wire.pub, Float64(data=3.0))
    assert not entered.is_set()
    assert box.stats()['published'] == 1 and box.flush(0.1)
    assert wire.receive(1) == [3.0]
    assert box.close()
    release.set()


def test_close_reports_what_it_could_not_send(wire):
    box = Outbox()
    release, entered = hold_sender(box)
    for k in range(3):
        box.publish(wire.pub, Float64(data=float(k)))
    assert entered.wait(2.0)
    assert box.flush(0.2) is False
    assert box.close(0.2) is False
    box.publish(wire.pub, Float64(data=9.0))  # after close: refused quietly
    assert box.stats()['queued'] == 0
    release.set()


def test_a_destroyed_publisher_is_an_error_counted_not_a_crash(wire):
    box = Outbox()
    pub = wire.node.create_publisher(Float64, 'outbox_test_other', QOS)
    release, entered = hold_sender(box)
    box.publish(pub, Float64(data=1.0))
    assert entered.wait(2.0)
    wire.node.destroy_publisher(pub)
    release.set()
    assert box.flush(5.0)
    assert box.stats()['errors'] == 1
    box.publish(wire.pub, Float64(data=2.0))
    assert box.flush(5.0)
    assert wire.receive(1) == [2.0]
    assert box.close()


def test_inactive_lifecycle_publisher_sends_nothing(wire):
    from rclpy.lifecycle import LifecycleNode
    node = LifecycleNode('outbox_lifecycle', context=wire.context)
    pub = node.create_lifecycle_publisher(Float64, 'outbox_test', QOS)
    box = Outbox()
    box.publish(pub, Float64(data=5.0))
    assert box.flush(2.0)
    assert box.stats()['published'] == 0
    assert wire.receive(1, timeout=0.5) == []
    node.destroy_node()
    assert box.close()


def test_a_capacity_below_one_is_refused():
    with pytest.raises(ValueError, match='capacity must be at least 1 message, got 0'):
        Outbox(capacity=0)
