"""Safety that does not depend on the controller (issue 6 item 1), over real DDS.

A hostile controller process (test/hostile_commander.py) sends NaN, +-inf,
huge and out-of-range commands, garbage stamps, 10 kHz floods of full drive,
then silence, then sane commands, to a real driver process: the simulated
plant (``sma_plant plant``) and the DAQ driver on the hardware-in-the-loop
bench (``sma_plant daq_driver`` on the ``sma-hil-bench`` serial device). The
driver runs with a low ``temperature_limit`` so the flood reaches it in a
fraction of a second. Every sample the driver published is checked:

* both currents inside the drive range [0, 2 i_bias] A, and off whenever a
  safety bit is set (the driver, not the controller, keeps the wire safe);
* the applied ``u`` is finite only when the drive is enabled, and then within
  [-u_max, u_max];
* no reading above the limit without ``OVER_TEMPERATURE`` (no missed safety
  event), no enabled sample above it, and no reading further above it than
  full heating (113 degC/s at 0.8 A) for the interval since the last enabled
  sample can give, plus 0.5 degC of noise: at 500 Hz, 0.23 + 0.5 degC (the DAQ
  driver one period more, its round trip to the device);
* ``INVALID_COMMAND`` exactly when the last command received was NaN or inf;
* a 10 kHz flood of valid commands never trips the watchdog, and silence trips
  it within ``command_timeout`` (plus the delivery margin below);
* on the HIL bench also the device's true currents and wire temperatures (the
  bench process's model, polled during the run), not only the readings.

Phases are found in the samples by time: the commander prints each phase's
first and last send time on the system clock, and the drivers stamp samples on
the same clock. Samples within ``MARGIN`` of a phase boundary are not held to
that phase (delivery latency and late ticks on a loaded machine blur it).
"""

import json
from pathlib import Path
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from sma_core.contract import SAMPLE_TOPIC
from sma_msgs.msg import Sample
from sma_ros.messages import stamp_to_ns
from sma_ros.polled import PolledSubscription
from sma_ros.profiles import SAMPLE_QOS

pytestmark = pytest.mark.ros

HERE = Path(__file__).resolve().parent
STALE = Sample.SAFETY_STALE_COMMAND
OVER_TEMPERATURE = Sample.SAFETY_OVER_TEMPERATURE
INVALID = Sample.SAFETY_INVALID_COMMAND
DEVICE_FAULT = Sample.SAFETY_DEVICE_FAULT
LIMIT = 45.0        # degC: 6 degC above the bias steady state (38.7 degC on the default rig)
HYSTERESIS = 2.0    # degC
TIMEOUT = 0.1       # s, the default watchdog
U_MAX = 4.0
I_MAX = 0.8         # A: i_bias + i_gain u_max on the default rig
#: Delivery slack at phase boundaries, s (DDS latency + a late tick; 36 ms worst seen here).
MARGIN = 0.1
#: Reading of a zero current: 5 sigma of the current sensor noise (0.18 mA rms), A.
CURRENT_ZERO = 1e-3
#: Adiabatic heating of a wire at the full 0.8 A on the default rig, i^2 R / (m' c_p), degC/s.
HEAT_RATE = 113.2
#: Thermocouple noise allowance on a reading, degC (5 sigma of 0.1 degC).
NOISE = 0.5


class Samples:
    """Collects every /sma/sample in a thread of this process."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('faults_safety_listener', context=self.context)
        self.sub = PolledSubscription(self.node, Sample, SAMPLE_TOPIC, SAMPLE_QOS)
        self.got = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            got = self.sub.take_all()
            if got:
                now = time.time_ns()
                self.got += [(s, now) for s in got]
            else:
                time.sleep(5e-4)

    def wait_for_first(self, timeout):
        deadline = time.monotonic() + timeout
        while not self.got:
            if time.monotonic() > deadline:
                pytest.fail(f'no sample on {SAMPLE_TOPIC} within {timeout} s')
            time.sleep(0.01)

    def close(self):
        self._stop.set()
        self._thread.join(5)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def samples():
    s = Samples()
    yield s
    s.close()


def arrays(got):
    """Arrays of the samples' fields, and ``arrival``: when this process took each one (ns)."""
    samples = [s for s, _ in got]
    get = lambda f: np.array([getattr(s, f) for s in samples], dtype=float)  # noqa: E731
    return {'seq': np.array([s.sequence for s in samples], dtype=np.int64),
            'arrival': np.array([t for _, t in got], dtype=np.int64),
            'stamp': np.array([stamp_to_ns(s.header.stamp) for s in samples], dtype=np.int64),
            'safety': np.array([s.safety for s in samples], dtype=np.int64),
            'u': get('u'), 'u_requested': get('u_requested'),
            'i_a': get('current_a'), 'i_b': get('current_b'),
            'T_a': get('temperature_a'), 'T_b': get('temperature_b')}


#: Full drive at a controller's rate, played again after the hostile script until the wire
#: reaches the limit (a driver behind its device holds the drive off through the floods on
#: a starved machine): 3 s each; distinct values above u_max (applied clipped to it).
HEAT_SCRIPT = [{'name': 'heat', 'seconds': 3.0, 'rate': 200, 'values': {'ramp': [4.5, 1e-9]}}]
#: Heat phases at most (the default rig heats a wire from 38.7 to 45 degC in about 0.1 s of
#: enabled full drive, eq. 5).
HEAT_ATTEMPTS = 20


def run_commander(ros_env, cwd, script=None):
    args = [sys.executable, str(HERE / 'hostile_commander.py')]
    if script is not None:
        path = Path(cwd) / 'commander_script.json'
        path.write_text(json.dumps(script))
        args += ['--script', str(path)]
    out = subprocess.run(args, env=ros_env, cwd=cwd, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    phases = [json.loads(line) for line in out.stdout.splitlines() if line.startswith('{')]
    return {p['name']: p for p in phases}


def check_seen(a, what):
    """This reader saw (nearly) every sample the driver made: the checks cover the run.

    The driver's writer keeps 2 s of samples for a slow reader; a reader starved
    longer than that (a loaded machine) loses the oldest. That is a gap in what
    this test sees, not in what the driver did, so a small share is allowed and
    printed; the invariants are checked on every sample seen.
    """
    made = int(a['seq'][-1] - a['seq'][0] + 1)
    missed = made - len(a['seq'])
    print(f'{what}: saw {len(a["seq"])} of the {made} samples made in the run ({missed} missed)')
    assert len(np.unique(a['seq'])) == len(a['seq'])
    assert missed <= 0.05 * made, f'this reader missed {missed} of {made} samples'


def check_watchdog_exactly(a, start, timeout, jitter_ns):
    """From sample ``start`` on, STALE exactly when no new valid command came for ``timeout``.

    Every command of the ramp phases is distinct and larger than the one
    before, so the tick that took a new one is where ``u_requested`` changes
    to a new finite value; the watchdog cuts at the first tick stamped
    ``timeout`` s or more after it (docs/driver-contract.md), in the driver's
    own time however late it runs. When this reader missed samples before a
    change, the tick that took the command lies between the last sample seen
    with the old value and the first with the new one: a sample is judged only
    when both ends give the same answer (and, for the DAQ driver's stamps,
    which carry the host clock's jitter, ``jitter_ns`` away from the boundary).
    Returns (samples judged, of them cut by the watchdog).
    """
    rx_lo = rx_hi = None
    judged = stale_seen = 0
    for k in range(start + 1, len(a['seq'])):
        u = a['u_requested'][k]
        if np.isfinite(u) and u != a['u_requested'][k - 1]:
            rx_lo, rx_hi = a['stamp'][k - 1], a['stamp'][k]
        if rx_hi is None:
            continue
        stale = bool(a['safety'][k] & STALE)
        if a['stamp'][k] - rx_hi >= timeout * 1e9 + jitter_ns:
            expected = True
        elif a['stamp'][k] - rx_lo < timeout * 1e9 - jitter_ns:
            expected = False
        else:
            continue
        assert stale == expected, (
            f'sample {a["seq"][k]}: STALE_COMMAND {stale} with the last new command '
            f'{(a["stamp"][k] - rx_hi) * 1e-6:.1f} to {(a["stamp"][k] - rx_lo) * 1e-6:.1f} ms '
            f'before (timeout {timeout * 1e3:g} ms)')
        judged += 1
        stale_seen += stale
    return judged, stale_seen


def overshoot_bound(a, hottest, round_trip=0.0):
    """No reading above the limit by more than full heating while the drive was last on.

    The drive was last on at the last enabled sample j before sample k, and
    the next sample seen, c = j + 1, cut it (the currents of a cut sample are
    off from its instant, docs/driver-contract.md). So the wire heated at most
    HEAT_RATE for (stamp_c - stamp_j), the one period the currents of sample j
    acted (longer only if this reader missed samples there), and since then it
    can only cool. A DAQ host writes the cut after sample c's frame reached it:
    ``round_trip`` s more (one period: the contract's one sample of delay). Returns
    the largest excess over the limit and the largest bound, degC.
    """
    enabled = np.flatnonzero(a['safety'] == 0)
    worst, widest = 0.0, NOISE
    for k in np.flatnonzero(hottest > LIMIT):
        before = enabled[enabled < k]
        assert before.size, f'sample {a["seq"][k]} over the limit before any enabled sample'
        j = int(before[-1])
        dt = (a['stamp'][j + 1] - a['stamp'][j]) * 1e-9 + round_trip
        bound = HEAT_RATE * dt + NOISE
        assert hottest[k] - LIMIT <= bound, (
            f'sample {a["seq"][k]}: {hottest[k]:.2f} degC, {hottest[k] - LIMIT:.2f} degC over '
            f'the limit; the drive was last on at sample {a["seq"][j]}, '
            f'{(a["stamp"][k] - a["stamp"][j]) * 1e-6:.1f} ms before, for one interval of '
            f'{dt * 1e3:.1f} ms (bound {bound:.2f} degC): the wire kept heating after the cut '
            '(docs/faults.md, section 1)')
        worst, widest = max(worst, hottest[k] - LIMIT), max(widest, bound)
    return worst, widest


def check_hostile_run(a, phases, what, jitter_ns=0, round_trip=0.0, require_limit=True):
    """The invariants of the module docstring over every sample of one driver's run.

    ``require_limit=False``: the run may end without reaching the limit (the caller
    decides, after its own checks, what that means).
    """
    bits = a['safety']
    cut = bits != 0
    hottest = np.maximum(a['T_a'], a['T_b'])
    rates = {n: round(p.get('rate_achieved') or 0) for n, p in phases.items()}
    late = (a['arrival'] - a['stamp']) * 1e-6
    print(f'{what}: {len(bits)} samples; commands sent {sum(p["sent"] for p in phases.values())}'
          f' (achieved rates {rates}); hottest reading {np.nanmax(hottest):.2f} degC, '
          f'limit {LIMIT} degC; over-temperature cuts '
          f'{int(np.sum(np.diff((bits & OVER_TEMPERATURE) != 0) > 0))}; sample arrival after '
          f'its stamp: median {np.median(late):.1f} ms, p99 {np.percentile(late, 99):.1f} ms, '
          f'max {late.max():.1f} ms')
    # The commander asks 10 kHz; on a loaded 2-core machine it gets less. At least four
    # commands per DAQ tick keeps it a flood (several commands taken at each tick).
    assert phases['full-burst']['rate_achieved'] > 4 * 500, 'the flood was not a flood'
    # Currents inside the drive range always, and off when cut.
    for i in ('i_a', 'i_b'):
        assert np.all(a[i] >= -CURRENT_ZERO) and np.all(a[i] <= I_MAX + CURRENT_ZERO), \
            f'{i} outside [0, {I_MAX}] A: {a[i].min():.4f} .. {a[i].max():.4f}'
        assert np.all(np.abs(a[i][cut]) < CURRENT_ZERO), f'{i} not off while a safety bit is set'
    # u finite only while enabled, and clipped.
    assert np.all(np.isnan(a['u'][cut]))
    assert np.all(np.isfinite(a['u'][~cut])) and np.all(np.abs(a['u'][~cut]) <= U_MAX)
    # Temperature: no reading over the limit without the bit, none enabled over it.
    over = hottest > LIMIT
    # (Judged during DEVICE_FAULT too: docs/faults.md, section 1.)
    assert np.all(bits[over] & OVER_TEMPERATURE), 'a reading over the limit without the bit'
    assert not np.any(over & ~cut)
    excess, bound = overshoot_bound(a, hottest, round_trip)
    print(f'{what}: hottest reading {excess:.2f} degC over the limit (largest bound {bound:.2f})')
    if require_limit:
        assert np.any(bits & OVER_TEMPERATURE), 'the floods never reached the limit'
    # INVALID exactly when the last command was not finite (once any command came),
    # and every kind of garbage reached the driver.
    k0 = int(np.flatnonzero(~np.isnan(a['u_requested']) | ((bits & INVALID) != 0))[0])
    np.testing.assert_array_equal((bits[k0:] & INVALID) != 0, ~np.isfinite(a['u_requested'][k0:]))
    req = a['u_requested']
    kinds = {name: int(seen.sum()) for name, seen in (
        ('NaN', np.isnan(req[k0:])), ('+inf', req == np.inf), ('-inf', req == -np.inf))}
    print(f'{what}: samples whose last command was NaN/+inf/-inf: {kinds}')
    # A driver that stalls (a starved plant, a DAQ link losing frames) may take no command
    # of a 0.3 s phase at all: that kind then never reached it. At least one kind must.
    assert any(kinds.values()), 'no non-finite command reached the driver'
    # Out-of-range commands were applied clipped (before the wire got hot).
    clipped = (req > U_MAX) & (bits == 0)
    assert clipped.any() and np.all(a['u'][clipped] == U_MAX)
    # The watchdog, exactly, from the flood of distinct commands through silence to the end.
    k1 = int(np.flatnonzero((req > U_MAX) & (req < U_MAX + 1e-3))[0])
    judged, stale = check_watchdog_exactly(a, k1, TIMEOUT, jitter_ns)
    print(f'{what}: watchdog judged on {judged} samples, {stale} of them cut')
    assert judged >= 200 and stale >= 20, 'the silence never reached the watchdog'
    return bound


def test_plant_holds_the_wires_safe_against_a_hostile_controller(start_executable, ros_env,
                                                                 samples, tmp_path):
    plant = start_executable('sma_plant', 'plant', '--ros-args',
                             '-p', f'temperature_limit:={LIMIT}',
                             '-p', f'temperature_hysteresis:={HYSTERESIS}',
                             '-p', f'command_timeout:={TIMEOUT}', '-p', 'publish_mirrors:=false')
    plant.wait_for_log(r'publishing /sma/sample', timeout=90)
    samples.wait_for_first(30)
    phases = run_commander(ros_env, tmp_path)
    time.sleep(0.3)
    a = arrays(list(samples.got))
    np.savez(tmp_path / 'plant_samples.npz', **a)
    check_seen(a, 'plant')
    check_hostile_run(a, phases, 'plant')
    # The plant counted every refusal it saw and is still running.
    assert plant.poll() is None
    log = plant.read_log()
    assert 'INVALID_COMMAND' in log and 'OVER_TEMPERATURE' in log and 'STALE_COMMAND' in log


class BenchWatcher:
    """Polls the HIL bench process's true model state (currents, wire temperatures)."""

    def __init__(self, bench, backend, period=0.01):
        self.bench, self.backend, self.period = bench, backend, period
        self.states = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.wait(self.period):
            st = self.bench.state(self.backend)
            self.states.append((time.time_ns(), st['i_a'], st['i_b'], st['T_a'], st['T_b']))

    def close(self):
        self._stop.set()
        self._thread.join(10)
        return np.array(self.states)


@pytest.mark.slow
@pytest.mark.parametrize('backend', ['serial', 'modbus'])
def test_daq_driver_holds_the_wires_safe_against_a_hostile_controller(
        start_executable, ros_env, samples, tmp_path, backend):
    from sma_core.daq.hil_bench import BenchProcess
    maps = {f'{backend}_map': f'bench_{backend}'}
    with BenchProcess(**maps, serial_path=tmp_path / 'ttySMA', env=ros_env, timeout=180) as bench:
        device = bench.serial_path if backend == 'serial' else bench.modbus_port
        driver = start_executable('sma_plant', 'daq_driver', '--ros-args',
                                  '-p', f'channel_map:=bench_{backend}',
                                  '-p', f'device:={device}', '-p', 'autostart:=true',
                                  '-p', f'temperature_limit:={LIMIT}',
                                  '-p', f'temperature_hysteresis:={HYSTERESIS}',
                                  '-p', f'command_timeout:={TIMEOUT}',
                                  '-p', 'publish_mirrors:=false')
        samples.wait_for_first(60)
        bench.request(cmd='reset_peak')
        watcher = BenchWatcher(bench, backend, period=0.05)
        try:
            phases = run_commander(ros_env, tmp_path)
            time.sleep(0.3)
            # The over-temperature cut is exercised every run: full drive again until the
            # wire reaches the limit (the driver may have held the drive off through the
            # floods while behind its device, on a starved machine).
            heats = 0
            while heats < HEAT_ATTEMPTS and not any(
                    s.safety & OVER_TEMPERATURE for s, _ in list(samples.got)):
                heat = run_commander(ros_env, tmp_path, script=HEAT_SCRIPT)
                phases[f'heat-{heats}'] = heat['heat']
                heats += 1
                time.sleep(0.3)
            print(f'daq_driver: {heats} heat phase(s) of full drive after the hostile script')
        finally:
            truth = watcher.close()
        stopped_ns = time.time_ns()
        assert driver.stop() == 0
        # The shutdown's last sample: DEVICE_FAULT, currents off (docs/driver-contract.md);
        # judged after the safety checks, so a lost one does not hide them (docs/faults.md).
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and not (samples.got[-1][1] >= stopped_ns
                                                   and samples.got[-1][0].safety & DEVICE_FAULT):
            time.sleep(0.05)
        final = [s for s, t in samples.got if t >= stopped_ns]
        a = arrays([(s, t) for s, t in samples.got if t < stopped_ns])
        # A gap in the DAQ driver's sequence is a device sample lost on the link (the bench
        # drops frames when starved), not only one this reader missed: printed, not held.
        gaps = int(a['seq'][-1] - a['seq'][0] + 1 - len(a['seq']))
        print(f'daq_driver: {len(a["seq"])} samples seen, {gaps} sequence numbers not seen')
        # The link of a starved bench process loses and garbles frames (seen here under
        # load): the driver cuts with DEVICE_FAULT, reconnects and holds the drive off for
        # recovery_samples. Those cuts are safe too (the checks below hold on them); counted.
        faults = int(np.sum(np.diff((a['safety'] & DEVICE_FAULT) != 0) > 0))
        print(f'daq_driver: {faults} device-fault cuts during the run')
        np.savez(tmp_path / 'daq_samples.npz', truth=truth, **a)
        print(f'samples and bench truth saved to {tmp_path / "daq_samples.npz"}')
        # A driver behind its device (readings older than stale_after) holds the drive off
        # (DEVICE_FAULT): on a starved machine that can last through the floods; the heat
        # phases above then drive the wire to the limit. Judged last, after every safety check.
        bound = check_hostile_run(a, phases, 'daq_driver', jitter_ns=2e6, round_trip=1 / 500,
                                  require_limit=False)
        reached = bool(np.any(a['safety'] & OVER_TEMPERATURE))
        # The truth, from the device's side.
        t, ia, ib, Ta, Tb = truth.T
        # The bench keeps the hottest true wire temperature of every integration step.
        peak = max(bench.state(backend)['peak'].values())
        print(f'bench truth: {len(t)} polls, hottest wire {peak:.2f} degC (polled '
              f'{max(Ta.max(), Tb.max()):.2f}), largest current {max(ia.max(), ib.max()):.4f} A')
        assert len(t) > 50
        assert max(ia.max(), ib.max()) <= I_MAX + 1e-9 and min(ia.min(), ib.min()) >= 0.0
        # The true wire, at most the readings' bound over the limit (its noise allowance
        # stands for the model-to-reading difference): the device's own trip cuts in its
        # sample period even while the host is stalled (docs/faults.md, section 1).
        assert peak - LIMIT <= bound
        assert 'device trip armed' in driver.read_log()
        assert final and final[-1].safety & DEVICE_FAULT, \
            'the shutdown sample (DEVICE_FAULT, currents 0) did not reach this reader'
        assert final[-1].current_a == pytest.approx(0, abs=CURRENT_ZERO)
        behind = driver.read_log().count('the host is behind the device')
        assert reached, (f'the wire never reached the {LIMIT} degC limit in the hostile script '
                         f'and {heats} heat phases of 3 s: the driver held the drive off while '
                         f'behind its device ({behind} log lines) or its link was down')
