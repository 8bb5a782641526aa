"""A batch of records on a Dask cluster of two local workers: the same answers as one machine.

The cluster runs the same :class:`~sma_core.identify.parallel.Pool` tasks as the local
process pool; these tests hold it to that (a record of the batch diagnosed both ways: equal
parameters, candidates, delta BIC and verdict), to
the batch's up-front checks (a refused record names its file, nothing is written) and to
a cancel that returns while a task still runs. The records come from the independent bench
(test/independent_bench), not from the suite's own kernel.
"""

import json
import threading
import time

import numpy as np
import pytest

from independent_bench import make_record
from sma_core.cli.identify import main
from sma_core.effects import EFFECTS
from sma_core.identify.batch import diagnose_batch, record_names
from sma_core.identify.parallel import Cancelled, DaskEngine, Pool
from sma_core.record import Record

#: One candidate only: the engine is under test here, not the catalogue.
OFFERED = ("latent_heat",)
WITHHELD = ",".join(sorted(set(EFFECTS) - set(OFFERED)))
#: The paper's seven (the rig constants stay nominal: the records' rig is their truth).
FREE = "A_s,A_f,M_s,M_f,C,J,c"
#: Seconds per record.
DURATION = 6.0


@pytest.fixture(scope="module")
def two_records(tmp_path_factory):
    """Two records of the independent bench (test/independent_bench: its own plant, integrator
    and instruments), its rig file exact: one clean, one with latent heat."""
    d = tmp_path_factory.mktemp("batch_records")
    clean = make_record(d, seed=5, duration=DURATION, name="clean")
    latent = make_record(d, effects=["latent_heat"], seed=6, duration=DURATION, name="latent")
    return [str(clean.csv), str(latent.csv)], str(latent.rig)


def _rows(out):
    return {r["record"]: r for r in json.loads((out / "batch.json").read_text())["records"]}


@pytest.mark.timeout(600)
def test_a_batch_on_a_local_cluster_gives_what_one_machine_gives(two_records, tmp_path, capsys):
    records, rig = two_records
    argv = ["--rig", rig, "--max-steps", "0", "--exclude", WITHHELD, "--no-experiment",
            "--no-discovery", "--free", FREE, "--quiet", "--workers", "2"]
    dask_out, local_out = tmp_path / "dask", tmp_path / "local"
    assert main(["diagnose", *records, "--batch", "--out", str(dask_out), *argv]) == 0
    printed = capsys.readouterr().out
    assert "clean: missing effect" in printed and "latent: missing effect" in printed
    on_cluster = _rows(dask_out)
    assert sorted(on_cluster) == ["clean", "latent"]
    assert all(row["status"] == "ok" for row in on_cluster.values())
    assert on_cluster["latent"]["missing_effect"] == "latent_heat"
    # one machine: the same record on the local process pool, one record after another
    assert main(["diagnose", records[1], "--batch", "--engine", "processes",
                 "--out", str(local_out), *argv]) == 0
    row, alone_row = on_cluster["latent"], _rows(local_out)["latent"]
    assert row["missing_effect"] == alone_row["missing_effect"]
    for channel, x in row["baseline_fit_percent"].items():
        assert x == pytest.approx(alone_row["baseline_fit_percent"][channel], abs=1e-6)
    report = json.loads((dask_out / "latent" / "report.json").read_text())
    alone = json.loads((local_out / "latent" / "report.json").read_text())
    assert report["baseline"]["parameters"] == pytest.approx(alone["baseline"]["parameters"],
                                                             rel=1e-9)
    assert [c["effect"] for c in report["candidates"]] == [c["effect"] for c in alone["candidates"]]
    assert [c["delta_bic"] for c in report["candidates"]] == \
        pytest.approx([c["delta_bic"] for c in alone["candidates"]], rel=1e-9)


def test_a_refused_record_in_a_batch_is_named_and_nothing_is_written(two_records, tmp_path,
                                                                     capsys):
    records, _ = two_records
    bad = tmp_path / "bad.csv"
    bad.write_text("t,u,theta\n0,0,0\n0.002,0,nan\n")
    out = tmp_path / "out"
    code = main(["diagnose", records[0], str(bad), "--batch", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "bad.csv" in err and "line 3" in err and "Traceback" not in err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.csv"]


def test_batch_names_are_the_files_made_unique():
    assert record_names(["a/run.csv", "b/run.csv", "c/bag_dir", "run-2.csv"]) == \
        ["run", "run-2", "bag_dir", "run-2-2"]


def test_batch_options_that_need_each_other_are_refused(two_records, tmp_path, capsys):
    records, _ = two_records
    for argv, needle in ((["--scheduler", "tcp://127.0.0.1:1"], "need --batch"),
                         (["--batch", "--engine", "processes", "--at-once", "2"],
                          "need --engine dask")):
        out = tmp_path / "o"
        assert main(["diagnose", records[0], "--out", str(out), "--quiet", *argv]) == 2
        assert needle in capsys.readouterr().err
        assert not out.exists()
    with pytest.raises(ValueError, match="engine"):
        diagnose_batch(records, tmp_path / "x", engine="threads")


def test_a_scheduler_that_does_not_answer_is_a_clear_error(two_records, tmp_path):
    records, rig = two_records
    with pytest.raises(ConnectionError, match="no Dask scheduler at tcp://127.0.0.1:9"):
        DaskEngine("tcp://127.0.0.1:9", timeout=1.0)
    out = tmp_path / "out"
    with pytest.raises(ConnectionError):
        diagnose_batch(records, out, rig, scheduler="tcp://127.0.0.1:9",
                       scheduler_timeout=1.0)
    assert not out.exists() and list(tmp_path.iterdir()) == []


def _record(n=400):
    t = np.arange(n) / 500.0
    return Record(t, {"u": np.where(t < 0.4, 2.0, -2.0), "theta": 0.01 * np.sin(t)},
                  sources=["synthetic"])


def test_a_cancelled_cluster_pool_returns_and_the_cluster_serves_the_next():
    with DaskEngine(workers=2) as engine:
        cancel = threading.Event()
        with Pool(_record(), engine=engine, cancel=cancel) as pool:
            assert pool.parallel and pool.workers == 2
            threading.Timer(0.5, cancel.set).start()
            t0 = time.perf_counter()
            with pytest.raises(Cancelled):
                pool.map_calls([(time.sleep, (1.5,))] * 8)
            assert time.perf_counter() - t0 < 1.2
        with Pool(_record(), engine=engine) as pool:
            assert pool.map_calls([(pow, (2, k)) for k in range(5)]) == [1, 2, 4, 8, 16]
