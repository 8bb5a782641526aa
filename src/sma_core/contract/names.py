"""The contract's names: topics, message types, frames, and QoS as plain data.

Topic names are *relative* (``sma/sample``): a node resolves them under its
namespace, so ``-r __ns:=/left`` moves a driver, its controller and its recorder
together and two benches share one domain. ``/diagnostics`` and ``/clock`` stay
absolute, as ROS convention has it (diagnostic aggregators and the sim-time
clock are one per system). ``docs/driver-contract.md`` is the prose of this file.

QoS is data here (:class:`Qos`); ``sma_ros.qos`` turns it into rclpy's
``QoSProfile`` and ``sma_core.bag`` into the profiles a bag stores.
"""

from __future__ import annotations

import dataclasses

SAMPLE_TOPIC = "sma/sample"
COMMAND_TOPIC = "sma/command"
RIG_TOPIC = "sma/rig"
JOINT_STATES_TOPIC = "sma/joint_states"
LOAD_CELL_TOPIC = "sma/load_cell"
WIRE_TEMPERATURE_TOPICS = ("sma/wire_a/temperature", "sma/wire_b/temperature")
CONTROLLER_STATE_TOPIC = "sma/controller/state"
REFERENCE_TOPIC = "sma/reference"
FIT_SUMMARY_TOPIC = "sma/identification/summary"
DIAGNOSTICS_TOPIC = "/diagnostics"
CLOCK_TOPIC = "/clock"

SAMPLE_TYPE = "sma_msgs/msg/Sample"
COMMAND_TYPE = "sma_msgs/msg/DriveCommand"

#: Message type of each of the suite's topics (the recorder records these by name).
TOPIC_TYPES: dict[str, str] = {
    SAMPLE_TOPIC: SAMPLE_TYPE,
    COMMAND_TOPIC: COMMAND_TYPE,
    RIG_TOPIC: "sma_msgs/msg/Rig",
    CONTROLLER_STATE_TOPIC: "sma_msgs/msg/ControllerState",
    FIT_SUMMARY_TOPIC: "sma_msgs/msg/FitSummary",
    JOINT_STATES_TOPIC: "sensor_msgs/msg/JointState",
    LOAD_CELL_TOPIC: "geometry_msgs/msg/WrenchStamped",
    WIRE_TEMPERATURE_TOPICS[0]: "sensor_msgs/msg/Temperature",
    WIRE_TEMPERATURE_TOPICS[1]: "sensor_msgs/msg/Temperature",
    REFERENCE_TOPIC: "std_msgs/msg/Float64",
    DIAGNOSTICS_TOPIC: "diagnostic_msgs/msg/DiagnosticArray",
    CLOCK_TOPIC: "rosgraph_msgs/msg/Clock",
}

#: Frame of the Sample and of the load-cell wrench: z along the shaft axis, positive
#: theta and torque.z in the same sense (wire a pulling increases theta).
SHAFT_FRAME = "sma_shaft"
JOINT_NAME = "sma_shaft"
WIRE_FRAMES = ("sma_wire_a", "sma_wire_b")


@dataclasses.dataclass(frozen=True)
class Qos:
    """A QoS profile by rclpy's policy names (``reliable``/``best_effort``,
    ``volatile``/``transient_local``, ``keep_last``/``keep_all``) and a depth."""

    reliability: str
    durability: str
    depth: int
    history: str = "keep_last"

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


#: Readers of sma/sample: reliable (a lost datagram is resent), volatile (a late
#: joiner gets no stale history: a controller never acts on old samples), keep-last
#: 1000 (2 s at 500 Hz: what a reader that stalls gets resent).
SAMPLE_QOS = Qos("reliable", "volatile", 1000)
#: The drivers' writer of sma/sample: keep-last 5000 (10 s at 500 Hz; discovery took
#: up to 2.8 s here), offered transient local: a transient-local reader (the recorder)
#: that matched late still gets those samples; a volatile one gets none.
SAMPLE_WRITER_QOS = Qos("reliable", "transient_local", 5000)
SAMPLE_HISTORY = SAMPLE_WRITER_QOS.depth
#: Commands: every one arrives; a burst after a stall stays short (the driver uses the latest).
COMMAND_QOS = Qos("reliable", "volatile", 10)
#: The standard-message mirrors (a reliable writer also serves best-effort readers).
MIRROR_QOS = Qos("reliable", "volatile", 100)
DIAGNOSTICS_QOS = Qos("reliable", "volatile", 10)
CLOCK_QOS = Qos("reliable", "volatile", 10)
#: The driver's rig, published once and latched.
RIG_QOS = Qos("reliable", "transient_local", 1)
#: The controller's state, one per period (2 s kept for a stalled reader).
STATE_QOS = Qos("reliable", "volatile", 1000)
REFERENCE_QOS = Qos("reliable", "volatile", 10)
#: The recorder's fit summary, latched: a late subscriber gets the last one.
SUMMARY_QOS = Qos("reliable", "transient_local", 1)


def topic_entry(entry: str) -> tuple[str, str]:
    """``"name"`` or ``"name:pkg/msg/Type"`` -> (name, type); a suite topic needs no type.

    Names may be relative (``sma/sample``: under the node's namespace) or absolute; a
    suite topic's type is looked up by its relative name (``/sma/sample`` is ``sma/sample``
    in the root namespace). ValueError naming what is wrong."""
    name, _, typ = entry.partition(":")
    name = name.strip()
    if not name or name == "/":
        raise ValueError(f"topic {entry!r} has no name")
    typ = typ.strip() or TOPIC_TYPES.get(name) or TOPIC_TYPES.get(name.lstrip("/"), "")
    if not typ:
        raise ValueError(f"topic {name!r} has no known type: give it as '{name}:pkg/msg/Type'")
    if typ.count("/") != 2:
        raise ValueError(f"topic {name!r}: type {typ!r} must be 'pkg/msg/Type'")
    return name, typ


def under_namespace(name: str, namespace: str = "/") -> str:
    """The fully qualified name of a topic: a relative ``name`` under ``namespace``
    (``sma/sample`` in ``/left`` is ``/left/sma/sample``); an absolute one as it is."""
    if name.startswith("/"):
        return name
    ns = namespace.rstrip("/")
    return f"{ns}/{name}"
