"""Recording the real driver for 30 minutes (issue 6 item 3): every sample, flat memory.

    ./sma shell python test/bench/record_30min.py [--minutes 30] [--out record_30min.json]

Unlike ``bench_recorder_soak.py`` (the recorder alone, fed by a test publisher of
``/sma/sample`` only), this records the simulated plant itself in real time at
500 Hz, so the plant, DDS and the recorder share the machine as on a bench. By
default it records every topic the plant publishes (``--topics all``:
``/sma/sample``, the four standard-message mirrors and ``/diagnostics``, about
2 500 messages/s); ``--topics default`` takes the recorder's own default list. Every ``--every`` s it samples the
resident size of the plant and the recorder; at the end it stops the recorder
with SIGINT (finalise), reads the bag back and counts:

* ``/sma/sample`` in the bag against the plant's sequence numbers over the
  recording (first to last recorded: none may be missing), lost by sequence,
  and the recorder's own drop counter (its log's last stats line);
* every topic's message count against the sample count (one mirror message
  per sample, one /diagnostics per second);
* memory: first, last, max, slope over the second half (MB/min), per process;
  bag size and MB per minute.

Prints ratios and writes every figure to a JSON file; asserts nothing on time.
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
sys.path.insert(0, str(Path(__file__).resolve().parent))

from soak import rss_mb  # noqa: E402
from soak import slope_mb_per_min  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--minutes', type=float, default=30.0)
    ap.add_argument('--every', type=float, default=10.0, help='memory sample period, s')
    ap.add_argument('--out', default='record_30min.json')
    ap.add_argument('--topics', choices=('all', 'default'), default='all')
    ap.add_argument('--domain', type=int, default=(os.getpid() % 90) + 5)
    args = ap.parse_args()
    import numpy as np
    import ros_executables
    from sma_core.bag import bag_message_counts
    from sma_core.bag import read_bag

    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    work = Path(tempfile.mkdtemp(prefix='sma_record30_'))
    bag = work / 'bag'
    logs = {n: open(work / f'{n}.log', 'w') for n in ('plant', 'recorder')}

    def start(name, package, exe, *params):
        cmd = [ros_executables.executable_path(package, exe), '--ros-args']
        for p in params:
            cmd += ['-p', p]
        return subprocess.Popen(cmd, env=env, stdout=logs[name], stderr=subprocess.STDOUT,
                                start_new_session=True)

    load0 = os.getloadavg()
    plant = start('plant', 'sma_plant', 'plant')
    deadline = time.monotonic() + 120
    while 'publishing /sma/sample' not in (work / 'plant.log').read_text():
        if time.monotonic() > deadline or plant.poll() is not None:
            raise SystemExit(f'the plant did not start; logs in {work}')
        time.sleep(0.2)
    topics = [] if args.topics == 'default' else [
        'topics:=[/sma/sample,/sma/joint_states,/sma/load_cell,/sma/wire_a/temperature,'
        '/sma/wire_b/temperature,/diagnostics]']
    recorder = start('recorder', 'sma_identification', 'recorder', 'autostart:=true',
                     f'bag_path:={bag}', 'stats_period:=30.0', *topics)
    while 'recording to' not in (work / 'recorder.log').read_text():
        if time.monotonic() > deadline or recorder.poll() is not None:
            raise SystemExit(f'the recorder did not start; logs in {work}')
        time.sleep(0.2)
    t0 = time.monotonic()
    memory = {'plant': [], 'recorder': []}
    next_mem = 0.0
    try:
        while (elapsed := time.monotonic() - t0) < args.minutes * 60:
            for name, p in (('plant', plant), ('recorder', recorder)):
                if p.poll() is not None:
                    raise SystemExit(f'{name} exited with {p.returncode}; logs in {work}')
            if elapsed >= next_mem:
                memory['plant'].append((elapsed, rss_mb(plant.pid)))
                memory['recorder'].append((elapsed, rss_mb(recorder.pid)))
                next_mem += args.every
            time.sleep(0.5)
        ran = time.monotonic() - t0
    finally:
        recorder.send_signal(signal.SIGINT)
        rec_rc = recorder.wait(300)
        plant.send_signal(signal.SIGINT)
        plant.wait(30)
        for f in logs.values():
            f.close()
    rec = read_bag(bag, on_gap='split')
    seq = np.asarray(rec.extra['sequence'], dtype=np.int64)
    counts = bag_message_counts(bag)
    log = (work / 'recorder.log').read_text()
    dropped = re.findall(r'dropped (\d+)', log)
    size = sum(f.stat().st_size for f in bag.iterdir())
    n = len(rec)
    figures = {
        'minutes_asked': args.minutes, 'minutes_ran': round(ran / 60, 2), 'topics': args.topics,
        'samples_recorded': n,
        'sample_rate_over_500hz': n / (ran * 500.0),
        'plant_samples_in_the_recording': int(seq[-1] - seq[0] + 1),
        'recorded_over_published': n / float(seq[-1] - seq[0] + 1),
        'lost_by_sequence': rec.meta.get('lost_samples'),
        'dropped_by_recorder': int(dropped[-1]) if dropped else None,
        'topic_counts': counts,
        'topic_counts_over_samples': {k: v / n for k, v in counts.items()},
        'recorder_exit': rec_rc,
        'bag_mb': size / 1e6, 'bag_mb_per_minute': size / 1e6 / (ran / 60),
        'memory_mb': {k: {'first': v[0][1], 'last': v[-1][1], 'max': max(x for _, x in v),
                          'slope_mb_per_min_second_half': slope_mb_per_min(v), 'series': v}
                      for k, v in memory.items()},
        'load_average_start': load0, 'load_average_end': os.getloadavg(),
        'work': str(work),
    }
    Path(args.out).write_text(json.dumps(figures, indent=2))
    for k, v in figures.items():
        if k == 'memory_mb':
            for name, m in v.items():
                print(f"memory {name}: first {m['first']:.1f} MB, last {m['last']:.1f} MB, max "
                      f"{m['max']:.1f} MB, slope (2nd half) {m['slope_mb_per_min_second_half']:.3f} "
                      "MB/min")
        else:
            print(f'{k}: {v}')
    print(f'figures in {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
