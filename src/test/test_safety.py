"""The driver's safety logic (sma_core.safety)."""

import math
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sma_core.rig import Rig
from sma_core.safety import DriveSafety, SafetyBits, SafetyLimits, describe

RIG = Rig()


def _enabled(s, now=0.0, u=1.0, T=40.0):
    s.command(u, now)
    return s.update(now, T, T)


def test_bits_are_the_message_constants():
    # sma_msgs/msg/Sample.msg: SAFETY_STALE_COMMAND=1, OVER_TEMPERATURE=2, INVALID_COMMAND=4,
    # DEVICE_FAULT=8; parsed from the file so a change there fails here.
    from pathlib import Path
    text = (Path(__file__).resolve().parents[2] / "sma_msgs" / "msg" / "Sample.msg").read_text()
    consts = {m[1]: int(m[2]) for m in re.finditer(r"^uint8 SAFETY_(\w+)\s*=\s*(\d+)", text, re.M)}
    assert consts == {name: int(b) for name, b in SafetyBits.__members__.items()}


def test_no_command_yet_is_stale_with_both_currents_zero():
    d = DriveSafety(RIG).update(0.0, 30.0, 30.0)
    assert d.bits == SafetyBits.STALE_COMMAND
    assert d.currents == (0.0, 0.0) and math.isnan(d.u) and not d.enabled


def test_command_applies_the_clipped_drive_law():
    s = DriveSafety(RIG)
    d = _enabled(s, u=2.0)
    assert d.enabled and d.u == 2.0
    assert d.currents == pytest.approx((0.6, 0.2))
    d = _enabled(s, u=9.0)
    assert d.u == 4.0 and d.u_requested == 9.0
    assert d.currents == pytest.approx((0.8, 0.0))


def test_watchdog_cuts_exactly_at_the_timeout_and_a_command_restores():
    s = DriveSafety(RIG, SafetyLimits(command_timeout=0.1))
    _enabled(s, now=1.0)
    assert s.update(1.098, 40, 40).enabled
    d = s.update(1.1, 40, 40)
    assert d.bits == SafetyBits.STALE_COMMAND and d.currents == (0.0, 0.0)
    assert "0.100 s" in d.reasons[0]
    s.command(0.5, 1.2)
    assert s.update(1.2, 40, 40).enabled


def test_nan_and_inf_are_refused_reported_and_do_not_feed_the_watchdog():
    s = DriveSafety(RIG, SafetyLimits(command_timeout=0.1))
    _enabled(s, now=0.0)
    for bad in (math.nan, math.inf, -math.inf):
        assert s.command(bad, 0.05) is False
        d = s.update(0.05, 40, 40)
        assert d.bits == SafetyBits.INVALID_COMMAND
        assert d.currents == (0.0, 0.0) and "refused" in d.reasons[0]
    # the last valid command was at 0: the watchdog fires at 0.1 whatever NaNs came since
    assert s.update(0.1, 40, 40).bits == SafetyBits.INVALID_COMMAND | SafetyBits.STALE_COMMAND
    assert s.command(0.0, 0.11) is True
    assert s.update(0.11, 40, 40).enabled


def test_over_temperature_latches_until_below_the_hysteresis():
    s = DriveSafety(RIG, SafetyLimits(temperature_limit=100.0, temperature_hysteresis=10.0))
    s.command(1.0, 0.0)
    assert s.update(0.0, 100.0, 50.0).enabled          # at the limit: still on
    d = s.update(0.0, 50.0, 100.01)                     # wire b over it
    assert d.bits == SafetyBits.OVER_TEMPERATURE and d.currents == (0.0, 0.0)
    assert "100.0 degC" in d.reasons[0]
    assert s.update(0.0, 95.0, 90.5).bits == SafetyBits.OVER_TEMPERATURE
    assert s.update(0.0, 89.9, 89.9).enabled


def test_non_finite_temperature_is_a_device_fault():
    s = DriveSafety(RIG)
    s.command(1.0, 0.0)
    d = s.update(0.0, math.nan, 30.0)
    assert d.bits == SafetyBits.DEVICE_FAULT and d.currents == (0.0, 0.0)
    assert "not finite" in d.reasons[0]


def test_over_temperature_is_judged_during_a_device_fault():
    # docs/faults.md, section 1: a hot wire is reported and latched while DEVICE_FAULT holds
    # the drive off, so the fault's end does not re-enable a wire still above limit - hysteresis.
    s = DriveSafety(RIG, SafetyLimits(temperature_limit=100.0, temperature_hysteresis=10.0))
    s.command(1.0, 0.0)
    d = s.update(0.0, 101.0, 50.0, device_fault=True)  # over the limit during the fault
    assert d.bits == SafetyBits.DEVICE_FAULT | SafetyBits.OVER_TEMPERATURE
    assert d.currents == (0.0, 0.0) and len(d.reasons) == 2
    d = s.update(0.01, 95.0, 50.0)                    # fault over, wire in the hysteresis band
    assert d.bits == SafetyBits.OVER_TEMPERATURE and d.currents == (0.0, 0.0)
    s.command(1.0, 0.02)
    d = s.update(0.02, 89.0, 50.0, device_fault=True)  # cooled below 90 degC during a fault
    assert d.bits == SafetyBits.DEVICE_FAULT
    assert s.update(0.03, 89.0, 50.0).enabled


def test_cut_sets_device_fault():
    s = DriveSafety(RIG)
    _enabled(s)
    d = s.cut("shutdown")
    assert d.bits & SafetyBits.DEVICE_FAULT and d.currents == (0.0, 0.0)


def test_bad_limits_are_refused_with_their_name():
    with pytest.raises(ValueError, match="command_timeout"):
        SafetyLimits(command_timeout=0.0)
    with pytest.raises(ValueError, match="temperature_limit"):
        SafetyLimits(temperature_limit=math.nan)
    with pytest.raises(ValueError, match="temperature_hysteresis"):
        SafetyLimits(temperature_hysteresis=-1.0)


def test_limits_outside_the_physically_meaningful_range_are_refused_by_the_library():
    """Issue 14.5: only the nodes' parameter ranges bounded these; now the library does,
    whoever calls it."""
    with pytest.raises(ValueError, match=r"command_timeout = 1e\+308 s is outside \[0.001, 10\] s"):
        SafetyLimits(command_timeout=1e308, temperature_limit=1e308)
    with pytest.raises(ValueError, match=r"temperature_limit = 900.0 degC is outside \[0, 200\]"):
        SafetyLimits(temperature_limit=900.0)
    with pytest.raises(ValueError, match="temperature_hysteresis"):
        SafetyLimits(temperature_hysteresis=1e6)
    for bad in (True, "0.1", None):
        with pytest.raises(ValueError, match="command_timeout must be a number"):
            SafetyLimits(command_timeout=bad)
    import dataclasses
    with pytest.raises(ValueError, match="command_timeout"):
        dataclasses.replace(SafetyLimits(), command_timeout=1e6)
    forced = SafetyLimits()
    object.__setattr__(forced, "temperature_limit", 1e308)   # past __post_init__
    with pytest.raises(ValueError, match="temperature_limit"):
        DriveSafety(RIG, forced)
    with pytest.raises(ValueError, match="temperature_limit"):
        DriveSafety(RIG).set_limits(forced)
    with pytest.raises(TypeError):
        DriveSafety(RIG).set_limits({"command_timeout": 0.1})


def test_the_daq_driver_and_the_experiment_design_refuse_unsafe_values_too():
    """Issue 14.5, the rest: the DAQ driver's stale-reading cut and recovery count, and the
    design's wire limit, were bounded only by the node's parameter ranges (or not at all)."""
    from sma_core.cli import identify as identify_cli
    from sma_core.daq.driver import DaqDriver
    for kw, what in (({"stale_after": 1e308}, r"stale_after = 1e\+308 s is outside \[0.001, 1\]"),
                     ({"stale_after": 0.0}, "stale_after"),
                     ({"recovery_samples": 0}, r"recovery_samples = 0.0 samples is outside"),
                     ({"recovery_samples": 2.5}, "recovery_samples must be a whole number"),
                     ({"recovery_samples": "50"}, "recovery_samples must be a number")):
        with pytest.raises(ValueError, match=what):
            DaqDriver(None, lambda s: None, **kw)
    with pytest.raises(SystemExit) as e:
        identify_cli.main(["design", "x.csv", "--between", "a,b", "--duration", "10",
                           "--temperature-limit", "900", "--out", "unused"])
    assert e.value.code == 2


def test_every_safety_default_is_inside_its_bound():
    import inspect

    from sma_core import safety
    from sma_core.daq.driver import DaqDriver
    driver = inspect.signature(DaqDriver).parameters
    defaults = {"command_timeout": safety.DEFAULT_COMMAND_TIMEOUT,
                "temperature_limit": safety.DEFAULT_TEMPERATURE_LIMIT,
                "temperature_hysteresis": safety.DEFAULT_TEMPERATURE_HYSTERESIS,
                "stale_after": driver["stale_after"].default,
                "recovery_samples": driver["recovery_samples"].default}
    assert set(defaults) == set(safety.SAFETY_BOUNDS)
    for name, value in defaults.items():
        assert safety.SAFETY_BOUNDS[name].contains(value), name
    # the bounds' edges: in or out as stated
    b = safety.SAFETY_BOUNDS
    assert not b["command_timeout"].contains(0.0) and b["command_timeout"].contains(10.0)
    assert b["command_timeout"].contains(1e-3) and not b["command_timeout"].contains(9.9e-4)
    assert not b["command_timeout"].contains(10.0 + 1e-9)
    assert b["temperature_limit"].contains(200.0) and not b["temperature_limit"].contains(200.1)


def test_describe():
    assert describe(0) == "OK"
    assert describe(3) == "STALE_COMMAND|OVER_TEMPERATURE"


events = st.lists(st.tuples(
    st.floats(min_value=0.0, max_value=0.05),                      # time step
    st.one_of(st.none(), st.floats(allow_nan=True, allow_infinity=True, width=64)),  # command
    st.floats(min_value=0.0, max_value=200.0),                     # T_a
    st.floats(min_value=0.0, max_value=200.0)), max_size=60)


@settings(max_examples=300, deadline=None)
@given(events=events)
def test_property_currents_are_zero_iff_a_bit_is_set_and_never_outside_the_drive_range(events):
    limits = SafetyLimits(command_timeout=0.08, temperature_limit=120.0,
                          temperature_hysteresis=5.0)
    s = DriveSafety(RIG, limits)
    now = 0.0
    last_valid = None
    hot = False
    invalid = False
    for dt, u, Ta, Tb in events:
        now += dt
        if u is not None:
            s.command(u, now)
            invalid = not math.isfinite(u)
            if not invalid:
                last_valid = now
        d = s.update(now, Ta, Tb)
        hottest = max(Ta, Tb)
        hot = hottest > 120.0 or (hot and hottest >= 115.0)
        stale = last_valid is None or now - last_valid >= 0.08 - 1e-9
        assert bool(d.bits & SafetyBits.OVER_TEMPERATURE) == hot
        assert bool(d.bits & SafetyBits.STALE_COMMAND) == stale
        assert bool(d.bits & SafetyBits.INVALID_COMMAND) == invalid
        if d.bits:
            assert d.currents == (0.0, 0.0) and math.isnan(d.u)
        else:
            assert -RIG.u_max <= d.u <= RIG.u_max
            i_a, i_b = d.currents
            assert 0.0 <= i_a <= 0.8 + 1e-12 and 0.0 <= i_b <= 0.8 + 1e-12
            assert i_a + i_b == pytest.approx(2 * RIG.i_bias)
