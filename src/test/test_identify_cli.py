"""sma-identify on files: another program's CSV, the report contract, bad input refused whole."""

import csv
import json
import math
import random

import numpy as np
import pytest

from sma_core.cli.identify import main
from sma_core.effects import EFFECTS
from sma_core.identify import api
from sma_core.identify.hidden import hidden_record

SPEC_KEYS = ("record", "baseline", "where_it_fails", "candidates", "verdict")


def _write_foreign_csv(path, record, seed=0):
    """The record as another lab's program writes the spec's CSV: plain csv module, its own
    column order, '%.9g' numbers, an extra column, CRLF line ends."""
    cols = ["t", "u", "i_a", "i_b", "theta", "T_a", "T_b"]
    order = cols[:]
    random.Random(seed).shuffle(order)
    order.append("operator_note")
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\r\n")
        w.writerow(order)
        arrays = {c: np.asarray(record[c]) for c in cols}
        for k in range(len(record)):
            w.writerow([f"{arrays[c][k]:.9g}" if c != "operator_note" else "ok" for c in order])


def _small_csv(path, n=400, **overrides):
    t = np.arange(n) / 500.0
    cols = {"t": t, "u": np.where(t < 0.4, 2.0, -2.0), "theta": 0.01 * np.sin(t),
            "T_a": 40 + t, "T_b": 40 - t}
    cols.update(overrides)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(cols))
        for row in zip(*cols.values()):
            w.writerow([repr(float(x)) for x in row])
    return path


#: The foreign-CSV diagnosis offers the hidden effect and its two rivals of the heat balance
#: (the whole catalogue is the hidden-effect study's job, test_identify_hidden -m study): the
#: report's form and the verdict among rivals, at a quarter of the cost.
RIVALS = ("latent_heat", "phase_dependent_resistance", "convection_temperature_dependence")
WITHHELD = sorted(set(EFFECTS) - set(RIVALS))


@pytest.mark.slow
def test_a_foreign_csv_diagnoses_as_the_record_it_came_from(tmp_path):
    rec = hidden_record("latent_heat", duration=40.0)
    path = tmp_path / "bench_run.csv"
    _write_foreign_csv(path, rec)
    out = tmp_path / "report"
    assert main(["diagnose", str(path), "--out", str(out), "--max-steps", "0", "--quiet",
                 "--exclude", ",".join(WITHHELD), "--no-experiment"]) == 0
    rep = json.loads((out / "report.json").read_text())
    for key in SPEC_KEYS:
        assert key in rep
    base = rep["baseline"]
    assert base["effects"] == [] and set(base["parameters"]) >= {"A_s", "A_f", "M_s", "M_f", "C",
                                                                "J", "c"}
    assert set(base["fit_percent"]) == {"theta", "torque", "T_a", "T_b"}
    assert base["fit_percent"]["torque"] is None
    assert isinstance(base["bic"], float)
    for row in rep["where_it_fails"]:
        assert {"region", "channel", "fit_percent", "share_of_error"} <= set(row)
    ranks = [c["rank"] for c in rep["candidates"]]
    assert ranks == list(range(1, len(ranks) + 1))
    for c in rep["candidates"]:
        assert {"effect", "rank", "fit_percent", "delta_bic", "evidence"} <= set(c)
        assert c["evidence"]
    assert rep["verdict"]["missing_effect"] == "latent_heat"
    assert rep["verdict"]["confidence"] in ("high", "medium", "low")
    assert "held-out" in rep["segments"]["text"]
    for png in ("compare.png", "regimes.png", "residuals.png", "candidates.png", "ladder.png"):
        assert (out / png).stat().st_size > 5_000
    html = (out / "report.html").read_text()
    assert "latent_heat" in html and "data:image/png;base64," in html

    assert sorted(c["effect"] for c in rep["candidates"]) == sorted(RIVALS)
    same = api.diagnose(rec, tmp_path / "in_memory", max_steps=0, exclude=WITHHELD, design=False)
    assert same["verdict"]["missing_effect"] == rep["verdict"]["missing_effect"]
    for c in ("theta", "T_a", "T_b"):
        assert same["baseline"]["fit_percent"][c] == pytest.approx(base["fit_percent"][c], abs=0.05)


def _fails(tmp_path, argv, *needles, capsys):
    out = tmp_path / "out"
    code = main([*argv[:1], *argv[1:], "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, err
    for n in needles:
        assert n in err, err
    assert not out.exists()
    assert not any(p.name.startswith(".out.") for p in tmp_path.iterdir())
    return err


def test_nan_in_a_record_is_refused_with_line_and_column(tmp_path, capsys):
    th = 0.01 * np.ones(400)
    th[123] = math.nan
    path = _small_csv(tmp_path / "r.csv", theta=th)
    _fails(tmp_path, ["diagnose", str(path)], "line 125", "'theta'", capsys=capsys)


def test_a_missing_column_is_refused(tmp_path, capsys):
    path = tmp_path / "r.csv"
    _small_csv(path)
    text = path.read_text().splitlines()
    header = text[0].split(",")
    k = header.index("theta")
    rows = [",".join(c for j, c in enumerate(line.split(",")) if j != k) for line in text]
    path.write_text("\n".join(rows) + "\n")
    # load_record sniffs the header: without theta it is neither a record nor a wire test
    _fails(tmp_path, ["diagnose", str(path)], "line 1", "theta", capsys=capsys)


def test_time_going_backwards_is_refused(tmp_path, capsys):
    t = np.arange(400) / 500.0
    t[200] = t[198]
    path = _small_csv(tmp_path / "r.csv", t=t)
    _fails(tmp_path, ["diagnose", str(path)], "line 202", "'t'", capsys=capsys)


def test_an_unknown_effect_name_is_refused(tmp_path, capsys):
    path = _small_csv(tmp_path / "r.csv")
    _fails(tmp_path, ["fit", str(path), "--effects", "latent_heet"], "unknown effect",
           "'latent_heet'", capsys=capsys)
    _fails(tmp_path, ["diagnose", str(path), "--candidates", "nope.py:Thing"], "nope.py",
           capsys=capsys)


def test_a_misspelled_rig_key_is_refused(tmp_path, capsys):
    path = _small_csv(tmp_path / "r.csv")
    rig = tmp_path / "rig.yaml"
    rig.write_text("mas: 0.05\nR: 31.0\n")
    _fails(tmp_path, ["diagnose", str(path), "--rig", str(rig)], "'mas'", capsys=capsys)


def test_an_unknown_free_parameter_is_refused(tmp_path, capsys):
    path = _small_csv(tmp_path / "r.csv")
    _fails(tmp_path, ["fit", str(path), "--free", "A_s,Rr"], "'Rr'", capsys=capsys)


def test_a_foreign_directory_is_not_overwritten(tmp_path, capsys):
    path = _small_csv(tmp_path / "r.csv")
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    code = main(["fit", str(path), "--out", str(out), "--quiet"])
    assert code == 2 and "refusing" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine"
