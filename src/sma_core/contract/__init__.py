"""The driver contract in code (docs/driver-contract.md), ROS-free.

What every driver of the actuator publishes and takes, written once:

- :mod:`.names`: topic names (relative, under the node's namespace), message
  types, frames, QoS as plain data;
- :mod:`.sample`: the :class:`Sample` (one tick, the fields of ``sma_msgs/Sample``)
  and its one field map to a Record's channels (:data:`CHANNEL_FIELDS`);
- :mod:`.to_record`: samples -> Record, the one set of rules for gaps, restarts
  and cut drives; :mod:`.from_record` the way back (replay, a record as a bag);
- :mod:`.command`: the :class:`Command` a driver takes (``sma_msgs/DriveCommand``
  and the instant it arrived), whose latency the driver reports;
- :mod:`.report`: what a driver says on /diagnostics (levels, messages, keys).

The plant, the DAQ driver, replay, the recorder, the bag reader and the bench
all use these; ``sma_ros`` moves them to and from ROS messages.
"""

from . import report
from .command import Command
from .from_record import record_columns
from .names import (
    CLOCK_QOS,
    CLOCK_TOPIC,
    COMMAND_QOS,
    COMMAND_TOPIC,
    COMMAND_TYPE,
    CONTROLLER_STATE_TOPIC,
    DIAGNOSTICS_QOS,
    DIAGNOSTICS_TOPIC,
    FIT_SUMMARY_TOPIC,
    JOINT_NAME,
    JOINT_STATES_TOPIC,
    LOAD_CELL_TOPIC,
    MIRROR_QOS,
    OFFERED_QOS,
    REFERENCE_QOS,
    REFERENCE_TOPIC,
    RIG_QOS,
    RIG_TOPIC,
    SAMPLE_HISTORY,
    SAMPLE_QOS,
    SAMPLE_TOPIC,
    SAMPLE_TYPE,
    SAMPLE_WRITER_QOS,
    SHAFT_FRAME,
    STATE_QOS,
    SUMMARY_QOS,
    TOPIC_TYPES,
    TWIN_ERROR_TOPIC,
    TWIN_FIT_TOPIC,
    TWIN_JOINT_STATES_TOPIC,
    TWIN_LOAD_CELL_TOPIC,
    TWIN_QOS,
    TWIN_STATE_TOPIC,
    TWIN_WIRE_TEMPERATURE_TOPICS,
    WIRE_FRAMES,
    WIRE_TEMPERATURE_TOPICS,
    Qos,
    offered_qos,
    topic_entry,
    under_namespace,
)
from .sample import CHANNEL_FIELDS, FIELDS, Sample
from .to_record import samples_to_record

__all__ = ["report", "CHANNEL_FIELDS", "CLOCK_QOS", "CLOCK_TOPIC", "COMMAND_QOS", "COMMAND_TOPIC",
           "COMMAND_TYPE", "Command", "CONTROLLER_STATE_TOPIC", "DIAGNOSTICS_QOS", "DIAGNOSTICS_TOPIC",
           "FIELDS", "FIT_SUMMARY_TOPIC", "OFFERED_QOS", "TWIN_ERROR_TOPIC", "TWIN_FIT_TOPIC",
           "TWIN_JOINT_STATES_TOPIC", "TWIN_LOAD_CELL_TOPIC", "TWIN_QOS", "TWIN_STATE_TOPIC",
           "TWIN_WIRE_TEMPERATURE_TOPICS", "JOINT_NAME", "JOINT_STATES_TOPIC", "LOAD_CELL_TOPIC",
           "MIRROR_QOS", "Qos", "REFERENCE_QOS", "REFERENCE_TOPIC", "RIG_QOS", "RIG_TOPIC",
           "SAMPLE_HISTORY", "SAMPLE_QOS", "SAMPLE_TOPIC", "SAMPLE_TYPE", "SAMPLE_WRITER_QOS",
           "SHAFT_FRAME", "STATE_QOS", "SUMMARY_QOS", "Sample", "TOPIC_TYPES", "WIRE_FRAMES",
           "WIRE_TEMPERATURE_TOPICS", "offered_qos", "record_columns", "samples_to_record", "topic_entry", "under_namespace"]
