"""What a driver says on /diagnostics (docs/driver-contract.md, "How a driver reports it").

ROS-free: a :class:`Status` is a level, a message and key-values; ``sma_ros``
turns it into a ``diagnostic_msgs/DiagnosticStatus``. The simulated plant and the
DAQ driver report their drive and their sampling with the same keys and the same
level rules from here.
"""

from __future__ import annotations

import dataclasses
import math

from ..safety import SafetyBits, SafetyLimits, describe

OK, WARN, ERROR = "ok", "warn", "error"

#: A real-time driver below this share of its rate is reported (WARN).
RATE_WARN_SHARE = 0.99


@dataclasses.dataclass
class Status:
    """One diagnostic status: ``level`` (ok, warn, error), ``message``, ``values`` (key, text)."""

    level: str
    message: str
    values: list[tuple[str, str]]


def drive_level(bits: int) -> str:
    """OK when enabled, WARN when only the watchdog holds the drive off (an idle bench),
    ERROR for any other bit."""
    if bits & ~int(SafetyBits.STALE_COMMAND):
        return ERROR
    return WARN if bits else OK


def drive_status(sample, reasons, received: int, refused: int, limits: SafetyLimits,
                 extra=()) -> Status:
    """The ``<node>: drive`` status of the last sample (``sma_core.contract.Sample``, or None)."""
    bits = int(SafetyBits.STALE_COMMAND) if sample is None else int(sample.safety)
    if sample is None:
        message = "currents cut: no sample yet"
    elif not bits:
        message = "drive enabled"
    else:
        message = "currents cut: " + ("; ".join(reasons) if reasons else describe(bits))
    nan = math.nan
    s = sample
    values = [("safety", str(bits)), ("safety_bits", describe(bits)),
              ("u_applied", repr(s.u if s else nan)),
              ("u_requested", repr(s.u_requested if s else nan)),
              ("current_a", f"{s.current_a if s else nan:.5f}"),
              ("current_b", f"{s.current_b if s else nan:.5f}"),
              ("temperature_a", f"{s.temperature_a if s else nan:.2f}"),
              ("temperature_b", f"{s.temperature_b if s else nan:.2f}"),
              ("commands_received", str(received)), ("commands_refused", str(refused)),
              ("command_timeout", f"{limits.command_timeout:g}"),
              ("temperature_limit", f"{limits.temperature_limit:g}"),
              ("temperature_hysteresis", f"{limits.temperature_hysteresis:g}"),
              *[(k, str(v)) for k, v in extra]]
    return Status(drive_level(bits), message, values)


def sampling_status(*, target_hz: float, achieved_hz: float, speed: float, real_time: bool,
                    samples: int, late: int, lateness_p99: float, lateness_max: float,
                    outbox=(), held_up: str | None = None, extra=()) -> Status:
    """The ``<node>: sampling`` status: WARN in real time below 99 % of the rate, or when a
    reader held up delivery (``held_up``, the outbox's warning). Lateness in s."""
    if real_time and not achieved_hz >= RATE_WARN_SHARE * target_hz:
        level, message = WARN, f"publishing {achieved_hz:.1f} Hz of {target_hz:g} Hz"
    elif held_up:
        level, message = WARN, held_up
    else:
        level = OK
        message = f"publishing {achieved_hz:.1f} Hz" + (
            "" if real_time else f" ({speed:.2f}x real time)")
    values = [("rate_target_hz", f"{target_hz:g}"), ("rate_achieved_hz", f"{achieved_hz:.2f}"),
              ("speed_vs_real_time", f"{speed:.3f}"), ("real_time", str(real_time).lower()),
              ("samples", str(samples)), ("late_ticks", str(late)),
              ("lateness_p99_ms", f"{1e3 * lateness_p99:.3f}"),
              ("lateness_max_ms", f"{1e3 * lateness_max:.3f}"),
              *[(k, str(v)) for k, v in extra], *outbox]
    return Status(level, message, values)


__all__ = ["ERROR", "OK", "Status", "WARN", "drive_level", "drive_status", "sampling_status"]
