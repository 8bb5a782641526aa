"""Run the suite's ROS executables as processes, without importing ROS (for sma-experiment).

The core never imports rclpy; to measure the controller node's loop over ROS
the experiment starts the plant and the controller as processes of the sourced
workspace, found as ``ros2 run`` finds them (``<prefix>/lib/<package>/<exe>``
for each prefix of ``AMENT_PREFIX_PATH``), lets them run, stops them with
SIGINT and reads the timing log the controller wrote
(``timing_log`` parameter of ``sma_control/controller``).
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from ..processes import ExecutableNotFound, find_executable
from ..processes import stop as stop_process
from .loop_timing import loop_timing


def start(package: str, executable: str, args: Sequence[str], log: Path, environ=None):
    """Start an executable in its own process group, stdout and stderr to ``log``."""
    path = find_executable(package, executable, environ)
    handle = open(log, "w")
    proc = subprocess.Popen([str(path), *args], stdout=handle, stderr=subprocess.STDOUT,
                            env=dict(os.environ if environ is None else environ),
                            start_new_session=True)
    proc._sma_log = handle
    return proc


def stop(proc, timeout: float = 10.0) -> int:
    """Stop the process group (sma_core.processes.stop) and close its log; returns the status."""
    status = stop_process(proc, timeout)
    proc._sma_log.close()
    return status


def wait_for_text(path: Path, text: str, timeout: float, proc=None) -> bool:
    """Wait until the file holds ``text`` (False on timeout or if ``proc`` exits first)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists() and text in path.read_text(errors="replace"):
            return True
        if proc is not None and proc.poll() is not None:
            return False
        time.sleep(0.1)
    return False


def wait_for_file(path: Path, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists():
            return True
        time.sleep(0.05)
    return path.exists()


def read_timing_log(path: Path) -> dict:
    """The analysis (``loop_timing``) of a controller's timing log (npz)."""
    with np.load(path) as z:
        times = z["times_s"]
        period = float(z["period_s"])
        cpu = float(z["cpu_s"])
        wall = float(z["wall_s"])
        executor = str(z["executor"])
    result = loop_timing(times, period, cpu, wall)
    result["executor"] = executor
    return result


def controller_loop_timing(duration: float, out_dir: Path, executor: str, *,
                           controller_args: Sequence[str] = (), with_plant: bool = True,
                           startup_s: float = 3.0, environ=None) -> dict:
    """Run plant + controller for ``duration`` s and return the controller's loop timing."""
    out_dir.mkdir(parents=True, exist_ok=True)
    log = out_dir / f"timing_{executor}.npz"
    if log.exists():
        log.unlink()
    procs = []
    try:
        if with_plant:
            procs.append(start("sma_plant", "plant", ["--ros-args", "-p", "seed:=0"],
                               out_dir / f"plant_{executor}.log", environ))
        args = ["--ros-args", "-p", f"executor:={executor}", "-p", f"timing_log:={log}",
                "-p", f"timing_skip_s:={startup_s}", *controller_args]
        if not with_plant:  # no driver announces a rig: name the controller's model
            args[1:1] = ["-p", "rig:=default"]
        ctrl_log = out_dir / f"controller_{executor}.log"
        ctrl = start("sma_control", "controller", args, ctrl_log, environ)
        procs.append(ctrl)
        # start-up (imports, the phase law's compile) takes seconds, more on a loaded machine
        if not wait_for_text(ctrl_log, "control at", 120.0, ctrl):
            raise RuntimeError(f"the controller did not start; see {ctrl_log}")
        time.sleep(startup_s + duration)
    finally:
        for proc in reversed(procs):
            stop(proc)
    if not wait_for_file(log, 5.0):
        raise RuntimeError(f"the controller wrote no timing log {log}; see "
                           f"{out_dir / f'controller_{executor}.log'}")
    return read_timing_log(log)


__all__ = ["ExecutableNotFound", "controller_loop_timing", "find_executable", "read_timing_log",
           "start", "stop"]
