"""The device's own over-temperature trip judges every sample as the host's safety does.

The host hands the device raw codes (sma_core.daq.trip); the device compares
raw codes only. Property: for any monotonic calibration, limit and hysteresis,
and any sequence of readings of the two wires, the device's latch
(:class:`TripLatch`) is set on exactly the samples where the host's
:class:`DriveSafety` sets OVER_TEMPERATURE.
"""

import math

import pytest
from hypothesis import assume, event, given, settings
from hypothesis import strategies as st

from sma_core.daq.channels import InputChannel, Linear, Table
from sma_core.daq.trip import DISARM, TripLatch, temperature_trips, trip_codes
from sma_core.rig import Rig
from sma_core.safety import SAFETY_BOUNDS, DriveSafety, SafetyBits, SafetyLimits

gains = st.floats(1e-3, 1.0).flatmap(lambda g: st.sampled_from([g, -g]))


@st.composite
def calibrations(draw):
    """A linear calibration (either sign), or a falling NTC-like table."""
    if draw(st.booleans()):
        return Linear(draw(gains), draw(st.floats(-200.0, 200.0)))
    n = draw(st.integers(3, 6))
    raw = sorted(draw(st.lists(st.integers(0, 65535), min_size=n, max_size=n, unique=True)))
    steps = draw(st.lists(st.floats(5.0, 60.0), min_size=n - 1, max_size=n - 1))
    si = [200.0]
    for s in steps:
        si.append(si[-1] - s)
    return Table(tuple(float(r) for r in raw), tuple(si))


def inputs(cal):
    return {n: InputChannel(n, f"f_{n}", cal) for n in ("temperature_a", "temperature_b")}


@settings(max_examples=300, deadline=None)
@given(cal=calibrations(), data=st.data())
def test_the_device_latch_matches_the_hosts_over_temperature_bit(cal, data):
    chans = inputs(cal)
    ch = chans["temperature_a"]
    lo_si, hi_si = (-150.0, 150.0) if isinstance(cal, Linear) else (min(cal.si), max(cal.si))
    span = hi_si - lo_si
    bound = SAFETY_BOUNDS["temperature_limit"]          # the library refuses limits outside
    limit = data.draw(st.floats(max(lo_si + 0.3 * span, bound.lower),
                                min(hi_si - 0.1 * span, bound.upper)), label="limit")
    hysteresis = data.draw(st.floats(0.0, 0.2 * span), label="hysteresis")
    trips = temperature_trips(chans, limit, hysteresis)
    latch = TripLatch()
    for name, (trip, rearm) in trips.items():
        latch.set(name, trip, rearm)
    # Codes around both thresholds, as a random walk of each wire's reading.
    centre = [ch.calibration.raw_of(limit), ch.calibration.raw_of(limit - hysteresis)]
    assume(all(math.isfinite(c) for c in centre))
    lo, hi = int(min(centre)) - 30, int(max(centre)) + 30
    if isinstance(cal, Table):
        lo, hi = max(lo, int(cal.raw[0])), min(hi, int(cal.raw[-1]))
    walk = st.lists(st.tuples(st.integers(lo, hi), st.integers(lo, hi)), min_size=1, max_size=60)
    safety = DriveSafety(Rig(), SafetyLimits(1.0, limit, hysteresis))
    seen = set()
    for k, (ca, cb) in enumerate(data.draw(walk, label="codes")):
        t = k * 0.002
        safety.command(0.0, t)
        d = safety.update(t, ch.to_si(ca), ch.to_si(cb))
        host = bool(d.bits & SafetyBits.OVER_TEMPERATURE)
        device = latch.judge({"temperature_a": ca, "temperature_b": cb})
        assert device == host, (k, ca, cb, ch.to_si(ca), ch.to_si(cb), trips)
        seen.add(device)
    event(f"latched states seen: {sorted(seen)}")


@settings(max_examples=200, deadline=None)
@given(cal=calibrations(), frac=st.floats(0.3, 0.9), hysteresis=st.floats(0.0, 20.0))
def test_trip_codes_are_the_nearest_codes_past_each_threshold(cal, frac, hysteresis):
    ch = InputChannel("temperature_a", "f", cal)
    lo_si, hi_si = (-150.0, 150.0) if isinstance(cal, Linear) else (min(cal.si), max(cal.si))
    limit = lo_si + frac * (hi_si - lo_si)
    assume(not (isinstance(cal, Table) and limit - hysteresis <= min(cal.si) + 1.0))
    trip, rearm = trip_codes(ch, limit, hysteresis)
    hot = 1 if ch.to_si(trip + 1) > ch.to_si(trip) else -1
    assert ch.to_si(trip) > limit and not ch.to_si(trip - hot) > limit
    assert ch.to_si(rearm) < limit - hysteresis and not ch.to_si(rearm + hot) < limit - hysteresis
    assert trip != rearm


def test_a_limit_outside_the_calibration_is_refused_naming_the_input():
    ch = InputChannel("temperature_a", "ntc_a", Table((0.0, 1000.0, 2000.0), (150.0, 60.0, 0.0)))
    with pytest.raises(ValueError, match=r"temperature_a: 200 degC is outside the calibration"):
        trip_codes(ch, 200.0, 2.0)


def test_the_latch_holds_through_the_hysteresis_band_and_disarms_on_equal_codes():
    latch = TripLatch()
    latch.set("temperature_a", 951, 929)      # rising codes (thermocouple, 0.1 degC/code)
    latch.set("temperature_b", 100, 300)      # falling codes (NTC divider)
    judge = lambda a, b: latch.judge({"temperature_a": a, "temperature_b": b})  # noqa: E731
    assert not judge(950, 301)
    assert judge(951, 301) and latch.events == 1
    assert judge(940, 301)                     # in the band: still latched
    assert judge(929, 299)                     # a cold, b in its band
    assert not judge(929, 300)                 # both at their rearm codes
    assert judge(0, 100) and latch.events == 2  # b past its (falling) trip
    latch.set("temperature_b", *DISARM)
    latch.set("temperature_a", *DISARM)
    assert latch.trips == {} and not latch.latched and not judge(10_000, 0)
