"""controller: FL or SMC, position or torque, on the 500 Hz loop (sma_core.control).

Moves data between the topics and ``sma_core.control.Controller``: sma_msgs/Sample
from sma/sample in; sma_msgs/DriveCommand on sma/command and
sma_msgs/ControllerState on sma/controller/state (reference, xi estimates, s, U,
u, saturation, safe state and why) out, every period. The reference is a
generator (``reference.kind``) or std_msgs/Float64 on ``reference.topic``.
The model is the rig the driver announces on sma/rig, waited for at start,
unless ``rig`` names one; a mode that cannot run on it exits 2 with the reason.
The loop computes on each new sample as it arrives, and a steady-clock timer of
``rate_hz`` is its watchdog (``trigger:=sample``, ``sma_core.control.trigger``);
``trigger:=timer``: the timer computes on the samples waiting at each tick
(``sma_ros.polled``). Each command names the sample it answers, so the driver
measures the latency. With ``use_sim_time:=true`` the loop runs once per sample,
stamped with it.
Parameters: ``sma_control.parameters``; the safe state: docs/control.md.

Run: ``ros2 run sma_control controller --ros-args -p mode:=torque`` (the plant running).
"""

import math
import sys
import time
import traceback

from rclpy.clock import Clock
from rclpy.clock import ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sma_core import contract
from sma_core.assignments import build_model
from sma_core.control.controller import Controller
from sma_core.control.controller import ControlStep
from sma_core.control.controller import Measurement
from sma_core.control.gains import GAINS
from sma_core.control.gains import SETTINGS
from sma_core.control.references import Reference
from sma_core.control.references import SampledReference
from sma_core.control.trigger import SampleTrigger
from sma_core.rig import load_rig
from sma_msgs.msg import ControllerState
from sma_msgs.msg import DriveCommand
from sma_msgs.msg import Sample
from sma_ros.messages import fill_command
from sma_ros.messages import fill_controller_state
from sma_ros.messages import stamp_to_ns
from sma_ros.parameters import ConfigurationError
from sma_ros.parameters import declare
from sma_ros.parameters import on_change
from sma_ros.polled import PolledSubscription
from sma_ros.qos import profile
from sma_ros.realtime import apply as apply_realtime
from sma_ros.rig_listener import RigListener
from sma_ros.runner import run
from std_msgs.msg import Float64

from .parameters import CONTROLLER as TABLE
from .parameters import REFERENCE


class ControllerNode(Node):
    """The controller; ConfigurationError naming a refused start-up value."""

    def __init__(self, **kwargs):
        super().__init__('controller', **kwargs)
        self.p = declare(self, TABLE)
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._t0_ns = self._steady.now().nanoseconds
        self.rigs = RigListener(self)

    def start(self, rig, from_driver):
        """Build the controller on ``rig`` and start the loop; ConfigurationError if it cannot run."""
        self.rigs.in_use = rig
        p = self.p
        try:
            model = build_model(rig, (), p['model_parameters'],
                                names=('rig', 'effects', 'model_parameters'))
        except ValueError as error:
            raise ConfigurationError(f'parameter {error}') from None
        if p['mode'] == 'torque' and not model['k_load'] > 0:
            whose = (f"the driver's rig ({rig.source}, announced on {contract.RIG_TOPIC})"
                     if from_driver else f'the rig {rig.source}')
            raise ConfigurationError(
                f'mode torque needs an elastic load, and {whose} has k_load = 0: run the driver '
                'on a rig with a load (e.g. -p rig:=torque) or give the controller one')
        self.controller = Controller(model, p['law'], p['mode'], gains={n: p[n] for n in GAINS},
                                     settings={n: p[n] for n in SETTINGS})
        self.controller.warm_up()
        # the loop's time (and the reference's) starts now, after the seconds of start-up
        self._t0_ns = self._steady.now().nanoseconds
        self._reference_sub = None
        self.controller.reference = self._make_reference(self._reference_values())
        self._command, self._state = DriveCommand(), ControllerState()
        self._command_pub = self.create_publisher(DriveCommand, contract.COMMAND_TOPIC,
                                                  profile(contract.COMMAND_QOS))
        self._state_pub = self.create_publisher(ControllerState, contract.CONTROLLER_STATE_TOPIC,
                                                profile(contract.STATE_QOS))
        self._was_safe = None
        apply_realtime(self, p)   # after the warm-up's compile, before the loop
        qos = profile(contract.SAMPLE_QOS)
        self._newest = (0, 0)   # (sequence, stamp ns) of the newest sample observed
        if self.sim_time:
            self.create_subscription(Sample, contract.SAMPLE_TOPIC, self._on_sample, qos)
        elif p['trigger'] == 'sample':
            self._trigger = SampleTrigger(1.0 / p['rate_hz'])
            self.create_subscription(Sample, contract.SAMPLE_TOPIC, self._on_arrival, qos)
            self.create_timer(1.0 / p['rate_hz'], self._on_watchdog, clock=self._steady)
        else:
            # the EventsExecutor runs every subscription, whatever its group: queue for the timer
            self._samples = PolledSubscription(self, Sample, contract.SAMPLE_TOPIC, qos,
                                               queued=p['executor'] == 'events')
            self.create_timer(1.0 / p['rate_hz'], self._on_timer, clock=self._steady)
        on_change(self, TABLE, check=self._check, apply=self._apply)
        self.get_logger().info(
            f'{p["law"]} {p["mode"]} control at {p["rate_hz"]:g} Hz '
            f'({self._timing_description()}), reference '
            f'{self._reference_description()}, model on the rig {rig.source}'
            + (' (announced by the driver)' if from_driver else ''))

    # ------------------------------------------------------------ parameters
    def _reference_values(self, changes=None):
        values = {n: self.get_parameter(f'reference.{n}').value for n in REFERENCE}
        values['kind'] = self.get_parameter('reference.kind').value
        values.update(changes or {})
        return values

    def _make_reference(self, values):
        """A reference starting now; ValueError naming a bad value."""
        now = self._now()
        if values['kind'] == 'topic':
            self._topic_reference = SampledReference(self.p['rate_hz'], initial=values['offset'])
            if self._reference_sub is None:
                self._reference_sub = self.create_subscription(
                    Float64, self.p['reference.topic'], self._on_reference,
                    profile(contract.REFERENCE_QOS))
            reference = self._topic_reference
        else:
            reference = Reference(values['kind'], **{k: v for k, v in values.items() if k != 'kind'})
        return lambda t: reference(t - now)

    def _timing_description(self):
        if self.sim_time:
            return 'per sample, sim time'
        if self.p['trigger'] == 'sample':
            return 'on each new sample, steady-clock timer as the watchdog'
        return 'steady-clock timer'

    def _reference_description(self):
        v = self._reference_values()
        if v['kind'] == 'constant':
            return f'constant {v["offset"]:g}'
        if v['kind'] == 'topic':
            return f'from {self._reference_sub.topic_name}'
        return f'{v["kind"]} amplitude {v["amplitude"]:g} at {v["frequency"]:g} Hz'

    def _check(self, changes):
        """The core's checks of a live change (ValueError: refused, with the reason)."""
        self.controller.check_change(
            gains={n: v for n, v in changes.items() if n in GAINS},
            settings={n: v for n, v in changes.items() if n in SETTINGS},
            law=changes.get('law'), mode=changes.get('mode'))
        ref = {n.split('.', 1)[1]: v for n, v in changes.items() if n.startswith('reference.')}
        values = self._reference_values(ref)
        if ref and values['kind'] != 'topic':
            Reference(values['kind'], **{k: v for k, v in values.items() if k != 'kind'})

    def _apply(self, changes):
        self.p.update(changes)
        gains = {n: v for n, v in changes.items() if n in GAINS}
        if gains:
            self.controller.set_gains(gains)
        settings = {n: v for n, v in changes.items() if n in SETTINGS}
        if settings:
            self.controller.set_settings(settings)
        if 'law' in changes or 'mode' in changes:
            self.controller.configure(changes.get('law'), changes.get('mode'))
            self.get_logger().info(f'now {self.controller.law} {self.controller.mode} control')
        if any(n.startswith('reference.') for n in changes):
            self.controller.reference = self._make_reference(self._reference_values())
            self.get_logger().info(f'reference {self._reference_description()} from now')

    # ------------------------------------------------------------ the loop
    def _now(self):
        """Controller time, s: steady clock since start (real time) or sim time."""
        if self.sim_time:
            return self.get_clock().now().nanoseconds * 1e-9
        return (self._steady.now().nanoseconds - self._t0_ns) * 1e-9

    def _step(self, msgs, t, compute=True):
        """Observe ``msgs`` at ``t``; with ``compute``, the step of the law (else None)."""
        try:
            for m in msgs:
                self.controller.observe(Measurement(t, m.theta, m.torque, m.temperature_a,
                                                    m.temperature_b))
                self._newest = (m.sequence, stamp_to_ns(m.header.stamp))
            return self.controller.command(t) if compute else None
        except Exception as error:  # a bug must stop the commands, not the node
            self.get_logger().error(f'internal error, output held safe: {error!r}\n'
                                    f'{traceback.format_exc()}', throttle_duration_sec=5.0)
            self.controller.reset()
            nan = math.nan
            return ControlStep(t, nan, nan, nan, nan, nan, nan, nan, nan, nan, False, True,
                               f'internal error: {error!r}')

    # Each period is stamped with the instant its callback started, read beside the loop's
    # own clock, so the states' stamps are the instants the loop decided on.
    def _on_timer(self):
        stamp_ns = self.get_clock().now().nanoseconds
        self._publish(self._step(self._samples.take_all(), self._now()), stamp_ns)

    def _on_arrival(self, msg):
        stamp_ns, now = self.get_clock().now().nanoseconds, self._now()
        sample_ns = stamp_to_ns(msg.header.stamp)
        compute = self._trigger.sample(sample_ns, now, time.time_ns() - sample_ns)
        step = self._step([msg], now, compute)
        if step is not None:
            self._publish(step, stamp_ns)

    def _on_watchdog(self):
        stamp_ns, now = self.get_clock().now().nanoseconds, self._now()
        if self._trigger.watchdog(now):
            self._publish(self._step([], now), stamp_ns)

    def _on_sample(self, msg):
        stamp_ns = stamp_to_ns(msg.header.stamp)
        self._publish(self._step([msg], stamp_ns * 1e-9), stamp_ns)

    def _on_reference(self, msg):
        try:
            self._topic_reference.set(msg.data)
        except ValueError as error:
            self.get_logger().warning(f'reference {msg.data!r} ignored: {error}',
                                      throttle_duration_sec=1.0)

    def _publish(self, step, stamp_ns):
        if not self.context.ok():
            return
        sequence, sample_ns = self._newest
        if not step.safe_state:
            self._command_pub.publish(fill_command(self._command, step.u, stamp_ns, sequence,
                                                   sample_ns))
        self._state_pub.publish(fill_controller_state(self._state, step, self.controller.law,
                                                      self.controller.mode, stamp_ns, sequence))
        if step.safe_state != self._was_safe:
            if step.safe_state:
                self.get_logger().warning(f'safe state: {step.reason}; no command is sent '
                                          '(the driver watchdog cuts the drive)')
            elif self._was_safe is not None:
                self.get_logger().info('measurements valid again: control resumed')
            self._was_safe = step.safe_state


def _make(stop):
    """The node, started on its rig: the parameter's, or the driver's once announced."""
    node = ControllerNode()
    rig = load_rig(node.p['rig']) if node.p['rig'] else node.rigs.wait(stop)
    if rig is None:  # stopped while waiting
        node.destroy_node()
        return None
    node.start(rig, not node.p['rig'])
    return node


def _executor(node):
    if node.p['executor'] == 'single':
        return SingleThreadedExecutor()
    # spun with spin_once from the main thread: this rclpy's EventsExecutor never ran a timer
    # under spin(), and ran one only once when spun in a second thread (docs/control.md)
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


def main(args=None):
    return run(_make, 'controller', args=args, executor=_executor)


if __name__ == '__main__':
    sys.exit(main())
