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
    """An rclpy QoS profile as the names a bag stores (``sma_core.bag.qos_from_dict``)."""
    return {'history': profile.history.name.lower(), 'depth': int(profile.depth),
            'reliability': profile.reliability.name.lower(),
            'durability': profile.durability.name.lower()}
