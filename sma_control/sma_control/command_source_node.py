"""command_source: plays a drive command profile to the driver, answering each sample.

``profile`` is a ``t,u`` CSV (s, drive command in [-u_max, u_max]; what the
discovery writes for an experiment) or a built-in profile by name
(``random_steps``: the identification excitation; ``sine``), see
``sma_core.command_profile``. The node reads sma_msgs/Sample on sma/sample (the
waiting ones, ``sma_ros.polled``) and answers the newest with a DriveCommand on
sma/command stamped with that sample's stamp and naming it, so a lockstep plant
(``real_time:=false``) runs the same at any speed. Profile time starts at the
first sample with the drive enabled (before it, u(0) is sent: the command that
enables the drive); once ``duration`` s of sample time are played it logs
``profile played`` with the last sample stamp and, with ``exit_at_end:=true``,
exits 0; otherwise it holds the last command. No sample for ``start_timeout`` s
before the start, or ``stall_timeout`` s after, exits 1 naming the wait.

Run: ``ros2 run sma_control command_source --ros-args -p profile:=experiment.csv``.
"""

import os
import sys
import time

from rclpy.node import Node
from sma_core import contract
from sma_core.command_profile import BUILT_IN
from sma_core.command_profile import load_profile
from sma_msgs.msg import DriveCommand
from sma_msgs.msg import Sample
from sma_ros.messages import fill_command
from sma_ros.messages import stamp_to_ns
from sma_ros.parameters import ConfigurationError
from sma_ros.parameters import declare
from sma_ros.parameters import Param
from sma_ros.polled import PolledSubscription
from sma_ros.profiles import COMMAND_QOS
from sma_ros.profiles import SAMPLE_QOS
from sma_ros.runner import run

#: Poll period of the sample subscription when nothing is waiting, s.
POLL = 50e-6
TABLE = (
    Param('profile', 'random_steps', f'The command profile: a t,u CSV file (s, u in [-4, 4]) or a '
          f'built-in one: {", ".join(BUILT_IN)}.', read_only=True),
    Param('duration', 0.0, "Sample time to play, s; 0 = the CSV's length (a built-in profile "
          'needs it).', range=(0.0, 1e6), read_only=True),
    Param('profile_seed', 0, 'Seed of random_steps.', range=(0, 2 ** 31 - 1), read_only=True),
    Param('amplitude', 4.0, 'random_steps: the largest |u|; sine: its amplitude.',
          range=(0.0, 100.0), read_only=True),
    Param('frequency', 0.1, 'sine: its frequency, Hz.', range=(0.0, 1000.0), read_only=True),
    Param('offset', 0.0, 'sine: its offset.', range=(-100.0, 100.0), read_only=True),
    Param('exit_at_end', True, 'Exit 0 once the profile is played (else hold its last command).',
          read_only=True),
    Param('start_timeout', 60.0, 'Wait for the first drive-enabled sample, wall s.',
          range=(0.1, 3600.0), read_only=True),
    Param('stall_timeout', 5.0, 'Longest gap between samples once playing, wall s.',
          range=(0.1, 3600.0), read_only=True),
)


class CommandSource(Node):
    """Plays a profile; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__('command_source', **kwargs)
        self.p = p = declare(self, TABLE)
        try:
            self.profile = load_profile(p['profile'], p['duration'], seed=p['profile_seed'],
                                        amplitude=p['amplitude'], frequency=p['frequency'],
                                        offset=p['offset'])
        except ValueError as error:
            raise ConfigurationError(f'parameter profile: {error}') from None
        self._pub = self.create_publisher(DriveCommand, contract.COMMAND_TOPIC, COMMAND_QOS)
        self.samples = PolledSubscription(self, Sample, contract.SAMPLE_TOPIC, SAMPLE_QOS)
        self._command = DriveCommand()
        self.start_ns = self.last_ns = None
        self.done = False

    def answer(self, msgs):
        """Answer the newest of ``msgs`` with the profile's command at its time."""
        for msg in msgs:
            stamp = stamp_to_ns(msg.header.stamp)
            if self.start_ns is None and msg.safety == 0:
                self.start_ns = stamp
                self.get_logger().info(f'drive enabled at sequence {msg.sequence}: playing '
                                       f'{self.profile.describe()}')
            if self.start_ns is not None and (stamp - self.start_ns) * 1e-9 >= \
                    self.profile.duration - 1e-9 and not self.done:
                self.done = True
                self.get_logger().info(f'profile played: last sample stamp '
                                       f'{self.last_ns // 1_000_000_000}.'
                                       f'{self.last_ns % 1_000_000_000:09d}')
            self.last_ns = stamp
        last = msgs[-1]
        t = 0.0 if self.start_ns is None else (stamp_to_ns(last.header.stamp) - self.start_ns) * 1e-9
        stamp = stamp_to_ns(last.header.stamp)
        self._pub.publish(fill_command(self._command, self.profile(t), stamp, last.sequence, stamp))


def _loop(node, stop):
    """Poll the samples and answer them until the profile is played (or stop)."""
    started = heard = time.monotonic()
    topic = node.samples.subscription.topic_name
    while not stop.is_set() and not (node.done and node.p['exit_at_end']):
        msgs = node.samples.take_all()
        now = time.monotonic()
        if msgs:
            node.answer(msgs)
            heard = now
            continue
        time.sleep(POLL)
        if node.start_ns is None and now - started > node.p['start_timeout']:
            why = (f'no sample on {topic}: is the driver running, on the same ROS_DOMAIN_ID '
                   f'({os.environ.get("ROS_DOMAIN_ID", "0")})?' if node.last_ns is None else
                   "samples arrive but the drive never came on (safety != 0): see the driver's "
                   'log and /diagnostics')
            raise SystemExit(f'command_source: error: within {node.p["start_timeout"]:g} s, {why}')
        if node.start_ns is not None and now - heard > node.p['stall_timeout']:
            raise SystemExit(f'command_source: error: samples stopped for more than '
                             f'{node.p["stall_timeout"]:g} s')


def main(args=None):
    try:
        return run(lambda stop: CommandSource(), 'command_source', args=args, loop=_loop)
    except SystemExit as exit_:
        if isinstance(exit_.code, str):
            print(exit_.code, file=sys.stderr, flush=True)
            return 1
        raise


if __name__ == '__main__':
    sys.exit(main())
