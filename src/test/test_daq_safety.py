"""The DAQ driver keeps the wires safe by itself, whatever the controller sends (issue 6, item 1).

Against the HIL bench process (real protocols): a controller that sends NaN,
+-inf, out-of-range commands or bursts at 10 kHz, or that goes silent, cannot
drive a current outside [0, 0.8] A, and NaN/inf and silence cut both currents
at the device. The current the device applies is read from the bench itself.
"""

import dataclasses
import math
import re
import threading
import time

import pytest

from sma_core.daq.channels import default_map_path, load_channel_map
from sma_core.daq.driver import DaqDriver
from sma_core.daq.hil_bench import BenchProcess
from sma_core.daq.trip import DISARM
from sma_core.safety import SafetyBits, SafetyLimits

RATE = 500.0
I_MAX = 0.8  # A: i_bias + i_gain * u_max on the default rig, and the channel maps' output limit


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    with BenchProcess(modbus_map="bench_modbus", serial_map="bench_serial",
                      serial_path=tmp_path_factory.mktemp("hil") / "tty") as b:
        yield b


def bench_map(bench, kind, **device):
    """The shipped bench channel map of ``kind``, pointed at this bench (``device``: more keys)."""
    cm = load_channel_map(default_map_path(f"bench_{kind}"))
    port = bench.modbus_port if kind == "modbus" else bench.serial_path
    return dataclasses.replace(cm, device={**cm.device, "port": port, **device})


def driver_on(bench, kind, samples, **kw):
    drv = DaqDriver(bench_map(bench, kind), samples.append, rate=RATE, recovery_samples=10, **kw)
    drv.configure()
    drv.activate()
    return drv


def wait(pred, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return
        time.sleep(0.005)
    raise AssertionError(f"{what} not within {timeout} s")


def currents(bench, kind):
    st = bench.state(kind)
    return st["i_a"], st["i_b"]


def feed(drv, values, period, stop, sent=None):
    k = 0
    while not stop.is_set():
        drv.command(values[k % len(values)])
        if sent is not None:
            sent[0] = time.monotonic()
        k += 1
        if period:
            time.sleep(period)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["serial", "modbus"])
def test_garbage_commands_cannot_push_a_current_out_of_range(bench, kind):
    samples = []
    drv = driver_on(bench, kind, samples)
    stop = threading.Event()
    try:
        drv.command(1.0)
        t = threading.Thread(target=feed, args=(drv, [1.0], 1 / RATE, stop), daemon=True)
        t.start()
        wait(lambda: samples and samples[-1].safety == 0, 10.0, "drive enabled")
        stop.set()
        t.join()
        for bad, bit in ((math.nan, SafetyBits.INVALID_COMMAND),
                         (math.inf, SafetyBits.INVALID_COMMAND),
                         (-math.inf, SafetyBits.INVALID_COMMAND)):
            n = len(samples)
            drv.command(bad)
            wait(lambda: len(samples) > n + 2 and samples[-1].safety & bit, 2.0, f"{bad} refused")
            wait(lambda: currents(bench, kind) == (0.0, 0.0), 1.0, f"currents cut after {bad}")
            s = samples[-1]
            assert math.isnan(s.u) and (s.current_a, s.current_b) == (0.0, 0.0)
            drv.command(1.0)
            wait(lambda: samples[-1].safety == 0, 2.0, "drive back after a finite command")
        # Out of range: clipped to u_max, so both currents stay in [0, 0.8] A.
        for u, expect in ((100.0, (I_MAX, 0.0)), (-1e9, (0.0, I_MAX))):
            drv.command(u)
            wait(lambda: samples[-1].u_requested == u and samples[-1].safety == 0, 2.0, f"u={u}")
            s = samples[-1]
            assert s.u == pytest.approx(math.copysign(4.0, u))
            wait(lambda: currents(bench, kind) == pytest.approx(expect, abs=2.5e-4), 1.0,
                 f"device at {expect} A")
        # A burst at 10 kHz mixing everything: the device never leaves [0, 0.8] A, the
        # driver keeps its rate and its command queue bounded.
        stop.clear()
        mix = [4.0, math.nan, -4.0, 1e6, math.inf, -1e6, 0.5]
        t = threading.Thread(target=feed, args=(drv, mix, 1e-4, stop), daemon=True)
        n0, t0 = len(samples), time.monotonic()
        t.start()
        worst = 0.0
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            ia, ib = currents(bench, kind)
            assert 0.0 <= ia <= I_MAX + 1e-9 and 0.0 <= ib <= I_MAX + 1e-9, (ia, ib)
            worst = max(worst, ia, ib)
            assert len(drv._commands) <= 64
        stop.set()
        t.join()
        rate = (len(samples) - n0) / (time.monotonic() - t0)
        print(f"\n{kind}: {drv.commands_received} commands taken, {drv.commands_refused} refused, "
              f"{rate:.0f} samples/s during the burst, highest device current {worst:.4f} A")
        assert drv.commands_refused > 0
        assert all(0.0 <= s.current_a <= I_MAX + 1e-9 and 0.0 <= s.current_b <= I_MAX + 1e-9
                   for s in samples)
    finally:
        stop.set()
        drv.shutdown()


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["serial", "modbus"])
def test_silent_controller_is_cut_by_the_watchdog(bench, kind):
    samples = []
    timeout = 0.1
    drv = driver_on(bench, kind, samples, limits=SafetyLimits(command_timeout=timeout))
    stop = threading.Event()
    sent = [None]
    t = threading.Thread(target=feed, args=(drv, [1.5], 1 / RATE, stop, sent), daemon=True)
    try:
        t.start()
        wait(lambda: samples and samples[-1].safety == 0 and currents(bench, kind)[0] > 0.5,
             10.0, "drive enabled")
        stop.set()  # the controller dies (SIGKILL looks the same from here: no more commands)
        t.join()
        t_sent = sent[0]
        wait(lambda: samples[-1].safety & SafetyBits.STALE_COMMAND, 2.0, "watchdog")
        k = next(i for i, s in enumerate(samples) if drv.monotonic(s) > t_sent and
                 s.safety & SafetyBits.STALE_COMMAND)
        before = samples[k - 1]
        # The last command was taken at a tick no later than the first sampled after it was
        # sent (contract: a command arriving in (t_k-1, t_k] counts at t_k) ...
        t_taken = next(drv.monotonic(s) for s in samples if drv.monotonic(s) >= t_sent)
        # ... and no tick has the drive on command_timeout or more after that.
        # (It may cut earlier than command_timeout after the send, in host time: a backlog of
        # frames sampled before the send takes it at an earlier-sampled tick.)
        assert before.safety == 0 and drv.monotonic(before) < t_taken + timeout
        wait(lambda: currents(bench, kind) == (0.0, 0.0), 1.0, "device currents off")
        # The controller comes back: the drive resumes at once, no fault latched.
        drv.command(1.5)
        wait(lambda: samples[-1].safety == 0, 2.0, "drive back")
    finally:
        stop.set()
        drv.shutdown()


class AgedDaq:
    """A device-clocked :class:`sma_core.daq.device.Daq` stand-in (no bench, no ROS).

    ``frames``: one (age s, backlog) per read: the reading is ``age`` s old when the
    driver gets it, and ``backlog`` says whether a newer frame waits behind it. Every
    output call is logged with the index of the frame last read.
    """

    def __init__(self, frames):
        self.frames = list(frames)
        self.backend = self
        self.k = -1
        self.events = []
        self.done = threading.Event()
        self.stop = None  # the driver's stop event, once it exists
        self.repeated = self.device_watchdog = 0
        self.last_safe_latency, self.last_safe_confirmed = None, math.nan
        self.last_safe_cut = False

    def open(self, rate):
        from sma_core.daq.backend import DeviceInfo
        return DeviceInfo("aged frames", 1.0 / rate, True, True)

    # A device without a trip of its own.
    trips_armed = frozenset()

    def set_temperature_trip(self, limit, hysteresis):
        return {}

    def set_trips(self, trips):
        pass

    def read(self):
        from sma_core.daq.backend import DeviceTimeout
        from sma_core.daq.device import Measurement
        if self.k + 1 >= len(self.frames):
            self.done.set()
            while not self.stop.is_set():
                time.sleep(0.001)
            raise DeviceTimeout("end of the script")
        self.k += 1
        age = self.frames[self.k][0]
        now = time.monotonic()
        return Measurement(self.k, 0, now - age, now, now - age, 0.0, 0.0, 40.0, 40.0,
                           math.nan, math.nan, 0, {})

    def backlog(self):
        return self.frames[self.k][1]

    def apply(self, u, currents):
        self.events.append((self.k, "apply"))
        return currents, u

    def hold_safe(self):
        self.events.append((self.k, "hold_safe"))

    def safe(self, confirm=True):
        self.events.append((self.k, "safe"))
        return True

    def safe_after(self, detected, confirm):
        return self.safe(confirm)

    def close(self):
        pass


def test_stale_readings_hold_the_outputs_safe_and_fresh_ones_resume():
    # docs/faults.md, section 1 (the host behind its device): a reading older than
    # stale_after cuts at once and holds DEVICE_FAULT; the drive comes back only on a fresh
    # reading with no older frame queued (drained to the newest).
    fresh, stale, very_stale = 0.0, 0.1, 0.5                  # s, reading ages
    frames = ([(fresh, False)] * 5                            # 0-4: enabled (after 1 held)
              + [(stale, True)] * 3                           # 5-7: behind: cut, held
              + [(very_stale, True)]                          # 8: skipped (max_latency)
              + [(fresh, True)]                               # 9: fresh, yet a frame waits
              + [(fresh, False)] * 5)                         # 10-14: caught up: enabled
    daq = AgedDaq(frames)
    samples, logs = [], []
    cm = load_channel_map(default_map_path("bench_serial"))
    drv = DaqDriver(cm, samples.append, rate=RATE, recovery_samples=1, daq=daq,
                    stale_after=0.05, max_latency=0.2,  # s: 50 ms of margin on a loaded host
                    poll_commands=lambda: [1.0], log=lambda level, msg: logs.append((level, msg)))
    daq.stop = drv._stop
    drv.configure()
    drv.activate()
    try:
        assert daq.done.wait(10.0), "the driver did not read every frame"
    finally:
        drv.shutdown()
    by_frame = {s.sequence: s for s in samples}
    assert 8 not in by_frame                                  # skipped, counted as a gap
    assert by_frame[9].sequence == 9 and drv.stats.skipped == 1
    cut = {k for k, s in by_frame.items() if s.safety & SafetyBits.DEVICE_FAULT}
    assert cut == {0, 5, 6, 7, 9}, cut
    for k, s in by_frame.items():
        assert (s.safety == 0) == (k not in cut)
        if k in cut:
            assert (s.current_a, s.current_b) == (0.0, 0.0) and math.isnan(s.u)
    # The cut reached the device when the first stale reading came, before anything else,
    # and no enabled drive was written from then until the reading after the drained queue.
    first = [e for e in daq.events if e[0] == 5]
    assert first[0] == (5, "safe")
    assert not [e for e in daq.events if 5 <= e[0] <= 9 and e[1] == "apply"]
    assert [e for e in daq.events if e[0] == 10] == [(10, "apply")]
    assert drv.behind_events == 1 and drv.behind_worst >= very_stale
    # (This stand-in has no device trip: that warning is not the one judged here.)
    warned = [m for level, m in logs if level == "warn" and not m.startswith("device trip none")]
    assert len(warned) == 1 and "the host is behind the device" in warned[0]
    assert re.match(r"readings 1\d\d ms old", warned[0]), warned[0]


#: Adiabatic heating of a wire at the full 0.8 A on the default rig, degC/s
#: (i^2 R / (m' c_p); test/test_faults_safety.py derives the same figure).
HEAT_RATE = 113.2
#: A reading's noise allowance (5 sigma of 0.1 degC) plus half its 0.1 degC code, degC.
READING = 0.5 + 0.05


def stall_at_full_drive(bench, kind, limit, seconds=0.8, trip=True):
    """Open a bare session (trip for ``limit``), write full drive on wire a, then stall:
    neither read nor write for ``seconds`` (the device watchdog set to 0.5 s: through the
    transformation the wire heats only a few degC in the default 0.1 s). Returns the
    trips the device confirmed and asked, the bench's state after the stall, its hottest
    true wire temperature and samples read after it. ``trip=False``: a device without
    one (serial: an older firmware, the bench's ``no_trip``; Modbus: its trip disarmed)."""
    from sma_core.daq.device import Daq
    daq = Daq(bench_map(bench, kind, watchdog=0.5))
    if trip or kind == "serial":
        trips = daq.set_temperature_trip(limit, 2.0)
    else:
        trips = {n: DISARM for n in ("temperature_a", "temperature_b")}
        daq.backend.set_trips(trips)
    try:
        daq.open(RATE)
        for _ in range(10):
            daq.read()
        codes, applied, _ = daq.output_codes(4.0, (I_MAX, 0.0))
        assert applied[0] == pytest.approx(I_MAX, abs=1e-3)
        bench.request(cmd="reset_peak")
        daq.backend.write(codes)
        time.sleep(seconds)
        st = bench.state(kind)
        after = [daq.backend.read() for _ in range(20)]
        return daq.backend.trips_armed, trips, st, max(st["peak"].values()), after
    finally:
        daq.safe()
        daq.close()


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["serial", "modbus"])
def test_a_stalled_host_is_cut_by_the_devices_own_trip(bench, kind):
    """The host stalls right after an enabled write: only the device can cut then.

    With the trip the device cuts on the sample whose reading passes the limit,
    so the true wire ends at most one sample period of full heating plus a
    reading's error above it. Without it (an older firmware, the same stall),
    the device watchdog alone lets the wire run far past the limit: the trip is
    what bounds it.
    """
    t0 = max(bench.state(kind)["T_a"], bench.state(kind)["T_b"])
    limit = t0 + 3.0
    events0 = bench.state(kind)["trip_events"]
    armed, trips, st, peak, after = stall_at_full_drive(bench, kind, limit)
    assert armed == set(trips) == {"temperature_a", "temperature_b"}
    assert st["trip_events"] > events0 and (st["i_a"], st["i_b"]) == (0.0, 0.0)
    bound = HEAT_RATE / RATE + READING
    print(f"\n{kind}: wire from {t0:.2f} degC, limit {limit:.2f}, hottest true wire "
          f"{peak:.2f} degC ({peak - limit:+.2f}, bound {bound:.2f}); trip codes {trips}")
    assert peak - limit <= bound
    if kind == "serial":
        # The device reports the trip on exactly the frames the host judges over the limit.
        from sma_core.daq import serial_protocol as sp
        cal = load_channel_map(default_map_path("bench_serial")).inputs["temperature_a"]
        for s in after:
            if cal.to_si(s.values["temperature_a"]) > limit:
                assert s.status & sp.STATUS_TRIP, (s.sequence, s.values, s.status)
            if s.status & sp.STATUS_TRIP:
                assert (s.outputs["current_a"], s.outputs["current_b"]) == (0, 0), s.outputs
    # Cool down, then the same stall on a device without the trip.
    wait(lambda: max(bench.state(kind)["T_a"], bench.state(kind)["T_b"]) < t0 + 0.5, 60.0,
         "the wire back near its start")
    if kind == "serial":
        bench.fault(kind, "no_trip", on=True)
    try:
        armed, _, st, peak_off, _ = stall_at_full_drive(bench, kind, limit, trip=False)
    finally:
        if kind == "serial":
            bench.fault(kind, "no_trip", on=False)
    print(f"{kind}: without the device trip, hottest true wire {peak_off:.2f} degC "
          f"({peak_off - limit:+.2f}); the device watchdog cut it")
    assert st["watchdog_trips"] > 0 and st["trip"] == {}
    if kind == "serial":
        assert armed == frozenset()
    assert peak_off - limit > 3 * bound
    wait(lambda: max(bench.state(kind)["T_a"], bench.state(kind)["T_b"]) < t0 + 0.5, 60.0,
         "the wire back near its start")


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["serial", "modbus"])
def test_the_driver_arms_the_device_trip_and_rearms_it_when_the_limits_change(bench, kind):
    samples, logs = [], []
    drv = driver_on(bench, kind, samples, log=lambda level, m: logs.append((level, m)),
                    limits=SafetyLimits(temperature_limit=60.0, temperature_hysteresis=2.0))
    try:
        wait(lambda: len(samples) > 20, 10.0, "samples")
        assert drv.trip_status().startswith("armed: temperature_a past code")
        assert bench.state(kind)["trip"] == {n: list(c) for n, c in drv.trips.items()}
        assert ("info", f"device trip {drv.trip_status()}") in logs
        old = dict(drv.trips)
        drv.set_limits(SafetyLimits(temperature_limit=50.0, temperature_hysteresis=5.0))
        assert drv.trips != old
        wait(lambda: bench.state(kind)["trip"] == {n: list(c) for n, c in drv.trips.items()},
             2.0, "the device re-armed at the new codes")
        wait(lambda: drv.trip_status().startswith("armed"), 2.0, "the device confirmed them")
        lim = load_channel_map(default_map_path(f"bench_{kind}")).inputs["temperature_a"]
        trip, rearm = drv.trips["temperature_a"]
        assert lim.to_si(trip) > 50.0 >= lim.to_si(trip - 1)
        assert lim.to_si(rearm) < 45.0 <= lim.to_si(rearm + 1)
    finally:
        drv.shutdown()


@pytest.mark.slow
def test_a_firmware_without_the_trip_is_used_and_reported(bench):
    samples, logs = [], []
    bench.fault("serial", "no_trip", on=True)
    try:
        drv = driver_on(bench, "serial", samples, log=lambda level, m: logs.append((level, m)))
        try:
            wait(lambda: len(samples) > 20, 10.0, "samples from a device without the trip")
            assert drv.trip_status() == "none: the device has no over-temperature trip of its own"
            warned = [m for level, m in logs if level == "warn" and m.startswith("device trip none")]
            assert len(warned) == 1 and "device watchdog (0.1 s)" in warned[0]
            assert bench.state("serial")["trip"] == {}
        finally:
            drv.shutdown()
    finally:
        bench.fault("serial", "no_trip", on=False)
