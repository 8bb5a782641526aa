"""A subscription read by the DAQ loop itself, not by an executor.

rclpy's executors rebuild their wait set on every wake-up: on this machine one
``spin_once`` costs about 0.7 ms of CPU, more than a third of a 2 ms DAQ
period. A driver only needs the commands at its tick boundaries, so its loop
takes them straight from the subscription (``take_message``, what the executors
call) and the executor serves only the rare events (parameter services).

The subscription's callback group never lets an executor run it, so no message
is taken twice; ``take_all`` returns the messages waiting, oldest first.
"""

from rclpy.callback_groups import CallbackGroup


class PolledGroup(CallbackGroup):
    """A callback group whose entities no executor waits on or runs."""

    def can_execute(self, entity):
        return False

    def beginning_execution(self, entity):
        return False

    def ending_execution(self, entity):
        pass


class PolledSubscription:
    """``node.create_subscription`` whose messages the caller takes with :meth:`take_all`."""

    def __init__(self, node, msg_type, topic, qos):
        self._group = PolledGroup()
        self.subscription = node.create_subscription(msg_type, topic, self._never, qos,
                                                     callback_group=self._group)

    @staticmethod
    def _never(msg):
        raise AssertionError('a polled subscription is never run by an executor')

    def take_all(self, limit=100000):
        """The messages waiting (at most ``limit``), oldest first; [] when none."""
        sub = self.subscription
        out = []
        with sub.handle:
            while len(out) < limit:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
                if taken is None:
                    break
                out.append(taken[0])
        return out

    def publisher_count(self):
        return self.subscription.get_publisher_count()
