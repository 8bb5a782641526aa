"""The rig a driver announces on sma/rig (latched), as a node that uses it hears it."""

import math
import time

from rclpy.executors import SingleThreadedExecutor
from sma_core import contract
from sma_core.rig import RigError
from sma_msgs.msg import Rig as RigMsg

from .messages import rig_of
from .qos import profile


class RigListener:
    """Subscribes to sma/rig; ``announced`` is the driver's last rig (None before one).

    Once a node has taken a rig for its model (``in_use``), an announcement that
    differs is logged as a warning naming the constants: the model is not changed
    behind the user's back."""

    def __init__(self, node):
        self.node = node
        self.announced = None
        self.in_use = None
        self.subscription = node.create_subscription(RigMsg, contract.RIG_TOPIC, self._on_rig,
                                                     profile(contract.RIG_QOS))

    def _on_rig(self, msg):
        try:
            rig = rig_of(msg)
        except RigError as error:
            self.node.get_logger().error(f'the driver announced a rig that is refused: {error}',
                                         throttle_duration_sec=10.0)
            return
        self.announced = rig
        used = self.in_use
        if used is not None and rig.to_mapping() != used.to_mapping():
            differ = [k for k, v in rig.to_mapping().items() if getattr(used, k) != v]
            self.node.get_logger().warning(
                f"the driver announces the rig {rig.source}, which differs from the model's "
                f'({used.source}) in {", ".join(differ)}; the model is kept: restart to take it')

    def wait(self, stop, log_every=10.0):
        """Spin the node until a rig is announced; it, or None when ``stop`` was set first."""
        executor, said = SingleThreadedExecutor(), -math.inf
        executor.add_node(self.node)
        try:
            while self.announced is None and not stop.is_set():
                if time.monotonic() - said >= log_every:
                    self.node.get_logger().info(
                        f"waiting for the driver's rig on {self.subscription.topic_name} (start "
                        'the driver, or give one: -p rig:=NAME|PATH)')
                    said = time.monotonic()
                executor.spin_once(timeout_sec=0.1)
        finally:
            executor.remove_node(self.node)
            executor.shutdown()
            # Leave the node with no executor: one that adds it later (rclpy's EventsExecutor)
            # then sees every entity made meanwhile (with the stale one set, it ran no timer).
            self.node.executor = None
        return self.announced
