"""Recorder soak (issue 6 item 3): long recording at 500 Hz, no drops, flat memory.

    ./sma shell python test/bench/bench_recorder_soak.py [--minutes 30] [--rate 500] [--out soak.json]

Starts the recorder and the test publisher as real processes on a domain of
their own (localhost discovery), samples the recorder's resident memory every
``--every`` s, stops the recorder with SIGINT, reads the bag back and counts.
Prints ratios (recorded / published, achieved rate / asked rate, memory slope)
and writes every figure to a JSON file. Asserts nothing on time; a loaded
machine slows the publisher's timer, which shows as a lower achieved rate.
"""

import argparse
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tools'))
sys.path.insert(0, str(ROOT / 'src'))


def rss_mb(pid: int) -> float:
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    return float('nan')


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--minutes', type=float, default=30.0)
    ap.add_argument('--rate', type=float, default=500.0)
    ap.add_argument('--every', type=float, default=10.0, help='memory sample period, s')
    ap.add_argument('--out', default='recorder_soak.json')
    args = ap.parse_args()
    # test/conftest.py claims a ROS domain no other test run on this machine holds
    # (a lock file per id) and sets ROS_DOMAIN_ID and localhost discovery.
    sys.path.insert(0, str(ROOT / 'test'))
    import numpy as np
    import ros_executables
    from sma_core.bag import read_bag

    import conftest  # noqa: F401

    env = dict(os.environ, PYTHONUNBUFFERED='1')
    print(f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}", flush=True)
    work = Path(tempfile.mkdtemp(prefix='sma_soak_'))
    bag = work / 'soak_bag'
    count = int(args.minutes * 60 * args.rate)
    rec_log = open(work / 'recorder.log', 'w')
    recorder = subprocess.Popen(
        [ros_executables.executable_path('sma_identification', 'recorder'), '--ros-args',
         '-p', 'autostart:=true', '-p', f'bag_path:={bag}', '-p', 'stats_period:=30.0'],
        env=env, stdout=rec_log, stderr=subprocess.STDOUT, start_new_session=True)
    time.sleep(3.0)
    t_start = time.monotonic()
    pub = subprocess.Popen([sys.executable, str(ROOT / 'test' / 'sample_publisher.py'),
                            '--count', str(count), '--rate', str(args.rate), '--linger', '3'],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    memory = []
    try:
        while pub.poll() is None:
            memory.append((time.monotonic() - t_start, rss_mb(recorder.pid)))
            time.sleep(args.every)
        out = pub.stdout.read()
    finally:
        if pub.poll() is None:
            pub.kill()
        recorder.send_signal(signal.SIGINT)
        try:
            recorder.wait(60)
        except subprocess.TimeoutExpired:
            recorder.kill()
        rec_log.close()
    m = re.search(r'published (\d+) (\d+) (\d+)', out)
    published, first_ns, last_ns = (int(g) for g in m.groups())
    rec = read_bag(bag, on_gap='split')
    seq = np.asarray(rec['sequence'], dtype=np.int64)
    recorded = len(rec)
    log = (work / 'recorder.log').read_text()
    dropped = re.findall(r'dropped (\d+)', log)
    t_mem = np.array([x for x, _ in memory])
    mb = np.array([y for _, y in memory])
    half = t_mem > t_mem[-1] / 2 if t_mem.size else np.array([], bool)
    slope = float(np.polyfit(t_mem[half] / 60.0, mb[half], 1)[0]) if half.sum() > 2 else float('nan')
    duration_s = (last_ns - first_ns) * 1e-9
    figures = {
        'minutes_asked': args.minutes, 'rate_asked_hz': args.rate,
        'published': published, 'recorded': recorded,
        'recorded_over_published': recorded / published,
        'every_sequence_once': bool(np.array_equal(seq, np.arange(published))),
        'dropped_by_recorder': int(dropped[-1]) if dropped else None,
        'publisher_rate_over_asked': (published / duration_s) / args.rate if duration_s > 0 else None,
        'segments': len(rec.segments),
        'rss_mb_first': float(mb[0]) if mb.size else None,
        'rss_mb_last': float(mb[-1]) if mb.size else None,
        'rss_mb_max': float(mb.max()) if mb.size else None,
        'rss_slope_mb_per_min_second_half': slope,
        'bag_bytes': sum(f.stat().st_size for f in bag.iterdir()),
        'bag': str(bag),
    }
    Path(args.out).write_text(json.dumps(figures, indent=2))
    for k, v in figures.items():
        print(f'{k}: {v}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
