"""sine_recorder: drive the bench with a sine (or identification) command and keep every Sample.

Used by ``./sma bench``. ``profile:=random_steps`` replaces the sine by the
identification command of ``sma_core.identify.excitation.random_steps``
(multi-level holds from 0.3 s to 6 s, seeded by ``profile_seed``), which
excites every link the diagnosis tests.

It answers the sma_msgs/Sample on /sma/sample (the latest of those waiting,
taken by polling, see ``sma_plant.polled``) with a DriveCommand on
/sma/command, ``u = offset + amplitude sin(2 pi frequency t)`` with ``t`` the
answered sample's stamp less the first sample's stamp, stamped with the
answered sample's stamp (so a lockstep plant knows the answer came). The
driver applies it from its next tick on. It records every sample from the
first one with the drive enabled (``safety == 0``) for ``duration`` seconds of
sample time, writes them to ``out`` (a NumPy ``.npz``, written to a temporary
name and renamed) and exits 0. Without samples for ``start_timeout`` s before
the start, or ``stall_timeout`` s after it, it exits 1 naming the wait.

Works the same with a real-time plant and a faster-than-real-time one: it
follows the samples' stamps, never a clock.
"""

import math
import os
import sys
import tempfile
import time

from rcl_interfaces.msg import FloatingPointRange
from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sma_msgs.msg import DriveCommand
from sma_msgs.msg import Sample

from sma_core.contract import COMMAND_TOPIC
from sma_core.contract import SAMPLE_TOPIC
from sma_ros.messages import stamp_to_ns
from sma_ros.polled import PolledSubscription
from sma_ros.profiles import COMMAND_QOS
from sma_ros.profiles import SAMPLE_QOS

#: Time grid of the random_steps profile, s.
STEP_GRID = 1e-3

#: Poll period of the sample subscription when nothing is waiting, s.
POLL = 50e-6

#: Fields of each Sample kept in the .npz, with their dtype.
FIELDS = (('stamp_ns', np.int64), ('sequence', np.uint64), ('theta', float), ('torque', float),
          ('temperature_a', float), ('temperature_b', float), ('current_a', float),
          ('current_b', float), ('u', float), ('u_requested', float), ('safety', np.uint8))


def _float_param(node, name, default, description, lower, upper):
    d = ParameterDescriptor(description=description, read_only=True,
                            floating_point_range=[FloatingPointRange(from_value=lower,
                                                                     to_value=upper)])
    return node.declare_parameter(name, default, d).value


class SineRecorder(Node):

    def __init__(self):
        super().__init__('sine_recorder', start_parameter_services=False)
        self.amplitude = _float_param(self, 'amplitude', 3.0, 'Sine amplitude of u (-).',
                                      0.0, 100.0)
        self.frequency = _float_param(self, 'frequency', 0.1, 'Sine frequency, Hz.', 0.0, 1000.0)
        self.offset = _float_param(self, 'offset', 0.0, 'Offset of u (-).', -100.0, 100.0)
        self.duration = _float_param(self, 'duration', 60.0, 'Length of the record, s of '
                                     'sample time.', 1e-3, 1e6)
        self.start_timeout = _float_param(self, 'start_timeout', 60.0, 'Wait for the first '
                                          'enabled sample, wall-clock s.', 0.1, 3600.0)
        self.stall_timeout = _float_param(self, 'stall_timeout', 5.0, 'Longest gap between '
                                          'samples once recording, wall-clock s.', 0.1, 3600.0)
        self.profile = self.declare_parameter('profile', 'sine', ParameterDescriptor(
            description="Command profile: 'sine' (offset + amplitude sin(2 pi frequency t)) "
            "or 'random_steps' (identification holds, amplitude = largest |u|).",
            read_only=True)).value
        if self.profile not in ('sine', 'random_steps'):
            raise ValueError(f"parameter profile: {self.profile!r} is not 'sine' or 'random_steps'")
        self.profile_seed = self.declare_parameter('profile_seed', 0, ParameterDescriptor(
            description='Seed of the random_steps profile.', read_only=True,
            integer_range=[IntegerRange(from_value=0, to_value=2**31 - 1)])).value
        self._steps = None
        if self.profile == 'random_steps':
            from sma_core.identify.excitation import random_steps
            grid = np.arange(0.0, self.duration + 10.0, STEP_GRID)
            self._steps = random_steps(grid, seed=self.profile_seed, u_max=self.amplitude)
        self.out = self.declare_parameter('out', '', ParameterDescriptor(
            description='Output .npz file of the recorded samples.', read_only=True)).value
        if not self.out:
            raise ValueError('parameter out: give the output file, e.g. -p out:=/tmp/samples.npz')
        self._rows = []
        self._first_stamp = None
        self._start_stamp = None
        self.done = False
        self.last_sample_wall = None
        self._pub = self.create_publisher(DriveCommand, COMMAND_TOPIC, COMMAND_QOS)
        self.samples = PolledSubscription(self, Sample, SAMPLE_TOPIC, SAMPLE_QOS)

    def command(self, t):
        if self._steps is not None:
            return float(self._steps[min(int(t / STEP_GRID), self._steps.size - 1)])
        return self.offset + self.amplitude * math.sin(2.0 * math.pi * self.frequency * t)

    def describe(self):
        if self._steps is not None:
            return f'random steps (seed {self.profile_seed}, |u| <= {self.amplitude:g})'
        return f'u = {self.offset:g} + {self.amplitude:g} sin(2 pi {self.frequency:g} t)'

    def on_samples(self, msgs):
        """Record the new samples and answer the latest with the command for its time."""
        self.last_sample_wall = time.monotonic()
        for msg in msgs:
            stamp = stamp_to_ns(msg.header.stamp)
            if self._first_stamp is None:
                self._first_stamp = stamp
                self.get_logger().info(f'first sample (sequence {msg.sequence}): commanding '
                                       f'{self.describe()}')
            if self._start_stamp is None and msg.safety == 0:
                self._start_stamp = stamp
                self.get_logger().info(f'drive enabled at sequence {msg.sequence}: recording '
                                       f'{self.duration:g} s')
            if self._start_stamp is not None:
                if (stamp - self._start_stamp) * 1e-9 >= self.duration - 1e-9:
                    self.done = True
                    return
                self._rows.append((stamp, msg.sequence, msg.theta, msg.torque,
                                   msg.temperature_a, msg.temperature_b, msg.current_a,
                                   msg.current_b, msg.u, msg.u_requested, msg.safety))
        last = msgs[-1]
        reply = DriveCommand()
        reply.header.stamp = last.header.stamp
        reply.header.frame_id = last.header.frame_id
        reply.u = self.command((stamp_to_ns(last.header.stamp) - self._first_stamp) * 1e-9)
        self._pub.publish(reply)

    def write(self):
        columns = {name: np.array([row[j] for row in self._rows], dtype=dtype)
                   for j, (name, dtype) in enumerate(FIELDS)}
        meta = {'amplitude': self.amplitude, 'frequency': self.frequency, 'offset': self.offset,
                'duration': self.duration}
        directory = os.path.dirname(os.path.abspath(self.out))
        os.makedirs(directory, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix='.samples.', suffix='.npz', dir=directory)
        try:
            with os.fdopen(fd, 'wb') as f:
                np.savez(f, **columns, **{f'meta_{k}': v for k, v in meta.items()})
            os.replace(tmp, self.out)
        except BaseException:
            os.unlink(tmp)
            raise
        return len(self._rows)


def main(args=None):
    try:
        rclpy.init(args=args)
        try:
            node = SineRecorder()
        except ValueError as error:
            print(f'sine_recorder: error: {error}', file=sys.stderr)
            return 2
        started = time.monotonic()
        while not node.done:
            msgs = node.samples.take_all()
            if msgs:
                node.on_samples(msgs)
                continue
            time.sleep(POLL)
            now = time.monotonic()
            if node._start_stamp is None:
                if now - started > node.start_timeout:
                    if node.last_sample_wall is None:
                        why = (f'no sample on {SAMPLE_TOPIC}: is the plant running, on the '
                               f'same ROS_DOMAIN_ID ({os.environ.get("ROS_DOMAIN_ID", "0")})?')
                    else:
                        why = ('samples arrive but the drive never came on (safety != 0): see '
                               'the plant\'s log and /diagnostics')
                    print(f'sine_recorder: error: within {node.start_timeout:g} s, {why}',
                          file=sys.stderr)
                    return 1
            elif now - node.last_sample_wall > node.stall_timeout:
                print(f'sine_recorder: error: samples stopped for more than '
                      f'{node.stall_timeout:g} s after {len(node._rows)} recorded',
                      file=sys.stderr)
                return 1
        n = node.write()
        node.get_logger().info(f'wrote {n} samples to {node.out}')
        node.destroy_node()
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
