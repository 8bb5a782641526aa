"""Run a Python program under tracemalloc and write where its Python memory grew.

    python test/bench/traced.py OUT_DIR EVERY_S PROGRAM [ARGS...]

Starts :mod:`tracemalloc` (one frame: a snapshot of a deeper trace holds the GIL for
tens of seconds in a busy node), then runs ``PROGRAM`` (a script path, such as a node's
installed entry point) as ``__main__`` with ``ARGS``. A daemon thread writes
``OUT_DIR/traced.jsonl`` every ``EVERY_S`` seconds: one line per snapshot with the time,
the traced total and the peak since the line before (MB: a transient backlog shows as a
peak, and raises the resident size for good when the allocator keeps its pages), and the
15 allocation sites that grew most since the first snapshot (file:line, MB, blocks). What tracemalloc sees is every
allocation through Python's allocators (objects, buffers, numpy arrays' data); what it
does not see (native code's ``malloc``, such as the middleware's) is the difference
between this total and the process's resident growth.
"""

import json
import os
from pathlib import Path
import runpy
import sys
import threading
import time
import tracemalloc


def _watch(out: Path, every: float) -> None:
    first = None
    t0 = time.monotonic()
    while True:
        time.sleep(every)
        snap = tracemalloc.take_snapshot().filter_traces(
            (tracemalloc.Filter(False, tracemalloc.__file__),))
        if first is None:
            first = snap
        top = snap.compare_to(first, 'lineno')[:15]
        current, peak = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        line = {
            't': round(time.monotonic() - t0, 1),
            'traced_mb': current / 1e6, 'peak_mb': peak / 1e6,
            'grew': [{'at': f'{s.traceback[0].filename}:{s.traceback[0].lineno}',
                      'mb': s.size_diff / 1e6, 'blocks': s.count_diff} for s in top],
        }
        with open(out / 'traced.jsonl', 'a') as f:
            f.write(json.dumps(line) + '\n')


def main() -> None:
    out, every, program = Path(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
    out.mkdir(parents=True, exist_ok=True)
    tracemalloc.start(1)
    threading.Thread(target=_watch, args=(out, every), daemon=True).start()
    sys.argv = [program, *sys.argv[4:]]
    os.environ.setdefault('PYTHONUNBUFFERED', '1')
    runpy.run_path(program, run_name='__main__')


if __name__ == '__main__':
    main()
