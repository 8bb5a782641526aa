"""plant: the simulated bench as a driver over ROS 2 (docs/driver-contract.md).

It moves data between the topics and the core: ``sma_core.bench.SimulatedDAQ``
(the model integrated at >= 1 kHz, sensor noise and ADC quantisation, the
driver's safety logic) ticked by ``sma_core.daq.plant_loop.PlantLoop`` (real
time, or faster than real time in sim time, optionally lockstep with a client).
Out: sma_msgs/Sample on sma/sample, the standard mirrors, the rig on sma/rig,
/diagnostics (and /clock faster than real time); in: sma_msgs/DriveCommand on
sma/command, taken by the loop itself at each tick (``sma_ros.polled``). An
executor in a second thread serves the parameter services.

Run: ``ros2 run sma_plant plant --ros-args -p effects:="[latent_heat]" -p seed:=1``
(here: ``./sma run sma_plant plant ...``).
"""

import sys

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sma_core import contract
from sma_core.assignments import build_model
from sma_core.bench import SimulatedDAQ
from sma_core.daq.plant_loop import PlantLoop
from sma_core.safety import SafetyLimits
from sma_core.sensors import Sensors
from sma_core.simulate import steady_temperature
from sma_msgs.msg import DriveCommand
from sma_ros.driver_topics import DriverTopics
from sma_ros.log import leveled
from sma_ros.messages import command_of
from sma_ros.messages import ns_to_stamp
from sma_ros.parameters import ConfigurationError
from sma_ros.parameters import declare
from sma_ros.parameters import on_change
from sma_ros.parameters import Param
from sma_ros.polled import PolledSubscription
from sma_ros.qos import profile
from sma_ros.realtime import apply as apply_realtime
from sma_ros.runner import run

from .parameters import LIMITS
from .parameters import PLANT as TABLE


class PlantNode(Node):
    """The simulated plant; ConfigurationError naming a refused start-up value."""

    def __init__(self, **kwargs):
        super().__init__('plant', **kwargs)
        c = declare(self, TABLE)
        self.realtime = {n: c[n] for n in ('cpu_affinity', 'fifo_priority', 'lock_memory')}
        if c['real_time'] and self.get_parameter('use_sim_time').value:
            raise ConfigurationError(
                'parameter use_sim_time: true is refused with real_time:=true: the plant is a '
                'time source (stamps from the system clock); run it with real_time:=false to '
                'give other nodes sim time on /clock')
        try:
            limits = SafetyLimits(*(c[n] for n in LIMITS))
            model = build_model(c['rig'], c['effects'], c['effect_parameters'])
        except ValueError as error:
            raise ConfigurationError(f'parameter {error}') from None
        bias = round(steady_temperature(model, model['i_bias']), 3)
        T0 = declare(self, [Param(f'initial_temperature_{w}', float(bias), f'Wire {w} temperature '
                                  'at start, degC; default: the steady state at i_bias (eq. 5).',
                                  range=(-40.0, 300.0), read_only=True) for w in 'ab'])
        self.sensors = Sensors(seed=None if c['seed'] == -1 else c['seed'], noise=c['noise'],
                               quantise=c['noise'], load_cell=c['load_cell'])
        self.get_logger().info(f'compiling the model {list(model.effect_names)} '
                               '(once per effect set and machine)')
        daq = SimulatedDAQ(model, c['rate_hz'], sensors=self.sensors, safety=limits,
                           dt_max=c['dt_max'], theta0=c['initial_angle'], T0=tuple(T0.values()))
        self.topics = DriverTopics(self, load_cell=c['load_cell'], threaded=c['real_time'],
                                   temperature_variance=self._variance)
        self.topics.mirrors = c['publish_mirrors']
        self.topics.announce(model.rig_with_values())
        self._clock_pub = None if c['real_time'] else self.create_publisher(
            Clock, contract.CLOCK_TOPIC, profile(contract.CLOCK_QOS))
        self.commands = PolledSubscription(self, DriveCommand, contract.COMMAND_TOPIC,
                                           profile(contract.COMMAND_QOS), with_info=True)
        self.loop = PlantLoop(
            daq, take_commands=self._take_commands, publish=self._publish,
            report=self._report, peers_matched=self._peers_matched,
            commander_present=lambda: self.commands.publisher_count() > 0,
            log=leveled(self.get_logger()), real_time=c['real_time'],
            time_scale=c['time_scale'], lockstep=c['lockstep'],
            lockstep_timeout=c['lockstep_timeout'], diagnostics_period=c['diagnostics_period'],
            clock_ns=lambda: self.get_clock().now().nanoseconds,
            outbox=self.topics.outbox.diagnostics)
        self.description = (f'{self.topics.sample_topic} at {c["rate_hz"]:g} Hz '
                            f'({self.loop.describe()}; effects {list(model.effect_names)}; '
                            f'noise {"on" if c["noise"] else "off"}, seed {c["seed"]})')
        on_change(self, TABLE, check=self._check, apply=self._apply)

    def _variance(self, channel):
        std = self.sensors.channels[channel].noise_std if self.sensors.noise else 0.0
        return std * std

    def _take_commands(self):
        return [command_of(m, info) for m, info in self.commands.take_all()]

    def _peers_matched(self):
        return (self.commands.publisher_count() > 0
                and self.topics.sample_pub.get_subscription_count()
                >= self.get_parameter('lockstep_readers').value)

    def _publish(self, sample):
        if self._clock_pub is not None:  # /clock just before the sample of the same time
            clock = Clock()
            ns_to_stamp(sample.stamp_ns, clock.clock)
            self.topics.outbox.publish(self._clock_pub, clock)
        self.topics.publish(sample)

    def _report(self, sample, statuses):
        self.topics.publish_diagnostics(sample.stamp_ns, statuses, 'simulated')

    def _check(self, changes):
        """Refuse a change that is inconsistent, with the reason (ValueError)."""
        if changes.get('use_sim_time') and self.loop.real_time:
            raise ValueError('use_sim_time: the plant is the time source in real time (stamps '
                             'from the system clock); restart it with real_time:=false')
        if set(LIMITS) & set(changes):
            self._limits(changes)

    def _limits(self, changes):
        now = self.loop.daq.safety.limits
        return SafetyLimits(*(changes.get(n, getattr(now, n)) for n in LIMITS))

    def _apply(self, changes):
        if set(LIMITS) & set(changes):
            self.loop.daq.safety.set_limits(self._limits(changes))
        if 'noise' in changes:
            self.sensors.noise = self.sensors.quantise = bool(changes['noise'])
        if 'time_scale' in changes:
            self.loop.set_time_scale(changes['time_scale'])
        if 'lockstep' in changes:
            self.loop.lockstep = bool(changes['lockstep'])
        if 'lockstep_timeout' in changes:
            self.loop.lockstep_timeout = float(changes['lockstep_timeout'])
        if 'publish_mirrors' in changes:
            self.topics.mirrors = bool(changes['publish_mirrors'])


def _loop(node, stop):
    apply_realtime(node, node.realtime)
    node.get_logger().info(f'publishing {node.description}')
    node.loop.run(stop)


def main(args=None):
    return run(lambda stop: PlantNode(), 'plant', args=args, loop=_loop,
               finish=lambda node: node.topics.close())


if __name__ == '__main__':
    sys.exit(main())
