"""Benchmark (not a test): a batch of records on a Dask cluster beside the single-machine pool.

Makes ``--records`` records of the independent bench (test/independent_bench: its own
plant and integrator; the lab's nominal rig file, the truth off by the lab's tolerances),
cycling through ``--cases``, and diagnoses them all twice in this one command, as
``sma-identify diagnose --batch`` does (the fit and one diagnosis, every candidate):

* ``processes``: the records one after another, each on the local process pool of
  ``--workers`` (what a user gets running ``sma-identify diagnose`` once per record);
* ``dask``: the same records on a Dask ``LocalCluster`` of ``--workers`` processes, the
  records' diagnoses in flight ``--at-once`` at a time (default: one per worker).

Prints the wall time of each, records per hour and their ratio, whether every verdict and
baseline fit % agree between the two (to 0.05 points), and the load average before and
after (the machine is shared: read the ratio, not the seconds).

    ./sma shell python test/bench/bench_batch.py [--records 4] [--duration 30]
        [--cases clean,latent_heat,...] [--workers 2] [--at-once N] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import tempfile
import time

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

CASES = ('clean', 'latent_heat', 'phase_dependent_resistance', 'martensite_stiffness')


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--records', type=int, default=4)
    ap.add_argument('--duration', type=float, default=30.0, help='seconds per record')
    ap.add_argument('--cases', default=','.join(CASES))
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--at-once', type=int, default=None)
    ap.add_argument('--rig-error', type=float, default=1.0)
    ap.add_argument('--json', default=None, help='write the figures here too')
    args = ap.parse_args()
    from independent_bench import make_record
    from sma_core.identify.batch import diagnose_batch

    cases = [c for c in args.cases.split(',') if c]
    work = Path(tempfile.mkdtemp(prefix='bench_batch_'))
    paths, rig = [], None
    for k in range(args.records):
        case = cases[k % len(cases)]
        br = make_record(work / 'records', effects=[] if case == 'clean' else [case],
                         seed=7000 + k, duration=args.duration, rig_error=args.rig_error)
        paths.append(str(br.csv))
        rig = str(br.rig)
    load0 = os.getloadavg()
    kw = dict(max_steps=0, discovery=False, design=False, on_stuck='refuse', on_jump='refuse',
              workers=args.workers)
    runs = {}
    for engine in ('processes', 'dask'):
        t0 = time.perf_counter()
        extra = {'at_once': args.at_once} if engine == 'dask' else {}
        result = diagnose_batch(paths, work / engine, rig, engine=engine, **kw, **extra)
        runs[engine] = {'seconds': time.perf_counter() - t0, 'rows': result['records']}
        print(f'{engine}: {len(paths)} records in {runs[engine]["seconds"]:.1f} s '
              f'({3600 * len(paths) / runs[engine]["seconds"]:.1f} records/h)', flush=True)
    same = True
    for a, b in zip(runs['processes']['rows'], runs['dask']['rows']):
        fa, fb = a.get('baseline_fit_percent') or {}, b.get('baseline_fit_percent') or {}
        agree = (a['status'] == b['status'] == 'ok' and a['missing_effect'] == b['missing_effect']
                 and all(abs(fa[c] - fb[c]) <= 0.05 for c in fa if fa[c] is not None))
        same &= agree
        print(f"  {a['record']}: {a.get('missing_effect')} / {b.get('missing_effect')}"
              f"{'' if agree else '  (DIFFER)'}")
    ratio = runs['processes']['seconds'] / runs['dask']['seconds']
    figures = {'records': len(paths), 'duration_s': args.duration, 'workers': args.workers,
               'at_once': args.at_once, 'processes_s': runs['processes']['seconds'],
               'dask_s': runs['dask']['seconds'], 'throughput_ratio_dask_over_processes': ratio,
               'verdicts_and_fits_agree': same, 'load_average_start': load0,
               'load_average_end': os.getloadavg(), 'runs': runs}
    print(f'throughput dask / processes: {ratio:.2f}; verdicts and fits agree: {same}; '
          f'load {load0[0]:.1f} -> {os.getloadavg()[0]:.1f}')
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2))
    return 0 if same else 1


if __name__ == '__main__':
    sys.exit(main())
