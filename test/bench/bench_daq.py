"""DAQ driver rate and latency on each back-end, against the HIL bench, for 60 s.

    ./sma shell python test/bench/bench_daq.py [--seconds 60] [--rate 500] [--backends modbus,serial]
                                              [--realtime-priority 0] [--bench-priority 30]

For each back-end it starts ``sma-hil-bench`` (its device threads at SCHED_FIFO
``--bench-priority``: the simulated hardware must not be starved) and the
``daq_driver`` node (autostart, commands answered from this process so the
drive is enabled), reads /sma/sample for ``--seconds`` and prints:

- samples per second received, as a ratio to the rate asked;
- lost samples (sequence gaps) and the node's own late/dropped counts;
- latency from the device's sample instant to the published message, p50/p99/max
  (the node's figure from /diagnostics: the bench stamps its samples on this host's
  monotonic clock, ``clock: host_monotonic``, so it is exact, not an estimate);
- latency from the sample instant to its arrival here over DDS (stamp vs receive
  time on the system clock), p50/p99/max;
- the same driver loop without ROS (``sma_core.daq.driver.DaqDriver`` in this
  process, publish = append) as the in-process baseline, samples/s and p99.

Ratios and percentiles only: a loaded machine shows as a lower ratio and a long
tail, which is the point of measuring; nothing is asserted.
"""

import argparse
import collections
import dataclasses
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import threading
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
from sma_core.daq.channels import default_map_path  # noqa: E402
from sma_core.daq.channels import load_channel_map  # noqa: E402
from sma_core.daq.driver import DaqDriver  # noqa: E402
from sma_core.daq.hil_bench import BenchProcess  # noqa: E402
from sma_msgs.msg import DriveCommand  # noqa: E402
from sma_msgs.msg import Sample  # noqa: E402
from sma_ros.messages import stamp_to_ns  # noqa: E402
from sma_ros.polled import PolledSubscription  # noqa: E402
from sma_ros.profiles import COMMAND_QOS  # noqa: E402
from sma_ros.profiles import DIAGNOSTICS_QOS  # noqa: E402
from sma_ros.profiles import SAMPLE_QOS  # noqa: E402


def driver_command():
    try:
        import ros_executables
        return [ros_executables.executable_path('sma_plant', 'daq_driver')]
    except Exception:
        return [sys.executable, '-m', 'sma_plant.daq_driver_node']


def pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float('nan')


def over_dds(backend, bench, args, node):
    device = bench.modbus_port if backend == 'modbus' else bench.serial_path
    log = tempfile.NamedTemporaryFile(prefix=f'bench_daq_{backend}_', suffix='.log', delete=False)
    proc = subprocess.Popen(driver_command() + [
        '--ros-args', '-p', f'channel_map:=bench_{backend}', '-p', f'device:={device}',
        '-p', 'autostart:=true', '-p', f'rate_hz:={args.rate}', '-p', 'command_timeout:=5.0',
        '-p', f'realtime_priority:={args.realtime_priority}'],
        stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    samples = PolledSubscription(node, Sample, SAMPLE_TOPIC, SAMPLE_QOS)
    diags = PolledSubscription(node, DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
    pub = node.create_publisher(DriveCommand, COMMAND_TOPIC, COMMAND_QOS)
    try:
        deadline = time.monotonic() + 90
        while not samples.take_all():
            if time.monotonic() > deadline or proc.poll() is not None:
                print(f'  {backend}: no samples (driver log: {log.name})')
                return
            pub.publish(DriveCommand(u=0.5))
            time.sleep(0.01)
        seqs, arrival_lat = [], []
        last_diag = None
        t0 = time.monotonic()
        while time.monotonic() - t0 < args.seconds:
            got = samples.take_all()
            now_ns = time.time_ns()
            for arr in diags.take_all():
                last_diag = {s.name: {kv.key: kv.value for kv in s.values} for s in arr.status}
            if not got:
                time.sleep(2e-4)
                continue
            for s in got:
                seqs.append(s.sequence)
                arrival_lat.append((now_ns - stamp_to_ns(s.header.stamp)) * 1e-9)
            msg = DriveCommand(u=0.5)
            msg.header.stamp = got[-1].header.stamp
            pub.publish(msg)
        wall = time.monotonic() - t0
    finally:
        proc.send_signal(2)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        node.destroy_subscription(samples.subscription)
        node.destroy_subscription(diags.subscription)
        node.destroy_publisher(pub)
    seqs = np.asarray(seqs)
    lost = int(np.sum(np.clip(np.diff(seqs) - 1, 0, None))) if seqs.size > 1 else 0
    lat = np.asarray(arrival_lat) * 1e3
    print(f'  {backend} over DDS: {seqs.size / wall:.1f} samples/s received = '
          f'{seqs.size / wall / args.rate:.3f} x the rate asked; lost (sequence gaps) {lost}')
    if last_diag:
        t = last_diag.get('daq_driver: sampling', {})
        c = last_diag.get('daq_driver: connection', {})
        print(f"    node: achieved {t.get('rate_achieved_hz')} Hz, late {t.get('late_samples')}, "
              f"dropped {t.get('dropped_samples')}; device sample -> published: "
              f"p50 {t.get('latency_p50_ms')} ms, p99 {t.get('latency_p99_ms')} ms, "
              f"max {t.get('latency_max_ms')} ms (the node's last 5000 samples); "
              f"errors {c.get('errors')}, reconnects {c.get('reconnects')}, "
              f"realtime {c.get('realtime')}")
    print(f"    device sample -> received here: p50 {pct(lat, 50):.3f} ms, p99 {pct(lat, 99):.3f} ms, "
          f"max {lat.max() if lat.size else float('nan'):.3f} ms")


def in_process(backend, bench, args):
    cm = load_channel_map(default_map_path(f'bench_{backend}'))
    cm = dataclasses.replace(cm, device={**cm.device, 'port': bench.modbus_port if backend == 'modbus'
                                         else bench.serial_path})
    got = collections.deque(maxlen=10)
    drv = DaqDriver(cm, got.append, rate=args.rate, realtime_priority=args.realtime_priority)
    drv.configure()
    drv.activate()
    stop = threading.Event()

    def feed():
        while not stop.wait(1.0 / args.rate):
            drv.command(0.5)

    t = threading.Thread(target=feed, daemon=True)
    t.start()
    n0 = drv.stats.samples
    t0 = time.monotonic()
    time.sleep(min(args.seconds, 20.0))
    n = drv.stats.samples - n0
    wall = time.monotonic() - t0
    stop.set()
    t.join()
    lat = drv.stats.latency()
    drv.shutdown()
    print(f"  {backend} in process (no ROS): {n / wall:.1f} samples/s = {n / wall / args.rate:.3f} x; "
          f"device sample -> publish callback p50 {1e3 * lat['p50']:.3f} ms, "
          f"p99 {1e3 * lat['p99']:.3f} ms, max {1e3 * lat['max']:.3f} ms")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--seconds', type=float, default=60.0)
    p.add_argument('--rate', type=float, default=500.0)
    p.add_argument('--backends', default='modbus,serial')
    p.add_argument('--realtime-priority', type=int, default=0,
                   help="the driver's sampling thread SCHED_FIFO priority (0: normal)")
    p.add_argument('--bench-priority', type=int, default=30,
                   help="the HIL bench's device threads SCHED_FIFO priority")
    args = p.parse_args()
    print(f'DAQ driver at {args.rate:g} Hz for {args.seconds:g} s; load average '
          f'{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores at start')
    rclpy.init()
    node = rclpy.create_node('bench_daq')
    tmp = Path(tempfile.mkdtemp(prefix='bench_daq_'))
    try:
        for backend in args.backends.split(','):
            with BenchProcess(**{f'{backend}_map': f'bench_{backend}'}, serial_path=tmp / 'tty',
                              realtime_priority=args.bench_priority) as bench:
                over_dds(backend, bench, args, node)
                in_process(backend, bench, args)
    finally:
        node.destroy_node()
        rclpy.shutdown()
    print(f'load average {os.getloadavg()[0]:.2f} at the end')


if __name__ == '__main__':
    main()
