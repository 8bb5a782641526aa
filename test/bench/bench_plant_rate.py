"""The plant node's achieved publish rate and period jitter, over DDS, for 60 s.

    ./sma shell python test/bench/bench_plant_rate.py [--seconds 60] [--rate 500] [--reply]

Starts ``sma_plant/plant`` (real time) as a process on a ROS domain of its own
(localhost discovery), reads /sma/sample from this process for ``--seconds``
and prints: samples received / expected, the achieved rate (received per wall
second), lost samples (sequence gaps), whether stamps are exactly periodic, the
arrival-period jitter (p50/p99/max of |arrival period - 1/rate|), and the
plant's own wake-up lateness from /diagnostics. With ``--reply`` it answers
each sample with a command (as a controller would) and prints how many ticks
after a sample its answer was applied (1 = in time). Ratios only: a loaded
machine shows as jitter and late answers, which is the point of measuring.
"""

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tools'))
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 70))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
import rclpy  # noqa: E402
from sma_core.contract import COMMAND_TOPIC  # noqa: E402
from sma_core.contract import DIAGNOSTICS_TOPIC  # noqa: E402
from sma_core.contract import SAMPLE_TOPIC  # noqa: E402
from sma_msgs.msg import DriveCommand  # noqa: E402
from sma_msgs.msg import Sample  # noqa: E402
from sma_ros.messages import stamp_to_ns  # noqa: E402
from sma_ros.polled import PolledSubscription  # noqa: E402
from sma_ros.profiles import COMMAND_QOS  # noqa: E402
from sma_ros.profiles import DIAGNOSTICS_QOS  # noqa: E402
from sma_ros.profiles import SAMPLE_QOS  # noqa: E402


def plant_command():
    try:
        import ros_executables
        return [ros_executables.executable_path('sma_plant', 'plant')]
    except Exception:
        return [sys.executable, '-m', 'sma_plant.plant_node']


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--seconds', type=float, default=60.0)
    p.add_argument('--rate', type=float, default=500.0)
    p.add_argument('--reply', action='store_true', help='answer each sample with a command')
    args = p.parse_args()
    plant = subprocess.Popen(plant_command() + ['--ros-args', '-p', f'rate_hz:={args.rate}',
                                                '-p', 'command_timeout:=5.0'],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
    rclpy.init()
    node = rclpy.create_node('bench_plant_rate')
    samples = PolledSubscription(node, Sample, SAMPLE_TOPIC, SAMPLE_QOS)
    diags = PolledSubscription(node, DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
    pub = node.create_publisher(DriveCommand, COMMAND_TOPIC, COMMAND_QOS)
    try:
        t0 = time.monotonic()
        while not samples.take_all():
            if time.monotonic() - t0 > 90 or plant.poll() is not None:
                sys.exit('the plant did not publish within 90 s')
            time.sleep(0.01)
        seq, stamp, arrival, u_req = [], [], [], []
        sent = {}
        end = time.monotonic() + args.seconds
        last_diag = None
        while time.monotonic() < end:
            got = samples.take_all()
            now = time.monotonic()
            if not got:
                time.sleep(1e-4)
                continue
            for s in got:
                seq.append(s.sequence)
                stamp.append(stamp_to_ns(s.header.stamp))
                arrival.append(now)
                u_req.append(s.u_requested)
            if args.reply:
                msg = DriveCommand()
                msg.header.stamp = got[-1].header.stamp
                msg.u = 1.0 + 1e-6 * (got[-1].sequence % 1000000)
                sent[msg.u] = got[-1].sequence
                pub.publish(msg)
            for arr in diags.take_all():
                last_diag = arr
    finally:
        os.killpg(plant.pid, signal.SIGINT)
        plant.wait(10)
        node.destroy_node()
        rclpy.shutdown()
    seq = np.array(seq)
    stamp = np.array(stamp)
    arrival = np.array(arrival)
    expected = args.seconds * args.rate
    period = 1.0 / args.rate
    lost = int(np.sum(np.diff(seq) - 1))
    jitter = np.abs(np.diff(arrival) - period)
    print(f'received {seq.size} of {expected:.0f} expected in {args.seconds:g} s '
          f'({seq.size / expected:.4f}); achieved {seq.size / args.seconds:.1f} Hz '
          f'({seq.size / args.seconds / args.rate:.4f} of {args.rate:g} Hz)')
    print(f'lost (sequence gaps): {lost}; stamps exactly periodic: '
          f'{bool(np.all(np.diff(stamp) == round(1e9 / args.rate)))}')
    print(f'arrival period jitter |dt - {period * 1e3:g} ms|: p50 {np.percentile(jitter, 50) * 1e3:.3f} '
          f'ms, p99 {np.percentile(jitter, 99) * 1e3:.3f} ms, max {jitter.max() * 1e3:.3f} ms')
    if last_diag is not None:
        for st in last_diag.status:
            if st.name.endswith('sampling'):
                v = {kv.key: kv.value for kv in st.values}
                print(f"plant's last diagnostics window: {v['rate_achieved_hz']} Hz, wake-up "
                      f"lateness p99 {v['lateness_p99_ms']} ms, max {v['lateness_max_ms']} ms, "
                      f"late ticks so far {v['late_ticks']}")
    if args.reply:
        applied = {}
        for k, u in zip(seq, u_req):
            if u in sent and u not in applied:
                applied[u] = k - sent[u]
        delays = np.array(list(applied.values()))
        counts = {int(d): int(np.sum(delays == d)) for d in np.unique(delays)}
        print(f'answers applied after (ticks: count): {counts}; '
              f'in time (1 tick): {np.mean(delays == 1):.3f} of {delays.size}')


if __name__ == '__main__':
    main()
