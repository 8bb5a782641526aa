"""twin: the model beside the bench, live, sample by sample (``sma_core.twin``).

Reads sma_msgs/Sample on sma/sample and, for every sample, advances the model on
its measured currents (free run: the model never sees the measured outputs) and
publishes the prediction, the error and a running fit % per channel on
sma/twin/state (sma_msgs/TwinState) and on standard messages under sma/twin/
(``sma_ros.twin_topics``), so a plot of /sma/joint_states and
/sma/twin/joint_states shows where the model leaves the bench. The recorder
records sma/twin/state by default: a bag holds both.

The model: the baseline on the rig the driver announces (or ``rig``), with
``effects``; or, with ``model:=report.json``, the model a diagnosis found (a
ladder step, ``rung``). A timer of ``batch_period`` takes the waiting samples
(``sma_ros.polled``) and predicts each; /diagnostics says every
``diagnostics_period`` s how many were predicted, the cost per sample and the
fit % so far. Parameters: ``sma_identification.parameters.TWIN``.

Run: ``ros2 run sma_identification twin`` (the plant running), or
``... twin --ros-args -p model:=out/bench/diagnosis/report.json``.
"""

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from diagnostic_msgs.msg import KeyValue
from rclpy.clock import Clock
from rclpy.clock import ClockType
from rclpy.node import Node
from sma_core import contract
from sma_core.assignments import build_model
from sma_core.assignments import parse_assignments
from sma_core.identify.report import load_model
from sma_core.rig import load_rig
from sma_core.twin import CHANNELS
from sma_core.twin import Twin
from sma_msgs.msg import Sample
from sma_ros.messages import stamp_to_ns
from sma_ros.parameters import ConfigurationError
from sma_ros.parameters import declare
from sma_ros.polled import PolledSubscription
from sma_ros.profiles import DIAGNOSTICS_QOS
from sma_ros.qos import profile
from sma_ros.rig_listener import RigListener
from sma_ros.runner import run
from sma_ros.twin_topics import TwinTopics

from .parameters import TWIN as TABLE

#: Samples the twin's subscription keeps while the twin is behind (10 s at 500 Hz): a busy
#: machine delays predictions, it does not lose samples.
BACKLOG = 5000


def _effect_files(entries):
    files = {}
    for entry in entries:
        name, sep, spec = entry.partition('=')
        if not sep or not name.strip() or not spec.strip():
            raise ConfigurationError(f'parameter effect_files: {entry!r} is not '
                                     'name=file.py:Class')
        files[name.strip()] = spec.strip()
    return files


class TwinNode(Node):
    """The live twin; ConfigurationError naming a refused start-up value."""

    def __init__(self, **kwargs):
        super().__init__('twin', **kwargs)
        self.p = declare(self, TABLE)
        self.rigs = None if self.p['model'] or self.p['rig'] else RigListener(self)

    def model(self, stop):
        """(model, its name) from the parameters; None when stopped while waiting for a rig."""
        p = self.p
        try:
            if p['model']:
                model = load_model(p['model'], rung=p['rung'],
                                   effect_files=_effect_files(p['effect_files']))
                changes = parse_assignments(p['model_parameters'], 'model_parameters')
                return model.with_parameters(changes), str(p['model'])
            rig = load_rig(p['rig']) if p['rig'] else self.rigs.wait(stop)
            if rig is None:
                return None
            model = build_model(rig, p['effects'], p['model_parameters'],
                                names=('rig', 'effects', 'model_parameters'))
        except ValueError as error:
            raise ConfigurationError(f'parameter {error}') from None
        return model, 'baseline' + (f' + {", ".join(model.effect_names)}'
                                    if model.effect_names else '')

    def start(self, model, name):
        p = self.p
        self.twin = Twin(model, window=p['window'])
        # published at once, not by a thread: no hand-off for the GIL (twice the CPU per sample
        # measured); the twin is no driver, a stalled reader may hold it up
        self.topics = TwinTopics(self, name, load_cell=True, standard=p['standard_messages'],
                                 threaded=False)
        self._samples = PolledSubscription(self, Sample, contract.SAMPLE_TOPIC,
                                           profile(contract.SAMPLE_QOS, depth=BACKLOG))
        self._diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
                                               DIAGNOSTICS_QOS)
        self._t0_ns = None
        self._last_seq = None
        self.counts = {'received': 0, 'predicted': 0, 'skipped': 0, 'lost_upstream': 0}
        self._cost = []
        self._last = None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(p['batch_period'], self._on_timer, clock=steady)
        self.create_timer(p['diagnostics_period'], self._diagnostics, clock=steady)
        self.get_logger().info(f'twin of {name} ({len(model.effect_names)} effects, rig '
                               f'{model.rig.source}): a prediction per sample on '
                               f'{self.topics.state_pub.topic_name}, fit % over '
                               f'{p["window"]} samples')

    def _on_timer(self):
        twin, topics, window = self.twin, self.topics, self.p['window']
        for msg in self._samples.take_all():
            stamp = stamp_to_ns(msg.header.stamp)
            self.counts['received'] += 1
            if self._last_seq is not None and msg.sequence > self._last_seq + 1:
                self.counts['lost_upstream'] += msg.sequence - self._last_seq - 1
            self._last_seq = msg.sequence
            if self._t0_ns is None:
                self._t0_ns = stamp
            a = time.perf_counter()
            step = twin.step((stamp - self._t0_ns) * 1e-9, msg.current_a, msg.current_b,
                             msg.theta, msg.torque, msg.temperature_a, msg.temperature_b)
            cost = time.perf_counter() - a
            if step is None:
                self.counts['skipped'] += 1
                continue
            latency = (self.get_clock().now().nanoseconds - stamp) * 1e-9
            topics.publish(msg, step, window, cost, latency)
            self.counts['predicted'] += 1
            self._cost.append(cost)
            self._last = step

    def _diagnostics(self):
        c, cost = self.counts, sorted(self._cost)
        self._cost = []
        values = [(k, str(v)) for k, v in c.items()]
        values.append(('runs', str(self.twin.run + 1)))
        if cost:
            values += [('cost_median_us', f'{1e6 * cost[len(cost) // 2]:.1f}'),
                       ('cost_max_us', f'{1e6 * cost[-1]:.1f}')]
        if self._last is not None:
            values += [(f'fit_percent_{ch}', f'{f:.2f}')
                       for ch, f in zip(CHANNELS, self._last.fit_percent)]
        level = DiagnosticStatus.OK if c['received'] == c['predicted'] else DiagnosticStatus.WARN
        message = (f'{c["predicted"]} of {c["received"]} samples predicted'
                   if c['received'] else 'waiting for samples')
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [DiagnosticStatus(
            level=level, name=f'{self.get_fully_qualified_name().lstrip("/")}: twin',
            message=message, hardware_id='model', values=[KeyValue(key=k, value=v)
                                                          for k, v in values])]
        self._diag_pub.publish(array)


def _make(stop):
    node = TwinNode()
    try:
        got = node.model(stop)
        if got is None:
            node.destroy_node()
            return None
        node.start(*got)
    except ValueError:
        node.destroy_node()
        raise
    return node


def _finish(node):
    topics = getattr(node, 'topics', None)
    if topics is not None:
        topics.close()


def main(args=None):
    return run(_make, 'twin', args=args, finish=_finish)


if __name__ == '__main__':
    sys.exit(main())
