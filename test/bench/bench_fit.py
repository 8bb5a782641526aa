"""Benchmark: baseline fit of a 150 s, 500 Hz record (target: under 60 s on 2 cores).

Prints the fit's wall time, its ratio to the record's duration and to one
free-run simulation of the record in the same process, for 1 worker and for
every core. Not a test: numbers depend on the machine and its load.

    python test/bench/bench_fit.py [--duration 150] [--workers 1,2]
"""

import argparse
import os
import time

from sma_core.identify.fit import fit
from sma_core.identify.hidden import EXPERIMENTS
from sma_core.identify.hidden import hidden_record
from sma_core.identify.parallel import Pool
from sma_core.identify.problem import Data
from sma_core.model import Model


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--duration', type=float, default=150.0)
    ap.add_argument('--workers', default=f'1,{os.cpu_count() or 1}')
    args = ap.parse_args()
    rec = hidden_record('clean', duration=args.duration)
    data = Data(rec)
    truth = EXPERIMENTS['clean'].model()
    start = Model(rig=rec.rig)
    data.predict(start)
    t0 = time.perf_counter()
    data.predict(start)
    t_sim = time.perf_counter() - t0
    print(f'record: {args.duration:g} s at 500 Hz, {len(rec)} samples; one free-run simulation '
          f'{t_sim:.3f} s; load average {os.getloadavg()[0]:.2f}')
    for w in [int(x) for x in args.workers.split(',')]:
        with Pool(rec, workers=w) as pool:
            t0 = time.perf_counter()
            res = fit(data, start, pool=pool)
            dt = time.perf_counter() - t0
        err = {n: res.model[n] - truth[n] for n in ('A_s', 'A_f', 'M_s', 'M_f')}
        print(f'workers={w}: baseline fit {dt:.1f} s = {dt / args.duration:.3f} x real time = '
              f'{dt / t_sim:.0f} simulations; {res.nfev} residual evaluations; stages '
              + ', '.join(f"{s['stage']} {s['seconds']:.1f} s" for s in res.stages)
              + '; band error ' + ', '.join(f'{k} {v:+.2f}' for k, v in err.items()) + ' degC')


if __name__ == '__main__':
    main()
