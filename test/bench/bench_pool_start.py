"""Benchmark (not a test): how long a worker pool takes to come up, spawned or from the fork server.

    ./sma shell python test/bench/bench_pool_start.py [--repeat 3] [--workers 2]

Starts a pool of ``--workers`` processes whose initializer imports what the fitter's
workers import (``sma_core.identify.parallel.PRELOAD``), and waits for one task per
worker, with multiprocessing's ``spawn`` (what ``identify/parallel.py`` used before
2026-12-24) and ``forkserver`` (what it uses: the first pool starts the server), in turn,
``--repeat`` times each, in this one process. Prints each time and the median ratio.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import importlib
import multiprocessing
import os
import statistics
import sys
import time

from sma_core.identify.parallel import PRELOAD


def _init() -> None:
    for name in PRELOAD:
        importlib.import_module(name)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--workers', type=int, default=2)
    args = ap.parse_args()
    times = {'spawn': [], 'forkserver': []}
    for k in range(args.repeat):
        for method in times:
            ctx = multiprocessing.get_context(method)
            if method == 'forkserver':
                ctx.set_forkserver_preload(list(PRELOAD))
            t0 = time.perf_counter()
            with ProcessPoolExecutor(args.workers, mp_context=ctx, initializer=_init) as ex:
                list(ex.map(_pid, range(args.workers)))
            times[method].append(time.perf_counter() - t0)
            print(f'{method:10s} pool {k + 1}: {times[method][-1]:.2f} s', flush=True)
    later = {m: statistics.median(v[1:] or v) for m, v in times.items()}
    print(f"median after the first: spawn {later['spawn']:.2f} s, forkserver "
          f"{later['forkserver']:.3f} s ({later['spawn'] / later['forkserver']:.0f}x); "
          f"load {os.getloadavg()[0]:.1f}")
    return 0


def _pid(_) -> int:
    return os.getpid()


if __name__ == '__main__':
    sys.exit(main())
