"""Node faults (issue 6 item 2): kill and restart the controller, the driver, the recorder.

Real processes over real DDS, real time (the watchdog and the kills are wall
clock events): the simulated plant (``sma_plant plant``), the controller
(``sma_control controller``, SMC position control holding a set
point) and the recorder (``sma_identification recorder``), watched from this
process (test/fault_probe.py).

* SIGKILL the controller mid-run: the plant cuts both currents
  ``command_timeout`` after the last command it took (exactly, in its own
  time), and within ``command_timeout`` + delivery of the kill. For the exact
  check every command must differ from the one before: on a constant set point
  a timer tick that finds no new sample repeats the last command (20 % of the
  commands in a run here), so this run's set point carries a 0.3 mrad sine.
* Restart it: the loop resumes bumplessly (see
  :func:`test_controller_killed_the_driver_goes_safe_and_a_restart_is_bumpless`).
* SIGKILL the plant: the controller goes to its safe state within its stale
  limit (25 periods), says why in ControllerState, and publishes no command
  until samples come again; restart the plant and the loop resumes.
* Start and restart everything in several orders: the loop always comes up,
  and the recorder's bag holds every sample of every plant run it saw.
"""

import math
import re
import signal
import time

import numpy as np
import pytest
from sma_core.rig import Rig
from sma_ros.messages import stamp_to_ns

from fault_probe import Probe
from fault_probe import sample_arrays
from fault_probe import state_arrays

pytestmark = [pytest.mark.ros, pytest.mark.slow]

TIMEOUT = 0.1            # s, the plant's watchdog (default)
PERIOD = 0.002           # s, 500 Hz
STALE_LIMIT = 25 * PERIOD  # s, the controller's stale_periods (default) x period
#: Delivery of a kill, a command or a sample on a loaded 2-core machine, s.
MARGIN = 0.1
STALE = 1
CURRENT_ZERO = 1e-3      # A: 5 sigma of the current sensor noise
SETPOINT = 0.05          # rad
#: A 0.5 Hz sine of this amplitude (rad) on the set point: each command differs from the last.
WOBBLE = 3e-4
U_MAX = Rig().u_max      # the default rig's |u| limit (the plant's): saturated commands repeat
#: SCHED_FIFO priority of the plant and the controller (conftest ``favour``): at nice 0 and a
#: load of 7-13 the 500 Hz loop had stale-sample episodes every few seconds (the nodes before
#: and after the redesign alike), each a watchdog cut the claims here cannot be told from.
LOOP_PRIORITY = 10
#: The recorder's, below the loop's: with the loop at SCHED_FIFO a nice-0 recorder fell 10 s
#: behind.
RECORDER_PRIORITY = 5


@pytest.fixture
def probe():
    p = Probe()
    yield p
    p.close()


def start_plant(start_executable, *params):
    # The pendulum-only rig these fault tests were written on (the plant's default is now the
    # torque rig, the paper's elastic load); the controller takes it from the plant's sma/rig.
    args = ['--ros-args', '-p', f'command_timeout:={TIMEOUT}', '-p', 'publish_mirrors:=false',
            '-p', 'rig:=default']
    for p in params:
        args += ['-p', p]
    return start_executable('sma_plant', 'plant', *args, realtime=LOOP_PRIORITY)


def start_controller(start_executable, wobble=0.0):
    """SMC position control holding SETPOINT (plus a 0.5 Hz sine of ``wobble`` rad)."""
    kind = ['reference.kind:=sine', f'reference.amplitude:={wobble}',
            'reference.frequency:=0.5'] if wobble else ['reference.kind:=constant']
    args = ['law:=smc', 'mode:=position', f'reference.offset:={SETPOINT}', *kind]
    return start_executable('sma_control', 'controller', '--ros-args',
                            *[a for p in args for a in ('-p', p)], realtime=LOOP_PRIORITY)


def start_recorder(start_executable, bag):
    return start_executable('sma_identification', 'recorder', '--ros-args',
                            '-p', 'autostart:=true', '-p', f'bag_path:={bag}',
                            '-p', 'topics:=[/sma/sample]', '-p', 'stats_period:=0.5',
                            realtime=RECORDER_PRIORITY)


def wait_recorded(recorder, stamp_ns, timeout):
    """Until the recorder's statistics line says it has written a sample stamped at or after
    ``stamp_ns`` (its "newest sample stamp", printed every ``stats_period``)."""
    deadline = time.monotonic() + timeout
    while True:
        stamps = [int(s) * 1_000_000_000 + int(ns) for s, ns in
                  re.findall(r'newest sample stamp (\d+)\.(\d{9})', recorder.read_log())]
        if stamps and max(stamps) >= stamp_ns:
            return
        assert recorder.poll() is None, f'the recorder exited:\n{recorder.read_log()}'
        assert time.monotonic() < deadline, (
            f'the recorder wrote no sample stamped {stamp_ns} within {timeout} s '
            f'(newest {max(stamps, default=None)}):\n{recorder.read_log()}')
        time.sleep(0.05)


def wait_running(probe, since_ns, seconds=2.0, timeout=90):
    """Until the plant has been enabled (a controller answering) for ``seconds``."""
    probe.wait_for(lambda: probe.enabled_for(seconds, since_ns), timeout,
                   f'{seconds} s of enabled samples')


def kill(proc):
    t = time.time_ns()
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    return t


def test_controller_killed_the_driver_goes_safe_and_a_restart_is_bumpless(start_executable,
                                                                            probe):
    plant = start_plant(start_executable)
    plant.wait_for_log(r'publishing /sma/sample', timeout=90)
    ctrl = start_controller(start_executable, WOBBLE)
    wait_running(probe, None, seconds=6.0)
    killed = kill(ctrl)
    # 1.5 s of the plant's samples after the kill, however late they reach this process.
    probe.wait_for(lambda: probe.messages('sample') and stamp_to_ns(
        probe.messages('sample')[-1][0].header.stamp) >= killed + 1.5e9, 60,
        "the plant's samples of the 1.5 s after the kill")
    a = sample_arrays(probe.messages('sample'))
    # The premise of the exact check: no unsaturated command repeats the one before.
    u_sent = np.array([m.u for m, _ in probe.messages('command')])
    repeats = np.flatnonzero((u_sent[1:] == u_sent[:-1]) & (np.abs(u_sent[1:]) < U_MAX))
    assert repeats.size == 0, f'{repeats.size} of {u_sent.size} commands repeat the one before'
    # The last tick that took a new command.
    new = np.flatnonzero(np.isfinite(a['u_requested'][1:])
                         & (a['u_requested'][1:] != a['u_requested'][:-1])) + 1
    r = int(new[-1])
    cut = np.flatnonzero((a['safety'] & STALE) != 0)
    c = int(cut[cut > r][0])
    in_plant = (a['stamp'][c] - a['stamp'][r]) * 1e-9
    after_kill = (a['stamp'][c] - killed) * 1e-9
    print(f'controller SIGKILLed: the plant cut {in_plant * 1e3:.1f} ms (its time) after the '
          f'last command it took, its sample stamped {after_kill * 1e3:.1f} ms after the kill '
          f'(reached this reader {(a["arrival"][c] - killed) * 1e-6:.1f} ms after it)')
    # A saturated command may repeat the one before, unseen in u_requested: the exact
    # check needs an unsaturated last command.
    assert in_plant >= TIMEOUT - 1e-9
    if abs(a['u_requested'][r]) < U_MAX:
        assert in_plant <= TIMEOUT + 1e-9
    assert np.all(a['safety'][r:c] == 0)
    assert after_kill <= TIMEOUT + MARGIN
    assert np.all((a['safety'][c:] & STALE) != 0), 'the cut holds while no controller runs'
    assert np.all(np.abs(a['i_a'][c:]) < CURRENT_ZERO) and np.all(np.abs(a['i_b'][c:]) < CURRENT_ZERO)
    # The last good commands: the loop holding the set point.
    good = (a['stamp'] >= a['stamp'][r] - 2e9) & (a['stamp'] <= a['stamp'][r])
    u_good = a['u'][good]
    assert np.all(np.abs(a['theta'][good] - SETPOINT) < 0.002), 'not holding before the kill'
    # Restart: the loop resumes, bumplessly.
    restarted = time.time_ns()
    ctrl = start_controller(start_executable, WOBBLE)
    wait_running(probe, restarted, seconds=3.0)
    b = sample_arrays(probe.messages('sample', restarted))
    states = state_arrays(probe.messages('state', restarted))
    check_bumpless(b, states, u_good)


def check_bumpless(b, states, u_good):
    """A restarted controller commands from its new measurements only, then holds as before.

    A process restart starts the estimators afresh, so what could go wrong is a
    command from stale or made-up state: a derivative kick (theta' from the last
    angle before the kill), a command before any measurement, a wound-up term.
    While it was dead the drive was off and the wires cooled, so the shaft moved
    off the set point and the law legitimately saturates to bring it back; the
    bound is therefore on what the command does, not on its size:

    1. before its first valid sample the controller is in its safe state and
       sends nothing ('no measurement yet');
    2. its first 25 commands (50 ms, before the shaft can move: the wire needs
       longer than that to heat through its transformation) push towards the set
       point: sign(u) = -sign(error) wherever |error| > 5 mrad (a kick from a
       made-up derivative has either sign);
    3. within 3 s it holds the set point again (|error| < 2 mrad over the last
       second) with its command back at the operating point of the last good
       commands: the median u within their 5-95 % range.
    """
    valid = np.flatnonzero(~states['safe'])
    assert valid.size, 'the restarted controller never left its safe state'
    v0 = int(valid[0])
    assert all(states['safe'][:v0]) and all(r == 'no measurement yet' or 'waiting' in r or
                                            'stale' in r for r in states['reason'][:v0]), \
        set(states['reason'][:v0])
    err, u = states['error'][valid[:25]], states['u'][valid[:25]]
    big = np.abs(err) > 0.005
    assert np.all(np.sign(u[big]) == -np.sign(err[big])), list(zip(err, u))
    on = np.flatnonzero(b['safety'] == 0)
    k0 = int(on[0])
    th = b['theta']
    settle = (b['stamp'] >= b['stamp'][-1] - 1e9)
    lo, hi = np.percentile(u_good, [5, 95])
    print(f'restart: theta {th[k0]:.4f} rad at the first command (set point {SETPOINT}), '
          f'first commands u = {u[:3]}, overshoot {th[k0:].max() - SETPOINT:+.4f} rad; after '
          f'settling theta {th[settle].mean():.5f} +- {th[settle].std():.5f} rad, median u '
          f'{np.median(b["u"][settle]):.3f} (before the kill: median {np.median(u_good):.3f}, '
          f'5-95 % [{lo:.3f}, {hi:.3f}])')
    assert np.all(np.abs(th[settle] - SETPOINT) < 0.002)
    assert lo <= np.median(b['u'][settle]) <= hi


def test_driver_killed_the_controller_goes_safe_says_why_and_resumes(start_executable, probe):
    plant = start_plant(start_executable)
    plant.wait_for_log(r'publishing /sma/sample', timeout=90)
    ctrl = start_controller(start_executable)
    wait_running(probe, None, seconds=2.0)
    killed = kill(plant)
    # The controller's states of the 1 s after the kill, however late they reach this process.
    probe.wait_for(lambda: probe.messages('state') and stamp_to_ns(
        probe.messages('state')[-1][0].header.stamp) >= killed + 1e9, 60,
        "the controller's states of the 1 s after the kill")
    last_sample = max(t for _, t in probe.messages('sample'))
    st = state_arrays(probe.messages('state'))
    after = st['arrival'] > last_sample
    safe = np.flatnonzero(after & st['safe'])
    assert safe.size, 'the controller never reported a safe state'
    first_safe = int(safe[0])
    delay = (st['stamp'][first_safe] - last_sample) * 1e-9
    reason = st['reason'][first_safe]
    print(f'plant SIGKILLed: last sample reached this reader {(last_sample - killed) * 1e-6:.1f} '
          f'ms after the kill; the controller reported its safe state {delay * 1e3:.1f} ms '
          f'after that sample ({reason!r})')
    assert 'stale' in reason and math.isnan(st['u'][first_safe])
    assert delay <= STALE_LIMIT + 2 * PERIOD + MARGIN
    # Safe from then on, and no command after it.
    assert np.all(st['safe'][first_safe:])
    commands = [stamp_to_ns(m.header.stamp) for m, _ in probe.messages('command')]
    assert max(commands) <= st['stamp'][first_safe], 'a command after the safe state'
    assert 'safe state: stale' in ctrl.read_log()
    # The driver comes back: the loop resumes by itself.
    restarted = time.time_ns()
    start_plant(start_executable).wait_for_log(r'publishing /sma/sample', timeout=90)
    wait_running(probe, restarted, seconds=2.0)
    st = state_arrays(probe.messages('state', restarted))
    assert (~st['safe']).sum() > 500 and 'resumed' in ctrl.read_log()


ORDERS = {
    'controller-plant-recorder': ('controller', 'plant', 'recorder'),
    'recorder-controller-plant': ('recorder', 'controller', 'plant'),
    'plant-recorder-controller-then-plant-restart': ('plant', 'recorder', 'controller',
                                                     'kill:plant', 'plant'),
    'plant-controller-recorder-then-all-killed-and-back': (
        'plant', 'controller', 'recorder', 'kill:controller', 'kill:plant', 'plant',
        'controller'),
}


@pytest.mark.parametrize('order', list(ORDERS))
def test_any_start_order_comes_up_and_the_bag_keeps_every_run(start_executable, probe,
                                                              tmp_path, order):
    """Each step waits a moment (processes start in any order, not all at once); after the
    last the loop must come up by itself, and the bag must hold, for every plant run
    it saw, a contiguous run of samples (none lost by sequence number inside a run), and
    every run the plant started during the recording from its first sample."""
    from sma_core.bag import read_bag
    from sma_core.record import RecordError
    bag = tmp_path / 'bag'
    running = {}
    recording_from = None
    for step in ORDERS[order]:
        if step.startswith('kill:'):
            kill(running.pop(step[5:]))
        elif step == 'plant':
            running['plant'] = start_plant(start_executable)
        elif step == 'controller':
            running['controller'] = start_controller(start_executable)
        else:
            running['recorder'] = start_recorder(start_executable, bag)
            running['recorder'].wait_for_log(r'recording to', timeout=60)
            if 'plant' in running:
                # a run counts from when the recorder has the driver: discovery can take
                # seconds on a loaded machine (a fresh-clone CI run, 2026-12-24: the first
                # plant was killed 3 s after 'recording to', before the recorder had matched
                # it, so the bag rightly held only the second run of the two seen)
                running['recorder'].wait_for_log(r'first message on /sma/sample', timeout=60)
            recording_from = time.time_ns()
        time.sleep(1.5)
    began = time.time_ns()
    wait_running(probe, None, seconds=2.0)
    took = (time.time_ns() - began) * 1e-9
    rec_proc = running['recorder']
    rec_proc.wait_for_log(r'first message on /sma/sample', timeout=60)
    # This probe (nice 0) can be starved for a second beside the SCHED_FIFO nodes (a recorder
    # catching up on the driver's history takes a core): it must have seen the recording, a
    # sample arriving past recording_from + 1 s, before the window of runs seen closes.
    probe.wait_for(lambda: probe.messages('sample', recording_from + 1.5e9), 60,
                   'a sample arriving 1.5 s after the recorder began')
    # The first messages may be a driver's transient-local history: stop only once the
    # recorder has written a sample as new as the newest this probe has seen by now.
    stopped = time.time_ns()
    newest = max(stamp_to_ns(m.header.stamp) for m, t in probe.messages('sample') if t < stopped)
    wait_recorded(rec_proc, newest, timeout=60)
    rec_proc.send_signal(signal.SIGINT)
    assert rec_proc.wait(30) == 0
    try:
        rec = read_bag(bag, on_gap='split')
    except RecordError as error:
        pytest.fail(f'the bag of a recording across a driver restart is refused: {error} '
                    '(a recorder that matched the new driver late has no sequence 0 for its '
                    'run: docs/faults.md, section 3)')
    # The plant runs this probe saw published while the recorder was recording (a plant
    # killed before it ever published, as on a loaded machine, is no run to record).
    seen = [m.sequence for m, t in probe.messages('sample') if recording_from + 1e9 <= t < stopped]
    seen_runs = 1 + int(np.sum(np.diff(seen) < 0)) if seen else 0
    seq = np.asarray(rec.extra['sequence'], dtype=np.int64)
    restarts = np.flatnonzero(np.diff(seq) < 0) + 1
    pieces = np.split(seq, restarts)
    print(f'{order}: loop up {took:.1f} s after the last step; bag {len(rec)} samples in '
          f'{len(rec.segments)} segment(s) (sequence runs '
          f'{[(int(p[0]), int(p[-1])) for p in pieces]}), lost {rec.meta.get("lost_samples")}')
    assert len(pieces) == seen_runs, f'the bag holds {len(pieces)} plant run(s), {seen_runs} seen'
    for piece in pieces:
        assert np.all(np.diff(piece) == 1), 'samples missing inside one plant run'
    # A restarted plant's first samples, published before DDS discovery matched it with the
    # recorder, come from the plant's transient-local history (docs/driver-contract.md):
    # every restarted run starts at sequence 0, nothing lost.
    steps = ORDERS[order]
    started_during = 0 if steps.index('recorder') < steps.index('plant') else 1
    late_starts = [int(p[0]) for p in pieces[started_during:]]
    assert late_starts == [0] * len(late_starts), f'restarted runs start late: {late_starts}'
    assert rec.meta.get('lost_samples', 0) == 0
    # The enabled stretch at the end was recorded too.
    assert np.any(np.asarray(rec.extra['safety']) == 0)
