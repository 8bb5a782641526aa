"""What the DAQ driver says on /diagnostics: connection, sampling, drive. ROS-free.

The keys and level rules of ``sma_core.contract.report`` (the same as the
simulated plant's), plus the device's own: link, errors, reconnects, the time to
the safe state, the device trip (docs/daq.md).
"""

from __future__ import annotations

from ..contract.report import ERROR, OK, WARN, Status, drive_status, sampling_status
from ..safety import SafetyBits, SafetyLimits, describe


def unconfigured(config_error: str) -> list[tuple[str, Status]]:
    """The statuses of a driver not configured (``config_error``: why, '' when not tried)."""
    conn = Status(ERROR if config_error else WARN,
                  f"not configured: {config_error}" if config_error else "not configured", [])
    return [("connection", conn), ("sampling", Status(WARN, "not sampling", [])),
            ("drive", Status(WARN, "outputs safe (not configured)", []))]


def statuses(drv, cmap, *, outbox=(), held_up=None, message=None) -> list[tuple[str, Status]]:
    """[(name, Status)] of a configured :class:`sma_core.daq.driver.DaqDriver`."""
    st = drv.stats.snapshot()
    return [("connection", _connection(drv, cmap, st)),
            ("sampling", _sampling(drv, st, outbox, held_up)),
            ("drive", _drive(drv, st, message))]


def _connection(drv, cmap, st) -> Status:
    errors = {k: v for k, v in st["errors"].items() if v}
    if drv.connected:
        level, message = OK, f"connected ({drv.state}): {drv.info.description}"
        if errors and st["last_error"]:
            level, message = WARN, message + f'; last error: {st["last_error"]}'
    else:
        level, message = ERROR, f'disconnected, reconnecting: {st["last_error"]}'
    values = [(k, str(v)) for k, v in (
        ("connected", str(drv.connected).lower()), ("state", drv.state),
        ("backend", cmap.backend), ("realtime", str(drv.realtime).lower()),
        ("gil_switch_interval_ms", f"{1e3 * drv.switch_interval:.3f}"),
        ("disconnects", st["disconnects"]), ("reconnects", st["reconnects"]),
        ("connect_failures", st["connect_failures"]),
        ("errors", ", ".join(f"{k}={v}" for k, v in errors.items()) or "none"),
        ("sensor_faults", ", ".join(f"{k}={v}" for k, v in st["sensor_faults"].items())
         or "none"),
        ("safe_events", st["safe_events"]),
        ("safe_latency_max_ms", f'{1e3 * st["safe_latency_max"]:.3f}'),
        ("cut_events", st["cut_events"]),
        ("cut_latency_max_ms", f'{1e3 * st["cut_latency_max"]:.3f}'),
        ("safe_confirmed_max_ms", f'{1e3 * st["safe_confirmed_max"]:.3f}'),
        ("device_watchdog_samples", st["device_watchdog"]),
        ("last_error", st["last_error"] or "none"))]
    return Status(level, message, values)


def _sampling(drv, st, outbox, held_up) -> Status:
    target = 1.0 / drv.stats.period
    rate, lat = st["rate"], st["latency"]
    if drv.state not in ("active", "reconnecting"):
        return Status(OK, "inactive: not sampling", [])
    # A late tick is a sample published more than one period after it was due; lateness is
    # the delay from the sample instant to publication. The device paces: speed 1.
    out = sampling_status(
        target_hz=target, achieved_hz=rate, speed=1.0,
        real_time=True, samples=st["samples"], late=st["late"], lateness_p99=lat["p99"],
        lateness_max=lat["max"], outbox=outbox, held_up=held_up, extra=(
            ("dropped_samples", st["dropped"]), ("sequence_gaps", st["gaps"]),
            ("late_samples", st["late"]), ("repeated_device_samples", st["repeated"]),
            ("skipped_stale_samples", st["skipped"]),
            # Times the readings got older than stale_after (drive held off), and the oldest.
            ("behind_device_events", drv.behind_events),
            ("behind_device_worst_ms", f"{1e3 * drv.behind_worst:.3f}"),
            ("latency_p50_ms", f'{1e3 * lat["p50"]:.3f}'),
            ("latency_p99_ms", f'{1e3 * lat["p99"]:.3f}'),
            ("latency_max_ms", f'{1e3 * lat["max"]:.3f}')))
    if out.level == WARN and not held_up and rate >= 0.95 * target:
        out.level, out.message = OK, f"publishing {rate:.1f} Hz"   # a device's rate: 5 % slack
    return out


def _drive(drv, st, message) -> Status:
    last = drv.last_sample
    bits = last.safety if last is not None else int(SafetyBits.STALE_COMMAND)
    extra = (("over_temperature", str(bool(bits & SafetyBits.OVER_TEMPERATURE)).lower()),
             ("over_temperature_events", st["over_temperature_events"]),
             ("over_temperature_samples", st["over_temperature_samples"]),
             ("cut_samples", st["cut_samples"]), ("device_trip", drv.trip_status()),
             *drv.latency.key_values())
    out = drive_status(last, (), drv.commands_received, drv.commands_refused,
                       drv.safety.limits if drv.safety else SafetyLimits(), extra)
    if drv.state not in ("active", "reconnecting"):
        out.level, out.message = OK, "inactive: outputs safe"
    elif not drv.connected:
        out.level, out.message = ERROR, "currents cut: device lost"
    elif bits:
        out.message = "currents cut: " + describe(bits) + (
            " (the host is behind the device: stale readings)" if drv.behind else "")
    if message:
        out.message = message
    return out


__all__ = ["statuses", "unconfigured"]
