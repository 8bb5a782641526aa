"""Benchmark: full diagnosis with every candidate of a 150 s, 500 Hz record (target: < 10 min, 2 cores).

The record hides latent_heat. Prints the wall time of the baseline fit and of
the diagnosis (screening and joint refit of all 12 candidates, control,
localisation), their ratios to one free-run simulation, and the verdict.

    python test/bench/bench_diagnosis.py [--duration 150] [--workers 2] [--hidden latent_heat]
"""

import argparse
import os
import time

from sma_core.identify.diagnose import diagnose
from sma_core.identify.fit import fit
from sma_core.identify.hidden import hidden_record
from sma_core.identify.parallel import Pool
from sma_core.identify.problem import Data
from sma_core.model import Model


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--duration', type=float, default=150.0)
    ap.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    ap.add_argument('--hidden', default='latent_heat')
    args = ap.parse_args()
    rec = hidden_record(args.hidden, duration=args.duration)
    data = Data(rec)
    start = Model(rig=rec.rig)
    data.predict(start)
    t0 = time.perf_counter()
    data.predict(start)
    t_sim = time.perf_counter() - t0
    print(f'record: {args.duration:g} s at 500 Hz hiding {args.hidden}; one simulation {t_sim:.3f} s; '
          f'load average {os.getloadavg()[0]:.2f}')
    with Pool(rec, workers=args.workers) as pool:
        t0 = time.perf_counter()
        res = fit(data, start, pool=pool)
        t_fit = time.perf_counter() - t0
        dg = diagnose(data, res, pool=pool)
        t_all = time.perf_counter() - t0
    print(f'workers={args.workers}: baseline fit {t_fit:.1f} s, diagnosis {t_all - t_fit:.1f} s, '
          f'total {t_all:.1f} s = {t_all / t_sim:.0f} simulations = {t_all / args.duration:.2f} x '
          f'real time; {len(dg.candidates)} candidates')
    print(f"verdict: {dg.verdict['missing_effect']} ({dg.verdict['confidence']}); top 3: "
          + ', '.join(f'{c.effect} {c.delta_bic:+.1f}' for c in dg.candidates[:3]))


if __name__ == '__main__':
    main()
