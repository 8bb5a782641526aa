"""The real-time knobs (sma_core.realtime), each applied in a child process of its own
(never to the test process), and checked by asking the kernel what is in force."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sma_core import realtime

SRC = str(Path(__file__).resolve().parents[1])
CHILD = """
import json, os, sys
sys.path.insert(0, {src!r})
from sma_core import realtime
a = realtime.apply(cpu_affinity={cpus!r}, fifo_priority={prio!r}, lock_memory={lock!r})
vm = dict(l.split(':', 1) for l in open('/proc/self/status').read().splitlines() if ':' in l)
print(json.dumps({{"applied": a.__dict__, "now": realtime.current(),
                  "locked_kb": int(vm.get('VmLck', '0 kB').split()[0])}}))
"""


def _child(cpus=(), prio=0, lock=False):
    out = subprocess.run([sys.executable, "-c", CHILD.format(src=SRC, cpus=list(cpus), prio=prio,
                                                             lock=lock)],
                         capture_output=True, text=True, timeout=60, check=True)
    return json.loads(out.stdout)


def test_cpu_affinity_is_in_force():
    cpu = sorted(os.sched_getaffinity(0))[-1]
    r = _child(cpus=[cpu])
    assert r["now"]["cpus"] == [cpu]
    assert r["applied"]["cpu_affinity"] == f"CPUs [{cpu}]"


def test_fifo_priority_in_force_or_refused_with_the_reason():
    r = _child(prio=5)
    if r["applied"]["refused"]:
        assert "fifo_priority 5" in r["applied"]["refused"][0]
        assert r["now"]["scheduler"] == "SCHED_OTHER"
    else:
        assert r["now"] == dict(r["now"], scheduler="SCHED_FIFO", priority=5)


def test_lock_memory_in_force_or_refused_with_the_reason():
    r = _child(lock=True)
    if r["applied"]["refused"]:
        assert "lock_memory" in r["applied"]["refused"][0]
    else:
        assert r["locked_kb"] > 1000, "every page of the interpreter is locked"


def test_wrong_values_are_refused_naming_them():
    with pytest.raises(ValueError, match="no CPU"):
        realtime.check(cpu_affinity=[(os.cpu_count() or 1) + 3])
    with pytest.raises(ValueError, match="1..99"):
        realtime.check(fifo_priority=120)


THREADS = """
import json, os, sys, threading
sys.path.insert(0, {src!r})
from sma_core import realtime
started, stop = threading.Event(), threading.Event()
def idle():
    started.set()
    stop.wait()
t = threading.Thread(target=idle)
t.start()
started.wait()
a = realtime.apply(fifo_priority=3)
names = {{os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO"}}
print(json.dumps({{"refused": a.refused, "thread": names.get(os.sched_getscheduler(t.native_id)),
                  "priority": os.sched_getparam(t.native_id).sched_priority}}))
stop.set()
"""


def test_fifo_priority_covers_the_threads_the_process_has():
    """The middleware's threads (started before the knob is applied) deliver the samples the
    loop waits on: they get the priority too."""
    out = subprocess.run([sys.executable, "-c", THREADS.format(src=SRC)], capture_output=True,
                         text=True, timeout=60, check=True)
    r = json.loads(out.stdout)
    if r["refused"]:
        assert "fifo_priority 3" in r["refused"][0]
        assert r["thread"] == "SCHED_OTHER"
    else:
        assert (r["thread"], r["priority"]) == ("SCHED_FIFO", 3)
