"""An archive of records diagnosed in one command, on a Dask cluster or the local pool.

``diagnose_batch(records, out_dir, rig=None, progress=None, engine="dask")`` diagnoses
each record on its own (what :func:`sma_core.identify.api.diagnose` does with one) and
writes ``out_dir/<record>/`` (a report directory each) and ``out_dir/batch.json`` (per
record: status, seconds, verdict, held-out fit % of the baseline and of the last rung),
all at once (:func:`sma_core.files.atomic_directory`): a batch that fails or is cancelled
leaves nothing.

Every record is loaded and checked before any work (:func:`sma_core.identify.api.check`),
so a refused one names its file in a second and nothing runs. Then:

* ``engine="dask"`` (default): the records' diagnoses run in threads of this process,
  ``at_once`` at a time (default: one per cluster worker), and every simulation task of
  every record (Jacobian columns, multi-starts, candidate refits) runs on one
  :class:`~sma_core.identify.parallel.DaskEngine`: a ``LocalCluster`` of ``workers``
  processes, or the scheduler at ``scheduler`` (``"tcp://host:8786"``). Each record's
  tasks go through the same :class:`~sma_core.identify.parallel.Pool` as on one machine.
* ``engine="processes"``: the records one after another on the local process pool of
  ``workers`` (the single-machine way; ``test/bench/bench_batch.py`` sets the two side by
  side).

A record whose diagnosis fails (not its input: a worker lost, a numerical failure) is
reported as failed in ``batch.json`` with its error, and the others go on.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from ..files import atomic_directory, replaceable_output
from ..record import load_record
from ..rig import Rig, load_rig
from . import api
from .parallel import Cancelled, DaskEngine

ENGINES = ("dask", "processes")

Progress = Callable[[str], None]


def record_names(records: Sequence) -> list[str]:
    """One directory name per record: its file's stem (a bag: its directory's name), made
    unique with ``-2``, ``-3``... in the order given."""
    names: list[str] = []
    for r in records:
        first = Path(r if not isinstance(r, (list, tuple)) else r[0])
        base = first.stem if first.suffix else first.name
        name, k = base or "record", 2
        while name in names:
            name, k = f"{base}-{k}", k + 1
        names.append(name)
    return names


def _summary(name: str, report: dict | None, seconds: float, error: str | None) -> dict:
    if report is None:
        return {"record": name, "status": "failed", "error": error, "seconds": seconds}
    ladder = report.get("ladder") or []
    v = report.get("verdict", {})
    return {"record": name, "status": "ok", "seconds": seconds,
            "missing_effect": v.get("missing_effect"), "confidence": v.get("confidence"),
            "not_in_catalogue": bool(v.get("not_in_catalogue")),
            "added": [s["added"] for s in ladder if s.get("added")],
            "baseline_fit_percent": report.get("baseline", {}).get("fit_percent", {}),
            "final_fit_percent": ladder[-1].get("fit_percent") if ladder else None,
            "report": f"{name}/report.json"}


def diagnose_batch(records: Sequence, out_dir, rig=None, progress: Progress | None = None, *,
                   engine: str = "dask", scheduler: str | None = None,
                   workers: int | None = None, at_once: int | None = None,
                   on_gap: str = "refuse", cancel: threading.Event | None = None,
                   scheduler_timeout: float = 30.0, **kw) -> dict:
    """Diagnose every record of ``records`` on its own; returns the ``batch.json`` dict.

    ``records``: paths (CSV, bag directory; a list of paths is one record of several
    files). ``rig``: a :class:`~sma_core.rig.Rig` or a rig YAML path for all (default: each
    record's own). ``engine``, ``scheduler``, ``workers``, ``at_once``: see the module
    docstring (a scheduler that does not answer within ``scheduler_timeout`` s: a
    :class:`ConnectionError`, nothing written). ``on_gap``: the loader's choice for gaps. ``cancel``: a
    :class:`threading.Event` that stops the batch (:class:`~sma_core.identify.parallel.Cancelled`;
    nothing written). Other keywords go to :func:`sma_core.identify.api.run` as for one
    record (``effects``, ``max_steps``, ``on_stuck``, ``exclude``, ``discovery``...).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if scheduler is not None and engine != "dask":
        raise ValueError("a scheduler address needs engine 'dask'")
    if not records:
        raise ValueError("a batch needs at least one record")
    say = progress or (lambda line: None)
    out = replaceable_output(out_dir, "batch.json")
    rig_obj = rig if rig is None or isinstance(rig, Rig) else load_rig(rig)
    check_kw = {k: kw[k] for k in ("effects", "extra_candidates", "free", "exclude",
                                   "on_stuck", "on_jump") if k in kw}
    names = record_names(records)
    checked = []
    for r in records:
        paths = list(r) if isinstance(r, (list, tuple)) else [r]
        api.check_sizes(paths)
        loaded = load_record(paths, on_gap=on_gap, rig=rig_obj)
        checked.append(api.check(loaded, rig_obj, **check_kw))
    cancel = cancel or threading.Event()
    t0 = time.perf_counter()

    def one(k: int, tmp: Path, cluster: DaskEngine | None) -> dict:
        name = names[k]

        def line(msg: str) -> None:
            say(f"[{name}] {msg}")

        start = time.perf_counter()
        try:
            report = api.run(checked[k], tmp / name, progress=line, workers=workers,
                             engine=cluster, cancel=cancel, **kw)
        except Cancelled:
            raise
        except Exception as error:      # one record's failure is that record's row
            line(f"failed: {type(error).__name__}: {error}")
            return _summary(name, None, time.perf_counter() - start, f"{type(error).__name__}: {error}")
        row = _summary(name, report, time.perf_counter() - start, None)
        line(f"done in {row['seconds']:.0f} s: missing effect {row['missing_effect'] or 'none'}")
        return row

    with atomic_directory(out) as tmp:
        if engine == "processes":
            rows = [one(k, tmp, None) for k in range(len(checked))]
        else:
            with DaskEngine(scheduler, workers, timeout=scheduler_timeout) as cluster:
                n = at_once or cluster.workers
                say(f"batch of {len(checked)} record(s) on {cluster.workers} Dask worker(s)"
                    + (f" at {scheduler}" if scheduler else " (a local cluster)")
                    + f", {n} at a time")
                with ThreadPoolExecutor(max_workers=n, thread_name_prefix="batch") as threads:
                    futures = [threads.submit(one, k, tmp, cluster) for k in range(len(checked))]
                    try:
                        rows = [f.result() for f in futures]
                    except BaseException:
                        cancel.set()
                        for f in futures:
                            f.cancel()
                        raise
        result = {"engine": engine, "scheduler": scheduler, "records": rows,
                  "seconds": time.perf_counter() - t0,
                  "failed": sum(r["status"] != "ok" for r in rows)}
        (tmp / "batch.json").write_text(json.dumps(result, indent=2))
    return result


__all__ = ["ENGINES", "diagnose_batch", "record_names"]
