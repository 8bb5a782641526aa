"""One sample of the driver contract, and its one field map to a Record's channels.

A :class:`Sample` is what ``sma_msgs/Sample`` carries, field for field (its
``header.stamp`` as integer nanoseconds): the simulated bench
(``sma_core.bench.SimulatedDAQ``), the DAQ loop (``sma_core.daq.driver``) and
replay make them; ``sma_ros.messages`` moves them to and from the message; the
recorder's bags come back through :func:`sma_core.contract.to_record.samples_to_record`.

:data:`CHANNEL_FIELDS` is the map between the record's channel names
(``shared/spec/data-format.md``: ``T_a``, ``i_a``, ...) and the sample's fields
(``temperature_a``, ``current_a``, ...), the only place it is written.
"""

from __future__ import annotations

import dataclasses
import math

from ..safety import SafetyBits

#: Record channel -> Sample field (the Sample fields with a Record channel of their own).
CHANNEL_FIELDS: dict[str, str] = {
    "theta": "theta", "torque": "torque", "T_a": "temperature_a", "T_b": "temperature_b",
    "i_a": "current_a", "i_b": "current_b", "u": "u",
}

#: The Sample's fields after the header, in the message's order.
FIELDS: tuple[str, ...] = ("sequence", "theta", "torque", "temperature_a", "temperature_b",
                           "current_a", "current_b", "u", "u_requested", "safety")


@dataclasses.dataclass(frozen=True)
class Sample:
    """One tick of a driver (docs/driver-contract.md, "Messages, units, frames").

    ``stamp_ns``: the instant the channels were sampled, ns (system clock, or sim
    time from 0); ``sequence``: the driver's counter, +1 per tick; ``theta`` rad,
    ``torque`` N*m (NaN: no load cell), ``temperature_a``/``_b`` degC,
    ``current_a``/``_b`` A and ``u`` (NaN while the drive is cut) applied over
    [stamp, next stamp); ``u_requested`` the last command received (NaN: none);
    ``safety`` the OR of ``sma_core.safety.SafetyBits`` (0: drive enabled).
    """

    stamp_ns: int
    sequence: int
    theta: float
    torque: float
    temperature_a: float
    temperature_b: float
    current_a: float
    current_b: float
    u: float
    u_requested: float
    safety: int

    @property
    def t(self) -> float:
        """The stamp in seconds."""
        return self.stamp_ns * 1e-9

    @property
    def enabled(self) -> bool:
        return self.safety == 0

    def channel(self, name: str) -> float:
        """A reading by its Record channel name (``T_a``, ``i_a``, ...) or its field name."""
        return getattr(self, CHANNEL_FIELDS.get(name, name))

    def __getitem__(self, name: str) -> float:
        return self.channel(name)

    def replace(self, **changes) -> Sample:
        return dataclasses.replace(self, **changes)

    def cut(self, stamp_ns: int | None = None, sequence: int | None = None) -> Sample:
        """This reading with the drive off: currents 0, ``u`` NaN, DEVICE_FAULT set
        (the last sample a driver publishes at shutdown)."""
        return dataclasses.replace(
            self, stamp_ns=self.stamp_ns if stamp_ns is None else int(stamp_ns),
            sequence=self.sequence if sequence is None else int(sequence),
            current_a=0.0, current_b=0.0, u=math.nan,
            safety=int(self.safety) | int(SafetyBits.DEVICE_FAULT))

    @classmethod
    def from_channels(cls, stamp_ns: int, sequence: int, channels, *, u: float,
                      u_requested: float, safety: int) -> Sample:
        """A sample from readings keyed by Record channel names (``theta``, ``T_a``, ...)."""
        return cls(int(stamp_ns), int(sequence),
                   **{f: float(channels[c]) for c, f in CHANNEL_FIELDS.items() if c != "u"},
                   u=float(u), u_requested=float(u_requested), safety=int(safety))
