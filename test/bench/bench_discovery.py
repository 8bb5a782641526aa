"""Benchmark (not a test): the cost of term discovery and experiment design beside the diagnosis's.

A record of the independent bench (test/independent_bench: its own simulator,
effects and instruments) with one effect on, the same effect withheld from the
candidates. Timed in one run, so the ratios are what counts on a shared
machine: the ladder (fit + diagnosis of every other candidate), the "not in
the catalogue" verdict and discovery, and the experiment design. Also prints
what discovery found and the held-out fit beside the bench's noise floor.

    PYTHONPATH=src python test/bench/bench_discovery.py [--effect latent_heat] [--duration 150]
        [--workers 2] [--max-steps 1] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import tempfile
import time

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--effect', default='latent_heat')
    ap.add_argument('--duration', type=float, default=150.0)
    ap.add_argument('--seed', type=int, default=5)
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--max-steps', type=int, default=1)
    ap.add_argument('--json', default=None)
    args = ap.parse_args()
    from independent_bench import make_record
    from sma_core.identify.ladder import climb
    from sma_core.identify.parallel import Pool
    from sma_core.identify.problem import Data
    from sma_core.identify.unexplained import beyond_catalogue
    from sma_core.model import Model
    from sma_core.record import load_record
    from sma_core.rig import load_rig

    tmp = Path(tempfile.mkdtemp(prefix='bench-discovery-'))
    t0 = time.perf_counter()
    br = make_record(tmp, effects=[args.effect], seed=args.seed, duration=args.duration)
    t_bench = time.perf_counter() - t0
    rig = load_rig(br.rig)
    rec = load_record([str(br.csv)], rig=rig)
    data = Data(rec)
    say = lambda m: print(m, flush=True)  # noqa: E731
    with Pool(rec, workers=args.workers) as pool:
        t1 = time.perf_counter()
        ladder = climb(data, Model(rig), max_steps=args.max_steps, pool=pool, progress=say,
                       exclude=[args.effect])
        t_ladder = time.perf_counter() - t1
        t2 = time.perf_counter()
        beyond = beyond_catalogue(data, ladder, pool=pool, progress=say, design=False)
        t_disc = time.perf_counter() - t2
        t3 = time.perf_counter()
        from sma_core.identify.design import propose
        exp = propose(data, ladder, pool=pool, progress=say, duration=30.0)
        t_design = time.perf_counter() - t3
    d = beyond.discovery
    out = {'effect': args.effect, 'duration_s': args.duration, 'workers': args.workers,
           'bench_record_s': t_bench, 'ladder_s': t_ladder, 'discovery_s': t_disc,
           'design_s': t_design, 'discovery_over_ladder': t_disc / t_ladder,
           'design_over_ladder': t_design / t_ladder,
           'not_in_catalogue': beyond.verdict.get('not_in_catalogue'),
           'verdict_link': beyond.verdict.get('link'),
           'discovered': [t.key for t in d.terms] if d is not None else None,
           'survived': d.survived if d is not None else None,
           'fit_percent': d.fit_percent if d is not None else None,
           'noise_floor': br.noise_floor,
           'experiment': None if exp is None else exp[0]['why']}
    print(json.dumps(out, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
