"""A torque-mode controller process for the DAQ closed-loop tests (test-local).

``sma_core.control.Controller`` (the suite's FL/SMC laws, torque mode, sine
reference) wrapped as a minimal ROS node: it reads every /sma/sample, answers
the newest with a DriveCommand stamped with that sample's stamp (the contract),
and after ``--duration`` s of samples prints one JSON line with the tracking
error over the samples after ``--warmup``. Test-local because the suite's
controller node (sma_control/controller) was not there when the DAQ tests were
written; the law, estimators and input solve are the suite's own.

    python test/daq_loop_controller.py --rig rig.yaml --law smc --duration 14 --warmup 4
"""

import argparse
import json
import math
import sys
import time

import rclpy
from sma_core.contract import COMMAND_TOPIC
from sma_core.contract import SAMPLE_TOPIC
from sma_core.control import Controller
from sma_core.control import Reference
from sma_core.control.controller import Measurement
from sma_core.model import Model
from sma_core.rig import load_rig
from sma_msgs.msg import DriveCommand
from sma_msgs.msg import Sample
from sma_ros.messages import fill_command
from sma_ros.messages import stamp_to_ns
from sma_ros.polled import PolledSubscription
from sma_ros.profiles import COMMAND_QOS
from sma_ros.profiles import SAMPLE_QOS


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--rig', required=True)
    ap.add_argument('--law', default='smc', choices=['smc', 'fl'])
    ap.add_argument('--amplitude', type=float, default=0.0035)
    ap.add_argument('--frequency', type=float, default=0.25)
    ap.add_argument('--duration', type=float, default=14.0)
    ap.add_argument('--warmup', type=float, default=4.0)
    ap.add_argument('--rate', type=float, default=500.0, help="the driver's sample rate, Hz")
    ap.add_argument('--wait', type=float, default=60.0, help='longest wait for the first sample, s')
    args = ap.parse_args(argv)
    model = Model(load_rig(args.rig))
    ctl = Controller(model, law=args.law, mode='torque',
                     reference=Reference(kind='sine', amplitude=args.amplitude,
                                         frequency=args.frequency),
                     settings={'rate_hz': args.rate})
    rclpy.init()
    node = rclpy.create_node('daq_loop_controller')
    samples = PolledSubscription(node, Sample, SAMPLE_TOPIC, SAMPLE_QOS)
    pub = node.create_publisher(DriveCommand, COMMAND_TOPIC, COMMAND_QOS)
    t0_ns = None
    sq = 0.0
    n_err = 0
    n = cut = commands = 0
    max_gap = 0
    last_seq = None
    deadline = time.monotonic() + args.wait
    while True:
        got = samples.take_all()
        if not got:
            if t0_ns is None and time.monotonic() > deadline:
                print(json.dumps({'error': 'no sample'}), flush=True)
                return 1
            time.sleep(1e-4)
            continue
        for s in got:
            ns = stamp_to_ns(s.header.stamp)
            if t0_ns is None:
                t0_ns = ns
            t = (ns - t0_ns) * 1e-9
            ctl.observe(Measurement(t, s.theta, s.torque, s.temperature_a, s.temperature_b))
            if last_seq is not None:
                max_gap = max(max_gap, s.sequence - last_seq - 1)
            last_seq = s.sequence
        s = got[-1]
        t = (stamp_to_ns(s.header.stamp) - t0_ns) * 1e-9
        step = ctl.command(t)
        if not step.safe_state:
            stamp = stamp_to_ns(s.header.stamp)
            pub.publish(fill_command(DriveCommand(), step.u, stamp, s.sequence, stamp))
            commands += 1
        if t >= args.warmup:
            n += len(got)
            cut += sum(1 for x in got if x.safety != 0)
            if math.isfinite(step.error):
                sq += step.error ** 2
                n_err += 1
        if t >= args.duration:
            break
    print(json.dumps({'rms_error': math.sqrt(sq / max(n_err, 1)), 'samples': n,
                      'cut_samples': cut, 'commands': commands, 'errors_counted': n_err,
                      'max_sequence_gap': max_gap}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
