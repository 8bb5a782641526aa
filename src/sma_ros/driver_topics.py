"""What every driver publishes (docs/driver-contract.md), in one place.

:class:`DriverTopics` owns a driver's publishers: ``sma/sample`` and its standard
mirrors (``sma/joint_states``, ``sma/load_cell``, ``sma/wire_*/temperature``),
``sma/rig`` (latched) and ``/diagnostics``; every message goes through an
:class:`~sma_ros.outbox.Outbox`, so the driver's loop never waits on DDS. The
simulated plant, the DAQ driver and replay publish through it, so the mirrors
(the velocity as the backward difference of the measured angle over the stamps,
the same stamp and frames) are written once.
"""

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from diagnostic_msgs.msg import KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from sensor_msgs.msg import JointState
from sensor_msgs.msg import Temperature
from sma_core import contract
from sma_msgs.msg import Rig as RigMsg
from sma_msgs.msg import Sample as SampleMsg

from .messages import fill_sample
from .messages import ns_to_stamp
from .messages import rig_message
from .outbox import Outbox
from .qos import profile

LEVELS = {contract.report.OK: DiagnosticStatus.OK, contract.report.WARN: DiagnosticStatus.WARN,
          contract.report.ERROR: DiagnosticStatus.ERROR}


def diagnostic_status(name, hardware_id, status):
    """A ``sma_core.contract.report.Status`` as a diagnostic_msgs/DiagnosticStatus."""
    return DiagnosticStatus(level=LEVELS[status.level], name=name, message=status.message,
                            hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=v) for k, v in status.values])


class DriverTopics:
    """A driver's publishers and its outbox.

    Parameters
    ----------
    node : the driver's node (a lifecycle node with ``lifecycle=True``: the sample
        and the mirrors are lifecycle publishers, published only while active).
    load_cell : whether ``sma/load_cell`` is published.
    temperature_variance : callable(channel 'T_a'|'T_b') -> degC^2 of the
        Temperature mirrors (default 0: unknown, the sensor_msgs convention).
    threaded : the outbox publishes from its own thread (False: at once, for a
        simulation faster than real time).
    """

    def __init__(self, node, *, load_cell=True, lifecycle=False, temperature_variance=None,
                 threaded=True, open_now=True):
        self.node = node
        self.lifecycle = lifecycle
        self.rig_pub = node.create_publisher(RigMsg, contract.RIG_TOPIC, profile(contract.RIG_QOS))
        self.diag_pub = node.create_publisher(DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
                                              profile(contract.DIAGNOSTICS_QOS))
        self.outbox = Outbox(logger=node.get_logger(), threaded=threaded)
        self.mirrors = True
        self.variance = temperature_variance or (lambda channel: 0.0)
        self.sample_pub = None
        self._msgs = (SampleMsg(), JointState(name=[contract.JOINT_NAME]), WrenchStamped(),
                      [Temperature() for _ in contract.WIRE_FRAMES])
        self._msgs[2].header.frame_id = contract.SHAFT_FRAME
        for temp, frame in zip(self._msgs[3], contract.WIRE_FRAMES):
            temp.header.frame_id = frame
        if open_now:
            self.open(load_cell)

    def open(self, load_cell=True):
        """Create the publishers of the sample and its mirrors (a DAQ driver: at configure,
        once its channel map says whether the bench has a load cell)."""
        create = self.node.create_lifecycle_publisher if self.lifecycle else self.node.create_publisher
        self.sample_pub = create(SampleMsg, contract.SAMPLE_TOPIC,
                                 profile(contract.SAMPLE_WRITER_QOS))
        mirror = profile(contract.MIRROR_QOS)
        self.joint_pub = create(JointState, contract.JOINT_STATES_TOPIC, mirror)
        self.wrench_pub = (create(WrenchStamped, contract.LOAD_CELL_TOPIC, mirror)
                           if load_cell else None)
        self.temp_pubs = [create(Temperature, t, mirror) for t in contract.WIRE_TEMPERATURE_TOPICS]
        self._previous = None

    @property
    def sample_topic(self):
        return self.sample_pub.topic_name

    def announce(self, rig):
        """Publish the driver's rig on sma/rig (latched)."""
        self.rig_pub.publish(rig_message(rig, self.node.get_clock().now().nanoseconds))

    def publish(self, sample):
        """One tick: the Sample, then (``mirrors``) the mirrors of the same stamp."""
        sample_msg, joint, wrench, temps = self._msgs
        self.outbox.publish(self.sample_pub, fill_sample(sample_msg, sample))
        previous, self._previous = self._previous, sample
        if not self.mirrors:
            return
        stamp = sample_msg.header.stamp
        joint.header.stamp = stamp
        joint.position = [sample.theta]
        dt = (sample.stamp_ns - previous.stamp_ns) * 1e-9 if previous is not None else 0.0
        # The DAQ measures no velocity: backward difference of the measured angle.
        joint.velocity = [(sample.theta - previous.theta) / dt if dt > 0 else 0.0]
        self.outbox.publish(self.joint_pub, joint)
        if self.wrench_pub is not None:
            wrench.header.stamp = stamp
            wrench.wrench.torque.z = float(sample.torque)
            self.outbox.publish(self.wrench_pub, wrench)
        for pub, temp, channel in zip(self.temp_pubs, temps, ('T_a', 'T_b')):
            temp.header.stamp = stamp
            temp.temperature = float(sample.channel(channel))
            temp.variance = float(self.variance(channel))
            self.outbox.publish(pub, temp)

    def publish_diagnostics(self, stamp_ns, statuses, hardware_id):
        """/diagnostics: ``statuses`` are (name suffix, ``contract.report.Status``) pairs,
        named ``<node>: <suffix>`` (``left/plant: drive`` for a plant in /left)."""
        array = DiagnosticArray()
        ns_to_stamp(stamp_ns, array.header.stamp)
        name = self.node.get_fully_qualified_name().lstrip('/')
        array.status = [diagnostic_status(f'{name}: {suffix}', hardware_id, status)
                        for suffix, status in statuses]
        self.outbox.publish(self.diag_pub, array)

    def close(self, deliver=True, timeout=1.0):
        """Send what is queued; with ``deliver``, wait (at most ``timeout`` s) until every
        reader acknowledged the last sample, so a shutdown's last sample reaches them."""
        sent = self.outbox.flush(timeout)
        if (deliver and sent and self.sample_pub is not None
                and not self.sample_pub.wait_for_all_acked(Duration(seconds=timeout))):
            self.node.get_logger().info(
                f'shutdown: the last sample was sent; not every reader acknowledged it within '
                f"{timeout:g} s (DDS acks ride on the writer's heartbeat)")
        self.outbox.close(0.5)

    def destroy(self):
        """Remove the publishers of the sample and the mirrors (a lifecycle cleanup)."""
        if self.sample_pub is None:
            return
        self.outbox.flush(1.0)
        destroy = (self.node.destroy_lifecycle_publisher if self.lifecycle
                   else self.node.destroy_publisher)
        for pub in (self.sample_pub, self.joint_pub, self.wrench_pub, *self.temp_pubs):
            if pub is not None:
                destroy(pub)
        self.sample_pub = None


def time_msg(ns):
    return ns_to_stamp(ns, TimeMsg())
