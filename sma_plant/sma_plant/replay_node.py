"""replay: a recorded bag or CSV played back on the driver contract.

Publishes every row of a record (``sma_core.record.load_record``: the suite's
CSV, another lab's CSV in the spec's form, or a rosbag2 bag of sma/sample) as
sma_msgs/Sample on sma/sample with the standard mirrors, the rig on sma/rig and
/diagnostics, at the record's own timing (``speed`` times real time), so the
identification node, the recorder and offline tools run on recorded data as on
a live bench. The fields are the record's as ``sma_core.contract.record_columns``
gives them (the drive law of ``rig`` where the record lacks currents or ``u``);
``sequence`` starts at 0, and a gap between segments stays a gap. Stamps: the
system clock at playback start plus the record's time / speed.

A replayed record cannot react: commands on sma/command are counted on
/diagnostics and otherwise ignored.

Run: ``./sma run sma_plant replay --ros-args -p record:=run.csv -p speed:=1.0``.
"""

import sys
import time

from rclpy.node import Node
from sma_core import contract
from sma_core.contract import record_columns
from sma_core.contract import Sample
from sma_core.contract.report import OK
from sma_core.contract.report import Status
from sma_core.record import load_record
from sma_core.record import RecordError
from sma_core.rig import load_rig
from sma_core.rig import RigError
from sma_msgs.msg import DriveCommand
from sma_ros.driver_topics import DriverTopics
from sma_ros.parameters import ConfigurationError
from sma_ros.parameters import declare
from sma_ros.qos import profile
from sma_ros.runner import run

from .parameters import REPLAY as TABLE

FLOATS = tuple(f for f in contract.FIELDS if f not in ('sequence', 'safety'))


class ReplayNode(Node):
    """Plays a record on the driver contract; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__('replay', **kwargs)
        self.p = p = declare(self, TABLE)
        if not p['record']:
            raise ConfigurationError('parameter record is empty: give a CSV file or a bag '
                                     'directory')
        try:
            rig = load_rig(p['rig'] or None)
            paths = [q.strip() for q in p['record'].split(',') if q.strip()]
            rec = load_record(paths if len(paths) > 1 else paths[0], on_gap=p['on_gap'])
        except (RecordError, RigError, ValueError) as error:
            raise ConfigurationError(f'parameter record: {error}') from None
        if not hasattr(rec, 't'):
            raise ConfigurationError(f'parameter record: {p["record"]} is a wire test, not a '
                                     'measurement record')
        self.record = rec
        self.columns = record_columns(rec, rig)
        self.columns['sequence'] = self.columns['sequence'] - self.columns['sequence'][0]
        self.topics = DriverTopics(self, load_cell=rec.has('torque'))
        self.topics.mirrors = p['publish_mirrors']
        self.topics.announce(rig)
        self.commands_ignored = 0
        self.create_subscription(DriveCommand, contract.COMMAND_TOPIC, self._on_command,
                                 profile(contract.COMMAND_QOS))
        self.create_timer(1.0, self.publish_diagnostics)
        self.published = self.plays = 0
        self.state = 'waiting'

    def _on_command(self, msg):
        self.commands_ignored += 1

    def run(self, stop):
        t, cols, speed = self.record.t, self.columns, self.p['speed']
        n = len(t)
        if self.p['wait_for_subscriber']:
            self.get_logger().info(f'holding playback until {self.topics.sample_topic} has a '
                                   'subscriber')
            while not stop.is_set() and self.topics.sample_pub.get_subscription_count() == 0:
                time.sleep(0.01)
        self.get_logger().info(f'playing {self.record.describe()} ({n} samples) at '
                               f'{speed:g}x real time')
        seq_offset = 0
        while not stop.is_set():
            self.state = 'playing'
            wall0, sys0 = time.monotonic(), time.time_ns()
            for k in range(n):
                if stop.is_set():
                    break
                delay = wall0 + (t[k] - t[0]) / speed - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                self.topics.publish(Sample(
                    sys0 + int((t[k] - t[0]) / speed * 1e9),
                    sequence=int(cols['sequence'][k] + seq_offset),
                    safety=int(cols['safety'][k]), **{f: float(cols[f][k]) for f in FLOATS}))
                self.published += 1
            self.plays += 1
            if not self.p['loop'] or stop.is_set():
                break
            seq_offset += int(cols['sequence'][-1]) + 1
        self.state = 'finished'
        self.get_logger().info(f'finished: {self.published} samples published')
        self.publish_diagnostics()

    def publish_diagnostics(self):
        status = Status(OK, f'{self.state}: {self.published} of {len(self.record.t)} samples', [
            (k, str(v)) for k, v in (
                ('state', self.state), ('published', self.published),
                ('samples', len(self.record.t)), ('plays', self.plays),
                ('speed', f'{self.p["speed"]:g}'), ('segments', len(self.record.segments)),
                ('commands_ignored', self.commands_ignored))])
        source = str(self.record.sources[0]) if self.record.sources else ''
        self.topics.publish_diagnostics(self.get_clock().now().nanoseconds,
                                        [('playback', status)], source)


def _loop(node, stop):
    node.run(stop)
    while not stop.is_set() and not node.p['exit_at_end']:
        time.sleep(0.1)


def main(args=None):
    return run(lambda stop: ReplayNode(), 'replay', args=args, loop=_loop,
               finish=lambda node: node.topics.close(deliver=False))


if __name__ == '__main__':
    sys.exit(main())
