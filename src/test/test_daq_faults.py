"""The driver loop under device faults, against the real protocols (sma_core.daq.driver).

Each scenario: the drive is running (commands at the sample rate, currents on
in the bench), a fault is injected in the bench, and the test checks that

1. the driver detected it and counted it under the right kind;
2. the outputs were driven safe at detection, within one sample period
   (``safe_latency_max``: from the error caught to the safe state written);
3. the device ended with both currents off: by the host's safe command when
   the link was up, by the device's own watchdog when it was not;
4. after the fault is removed the driver recovered by itself (reconnecting
   with back-off where needed) and the drive is enabled again; the sampling
   thread never died.

The bench (pymodbus server, pty device, model) runs in its own process
(``sma-hil-bench``), as a device runs on its own hardware.
"""

import collections
import dataclasses
import gc
import sys
import threading
import time
import tracemalloc

import pytest

from sma_core.daq.channels import default_map_path, load_channel_map
from sma_core.daq.device import Backoff
from sma_core.daq.driver import DaqDriver
from sma_core.daq.hil_bench import BenchProcess
from sma_core.safety import SafetyBits

RATE = 500.0
PERIOD = 1.0 / RATE


class Device:
    """One device of the bench process: fault injection and its state."""

    def __init__(self, bench, kind):
        self.bench, self.kind = bench, kind

    def state(self):
        return self.bench.state(self.kind)

    def currents(self):
        st = self.state()
        return st["i_a"], st["i_b"]

    def __getattr__(self, fault):
        return lambda *args, **kw: self.bench.fault(self.kind, fault, **_kwargs(fault, args, kw))


def _kwargs(fault, args, kw):
    names = {"garbage": ("n",), "bad_checksum": ("n",), "exceptions": ("n",),
             "delay": ("seconds", "n"), "silence": ("seconds",), "stuck": ("signal", "on"),
             "freeze": ("on",)}.get(fault, ())
    return {**dict(zip(names, args)), **kw}


class Running:
    """A DaqDriver on one bench device with a command feeder thread."""

    def __init__(self, bench, kind, keep=2000, **kw):
        cm = load_channel_map(default_map_path(f"bench_{kind}"))
        port = bench.modbus_port if kind == "modbus" else bench.serial_path
        cm = dataclasses.replace(cm, device={**cm.device, "port": port})
        self.device = Device(bench, kind)
        self.samples = collections.deque(maxlen=keep)
        self.lock = threading.Lock()
        # The sampling thread at a real-time priority, as docs/daq.md runs a bench driver
        # on a shared machine: at normal priority, under the other engineers' load (load
        # average 7-14 on 2 cores), a time slice lost between detection and the send
        # measured 2.2-3.4 ms, more than the 2 ms period asserted below.
        kw.setdefault("realtime_priority", 20)
        # Commands taken by the sampling thread itself at each tick (as the node takes them
        # from its subscription): no second thread here to hold the GIL at the wrong time.
        self.driver = DaqDriver(cm, self._publish, rate=RATE, recovery_samples=25,
                                reconnect_after=0.3, backoff=Backoff(0.02, 0.2),
                                poll_commands=lambda: self._command, **kw)
        self._command = [1.5]

    def _publish(self, s):
        with self.lock:
            self.samples.append(s)

    def __enter__(self):
        self.driver.configure()
        self.driver.activate()
        return self

    def __exit__(self, *exc):
        self.driver.shutdown()

    def last(self):
        with self.lock:
            return self.samples[-1] if self.samples else None

    def wait(self, predicate, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.01)
        st = self.driver.stats.snapshot()
        raise AssertionError(f"{what} not within {timeout} s; driver {self.driver.state}, "
                             f"stats {st}, bench {self.device.state()}")

    def driving(self):
        s = self.last()
        return (s is not None and s.safety == 0 and self.driver.connected
                and self.device.currents() != (0.0, 0.0))


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    path = tmp_path_factory.mktemp("hil") / "ttySMA"
    with BenchProcess(modbus_map="bench_modbus", serial_map="bench_serial",
                      serial_path=path) as b:
        yield b


# backend, inject, remove, error kind expected, how the device went safe
SCENARIOS = {
    "modbus-server-stopped": ("modbus", lambda d: d.stop(), lambda d: d.start(),
                              ("unavailable", "timeout"), "watchdog"),
    "modbus-garbage": ("modbus", lambda d: d.garbage(3), None, ("timeout", "garbage"), None),
    "modbus-exceptions": ("modbus", lambda d: d.exceptions(5), None, ("exception",), "host_safe"),
    "modbus-stuck-theta": ("modbus", lambda d: d.stuck("theta"), lambda d: d.stuck("theta", False),
                           ("stuck",), "host_safe"),
    "modbus-frozen-device": ("modbus", lambda d: d.freeze(), lambda d: d.freeze(False),
                             ("frozen",), "host_safe"),
    "modbus-slow-answers": ("modbus", lambda d: d.delay(0.2, 3), None, ("timeout",), None),
    "serial-pty-closed": ("serial", lambda d: d.close_pty(), lambda d: d.open_pty(),
                          ("unavailable", "timeout"), "unplugged"),
    "serial-garbage": ("serial", lambda d: d.garbage(5), None, ("garbage", "checksum"), "host_safe"),
    "serial-checksum": ("serial", lambda d: d.bad_checksum(5), None, ("checksum",), "host_safe"),
    "serial-stuck-temperature": ("serial", lambda d: d.stuck("temperature_a"),
                                 lambda d: d.stuck("temperature_a", False), ("stuck",), "host_safe"),
    "serial-frozen-firmware": ("serial", lambda d: d.freeze(), lambda d: d.freeze(False),
                               ("sequence",), "host_safe"),
    "serial-silent": ("serial", lambda d: d.silence(0.4), None, ("timeout",), None),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_fault_drives_safe_is_reported_and_recovers(bench, name):
    kind, inject, remove, kinds, device_safe = SCENARIOS[name]
    with Running(bench, kind) as run:
        run.wait(run.driving, 10.0, "drive enabled before the fault")
        t_fault = inject(run.device)
        errors = lambda: sum(run.driver.stats.errors[k] for k in kinds)  # noqa: E731
        run.wait(lambda: errors() > 0, 5.0, f"{name} detected as {kinds}")
        st = run.driver.stats
        assert run.driver.realtime, "SCHED_FIFO refused: the latency below would measure the load"
        assert st.safe_events >= 1
        # The fault found the drive on: its first safe command cut a current.
        assert 1 <= st.cut_events <= st.safe_events
        # Outputs safe within one sample period of detection (the code path, not the link).
        assert st.safe_latency_max < PERIOD, f"safe {1e3 * st.safe_latency_max:.3f} ms after detection"
        run.wait(lambda: run.device.currents() == (0.0, 0.0), 2.0, "device currents off")
        new = [why for t, why in run.device.state()["safe_log"] if t >= t_fault]
        assert new, "the device never went from driving to off"
        if device_safe is not None:
            assert new[0] == device_safe, new
        # While the fault lasts, no sample claims an enabled drive.
        if remove is not None:
            time.sleep(0.2)
            s = run.last()
            assert not (s is not None and s.safety == 0 and run.driver.monotonic(s) > t_fault + 0.05 and
                        run.device.currents() != (0.0, 0.0))
            remove(run.device)
        run.wait(run.driving, 10.0, f"recovery after {name}")
        assert run.driver.state == "active"
        s = run.last()
        assert s.safety == 0 and s.u == pytest.approx(1.5, abs=0.01)
        if kinds[0] in ("unavailable", "timeout") and device_safe in ("watchdog", "unplugged"):
            assert st.reconnects >= 1 and st.disconnects >= 1


@pytest.mark.slow
def test_cut_samples_carry_device_fault_during_recovery(bench):
    with Running(bench, "serial") as run:
        run.wait(run.driving, 10.0, "drive enabled")
        t0 = run.driver.monotonic(run.last())
        run.device.bad_checksum(1)
        run.wait(lambda: run.driver.stats.errors["checksum"] > 0, 5.0, "checksum error seen")
        run.wait(run.driving, 5.0, "drive enabled again")
        with run.lock:
            after = [s for s in run.samples if run.driver.monotonic(s) > t0]
        faulted = [s for s in after if s.safety & SafetyBits.DEVICE_FAULT]
        # The recovery hold: 25 good samples with DEVICE_FAULT and both currents off.
        assert len(faulted) >= 25
        assert all(s.current_a == 0.0 and s.current_b == 0.0 for s in faulted)
        seqs = [s.sequence for s in after]
        assert all(b > a for a, b in zip(seqs, seqs[1:])), "published sequence must increase"
        assert run.driver.stats.dropped >= 1  # the lost frame shows as a gap


@pytest.mark.slow
def test_over_temperature_cut_by_the_driver(bench):
    with Running(bench, "serial") as run:
        run.wait(run.driving, 10.0, "drive enabled")
        # A limit just under the present wire temperature: the driver must cut at once.
        t_now = max(run.last().temperature_a, run.last().temperature_b)
        lim = run.driver.safety.limits
        run.driver.safety.set_limits(dataclasses.replace(lim, temperature_limit=t_now - 1.0,
                                                         temperature_hysteresis=5.0))
        run.wait(lambda: run.last().safety & SafetyBits.OVER_TEMPERATURE, 2.0, "over-temperature")
        run.wait(lambda: run.device.currents() == (0.0, 0.0), 1.0, "device currents off")
        assert run.driver.stats.over_temperature_events == 1
        run.driver.safety.set_limits(lim)
        run.wait(run.driving, 5.0, "drive back below the limit")


@pytest.mark.slow
def test_deactivate_makes_the_outputs_safe_first(bench):
    before = sys.getswitchinterval()
    with Running(bench, "modbus") as run:
        run.wait(run.driving, 10.0, "drive enabled")
        # While sampling, the GIL is handed over within an eighth of the sample period.
        assert sys.getswitchinterval() == pytest.approx(run.driver.info.period / 8.0)
        took = run.driver.deactivate()
        assert took
        assert sys.getswitchinterval() == pytest.approx(before) == run.driver.switch_interval
        # Synchronously: when deactivate returns, the device has both currents off.
        st = run.device.state()
        assert (st["i_a"], st["i_b"]) == (0.0, 0.0)
        assert st["safe_log"][-1][1] == "host_safe"
        n = len(run.samples)
        time.sleep(0.1)
        assert len(run.samples) == n  # no sampling while inactive
        run.driver.activate()
        run.wait(run.driving, 5.0, "drive enabled after re-activation")


@pytest.mark.slow
def test_fault_storm_memory_is_bounded(bench):
    """Garbage and checksum errors for seconds: memory held by the driver does not grow."""
    with Running(bench, "serial", keep=20) as run:
        run.wait(run.driving, 10.0, "drive enabled")
        tracemalloc.start(5)

        def storm(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                run.device.garbage(3)
                run.device.bad_checksum(2)
                time.sleep(0.02)

        storm(1.5)  # fills every window, ring and the test's own sample buffer
        gc.collect()  # exceptions and their tracebacks are cycles: count only what is held
        before = tracemalloc.take_snapshot()
        storm(4.0)
        gc.collect()
        after = tracemalloc.take_snapshot()
        tracemalloc.stop()
        run.wait(run.driving, 10.0, "recovery after the storm")
        filt = [tracemalloc.Filter(True, "*sma_core/daq/*")]
        growth = sum(s.size_diff for s in after.filter_traces(filt).compare_to(
            before.filter_traces(filt), "filename"))
        st = run.driver.stats
        assert st.errors["garbage"] + st.errors["checksum"] > 100
        assert growth < 64 * 1024, f"sma_core.daq grew by {growth} bytes in 4 s of faults"
        assert len(run.driver._commands) <= 64
        assert len(st._latency) <= 5000
