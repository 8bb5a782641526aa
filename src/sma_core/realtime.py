"""Real-time knobs of a loop process: CPU affinity, SCHED_FIFO, memory locking. ROS-free.

What a user of a real bench sets on the process that runs a 500 Hz loop (the
controller, a DAQ driver), each one optional and each reported:

- ``cpu_affinity``: the CPUs the process may run on (``os.sched_setaffinity``),
  e.g. one core kept for the loop with ``isolcpus`` on the kernel command line;
- ``fifo_priority``: 1..99 puts the process under ``SCHED_FIFO`` at that priority
  (``os.sched_setscheduler``, every thread it has and so every thread it makes:
  the middleware's threads deliver the samples the loop waits for): it preempts
  every normal process. Needs
  CAP_SYS_NICE or an ``rtprio`` limit (``/etc/security/limits.conf``); refused
  otherwise, with the reason, and the process runs on under SCHED_OTHER;
- ``lock_memory``: ``mlockall(MCL_CURRENT | MCL_FUTURE)`` (libc through ctypes:
  Python's ``os`` has no mlockall), so no page of the process is swapped out or
  faulted in lazily during the loop. Needs CAP_IPC_LOCK or a large enough
  ``memlock`` limit.

:func:`apply` never raises for a refusal the system makes: it returns a
:class:`Applied` saying what took effect and why the rest did not, for the
node to log; a value that is wrong in itself (a CPU that does not exist, a
priority outside 1..99) is a ValueError naming it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import dataclasses
import os
import threading
from collections.abc import Sequence

FIFO_PRIORITIES = (1, 99)
_MCL_CURRENT, _MCL_FUTURE = 1, 2


@dataclasses.dataclass
class Applied:
    """What :func:`apply` did: each knob's outcome as one line a person reads."""

    cpu_affinity: str = "not set"
    scheduler: str = "not set"
    memory: str = "not set"
    refused: list[str] = dataclasses.field(default_factory=list)

    def summary(self) -> str:
        return f"cpu affinity {self.cpu_affinity}; scheduler {self.scheduler}; memory {self.memory}"


def check(cpu_affinity: Sequence[int] = (), fifo_priority: int = 0) -> None:
    """ValueError naming a knob whose value is wrong in itself."""
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    n = os.cpu_count() or 1
    bad = [c for c in cpu_affinity if not 0 <= int(c) < n]
    if bad:
        raise ValueError(f"cpu_affinity {list(cpu_affinity)}: no CPU {bad} on this machine "
                         f"(CPUs 0..{n - 1}; this process may use {cpus})")
    lo, hi = FIFO_PRIORITIES
    if fifo_priority and not lo <= int(fifo_priority) <= hi:
        raise ValueError(f"fifo_priority {fifo_priority}: SCHED_FIFO priorities are {lo}..{hi} "
                         "(0 = leave the normal scheduler)")


def _threads() -> list[int]:
    """This process's thread ids (Linux: /proc/self/task), the calling thread first."""
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]
    own = threading.get_native_id()
    return [0] + [t for t in tids if t != own]


def _mlockall() -> str | None:
    """None when memory is locked, else the reason it is not."""
    name = ctypes.util.find_library("c")
    if name is None:
        return "no C library found for mlockall"
    libc = ctypes.CDLL(name, use_errno=True)
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        err = ctypes.get_errno()
        return f"mlockall refused: {os.strerror(err)} (needs CAP_IPC_LOCK or a memlock limit)"
    return None


def apply(cpu_affinity: Sequence[int] = (), fifo_priority: int = 0,
          lock_memory: bool = False) -> Applied:
    """Apply the knobs to this process (see the module docstring)."""
    check(cpu_affinity, fifo_priority)
    out = Applied()
    if cpu_affinity:
        cpus = sorted({int(c) for c in cpu_affinity})
        try:
            os.sched_setaffinity(0, cpus)
            out.cpu_affinity = f"CPUs {cpus}"
        except OSError as exc:
            out.cpu_affinity = "unchanged"
            out.refused.append(f"cpu_affinity {cpus}: {exc.strerror}")
    if fifo_priority:
        try:
            for tid in _threads():
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(int(fifo_priority)))
            out.scheduler = f"SCHED_FIFO priority {int(fifo_priority)}"
        except (OSError, AttributeError) as exc:
            out.scheduler = "SCHED_OTHER (unchanged)"
            reason = getattr(exc, "strerror", None) or str(exc)
            out.refused.append(f"fifo_priority {fifo_priority}: {reason} (needs CAP_SYS_NICE or "
                               "an rtprio limit)")
    if lock_memory:
        reason = _mlockall()
        if reason is None:
            out.memory = "locked (mlockall current and future)"
        else:
            out.memory = "not locked"
            out.refused.append(f"lock_memory: {reason}")
    return out


def current() -> dict:
    """The process's scheduler, priority and CPUs now (to report what is in force)."""
    policy = os.sched_getscheduler(0)
    names = {getattr(os, n): n for n in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH",
                                          "SCHED_IDLE") if hasattr(os, n)}
    return {"scheduler": names.get(policy, str(policy)),
            "priority": os.sched_getparam(0).sched_priority,
            "cpus": sorted(os.sched_getaffinity(0))}


__all__ = ["Applied", "FIFO_PRIORITIES", "apply", "check", "current"]
