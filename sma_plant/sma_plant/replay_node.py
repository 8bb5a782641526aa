"""replay: a recorded bag or CSV played back on the driver contract.

Publishes every row of a record (``sma_core.record.load_record``: the suite's
CSV, another lab's CSV in the spec's form, or a rosbag2 bag of /sma/sample) as
sma_msgs/Sample on /sma/sample with the standard mirrors and /diagnostics, at
the record's own timing (``speed`` times real time), so the identification node,
the recorder and offline tools run on recorded data as on a live bench.

Fields: ``theta``, ``torque`` (NaN when the record has none), ``T_a``/``T_b``
(NaN when absent), ``i_a``/``i_b`` (recorded; else the drive law of ``rig``
from ``u``), ``u`` (recorded; else from the currents), ``u_requested`` and
``safety`` from the record's extra columns when it has them (a bag of
/sma/sample does; its ``u_applied``, NaN while the drive was cut, is the ``u``
played), else ``u`` and 0. ``sequence`` is the recorded one when
present, else the row index; between segments of a record split at its gaps
it jumps by the number of sample periods of the gap, so a gap stays a gap.
Stamps: the system clock at playback start plus the record's time / speed.

A replayed record cannot react: commands on /sma/command are counted on
/diagnostics and otherwise ignored.

Run: ``./sma run sma_plant replay --ros-args -p record:=run.csv -p speed:=1.0``.
"""

import math
import sys
import threading
import time

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from diagnostic_msgs.msg import KeyValue
from geometry_msgs.msg import WrenchStamped
import numpy as np
from rcl_interfaces.msg import FloatingPointRange
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from sensor_msgs.msg import Temperature
from sma_core.drive import command_from_currents
from sma_core.processes import stop_on_signals
from sma_core.record import load_record
from sma_core.record import RecordError
from sma_core.rig import load_rig
from sma_core.rig import RigError
from sma_msgs.msg import DriveCommand
from sma_msgs.msg import Rig as RigMsg
from sma_msgs.msg import Sample

from .contract import COMMAND_QOS
from .contract import COMMAND_TOPIC
from .contract import DIAGNOSTICS_QOS
from .contract import DIAGNOSTICS_TOPIC
from .contract import JOINT_NAME
from .contract import JOINT_STATES_TOPIC
from .contract import LOAD_CELL_TOPIC
from .contract import MIRROR_QOS
from .contract import RIG_QOS
from .contract import RIG_TOPIC
from .contract import rig_message
from .contract import ns_to_stamp
from .contract import SAMPLE_WRITER_QOS
from .contract import SAMPLE_TOPIC
from .contract import SHAFT_FRAME
from .contract import WIRE_FRAMES
from .contract import WIRE_TEMPERATURE_TOPICS

EXIT_CONFIGURATION = 2


def _descriptor(description, floating=None):
    d = ParameterDescriptor(description=description, read_only=True)
    if floating is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(floating[0]),
                                                     to_value=float(floating[1]), step=0.0)]
    return d


def playback_rows(rec, rig):
    """The record as Sample field arrays: (t, sequence, fields dict)."""
    n = len(rec)
    t = np.asarray(rec.t, dtype=float)
    nan = np.full(n, math.nan)
    if rec.has('i_a') and rec.has('i_b'):
        i_a, i_b = np.asarray(rec['i_a']), np.asarray(rec['i_b'])
    else:
        u = np.clip(np.asarray(rec['u']), -rig.u_max, rig.u_max)
        i_a, i_b = rig.i_bias + rig.i_gain * u, rig.i_bias - rig.i_gain * u
    extra = rec.extra
    if rec.has('u'):
        u = np.asarray(rec['u'])
    elif 'u_applied' in extra:  # a bag with drive cuts: u is NaN where the drive was cut
        u = np.asarray(extra['u_applied'], dtype=float)
    else:
        u = command_from_currents(i_a, i_b, rig)
    fields = {
        'theta': np.asarray(rec['theta']),
        'torque': np.asarray(rec['torque']) if rec.has('torque') else nan,
        'temperature_a': np.asarray(rec['T_a']) if rec.has('T_a') else nan,
        'temperature_b': np.asarray(rec['T_b']) if rec.has('T_b') else nan,
        'current_a': i_a, 'current_b': i_b, 'u': u,
        'u_requested': (np.asarray(extra['u_requested'], dtype=float)
                        if 'u_requested' in extra else u),
        'safety': (np.asarray(extra['safety'], dtype=float).astype(int)
                   if 'safety' in extra else np.zeros(n, dtype=int)),
    }
    if 'sequence' in extra:
        seq = np.asarray(extra['sequence'], dtype=np.int64)
        seq = seq - seq[0]
    else:
        seq = np.arange(n, dtype=np.int64)
        period = rec.sample_period if n > 1 else 1.0
        for a, b in zip(rec.segments[:-1], rec.segments[1:]):
            jump = max(1, int(round((t[b.start] - t[a.stop - 1]) / period))) - 1
            seq[b.start:] += max(jump, 0)
    return t, seq, fields


class ReplayNode(Node):
    """Plays a record on the driver contract; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__('replay', **kwargs)
        path = self.declare_parameter('record', '', _descriptor(
            'The record: a measurement CSV, a rosbag2 directory, or several comma-separated '
            'files of one experiment.')).value
        on_gap = self.declare_parameter('on_gap', 'refuse', _descriptor(
            'A gap longer than 10 sample periods: "refuse" (error) or "split" (play the '
            'segments, the sequence jumps over the gap).')).value
        rig_path = self.declare_parameter('rig', '', _descriptor(
            'The recorded bench: a rig YAML file or a shipped rig by name, for the drive law '
            '(currents from u, or u from currents) and announced on /sma/rig; "" = the '
            'documented defaults.')).value
        self.speed = self.declare_parameter('speed', 1.0, _descriptor(
            'Playback speed, times real time.', floating=(0.01, 1000.0))).value
        self.loop = self.declare_parameter('loop', False, _descriptor(
            'Start again at the end (the sequence keeps counting).')).value
        self.wait_for_subscriber = self.declare_parameter('wait_for_subscriber', True, _descriptor(
            'Hold playback until something subscribes to /sma/sample.')).value
        self.exit_at_end = self.declare_parameter('exit_at_end', False, _descriptor(
            'Exit when the record has been played (else stay, publishing diagnostics).')).value
        self.publish_mirrors = self.declare_parameter('publish_mirrors', True, _descriptor(
            'Publish the standard-message mirrors.')).value
        if not path:
            raise ValueError('parameter record is empty: give a CSV file or a bag directory')
        try:
            rig = load_rig(rig_path or None)
            paths = [p.strip() for p in path.split(',') if p.strip()]
            rec = load_record(paths if len(paths) > 1 else paths[0], on_gap=on_gap)
        except (RecordError, RigError, ValueError) as error:
            raise ValueError(f'parameter record: {error}') from None
        if not hasattr(rec, 't'):
            raise ValueError(f'parameter record: {path} is a wire test, not a measurement record')
        self.record = rec
        self.t, self.seq, self.fields = playback_rows(rec, rig)
        self.has_torque = rec.has('torque')
        self._sample_pub = self.create_publisher(Sample, SAMPLE_TOPIC, SAMPLE_WRITER_QOS)
        self._joint_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, MIRROR_QOS)
        self._wrench_pub = (self.create_publisher(WrenchStamped, LOAD_CELL_TOPIC, MIRROR_QOS)
                            if self.has_torque else None)
        self._temp_pubs = [self.create_publisher(Temperature, topic, MIRROR_QOS)
                           for topic in WIRE_TEMPERATURE_TOPICS]
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        self._rig_pub = self.create_publisher(RigMsg, RIG_TOPIC, RIG_QOS)
        self._rig_pub.publish(rig_message(rig, self.get_clock().now().nanoseconds))
        self.commands_ignored = 0
        self.create_subscription(DriveCommand, COMMAND_TOPIC, self._on_command, COMMAND_QOS)
        self.create_timer(1.0, self._publish_diagnostics)
        self.published = 0
        self.state = 'waiting'
        self.plays = 0

    def _on_command(self, msg):
        self.commands_ignored += 1

    def run(self, stop):
        f = self.fields
        n = len(self.t)
        if self.wait_for_subscriber:
            self.get_logger().info(f'holding playback until {SAMPLE_TOPIC} has a subscriber')
            while not stop.is_set() and self._sample_pub.get_subscription_count() == 0:
                time.sleep(0.01)
        self.get_logger().info(f'playing {self.record.describe()} ({n} samples) at '
                               f'{self.speed:g}x real time')
        seq_offset = 0
        while not stop.is_set():
            self.state = 'playing'
            wall0 = time.monotonic()
            sys0 = time.time_ns()
            t0 = self.t[0]
            prev_theta = prev_t = None
            for k in range(n):
                if stop.is_set():
                    break
                due = wall0 + (self.t[k] - t0) / self.speed
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                stamp = ns_to_stamp(sys0 + int((self.t[k] - t0) / self.speed * 1e9), TimeMsg())
                msg = Sample()
                msg.header.stamp = stamp
                msg.header.frame_id = SHAFT_FRAME
                msg.sequence = int(self.seq[k] + seq_offset)
                for name in ('theta', 'torque', 'temperature_a', 'temperature_b', 'current_a',
                             'current_b', 'u', 'u_requested'):
                    setattr(msg, name, float(f[name][k]))
                msg.safety = int(f['safety'][k])
                self._sample_pub.publish(msg)
                self.published += 1
                if self.publish_mirrors:
                    joint = JointState()
                    joint.header.stamp = stamp
                    joint.name = [JOINT_NAME]
                    joint.position = [msg.theta]
                    dt = (self.t[k] - prev_t) if prev_t is not None else 0.0
                    joint.velocity = [(msg.theta - prev_theta) / dt if dt > 0 else 0.0]
                    prev_theta, prev_t = msg.theta, self.t[k]
                    self._joint_pub.publish(joint)
                    if self._wrench_pub is not None:
                        w = WrenchStamped()
                        w.header.stamp = stamp
                        w.header.frame_id = SHAFT_FRAME
                        w.wrench.torque.z = msg.torque
                        self._wrench_pub.publish(w)
                    for pub, frame, value in zip(self._temp_pubs, WIRE_FRAMES,
                                                 (msg.temperature_a, msg.temperature_b)):
                        temp = Temperature()
                        temp.header.stamp = stamp
                        temp.header.frame_id = frame
                        temp.temperature = value
                        pub.publish(temp)
            self.plays += 1
            if not self.loop or stop.is_set():
                break
            seq_offset += int(self.seq[-1]) + 1
        self.state = 'finished'
        self.get_logger().info(f'finished: {self.published} samples published')
        self._publish_diagnostics()

    def _publish_diagnostics(self):
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        s = DiagnosticStatus(name=f'{self.get_name()}: playback',
                             hardware_id=str(self.record.sources[0]) if self.record.sources else '')
        s.level = DiagnosticStatus.OK
        s.message = f'{self.state}: {self.published} of {len(self.t)} samples'
        s.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ('state', self.state), ('published', self.published), ('samples', len(self.t)),
            ('plays', self.plays), ('speed', f'{self.speed:g}'),
            ('segments', len(self.record.segments)),
            ('commands_ignored', self.commands_ignored))]
        array.status = [s]
        self._diag_pub.publish(array)


def main(args=None):
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = stop_on_signals()
    try:
        node = ReplayNode()
    except ValueError as error:
        print(f'replay: error: {error}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return EXIT_CONFIGURATION
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, name='replay-executor', daemon=True)
    spinner.start()
    try:
        node.run(stop)
        while not stop.is_set() and not node.exit_at_end:
            time.sleep(0.1)
    finally:
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=2.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
