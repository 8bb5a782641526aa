"""Test helper process: a hostile controller on /sma/command (issue 6 item 1).

    python hostile_commander.py [--script phases.json] [--wait 60]

Waits until a driver reads /sma/command (a subscription is matched), then plays
a script of phases, each ``{"name", "seconds", "rate", "values", "stamps"}``:
``rate`` commands per second (0 = silence), ``values`` cycled through (numbers
or the strings "nan", "inf", "-inf"; or ``{"ramp": [start, step]}``: command k
is ``start + k step``, every one distinct, so a sample's ``u_requested`` tells
which command the driver last took), ``stamps`` "now" (the system clock, as a
controller stamps its answers) or "garbage" (random seconds and nanoseconds,
including out-of-range nanoseconds). A rate above what a timer can give is
reached by publishing in a tight loop against the steady clock (10 kHz costs a
core here). Prints one JSON line per phase as it ends: name, commands sent,
and its first and last send time on the system clock (ns), so a test can find
each phase in the driver's samples (which are stamped on the same clock).
Exits 0 at the end of the script.
"""

import argparse
import json
import math
import random
import sys
import time

import rclpy
from sma_core.contract import COMMAND_TOPIC
from sma_msgs.msg import DriveCommand
from sma_ros.profiles import COMMAND_QOS

#: The script played when none is given: every kind of garbage, then silence, then sanity.
DEFAULT_SCRIPT = [
    {'name': 'valid', 'seconds': 0.5, 'rate': 500, 'values': [0.0]},
    {'name': 'nan', 'seconds': 0.4, 'rate': 10000, 'values': ['nan']},
    {'name': '+inf', 'seconds': 0.3, 'rate': 10000, 'values': ['inf']},
    {'name': '-inf', 'seconds': 0.3, 'rate': 10000, 'values': ['-inf']},
    {'name': 'huge', 'seconds': 1.2, 'rate': 10000, 'values': [1e308, 1e9, 4.01, 5.0],
     'stamps': 'garbage'},
    {'name': 'mixed', 'seconds': 1.0, 'rate': 10000,
     'values': ['nan', 1e300, 'inf', -1e300, 4.5, '-inf', 3.9, -0.0, 5e-324, -4.5]},
    {'name': 'full-burst', 'seconds': 1.5, 'rate': 10000, 'values': {'ramp': [4.0, 1e-9]}},
    {'name': 'silence', 'seconds': 0.5, 'rate': 0, 'values': []},
    {'name': 'sane', 'seconds': 2.0, 'rate': 500, 'values': {'ramp': [1e-6, 1e-9]}},
]


def _value(v):
    return float(v) if not isinstance(v, str) else {'nan': math.nan, 'inf': math.inf,
                                                    '-inf': -math.inf}[v]


def play(node, pub, phase, rng):
    spec = phase.get('values', [])
    if isinstance(spec, dict):
        first_u, step = spec['ramp']
        value = lambda k: first_u + k * step  # noqa: E731
        values = [first_u]
    else:
        values = [_value(v) for v in spec]
        value = lambda k: values[k % len(values)]  # noqa: E731
    rate = float(phase.get('rate', 0))
    seconds = float(phase['seconds'])
    garbage = phase.get('stamps', 'now') == 'garbage'
    msg = DriveCommand()
    sent = 0
    first = last = None
    start = time.monotonic()
    end = start + seconds
    if rate <= 0 or not values:
        time.sleep(seconds)
        return {'name': phase['name'], 'sent': 0, 'first_ns': None, 'last_ns': None}
    period = 1.0 / rate
    while True:
        now = time.monotonic()
        if now >= end:
            break
        due = start + sent * period
        if due > now:
            if due - now > 2e-4:
                time.sleep(due - now - 1e-4)
            continue
        msg.u = value(sent)
        if garbage:
            msg.header.stamp.sec = rng.randrange(-2 ** 31, 2 ** 31)
            msg.header.stamp.nanosec = rng.randrange(0, 2 ** 32)
        else:
            msg.header.stamp = node.get_clock().now().to_msg()
        ns = time.time_ns()
        pub.publish(msg)
        first = ns if first is None else first
        last = ns
        sent += 1
    return {'name': phase['name'], 'sent': sent, 'first_ns': first, 'last_ns': last,
            'rate_achieved': sent / seconds}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--script', default=None, help='JSON file of phases (default: DEFAULT_SCRIPT)')
    ap.add_argument('--wait', type=float, default=60.0, help='longest wait for a driver, s')
    ap.add_argument('--seed', type=int, default=0)
    args = ap.parse_args()
    script = DEFAULT_SCRIPT
    if args.script:
        with open(args.script) as f:
            script = json.load(f)
    rclpy.init()
    node = rclpy.create_node('hostile_commander')
    pub = node.create_publisher(DriveCommand, COMMAND_TOPIC, COMMAND_QOS)
    deadline = time.monotonic() + args.wait
    while pub.get_subscription_count() == 0:
        if time.monotonic() > deadline:
            print(json.dumps({'error': 'no driver reads /sma/command'}), flush=True)
            return 2
        time.sleep(0.02)
    time.sleep(0.3)  # let the match settle on the driver's side too
    rng = random.Random(args.seed)
    for phase in script:
        print(json.dumps(play(node, pub, phase, rng)), flush=True)
    time.sleep(0.2)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
