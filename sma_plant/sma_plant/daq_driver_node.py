"""daq_driver: a real DAQ (Modbus TCP module or serial microcontroller) on the driver contract.

A managed (lifecycle) node around ``sma_core.daq.driver.DaqDriver``; it speaks
the same topics, types, QoS, rates and units as the simulated ``plant``
(``sma_plant/contract.py``, docs/driver-contract.md), so a controller or a
recorder cannot tell them apart.

Lifecycle (docs/daq.md):

- configure: load the channel map and the rig, open and check the device
  (identity register / protocol handshake); outputs safe. Fails, naming the
  reason, if the device is not there or is not the one the map describes.
- activate: start sampling (one sma_msgs/Sample per device sample) and take
  commands from /sma/command; the drive is enabled once the safety logic
  allows it (a fresh command, cool wires, a healthy device).
- deactivate: outputs safe FIRST, then sampling stops; the device stays open.
- cleanup: outputs safe, device closed. shutdown and error: outputs safe, closed.

Device faults while active (a lost link, bad frames, an untrusted reading) are
handled without leaving the active state: the outputs are driven safe at
detection, the fault is reported on /diagnostics and in Sample.safety
(DEVICE_FAULT), and the device is reconnected with exponential back-off.

There is no lifecycle manager without a full ROS install: ``autostart:=true``
makes the node configure (retrying with back-off while the device is absent)
and activate itself. With ``ros2 lifecycle`` available::

    ros2 run sma_plant daq_driver --ros-args -p channel_map:=adam6024
    ros2 lifecycle set /daq_driver configure
    ros2 lifecycle set /daq_driver activate

Here: ``./sma run sma_plant daq_driver --ros-args -p channel_map:=bench_serial
-p autostart:=true``.
"""

import dataclasses
import sys
import time

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from diagnostic_msgs.msg import KeyValue
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import FloatingPointRange
from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from sensor_msgs.msg import Temperature
from sma_core.daq.channels import ChannelMapError
from sma_core.daq.channels import default_map_path
from sma_core.daq.channels import load_channel_map
from sma_core.daq.device import Backoff
from sma_core.daq.driver import DaqDriver
from sma_core.daq.backend import DeviceError
from sma_core.processes import stop_on_signals
from sma_core.rig import load_rig
from sma_core.rig import RigError
from sma_core.safety import DEFAULT_COMMAND_TIMEOUT
from sma_core.safety import DEFAULT_TEMPERATURE_HYSTERESIS
from sma_core.safety import DEFAULT_TEMPERATURE_LIMIT
from sma_core.safety import describe
from sma_core.safety import SafetyBits
from sma_core.safety import SafetyLimits
from sma_msgs.msg import DriveCommand
from sma_msgs.msg import Rig as RigMsg
from sma_msgs.msg import Sample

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
from .contract import WIRE_FRAMES
from .contract import WIRE_TEMPERATURE_TOPICS
from .outbox import Outbox
from .polled import PolledSubscription

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE


def _descriptor(description, *, floating=None, integer=None, read_only=False):
    d = ParameterDescriptor(description=description, read_only=read_only)
    if floating is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(floating[0]),
                                                     to_value=float(floating[1]), step=0.0)]
    if integer is not None:
        d.integer_range = [IntegerRange(from_value=integer[0], to_value=integer[1], step=1)]
    return d


def resolve_channel_map(value):
    """A channel-map file path, or the name of one shipped with sma_core (e.g. bench_serial)."""
    if not value:
        raise ChannelMapError('parameter channel_map is empty: give a channel-map YAML file or a '
                              'shipped name (adam6024, serial, bench_modbus, bench_serial)')
    if value.endswith(('.yaml', '.yml')) or '/' in value:
        return load_channel_map(value)
    return load_channel_map(default_map_path(value))


def with_device(cmap, device):
    """The map with its device address overridden: Modbus 'host:port' or 'port', serial a path."""
    if not device:
        return cmap
    d = dict(cmap.device)
    if cmap.backend == 'modbus':
        host, sep, port = device.rpartition(':')
        try:
            d['port'] = int(port)
        except ValueError:
            raise ChannelMapError(f'parameter device: {device!r} is not host:port or a port '
                                  'number for a Modbus device') from None
        if sep and host:
            d['host'] = host
    else:
        d['port'] = device
    return dataclasses.replace(cmap, device=d)


class DaqDriverNode(LifecycleNode):
    """The DAQ driver as a lifecycle node; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__('daq_driver', **kwargs)
        p = {}
        p['channel_map'] = self.declare_parameter('channel_map', '', _descriptor(
            'Channel map YAML of the device (file path, or a map shipped with sma_core: '
            'adam6024, serial, bench_modbus, bench_serial). Read at configure.')).value
        d = _descriptor('Override of the map\'s device address: Modbus "host:port" (or a port), '
                        'serial a device path. "" = as in the map. Read at configure.')
        d.dynamic_typing = True  # device:=5020 arrives as an integer
        p['device'] = str(self.declare_parameter('device', '', d).value)
        p['rig'] = self.declare_parameter('rig', '', _descriptor(
            'The bench: a rig YAML file or a shipped rig by name (its drive law i_bias, i_gain, '
            'u_max, and the constants announced on /sma/rig for the controller\'s model); "" = '
            'the documented defaults. Read at configure.')).value
        p['rate_hz'] = self.declare_parameter('rate_hz', 500.0, _descriptor(
            'Sample rate asked of the device (serial) or poll rate (Modbus), Hz: one Sample per '
            'device sample. An ADAM-6024 converts about 10 samples/s.',
            floating=(0.1, 5000.0))).value
        p['command_timeout'] = self.declare_parameter(
            'command_timeout', DEFAULT_COMMAND_TIMEOUT, _descriptor(
                'Watchdog, s: no valid command for this long cuts both currents '
                '(Sample.SAFETY_STALE_COMMAND). May change live.', floating=(1e-3, 3600.0))).value
        p['temperature_limit'] = self.declare_parameter(
            'temperature_limit', DEFAULT_TEMPERATURE_LIMIT, _descriptor(
                'Wire over-temperature cut-off, degC (Sample.SAFETY_OVER_TEMPERATURE). '
                'May change live.', floating=(0.0, 300.0))).value
        p['temperature_hysteresis'] = self.declare_parameter(
            'temperature_hysteresis', DEFAULT_TEMPERATURE_HYSTERESIS, _descriptor(
                'Re-enable hysteresis, degC. May change live.', floating=(0.0, 100.0))).value
        p['recovery_samples'] = self.declare_parameter('recovery_samples', 50, _descriptor(
            'Good samples in a row after a device fault before the drive is enabled again.',
            integer=(1, 1_000_000))).value
        p['reconnect_after'] = self.declare_parameter('reconnect_after', 0.5, _descriptor(
            'Seconds without a good sample (bad frames, faulty readings) before the device is '
            're-opened.', floating=(0.01, 60.0))).value
        p['max_latency'] = self.declare_parameter('max_latency', 0.1, _descriptor(
            'A device-clocked sample older than this (s) when read, with newer ones waiting '
            '(the host fell behind), is skipped and counted as dropped, so the loop never acts '
            'on stale data.', floating=(0.002, 10.0), read_only=True)).value
        p['stale_after'] = self.declare_parameter('stale_after', 0.01, _descriptor(
            'A reading older than this (s) when the driver gets it means the host is behind '
            'the device, which keeps applying the last drive: both currents are cut and held '
            'off (Sample.SAFETY_DEVICE_FAULT, "readings N ms old: the host is behind the '
            'device") until a reading within this age with no older frame queued. Default '
            '10 ms: 5 periods at 500 Hz.', floating=(1e-3, 10.0), read_only=True)).value
        p['backoff_initial'] = self.declare_parameter('backoff_initial', 0.05, _descriptor(
            'First reconnection delay, s; doubles on each failure.', floating=(0.001, 60.0))).value
        p['backoff_max'] = self.declare_parameter('backoff_max', 2.0, _descriptor(
            'Longest reconnection delay, s.', floating=(0.001, 600.0))).value
        p['realtime_priority'] = self.declare_parameter('realtime_priority', 0, _descriptor(
            'SCHED_FIFO priority of the sampling thread (1..99; 0 = normal scheduling). On a '
            'busy machine it keeps a sample, or the cut after a fault, from waiting for a '
            'time slice. Needs CAP_SYS_NICE or an rtprio limit; refused = logged, normal.',
            integer=(0, 99), read_only=True)).value
        p['publish_mirrors'] = self.declare_parameter('publish_mirrors', True, _descriptor(
            'Publish the standard-message mirrors besides /sma/sample. May change live.')).value
        p['diagnostics_period'] = self.declare_parameter('diagnostics_period', 1.0, _descriptor(
            'Period of /diagnostics, s.', floating=(0.1, 60.0), read_only=True)).value
        p['autostart'] = self.declare_parameter('autostart', False, _descriptor(
            'Configure (retrying while the device is absent) and activate at start-up, for '
            'use without a lifecycle manager.', read_only=True)).value
        self._p = p
        if self.get_parameter('use_sim_time').value:
            raise ValueError('parameter use_sim_time: a hardware driver stamps samples with the '
                             'system clock; use_sim_time:=true is refused')
        self.driver = None
        self.cmap = None
        self._pubs = None
        self._command_sub = None
        self._previous = None
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        self._rig_pub = self.create_publisher(RigMsg, RIG_TOPIC, RIG_QOS)
        # Every publish goes through it: neither the sampling thread nor the executor waits
        # on DDS (the sampling thread would wait for the GIL a blocked publish holds).
        self.outbox = Outbox(logger=self.get_logger())
        self._diag_timer = self.create_timer(p['diagnostics_period'], self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._config_error = ''
        self._logged_bits = -1

    # ------------------------------------------------------------ parameters
    def _check_parameters(self, parameters):
        new = {q.name: q.value for q in parameters}
        if new.get('use_sim_time'):
            return SetParametersResult(successful=False, reason='use_sim_time: a hardware driver '
                                       'stamps with the system clock')
        try:
            SafetyLimits(new.get('command_timeout', self._p['command_timeout']),
                         new.get('temperature_limit', self._p['temperature_limit']),
                         new.get('temperature_hysteresis', self._p['temperature_hysteresis']))
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        if new.get('backoff_initial', self._p['backoff_initial']) > \
                new.get('backoff_max', self._p['backoff_max']):
            return SetParametersResult(successful=False,
                                       reason='backoff_initial must not exceed backoff_max')
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters):
        for q in parameters:
            if q.name in self._p:
                self._p[q.name] = q.value
        if self.driver is not None:
            self.driver.set_limits(self._limits())

    def _limits(self):
        return SafetyLimits(self._p['command_timeout'], self._p['temperature_limit'],
                            self._p['temperature_hysteresis'])

    # ------------------------------------------------------------ lifecycle
    def on_configure(self, state):
        p = self._p
        try:
            cmap = with_device(resolve_channel_map(p['channel_map']), p['device'])
            rig = load_rig(p['rig'] or None)
        except (ChannelMapError, RigError) as error:
            self._config_error = str(error)
            self.get_logger().error(f'configure failed: {error}')
            return FAILURE
        self.cmap = cmap
        self._command_sub = PolledSubscription(self, DriveCommand, COMMAND_TOPIC, COMMAND_QOS)
        self.driver = DaqDriver(
            cmap, self._publish_sample, rate=p['rate_hz'], rig=rig, limits=self._limits(),
            recovery_samples=p['recovery_samples'], reconnect_after=p['reconnect_after'],
            max_latency=p['max_latency'], stale_after=p['stale_after'],
            backoff=Backoff(p['backoff_initial'], p['backoff_max']), log=self._log,
            realtime_priority=p['realtime_priority'], poll_commands=self._take_commands)
        try:
            description = self.driver.configure()
        except DeviceError as error:
            self._config_error = str(error)
            self.get_logger().error(f'configure failed: {error}')
            self._destroy_interfaces()
            self.driver = None
            return FAILURE
        self._config_error = ''
        self._rig_pub.publish(rig_message(rig, self.get_clock().now().nanoseconds))
        self._pubs = {
            'sample': self.create_lifecycle_publisher(Sample, SAMPLE_TOPIC, SAMPLE_WRITER_QOS),
            'joint': self.create_lifecycle_publisher(JointState, JOINT_STATES_TOPIC, MIRROR_QOS),
            'wrench': (self.create_lifecycle_publisher(WrenchStamped, LOAD_CELL_TOPIC, MIRROR_QOS)
                       if 'torque' in cmap.inputs else None),
            'temps': [self.create_lifecycle_publisher(Temperature, t, MIRROR_QOS)
                      for t in WIRE_TEMPERATURE_TOPICS],
        }
        self.get_logger().info(f'configured: {description} (channel map {cmap.source})')
        return SUCCESS

    def on_activate(self, state):
        self._previous = None
        self._logged_bits = -1
        ret = super().on_activate(state)
        self.driver.activate()
        self.get_logger().info(f'active: publishing {SAMPLE_TOPIC} at the device rate, '
                               f'taking {COMMAND_TOPIC}')
        return ret

    def on_deactivate(self, state):
        took = self.driver.deactivate()
        self.get_logger().info('deactivated: outputs safe' + ('' if took else
                               ' (the device did not answer; its watchdog cuts the currents)'))
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        if self.driver is not None:
            self.driver.cleanup()
        self.driver = None
        self._destroy_interfaces()
        return SUCCESS

    def on_shutdown(self, state):
        if self.driver is not None:
            self.driver.shutdown()
        self.driver = None
        self._destroy_interfaces()
        return SUCCESS

    def on_error(self, state):
        if self.driver is not None:
            self.driver.shutdown()
        self.driver = None
        self._destroy_interfaces()
        self.get_logger().error('error: outputs safe, device closed; back to unconfigured')
        return SUCCESS

    def _destroy_interfaces(self):
        if self._pubs is not None:
            self.outbox.flush(1.0)
            for key in ('sample', 'joint', 'wrench'):
                if self._pubs[key] is not None:
                    self.destroy_lifecycle_publisher(self._pubs[key])
            for pub in self._pubs['temps']:
                self.destroy_lifecycle_publisher(pub)
            self._pubs = None
        if self._command_sub is not None:
            self.destroy_subscription(self._command_sub.subscription)
            self._command_sub = None

    # ------------------------------------------------------------ data
    def _take_commands(self):
        sub = self._command_sub
        return [] if sub is None else [m.u for m in sub.take_all()]

    def _log(self, level, message):
        # One call site per severity: rclpy refuses a call site whose severity changes.
        if level == 'error':
            self.get_logger().error(message)
        elif level == 'warn':
            self.get_logger().warning(message)
        else:
            self.get_logger().info(message)

    def _publish_sample(self, s):
        """Called by the sampling thread for every good sample."""
        pubs = self._pubs
        if pubs is None:
            return
        stamp_ns = time.time_ns() - time.monotonic_ns() + int(s.t_sample * 1e9)
        stamp = ns_to_stamp(stamp_ns, TimeMsg())
        msg = Sample()
        msg.header.stamp = stamp
        msg.header.frame_id = SHAFT_FRAME
        msg.sequence = s.sequence
        msg.theta = s.theta
        msg.torque = s.torque
        msg.temperature_a = s.temperature_a
        msg.temperature_b = s.temperature_b
        msg.current_a = s.current_a
        msg.current_b = s.current_b
        msg.u = s.u
        msg.u_requested = s.u_requested
        msg.safety = s.safety
        self.outbox.publish(pubs['sample'], msg)
        self._log_transition(s)
        if not self._p['publish_mirrors']:
            self._previous = s
            return
        joint = JointState()
        joint.header.stamp = stamp
        joint.name = [JOINT_NAME]
        joint.position = [s.theta]
        prev = self._previous
        dt = s.t_sample - prev.t_sample if prev is not None else 0.0
        # The DAQ measures no velocity: backward difference of the measured angle.
        joint.velocity = [(s.theta - prev.theta) / dt if dt > 0 else 0.0]
        self.outbox.publish(pubs['joint'], joint)
        if pubs['wrench'] is not None:
            wrench = WrenchStamped()
            wrench.header.stamp = stamp
            wrench.header.frame_id = SHAFT_FRAME
            wrench.wrench.torque.z = s.torque
            self.outbox.publish(pubs['wrench'], wrench)
        for pub, frame, value in zip(pubs['temps'], WIRE_FRAMES,
                                     (s.temperature_a, s.temperature_b)):
            temp = Temperature()
            temp.header.stamp = stamp
            temp.header.frame_id = frame
            temp.temperature = value
            temp.variance = 0.0  # unknown (sensor_msgs convention)
            self.outbox.publish(pub, temp)
        self._previous = s

    def _log_transition(self, s):
        bits = s.safety
        if bits == self._logged_bits:
            return
        # One call site per severity (rclpy refuses a call site whose severity changes).
        if bits == SafetyBits.STALE_COMMAND:
            self.get_logger().warning(f'currents cut ({describe(bits)})')
        elif bits:
            self.get_logger().error(f'currents cut ({describe(bits)})')
        else:
            self.get_logger().info('drive enabled')
        self._logged_bits = bits

    def publish_shutdown(self):
        """After the cut: a last sample (currents 0, DEVICE_FAULT) and 'drive off: shut down'."""
        drv, pubs = self.driver, self._pubs
        last = drv.last_sample if drv is not None else None
        if pubs is not None and last is not None:
            final = dataclasses.replace(
                last, sequence=last.sequence + 1, t_sample=time.monotonic(), current_a=0.0,
                current_b=0.0, u=float('nan'), safety=last.safety | int(SafetyBits.DEVICE_FAULT))
            drv.last_sample = final
            self._publish_sample(final)
        self._publish_diagnostics(message='drive off: shut down')

    # ------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self, message=None):
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        name = self.get_name()
        drv = self.driver
        hw = self.cmap.source if self.cmap is not None else 'none'
        conn = DiagnosticStatus(name=f'{name}: connection', hardware_id=hw)
        timing = DiagnosticStatus(name=f'{name}: sampling', hardware_id=hw)
        drive = DiagnosticStatus(name=f'{name}: drive', hardware_id=hw)
        if drv is None:
            conn.level = DiagnosticStatus.ERROR if self._config_error else DiagnosticStatus.WARN
            conn.message = (f'not configured: {self._config_error}' if self._config_error
                            else 'not configured')
            timing.level = drive.level = DiagnosticStatus.WARN
            timing.message = 'not sampling'
            drive.message = 'outputs safe (not configured)'
            array.status = [conn, timing, drive]
            self.outbox.publish(self._diag_pub, array)
            return
        st = drv.stats.snapshot()
        errors = {k: v for k, v in st['errors'].items() if v}
        if drv.connected:
            conn.level = DiagnosticStatus.OK
            conn.message = f'connected ({drv.state}): {drv.info.description}'
        else:
            conn.level = DiagnosticStatus.ERROR
            conn.message = f'disconnected, reconnecting: {st["last_error"]}'
        if errors and drv.connected and conn.level == DiagnosticStatus.OK and st['last_error']:
            conn.level = DiagnosticStatus.WARN
            conn.message += f'; last error: {st["last_error"]}'
        conn.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ('connected', str(drv.connected).lower()), ('state', drv.state),
            ('backend', self.cmap.backend), ('realtime', str(drv.realtime).lower()),
            ('gil_switch_interval_ms', f'{1e3 * drv.switch_interval:.3f}'),
            ('disconnects', st['disconnects']),
            ('reconnects', st['reconnects']), ('connect_failures', st['connect_failures']),
            ('errors', ', '.join(f'{k}={v}' for k, v in errors.items()) or 'none'),
            ('sensor_faults', ', '.join(f'{k}={v}' for k, v in st['sensor_faults'].items())
             or 'none'),
            ('safe_events', st['safe_events']),
            ('safe_latency_max_ms', f'{1e3 * st["safe_latency_max"]:.3f}'),
            ('cut_events', st['cut_events']),
            ('cut_latency_max_ms', f'{1e3 * st["cut_latency_max"]:.3f}'),
            ('safe_confirmed_max_ms', f'{1e3 * st["safe_confirmed_max"]:.3f}'),
            ('device_watchdog_samples', st['device_watchdog']),
            ('last_error', st['last_error'] or 'none'))]
        target = 1.0 / drv.stats.period
        rate = st['rate']
        lat = st['latency']
        active = drv.state in ('active', 'reconnecting')
        outbox, held_up = self.outbox.diagnostics()
        if not active:
            timing.level = DiagnosticStatus.OK
            timing.message = 'inactive: not sampling'
        elif not (rate == rate) or rate < 0.95 * target:
            timing.level = DiagnosticStatus.WARN
            timing.message = f'publishing {rate:.1f} Hz of {target:g} Hz'
        elif held_up:
            timing.level = DiagnosticStatus.WARN
            timing.message = held_up
        else:
            timing.level = DiagnosticStatus.OK
            timing.message = f'publishing {rate:.1f} Hz'
        timing.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ('rate_target_hz', f'{target:g}'), ('rate_achieved_hz', f'{rate:.2f}'),
            ('speed_vs_real_time', '1.000'), ('real_time', 'true'),
            # The contract's names: a late tick is a sample published more than one period
            # after it was due; lateness is the delay from the sample instant to publication.
            ('late_ticks', st['late']),
            ('lateness_p99_ms', f'{1e3 * lat["p99"]:.3f}'),
            ('lateness_max_ms', f'{1e3 * lat["max"]:.3f}'),
            ('samples', st['samples']), ('dropped_samples', st['dropped']),
            ('sequence_gaps', st['gaps']), ('late_samples', st['late']),
            ('repeated_device_samples', st['repeated']),
            ('skipped_stale_samples', st['skipped']),
            # Times the readings got older than stale_after (drive held off), and the oldest.
            ('behind_device_events', drv.behind_events),
            ('behind_device_worst_ms', f'{1e3 * drv.behind_worst:.3f}'),
            ('latency_p50_ms', f'{1e3 * lat["p50"]:.3f}'),
            ('latency_p99_ms', f'{1e3 * lat["p99"]:.3f}'),
            ('latency_max_ms', f'{1e3 * lat["max"]:.3f}')) + tuple(outbox)]
        last = drv.last_sample
        bits = last.safety if last is not None else int(SafetyBits.STALE_COMMAND)
        if not active:
            drive.level = DiagnosticStatus.OK
            drive.message = 'inactive: outputs safe'
        elif bits & ~int(SafetyBits.STALE_COMMAND) or not drv.connected:
            drive.level = DiagnosticStatus.ERROR
            drive.message = 'currents cut: ' + (describe(bits) if drv.connected else 'device lost')
            if drv.connected and drv.behind:
                drive.message += ' (the host is behind the device: stale readings)'
        elif bits:
            drive.level = DiagnosticStatus.WARN
            drive.message = 'currents cut: ' + describe(bits)
        else:
            drive.level = DiagnosticStatus.OK
            drive.message = 'drive enabled'
        if message:
            drive.message = message
        lim = drv.safety.limits
        drive.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ('safety', bits), ('safety_bits', describe(bits)),
            ('over_temperature', str(bool(bits & SafetyBits.OVER_TEMPERATURE)).lower()),
            ('over_temperature_events', st['over_temperature_events']),
            ('over_temperature_samples', st['over_temperature_samples']),
            ('cut_samples', st['cut_samples']),
            ('u_applied', repr(last.u) if last else 'nan'),
            ('u_requested', repr(last.u_requested) if last else 'nan'),
            ('current_a', f'{last.current_a:.5f}' if last else 'nan'),
            ('current_b', f'{last.current_b:.5f}' if last else 'nan'),
            ('temperature_a', f'{last.temperature_a:.2f}' if last else 'nan'),
            ('temperature_b', f'{last.temperature_b:.2f}' if last else 'nan'),
            ('commands_received', drv.commands_received),
            ('commands_refused', drv.commands_refused),
            ('command_timeout', f'{lim.command_timeout:g}'),
            ('temperature_limit', f'{lim.temperature_limit:g}'),
            ('temperature_hysteresis', f'{lim.temperature_hysteresis:g}'),
            ('device_trip', drv.trip_status()))]
        array.status = [conn, timing, drive]
        self.outbox.publish(self._diag_pub, array)


class Autostart:
    """Configure (retrying with back-off while the device is absent), then activate."""

    def __init__(self, node):
        self.node = node
        self.backoff = Backoff(0.2, 5.0)
        self.timer = None
        self._due = time.monotonic()

    def tick(self):
        if time.monotonic() < self._due:
            return
        node = self.node
        state = node._state_machine.current_state[1]
        if state == 'unconfigured':
            if node.trigger_configure() != SUCCESS:
                delay = self.backoff.next()
                node.get_logger().warning(f'autostart: configure failed, retrying in {delay:.2f} s')
                self._due = time.monotonic() + delay
                return
            state = node._state_machine.current_state[1]
        if state == 'inactive':
            node.trigger_activate()
        if node._state_machine.current_state[1] == 'active':
            node.destroy_timer(self.timer)
            self.timer = None


def main(args=None):
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = stop_on_signals()
    try:
        node = DaqDriverNode()
    except Exception as error:  # noqa: BLE001 (a refused parameter: say which, exit 2)
        print(f'daq_driver: error: {error}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    if node._p['autostart']:
        auto = Autostart(node)
        auto.timer = node.create_timer(0.05, auto.tick)
    try:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    finally:
        # Outputs safe first, whatever the state; then tell the subscribers.
        if node.driver is not None:
            node.driver.shutdown()
            node.publish_shutdown()
            if node._pubs is not None and node.outbox.flush(1.0):
                deliver_last_sample(node._pubs['sample'], node.get_logger(), 1.0)
        node.outbox.close(0.5)
        node.get_logger().info('stopped: outputs safe, device closed')
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
