"""Both cores for the fitter: a process pool that holds the record once.

Every task is one simulation (a finite-difference column of a Jacobian, a
start of a multi-start, a candidate of the diagnosis). Workers are spawned
(never forked: the caller may be a ROS node with threads), receive the record
once at start-up, and keep the :class:`~sma_core.identify.problem.Data` built
from it; the compiled kernels come from numba's disk cache (``SMA_KERNEL_CACHE``
is inherited), so a worker is ready in about a second.

Models cross the process boundary as :func:`model_spec` (rig, effect specs,
parameter values): a user's effect class travels as ``"file.py:Class"``.
"""

from __future__ import annotations

import concurrent.futures as cf
import inspect
import multiprocessing
import os
from typing import Any, Callable, Iterable, Sequence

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


class Pool:
    """A pool of ``workers`` spawned processes holding one record.

    ``Pool(record, fraction, channels, workers=None)``; ``workers=None`` uses
    every core (``os.cpu_count()``); ``workers <= 1`` runs everything in this
    process (``map`` then calls the function in a loop). Use as a context
    manager, or call :meth:`close`.
    """

    def __init__(self, record, fraction: float = 0.7, channels: Sequence[str] | None = None,
                 workers: int | None = None):
        n = (os.cpu_count() or 1) if workers is None else int(workers)
        self.workers = max(1, n)
        self._args = (record, fraction, None if channels is None else tuple(channels))
        self._executor: cf.ProcessPoolExecutor | None = None

    @property
    def parallel(self) -> bool:
        return self.workers > 1

    def _ensure(self) -> cf.ProcessPoolExecutor:
        if self._executor is None:
            ctx = multiprocessing.get_context("spawn")
            self._executor = cf.ProcessPoolExecutor(self.workers, mp_context=ctx,
                                                    initializer=_init_worker, initargs=self._args)
        return self._executor

    def map(self, fn: Callable, items: Iterable) -> list:
        """``[fn(*item) for item in items]``, in the pool (order kept)."""
        items = list(items)
        if not self.parallel or len(items) <= 1:
            if "data" not in _WORKER or _WORKER.get("_args") is not self._args:
                _init_worker(*self._args)
                _WORKER["_args"] = self._args
            return [fn(*it) for it in items]
        ex = self._ensure()
        futures = [ex.submit(fn, *it) for it in items]
        return [f.result() for f in futures]

    def map_calls(self, calls: Sequence[tuple[Callable, tuple]]) -> list:
        """``[fn(*args) for fn, args in calls]``, in the pool (order kept)."""
        if not self.parallel or len(calls) <= 1:
            if "data" not in _WORKER or _WORKER.get("_args") is not self._args:
                _init_worker(*self._args)
                _WORKER["_args"] = self._args
            return [fn(*args) for fn, args in calls]
        ex = self._ensure()
        futures = [ex.submit(fn, *args) for fn, args in calls]
        return [f.result() for f in futures]

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None

    def __enter__(self) -> "Pool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["Pool", "effect_spec", "model_from_spec", "model_spec", "worker_data", "worker_model"]
