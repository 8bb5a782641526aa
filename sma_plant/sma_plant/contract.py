"""The driver contract in code: topic names, QoS profiles and frames (docs/driver-contract.md).

Every driver (the simulated plant, the DAQ driver, replay) and every client
(controller, recorder) uses these, so a recorder keeps every sample at 500 Hz:

- ``SAMPLE_QOS`` (readers): reliable (a lost UDP datagram is resent, not
  dropped), volatile (a late joiner gets no stale history: a controller must
  never act on old samples), keep-last 1000 (2 s at 500 Hz: the writer can
  resend anything a subscriber missed while it stalled for up to 2 s; a driver
  never blocks on a slow reader, older samples are overwritten and show as a
  sequence gap).
- ``SAMPLE_WRITER_QOS`` (the drivers' writer): reliable, keep-last 5000 (10 s),
  offered transient-local: a transient-local reader (the recorder) that matches
  the driver late, DDS discovery taking seconds here, still gets the last 10 s
  published before the match; a volatile reader (a controller) gets none of it.
- ``COMMAND_QOS``: reliable, volatile, keep-last 10: every command arrives, and
  a burst after a controller stall is short; the driver only uses the latest.
- ``MIRROR_QOS``: the standard-message mirrors, reliable, volatile, keep-last
  100. A reliable writer also serves best-effort readers (rviz, plotjuggler).
- ``RIG_QOS``: the driver's rig (sma_msgs/Rig), published once: reliable,
  transient local, keep-last 1, so a controller or recorder that joins later
  still gets it (a latched topic).
"""

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy

SAMPLE_TOPIC = '/sma/sample'
COMMAND_TOPIC = '/sma/command'
JOINT_STATES_TOPIC = '/sma/joint_states'
LOAD_CELL_TOPIC = '/sma/load_cell'
WIRE_TEMPERATURE_TOPICS = ('/sma/wire_a/temperature', '/sma/wire_b/temperature')
DIAGNOSTICS_TOPIC = '/diagnostics'
CLOCK_TOPIC = '/clock'
RIG_TOPIC = '/sma/rig'

#: Frame of the Sample and of the load-cell wrench: z along the shaft axis, positive
#: theta and torque.z in the same sense (wire a pulling increases theta).
SHAFT_FRAME = 'sma_shaft'
JOINT_NAME = 'sma_shaft'
WIRE_FRAMES = ('sma_wire_a', 'sma_wire_b')

SAMPLE_DEPTH = 1000
#: The drivers' writer history: 10 s at 500 Hz (discovery took up to 2.8 s here).
SAMPLE_HISTORY = 5000


def _reliable(depth):
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


SAMPLE_QOS = _reliable(SAMPLE_DEPTH)
SAMPLE_WRITER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SAMPLE_HISTORY,
                               reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)
COMMAND_QOS = _reliable(10)
MIRROR_QOS = _reliable(100)
DIAGNOSTICS_QOS = _reliable(10)
CLOCK_QOS = _reliable(10)
RIG_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def rig_message(rig, stamp_ns=0):
    """sma_msgs/Rig of a ``sma_core.rig.Rig``: its keys and values, and its source."""
    from sma_core.rig import RIG_KEYS
    from sma_msgs.msg import Rig as RigMsg
    msg = RigMsg()
    ns_to_stamp(stamp_ns, msg.header.stamp)
    msg.source = str(rig.source)
    msg.keys = list(RIG_KEYS)
    msg.values = [float(getattr(rig, k)) for k in RIG_KEYS]
    return msg


def rig_from_message(msg):
    """The ``sma_core.rig.Rig`` a sma_msgs/Rig describes; RigError naming a bad key or value."""
    from sma_core.rig import Rig, RigError
    if len(msg.keys) != len(msg.values):
        raise RigError(f'{msg.source}: {len(msg.keys)} keys but {len(msg.values)} values')
    return Rig.from_mapping(dict(zip(msg.keys, map(float, msg.values))),
                            source=msg.source or 'the driver')


def deliver_last_sample(publisher, logger, timeout=1.0):
    """Wait (at most ``timeout`` s) until every reader acknowledged the driver's last sample.

    A driver's shutdown publishes a last sample (currents 0) and then waits here, so it
    reaches the readers before the node goes; says so when the acknowledgements did not
    all come (DDS acks ride on the writer's heartbeat).
    """
    if not publisher.wait_for_all_acked(Duration(seconds=timeout)):
        logger.info(f'shutdown: the last sample was sent; not every reader acknowledged it '
                    f'within {timeout:g} s (DDS acks ride on the writer\'s heartbeat)')


def stamp_to_ns(stamp):
    """builtin_interfaces/Time -> integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(ns, msg):
    """Fill a builtin_interfaces/Time from integer nanoseconds (>= 0)."""
    msg.sec, msg.nanosec = divmod(int(ns), 1_000_000_000)
    return msg
