"""A subscription read by the caller's own loop (a DAQ tick, the controller's timer).

rclpy's executors rebuild their wait set on every wake-up: on this machine one
``spin_once`` costs about 0.7 ms of CPU, more than a third of a 2 ms DAQ period.
A loop that needs the messages only at its ticks takes them itself with
:meth:`PolledSubscription.take_all`.

Where rclpy's private ``take_message`` is verified (:mod:`sma_ros.rclpy_private`),
the subscription sits in a callback group no executor runs, and ``take_all``
takes straight from it. Elsewhere, or with ``queued=True`` (an executor that
runs every subscription whatever its group, such as rclpy's EventsExecutor), the
node's executor runs a callback that queues the newest ``qos.depth`` messages,
and ``take_all`` empties that queue: the same messages, one executor wake-up each.
"""

import collections

from rclpy.callback_groups import CallbackGroup

from . import rclpy_private


class PolledGroup(CallbackGroup):
    """A callback group whose entities no executor waits on or runs."""

    def can_execute(self, entity):
        return False

    def beginning_execution(self, entity):
        return False

    def ending_execution(self, entity):
        pass


class PolledSubscription:
    """``node.create_subscription`` whose messages the caller takes with :meth:`take_all`.

    ``queued``: always use the public path (a callback that queues), for an executor
    that runs every subscription (EventsExecutor); the node's executor must spin then.
    ``with_info``: :meth:`take_all` gives ``(msg, info)`` pairs, ``info`` rclpy's
    MessageInfo (a dict: ``source_timestamp``, ``received_timestamp``, ns).
    """

    def __init__(self, node, msg_type, topic, qos, *, queued=False, with_info=False):
        self.private = rclpy_private.PRIVATE and not queued
        self.with_info = with_info
        if self.private:
            self._queue = None
            self.subscription = node.create_subscription(msg_type, topic, self._never, qos,
                                                         callback_group=PolledGroup())
        else:
            self._queue = collections.deque(maxlen=qos.depth)
            self.subscription = node.create_subscription(
                msg_type, topic, self._receive_with_info if with_info else self._receive, qos)

    def _receive(self, msg):
        self._queue.append(msg)

    def _receive_with_info(self, msg, info):
        self._queue.append((msg, info))

    @staticmethod
    def _never(msg):
        raise AssertionError('a polled subscription is never run by an executor')

    def take_all(self, limit=100000):
        """The messages waiting (at most ``limit``), oldest first; [] when none."""
        if self.private:
            return rclpy_private.take_messages(self.subscription, limit, self.with_info)
        queue, out = self._queue, []
        while queue and len(out) < limit:
            out.append(queue.popleft())
        return out

    def publisher_count(self):
        return self.subscription.get_publisher_count()

    def destroy(self, node):
        node.destroy_subscription(self.subscription)
