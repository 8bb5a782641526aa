"""The device's own over-temperature trip: raw trip codes from the host's limits, and the latch.

The host's cut (:class:`sma_core.safety.DriveSafety`) acts only when the host
runs: a host that stalls between an enabled write and its next read leaves the
device applying that drive until the device watchdog (0.1 s: 11 degC at
0.8 A on the default rig). A device that can compare its own readings cuts in
the sample period the reading passes the limit, whatever the host does.

The host computes the codes from its limits and the input's calibration so
that the device and the host judge every sample alike::

    trip  = the code nearest the limit whose reading is  >  temperature_limit
    rearm = the code nearest it whose reading is         <  temperature_limit - temperature_hysteresis

and the device, on every sample (raw codes ``c`` of the inputs that have a
trip; "past" is ``c >= trip`` when ``trip > rearm``, ``c <= trip`` when the
code falls as the wire heats, an NTC divider)::

    latched = True   if any input is past its trip code
    latched = False  if every input is at or beyond its rearm code (towards cold)
    (unchanged otherwise: the hysteresis band)

While latched, every output is in its safe state. Equal trip and rearm codes
disarm an input's trip (:data:`DISARM`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from .channels import InputChannel

#: Neighbouring codes looked at when rounding a limit to a code (a calibration
#: table is piecewise linear, so the rounded inverse is a code or two off at most).
_SEARCH = 64
#: (trip, rearm) codes that disarm a trip.
DISARM = (0, 0)


def _code_past(ch: InputChannel, value: float, above: bool) -> int:
    """The code nearest ``value`` reading strictly above (``above``) or below it, with
    its neighbour towards ``value`` not doing so."""
    r = ch.calibration.raw_of(value)
    if not math.isfinite(r):
        raise ValueError(f"{ch.name}: {value:g} degC is outside the calibration "
                         f"(raw span {ch.calibration.raw_span()})")
    c = round(r)
    lo, hi = (c, c + 1) if math.isfinite(ch.to_si(c + 1)) else (c - 1, c)
    # One code towards hotter readings.
    hot = 1 if ch.to_si(hi) > ch.to_si(lo) else -1
    step = hot if above else -hot

    def beyond(code):
        v = ch.to_si(code)
        return v > value if above else v < value

    for _ in range(_SEARCH):
        if beyond(c):
            break
        c += step
    else:
        raise ValueError(f"{ch.name}: no raw code reads {'above' if above else 'below'} {value:g} "
                         "near the calibration's inverse")
    for _ in range(_SEARCH):
        if not beyond(c - step):
            return int(c)
        c -= step
    raise ValueError(f"{ch.name}: the calibration is not monotonic near {value:g}")


def trip_codes(ch: InputChannel, limit: float, hysteresis: float) -> tuple[int, int]:
    """(trip, rearm) raw codes of one temperature input for the host's limits (degC)."""
    trip = _code_past(ch, float(limit), above=True)
    rearm = _code_past(ch, float(limit) - float(hysteresis), above=False)
    return trip, rearm


def temperature_trips(inputs: Mapping[str, InputChannel], limit: float,
                      hysteresis: float) -> dict[str, tuple[int, int]]:
    """Trip codes of both wire temperature inputs: {"temperature_a": (trip, rearm), ...}."""
    return {name: trip_codes(inputs[name], limit, hysteresis)
            for name in ("temperature_a", "temperature_b") if name in inputs}


class TripLatch:
    """The device side: judge raw codes against (trip, rearm) pairs, latch with hysteresis."""

    def __init__(self):
        self.trips: dict[str, tuple[int, int]] = {}
        self.latched = False
        self.events = 0

    def set(self, name: str, trip: int, rearm: int) -> None:
        """Arm ``name``'s trip; equal codes disarm it."""
        if int(trip) == int(rearm):
            self.trips.pop(name, None)
            if not self.trips:
                self.latched = False
        else:
            self.trips[name] = (int(trip), int(rearm))

    def clear(self) -> None:
        self.trips.clear()
        self.latched = False

    def judge(self, codes: Mapping[str, int]) -> bool:
        """Update the latch from one sample's raw codes; True while the outputs must be safe."""
        if not self.trips:
            return False
        past = cold = 0
        for name, (trip, rearm) in self.trips.items():
            c = codes[name]
            if (c >= trip) if trip > rearm else (c <= trip):
                past += 1
            if (c <= rearm) if trip > rearm else (c >= rearm):
                cold += 1
        if past:
            if not self.latched:
                self.events += 1
            self.latched = True
        elif cold == len(self.trips):
            self.latched = False
        return self.latched


__all__ = ["DISARM", "TripLatch", "temperature_trips", "trip_codes"]
