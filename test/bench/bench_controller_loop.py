"""The controller node's 500 Hz loop over ROS: computing on arrival beside the free timer.

    ./sma shell python test/bench/bench_controller_loop.py [--seconds 60] [--knobs none|controller|all]
        [--triggers sample,timer] [--executor events] [--out DIR]

Runs ``sma-experiment loop-timing`` (the plant in real time and the controller,
SMC position on a 0.5 Hz sine, as processes on a ROS domain of their own,
localhost discovery) once per trigger (``trigger:=sample``: on each new sample,
the timer the watchdog; ``trigger:=timer``: a free-running timer) and prints,
per run: the mean rate and its error to 500 Hz, the period error |period - 2 ms|
at p50, p99 and max, the missed periods, the periods without a new sample, the
samples skipped, the sample-to-command latency the plant measured (median, the
worst report period's p99, max, the share over 1 ms), the controller's CPU
share, and which of issue 15's targets are met (quiet machine, under load),
beside the machine's load average. ``--knobs controller``: the controller at
SCHED_FIFO 50, memory locked, pinned to CPU 1; ``--knobs all``: the plant at
SCHED_FIFO 60 with its memory locked too. Not a test:
the numbers depend on the machine and its load, which is printed with them.
"""

import argparse
import json
import os
from pathlib import Path
import sys
import tempfile

os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 70))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from sma_core.cli.experiment import main as experiment  # noqa: E402

KNOBS = {'none': ([], []),
         'controller': (['fifo_priority:=50', 'cpu_affinity:=[1]', 'lock_memory:=true'], []),
         'all': (['fifo_priority:=50', 'cpu_affinity:=[1]', 'lock_memory:=true'],
                 ['fifo_priority:=60', 'lock_memory:=true'])}


def run() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--seconds', type=float, default=60.0)
    ap.add_argument('--knobs', choices=sorted(KNOBS), default='none')
    ap.add_argument('--triggers', default='sample,timer')
    ap.add_argument('--executor', choices=('events', 'single'), default='events')
    ap.add_argument('--out', default=None)
    args = ap.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix='sma-loop-timing-'))
    controller, plant = KNOBS[args.knobs]
    rows = []
    for trigger in args.triggers.split(','):
        load0 = os.getloadavg()[0]
        where = out / trigger
        argv = ['loop-timing', '--duration', str(args.seconds), '--executor', args.executor,
                '--out', str(where), '--param', f'trigger:={trigger}']
        for p in controller:
            argv += ['--param', p]
        for p in plant:
            argv += ['--plant-param', p]
        status = experiment(argv)
        if status:
            return status
        r = json.loads((where / 'loop_timing.json').read_text())
        rows.append((trigger, load0, os.getloadavg()[0], r))
    print(f"\n{os.cpu_count()} cores; knobs {args.knobs}; {args.seconds:g} s each; "
          f"ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}; {out}")
    print('| trigger | load | mean rate | period error p50 / p99 / max (ms) | missed '
          '| no new sample | skipped | latency p50 / p99 / max (ms) | over 1 ms | CPU '
          '| targets quiet / load |')
    print('| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |')
    for trigger, l0, l1, r in rows:
        e, use, lat = r['period_error_ms'], r['samples'], r['command_latency']
        met = ' / '.join('yes' if all(m.values()) else 'no: ' + ', '.join(
            k for k, ok in m.items() if not ok) for m in r['targets'].values())
        print(f"| {trigger} | {l0:.1f} → {l1:.1f} | {r['mean_rate_hz']:.2f} Hz "
              f"({r['rate_error_percent']:+.2f} %) | {e['p50']:.3f} / {e['p99']:.3f} / "
              f"{e['max']:.2f} | {r['missed_periods']} | {use['repeated']} | {use['skipped']} | "
              f"{lat['p50_ms']:.3f} / {lat['p99_ms']:.3f} / {lat['max_ms']:.2f} | "
              f"{100 * lat['over_limit_share']:.2f} % | {r['cpu_share'] * 100:.1f} % | {met} |")
    return 0


if __name__ == '__main__':
    sys.exit(run())
