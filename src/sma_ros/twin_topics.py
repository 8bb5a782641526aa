"""What the live twin publishes for each sample (sma_identification/twin), in one place.

:class:`TwinTopics` turns a ``sma_core.twin.TwinStep`` and the sample it answers into

- ``sma/twin/state`` (sma_msgs/TwinState): measurement, prediction, error, running fit %;
- the prediction on the driver's standard messages, under ``sma/twin/``
  (``joint_states``, ``load_cell`` when the bench has one, ``wire_a/temperature``,
  ``wire_b/temperature``), so a plotting tool that shows ``/sma/joint_states``
  shows ``/sma/twin/joint_states`` beside it with the same field paths;
- ``sma/twin/error`` and ``sma/twin/fit_percent`` (std_msgs/Float64MultiArray, one
  value per channel in ``sma_core.twin.CHANNELS`` order, labelled in the layout);

every message through an :class:`~sma_ros.outbox.Outbox`, so the twin's loop only
serialises.
"""

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from sensor_msgs.msg import Temperature
from sma_core import contract
from sma_core.twin import CHANNELS
from sma_msgs.msg import TwinState
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import MultiArrayDimension

from .outbox import Outbox
from .profiles import TWIN_QOS

#: TwinState's field name of each twin channel (the Sample's), and the four fields of each.
STATE_NAMES = {'theta': 'theta', 'torque': 'torque', 'T_a': 'temperature_a',
               'T_b': 'temperature_b'}
_FIELDS = tuple((n, f'{n}_hat', f'{n}_error', f'{n}_fit_percent')
                for n in (STATE_NAMES[c] for c in CHANNELS))


def _labelled(label):
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label + ': ' + ','.join(CHANNELS),
                                          size=len(CHANNELS), stride=len(CHANNELS))]
    return msg


class TwinTopics:
    """The twin's publishers; ``standard``: also the standard messages."""

    def __init__(self, node, model_name, *, load_cell=True, standard=True, threaded=True):
        self.node = node
        self.model_name = model_name
        self.standard = standard
        self.outbox = Outbox(logger=node.get_logger(), threaded=threaded)
        self.state_pub = node.create_publisher(TwinState, contract.TWIN_STATE_TOPIC, TWIN_QOS)
        self._state = TwinState(model=model_name)
        self._state.header.frame_id = contract.SHAFT_FRAME
        if not standard:
            return
        self.joint_pub = node.create_publisher(JointState, contract.TWIN_JOINT_STATES_TOPIC,
                                               TWIN_QOS)
        self.wrench_pub = (node.create_publisher(WrenchStamped, contract.TWIN_LOAD_CELL_TOPIC,
                                                 TWIN_QOS) if load_cell else None)
        self.temp_pubs = [node.create_publisher(Temperature, t, TWIN_QOS)
                          for t in contract.TWIN_WIRE_TEMPERATURE_TOPICS]
        self.error_pub = node.create_publisher(Float64MultiArray, contract.TWIN_ERROR_TOPIC,
                                               TWIN_QOS)
        self.fit_pub = node.create_publisher(Float64MultiArray, contract.TWIN_FIT_TOPIC, TWIN_QOS)
        self._joint = JointState(name=[contract.JOINT_NAME])
        self._wrench = WrenchStamped()
        self._wrench.header.frame_id = contract.SHAFT_FRAME
        self._temps = [Temperature() for _ in contract.WIRE_FRAMES]
        for temp, frame in zip(self._temps, contract.WIRE_FRAMES):
            temp.header.frame_id = frame
        self._error, self._fit = _labelled('error'), _labelled('fit_percent')

    def publish(self, msg, step, window, compute_time, latency):
        """The twin's answer ``step`` to the sma_msgs/Sample ``msg``."""
        s = self._state
        s.header.stamp = msg.header.stamp
        s.sequence = msg.sequence
        s.run = step.run
        s.index = step.index
        s.window = window
        for names, y, p, e, f in zip(_FIELDS, (msg.theta, msg.torque, msg.temperature_a,
                                               msg.temperature_b), step.predicted, step.error,
                                     step.fit_percent):
            setattr(s, names[0], y)
            setattr(s, names[1], p)
            setattr(s, names[2], e)
            setattr(s, names[3], f)
        s.xi_a_hat, s.xi_b_hat = step.xi
        s.compute_time, s.latency = compute_time, latency
        self.outbox.publish(self.state_pub, s)
        if not self.standard:
            return
        stamp = msg.header.stamp
        self._joint.header.stamp = stamp
        self._joint.position = [step.predicted[0]]
        self.outbox.publish(self.joint_pub, self._joint)
        if self.wrench_pub is not None:
            self._wrench.header.stamp = stamp
            self._wrench.wrench.torque.z = step.predicted[1]
            self.outbox.publish(self.wrench_pub, self._wrench)
        for pub, temp, value in zip(self.temp_pubs, self._temps, step.predicted[2:]):
            temp.header.stamp = stamp
            temp.temperature = value
            self.outbox.publish(pub, temp)
        self._error.data = list(step.error)
        self.outbox.publish(self.error_pub, self._error)
        self._fit.data = list(step.fit_percent)
        self.outbox.publish(self.fit_pub, self._fit)

    def close(self):
        self.outbox.close(1.0)
