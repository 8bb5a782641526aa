"""The contract's values as ROS messages: stamps, ``Sample``, ``Command``, ``Rig``.

``sma_core.contract.Sample`` and ``sma_msgs/Sample`` have the same fields
(``sma_core.contract.FIELDS``); these functions are the only place one becomes
the other.
"""

from sma_core.contract import Command
from sma_core.contract import FIELDS
from sma_core.contract import Sample
from sma_core.contract import SHAFT_FRAME
from sma_core.contract.rig_message import rig_fields
from sma_core.contract.rig_message import rig_from_fields
from sma_msgs.msg import FitSummary
from sma_msgs.msg import Rig as RigMsg
from sma_msgs.msg import Sample as SampleMsg


def stamp_to_ns(stamp):
    """builtin_interfaces/Time -> integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(ns, msg):
    """Fill a builtin_interfaces/Time from integer nanoseconds (>= 0); returns it."""
    msg.sec, msg.nanosec = divmod(int(ns), 1_000_000_000)
    return msg


def fill_sample(msg, sample):
    """Write a ``sma_core.contract.Sample`` into a sma_msgs/Sample (reused: no allocation)."""
    ns_to_stamp(sample.stamp_ns, msg.header.stamp)
    msg.header.frame_id = SHAFT_FRAME
    msg.sequence = int(sample.sequence)
    msg.theta = float(sample.theta)
    msg.torque = float(sample.torque)
    msg.temperature_a = float(sample.temperature_a)
    msg.temperature_b = float(sample.temperature_b)
    msg.current_a = float(sample.current_a)
    msg.current_b = float(sample.current_b)
    msg.u = float(sample.u)
    msg.u_requested = float(sample.u_requested)
    msg.safety = int(sample.safety)
    return msg


def sample_message(sample):
    return fill_sample(SampleMsg(), sample)


def sample_of(msg):
    """The ``sma_core.contract.Sample`` a sma_msgs/Sample carries."""
    return Sample(stamp_to_ns(msg.header.stamp), *(getattr(msg, f) for f in FIELDS))


def fill_command(msg, u, stamp_ns, sample_sequence=0, sample_stamp_ns=0):
    """Write a drive command into a sma_msgs/DriveCommand (reused): ``u``, the instant it was
    computed and the sample it answers (0: none)."""
    ns_to_stamp(stamp_ns, msg.header.stamp)
    msg.u = float(u)
    msg.sample_sequence = int(sample_sequence)
    ns_to_stamp(sample_stamp_ns, msg.sample_stamp)
    return msg


def command_of(msg, info=None):
    """The ``sma_core.contract.Command`` a sma_msgs/DriveCommand carries; ``received_ns`` from
    the middleware's reception stamp in ``info`` (rclpy's MessageInfo; 0: not known)."""
    received = int(info.get('received_timestamp', 0)) if info else 0
    return Command(msg.u, stamp_to_ns(msg.header.stamp), int(msg.sample_sequence),
                   stamp_to_ns(msg.sample_stamp), received)


#: The float fields of sma_msgs/ControllerState that a ``sma_core.control.ControlStep`` fills.
STATE_FIELDS = ('reference', 'reference_rate', 'measured', 'error', 'xi_a', 'xi_b',
                'sliding_variable', 'virtual_input', 'u')


def fill_controller_state(msg, step, law, mode, stamp_ns, sample_sequence=0):
    """Write a ``sma_core.control.ControlStep`` into a sma_msgs/ControllerState (reused);
    ``sample_sequence``: the newest sample it used."""
    ns_to_stamp(stamp_ns, msg.header.stamp)
    msg.sample_sequence = int(sample_sequence)
    msg.law, msg.mode = law, mode
    for field in STATE_FIELDS:
        setattr(msg, field, float(getattr(step, field)))
    msg.saturated, msg.safe_state, msg.reason = bool(step.saturated), bool(step.safe_state), step.reason
    return msg


def rig_message(rig, stamp_ns=0):
    """sma_msgs/Rig of a ``sma_core.rig.Rig``: its keys and values, and its source."""
    msg = RigMsg()
    ns_to_stamp(stamp_ns, msg.header.stamp)
    msg.source, msg.keys, msg.values = rig_fields(rig)
    return msg


def rig_of(msg):
    """The ``sma_core.rig.Rig`` a sma_msgs/Rig describes; RigError naming a bad key or value."""
    return rig_from_fields(msg.source, msg.keys, msg.values)


def fit_summary(report, record, out_dir, stamp_ns):
    """sma_msgs/FitSummary of a diagnosis report (shared/spec/data-format.md)."""
    msg = FitSummary()
    ns_to_stamp(stamp_ns, msg.header.stamp)
    msg.record = str(record)
    base = report.get('baseline', {})
    msg.effects = [str(e) for e in base.get('effects', [])]
    params = base.get('parameters', {})
    msg.parameter_names = list(map(str, params))
    msg.parameter_values = [float(v) for v in params.values()]
    fits = base.get('fit_percent', {})
    msg.channels = list(map(str, fits))
    msg.fit_percent = [float('nan') if v is None else float(v) for v in fits.values()]
    msg.bic = float(base.get('bic', float('nan')))
    verdict = report.get('verdict', {})
    msg.missing_effect = verdict.get('missing_effect') or ''
    msg.confidence = str(verdict.get('confidence', ''))
    msg.report_path = str(out_dir)
    return msg
