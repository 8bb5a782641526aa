"""daq_driver: a real DAQ (Modbus TCP module or serial microcontroller) on the driver contract.

A managed (lifecycle) node around ``sma_core.daq.driver.DaqDriver``; it speaks
the topics, types, QoS, rates and units of the simulated ``plant``
(``sma_core.contract``, docs/driver-contract.md), so a controller or a recorder
cannot tell them apart.

Lifecycle (docs/daq.md): configure loads the channel map and the rig, opens and
checks the device (outputs safe) and announces the rig on sma/rig; activate
starts sampling and takes commands from sma/command; deactivate drives the
outputs safe FIRST, then stops sampling; cleanup, shutdown and error: outputs
safe, device closed. Device faults while active are handled by the core without
leaving the active state (outputs safe at detection, DEVICE_FAULT, reconnection
with back-off), reported on /diagnostics.

Without a lifecycle manager, ``autostart:=true`` configures (retrying with
back-off while the device is absent) and activates. With ``ros2 lifecycle``::

    ros2 run sma_plant daq_driver --ros-args -p channel_map:=adam6024
    ros2 lifecycle set /daq_driver configure
    ros2 lifecycle set /daq_driver activate

Here: ``./sma run sma_plant daq_driver --ros-args -p channel_map:=bench_serial
-p autostart:=true``.
"""

import sys
import time

from rclpy.lifecycle import Node as LifecycleNode
from rclpy.lifecycle import TransitionCallbackReturn
from sma_core import contract
from sma_core.daq import report
from sma_core.daq.backend import DeviceError
from sma_core.daq.channels import ChannelMapError
from sma_core.daq.device import Backoff
from sma_core.daq.driver import channel_map_for
from sma_core.daq.driver import DaqDriver
from sma_core.rig import load_rig
from sma_core.rig import RigError
from sma_core.safety import SafetyLimits
from sma_msgs.msg import DriveCommand
from sma_ros.driver_topics import DriverTopics
from sma_ros.log import leveled
from sma_ros.messages import command_of
from sma_ros.parameters import ConfigurationError
from sma_ros.parameters import declare
from sma_ros.parameters import on_change
from sma_ros.polled import PolledSubscription
from sma_ros.qos import profile
from sma_ros.runner import run

from .parameters import DAQ_DRIVER as TABLE
from .parameters import LIMITS

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE


class DaqDriverNode(LifecycleNode):
    """The DAQ driver as a lifecycle node; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__('daq_driver', **kwargs)
        self._p = declare(self, TABLE)
        self._p['device'] = str(self._p['device'])
        if self.get_parameter('use_sim_time').value:
            raise ConfigurationError('parameter use_sim_time: a hardware driver stamps samples '
                                     'with the system clock; use_sim_time:=true is refused')
        self.driver = self.cmap = self._commands = None
        self.topics = DriverTopics(self, lifecycle=True, open_now=False)
        self.log = leveled(self.get_logger())
        self._config_error = ''
        self.create_timer(self._p['diagnostics_period'], self.publish_diagnostics)
        on_change(self, TABLE, check=self._check, apply=self._apply)

    def _check(self, changes):
        if changes.get('use_sim_time'):
            raise ValueError('use_sim_time: a hardware driver stamps with the system clock')
        self._limits(changes)
        p = {**self._p, **changes}
        if p['backoff_initial'] > p['backoff_max']:
            raise ValueError('backoff_initial must not exceed backoff_max')

    def _limits(self, changes=None):
        return SafetyLimits(*({**self._p, **(changes or {})}[n] for n in LIMITS))

    def _apply(self, changes):
        self._p.update((k, v) for k, v in changes.items() if k in self._p)
        self.topics.mirrors = bool(self._p['publish_mirrors'])
        if self.driver is not None:
            self.driver.set_limits(self._limits())

    # ------------------------------------------------------------ lifecycle
    def on_configure(self, state):
        p = self._p
        try:
            cmap = channel_map_for(p['channel_map'], p['device'])
            rig = load_rig(p['rig'] or None)
        except (ChannelMapError, RigError) as error:
            return self._failed(error)
        self._commands = PolledSubscription(self, DriveCommand, contract.COMMAND_TOPIC,
                                            profile(contract.COMMAND_QOS), with_info=True)
        driver = DaqDriver(
            cmap, self.topics.publish, rate=p['rate_hz'], rig=rig, limits=self._limits(),
            recovery_samples=p['recovery_samples'], reconnect_after=p['reconnect_after'],
            max_latency=p['max_latency'], stale_after=p['stale_after'],
            backoff=Backoff(p['backoff_initial'], p['backoff_max']), log=self.log,
            realtime_priority=p['realtime_priority'],
            poll_commands=lambda: [command_of(m, info) for m, info in self._commands.take_all()])
        try:
            description = driver.configure()
        except DeviceError as error:
            self._commands.destroy(self)
            return self._failed(error)
        self.driver, self.cmap, self._config_error = driver, cmap, ''
        self.topics.open(load_cell='torque' in cmap.inputs)
        self.topics.mirrors = bool(p['publish_mirrors'])
        self.topics.announce(rig)
        self.get_logger().info(f'configured: {description} (channel map {cmap.source})')
        return SUCCESS

    def _failed(self, error):
        self._config_error = str(error)
        self.get_logger().error(f'configure failed: {error}')
        return FAILURE

    def on_activate(self, state):
        ret = super().on_activate(state)
        self.driver.activate()
        self.get_logger().info(f'active: publishing {self.topics.sample_topic} at the device '
                               f'rate, taking {self._commands.subscription.topic_name}')
        return ret

    def on_deactivate(self, state):
        took = self.driver.deactivate()
        self.get_logger().info('deactivated: outputs safe' + ('' if took else
                               ' (the device did not answer; its watchdog cuts the currents)'))
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        self._close()
        return SUCCESS

    def on_shutdown(self, state):
        self._close()
        return SUCCESS

    def on_error(self, state):
        self._close()
        self.get_logger().error('error: outputs safe, device closed; back to unconfigured')
        return SUCCESS

    def _close(self):
        if self.driver is not None:
            self.driver.shutdown()
        self.driver = None
        self.topics.destroy()
        if self._commands is not None:
            self._commands.destroy(self)
            self._commands = None

    # ------------------------------------------------------------ diagnostics
    def publish_diagnostics(self, message=None):
        drv = self.driver
        if drv is None:
            statuses = report.unconfigured(self._config_error)
        else:
            outbox, held_up = self.topics.outbox.diagnostics()
            statuses = report.statuses(drv, self.cmap, outbox=outbox, held_up=held_up,
                                       message=message)
        hardware = self.cmap.source if self.cmap is not None else 'none'
        self.topics.publish_diagnostics(self.get_clock().now().nanoseconds, statuses, hardware)

    def finish(self):
        """Outputs safe first, whatever the state; then a last sample (currents 0,
        DEVICE_FAULT) and 'drive off: shut down'."""
        if self.driver is not None:
            self.driver.shutdown()
            final = self.driver.final_sample()
            if final is not None and self.topics.sample_pub is not None:
                self.topics.publish(final)
            self.publish_diagnostics(message='drive off: shut down')
        self.topics.close(deliver=self.driver is not None)
        self.get_logger().info('stopped: outputs safe, device closed')


class Autostart:
    """Configure (retrying with back-off while the device is absent), then activate."""

    def __init__(self, node):
        self.node = node
        self.backoff = Backoff(0.2, 5.0)
        self._due = time.monotonic()
        self.timer = node.create_timer(0.05, self.tick)

    def tick(self):
        node = self.node
        if time.monotonic() < self._due:
            return
        if node.driver is None:
            if node.trigger_configure() != SUCCESS:
                delay = self.backoff.next()
                node.get_logger().warning(f'autostart: configure failed, retrying in {delay:.2f} s')
                self._due = time.monotonic() + delay
                return
        if node.driver.state == 'inactive':
            node.trigger_activate()
        if node.driver.state == 'active':
            node.destroy_timer(self.timer)


def _make(stop):
    node = DaqDriverNode()
    if node._p['autostart']:
        node.autostart = Autostart(node)
    return node


def main(args=None):
    return run(_make, 'daq_driver', args=args, finish=lambda node: node.finish())


if __name__ == '__main__':
    sys.exit(main())
