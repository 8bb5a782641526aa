"""Progress a person can follow, and a diagnosis that can be cancelled, leaving nothing behind."""

import io
import os
import threading
import time

import numpy as np
import pytest

from sma_core.identify.parallel import Cancelled, Pool, WorkerLost
from sma_core.identify.progress import Batch, Display, Progress, timed
from sma_core.record import Record


def _record(n=400, rate=500.0):
    t = np.arange(n) / rate
    rng = np.random.default_rng(0)
    u = np.where(np.sin(2 * np.pi * 1.0 * t) > 0, 2.0, -2.0)
    return Record(t, {"u": u, "theta": 0.1 * np.sin(2 * np.pi * t) + 1e-4 * rng.standard_normal(n)},
                  sources=["synthetic"])


def test_a_batch_counts_and_estimates_the_time_left():
    lines = []
    batch = Batch("candidates", 4, lines.append)
    for k in range(4):
        time.sleep(0.01)
        batch.step(f"candidate {k} done", candidate=f"c{k}")
    assert [ln.done for ln in lines] == [1, 2, 3, 4]
    assert all(ln.total == 4 and ln.stage == "candidates" for ln in lines)
    assert lines[0].remaining > 0 and lines[-1].remaining == 0
    assert "[candidates 2/4, about" in lines[1] and lines[1].candidate == "c1"


def test_timed_lines_keep_their_fields_and_stay_strings():
    got = []
    say = timed(got.append)
    say(Progress("screened x", stage="screening", done=1, total=3, remaining=2.0))
    say("a plain line")
    assert isinstance(got[0], str) and got[0].endswith("screened x")
    assert got[0].done == 1 and got[0].total == 3 and got[0].remaining == 2.0
    assert got[0].elapsed >= 0 and got[1].total is None


def test_display_plain_lines_when_not_a_terminal_and_a_bar_in_one():
    plain = io.StringIO()
    show = Display(plain, prefix="sma bench: ")
    Batch("candidates", 2, show).step("first")
    assert plain.getvalue().startswith("sma bench: first [candidates 1/2")
    assert "\r" not in plain.getvalue()
    tty = io.StringIO()
    show = Display(tty, bar=True)
    batch = Batch("candidates", 2, show)
    batch.step("one", candidate="a")
    batch.step("two", candidate="b")
    out = tty.getvalue()
    assert "one [candidates 1/2" in out and "2/2" in out and "candidates:" in out


def test_a_cancelled_pool_stops_its_workers_promptly():
    cancel = threading.Event()
    with Pool(_record(), workers=2, cancel=cancel) as pool:
        pool.map_calls([(time.sleep, (0.0,))] * 2)        # the workers are up
        threading.Timer(0.3, cancel.set).start()
        t0 = time.perf_counter()
        with pytest.raises(Cancelled):
            pool.map_calls([(time.sleep, (60.0,))] * 4)
        assert time.perf_counter() - t0 < 5.0
        assert pool._pool is None


def test_a_cancelled_diagnosis_writes_nothing(tmp_path):
    from sma_core.identify import api
    cancel = threading.Event()
    cancel.set()
    out = tmp_path / "report"
    with pytest.raises(Cancelled):
        api.diagnose(_record(1500), out, cancel=cancel, workers=2)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def _die():
    os._exit(3)


def test_a_worker_that_dies_raises_instead_of_hanging():
    with Pool(_record(), workers=2) as pool:
        pids = set(pool.map_calls([(os.getpid, ())] * 2))
        t0 = time.perf_counter()
        with pytest.raises(WorkerLost, match="died"):
            pool.map_calls([(_die, ())] + [(time.sleep, (0.2,))] * 3)
        assert time.perf_counter() - t0 < 30.0
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
