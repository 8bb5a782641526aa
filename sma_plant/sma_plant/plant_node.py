"""plant: the simulated bench as a DAQ driver over ROS 2 (docs/driver-contract.md).

It runs ``sma_core.bench.SimulatedDAQ`` (the model integrated at >= 1 kHz,
sensor noise and ADC quantisation, the driver's safety logic) at the DAQ rate
and moves data between it and the topics: sma_msgs/Sample on /sma/sample, the
standard mirrors, /diagnostics, and sma_msgs/DriveCommand from /sma/command.

Time. With ``real_time:=true`` (default) the ticks are paced on the steady
clock at absolute deadlines (no drift) and sample k is stamped
``t_start + k / rate_hz`` on the system clock, as a hardware-timed, buffered DAQ
stamps its samples: stamps are exactly periodic and monotonic, and a late
wake-up delays publication, never the stamps. With ``real_time:=false`` the
plant is the time source: sample k is stamped ``k / rate_hz`` from 0 (sim time),
/clock is published before each sample, ticks are paced at ``time_scale`` times
real time (0: as fast as the machine goes), and with ``lockstep:=true`` (default)
sim time is held at 0 until a node publishes commands and reads samples, then
each tick waits until the command answering the previous sample has arrived
(stamped with that sample's stamp or later, at most ``lockstep_timeout`` wall
seconds), as long as a command publisher is matched. Other nodes then run with
``use_sim_time:=true``.

The loop takes the commands from the subscription itself at each tick
(``sma_plant.polled``: an executor wake-up costs ~0.7 ms here); a command that
arrives before tick k+1 is applied from tick k+1. An executor in a second
thread serves the parameter services.

Run: ``ros2 run sma_plant plant --ros-args -p effects:="[latent_heat]" -p seed:=1``
(here: ``./sma run sma_plant plant ...``).
"""

import collections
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
from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.exceptions import InvalidParameterValueException
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from sensor_msgs.msg import Temperature
from sma_core.bench import DEFAULT_RIG
from sma_core.bench import SimulatedDAQ
from sma_core.effects import UnknownEffectError
from sma_core.model import Model
from sma_core.processes import stop_on_signals
from sma_core.rig import load_rig
from sma_core.rig import RigError
from sma_core.rig import shipped_rigs
from sma_core.safety import DEFAULT_COMMAND_TIMEOUT
from sma_core.safety import DEFAULT_TEMPERATURE_HYSTERESIS
from sma_core.safety import DEFAULT_TEMPERATURE_LIMIT
from sma_core.safety import describe
from sma_core.safety import SafetyBits
from sma_core.safety import SafetyLimits
from sma_core.sensors import Sensors
from sma_core.simulate import DEFAULT_DT_MAX
from sma_core.simulate import steady_temperature
from sma_msgs.msg import DriveCommand
from sma_msgs.msg import Rig as RigMsg
from sma_msgs.msg import Sample

from .contract import CLOCK_QOS
from .contract import CLOCK_TOPIC
from .contract import COMMAND_QOS
from .contract import COMMAND_TOPIC
from .contract import deliver_last_sample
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
from .contract import stamp_to_ns
from .contract import WIRE_FRAMES
from .contract import WIRE_TEMPERATURE_TOPICS
from .outbox import Outbox
from .polled import PolledSubscription

#: Poll period of a lockstep tick waiting for its command, s.
LOCKSTEP_POLL = 50e-6
#: Exit status when the configuration is refused (bad parameter, rig file, effect).
EXIT_CONFIGURATION = 2


class ConfigurationError(ValueError):
    """A parameter value the plant cannot start with; the message names it."""


def _range(lower, upper, step=0.0):
    return [FloatingPointRange(from_value=float(lower), to_value=float(upper), step=step)]


def _descriptor(description, *, floating=None, integer=None, read_only=False,
                constraints=''):
    d = ParameterDescriptor(description=description, read_only=read_only,
                            additional_constraints=constraints)
    if floating is not None:
        d.floating_point_range = _range(*floating)
    if integer is not None:
        d.integer_range = [IntegerRange(from_value=integer[0], to_value=integer[1], step=1)]
    return d


def parse_assignments(entries, what='effect_parameters'):
    """``["name=value", ...]`` -> {name: float}; an entry not ``name=number`` is an error."""
    values = {}
    for entry in entries:
        name, sep, text = entry.partition('=')
        name = name.strip()
        if not sep or not name:
            raise ConfigurationError(f'{what}: {entry!r} is not of the form name=value '
                                     '(e.g. latent_heat.delta_H=20000)')
        try:
            value = float(text)
        except ValueError:
            raise ConfigurationError(f'{what}: {entry!r}: {text.strip()!r} is not a number') \
                from None
        if not math.isfinite(value):
            raise ConfigurationError(f'{what}: {entry!r}: value must be finite')
        if name in values:
            raise ConfigurationError(f'{what}: {name!r} given twice')
        values[name] = value
    return values


class PlantNode(Node):
    """The simulated plant/DAQ driver. Raises ConfigurationError on a bad configuration."""

    def __init__(self, **kwargs):
        super().__init__('plant', **kwargs)
        self._declare_configuration()
        self._build()
        self._make_interfaces()
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

    # ------------------------------------------------------------ parameters
    def _declare(self, name, default, descriptor):
        try:
            return self.declare_parameter(name, default, descriptor).value
        except InvalidParameterValueException as error:
            raise ConfigurationError(f'parameter {name}: {error}') from None
        except ParameterUninitializedException:
            return None
        except TypeError as error:
            raise ConfigurationError(f'parameter {name}: wrong type: {error}') from None

    def _string_array(self, name, description):
        """A string-array parameter whose default is empty (rclpy cannot infer [] as strings)."""
        d = _descriptor(description, read_only=True)
        try:
            self.declare_parameter(name, Parameter.Type.STRING_ARRAY, d)
        except InvalidParameterValueException as error:
            raise ConfigurationError(f'parameter {name}: {error}') from None
        try:
            value = self.get_parameter(name).value
        except ParameterUninitializedException:
            return []
        if value is None:
            return []
        if not all(isinstance(v, str) for v in value):
            raise ConfigurationError(f'parameter {name}: must be a list of strings, got {value!r}')
        return list(value)

    def _declare_configuration(self):
        c = {}
        c['rig'] = self._declare('rig', DEFAULT_RIG, _descriptor(
            f'The bench: a shipped rig by name ({", ".join(shipped_rigs())}) or a rig YAML file '
            '(keys of shared/spec/data-format.md, SI units); "" = the documented defaults of '
            f'sma_core.rig (no elastic load). Default {DEFAULT_RIG}: the paper\'s bench with the '
            'elastic load of its torque experiments, on which position and torque control both '
            'run. Announced on /sma/rig. An unknown key, a non-number or a value out of range '
            'refuses start-up.', read_only=True))
        c['effects'] = self._string_array(
            'effects', 'Effects switched on in the simulated plant: ids of sma_core.effects '
                       '(e.g. latent_heat) or "path/to/file.py:ClassName". An unknown name '
                       'refuses start-up, listing the known ones.')
        c['effect_parameters'] = self._string_array(
            'effect_parameters', 'Model parameter values as "name=value" (SI units), e.g. '
                                 '"latent_heat.delta_H=20000" or "A_s=60"; any parameter of '
                                 'the model, effect parameters named <effect>.<parameter>.')
        c['noise'] = self._declare('noise', True, _descriptor(
            'Sensor noise and ADC quantisation on (sma_core.sensors defaults); false = ideal '
            'sensors. May change live.'))
        c['seed'] = self._declare('seed', 0, _descriptor(
            'Seed of the sensor noise (numpy Generator); -1 = fresh entropy (not reproducible).',
            integer=(-1, 2 ** 31 - 1), read_only=True))
        c['load_cell'] = self._declare('load_cell', True, _descriptor(
            'The bench has a load cell; false: Sample.torque is NaN and /sma/load_cell is not '
            'published.', read_only=True))
        c['rate_hz'] = self._declare('rate_hz', 500.0, _descriptor(
            'DAQ rate, Hz: one Sample per tick.', floating=(1.0, 5000.0), read_only=True))
        c['dt_max'] = self._declare('dt_max', DEFAULT_DT_MAX, _descriptor(
            'Largest internal integration step, s (RK4; 1e-3 = 1 kHz).',
            floating=(1e-5, 1e-3), read_only=True))
        c['command_timeout'] = self._declare('command_timeout', DEFAULT_COMMAND_TIMEOUT,
                                             _descriptor(
            'Watchdog, s: no valid command for this long cuts both currents '
            '(Sample.SAFETY_STALE_COMMAND). May change live.', floating=(1e-3, 3600.0)))
        c['temperature_limit'] = self._declare('temperature_limit', DEFAULT_TEMPERATURE_LIMIT,
                                               _descriptor(
            'Wire over-temperature cut-off, degC: a measured wire temperature above it cuts '
            'both currents (Sample.SAFETY_OVER_TEMPERATURE). May change live.',
            floating=(0.0, 300.0)))
        c['temperature_hysteresis'] = self._declare(
            'temperature_hysteresis', DEFAULT_TEMPERATURE_HYSTERESIS, _descriptor(
                'Re-enable hysteresis, degC: after an over-temperature cut the drive comes back '
                'when both wires read below temperature_limit - temperature_hysteresis. '
                'May change live.', floating=(0.0, 100.0)))
        c['initial_angle'] = self._declare('initial_angle', 0.0, _descriptor(
            'Shaft angle at start, rad.', floating=(-math.pi, math.pi), read_only=True))
        c['real_time'] = self._declare('real_time', True, _descriptor(
            'true: paced on the steady clock at real time, stamps on the system clock. '
            'false: faster than real time, the plant is the time source (sim time from 0, '
            '/clock published), paced by time_scale.', read_only=True))
        c['time_scale'] = self._declare('time_scale', 0.0, _descriptor(
            'With real_time:=false: simulated seconds per wall-clock second; 0 = as fast as '
            'possible. Ignored in real time. May change live.', floating=(0.0, 1000.0)))
        c['lockstep'] = self._declare('lockstep', True, _descriptor(
            'With real_time:=false: each tick waits for the command answering the previous '
            'sample (DriveCommand stamped with that sample\'s stamp or later) while a command '
            'publisher is matched, so a closed loop over DDS is the same at any speed. '
            'May change live.'))
        c['lockstep_timeout'] = self._declare('lockstep_timeout', 1.0, _descriptor(
            'Longest wait of a lockstep tick for its command, wall-clock s; then the tick goes '
            'on without it (the watchdog, in sim time, still applies). May change live.',
            floating=(1e-3, 60.0)))
        c['publish_mirrors'] = self._declare('publish_mirrors', True, _descriptor(
            'Publish the standard-message mirrors (/sma/joint_states, /sma/load_cell, '
            '/sma/wire_*/temperature) besides /sma/sample. May change live.'))
        c['diagnostics_period'] = self._declare('diagnostics_period', 1.0, _descriptor(
            'Period of /diagnostics, wall-clock s.', floating=(0.1, 60.0), read_only=True))
        self._config = c
        self._check_limits(c['command_timeout'], c['temperature_limit'],
                           c['temperature_hysteresis'])
        if c['real_time'] and self.get_parameter('use_sim_time').value:
            raise ConfigurationError(
                'parameter use_sim_time: true is refused with real_time:=true: the plant is a '
                'time source (stamps from the system clock); run it with real_time:=false to '
                'give other nodes sim time on /clock')

    @staticmethod
    def _check_limits(timeout, limit, hysteresis):
        try:
            return SafetyLimits(timeout, limit, hysteresis)
        except ValueError as error:
            raise ConfigurationError(str(error)) from None

    def _build(self):
        c = self._config
        try:
            rig = load_rig(c['rig'] or None)
        except RigError as error:
            raise ConfigurationError(f'parameter rig: {error}') from None
        values = parse_assignments(c['effect_parameters'])
        try:
            model = Model(rig, c['effects'])
        except UnknownEffectError as error:
            raise ConfigurationError(f'parameter effects: {error}') from None
        except (TypeError, ValueError) as error:
            raise ConfigurationError(f'parameter effects: {error}') from None
        try:
            model = model.with_parameters(values)
        except KeyError as error:
            raise ConfigurationError(f'parameter effect_parameters: {error.args[0]}') from None
        except ValueError as error:
            raise ConfigurationError(f'parameter effect_parameters: {error}') from None
        self.model = model
        bias = steady_temperature(model, model['i_bias'])
        temps = []
        for wire in ('a', 'b'):
            temps.append(self._declare(f'initial_temperature_{wire}', float(round(bias, 3)),
                                       _descriptor(
                f'Wire {wire} temperature at start, degC; default: the steady state at the '
                'bias current i_bias (eq. 5).', floating=(-40.0, 300.0), read_only=True)))
        seed = c['seed']
        self.sensors = Sensors(seed=None if seed == -1 else seed, noise=c['noise'],
                               quantise=c['noise'], load_cell=c['load_cell'])
        self.get_logger().info(f'compiling the model {list(model.effect_names)} '
                               '(once per effect set and machine)')
        self.daq = SimulatedDAQ(
            model, c['rate_hz'], sensors=self.sensors,
            safety=self._check_limits(c['command_timeout'], c['temperature_limit'],
                                      c['temperature_hysteresis']),
            dt_max=c['dt_max'], theta0=c['initial_angle'], T0=(temps[0], temps[1]))
        self.real_time = c['real_time']
        self.time_scale = c['time_scale']
        self.lockstep = c['lockstep']
        self.lockstep_timeout = c['lockstep_timeout']
        self.publish_mirrors = c['publish_mirrors']

    def _check_parameters(self, parameters):
        """Refuse a change that is inconsistent, with the reason; nothing changes then."""
        new = {p.name: p.value for p in parameters}
        if new.get('use_sim_time') and self.real_time:
            return SetParametersResult(
                successful=False, reason='use_sim_time: the plant is the time source in real '
                                         'time (stamps from the system clock); restart it with '
                                         'real_time:=false for sim time')
        limits = self.daq.safety.limits
        try:
            SafetyLimits(new.get('command_timeout', limits.command_timeout),
                         new.get('temperature_limit', limits.temperature_limit),
                         new.get('temperature_hysteresis', limits.temperature_hysteresis))
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters):
        new = {p.name: p.value for p in parameters}
        limits = self.daq.safety.limits
        if {'command_timeout', 'temperature_limit', 'temperature_hysteresis'} & set(new):
            self.daq.safety.set_limits(SafetyLimits(
                new.get('command_timeout', limits.command_timeout),
                new.get('temperature_limit', limits.temperature_limit),
                new.get('temperature_hysteresis', limits.temperature_hysteresis)))
        if 'noise' in new:
            self.sensors.noise = self.sensors.quantise = bool(new['noise'])
        if 'time_scale' in new:
            self.time_scale = float(new['time_scale'])
            self._reanchor = True
        if 'lockstep' in new:
            self.lockstep = bool(new['lockstep'])
        if 'lockstep_timeout' in new:
            self.lockstep_timeout = float(new['lockstep_timeout'])
        if 'publish_mirrors' in new:
            self.publish_mirrors = bool(new['publish_mirrors'])

    # ------------------------------------------------------------ topics
    def _make_interfaces(self):
        self._sample_pub = self.create_publisher(Sample, SAMPLE_TOPIC, SAMPLE_WRITER_QOS)
        self._joint_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, MIRROR_QOS)
        self._wrench_pub = (self.create_publisher(WrenchStamped, LOAD_CELL_TOPIC, MIRROR_QOS)
                            if self._config['load_cell'] else None)
        self._temp_pubs = [self.create_publisher(Temperature, topic, MIRROR_QOS)
                           for topic in WIRE_TEMPERATURE_TOPICS]
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               DIAGNOSTICS_QOS)
        self._clock_pub = (None if self.real_time else
                           self.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS))
        self._rig_pub = self.create_publisher(RigMsg, RIG_TOPIC, RIG_QOS)
        self._rig_pub.publish(rig_message(self.model.rig_with_values(),
                                          self.get_clock().now().nanoseconds))
        # In real time the loop never waits on DDS; faster than real time it publishes itself.
        self.outbox = Outbox(logger=self.get_logger(), threaded=self.real_time)
        self._commands = collections.deque()
        self._last_command_stamp_ns = -1
        self._commands_received = 0
        self._commands_refused = 0
        self._command_sub = PolledSubscription(self, DriveCommand, COMMAND_TOPIC, COMMAND_QOS)
        self._reanchor = True
        self._make_messages()

    def _take_commands(self):
        for msg in self._command_sub.take_all():
            self._commands.append(msg.u)
            self._last_command_stamp_ns = max(self._last_command_stamp_ns,
                                              stamp_to_ns(msg.header.stamp))

    def _make_messages(self):
        """One message object per topic, filled anew each tick (construction costs ~20 us)."""
        self._stamp = TimeMsg()
        self._clock_msg = Clock()
        self._sample = Sample()
        self._sample.header.frame_id = SHAFT_FRAME
        self._joint = JointState()
        self._joint.name = [JOINT_NAME]
        self._wrench = WrenchStamped()
        self._wrench.header.frame_id = SHAFT_FRAME
        self._temps = []
        for frame in WIRE_FRAMES:
            temp = Temperature()
            temp.header.frame_id = frame
            self._temps.append(temp)
        self._previous_theta = None

    def _publish(self, s, stamp_ns):
        stamp = ns_to_stamp(stamp_ns, self._stamp)
        if self._clock_pub is not None:
            self._clock_msg.clock = stamp
            self.outbox.publish(self._clock_pub, self._clock_msg)
        msg = self._sample
        msg.header.stamp = stamp
        msg.sequence = s['sequence']
        msg.theta = s['theta']
        msg.torque = s['torque']
        msg.temperature_a = s['T_a']
        msg.temperature_b = s['T_b']
        msg.current_a = s['i_a']
        msg.current_b = s['i_b']
        msg.u = s['u']
        msg.u_requested = s['u_requested']
        msg.safety = s['safety']
        self.outbox.publish(self._sample_pub, msg)
        if not self.publish_mirrors:
            self._previous_theta = None
            return
        joint = self._joint
        joint.header.stamp = stamp
        joint.position = [s['theta']]
        # The DAQ measures no velocity: backward difference of the measured angle.
        previous = self._previous_theta
        joint.velocity = [0.0 if previous is None else (s['theta'] - previous) * self.daq.rate_hz]
        self._previous_theta = s['theta']
        self.outbox.publish(self._joint_pub, joint)
        if self._wrench_pub is not None:
            self._wrench.header.stamp = stamp
            self._wrench.wrench.torque.z = s['torque']
            self.outbox.publish(self._wrench_pub, self._wrench)
        for pub, temp, channel in zip(self._temp_pubs, self._temps, ('T_a', 'T_b')):
            temp.header.stamp = stamp
            temp.temperature = s[channel]
            std = self.sensors.channels[channel].noise_std if self.sensors.noise else 0.0
            temp.variance = std * std
            self.outbox.publish(pub, temp)

    # ------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self, s, stamp_ns, stats, message=None):
        array = DiagnosticArray()
        array.header.stamp = ns_to_stamp(stamp_ns, TimeMsg())
        bits = s['safety']
        drive = DiagnosticStatus()
        drive.name = f'{self.get_name()}: drive'
        drive.hardware_id = 'simulated'
        if bits & ~int(SafetyBits.STALE_COMMAND):
            drive.level = DiagnosticStatus.ERROR
        elif bits:
            drive.level = DiagnosticStatus.WARN
        else:
            drive.level = DiagnosticStatus.OK
        drive.message = message or ('drive enabled' if not bits else
                                    'currents cut: ' + '; '.join(s['reasons']))
        kv = [('safety', str(bits)), ('safety_bits', describe(bits)),
              ('u_applied', repr(s['u'])), ('u_requested', repr(s['u_requested'])),
              ('current_a', f"{s['i_a']:.5f}"), ('current_b', f"{s['i_b']:.5f}"),
              ('temperature_a', f"{s['T_a']:.2f}"), ('temperature_b', f"{s['T_b']:.2f}"),
              ('commands_received', str(self._commands_received)),
              ('commands_refused', str(self._commands_refused))]
        lim = self.daq.safety.limits
        kv += [('command_timeout', f'{lim.command_timeout:g}'),
               ('temperature_limit', f'{lim.temperature_limit:g}'),
               ('temperature_hysteresis', f'{lim.temperature_hysteresis:g}')]
        drive.values = [KeyValue(key=k, value=v) for k, v in kv]
        timing = DiagnosticStatus()
        timing.name = f'{self.get_name()}: sampling'
        timing.hardware_id = 'simulated'
        target = self.daq.rate_hz
        achieved = stats['rate_hz']
        outbox, held_up = self.outbox.diagnostics()
        if self.real_time and achieved < 0.99 * target:
            timing.level = DiagnosticStatus.WARN
            timing.message = f'publishing {achieved:.1f} Hz of {target:g} Hz'
        elif held_up:
            timing.level = DiagnosticStatus.WARN
            timing.message = held_up
        else:
            timing.level = DiagnosticStatus.OK
            timing.message = f'publishing {achieved:.1f} Hz' + (
                '' if self.real_time else f' ({stats["speed"]:.2f}x real time)')
        timing.values = [KeyValue(key=k, value=v) for k, v in (
            ('rate_target_hz', f'{target:g}'), ('rate_achieved_hz', f'{achieved:.2f}'),
            ('speed_vs_real_time', f'{stats["speed"]:.3f}'),
            ('real_time', str(self.real_time).lower()),
            ('samples', str(s['sequence'] + 1)),
            ('late_ticks', str(stats['late'])),
            ('lateness_p99_ms', f'{stats["p99_ms"]:.3f}'),
            ('lateness_max_ms', f'{stats["max_ms"]:.3f}'))] + [
            KeyValue(key=k, value=v) for k, v in outbox]
        array.status = [drive, timing]
        self.outbox.publish(self._diag_pub, array)

    # ------------------------------------------------------------ the DAQ loop
    def _drain_commands(self):
        self._take_commands()
        while self._commands:
            u = self._commands.popleft()
            self._commands_received += 1
            if not self.daq.command(u):
                self._commands_refused += 1

    def _peers_matched(self):
        return (self._command_sub.publisher_count() > 0
                and self._sample_pub.get_subscription_count() > 0)

    def _wait_for_peers(self):
        """Lockstep: hold sim time until a controller (command writer, sample reader) is there."""
        if self._peers_matched():
            return
        self.get_logger().info(f'lockstep: sim time held until a node publishes on '
                               f'{COMMAND_TOPIC} and reads {SAMPLE_TOPIC}')
        while not (self._stop.is_set() or self._peers_matched()):
            time.sleep(0.01)

    def _wait_for_reply(self, stamp_ns):
        """Lockstep: poll for the command answering the sample stamped ``stamp_ns``."""
        if self._command_sub.publisher_count() == 0:
            return
        deadline = time.monotonic() + self.lockstep_timeout
        while True:
            self._take_commands()
            if self._last_command_stamp_ns >= stamp_ns or self._stop.is_set():
                return
            if time.monotonic() > deadline:
                return
            time.sleep(LOCKSTEP_POLL)

    def _log_transition(self, s):
        bits = s['safety']
        if bits == self._logged_bits:
            return
        text = f't={s["t"]:.3f} s: currents cut ({describe(bits)}): ' + '; '.join(s['reasons'])
        # rclpy ties one severity to each logging call site: one call per severity.
        if bits == SafetyBits.STALE_COMMAND:
            self.get_logger().warning(text)
        elif bits:
            self.get_logger().error(text)
        else:
            self.get_logger().info(f't={s["t"]:.3f} s: drive enabled')
        self._logged_bits = bits

    def run(self, stop):
        """The DAQ loop; returns, drive cut, when ``stop`` (a threading.Event) is set."""
        self._stop = stop
        self._logged_bits = -1
        daq = self.daq
        rate = daq.rate_hz
        period = daq.period
        origin_ns = self.get_clock().now().nanoseconds if self.real_time else 0
        diag_period = self._config['diagnostics_period']
        lateness = []
        late = 0
        wall0 = time.monotonic()
        diag_wall = wall0
        diag_k = daq.k
        anchor_wall, anchor_k = wall0, daq.k
        mode = ('real time' if self.real_time else
                'faster than real time, ' + (f'{self.time_scale:g}x' if self.time_scale > 0
                                             else 'as fast as possible')
                + (', lockstep' if self.lockstep else ''))
        self.get_logger().info(
            f'publishing {SAMPLE_TOPIC} at {rate:g} Hz ({mode}; effects '
            f'{list(self.model.effect_names)}; noise {"on" if self.sensors.noise else "off"}, '
            f'seed {self._config["seed"]})')
        s = None
        stamp_ns = origin_ns
        if not self.real_time and self.lockstep:
            self._wait_for_peers()
        while not stop.is_set():
            k = daq.k
            deadline = None
            if self.real_time:
                deadline = wall0 + k * period
            elif self.time_scale > 0:
                if self._reanchor:
                    anchor_wall, anchor_k = time.monotonic(), k
                    self._reanchor = False
                deadline = anchor_wall + (k - anchor_k) * period / self.time_scale
            if deadline is not None:
                delay = deadline - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                behind = time.monotonic() - deadline
                lateness.append(behind)
                if behind > period:
                    late += 1
            self._drain_commands()
            s = daq.sample()
            stamp_ns = origin_ns + round(k * 1e9 / rate)
            self._publish(s, stamp_ns)
            self._log_transition(s)
            daq.advance()
            now = time.monotonic()
            if now - diag_wall >= diag_period:
                window = np.asarray(lateness) if lateness else np.zeros(1)
                stats = {'rate_hz': (daq.k - diag_k) / (now - diag_wall),
                         'speed': (daq.k - diag_k) * period / (now - diag_wall),
                         'late': late, 'p99_ms': 1e3 * float(np.percentile(window, 99)),
                         'max_ms': 1e3 * float(window.max())}
                self._publish_diagnostics(s, stamp_ns, stats)
                self._last_stats = stats
                lateness.clear()
                diag_wall, diag_k = now, daq.k
            if not self.real_time and self.lockstep:
                self._wait_for_reply(stamp_ns)
        # Currents off first, then tell the subscribers.
        final = daq.cut('drive off: the plant is shutting down')
        stamp_ns = origin_ns + round(daq.k * 1e9 / rate)
        if rclpy.ok():
            self._publish(final, stamp_ns)
            stats = getattr(self, '_last_stats', {'rate_hz': 0.0, 'speed': 0.0, 'late': late,
                                                  'p99_ms': 0.0, 'max_ms': 0.0})
            self._publish_diagnostics(final, stamp_ns, stats, message='drive off: shut down')
        self.get_logger().info(f'stopped after {daq.k} samples; currents cut')


def main(args=None):
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = stop_on_signals()
    try:
        node = PlantNode()
    except ConfigurationError as error:
        print(f'plant: error: {error}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return EXIT_CONFIGURATION
    # The executor serves the parameter services; the loop polls the commands itself.
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, name='plant-executor', daemon=True)
    spinner.start()
    try:
        node.run(stop)
    finally:
        if rclpy.ok() and node.outbox.flush(1.0):
            deliver_last_sample(node._sample_pub, node.get_logger(), 1.0)
        node.outbox.close(0.5)
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=2.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
