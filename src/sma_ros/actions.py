"""A long job of the core as a ROS 2 action: feedback from its progress, cancel as an Event.

:class:`JobServer` serves one action of a host node (the recorder's ``~/fit``): the
name is expanded by the host (``~/fit`` of ``/left/recorder`` is ``/left/recorder/fit``)
and served by a node of its own (``<host>_<job>``), spun by a MultiThreadedExecutor in a
thread of its own, its callbacks in a ReentrantCallbackGroup (as ros2/examples
rclpy/actions/minimal_action_server): a job lasting minutes stalls neither the host's
subscriptions nor the cancel requests of its own goal.

One goal at a time (a job uses every core): a goal arriving while one runs is
rejected, and the log says why. Subclasses implement ``run(goal, progress, cancel)``:
``progress(line)`` publishes a :class:`~sma_core.identify.progress.Progress` line as
feedback (:func:`fill_feedback`); ``cancel`` is a :class:`threading.Event` set by a cancel
request or by the node's shutdown, handed to the core, whose work stops and raises one
of ``cancelled`` (the goal then ends canceled). ``run`` returns the result message
(``success`` chooses succeeded or aborted); ``elapsed`` is filled here.

:func:`send_goal` is the other side (the ``fit`` client executable, the tests): a goal
sent, its feedback handed on, a cancel requested when ``stop`` is set (SIGINT), the final
status and result returned.
"""

import math
import threading
import time

from action_msgs.msg import GoalStatus
import rclpy
from rclpy.action import ActionClient
from rclpy.action import ActionServer
from rclpy.action import CancelResponse
from rclpy.action import GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node

from .runner import spin_in_thread


def fill_feedback(msg, line, elapsed):
    """Fill an action feedback with the fields of a progress line; returns it.

    ``msg`` has ``stage``, ``done``, ``total``, ``candidate``, ``elapsed`` (s),
    ``remaining`` (s; NaN when unknown) and ``message``; ``line`` is a
    :class:`~sma_core.identify.progress.Progress` or a plain str (no stage, 0 of 0);
    ``elapsed``: s since the goal started."""
    msg.stage = getattr(line, 'stage', '') or ''
    msg.done = int(getattr(line, 'done', None) or 0)
    msg.total = int(getattr(line, 'total', None) or 0)
    msg.candidate = getattr(line, 'candidate', None) or ''
    msg.elapsed = float(elapsed)
    remaining = getattr(line, 'remaining', None)
    msg.remaining = math.nan if remaining is None else float(remaining)
    msg.message = str(line)
    return msg


class JobServer(Node):
    """The action ``name`` of ``host`` (see the module docstring)."""

    #: Exceptions meaning the job saw its cancel and stopped (nothing written).
    cancelled = ()

    def __init__(self, host, action_type, name, job, **kwargs):
        super().__init__(f'{host.get_name()}_{job}', namespace=host.get_namespace(), **kwargs)
        self.host, self.action_type = host, action_type
        self.action_name = host.resolve_service_name(name, only_expand=True)
        self._lock = threading.Lock()
        self._goal = self._cancel = None
        self._idle = threading.Event()
        self._idle.set()
        self._closing = False
        self._server = ActionServer(self, action_type, self.action_name, self._execute,
                                    goal_callback=self._on_goal, cancel_callback=self._on_cancel,
                                    callback_group=ReentrantCallbackGroup())
        self._executor = MultiThreadedExecutor(num_threads=2)
        self._executor.add_node(self)
        self._thread = spin_in_thread(self._executor, f'{job}-action')

    def run(self, goal, progress, cancel):
        """The job: the result message of ``goal`` (see the module docstring)."""
        raise NotImplementedError

    def _on_goal(self, goal):
        with self._lock:
            if self._cancel is not None:
                self.get_logger().warning(f'{self.action_name}: a goal is running: the new '
                                          'goal is rejected (one at a time)')
                return GoalResponse.REJECT
            self._cancel = threading.Event()
            self._idle.clear()
        return GoalResponse.ACCEPT

    def _on_cancel(self, goal_handle):
        with self._lock:
            if self._cancel is None or (self._goal is not None and self._goal != goal_handle):
                return CancelResponse.REJECT
            self._cancel.set()
        self.get_logger().info(f'{self.action_name}: cancel requested')
        return CancelResponse.ACCEPT

    def _execute(self, goal_handle):
        with self._lock:
            self._goal, cancel = goal_handle, self._cancel
        t0 = time.monotonic()
        log = self.get_logger()

        def progress(line):
            log.info(str(line))
            goal_handle.publish_feedback(fill_feedback(self.action_type.Feedback(), line,
                                                       time.monotonic() - t0))
        try:
            try:
                result = self.run(goal_handle.request, progress, cancel)
                stopped = False
            except self.cancelled as exc:
                why = 'the node is shutting down: ' if self._closing else ''
                result = self.action_type.Result(success=False, message=f'{why}{exc}')
                stopped = True
            result.elapsed = time.monotonic() - t0
            if stopped and goal_handle.is_cancel_requested:
                goal_handle.canceled()
            elif result.success:
                goal_handle.succeed()
            else:
                goal_handle.abort()
            log.info(f'{self.action_name}: {result.message} ({result.elapsed:.1f} s)')
            return result
        finally:
            with self._lock:
                self._goal = self._cancel = None
                self._idle.set()

    def close(self, timeout=10.0):
        """Cancel a running goal and wait (``timeout`` s) until it has ended and its result
        could be sent, then stop the executor, join its thread, destroy the node."""
        with self._lock:
            self._closing = True
            if self._cancel is not None:
                self._cancel.set()
                running = True
            else:
                running = False
        if running and self._idle.wait(timeout):
            time.sleep(0.5)   # the executor answers the client's result request meanwhile
        self._executor.shutdown(timeout_sec=timeout)
        self._thread.join(timeout=10.0)
        self._server.destroy()
        self.destroy_node()


#: GoalStatus value -> its name (``SUCCEEDED``, ``CANCELED``, ``ABORTED``, ...).
STATUS_NAMES = {getattr(GoalStatus, n): n[len('STATUS_'):] for n in dir(GoalStatus)
                if n.startswith('STATUS_')}


def send_goal(node, action_type, name, goal, *, on_feedback=None, stop=None,
              server_timeout=30.0):
    """Send ``goal`` to the action ``name`` and spin ``node`` until it ends; (status name, result).

    ``on_feedback(feedback)`` gets each feedback message; when the :class:`threading.Event`
    ``stop`` is set, a cancel of the goal is requested (once) and the wait goes on until
    the server ends the goal. A goal the server rejects: ``('REJECTED', None)``.
    TimeoutError when no server answers within ``server_timeout`` s; ConnectionError when
    the server is gone that long before the goal ended."""
    client = ActionClient(node, action_type, name)
    try:
        if not client.wait_for_server(timeout_sec=server_timeout):
            raise TimeoutError(f'no action server {node.resolve_service_name(name)} '
                               f'within {server_timeout:g} s')
        callback = None if on_feedback is None else (lambda m: on_feedback(m.feedback))
        sent = client.send_goal_async(goal, feedback_callback=callback)
        rclpy.spin_until_future_complete(node, sent, timeout_sec=server_timeout)
        if not sent.done():
            raise TimeoutError(f'{node.resolve_service_name(name)} did not answer the goal '
                               f'within {server_timeout:g} s')
        handle = sent.result()
        if not handle.accepted:
            return 'REJECTED', None
        done = handle.get_result_async()
        cancelling = False
        seen = time.monotonic()
        while not done.done():
            rclpy.spin_once(node, timeout_sec=0.1)
            if stop is not None and stop.is_set() and not cancelling:
                node.get_logger().info('cancel requested')
                handle.cancel_goal_async()
                cancelling = True
            if client.server_is_ready():
                seen = time.monotonic()
            elif time.monotonic() - seen > server_timeout:
                raise ConnectionError(f'the action server {node.resolve_service_name(name)} '
                                      f'went away ({server_timeout:g} s without it) before '
                                      'the goal ended')
        answer = done.result()
        return STATUS_NAMES.get(answer.status, str(answer.status)), answer.result
    finally:
        client.destroy()


__all__ = ['JobServer', 'STATUS_NAMES', 'fill_feedback', 'send_goal']
