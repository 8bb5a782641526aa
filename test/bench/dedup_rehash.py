"""When the recorder's duplicate filter rehashes its set: the 2 MB step of the soak.

    ./sma shell python test/bench/dedup_rehash.py [--minutes 30] [--rate 500]

``sma_core.recording.Recording`` drops a Sample delivered twice by keeping the bytes of the
last ``DEDUP_WINDOW`` samples in a deque and a set. This feeds the same two structures with
distinct keys at ``--rate`` per second, as the bag writer's thread does, and prints each
moment CPython's set rehashes its table in place (it does when the slots used and left by
removals reach 3/5 of the table: a new table is allocated while the old one is still held,
seen by tracemalloc as a peak of the old table's size). In the recorder those tables are
allocated by the writer thread, in its own glibc arena (an anonymous mapping): once glibc's
mmap threshold has risen to the table's size (after the first such table was unmapped), a
new table comes from that arena and the one it replaces stays there as free space.
Then, in a fresh process without tracemalloc, the same loop in a thread of its own, and
each step of the process's resident size (VmRSS) over 0.5 MiB, at the sample time it came.
"""

import argparse
import collections
import os
import subprocess
import sys
import threading
import tracemalloc

from sma_core.recording import DEDUP_WINDOW


def rss_mib() -> float:
    with open('/proc/self/status') as f:
        return next(int(ln.split()[1]) for ln in f if ln.startswith('VmRSS')) / 1024


def resident_steps(minutes: float, rate: float) -> None:
    """The filter's loop in a thread (as the bag writer's); print each step of VmRSS."""
    def loop():
        keys, window = set(), collections.deque()
        before = rss_mib()
        for k in range(int(minutes * 60 * rate)):
            key = os.urandom(16) + k.to_bytes(8, 'little')
            window.append(key)
            keys.add(key)
            if len(window) > DEDUP_WINDOW:
                keys.discard(window.popleft())
            if k % int(rate * 10) == 0:
                now = rss_mib()
                if abs(now - before) > 0.5:
                    print(f't <= {k / rate:7.1f} s: resident {before:.1f} -> {now:.1f} MiB',
                          flush=True)
                before = now
    th = threading.Thread(target=loop)
    th.start()
    th.join()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--minutes', type=float, default=30.0)
    ap.add_argument('--rate', type=float, default=500.0, help='samples per second')
    ap.add_argument('--resident', action='store_true', help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.resident:
        resident_steps(args.minutes, args.rate)
        return 0
    keys, window = set(), collections.deque()
    tracemalloc.start(1)
    print(f'window {DEDUP_WINDOW} samples ({DEDUP_WINDOW / args.rate:.0f} s at {args.rate:g} Hz)')
    last = 0
    for k in range(int(args.minutes * 60 * args.rate)):
        key = os.urandom(16) + k.to_bytes(8, 'little')
        window.append(key)
        keys.add(key)
        if len(window) > DEDUP_WINDOW:
            keys.discard(window.popleft())
        size = sys.getsizeof(keys)
        current, peak = tracemalloc.get_traced_memory()
        if size != last:
            print(f't = {k / args.rate:7.1f} s: the set grows to a {size / 2**20:.3f} MiB table')
            last = size
            tracemalloc.reset_peak()
        elif peak - current > size // 2:
            print(f't = {k / args.rate:7.1f} s: the set rehashes in place, a new {size / 2**20:.3f} '
                  'MiB table beside the old')
            tracemalloc.reset_peak()
    tracemalloc.stop()
    print('resident size of the same loop in a thread, a fresh process:', flush=True)
    return subprocess.call([sys.executable, __file__, '--resident', '--minutes',
                            str(args.minutes), '--rate', str(args.rate)])


if __name__ == '__main__':
    sys.exit(main())
