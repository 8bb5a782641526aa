"""One drive command of the driver contract, as the driver received it.

``sma_msgs/DriveCommand`` carries ``u``, the instant it was computed
(``header.stamp``) and the sample it answers (``sample_sequence``,
``sample_stamp``: the newest sample the controller had used; 0 when the
publisher does not say, e.g. a command profile). The driver adds the instant
the command reached it (``received_ns``, the driver host's system clock, the
clock its samples are stamped with), so

    latency = received_ns - sample_stamp_ns                                 ns

is the loop's sample-to-command latency measured end to end, on one clock
(docs/control.md, "Acting on the newest sample").
"""

from __future__ import annotations

from typing import NamedTuple


class Command(NamedTuple):
    """A command received by a driver (stamps in ns; 0: not known)."""

    u: float
    stamp_ns: int = 0
    sample_sequence: int = 0
    sample_stamp_ns: int = 0
    received_ns: int = 0

    @property
    def latency_ns(self) -> int | None:
        """received - stamp of the sample answered, ns; None when either is not known."""
        if self.sample_stamp_ns <= 0 or self.received_ns <= 0:
            return None
        return self.received_ns - self.sample_stamp_ns


def as_command(command) -> Command:
    """A :class:`Command` as it is, or a bare ``u`` (float) as a command that says nothing else."""
    return command if isinstance(command, Command) else Command(float(command))


__all__ = ["Command", "as_command"]
