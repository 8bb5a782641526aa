"""Test helper process: publishes a known number of sma_msgs/Sample at a rate.

    python sample_publisher.py --count 5000 --rate 500 [--reliability reliable]

Waits until ``--subscribers`` (default 1) are matched on /sma/sample, publishes ``count`` samples
(sequence 0..count-1, theta = sequence * 1e-3 rad) from a steady-clock timer,
stamped as docs/driver-contract.md has a real-time driver stamp them (the first
sample's system time + sequence / rate: exactly periodic, whatever the timer's
jitter; a late tick delays publication, never a stamp), prints
``published N first_stamp_ns last_stamp_ns last_sent_ns`` (the last: the system time
at which the last sample was actually published, later than its stamp when the
machine is loaded), keeps spinning ``--linger`` s so
reliable delivery can finish, then exits 0.

``--go-on-stdin``: once its subscribers are matched, wait for a line on stdin before
publishing, so a test can start this process (its seconds of start-up) while it starts
the node it publishes to, and let it publish once that node is ready.
"""

import argparse
import math
import sys
import time

import rclpy
from rclpy.clock import Clock
from rclpy.clock import ClockType
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from sma_msgs.msg import Sample


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--count', type=int, required=True)
    ap.add_argument('--rate', type=float, default=500.0)
    ap.add_argument('--reliability', choices=('reliable', 'best_effort'), default='reliable')
    ap.add_argument('--linger', type=float, default=2.0)
    ap.add_argument('--wait', type=float, default=30.0)
    ap.add_argument('--subscribers', type=int, default=1,
                    help='wait until this many subscriptions are matched')
    ap.add_argument('--go-on-stdin', action='store_true',
                    help='then wait for a line on stdin before publishing')
    args = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node('sample_publisher')
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=(ReliabilityPolicy.RELIABLE if args.reliability == 'reliable'
                                  else ReliabilityPolicy.BEST_EFFORT),
                     durability=DurabilityPolicy.VOLATILE)
    pub = node.create_publisher(Sample, '/sma/sample', qos)
    deadline = time.monotonic() + args.wait
    while pub.get_subscription_count() < args.subscribers:
        if time.monotonic() > deadline:
            print(f'{pub.get_subscription_count()} of {args.subscribers} subscribers', flush=True)
            return 2
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)  # let the match settle on both sides
    if args.go_on_stdin:
        sys.stdin.readline()
    state = {'k': 0, 'first': None, 'last': None, 'sent': None}

    def tick():
        k = state['k']
        if k >= args.count:
            return
        msg = Sample()
        if state['first'] is None:
            state['first'] = node.get_clock().now().nanoseconds
        ns = state['first'] + round(k * 1e9 / args.rate)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        msg.header.frame_id = 'sma_shaft'
        msg.sequence = k
        msg.theta = k * 1e-3
        msg.torque = math.nan
        # wires warm enough to transform, so that the record's motion is plausible
        # (sma_core.records.plausibility) when a test fits it
        msg.temperature_a = 60.0 + 1e-4 * k
        msg.temperature_b = 61.0 + 2e-4 * k
        msg.u = math.sin(k * 1e-2)
        msg.current_a = 0.4 + 0.1 * msg.u
        msg.current_b = 0.4 - 0.1 * msg.u
        msg.u_requested = msg.u
        msg.safety = 0
        pub.publish(msg)
        state['last'] = ns
        state['sent'] = node.get_clock().now().nanoseconds
        state['k'] = k + 1

    node.create_timer(1.0 / args.rate, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
    while state['k'] < args.count:
        rclpy.spin_once(node, timeout_sec=0.1)
    print(f"published {state['k']} {state['first']} {state['last']} {state['sent']}", flush=True)
    end = time.monotonic() + args.linger
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
