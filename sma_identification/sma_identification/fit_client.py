"""fit: send a goal to the recorder's ``~/fit`` action, print its feedback, Ctrl-C cancels.

    ros2 run sma_identification fit [PATH] [--mode fit|diagnose] [--effects a,b]
        [--rig RIG] [--out-dir DIR] [--action recorder/fit]

What ``ros2 action send_goal /recorder/fit sma_msgs/action/FitRecording "{...}"
--feedback`` does, with the feedback as one line each (stage, k of N, elapsed, time
left, the line) and SIGINT / SIGTERM asking the server to cancel the goal (it stops
the worker pool; nothing is written) instead of leaving it running. The action name
is relative (``recorder/fit`` under this node's namespace: ``-r __ns:=/left`` asks
``/left/recorder/fit``). Prints ``status <NAME>`` and the result's fields; exit 0 when
the goal succeeded, 1 otherwise (canceled, aborted, rejected: the message says why), 2
on a bad argument, no server, or a server gone before the goal ended.
"""

import argparse
import math
import os
import sys

import rclpy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from sma_core.fit_recording import MODES
from sma_core.processes import stop_on_signals
from sma_msgs.action import FitRecording
from sma_ros.actions import send_goal


def _parser():
    ap = argparse.ArgumentParser(prog='fit', description="Send a goal to the recorder's ~/fit "
                                 'action, print its feedback; Ctrl-C cancels the goal.')
    ap.add_argument('path', nargs='?', default='',
                    help="bag directory or CSV (default: the recorder's last finished recording)")
    ap.add_argument('--mode', choices=MODES, default='diagnose',
                    help='diagnose (fit, where it fails, the missing effect, the ladder; '
                    'default) or fit (the model of --effects only, no diagnosis: fastest)')
    ap.add_argument('--effects', default='', help='comma-separated effect ids of the model')
    ap.add_argument('--rig', default='', help="rig name or YAML (default: the recorder's "
                    "rig_file parameter, else the record's own)")
    ap.add_argument('--out-dir', default='', help='report directory (default: <path>_fit)')
    ap.add_argument('--action', default='recorder/fit',
                    help='the action (default: recorder/fit, relative to the namespace)')
    ap.add_argument('--timeout', type=float, default=30.0,
                    help='s to wait for the action server, and to wait for it to come back '
                    'when it is gone (default 30)')
    return ap


def _show(fb):
    left = 'time left unknown' if math.isnan(fb.remaining) else f'about {fb.remaining:.0f} s left'
    count = f' {fb.done}/{fb.total}' if fb.total else ''
    print(f'feedback {fb.stage or "-"}{count} ({fb.elapsed:.1f} s, {left}): {fb.message}',
          flush=True)


def main(args=None):
    argv = remove_ros_args(args if args is not None else sys.argv)[1:]
    opts = _parser().parse_args(argv)
    # paths as the user typed them, made absolute: the recorder may run in another directory
    absolute = (lambda p: os.path.abspath(p) if p else '')
    rig = absolute(opts.rig) if os.path.exists(opts.rig) else opts.rig
    goal = FitRecording.Goal(path=absolute(opts.path), rig=rig, out_dir=absolute(opts.out_dir),
                             mode=opts.mode, effects=[e for e in opts.effects.split(',') if e])
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = stop_on_signals()
    node = rclpy.create_node('fit_client')
    try:
        status, result = send_goal(node, FitRecording, opts.action, goal, on_feedback=_show,
                                   stop=stop, server_timeout=opts.timeout)
    except (TimeoutError, ConnectionError) as exc:
        print(f'fit: error: {exc}', file=sys.stderr, flush=True)
        return 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f'status {status}')
    if result is not None:
        print(f'message {result.message}')
        print(f'report_path {result.report_path}')
        print(f'elapsed {result.elapsed:.1f}', flush=True)
    return 0 if status == 'SUCCEEDED' else 1


if __name__ == '__main__':
    sys.exit(main())
