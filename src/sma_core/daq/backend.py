"""The interface every DAQ back-end implements, and the errors it raises.

A back-end moves raw numbers (ADC and DAC codes) between the host and one
device; it knows the wire protocol, not the physics. Conversion to SI units is
the channel map's job (:mod:`sma_core.daq.channels`); the session that joins the
two is :class:`sma_core.daq.device.Daq`.

Life of a back-end::

    b.open(rate)            # connect and check the device (identity, version); DeviceInfo
    while running:
        s = b.read()        # the next sample: RawSample (blocks at most ~ timeout)
        b.write({...})      # the drive outputs, raw codes by output name
    b.safe()                # both currents off (also on every error path)
    b.close()

``b.set_trips({...})`` asks the device for its own over-temperature trip (raw
codes, :mod:`sma_core.daq.trip`), armed at once if open and again at every
``open``; ``b.trips_armed`` says which inputs the device confirmed (a device
without a trip of its own confirms none).

Every failure is a :class:`DeviceError`; its subclasses say what kind, so the
caller can count them (diagnostics) and decide to reconnect.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Mapping


class DeviceError(RuntimeError):
    """The device cannot be used right now (the caller drives outputs safe and reconnects)."""


class DeviceUnavailable(DeviceError):
    """No connection: refused, closed, unplugged, or the server went away."""


class DeviceTimeout(DeviceError):
    """The device did not answer (or sent no sample) within the timeout."""


class ProtocolError(DeviceError):
    """The device answered with something that is not a valid frame/response.

    ``kind`` is a short tag counted by the diagnostics: ``"checksum"``,
    ``"garbage"``, ``"exception"`` (a Modbus exception response), ``"version"``,
    ``"identity"``.
    """

    def __init__(self, message: str, kind: str = "garbage"):
        super().__init__(message)
        self.kind = kind


class SensorFault(DeviceError):
    """The device answers but a reading cannot be trusted (out of range, stuck, status bit)."""

    def __init__(self, message: str, channel: str, kind: str):
        super().__init__(message)
        self.channel = channel
        self.kind = kind


@dataclasses.dataclass(frozen=True)
class DeviceInfo:
    """What ``open`` found: a one-line description and the sample period (s) it runs at."""

    description: str
    period: float
    has_device_clock: bool
    has_device_sequence: bool


@dataclasses.dataclass(frozen=True)
class RawSample:
    """One sample of raw channel values.

    ``sequence``: the driver's sample index (unwrapped, +1 per sample period; a
    jump of k > 1 means k - 1 samples were lost). ``device_sequence``: the
    device's own counter, unwrapped, when it has one (else None).
    ``device_time``: when the channels were sampled, s, on the device clock (or
    on the host's monotonic clock when the device has none, see
    ``DeviceInfo.has_device_clock``). ``host_time``: ``time.monotonic()`` when
    the sample reached the host. ``scheduled``: for a polled device, the host
    monotonic time the poll was due (else None). ``values``: raw codes by
    signal name. ``outputs``: the output codes the device reports as applied
    (empty when it does not report them). ``status``: device status bits, 0 = ok
    (the serial protocol's bits; Modbus devices have none). ``flagged``: input
    signals whose device status register reports a fault (over/under range,
    open circuit).
    """

    sequence: int
    device_sequence: int | None
    device_time: float
    host_time: float
    scheduled: float | None
    values: Mapping[str, int]
    outputs: Mapping[str, int]
    status: int = 0
    flagged: tuple[str, ...] = ()


class Backend(abc.ABC):
    """One DAQ device behind one protocol."""

    #: Name used in diagnostics and channel maps ("modbus", "serial").
    kind: str = ""
    #: time.monotonic() when the last safe command was handed to the link (None: never).
    last_safe_sent: float | None = None
    #: The device trip asked for: input name -> (trip code, rearm code).
    trips: Mapping[str, tuple[int, int]] = {}
    #: Inputs whose trip (as in ``trips``) the device has confirmed.
    trips_armed: frozenset = frozenset()

    def set_trips(self, trips: Mapping[str, tuple[int, int]]) -> None:
        """Ask for the device's own trip: armed now if open, and at every ``open``.

        The base device has none: ``trips_armed`` stays empty. Raises
        :class:`DeviceError` only if the link fails while arming.
        """
        self.trips = dict(trips)

    @abc.abstractmethod
    def open(self, rate: float) -> DeviceInfo:
        """Connect, check the device and set it to sample at ``rate`` Hz (or poll at it).

        Leaves the outputs in the safe state. Raises :class:`DeviceError`.
        """

    @abc.abstractmethod
    def read(self) -> RawSample:
        """The next sample; blocks for at most about one sample period plus the timeout."""

    @abc.abstractmethod
    def write(self, outputs: Mapping[str, int]) -> None:
        """Set the drive outputs (raw codes by output name; ``enable`` is 0/1)."""

    @abc.abstractmethod
    def safe(self, confirm: bool = True) -> None:
        """Drive both currents off (safe codes, driver disabled). Raises DeviceError if it cannot.

        ``confirm=False``: send the safe command without waiting for the device to
        acknowledge it (on a link that just timed out or garbled an answer, waiting
        would only cost the timeout; the device's own watchdog is the backstop).
        """

    @abc.abstractmethod
    def close(self) -> None:
        """Release the connection; never raises."""

    @property
    @abc.abstractmethod
    def is_open(self) -> bool:
        """Whether the connection is up (as far as the host knows)."""


def unwrap(previous: int | None, raw: int, bits: int) -> int:
    """Unwrap a ``bits``-wide wrapping counter: the value nearest ``previous`` congruent to raw.

    Steps forward of up to half the range are taken as forward (gaps); anything
    else as a small step back (a repeated or reordered value).
    """
    modulus = 1 << bits
    raw %= modulus
    if previous is None:
        return raw
    delta = (raw - previous) % modulus
    if delta >= modulus // 2:
        delta -= modulus
    return previous + delta
