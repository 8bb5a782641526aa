"""When the loop computes (sma_core.control.trigger), and what the driver measures of it:
the sample-to-command latency of each command (sma_core.contract.Command,
sma_core.daq.stats.CommandLatency), reported by the simulated plant's loop with stamps
on the system clock of the loop's start. ROS-free; the nodes over DDS:
test/test_controller_process.py."""

import threading
import time

import numpy as np
import pytest

from sma_core.bench import SimulatedDAQ
from sma_core.contract import Command
from sma_core.control.trigger import SampleTrigger
from sma_core.daq.plant_loop import PlantLoop
from sma_core.daq.stats import CommandLatency
from sma_core.model import Model

P = 0.002                  # s, the 500 Hz period
P_NS = 2_000_000


def stream(trigger, stamps_ns, arrivals_s, offset_ns=0):
    """Feed samples (stamps, arrival instants; delay = arrival + offset - stamp) in order;
    the indices computed on."""
    out = []
    for k, (stamp, now) in enumerate(zip(stamps_ns, arrivals_s)):
        delay = int(round(now * 1e9)) + offset_ns - int(stamp)
        if trigger.sample(int(stamp), now, delay):
            out.append(k)
    return out


def events(trigger, stamps_ns, arrivals_s, ticks_s, offset_ns=0):
    """Samples and watchdog ticks in time order through one trigger: (indices of the samples
    computed on, instants the watchdog computed)."""
    order = sorted([(a, 0, k) for k, a in enumerate(arrivals_s)]
                   + [(t, 1, -1) for t in ticks_s])
    done, fired = [], []
    for now, kind, k in order:
        if kind == 0:
            delay = int(round(now * 1e9)) + offset_ns - int(stamps_ns[k])
            if trigger.sample(int(stamps_ns[k]), now, delay):
                done.append(k)
        elif trigger.watchdog(now):
            fired.append(now)
    return done, fired


@pytest.mark.parametrize("offset_ns", [0, 3_600_000_000_000, -2_500_000_000])
def test_every_sample_of_a_jittery_500_hz_stream_is_computed_on_once(offset_ns):
    """Arrivals 0.1-0.9 ms after their stamps, whatever the two hosts' clock offset; the
    watchdog timer, at the same rate and any phase, never computes."""
    rng = np.random.default_rng(1)
    stamps = np.arange(2000) * P_NS + 10**12
    arrivals = (stamps + rng.uniform(0.1e6, 0.9e6, stamps.size)) * 1e-9
    ticks = np.arange(arrivals[0], arrivals[-1], P) + 0.37 * P
    done, fired = events(SampleTrigger(P), stamps, arrivals, ticks, offset_ns)
    assert done == list(range(stamps.size)) and fired == []


def test_a_faster_driver_is_computed_on_at_the_controller_rate():
    stamps = np.arange(1000) * (P_NS // 2)                      # 1 kHz
    arrivals = stamps * 1e-9 + 0.2e-3
    assert stream(SampleTrigger(P), stamps, arrivals) == list(range(0, 1000, 2))


def test_a_sample_late_upstream_is_computed_on_and_the_watchdog_waits_for_it():
    """The driver's tick woke 4 ms late: no successor is waiting, so the late sample is
    acted on when it comes, and the watchdog (2.5 periods) did not compute before it."""
    stamps = np.arange(8) * P_NS
    arrivals = stamps * 1e-9 + 0.2e-3
    arrivals[4] = stamps[4] * 1e-9 + 4.2e-3                    # with 5 and 6 close behind
    arrivals[5], arrivals[6] = arrivals[4] + 0.1e-3, arrivals[4] + 0.2e-3
    ticks = np.arange(0.0, arrivals[-1], P) + 0.5e-3
    done, fired = events(SampleTrigger(P), stamps, arrivals, ticks)
    assert done == list(range(8)) and fired == []


def test_a_controller_behind_acts_on_the_newest_samples_not_on_each_old_one():
    """Stalled 10 periods, it takes the queue at once: the samples that waited more than 5
    periods beyond the best delay are observed only; the newer ones are computed on."""
    stamps = np.arange(40) * P_NS + 10**15
    arrivals = stamps * 1e-9 + 0.3e-3
    arrivals[20:30] = stamps[29] * 1e-9 + 0.4e-3               # 20..29 handled together
    tr = SampleTrigger(P)
    done = stream(tr, stamps, arrivals, offset_ns=-7 * 10**9)
    # sample k waited (29 - k) * 2 ms + 0.1 ms more than the best: over 10 ms for k <= 24
    assert done == list(range(20)) + list(range(25, 40))
    assert tr.passed_over == 5


def test_the_watchdog_computes_when_the_stream_stops_and_a_restart_is_followed():
    tr = SampleTrigger(P)
    assert stream(tr, [0, P_NS], [0.0002, 0.0022]) == [0, 1]
    assert not tr.watchdog(0.0030) and not tr.watchdog(0.0070)   # 0.4 and 2.4 periods
    assert tr.watchdog(0.0074)                                  # 2.6 periods: no sample
    assert not tr.watchdog(0.0110) and tr.watchdog(0.0126)      # and every 2.5 periods on
    assert tr.on_watchdog == 2
    assert tr.sample(1000, 0.0092, 0)                           # stamps from 0 again: restart
    with pytest.raises(ValueError, match="period"):
        SampleTrigger(0.0)


def test_the_latency_of_commands_is_counted_and_summarised():
    lat = CommandLatency()
    for k, ms in enumerate([0.2, 0.4, 0.6, 3.0]):
        lat.record(Command(0.1, sample_sequence=k + 1, sample_stamp_ns=10**9 + k * P_NS,
                           received_ns=10**9 + k * P_NS + int(ms * 1e6)))
    lat.record(Command(0.1))                                    # a profile's: names no sample
    kv = dict(lat.key_values())
    assert kv["commands_answering_a_sample"] == "4" and kv["commands_over_1_ms"] == "1"
    assert kv["commands_naming_no_sample"] == "1"
    assert float(kv["command_latency_p50_ms"]) == pytest.approx(0.5)
    assert float(kv["command_latency_max_ms"]) == pytest.approx(3.0)
    again = dict(lat.key_values())                              # a new report period: none
    assert again["command_latency_p99_ms"] == "nan" and again["commands_over_1_ms"] == "1"
    assert Command(0.0, received_ns=5).latency_ns is None


def test_the_plant_stamps_its_samples_on_the_clock_of_its_start_and_reports_the_latency():
    """The loop started 0.3 s after it was built: tick 0 is stamped with the system clock
    of the loop's start (it was stamped with the construction's before, so every latency
    measured against the stamps was off by the start-up); the commands' latency (the
    received instant minus the answered sample's stamp) is in the drive report."""
    samples, reports = [], []
    stop = threading.Event()

    def answer():  # a controller answering each sample 0.4 ms after its stamp
        return [Command(0.0, s.stamp_ns, s.sequence, s.stamp_ns, s.stamp_ns + 400_000)
                for s in samples[-1:]]

    loop = PlantLoop(SimulatedDAQ(Model(), 500.0), take_commands=answer, publish=samples.append,
                     report=lambda s, st: reports.append(dict(st)), peers_matched=lambda: True,
                     commander_present=lambda: True, log=lambda level, msg: None,
                     diagnostics_period=0.1)
    time.sleep(0.3)
    thread = threading.Thread(target=loop.run, args=(stop,))
    started = time.time_ns()
    thread.start()
    time.sleep(0.35)
    stop.set()
    thread.join(5.0)
    assert abs(samples[0].stamp_ns - started) < 50e6, (samples[0].stamp_ns - started) / 1e6
    drive = dict(reports[0]["drive"].values)
    assert int(drive["commands_answering_a_sample"]) > 10
    assert float(drive["command_latency_p50_ms"]) == pytest.approx(0.4)
    assert drive["commands_over_1_ms"] == "0"
