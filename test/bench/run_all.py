"""Run the benchmarks of test/bench and print one table: what, the result line, wall time, load.

    ./sma shell python test/bench/run_all.py [--only simulate,ladder] [--quick]

Each benchmark runs as its own process (its own numba caches and worker pools); the table
gives the last line it printed (its result), its wall time and the load average before and
after it, because on this shared machine a number means little without the load beside it.
``--quick`` runs the short forms (20 s records instead of 150 s) to see that everything
works. The ROS benchmarks (controller loop, plant rate, recorder soak, DAQ) need the sourced
workspace and a free ROS domain; they are listed with ``--list`` and run with ``--only``.
"""

import argparse
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

HERE = Path(__file__).resolve().parent

#: name -> (arguments of the full run, arguments of the quick run); ``{tmp}``: a directory
#: of this run's own (a resumable benchmark's results file starts empty)
BENCHES = {
    'simulate': (['bench_simulate.py'], ['bench_simulate.py', '--repeat', '2']),
    'fit': (['bench_fit.py', '--workers', '2'], ['bench_fit.py', '--duration', '20', '--workers', '2']),
    'diagnosis': (['bench_diagnosis.py', '--workers', '2'],
                  ['bench_diagnosis.py', '--duration', '20', '--workers', '2']),
    'ladder': (['bench_ladder.py', '--quiet'], ['bench_ladder.py', '--quiet', '--duration', '20']),
    'hidden': (['bench_hidden_effects.py'], ['bench_hidden_effects.py', '--duration', '20',
                                             '--only', 'clean,latent_heat']),
    'discovery': (['bench_discovery.py'], ['bench_discovery.py', '--duration', '40']),
    'confusion': (['bench_confusion.py', '--out', '{tmp}/confusion.jsonl'],
                  ['bench_confusion.py', '--cases', 'clean,latent_heat', '--seeds', '1',
                   '--duration', '20', '--out', '{tmp}/confusion.jsonl']),
    'batch': (['bench_batch.py'], ['bench_batch.py', '--records', '2', '--duration', '10']),
    'controller_loop': (['bench_controller_loop.py', '--knobs', 'all'],
                        ['bench_controller_loop.py', '--seconds', '10']),
    'plant_rate': (['bench_plant_rate.py'], ['bench_plant_rate.py']),
    'daq': (['bench_daq.py'], ['bench_daq.py']),
}
DEFAULT = ('simulate', 'fit', 'ladder')


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--only', default=','.join(DEFAULT))
    ap.add_argument('--quick', action='store_true')
    ap.add_argument('--list', action='store_true')
    args = ap.parse_args()
    if args.list:
        print('\n'.join(BENCHES))
        return 0
    rows = []
    for name in args.only.split(','):
        if name not in BENCHES:
            print(f"run_all: unknown benchmark {name!r}; known: {', '.join(BENCHES)}",
                  file=sys.stderr)
            return 2
        tmp = tempfile.mkdtemp(prefix=f'run_all_{name}_')
        script, *rest = BENCHES[name][1 if args.quick else 0]
        cmd = [sys.executable, str(HERE / script), *(a.replace('{tmp}', tmp) for a in rest)]
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
        result = lines[-1] if lines else (proc.stderr.strip().splitlines() or ['(no output)'])[-1]
        rows.append((name, 'ok' if proc.returncode == 0 else f'exit {proc.returncode}', result,
                     wall, load0, os.getloadavg()[0]))
        print(proc.stdout, end='', flush=True)
    print(f"\n{'benchmark':16s} {'status':8s} {'wall s':>8s} {'load':>11s}  result")
    for name, status, result, wall, l0, l1 in rows:
        print(f'{name:16s} {status:8s} {wall:8.1f} {l0:5.1f}-{l1:<5.1f}  {result}')
    return 0 if all(r[1] == 'ok' for r in rows) else 1


if __name__ == '__main__':
    sys.exit(main())
