"""Both cores for the fitter: a process pool that holds the record once.

Every task is one simulation (a finite-difference column of a Jacobian, a
start of a multi-start, a candidate of the diagnosis). Workers are forked from
multiprocessing's fork server, never from the caller (which may be a ROS node with
threads): a single-threaded process started once per caller, which has imported the
fitter (:data:`PRELOAD`), so a pool after the first is up in tens of milliseconds
instead of the seconds a spawned worker takes to import numpy, scipy and numba.
Each worker receives the record once at start-up and keeps the
:class:`~sma_core.identify.problem.Data` built from it; the compiled kernels come
from numba's disk cache (``SMA_KERNEL_CACHE`` is inherited).

Models cross the process boundary as :func:`model_spec` (rig, effect specs,
parameter values): a user's effect class travels as ``"file.py:Class"``.

Results come back as each task finishes (:meth:`Pool.imap_calls`), so a caller
can report a candidate as soon as its refit is done. A pool given a ``cancel``
(a :class:`threading.Event`, or any callable returning True to stop) checks it
while it waits: once set, the worker processes are terminated at once
(each worker reports its process id; they get SIGTERM) and :class:`Cancelled` is raised, so the
caller stops before writing anything.

The same pool runs on a Dask distributed cluster when given an ``engine``
(:class:`DaskEngine`: a ``LocalCluster`` of worker processes on this machine, or
a running scheduler's address for a real cluster): the record is scattered to
every worker once (``Client.scatter(broadcast=True)``), each worker builds its
``Data`` once per record, and every task goes through the same
:meth:`Pool.imap_calls` as on the local pool. Several pools (one per record of a
batch, :mod:`sma_core.identify.batch`) share one engine. On a cluster a cancel
drops the pool's queued tasks; a task already running finishes (one simulation).
"""

from __future__ import annotations

import concurrent.futures
import inspect
import multiprocessing
import os
import signal
import threading
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from ..effects import EFFECTS
from ..model import Model

_WORKER: dict[str, Any] = {}


def effect_spec(effect) -> str | None:
    """How a worker process can rebuild an effect: its id, ``module:Class`` or ``file.py:Class``."""
    cls = type(effect)
    if EFFECTS.get(cls.name) is cls:
        return cls.name
    module = cls.__module__
    if module and not module.startswith("sma_user_effect_") and module != "__main__":
        return f"{module}:{cls.__qualname__}"
    try:
        return f"{inspect.getfile(cls)}:{cls.__qualname__}"
    except (TypeError, OSError):
        return None


def model_spec(model: Model) -> tuple | None:
    """A picklable description of a model (None when an effect cannot be rebuilt elsewhere)."""
    specs = [effect_spec(e) for e in model.effects]
    if any(s is None for s in specs):
        return None
    return (model.rig, tuple(specs), tuple(model.values.tolist()))


def model_from_spec(spec: tuple) -> Model:
    rig, effects, values = spec
    m = Model(rig, list(effects))
    return m.with_vector(values)


def _init_worker(record, fraction, channels) -> None:
    from .problem import Data
    _WORKER["data"] = Data(record, fraction, channels)
    _WORKER["models"] = {}


def worker_data():
    """The Data of this worker (in a worker process) or None."""
    return _WORKER.get("data")


def worker_model(spec: tuple) -> Model:
    """A model rebuilt from its spec, cached per worker."""
    cache = _WORKER.setdefault("models", {})
    key = (repr(spec[0]), spec[1], spec[2])
    m = cache.get(key)
    if m is None:
        if len(cache) > 64:
            cache.clear()
        m = model_from_spec(spec)
        cache[key] = m
    return m


class Cancelled(RuntimeError):
    """The work was cancelled while it ran (the pool's cancel was set); nothing was written."""


class WorkerLost(RuntimeError):
    """A worker process died while tasks were running (killed, out of memory, a crash)."""


#: How often a waiting pool looks at its cancel, s.
CANCEL_POLL = 0.05


def _init_reporting_worker(pids, record, fraction, channels) -> None:
    pids.put(os.getpid())
    _init_worker(record, fraction, channels)


#: Modules the fork server imports before it forks any worker: the tasks' own.
PRELOAD = ("sma_core.identify.problem", "sma_core.identify.fit", "sma_core.identify.diagnose",
           "sma_core.identify.discovery", "sma_core.identify.design")

#: Records whose Data a cluster worker keeps at once (the pools of a batch in flight).
CLUSTER_RECORDS = 8


def _cluster_call(token: str, payload: tuple, fn: Callable, args: tuple):
    """One task on a cluster worker: ``fn(*args)`` with the Data of the record ``token``
    (built from the scattered ``payload`` the first time this worker sees it)."""
    from .problem import Data
    datas = _WORKER.setdefault("datas", {})
    if token not in datas:
        while len(datas) >= CLUSTER_RECORDS:
            datas.pop(next(iter(datas)))
        datas[token] = Data(*payload)
    _WORKER["data"] = datas[token]
    return fn(*args)


class DaskEngine:
    """A Dask distributed cluster for the fitter's tasks.

    ``DaskEngine()`` starts a ``LocalCluster`` of ``workers`` processes (default: every
    core), one thread each, on this machine; ``DaskEngine(address)`` connects to a running
    scheduler (``"tcp://host:8786"``) whose workers can import ``sma_core`` (and any user
    effect file, at the same path); one that does not answer within ``timeout`` s is a
    :class:`ConnectionError`. Use as a context manager, or call :meth:`close`; give
    it to :class:`Pool` (``engine=``) or to :func:`sma_core.identify.batch.diagnose_batch`.
    """

    def __init__(self, address: str | None = None, workers: int | None = None, *,
                 timeout: float = 30.0):
        from distributed import Client, LocalCluster
        self._cluster = None
        if address is None:
            n = max(1, (os.cpu_count() or 1) if workers is None else int(workers))
            self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                         dashboard_address=None, host="127.0.0.1")
            self.client = Client(self._cluster)
            return
        try:
            self.client = Client(address, timeout=timeout)
        except (OSError, TimeoutError, ValueError) as error:
            raise ConnectionError(f"no Dask scheduler at {address} (waited {timeout:g} s): "
                                  f"{error}") from None

    @property
    def workers(self) -> int:
        """Worker processes the scheduler knows now."""
        return max(1, len(self.client.scheduler_info(n_workers=-1)["workers"]))

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __enter__(self) -> DaskEngine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _ClusterExecutor:
    """``submit`` / ``shutdown`` of :class:`concurrent.futures.Executor` on a Dask client, one
    record's worth: each task is :func:`_cluster_call` with the record's scattered payload,
    each returns a :class:`concurrent.futures.Future` (so :meth:`Pool.imap_calls` waits on it
    as on the local pool's), and a task's result leaves the cluster once taken (the executor
    keeps only the tasks still running; distributed's own ``ClientExecutor`` keeps them all)."""

    def __init__(self, client, payload: tuple):
        self.client = client
        self.token = uuid.uuid4().hex
        [self.payload] = client.scatter([payload], broadcast=True, hash=False)
        self._live: set = set()
        self._lock = threading.Lock()

    def submit(self, fn: Callable, *args) -> concurrent.futures.Future:
        from distributed.scheduler import KilledWorker
        out: concurrent.futures.Future = concurrent.futures.Future()
        task = self.client.submit(_cluster_call, self.token, self.payload, fn, args, pure=False)
        with self._lock:
            self._live.add(task)

        def done(task) -> None:
            with self._lock:
                self._live.discard(task)
            if task.cancelled():
                out.cancel()
                out.set_running_or_notify_cancel()
                return
            try:
                out.set_result(task.result())
            except KilledWorker as error:
                out.set_exception(WorkerLost(f"a cluster worker died running a task: {error}"))
            except BaseException as error:
                out.set_exception(error)

        task.add_done_callback(done)
        return out

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        with self._lock:
            live = list(self._live)
        if cancel_futures and live:
            self.client.cancel(live)
        elif wait and live:
            from distributed import wait as wait_all
            wait_all(live)
        self.payload.release()


class Pool:
    """A pool of ``workers`` processes (from the fork server) holding one record.

    ``Pool(record, fraction, channels, workers=None, cancel=None, engine=None)``;
    ``workers=None`` uses every core (``os.cpu_count()``); ``workers <= 1`` runs everything
    in this process (``map`` then calls the function in a loop). ``cancel``: a
    :class:`threading.Event` or a callable returning True when the work must
    stop (see the module docstring). ``engine``: a :class:`DaskEngine` whose cluster runs
    the tasks instead (``workers`` is then the cluster's). Use as a context manager, or
    call :meth:`close`.

    Built on :class:`concurrent.futures.ProcessPoolExecutor`: a worker that dies
    breaks the pool and the waiting call raises :class:`WorkerLost` (a lost task is
    never waited for). Each worker reports its process id when it starts, so
    :meth:`terminate` can stop running tasks at once.
    """

    def __init__(self, record, fraction: float = 0.7, channels: Sequence[str] | None = None,
                 workers: int | None = None, *, cancel: threading.Event | Callable[[], bool] | None = None,
                 engine: DaskEngine | None = None):
        self.engine = engine
        if engine is not None:
            workers = engine.workers
        n = (os.cpu_count() or 1) if workers is None else int(workers)
        self.workers = max(1, n)
        self._args = (record, fraction, None if channels is None else tuple(channels))
        self._pool = None
        self._pids = None
        self._cancel = cancel

    @property
    def parallel(self) -> bool:
        """True when the tasks run in other processes (a cluster's always: this process's
        ``Data`` belongs to no one record while a batch's pools share it)."""
        return self.engine is not None or self.workers > 1

    def cancelled(self) -> bool:
        """True once the cancel is set."""
        c = self._cancel
        if c is None:
            return False
        return bool(c.is_set() if isinstance(c, threading.Event) else c())

    def check(self) -> None:
        """Raise :class:`Cancelled` (after stopping the workers) when the cancel is set."""
        if self.cancelled():
            self.terminate()
            raise Cancelled("cancelled: the worker pool was stopped; nothing was written")

    def _ensure(self) -> ProcessPoolExecutor | _ClusterExecutor:
        if self._pool is None and self.engine is not None:
            self._pool = _ClusterExecutor(self.engine.client, self._args)
        elif self._pool is None:
            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload(list(PRELOAD))     # read when the server starts
            self._pids = ctx.SimpleQueue()
            self._pool = ProcessPoolExecutor(self.workers, mp_context=ctx,
                                             initializer=_init_reporting_worker,
                                             initargs=(self._pids, *self._args))
        return self._pool

    def _local(self) -> None:
        if "data" not in _WORKER or _WORKER.get("_args") is not self._args:
            _init_worker(*self._args)
            _WORKER["_args"] = self._args

    def imap_calls(self, calls: Sequence[tuple[Callable, tuple]]) -> Iterator[tuple[int, Any]]:
        """``(k, fn(*args))`` for each ``calls[k] = (fn, args)``, in the order they finish."""
        calls = list(calls)
        if not self.parallel or (len(calls) <= 1 and self.engine is None):
            self._local()
            for k, (fn, args) in enumerate(calls):
                self.check()
                yield k, fn(*args)
            return
        self.check()
        pool = self._ensure()
        try:
            pending = {pool.submit(fn, *args): k for k, (fn, args) in enumerate(calls)}
        except BrokenProcessPool as error:
            self.terminate()
            raise WorkerLost(f"a worker process of the fitter died: {error}") from None
        while pending:
            self.check()
            finished, _ = wait(pending, timeout=CANCEL_POLL, return_when=FIRST_COMPLETED)
            for future in finished:
                k = pending.pop(future)
                try:
                    result = future.result()
                except BrokenProcessPool as error:
                    self.terminate()
                    raise WorkerLost(f"a worker process of the fitter died: {error}") from None
                except WorkerLost:
                    self.terminate()
                    raise
                yield k, result

    def map_calls(self, calls: Sequence[tuple[Callable, tuple]]) -> list:
        """``[fn(*args) for fn, args in calls]``, in the pool (order kept)."""
        calls = list(calls)
        out: list = [None] * len(calls)
        for k, result in self.imap_calls(calls):
            out[k] = result
        return out

    def map(self, fn: Callable, items: Iterable) -> list:
        """``[fn(*item) for item in items]``, in the pool (order kept)."""
        return self.map_calls([(fn, tuple(it)) for it in items])

    def _worker_pids(self) -> list[int]:
        pids = []
        while self._pids is not None and not self._pids.empty():
            pids.append(self._pids.get())
        return pids

    def terminate(self) -> None:
        """Stop the worker processes now (running tasks are abandoned); on a cluster, cancel
        this pool's tasks (the workers serve others too)."""
        if self._pool is not None:
            for pid in self._worker_pids():
                try:
                    os.kill(pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
            # One shutdown that waits: a first one with wait=False would drop the executor's
            # manager thread, and the killed workers would stay unreaped.
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
            self._pids = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
            self._pids = None

    def __enter__(self) -> Pool:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is not None:
            self.terminate()
        else:
            self.close()


__all__ = ["Cancelled", "DaskEngine", "Pool", "WorkerLost", "effect_spec", "model_from_spec", "model_spec", "worker_data",
           "worker_model"]
