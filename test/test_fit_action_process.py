"""The recorder's ``~/fit`` as a ROS 2 action over real DDS (issue 12 item 4).

The recorder runs as a process; goals are sent by the ``fit`` client executable (an
rclpy ActionClient, as the README shows it) as processes of their own. A first goal
(the fastest the goal offers: ``mode fit``, a 4 s record) must send feedback with a
stage and k of N, succeed, and name a report directory holding report.json; a second
goal (a diagnosis, long enough to be cancelled mid-job), cancelled (SIGINT to its client, which asks the server to cancel) after its first
feedback, must end CANCELED within a few seconds and leave neither its report
directory nor a temporary directory; a goal sent while one runs is rejected; a recorder
stopped (SIGINT) during a goal ends it aborted, its worker pool gone with it. All in a
namespace (``-r __ns:=/left``: the action is ``/left/recorder/fit``, found by the client
under the same namespace; the plain ``/recorder/fit``: test_recorder_process).
The record is the suite's simulation: this test is about the action, not the fit's
findings (those are tested against independent data in src/test).
"""

import os
import re
import signal
import time

import pytest

pytestmark = pytest.mark.ros

#: A feedback line of the client: stage, [k/N,] (elapsed, time left): the line.
FEEDBACK = re.compile(r'^feedback (\S+)(?: (\d+)/(\d+))? \(([\d.]+) s, ([^)]*)\): (.*)$', re.M)


NS = ('-r', '__ns:=/left')


def _group_alive(pgid):
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def _fields(log):
    return dict(m.groups() for m in re.finditer(r'^(status|message|report_path|elapsed) (.*)$',
                                                log, re.M))


@pytest.fixture(scope='module')
def short_bag(tmp_path_factory):
    from sma_core.bag import write_bag
    from sma_core.identify.synthetic import simulated_record
    from sma_core.model import Model
    return write_bag(simulated_record(Model(), duration=4.0, seed=5),
                     tmp_path_factory.mktemp('fit_action') / 'short')


def test_fit_action_feedback_result_cancel_and_one_goal_at_a_time(start_executable, short_bag,
                                                                   tmp_path):
    import json
    recorder = start_executable('sma_identification', 'recorder', '--ros-args', *NS,
                                '-p', f"output_dir:={tmp_path / 'recs'}")
    recorder.wait_for_log(r'subscribed to', timeout=30)

    first = start_executable('sma_identification', 'fit', str(short_bag), '--mode', 'fit',
                             '--ros-args', *NS)
    assert first.wait(240) == 0, first.read_log()
    log = first.read_log()
    feedback = FEEDBACK.findall(log)
    batches = [f for f in feedback if f[2]]
    assert batches, log
    stage, done, total = batches[0][:3]
    assert stage == 'fit' and 1 <= int(done) <= int(total), batches
    assert [int(f[1]) for f in batches if f[0] == 'fit'] == list(range(1, int(total) + 1))
    assert any(f[0] == 'load' for f in feedback) and any(f[0] == 'report' for f in feedback)
    assert any(re.fullmatch(r'about \d+ s left', f[4]) for f in batches), batches
    elapsed = [float(f[3]) for f in feedback]
    assert elapsed == sorted(elapsed) and elapsed[-1] > 0
    result = _fields(log)
    assert result['status'] == 'SUCCEEDED', log
    report = short_bag.parent / 'short_fit'
    assert result['report_path'] == str(report)
    assert json.loads((report / 'report.json').read_text())['baseline']['parameters']

    out = tmp_path / 'cancelled_fit'
    # A diagnosis (every candidate refitted: tens of seconds), so the cancel lands mid-job: a
    # 4 s fit was over before the rejected client below had started (CI, a loaded machine).
    second = start_executable('sma_identification', 'fit', str(short_bag), '--mode', 'diagnose',
                              '--out-dir', str(out), '--ros-args', *NS)
    second.wait_for_log(r'(?m)^feedback ', timeout=120)
    # While it runs, a third goal is rejected (one fit at a time: it uses every core).
    third = start_executable('sma_identification', 'fit', str(short_bag), '--mode', 'fit',
                             '--out-dir', str(tmp_path / 'third_fit'), '--ros-args', *NS)
    assert third.wait(60) == 1, third.read_log()
    assert _fields(third.read_log())['status'] == 'REJECTED'
    t_cancel = time.monotonic()
    second.send_signal(signal.SIGINT)
    assert second.wait(30) == 1, second.read_log()
    took = time.monotonic() - t_cancel
    log2 = second.read_log()
    assert _fields(log2)['status'] == 'CANCELED', log2
    assert 'cancelled' in _fields(log2)['message'], log2
    print(f'cancel: the goal ended CANCELED {took:.1f} s after SIGINT to its client')
    assert took < 10.0, log2
    assert not out.exists() and not (tmp_path / 'third_fit').exists()
    assert not list(tmp_path.glob('.cancelled_fit.*')), 'a temporary directory is left'
    assert '/left/recorder/fit: cancel requested' in recorder.read_log()
    assert recorder.poll() is None, 'the recorder lives on after a cancel'

    # SIGINT to the recorder while a goal runs: the goal is stopped with its worker pool and
    # ends aborted (the client told why), the recorder exits 0 leaving no process of its
    # group, and nothing is written.
    out4 = tmp_path / 'shutdown_fit'
    fourth = start_executable('sma_identification', 'fit', str(short_bag), '--mode', 'diagnose',
                              '--out-dir', str(out4), '--timeout', '10', '--ros-args', *NS)
    fourth.wait_for_log(r'(?m)^feedback ', timeout=120)
    recorder.send_signal(signal.SIGINT)
    assert recorder.wait(30) == 0, recorder.read_log()
    deadline = time.monotonic() + 10
    while _group_alive(recorder.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _group_alive(recorder.pid), 'a worker of the pool outlived the recorder'
    assert fourth.wait(40) == 1, fourth.read_log()
    result = _fields(fourth.read_log())
    assert result['status'] == 'ABORTED', result
    assert result['message'].startswith('the node is shutting down: cancelled'), result
    assert not out4.exists() and not list(tmp_path.glob('.shutdown_fit.*'))
