"""The controller node's 500 Hz loop over ROS for 60 s: SingleThreadedExecutor vs EventsExecutor.

    ./sma shell python test/bench/bench_controller_loop.py [--seconds 60] [--out DIR]

Runs ``sma-experiment loop-timing`` (the plant in real time and the controller,
SMC position on a 0.5 Hz sine, as processes on a ROS domain of their own,
localhost discovery) once per executor and prints, per executor: the achieved
mean rate and its error to 500 Hz, the period error |period - 2 ms| at p50,
p99 and max, the missed periods, and the controller process's CPU share (its
CPU time over the wall time, 1 = one core), beside the machine's load average.
Targets (issue 3): mean rate within 0.5 % of 500 Hz, p99 period error under
1 ms. Not a test: the numbers depend on the machine and its load, which is
printed with them.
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


def run() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--seconds', type=float, default=60.0)
    ap.add_argument('--out', default=None)
    args = ap.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix='sma-loop-timing-'))
    load0 = os.getloadavg()
    status = experiment(['loop-timing', '--duration', str(args.seconds), '--executor', 'both',
                         '--out', str(out)])
    if status:
        return status
    result = json.loads((out / 'loop_timing.json').read_text())
    print(f"\nload average before {load0[0]:.2f}, after {os.getloadavg()[0]:.2f} "
          f"({os.cpu_count()} cores); ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}; {out}")
    print('| executor | mean rate (Hz) | rate error | period error p50 / p99 / max (ms) '
          '| missed periods | CPU share | targets met |')
    print('| --- | --- | --- | --- | --- | --- | --- |')
    for name, r in result['runs'].items():
        e = r['period_error_ms']
        met = 'yes' if all(r['targets'].values()) else 'no'
        print(f"| {name} | {r['mean_rate_hz']:.2f} | {r['rate_error_percent']:+.2f} % | "
              f"{e['p50']:.3f} / {e['p99']:.3f} / {e['max']:.2f} | {r['missed_periods']} | "
              f"{r['cpu_share'] * 100:.1f} % | {met} |")
    print(f"better: {result['better']}")
    return 0


if __name__ == '__main__':
    sys.exit(run())
