"""Run the suite's ROS executables as processes, without importing ROS (for sma-experiment).

The core never imports rclpy; to measure the controller node's loop over ROS
the experiment starts the plant, the controller and the recorder as processes of
the sourced workspace, found as ``ros2 run`` finds them (``<prefix>/lib/<package>/<exe>``
for each prefix of ``AMENT_PREFIX_PATH``), lets them run, and measures from the
outside, as a user would: the instants of the loop are the stamps of the
controller's state messages (one per period, stamped when it ran) in the bag the
recorder wrote (with the newest sample each period used), its CPU time is the
process's own (``/proc/<pid>/stat``), and the sample-to-command latency is what
the plant reports on /diagnostics (recorded in the same bag). The product nodes
carry no instrumentation beyond what a user reads anyway.
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..processes import ExecutableNotFound, find_executable
from ..processes import stop as stop_process
from .loop_timing import command_latency, loop_timing, sample_use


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


def cpu_seconds(pid: int) -> float:
    """CPU time (user + system) of a process so far, s (``/proc/<pid>/stat``)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _stamp_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def bag_states(bag: Path) -> dict:
    """The controller's state messages in a bag, in stamp order: ``times_s`` (the loop's
    instants), ``sample_sequence`` (the newest sample each used), ``safe_state``."""
    from ..bag import bag_messages
    rows = sorted((_stamp_s(m.header.stamp), int(m.sample_sequence), bool(m.safe_state))
                  for _, m in bag_messages(bag, lambda t: t.endswith("/sma/controller/state")))
    return {"times_s": np.array([r[0] for r in rows]),
            "sample_sequence": np.array([r[1] for r in rows], dtype=np.int64),
            "safe_state": np.array([r[2] for r in rows], dtype=bool)}


def drive_reports(bag: Path, suffix: str = ": drive") -> list[tuple[float, dict]]:
    """(stamp s, key-values) of every driver ``drive`` status on /diagnostics in a bag,
    in stamp order."""
    from ..bag import bag_messages
    out = [(_stamp_s(m.header.stamp), {kv.key: kv.value for kv in status.values})
           for _, m in bag_messages(bag, lambda t: t == "/diagnostics")
           for status in m.status if status.name.endswith(suffix)]
    out.sort(key=lambda r: r[0])
    return out


def controller_loop_timing(duration: float, out_dir: Path, executor: str, *,
                           controller_args: Sequence[str] = (), plant_args: Sequence[str] = (),
                           with_plant: bool = True,
                           startup_s: float = 3.0, environ=None) -> dict:
    """Run plant + controller (+ the recorder of its states) for ``duration`` s; the
    controller's loop timing (``loop_timing``), its instants kept in ``timing_<executor>.npz``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    bag = out_dir / f"states_{executor}"
    if bag.exists():
        import shutil
        shutil.rmtree(bag)
    procs = []
    try:
        if with_plant:
            procs.append(start("sma_plant", "plant", ["--ros-args", "-p", "seed:=0", *plant_args],
                               out_dir / f"plant_{executor}.log", environ))
        recorder_log = out_dir / f"recorder_{executor}.log"
        recorder = start("sma_identification", "recorder",
                         ["--ros-args", "-p", "autostart:=true", "-p", f"bag_path:={bag}",
                          "-p", "topics:=[sma/controller/state, /diagnostics]"], recorder_log,
                         environ)
        procs.append(recorder)
        args = ["--ros-args", "-p", f"executor:={executor}", *controller_args]
        if not with_plant:  # no driver announces a rig: name the controller's model
            args[1:1] = ["-p", "rig:=default"]
        ctrl_log = out_dir / f"controller_{executor}.log"
        ctrl = start("sma_control", "controller", args, ctrl_log, environ)
        procs.append(ctrl)
        # start-up (imports, the phase law's compile) takes seconds, more on a loaded machine
        if not wait_for_text(ctrl_log, "control at", 120.0, ctrl):
            raise RuntimeError(f"the controller did not start; see {ctrl_log}")
        time.sleep(startup_s)
        t0, cpu0 = time.time(), cpu_seconds(ctrl.pid)
        time.sleep(duration)
        t1, cpu1 = time.time(), cpu_seconds(ctrl.pid)
        if stop(recorder) != 0:
            raise RuntimeError(f"the recorder failed; see {recorder_log}")
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                stop(proc)
    states = bag_states(bag)
    run = (states["times_s"] >= t0) & (states["times_s"] <= t1)
    times = states["times_s"][run]
    period = 1.0 / 500.0
    for a, b in zip(controller_args[::2], controller_args[1::2]):
        if a == "-p" and b.startswith("rate_hz:="):
            period = 1.0 / float(b.split(":=", 1)[1])
    np.savez(out_dir / f"timing_{executor}.npz", times_s=times, period_s=period,
             cpu_s=cpu1 - cpu0, wall_s=t1 - t0, executor=executor,
             sample_sequence=states["sample_sequence"][run])
    result = loop_timing(times, period, cpu1 - cpu0, t1 - t0)
    result["executor"] = executor
    result["samples"] = sample_use(states["sample_sequence"][run], states["safe_state"][run])
    if with_plant:
        reports = drive_reports(bag)
        before = [kv for t, kv in reports if t < t0]
        result["command_latency"] = command_latency(before[-1] if before else {},
                                                    [kv for t, kv in reports if t0 <= t <= t1])
    return result


__all__ = ["ExecutableNotFound", "bag_states", "controller_loop_timing", "cpu_seconds",
           "drive_reports", "find_executable", "start", "stop"]
