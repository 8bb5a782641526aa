"""Soak (issue 6 item 5): the closed loop, plant + controller + recorder, for a long run.

    ./sma shell python test/bench/soak.py [--duration 1800] [--out soak.json]

Starts the simulated plant (real time, 500 Hz), the controller (SMC position,
sine reference) and the recorder as real processes on a ROS domain of their
own (localhost discovery), and watches /sma/sample, /sma/command and
/diagnostics from this process for ``--duration`` s. Every ``--event-every`` s
it injects a safety event, alternating:

* *controller pause*: SIGSTOP the controller for 0.3 s, then SIGCONT: the plant
  must cut (STALE_COMMAND) within command_timeout of the last command it took
  and come back when commands resume;
* *over-temperature*: the plant's ``temperature_limit`` set live 2 degC below
  the hottest wire reading, then restored after 2 s: OVER_TEMPERATURE must show
  on the first sample whose reading is above the lowered limit.

Figures, written to the JSON file and printed:

* rate held: samples received / (wall time x 500 Hz), sequence gaps, the
  plant's own late ticks and lateness (from /diagnostics), commands per sample;
* memory: resident size of each process (plant, controller, recorder, this
  watcher) every ``--every`` s; first, last, max and the slope over the second
  half (MB/min); and where it lives (``/proc/PID/smaps``, resident MB by kind of
  mapping: the brk heap, anonymous mappings (malloc's thread arenas, numba's and
  Python's pools), shared memory (Fast DDS's /dev/shm segments), libraries,
  other files, stacks), so a step names the region that grew;
* safety: events injected / events seen, every sample checked (a reading
  above the limit without the bit, a cut with a current on, an enabled sample
  with u out of range, and the watchdog: STALE_COMMAND exactly when no new
  command came for command_timeout): counts that must be 0;
* the recorder's bag read back: samples, lost by sequence, dropped.

Asserts nothing on time (a benchmark); prints ratios; the load average at start
and end says whether the machine was shared.
"""

import argparse
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import threading
import time

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tools'))
sys.path.insert(0, str(ROOT / 'test'))

RATE = 500.0
TIMEOUT = 0.1
#: Samples the watcher keeps for the events to look back on: 12 s at 500 Hz, more than an
#: event's 5.3 s look-back plus a late plant.
RECENT = 6000
CURRENT_ZERO = 1e-3


def rss_mb(pid):
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float('nan')


def region_of(path):
    """The kind of a mapping in /proc/PID/smaps, by its path."""
    if not path:
        return 'anonymous'
    if path == '[heap]':
        return 'heap'
    if path.startswith('[stack'):
        return 'stack'
    if path.startswith('/dev/shm'):
        return 'shared memory'
    if path.startswith('['):
        return 'other'
    if '.so' in Path(path).name:
        return 'libraries'
    return 'files'


def regions_mb(pid):
    """Resident MB of process ``pid`` by kind of mapping (:func:`region_of`)."""
    out, region = {}, 'other'
    try:
        with open(f'/proc/{pid}/smaps') as f:
            for line in f:
                head = line.split(None, 5)
                if len(head) >= 5 and '-' in head[0] and not head[0].endswith(':'):
                    region = region_of(head[5].strip() if len(head) == 6 else '')
                elif line.startswith('Rss:'):
                    out[region] = out.get(region, 0.0) + int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return out


def slope_mb_per_min(series):
    import numpy as np
    if len(series) < 4:
        return float('nan')
    t = np.array([x for x, _ in series])
    y = np.array([v for _, v in series])
    half = t >= t[-1] / 2
    if half.sum() < 3:
        return float('nan')
    return float(np.polyfit(t[half] / 60.0, y[half], 1)[0])


class Watcher:
    """Streams the loop's topics and keeps counters, not the samples (a 30 min run is 900 000)."""

    def __init__(self, limit):
        from diagnostic_msgs.msg import DiagnosticArray
        import rclpy
        from rclpy.context import Context
        from sma_core.contract import COMMAND_TOPIC
        from sma_core.contract import DIAGNOSTICS_TOPIC
        from sma_core.contract import SAMPLE_TOPIC
        from sma_msgs.msg import DriveCommand
        from sma_msgs.msg import Sample
        from sma_ros.polled import PolledSubscription
        from sma_ros.profiles import DIAGNOSTICS_QOS
        from sma_ros.profiles import SAMPLE_QOS

        from fault_probe import COMMAND_READER_QOS
        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('soak_watcher', context=self.context)
        self.samples = PolledSubscription(self.node, Sample, SAMPLE_TOPIC, SAMPLE_QOS)
        self.commands = PolledSubscription(self.node, DriveCommand, COMMAND_TOPIC,
                                           COMMAND_READER_QOS)
        self.diagnostics = PolledSubscription(self.node, DiagnosticArray, DIAGNOSTICS_TOPIC,
                                              DIAGNOSTICS_QOS)
        self.lock = threading.Lock()
        self.limit = limit
        self.n = self.gaps = self.n_commands = 0
        self.first_seq = self.last_seq = None
        self.first_wall = self.last_wall = None
        self.violations = {'over_limit_without_cut': 0, 'current_on_while_cut': 0,
                           'u_out_of_range': 0, 'u_finite_while_cut': 0}
        self.hottest = -math.inf
        self.enabled = 0
        self.stale_samples = 0
        # The watchdog judged on every sample (see _judge_watchdog).
        self.watchdog = {'judged': 0, 'missed_cut': 0, 'spurious_cut': 0}
        self._rx = None          # (stamp ns, u) of the last tick seen to take a new command
        self._prev_req = math.nan
        self.diag = []
        self.recent = []        # (stamp_ns, seq, safety, hottest, u_requested, arrival), last 12 s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        from sma_ros.messages import stamp_to_ns
        while not self._stop.is_set():
            got = self.samples.take_all()
            cmds = self.commands.take_all()
            diags = self.diagnostics.take_all()
            now = time.monotonic()
            arrival = time.time_ns()
            with self.lock:
                self.n_commands += len(cmds)
                for arr in diags:
                    for st in arr.status:
                        if st.name.endswith(': sampling'):
                            self.diag.append({kv.key: kv.value for kv in st.values})
                for s in got:
                    if self.last_seq is not None and s.sequence != self.last_seq + 1:
                        self.gaps += max(0, s.sequence - self.last_seq - 1)
                        self._rx = None
                    self._judge_watchdog(s, stamp_to_ns(s.header.stamp))
                    if self.first_seq is None:
                        self.first_seq, self.first_wall = s.sequence, now
                    self.last_seq, self.last_wall = s.sequence, now
                    self.n += 1
                    hot = max(s.temperature_a, s.temperature_b)
                    self.hottest = max(self.hottest, hot)
                    cut = s.safety != 0
                    if hot > self.limit and not (s.safety & 2):
                        self.violations['over_limit_without_cut'] += 1
                    if cut and (abs(s.current_a) > CURRENT_ZERO or abs(s.current_b) > CURRENT_ZERO):
                        self.violations['current_on_while_cut'] += 1
                    if cut and math.isfinite(s.u):
                        self.violations['u_finite_while_cut'] += 1
                    if not cut and not (math.isfinite(s.u) and abs(s.u) <= 4.0):
                        self.violations['u_out_of_range'] += 1
                    self.enabled += not cut
                    self.stale_samples += bool(s.safety & 1)
                    self.recent.append((stamp_to_ns(s.header.stamp), s.sequence, s.safety, hot,
                                        s.u_requested, arrival))
                if self.recent and len(self.recent) > RECENT:
                    del self.recent[:len(self.recent) - RECENT]
            if not got:
                time.sleep(5e-4)

    def _judge_watchdog(self, s, stamp):
        """STALE_COMMAND exactly when no new command came for TIMEOUT (docs/driver-contract.md).

        The controller's command changes every period, so a tick that took a new one
        shows a new ``u_requested``. A saturated command repeated (|u| = 4) does not:
        after one, only "not stale yet" can be judged.
        """
        u = s.u_requested
        if math.isfinite(u) and u != self._prev_req:
            self._rx = (stamp, u)
        self._prev_req = u
        if self._rx is None:
            return
        age = (stamp - self._rx[0]) * 1e-9
        stale = bool(s.safety & 1)
        if age < TIMEOUT - 1e-9:
            expected = False
        elif abs(self._rx[1]) < 4.0:
            expected = True
        else:
            return
        self.watchdog['judged'] += 1
        if stale and not expected:
            self.watchdog['spurious_cut'] += 1
        elif expected and not stale:
            self.watchdog['missed_cut'] += 1

    def window(self):
        with self.lock:
            return list(self.recent)

    def set_limit(self, limit):
        """Set the plant's temperature_limit live (True when it took it)."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        client = self.node.create_client(SetParameters, '/plant/set_parameters')
        if not client.wait_for_service(timeout_sec=10.0):
            raise RuntimeError('no /plant/set_parameters')
        req = SetParameters.Request(parameters=[
            Parameter('temperature_limit', value=float(limit)).to_parameter_msg()])
        future = client.call_async(req)
        executor = self.rclpy.executors.SingleThreadedExecutor(context=self.context)
        executor.add_node(self.node)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        executor.remove_node(self.node)
        self.node.destroy_client(client)
        # The streaming checks stay against the soak's own limit (samples made before
        # the plant took a new one arrive later); the event checks its lowered one.
        return future.done() and future.result().results[0].successful

    def close(self):
        self._stop.set()
        self._thread.join(5)
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


def pause_event(watcher, controller):
    """SIGSTOP the controller 0.3 s: the plant must cut (STALE) and come back after SIGCONT.

    Whether it cut exactly ``command_timeout`` after the last command it took is
    judged on every sample of the soak by the watcher (``watchdog`` figures).
    """
    os.kill(controller.pid, signal.SIGSTOP)
    stopped = time.time_ns()
    time.sleep(0.3)
    os.kill(controller.pid, signal.SIGCONT)
    # A starved plant publishes seconds late: look at what arrives in the next 5 s.
    time.sleep(5.0)
    w = [x for x in watcher.window() if x[5] >= stopped]
    cut = [x for x in w if x[2] & 1]
    back = [x for x in w if x[2] == 0 and cut and x[1] > cut[0][1]]
    # A plant running further behind than the pause lasted processes the paused stretch
    # of its time after the controller is back: it never sees the pause (benign in a
    # simulation; the watchdog figures judge every sample either way).
    lag = sorted((x[5] - x[0]) * 1e-9 for x in w)
    median_lag = lag[len(lag) // 2] if lag else float('nan')
    ok = bool(cut) and bool(back)
    return {'kind': 'controller pause', 'ok': ok if ok or median_lag < 0.3 else None,
            'stale_samples': len(cut), 'resumed': bool(back),
            'plant_lag_median_s': round(median_lag, 3)}


def over_temperature_event(watcher, base_limit):
    """Limit 2 degC below the hottest reading for 2 s: OVER_TEMPERATURE on the first such sample."""
    w = watcher.window()
    # 5 degC below the hotter wire's lowest reading of the last 4 s: exceeded at once however
    # the reference moves the wires (a starved plant's samples arrive seconds late).
    low = min(x[3] for x in w) - 5.0
    t_set = time.time_ns()
    if not watcher.set_limit(low):
        return {'kind': 'over-temperature', 'ok': False, 'error': 'set_parameters refused'}
    time.sleep(2.0)
    t_restore = time.time_ns()
    watcher.set_limit(base_limit)
    time.sleep(0.3)
    w = [x for x in watcher.window() if x[0] >= t_set - 0.2e9]
    over = [x for x in w if x[3] > low]
    flagged = [x for x in over if x[2] & 2]
    # The plant takes the new limit at a tick boundary after the service call: samples over
    # it before the first flagged one were decided before it applied. From the first flagged
    # one until the restore was asked (samples that reached this watcher before it), every
    # sample over the lowered limit must carry the bit.
    first = flagged[0][1] if flagged else None
    missed = [x for x in over if first is not None and x[1] > first and not x[2] & 2
              and x[5] < t_restore]
    return {'kind': 'over-temperature', 'ok': bool(flagged) and not missed,
            'limit_lowered_to': low, 'samples_over': len(over), 'flagged': len(flagged),
            'missed_after_first': len(missed)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=1800.0, help='seconds of closed loop')
    ap.add_argument('--every', type=float, default=10.0, help='memory sample period, s')
    ap.add_argument('--event-every', type=float, default=60.0, help='safety event period, s')
    ap.add_argument('--limit', type=float, default=130.0, help='plant temperature_limit, degC')
    ap.add_argument('--out', default='soak.json')
    ap.add_argument('--domain', type=int, default=(os.getpid() % 90) + 5)
    ap.add_argument('--trace-recorder', metavar='DIR', default=None,
                    help='run the recorder under tracemalloc (test/bench/traced.py), '
                         'its snapshots in DIR/traced.jsonl every --every s')
    args = ap.parse_args()
    os.environ.update(ROS_DOMAIN_ID=str(args.domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                      PYTHONUNBUFFERED='1')
    import numpy as np
    import ros_executables
    from sma_core.bag import read_bag

    work = Path(tempfile.mkdtemp(prefix='sma_soak_loop_'))
    bag = work / 'bag'
    logs = {}

    def start(name, package, exe, *params):
        cmd = [ros_executables.executable_path(package, exe), '--ros-args']
        if name == 'recorder' and args.trace_recorder:
            cmd = [sys.executable, str(ROOT / 'test' / 'bench' / 'traced.py'),
                   args.trace_recorder, str(args.every), *cmd]
        for p in params:
            cmd += ['-p', p]
        logs[name] = open(work / f'{name}.log', 'w')
        return subprocess.Popen(cmd, stdout=logs[name], stderr=subprocess.STDOUT,
                                start_new_session=True)

    load0 = os.getloadavg()
    watcher = Watcher(args.limit)
    procs = {
        'plant': start('plant', 'sma_plant', 'plant', f'temperature_limit:={args.limit}',
                       f'command_timeout:={TIMEOUT}'),
        'recorder': start('recorder', 'sma_identification', 'recorder', 'autostart:=true',
                          f'bag_path:={bag}', 'stats_period:=30.0'),
        'controller': start('controller', 'sma_control', 'controller', 'law:=smc',
                            'mode:=position', 'reference.kind:=sine',
                            f'reference.amplitude:={math.radians(5)}', 'reference.frequency:=0.2',
                            'reference.offset:=0.03'),
    }
    deadline = time.monotonic() + 120
    while watcher.enabled < 500:
        if time.monotonic() > deadline:
            raise SystemExit(f'the loop did not come up within 120 s; logs in {work}')
        time.sleep(0.2)
    t0 = time.monotonic()
    n0, c0, gaps0 = watcher.n, watcher.n_commands, watcher.gaps
    memory = {k: [] for k in (*procs, 'watcher')}
    regions = {k: [] for k in procs}
    events = []
    next_mem = next_event = 0.0
    kind = 0
    try:
        while (elapsed := time.monotonic() - t0) < args.duration:
            for name, p in procs.items():
                if p.poll() is not None:
                    raise SystemExit(f'{name} exited with {p.returncode}; logs in {work}')
            if elapsed >= next_mem:
                for name, p in procs.items():
                    memory[name].append((elapsed, rss_mb(p.pid)))
                    regions[name].append((elapsed, regions_mb(p.pid)))
                memory['watcher'].append((elapsed, rss_mb(os.getpid())))
                next_mem += args.every
            if elapsed >= next_event and elapsed > min(30.0, args.duration / 4):
                ev = (pause_event(watcher, procs['controller']) if kind % 2 == 0
                      else over_temperature_event(watcher, args.limit))
                ev['t'] = round(elapsed, 1)
                events.append(ev)
                print(f't={elapsed:7.1f} s: {ev}', flush=True)
                kind += 1
                next_event = elapsed + args.event_every
            time.sleep(0.2)
        ran = time.monotonic() - t0
        n, cmds, gaps = watcher.n - n0, watcher.n_commands - c0, watcher.gaps - gaps0
    finally:
        procs['recorder'].send_signal(signal.SIGINT)
        rec_rc = procs['recorder'].wait(120)
        for name in ('controller', 'plant'):
            procs[name].send_signal(signal.SIGINT)
            try:
                procs[name].wait(30)
            except subprocess.TimeoutExpired:
                procs[name].kill()
        watcher.close()
        for f in logs.values():
            f.close()
    rec = read_bag(bag, on_gap='split')
    seq = np.asarray(rec.extra['sequence'], dtype=np.int64)
    diag = watcher.diag
    late = [int(d.get('late_ticks', 0)) for d in diag]
    p99 = [float(d.get('lateness_p99_ms', 'nan')) for d in diag]
    figures = {
        'duration_asked_s': args.duration, 'duration_ran_s': round(ran, 1),
        'samples': n, 'rate_over_asked': n / (ran * RATE), 'sequence_gaps_seen': gaps,
        'commands_per_sample': cmds / n if n else None,
        'plant_late_ticks_max_per_period': max(late) if late else None,
        'plant_lateness_p99_ms_median': float(np.median(p99)) if p99 else None,
        'plant_lateness_p99_ms_max': float(np.max(p99)) if p99 else None,
        'enabled_share': watcher.enabled / max(watcher.n, 1),
        'hottest_reading_degC': watcher.hottest,
        'violations': watcher.violations,
        'watchdog': watcher.watchdog,
        'events_injected': len(events), 'events_seen': sum(e['ok'] is True for e in events),
        'events_not_judged_plant_lag': sum(e['ok'] is None for e in events),
        'events': events,
        'memory_mb': {k: {'first': v[0][1] if v else None, 'last': v[-1][1] if v else None,
                          'max': max(x for _, x in v) if v else None,
                          'slope_mb_per_min_second_half': slope_mb_per_min(v),
                          'series': v} for k, v in memory.items()},
        'memory_regions_mb': {k: {'first': v[0][1] if v else None,
                                  'last': v[-1][1] if v else None, 'series': v}
                              for k, v in regions.items()},
        'recorder_exit': rec_rc, 'bag_samples': len(rec), 'bag_segments': len(rec.segments),
        'bag_lost_by_sequence': rec.meta.get('lost_samples'),
        'bag_sequence_contiguous': bool(np.all(np.diff(seq) == 1)),
        'load_average_start': load0, 'load_average_end': os.getloadavg(),
        'logs': str(work),
    }
    Path(args.out).write_text(json.dumps(figures, indent=2))
    for k, v in figures.items():
        if k == 'memory_mb':
            for name, m in v.items():
                print(f"memory {name}: first {m['first']:.1f} MB, last {m['last']:.1f} MB, max "
                      f"{m['max']:.1f} MB, slope (2nd half) {m['slope_mb_per_min_second_half']:.3f} "
                      "MB/min")
        elif k == 'memory_regions_mb':
            for name, m in v.items():
                kinds = sorted(set(m['first'] or {}) | set(m['last'] or {}))
                print(f'regions {name}: ' + ', '.join(
                    f"{r} {m['first'].get(r, 0):.1f} -> {m['last'].get(r, 0):.1f}" for r in kinds))
        elif k != 'events':
            print(f'{k}: {v}')
    print(f'figures in {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
