"""controller: FL or SMC, position or torque, on the 500 Hz loop (sma_core.control).

Moves data between the topics and ``sma_core.control.Controller``:

- reads sma_msgs/Sample on /sma/sample (the driver contract, docs/driver-contract.md);
- each period publishes sma_msgs/DriveCommand on /sma/command and
  sma_msgs/ControllerState on /sma/controller/state (reference, xi estimates,
  sliding variable s, virtual input U, command u, saturation, safe state and
  its reason), so a person can plot why it did what it did;
- the reference comes from a generator (``reference.kind:=constant|step|sine|
  square|chirp`` and its parameters) or from a topic (``reference.kind:=topic``:
  std_msgs/Float64 on ``reference.topic``, rad or N*m).

Timing. The loop runs on a timer of ``rate_hz`` on the steady clock (not ROS
time), unless ``use_sim_time:=true``: then the plant is the clock and the loop
runs once per sample, on that sample, stamped with its stamp (so the lockstep
plant, ``real_time:=false``, gets the command answering each sample). In real
time the timer callback takes the samples waiting on the subscription itself
(``sma_plant.polled``: one executor wake-up per period instead of two) and
feeds every one to the estimators, then computes the command from the newest.

Safe state. No sample for ``stale_periods`` periods, or a sample with a needed
channel NaN/inf, stops the commands: nothing is published on /sma/command (the
driver's watchdog, which owns the hard cut-off, cuts the currents), the state
message says ``safe_state: true`` and why, and a warning is logged once. A
valid, fresh sample resumes the loop bumplessly (sma_core.control.controller).

Parameters: ``law`` (fl|smc) and ``mode`` (position|torque), every gain
``<mode>.<law>.<gain>`` and the settings of sma_core.control.gains, each with
its description and range; a value out of range or inconsistent is refused
with the reason and nothing changes.

Model. The controller's internal model is the rig the driver announces on
/sma/rig (sma_msgs/Rig, transient local), waited for at start, unless ``rig``
names one (a shipped rig or a YAML file); ``model_parameters`` ("name=value")
change its parameters. A mode that cannot run on that rig (torque without an
elastic load) exits with status 2 and the reason; it never guesses. ``executor`` (single|
events), ``timing_log`` (npz of the timer's instants, written at exit) and
``timing_skip_s`` serve the loop-timing benchmark.

Run: ``ros2 run sma_control controller --ros-args -p mode:=torque`` (the plant running)
(here ``./sma run sma_control controller ...``).
"""

import collections
import math
import os
import sys
import time
import traceback

from rcl_interfaces.msg import FloatingPointRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.clock import Clock
from rclpy.clock import ClockType
from rclpy.exceptions import InvalidParameterValueException
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sma_core.control.controller import Controller
from sma_core.control.controller import ControlStep
from sma_core.control.controller import Measurement
from sma_core.control.gains import GAINS
from sma_core.control.gains import LAWS
from sma_core.control.gains import MODES
from sma_core.control.gains import SETTINGS
from sma_core.control.references import KINDS
from sma_core.control.references import Reference
from sma_core.control.references import SampledReference
from sma_core.model import Model
from sma_core.processes import stop_on_signals
from sma_core.rig import load_rig
from sma_core.rig import RigError
from sma_msgs.msg import ControllerState
from sma_msgs.msg import DriveCommand
from sma_msgs.msg import Rig as RigMsg
from sma_msgs.msg import Sample
from sma_plant.contract import COMMAND_QOS
from sma_plant.contract import COMMAND_TOPIC
from sma_plant.contract import ns_to_stamp
from sma_plant.contract import RIG_QOS
from sma_plant.contract import RIG_TOPIC
from sma_plant.contract import rig_from_message
from sma_plant.contract import SAMPLE_QOS
from sma_plant.contract import SAMPLE_TOPIC
from sma_plant.contract import stamp_to_ns
from sma_plant.polled import PolledSubscription
from std_msgs.msg import Float64

STATE_TOPIC = '/sma/controller/state'
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
REFERENCE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
EXIT_CONFIGURATION = 2
EXECUTORS = ('single', 'events')

#: Reference generator parameters: name -> (default, description, range).
REFERENCE_PARAMETERS = {
    'amplitude': (0.0, 'Reference amplitude, rad (position) or N*m (torque).', (-10.0, 10.0)),
    'frequency': (0.5, 'Sine/square frequency, chirp start frequency, Hz.', (1e-3, 100.0)),
    'offset': (0.0, 'Reference offset, rad or N*m.', (-10.0, 10.0)),
    'start': (0.0, 'Start of the reference after it is (re)set, s.', (0.0, 1e6)),
    'frequency_end': (2.0, 'Chirp end frequency, Hz.', (1e-3, 100.0)),
    'sweep_duration': (20.0, 'Chirp sweep duration, s.', (1e-3, 1e6)),
}


class ConfigurationError(ValueError):
    """A start-up parameter the controller cannot run with; the message names it."""


def parse_assignments(entries):
    """["name=value", ...] -> {name: float}; raises ConfigurationError naming a bad entry."""
    values = {}
    for entry in entries:
        name, sep, text = entry.partition('=')
        if not sep or not name.strip():
            raise ConfigurationError(f'model_parameters: {entry!r} is not name=value (e.g. R=31)')
        try:
            values[name.strip()] = float(text)
        except ValueError:
            raise ConfigurationError(f'model_parameters: {entry!r}: {text!r} is not a number') \
                from None
    return values


def _descriptor(description, floating=None, read_only=False, constraints=''):
    d = ParameterDescriptor(description=description, read_only=read_only,
                            additional_constraints=constraints)
    if floating is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(floating[0]),
                                                     to_value=float(floating[1]), step=0.0)]
    return d


class ShiftedReference:
    """A reference whose time starts when it was set (``t0`` on the controller's clock)."""

    def __init__(self, reference, t0):
        self.reference = reference
        self.t0 = t0

    def __call__(self, t):
        return self.reference(t - self.t0)


class QueuedSubscription:
    """A subscription whose callback queues the messages; ``take_all`` returns them, oldest first.

    The queue keeps the newest ``qos.depth`` messages, as the polled subscription's reader does.
    """

    def __init__(self, node, msg_type, topic, qos):
        self._queue = collections.deque(maxlen=qos.depth)
        self.subscription = node.create_subscription(msg_type, topic, self._receive, qos)

    def _receive(self, msg):
        self._queue.append(msg)

    def take_all(self):
        out = []
        queue = self._queue
        while queue:
            out.append(queue.popleft())
        return out


class ControllerNode(Node):
    """The controller node. Raises ConfigurationError on a bad start-up configuration."""

    def __init__(self, **kwargs):
        super().__init__('controller', **kwargs)
        self._declare()
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._t0_ns = self._steady.now().nanoseconds
        self.rig = None               # the rig of the controller's model, once chosen
        self.rig_from_driver = False  # True: the driver's announced rig (no rig parameter)
        self.announced = None         # the last rig the driver announced (sma_core.rig.Rig)
        self._rig_sub = self.create_subscription(RigMsg, RIG_TOPIC, self._on_rig, RIG_QOS)

    def choose_rig(self):
        """The rig parameter's rig; None when it is empty (take the driver's, once announced)."""
        value = self.get_parameter('rig').value
        if not value:
            return None
        try:
            return load_rig(value)
        except RigError as error:
            raise ConfigurationError(f'parameter rig: {error}') from None

    def _on_rig(self, msg):
        try:
            rig = rig_from_message(msg)
        except RigError as error:
            self.get_logger().error(f'{RIG_TOPIC}: the driver announced a rig that is refused: '
                                    f'{error}', throttle_duration_sec=10.0)
            return
        self.announced = rig
        if self.rig is not None and rig.to_mapping() != self.rig.to_mapping():
            differ = [k for k, v in rig.to_mapping().items() if getattr(self.rig, k) != v]
            self.get_logger().warning(
                f'the driver announces the rig {rig.source}, which differs from the model\'s '
                f'({self.rig.source}) in {", ".join(differ)}; the model is kept: restart the '
                'controller to take the driver\'s')

    def start(self, rig, from_driver=False):
        """Build the controller on ``rig`` and start the loop; ConfigurationError if it cannot run."""
        self.rig = rig
        self.rig_from_driver = from_driver
        self._build_controller(rig)
        self.controller.warm_up()
        # the loop's time (and the reference's) starts now, after the seconds of start-up
        self._t0_ns = self._steady.now().nanoseconds
        self.controller.reference = self._make_reference(self._reference_values())
        self._command_msg = DriveCommand()
        self._state_msg = ControllerState()
        self._command_pub = self.create_publisher(DriveCommand, COMMAND_TOPIC, COMMAND_QOS)
        self._state_pub = self.create_publisher(ControllerState, STATE_TOPIC, STATE_QOS)
        self._reference_sub = None
        self._make_reference_subscription()
        self._was_safe = None
        self._timing_setup()
        period = 1.0 / self.controller.settings['rate_hz']
        if self.sim_time:
            self._sample_sub = self.create_subscription(Sample, SAMPLE_TOPIC, self._on_sample,
                                                        SAMPLE_QOS)
            self._timer = None
        else:
            if self.executor_name == 'events':
                # the EventsExecutor runs every subscription's callback, whatever its group
                # (a polled one would raise): the callback queues the sample for the timer
                self._samples = QueuedSubscription(self, Sample, SAMPLE_TOPIC, SAMPLE_QOS)
            else:
                self._samples = PolledSubscription(self, Sample, SAMPLE_TOPIC, SAMPLE_QOS)
            self._timer = self.create_timer(period, self._on_timer, clock=self._steady)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.get_logger().info(
            f'{self.controller.law} {self.controller.mode} control at '
            f'{self.controller.settings["rate_hz"]:g} Hz '
            f'({"per sample, sim time" if self.sim_time else "steady-clock timer"}), '
            f'reference {self._reference_description()}, model on the rig {rig.source}'
            + (' (announced by the driver)' if from_driver else ''))

    # ------------------------------------------------------------ parameters
    def _param(self, name, default, descriptor):
        try:
            return self.declare_parameter(name, default, descriptor).value
        except InvalidParameterValueException as error:
            raise ConfigurationError(f'parameter {name}: {error}') from None
        except TypeError as error:
            raise ConfigurationError(f'parameter {name}: wrong type: {error}') from None

    def _declare(self):
        self._param('law', 'smc', _descriptor(
            'Control law: fl (feedback linearisation) or smc (sliding mode). May change live.',
            constraints='fl | smc'))
        self._param('mode', 'position', _descriptor(
            'Controlled output: position (theta, relative degree 3) or torque (load torque '
            'T_l = k_load theta, relative degree 1; needs k_load > 0 in the rig). May change live.',
            constraints='position | torque'))
        self._param('rig', '', _descriptor(
            'Rig of the controller\'s internal model: a shipped rig by name (e.g. torque) or a '
            'rig YAML file; "" (default) = the rig the driver announces on /sma/rig, waited for '
            'at start.', read_only=True))
        self.declare_parameter('model_parameters', Parameter.Type.STRING_ARRAY, _descriptor(
            'Internal model parameter values "name=value" (SI), e.g. "R=31" or "A_s=60".',
            read_only=True))
        for name, spec in GAINS.items():
            self._param(name, spec.default, _descriptor(
                f'{spec.doc} [{spec.unit}]; paper: {spec.paper:g}. May change live.',
                floating=(spec.lower, spec.upper)))
        for name, spec in SETTINGS.items():
            self._param(name, spec.default, _descriptor(
                f'{spec.doc} [{spec.unit}].' + (' Fixed at start.' if name == 'rate_hz'
                                                 else ' May change live.'),
                floating=(spec.lower, spec.upper), read_only=name == 'rate_hz'))
        self._param('reference.kind', 'constant', _descriptor(
            'Reference: constant, step, sine, square, chirp (generator) or topic '
            '(std_msgs/Float64 on reference.topic). A change restarts the reference now.',
            constraints=' | '.join(KINDS + ('topic',))))
        for name, (default, doc, rng) in REFERENCE_PARAMETERS.items():
            self._param(f'reference.{name}', default, _descriptor(doc, floating=rng))
        self._param('reference.topic', '/sma/reference', _descriptor(
            'Topic of the reference with reference.kind:=topic (std_msgs/Float64).',
            read_only=True))
        self._param('executor', 'events', _descriptor(
            'Executor: events (rclpy.experimental.EventsExecutor, default: the better one in '
            'the 60 s loop benchmark, docs/control.md) or single (SingleThreadedExecutor).',
            read_only=True, constraints='events | single'))
        self._param('timing_log', '', _descriptor(
            'If set, the steady-clock instants of the loop timer are written to this .npz at exit.',
            read_only=True))
        self._param('timing_skip_s', 0.0, _descriptor(
            'Start-up seconds left out of the timing log.', floating=(0.0, 3600.0),
            read_only=True))
        for name, choices in (('law', LAWS), ('mode', MODES)):
            value = self.get_parameter(name).value
            if value not in choices:  # before any wait for a rig
                raise ConfigurationError(f'parameter {name}: {value!r} is not one of '
                                         f'{", ".join(choices)}')
        self.executor_name = self.get_parameter('executor').value
        if self.executor_name not in EXECUTORS:
            raise ConfigurationError(f'parameter executor: {self.executor_name!r} is not one of '
                                     f'{", ".join(EXECUTORS)}')

    def _values(self, names):
        return {n: self.get_parameter(n).value for n in names}

    def _build_controller(self, rig):
        try:
            entries = self.get_parameter('model_parameters').value or []
        except ParameterUninitializedException:
            entries = []
        try:
            model = Model(rig).with_parameters(parse_assignments(entries))
        except (KeyError, ValueError) as error:
            raise ConfigurationError(f'parameter model_parameters: {error}') from None
        law, mode = self.get_parameter('law').value, self.get_parameter('mode').value
        if mode == 'torque' and not model['k_load'] > 0:
            whose = (f'the driver\'s rig ({rig.source}, announced on {RIG_TOPIC})'
                     if self.rig_from_driver else f'the rig {rig.source}')
            raise ConfigurationError(
                f'mode torque needs an elastic load, and {whose} has k_load = 0: run the driver '
                'on a rig with a load (e.g. -p rig:=torque) or give the controller one')
        try:
            self.controller = Controller(model, law, mode, gains=self._values(GAINS),
                                         settings=self._values(SETTINGS),
                                         reference=self._make_reference(self._reference_values()))
        except ValueError as error:
            raise ConfigurationError(str(error)) from None

    def _reference_values(self, changes=None):
        values = {n: self.get_parameter(f'reference.{n}').value for n in REFERENCE_PARAMETERS}
        values['kind'] = self.get_parameter('reference.kind').value
        for key, value in (changes or {}).items():
            values[key] = value
        return values

    def _make_reference(self, values):
        """A reference starting now; raises ValueError naming a bad value."""
        kind = values['kind']
        now = self._now()
        if kind == 'topic':
            self._topic_reference = SampledReference(self.get_parameter('rate_hz').value,
                                                     initial=values['offset'])
            return ShiftedReference(self._topic_reference, now)
        if kind not in KINDS:
            raise ValueError(f'reference.kind {kind!r} is not one of '
                             f'{", ".join(KINDS + ("topic",))}')
        params = {k: v for k, v in values.items() if k != 'kind'}
        return ShiftedReference(Reference(kind, **params), now)

    def _reference_description(self):
        v = self._reference_values()
        if v['kind'] in ('constant', 'topic'):
            return f'{v["kind"]} {v["offset"]:g}' if v['kind'] == 'constant' else \
                f'from {self.get_parameter("reference.topic").value}'
        return f'{v["kind"]} amplitude {v["amplitude"]:g} at {v["frequency"]:g} Hz'

    def _make_reference_subscription(self):
        if self._reference_values()['kind'] == 'topic' and self._reference_sub is None:
            self._reference_sub = self.create_subscription(
                Float64, self.get_parameter('reference.topic').value, self._on_reference,
                REFERENCE_QOS)

    def _check_parameters(self, parameters):
        """Refuse a value that is out of range or inconsistent, with the reason."""
        new = {p.name: p.value for p in parameters}
        try:
            for name, value in new.items():
                if name in GAINS:
                    GAINS[name].check(value)
                elif name in SETTINGS:
                    SETTINGS[name].check(value)
            settings = {n: new[n] for n in SETTINGS if n in new}
            if 'differentiator_hz' in settings:
                rate = self.controller.settings['rate_hz']
                if not settings['differentiator_hz'] < rate / 2:
                    raise ValueError(f'differentiator_hz = {settings["differentiator_hz"]:g} Hz '
                                     f'must be below the Nyquist frequency {rate / 2:g} Hz')
            if 'law' in new or 'mode' in new:
                law = new.get('law', self.controller.law)
                mode = new.get('mode', self.controller.mode)
                if law not in LAWS:
                    raise ValueError(f'law must be one of {", ".join(LAWS)}, got {law!r}')
                if mode not in MODES:
                    raise ValueError(f'mode must be one of {", ".join(MODES)}, got {mode!r}')
                if mode == 'torque' and not self.controller.terms.k_load > 0:
                    raise ValueError(f'mode torque needs an elastic load: the rig {self.rig.source} '
                                     'has k_load = 0; restart the driver or the controller with '
                                     'a rig whose k_load > 0 (e.g. -p rig:=torque)')
            ref_changes = {n.split('.', 1)[1]: v for n, v in new.items()
                           if n.startswith('reference.') and n != 'reference.topic'}
            if ref_changes:
                values = self._reference_values(ref_changes)
                if values['kind'] != 'topic':
                    Reference(values['kind'], **{k: v for k, v in values.items() if k != 'kind'})
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters):
        new = {p.name: p.value for p in parameters}
        gains = {n: v for n, v in new.items() if n in GAINS}
        if gains:
            self.controller.set_gains(gains)
        settings = {n: v for n, v in new.items() if n in SETTINGS}
        if settings:
            self.controller.set_settings(settings)
        if 'law' in new or 'mode' in new:
            self.controller.configure(new.get('law'), new.get('mode'))
            self.get_logger().info(f'now {self.controller.law} {self.controller.mode} control')
        if any(n.startswith('reference.') for n in new):
            self.controller.reference = self._make_reference(self._reference_values())
            self._make_reference_subscription()
            self.get_logger().info(f'reference {self._reference_description()} from now')

    # ------------------------------------------------------------ the loop
    def _now(self):
        """Controller time, s: steady clock since start (real time) or sim time."""
        if self.sim_time:
            return self.get_clock().now().nanoseconds * 1e-9
        return (self._steady.now().nanoseconds - self._t0_ns) * 1e-9

    def _observe(self, msg, t):
        self.controller.observe(Measurement(t, msg.theta, msg.torque, msg.temperature_a,
                                            msg.temperature_b))

    def _on_timer(self):
        if self._timing is not None:
            self._timing_tick()
        t = self._now()
        try:
            for msg in self._samples.take_all():
                self._observe(msg, t)
            step = self.controller.command(t)
        except Exception as error:  # a bug must stop the commands, not the node
            step = self._internal_error(t, error)
        self._publish(step, self.get_clock().now().nanoseconds)

    def _on_sample(self, msg):
        stamp_ns = stamp_to_ns(msg.header.stamp)
        t = stamp_ns * 1e-9
        try:
            self._observe(msg, t)
            step = self.controller.command(t)
        except Exception as error:  # a bug must stop the commands, not the node
            step = self._internal_error(t, error)
        self._publish(step, stamp_ns)

    def _internal_error(self, t, error):
        self.get_logger().error(f'internal error, output held safe: {error!r}\n'
                                f'{traceback.format_exc()}', throttle_duration_sec=5.0)
        self.controller.reset()
        nan = math.nan
        return ControlStep(t, nan, nan, nan, nan, nan, nan, nan, nan, nan, False, True,
                           f'internal error: {error!r}')

    def _on_reference(self, msg):
        try:
            self._topic_reference.set(msg.data)
        except (AttributeError, ValueError) as error:
            self.get_logger().warning(f'reference {msg.data!r} ignored: {error}',
                                      throttle_duration_sec=1.0)

    def _publish(self, step, stamp_ns):
        if not self.context.ok():
            return
        if not step.safe_state:
            cmd = self._command_msg
            ns_to_stamp(stamp_ns, cmd.header.stamp)
            cmd.u = step.u
            self._command_pub.publish(cmd)
        s = self._state_msg
        ns_to_stamp(stamp_ns, s.header.stamp)
        s.law = self.controller.law
        s.mode = self.controller.mode
        s.reference = step.reference
        s.reference_rate = step.reference_rate
        s.measured = step.measured
        s.error = step.error
        s.xi_a = step.xi_a
        s.xi_b = step.xi_b
        s.sliding_variable = step.sliding_variable
        s.virtual_input = step.virtual_input
        s.u = step.u
        s.saturated = bool(step.saturated)
        s.safe_state = bool(step.safe_state)
        s.reason = step.reason
        self._state_pub.publish(s)
        if step.safe_state != self._was_safe:
            if step.safe_state:
                self.get_logger().warning(f'safe state: {step.reason}; no command is sent '
                                          '(the driver watchdog cuts the drive)')
            elif self._was_safe is not None:
                self.get_logger().info('measurements valid again: control resumed')
            self._was_safe = step.safe_state

    # ------------------------------------------------------------ timing log
    def _timing_setup(self):
        path = self.get_parameter('timing_log').value
        self._timing = None
        if path:
            import numpy as np
            self._np = np
            self._timing = {'path': path, 'times': np.empty(1 << 16), 'n': 0,
                            'skip_until': time.monotonic() + self.get_parameter('timing_skip_s').value,
                            'cpu0': None, 'wall0': None}

    def _timing_tick(self):
        now = time.monotonic()
        tm = self._timing
        if now < tm['skip_until']:
            return
        if tm['cpu0'] is None:
            tm['cpu0'], tm['wall0'] = time.process_time(), now
        times = tm['times']
        if tm['n'] == times.size:
            tm['times'] = times = self._np.concatenate([times, self._np.empty(times.size)])
        times[tm['n']] = now
        tm['n'] += 1

    def write_timing_log(self):
        tm = self._timing
        if tm is None or tm['cpu0'] is None:
            return
        np = self._np
        path = tm['path']
        tmp = f'{path}.{os.getpid()}.tmp.npz'
        np.savez(tmp, times_s=tm['times'][:tm['n']],
                 period_s=1.0 / self.controller.settings['rate_hz'],
                 cpu_s=time.process_time() - tm['cpu0'], wall_s=time.monotonic() - tm['wall0'],
                 executor=self.executor_name)
        os.replace(tmp, path)


def wait_for_rig(node, stop, log_every=10.0):
    """Spin ``node`` until the driver's rig arrives (None if ``stop`` is set first)."""
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        said = -math.inf
        while node.announced is None and not stop.is_set() and rclpy.ok(context=node.context):
            now = time.monotonic()
            if now - said >= log_every:
                node.get_logger().info(f'waiting for the driver\'s rig on {RIG_TOPIC} (start the '
                                       'driver, or give one: -p rig:=NAME|PATH)')
                said = now
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.remove_node(node)
        executor.shutdown()
    return node.announced


def main(args=None):
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = stop_on_signals()
    node = None
    try:
        node = ControllerNode()
        rig = node.choose_rig()
        from_driver = rig is None
        if from_driver:
            rig = wait_for_rig(node, stop)
        if rig is not None:
            node.start(rig, from_driver)
    except ConfigurationError as error:
        print(f'controller: error: {error}', file=sys.stderr, flush=True)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        return EXIT_CONFIGURATION
    if rig is None:  # stopped while waiting
        node.destroy_node()
        rclpy.try_shutdown()
        return 0
    if node.executor_name == 'events':
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor()
    else:
        executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        # spin_once with a timeout, from the main thread: this rclpy's EventsExecutor never
        # ran a timer under spin() (nor spin_until_future_complete without a timeout), and
        # ran one only once when spun in a second thread (docs/control.md)
        while not stop.is_set() and rclpy.ok(context=node.context):
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    finally:
        node.write_timing_log()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
