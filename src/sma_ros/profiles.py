"""The contract's QoS profiles (``sma_core.contract``) as rclpy ``QoSProfile`` objects, by name."""

from sma_core import contract

from .qos import profile

SAMPLE_QOS = profile(contract.SAMPLE_QOS)
SAMPLE_WRITER_QOS = profile(contract.SAMPLE_WRITER_QOS)
COMMAND_QOS = profile(contract.COMMAND_QOS)
MIRROR_QOS = profile(contract.MIRROR_QOS)
DIAGNOSTICS_QOS = profile(contract.DIAGNOSTICS_QOS)
CLOCK_QOS = profile(contract.CLOCK_QOS)
RIG_QOS = profile(contract.RIG_QOS)
STATE_QOS = profile(contract.STATE_QOS)
REFERENCE_QOS = profile(contract.REFERENCE_QOS)
SUMMARY_QOS = profile(contract.SUMMARY_QOS)
