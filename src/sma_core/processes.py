"""The workspace's executables as processes, found as ``ros2 run`` finds them, without ROS.

The core never imports rclpy. Tools that drive the nodes (``./sma bench``,
``sma-experiment loop-timing``) start them as processes: ``find_executable``
looks for ``<prefix>/lib/<package>/<executable>`` on ``AMENT_PREFIX_PATH`` in
order (what ros2run does through the ament index), and ``stop`` ends a
process group with SIGINT, then SIGTERM, then SIGKILL. On the receiving side
every node's ``main`` stops on ``stop_on_signals``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
from pathlib import Path


class ExecutableNotFound(LookupError):
    """No ``<prefix>/lib/<package>/<executable>`` on AMENT_PREFIX_PATH."""


def find_executable(package: str, executable: str, environ=None) -> Path:
    """The executable as ``ros2 run package executable`` would run it."""
    env = os.environ if environ is None else environ
    prefixes = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes:
        marker = Path(prefix, "share", "ament_index", "resource_index", "packages", package)
        path = Path(prefix, "lib", package, executable)
        if marker.is_file() and path.is_file() and os.access(path, os.X_OK):
            return path
    raise ExecutableNotFound(
        f"no executable '{executable}' of package '{package}' under AMENT_PREFIX_PATH "
        f"({', '.join(prefixes) or 'unset'}); source the workspace first: eval \"$(./sma env)\"")


def stop(proc: subprocess.Popen, timeout: float = 10.0) -> int:
    """SIGINT, then SIGTERM, then SIGKILL to the process group; returns the exit status."""
    for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            continue
    return proc.wait()


def stop_on_signals(signums=(signal.SIGINT, signal.SIGTERM)) -> threading.Event:
    """An event that SIGINT or SIGTERM sets: what a node's main loop checks to stop.

    Installed instead of rclpy's handlers (``rclpy.init(signal_handler_options=
    SignalHandlerOptions.NO)``): those raise KeyboardInterrupt at any bytecode of the
    main thread, also inside a callback's lock (the recorder then hung at shutdown,
    docs/faults.md), and a process started in a script's background, which inherits
    SIGINT ignored, still stops on it as under ``ros2 run``. Call from the main thread.
    """
    event = threading.Event()

    def on_signal(signum, frame):
        event.set()

    for signum in signums:
        signal.signal(signum, on_signal)
    return event
