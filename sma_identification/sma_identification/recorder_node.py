"""recorder: the driver's topics to a rosbag2 bag, raw CDR, every message; the ~/fit action.

Executable ``recorder`` of sma_identification. Subscriptions are raw
(``raw=True``: the serialized bytes as they came off the wire), under the node's
namespace (``sma/sample`` in ``/left`` is ``/left/sma/sample``); a writer thread
stores them (``sma_core.recording.Recording``: MCAP, rosbag2 metadata version 9); a
callback only queues the bytes (a full queue drops and counts, never waits).

Services (sma_msgs/srv): ``~/start`` (StartRecording: a bag at ``path``, "" = a new
directory in ``output_dir``); ``~/stop`` (StopRecording: drain, finalise, optionally
write ``<bag>.csv``, return the counts). Action ``~/fit`` (FitRecording, ``fit_action``:
feedback, cancel; a second node and thread of its own: a fit never stalls the subscriptions).

SIGINT and SIGTERM finalise the bag before the process exits; after a SIGKILL the
chunks closed before it (one per ``chunk_seconds``) stay readable (``read_bag``).
"""

import datetime
import importlib
from pathlib import Path
import sys
import threading

from rclpy.event_handler import SubscriptionEventCallbacks
import rclpy.logging
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from sma_core import bag as smabag
from sma_core import contract
from sma_core.record import write_csv
from sma_core.recording import Recording
from sma_msgs.srv import StartRecording
from sma_msgs.srv import StopRecording
from sma_ros.parameters import declare
from sma_ros.parameters import on_change
from sma_ros.qos import as_names
from sma_ros.runner import run

from .fit_action import FitServer
from .parameters import RECORDER as TABLE

#: Topics a driver offers transient local (their readers get what came before the match).
LATCHED = (contract.SAMPLE_TOPIC, contract.RIG_TOPIC)


def _message_class(msgtype):
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


class RecorderNode(Node):
    """Records the driver's topics; starts, stops and fits on request."""

    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        self.p = declare(self, TABLE)
        on_change(self, TABLE, apply=self.p.update)
        self.lock = threading.Lock()
        self.recording = self.last_bag = None
        self._subs, self._qos, self._publisher_qos = {}, {}, {}
        self._topics, self._contract_qos, latched = {}, {}, set()
        for entry in self.p['topics']:
            name, typ = contract.topic_entry(entry)
            full = self.resolve_topic_name(name)
            self._topics[full] = typ
            if name.lstrip('/') in LATCHED:
                latched.add(full)
            self._contract_qos[full] = contract.offered_qos(name)
        self._latched = latched
        self.sample_topic = self.resolve_topic_name(contract.SAMPLE_TOPIC)
        for name in self._topics:
            self._subscribe(name, *self._choose_qos(name))
        self.create_service(StartRecording, '~/start', self._srv_start)
        self.create_service(StopRecording, '~/stop', self._srv_stop)
        self.create_timer(1.0, self._adapt_qos)
        self.create_timer(self.p['stats_period'], self._log_stats)
        self.get_logger().info(f'subscribed to {", ".join(self._topics)}')
        if self.p['autostart']:
            ok, message, _ = self.start(self.p['bag_path'])
            if not ok:
                raise ValueError(message)

    # ------------------------------------------------------------ subscriptions
    def _choose_qos(self, topic):
        """(reliability, durability): the parameters', or (auto) what the publishers offer."""
        offered = [p.qos_profile for p in self.get_publishers_info_by_topic(topic)]
        rel, dur = self.p['qos_reliability'], self.p['qos_durability']
        if rel == 'auto':
            rel = ('best_effort' if any(q.reliability == ReliabilityPolicy.BEST_EFFORT
                                        for q in offered) else 'reliable')
        if dur == 'auto':
            if not offered:  # a volatile writer never matches a transient-local reader
                dur = 'transient_local' if topic in self._latched else 'volatile'
            else:
                dur = ('transient_local' if all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                                for q in offered) else 'volatile')
        return ReliabilityPolicy[rel.upper()], DurabilityPolicy[dur.upper()]

    def _subscribe(self, topic, reliability, durability):
        old = self._subs.pop(topic, None)
        if old is not None:
            self.destroy_subscription(old)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.p['qos_depth'],
                         reliability=reliability, durability=durability)
        heard = [False]

        def on_message(data, topic=topic):
            stamp = self.get_clock().now().nanoseconds
            if topic not in self._publisher_qos:
                # before the first message is queued: the bag stores the QoS of the
                # publishers this message came from (see _offered_qos)
                self._publisher_qos[topic] = [as_names(p.qos_profile) for p in
                                              self.get_publishers_info_by_topic(topic)]
            with self.lock:
                if self.recording is not None:
                    self.recording.offer(topic, stamp, data)
            if not heard[0]:
                heard[0] = True
                self.get_logger().info(f'first message on {topic}')

        # No QoS event handlers: each adds a waitable the executor rebuilds into its wait set
        # on every message (the largest cost at 500 Hz). Losses are counted by the sequence.
        self._subs[topic] = self.create_subscription(
            _message_class(self._topics[topic]), topic, on_message, qos, raw=True,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self._qos[topic] = (reliability, durability)

    def _adapt_qos(self):
        if self.p['qos_reliability'] != 'auto' and self.p['qos_durability'] != 'auto':
            return
        for topic in self._topics:
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            self._publisher_qos[topic] = [as_names(p.qos_profile) for p in publishers]
            want = self._choose_qos(topic)
            if want != self._qos.get(topic):
                self.get_logger().info(f'{topic}: the publishers offer {want[0].name.lower()}, '
                                       f'{want[1].name.lower()}: subscribing with it')
                self._subscribe(topic, *want)

    def _offered_qos(self, topic):
        """What rosbag2 stores for ``ros2 bag play``: the QoS the topic's publishers offer.
        Asked by the bag writer when the topic's first message is written (or at the end,
        for a topic that got none), so a recorder started before its driver stores the
        driver's: the publishers as seen at that first message (or by the last graph check),
        else what the suite's writer of that topic offers (``contract.OFFERED_QOS``), else
        the subscription's own."""
        rel, dur = self._qos[topic]
        return (self._publisher_qos.get(topic) or self._contract_qos[topic]
                or {'history': 'keep_last', 'depth': self.p['qos_depth'],
                    'reliability': rel.name.lower(), 'durability': dur.name.lower()})

    # ------------------------------------------------------------ recording
    def _new_bag_path(self):
        base = Path(self.p['output_dir'])
        stamp = datetime.datetime.now(datetime.UTC).strftime('%Y%m%d-%H%M%S')
        path, k = base / f'sma_{stamp}', 1
        while path.exists():
            path, k = base / f'sma_{stamp}_{k}', k + 1
        return path

    def start(self, path=''):
        """Start a recording; (success, message, bag path)."""
        with self.lock:
            if self.recording is not None:
                return False, f'already recording to {self.recording.path}', str(self.recording.path)
        bag = Path(path) if path else self._new_bag_path()
        if bag.exists():
            return False, f'{bag} exists already: a bag is never overwritten', str(bag)
        bag.parent.mkdir(parents=True, exist_ok=True)
        try:
            offered = {t: (lambda t=t: self._offered_qos(t)) for t in self._topics}
            rec = Recording(bag, self._topics, offered,
                            storage=self.p['storage'], chunk_seconds=self.p['chunk_seconds'],
                            queue_size=self.p['queue_size'], logger=self.get_logger(),
                            custom_data={'sma.recorder': 'sma_identification/recorder'},
                            sample_topic=self.sample_topic)
        except Exception as exc:  # noqa: BLE001 (a bag that cannot be made: say why)
            return False, f'cannot create bag {bag}: {type(exc).__name__}: {exc}', str(bag)
        with self.lock:
            self.recording = rec
        self.get_logger().info(f'recording to {bag}')
        return True, f'recording to {bag}', str(bag)

    def stop(self, logger=None):
        """Stop and finalise the recording; its counts and paths."""
        with self.lock:
            rec, self.recording = self.recording, None
        if rec is None:
            return {'success': False, 'message': 'not recording'}
        rec.finish()
        self.last_bag = rec.path
        out = {'success': rec.error is None, 'path': str(rec.path), 'csv_path': '',
               'messages': rec.written, 'dropped': sum(rec.dropped.values()),
               'lost_upstream': rec.sequence_gaps}
        message = f'finalised {rec.path}: {rec.summary()}'
        if rec.error:
            message += f'; writer error: {rec.error}'
        if self.p['write_csv'] and rec.error is None:
            try:
                csv_path = write_csv(smabag.read_bag(rec.path, on_gap='split'),
                                     rec.path.with_name(rec.path.name + '.csv'))
                out['csv_path'] = str(csv_path)
                message += f'; CSV {csv_path}'
            except Exception as exc:  # noqa: BLE001 (the bag is kept; say why no CSV)
                message += f'; CSV not written: {exc}'
        out['message'] = message
        (logger or self.get_logger()).info(message)
        return out

    def _log_stats(self):
        with self.lock:
            rec = self.recording
        if rec is not None:
            self.get_logger().info(f'recording {rec.path}: {rec.summary()}')

    def finish(self):
        """Finalise any recording (the shutdown path: a logger without /rosout)."""
        if self.recording is not None:
            self.stop(rclpy.logging.get_logger(f'{self.get_name()}_shutdown'))

    def _srv_start(self, request, response):
        response.success, response.message, response.path = self.start(request.path)
        return response

    def _srv_stop(self, request, response):
        return StopRecording.Response(**self.stop())


def _make(stop):
    node = RecorderNode()
    node.fit_server = FitServer(node)
    return node


def _finish(node):
    node.finish()
    node.fit_server.close()


def main(args=None):
    return run(_make, 'recorder', args=args, finish=_finish)


if __name__ == '__main__':
    sys.exit(main())
