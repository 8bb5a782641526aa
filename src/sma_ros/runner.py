"""``main`` of every node: rclpy without its signal handlers, a stop event, exit 2 on a refusal.

rclpy's own handlers raise KeyboardInterrupt at any bytecode of the main thread,
also inside a callback's lock (the recorder then hung at shutdown, docs/faults.md);
the nodes install ``sma_core.processes.stop_on_signals`` instead and return from
their loop when SIGINT or SIGTERM sets it. A node refused at start-up
(:class:`~sma_ros.parameters.ConfigurationError`, or any ValueError naming the bad
value) prints ``<name>: error: <reason>`` and exits with status 2, no traceback.
"""

from __future__ import annotations

import sys
import threading

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from sma_core.processes import stop_on_signals

EXIT_CONFIGURATION = 2


def run(make, name, *, args=None, loop=None, executor=None, finish=None) -> int:
    """Run a node until SIGINT/SIGTERM; returns the exit status.

    make(stop) -> node, or None (stopped before the node was ready: exit 0);
        ValueError (ConfigurationError) -> exit 2 with the reason.
    loop(node, stop): the node's own loop in the main thread (a DAQ tick), the
        executor spinning in a thread of its own; without it the executor spins in
        the main thread until ``stop`` is set.
    executor: callable(node) -> the executor to spin it (default: a SingleThreadedExecutor).
    finish(node): called first on the way out (cut the drive, finalise a bag).
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = stop_on_signals()
    try:
        node = make(stop)
    except ValueError as error:
        print(f'{name}: error: {error}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return EXIT_CONFIGURATION
    if node is None:
        rclpy.try_shutdown()
        return 0
    executor = executor(node) if executor is not None else SingleThreadedExecutor()
    executor.add_node(node)
    spinner = None
    try:
        if loop is not None:
            spinner = threading.Thread(target=_spin_quietly, args=(executor,),
                                       name=f'{name}-executor', daemon=True)
            spinner.start()
            loop(node, stop)
        else:
            while not stop.is_set() and rclpy.ok(context=node.context):
                executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    finally:
        if finish is not None:
            finish(node)
        executor.shutdown(timeout_sec=2.0)
        if spinner is not None:
            spinner.join(timeout=2.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _spin_quietly(executor) -> None:
    try:
        executor.spin()
    except ExternalShutdownException:
        pass
    except Exception:
        if rclpy.ok():
            raise
        # the context was shut down under this executor: the process is ending


def spin_in_thread(executor, name):
    """Spin ``executor`` in a thread of its own (a second node's); returns the thread."""
    thread = threading.Thread(target=_spin_quietly, args=(executor,), name=name)
    thread.start()
    return thread


__all__ = ['EXIT_CONFIGURATION', 'run', 'spin_in_thread']
