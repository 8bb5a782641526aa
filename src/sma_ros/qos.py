"""The contract's QoS (``sma_core.contract.Qos``, plain data) as rclpy profiles."""

from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy


def profile(qos, depth=None):
    """The ``rclpy.qos.QoSProfile`` of a ``sma_core.contract.Qos`` (``depth`` overrides)."""
    return QoSProfile(history=HistoryPolicy[qos.history.upper()],
                      depth=int(qos.depth if depth is None else depth),
                      reliability=ReliabilityPolicy[qos.reliability.upper()],
                      durability=DurabilityPolicy[qos.durability.upper()])


def as_names(profile):
    """An rclpy QoS profile as the names and nanoseconds a bag stores, every policy
    (``sma_core.bag.qos_profile``: what ``ros2 bag record`` keeps of an offered QoS)."""
    return {'history': profile.history.name.lower(), 'depth': int(profile.depth),
            'reliability': profile.reliability.name.lower(),
            'durability': profile.durability.name.lower(),
            'deadline': profile.deadline.nanoseconds, 'lifespan': profile.lifespan.nanoseconds,
            'liveliness': profile.liveliness.name.lower(),
            'liveliness_lease_duration': profile.liveliness_lease_duration.nanoseconds,
            'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions)}
