"""Record, CSV reader/writer and wire test loader (no DDS).

Every bad input must give a RecordError naming file, line and column; a valid
file written by another program must load as it is; nothing is silently
dropped or changed (hypothesis property tests on the loader).
"""

import csv
import glob
import os
import random
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from sma_core.record import (
    CHANNELS,
    GAP_PERIODS,
    Record,
    RecordError,
    RecordWarning,
    WireExperiment,
    concat,
    load_record,
    read_csv,
    read_wire_test,
    record_kind,
    write_csv,
)
from sma_core.rig import RigError, load_rig

FLEXINOL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "flexinol-isobaric"
if not FLEXINOL.is_dir():
    FLEXINOL = Path("/work/shared/data/flexinol-isobaric")


def _record(n=200, dt=0.002, **kw):
    t = np.arange(n) * dt
    u = np.sin(2 * np.pi * 0.5 * t)
    ch = {"u": u, "i_a": 0.4 + 0.1 * u, "i_b": 0.4 - 0.1 * u, "theta": 0.1 * np.cos(t),
          "T_a": 30 + t, "T_b": 31 + t}
    return Record(t, ch, {"sequence": np.arange(n, dtype=float)}, **kw)


def _write(tmp_path, text, name="rec.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _good_text(n=30, dt=0.002):
    rows = ["t,theta,u"] + [f"{k * dt!r},{0.01 * k!r},{0.5!r}" for k in range(n)]
    return "\n".join(rows) + "\n"


# --- round trip and other writers -------------------------------------------

def test_csv_round_trip_is_exact(tmp_path):
    rec = _record()
    path = write_csv(rec, tmp_path / "r.csv")
    back = read_csv(path)
    assert back.channel_names == rec.channel_names
    for name in ("t", *rec.channel_names, "sequence"):
        assert np.array_equal(back[name], rec[name]), name
    assert back.sources == (str(path),)
    assert len(back.segments) == 1 and back.segments[0].first_line == 2
    assert not list(tmp_path.glob(".*tmp")), "temporary file left behind"


def test_csv_written_by_an_independent_script_loads(tmp_path):
    """Plain csv module, another column order, extra columns, non-uniform t."""
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(1e-3, 3e-3, 400))
    path = tmp_path / "other_lab.csv"
    rows = []
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["theta", "T_b", "note", "t", "i_b", "i_a", "humidity", "T_a", "torque"])
        for k, tk in enumerate(t):
            row = [f"{0.2 * np.sin(tk):.9f}", f"{40 + tk:.4f}", f"run {k % 3}", f"{tk:.6f}",
                   f"{0.35 + 0.01 * np.cos(tk):.5e}", f"{0.45:.3f}", f"{55.0 + k % 7}",
                   f"{41 + tk:.4f}", f"{-0.001 * k:.6g}"]
            rows.append(row)
            w.writerow(row)
    rec = read_csv(path)
    assert set(rec.channel_names) == {"theta", "T_b", "i_b", "i_a", "T_a", "torque"}
    assert not rec.has("u")
    assert set(rec.extra) == {"note", "humidity"}
    assert rec.extra["note"][4] == "run 1"
    assert rec.extra["humidity"].dtype == np.float64
    cols = ["theta", "T_b", "note", "t", "i_b", "i_a", "humidity", "T_a", "torque"]
    for j, name in enumerate(cols):
        if name == "note":
            continue
        expect = np.array([float(r[j]) for r in rows])
        assert np.array_equal(rec[name], expect), name
    assert np.all(np.diff(rec.t) > 0)
    assert rec.sample_period == pytest.approx(np.median(np.diff([float(r[3]) for r in rows])))
    assert "currents" in rec.inputs()
    ia, ib = rec.inputs()["currents"]
    assert np.array_equal(ia, rec["i_a"]) and np.array_equal(ib, rec["i_b"])


def test_crlf_and_utf8_bom_and_no_final_newline(tmp_path):
    p = tmp_path / "win.csv"
    p.write_bytes(b"\xef\xbb\xbft,theta,u\r\n0,0,0\r\n0.002,0.1,1\r\n")
    rec = read_csv(p)
    assert np.array_equal(rec["theta"], [0.0, 0.1])
    p2 = _write(tmp_path, "t,theta,u\n0,0,0\n0.002,0.1,1", "noeol.csv")
    with pytest.warns(RecordWarning, match="line 3"):
        rec2 = read_csv(p2)
    assert np.array_equal(rec2["u"], [0.0, 1.0])


# --- bad input: each a RecordError with file, line and column ----------------

BAD = {
    "nan": ("t,theta,u\n0,0,0\n0.002,nan,0\n", 3, "theta", "NaN"),
    "NaN_upper": ("t,theta,u\n0,0,0\n0.002,0,NaN\n", 3, "u", "NaN"),
    "inf": ("t,theta,u\n0,0,0\n0.002,0,0\n0.004,inf,0\n", 4, "theta", "infinite"),
    "minus_inf_time": ("t,theta,u\n0,0,0\n-inf,0,0\n", 3, "t", "infinite"),
    "non_numeric": ("t,theta,u\n0,0,0\n0.002,0.1x,0\n", 3, "theta", "not a number"),
    "underscore_number": ("t,theta,u\n0,0,0\n0.002,1_0,0\n", 3, "theta", "not a number"),
    "empty_cell": ("t,theta,u\n0,0,0\n0.002,,0\n", 3, "theta", "empty cell"),
    "missing_theta": ("t,u\n0,0\n0.002,0\n", 1, "theta", "missing required column"),
    "missing_t": ("time,theta,u\n0,0,0\n", 1, "t", "missing required column"),
    "missing_input": ("t,theta,i_a\n0,0,0\n", 1, "i_b", "u or both i_a and i_b"),
    "t_backwards": ("t,theta,u\n0,0,0\n0.002,0,0\n0.001,0,0\n", 4, "t", "backwards"),
    "t_duplicated": ("t,theta,u\n0,0,0\n0.002,0,0\n0.002,0,0\n", 4, "t", "repeats"),
    "truncated_last_line": ("t,theta,u\n0,0,0\n0.002,0,0\n0.004,0.1\n", 4, "u", "truncated"),
    "too_many_cells": ("t,theta,u\n0,0,0\n0.002,0,0,7\n", 3, None, "3 cells|4 cells"),
    "blank_line_inside": ("t,theta,u\n0,0,0\n\n0.004,0,0\n", 3, None, "empty line"),
    "duplicate_column": ("t,theta,u,theta\n0,0,0,0\n", 1, "theta", "twice"),
    "unnamed_column": ("t,theta,u,\n0,0,0,1\n", 1, None, "no name"),
    "empty_file": ("", 1, None, "empty file"),
    "header_only": ("t,theta,u\n", 2, None, "header only"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_csv_is_reported_with_file_line_column(tmp_path, case):
    text, line, column, words = BAD[case]
    path = _write(tmp_path, text)
    with pytest.raises(RecordError) as err:
        read_csv(path)
    e = err.value
    assert isinstance(e, ValueError)
    assert e.file == str(path)
    assert e.line == line, str(e)
    if column is not None:
        assert e.column == column, str(e)
    assert any(w in str(e) for w in words.split("|")), str(e)
    assert str(path) in str(e) and f"line {line}" in str(e)


def _gap_text():
    t = [k * 0.002 for k in range(50)] + [1.0 + k * 0.002 for k in range(30)] \
        + [3.0 + k * 0.002 for k in range(20)]
    return "t,theta,u\n" + "".join(f"{x!r},{0.001 * k!r},0\n" for k, x in enumerate(t)), t


def test_gap_refused_with_location(tmp_path):
    text, t = _gap_text()
    path = _write(tmp_path, text)
    with pytest.raises(RecordError) as err:
        read_csv(path, on_gap="refuse")
    e = err.value
    assert (e.line, e.column) == (52, "t")            # first sample after the gap: data row 51
    assert "gap" in str(e) and "2 gap(s)" in str(e)


def test_gap_split_into_segments(tmp_path):
    text, t = _gap_text()
    path = _write(tmp_path, text)
    rec = read_csv(path, on_gap="split")
    assert len(rec) == 100, "a split must not drop a sample"
    assert [len(s) for s in rec.segments] == [50, 30, 20]
    assert [s.first_line for s in rec.segments] == [2, 52, 82]
    assert rec.segments[1].t0 == pytest.approx(1.0) and "gap" in rec.segments[1].note
    pieces = rec.pieces()
    assert [len(p) for p in pieces] == [50, 30, 20]
    assert all(p.is_contiguous for p in pieces)
    assert np.array_equal(np.concatenate([p["theta"] for p in pieces]), rec["theta"])
    assert rec.sample_period == pytest.approx(0.002)


def test_gap_threshold_is_ten_sample_periods(tmp_path):
    t = [k * 0.002 for k in range(40)]
    ok = t + [t[-1] + GAP_PERIODS * 0.002 * 0.99 + k * 0.002 for k in range(40)]
    bad = t + [t[-1] + GAP_PERIODS * 0.002 * 1.01 + k * 0.002 for k in range(40)]
    for values, refused in ((ok, False), (bad, True)):
        p = _write(tmp_path, "t,theta,u\n" + "".join(f"{x!r},0,0\n" for x in values))
        if refused:
            with pytest.raises(RecordError, match="gap"):
                read_csv(p)
        else:
            assert len(read_csv(p)) == 80


def test_on_gap_must_be_a_known_choice(tmp_path):
    with pytest.raises(ValueError, match="on_gap"):
        read_csv(_write(tmp_path, _good_text()), on_gap="repair")


def test_unknown_rig_key_is_named(tmp_path):
    p = tmp_path / "rig.yaml"
    p.write_text("r: 0.0045\nwire_lenght: 0.15\n")
    with pytest.raises(RigError, match="wire_lenght"):
        load_rig(p)
    with pytest.raises(RigError, match="wire_lenght"):
        load_record(_write(tmp_path, _good_text()), rig=p)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(RecordError) as err:
        read_csv(tmp_path / "nope.csv")
    assert err.value.file == str(tmp_path / "nope.csv")


# --- the Record type ---------------------------------------------------------

def test_record_refuses_nan_channel_and_unknown_channel():
    t = np.arange(5.0)
    with pytest.raises(RecordError) as err:
        Record(t, {"u": np.zeros(5), "theta": [0, 1, np.nan, 3, 4]})
    assert (err.value.column, err.value.index) == ("theta", 2)
    with pytest.raises(RecordError, match="unknown channel"):
        Record(t, {"u": np.zeros(5), "theta": np.zeros(5), "angle": np.zeros(5)})
    with pytest.raises(RecordError) as err:
        Record([0, 1, 1, 2.0], {"u": np.zeros(4), "theta": np.zeros(4)})
    assert (err.value.column, err.value.index) == ("t", 2)


def test_missing_channels_are_absent_not_nan():
    rec = Record(np.arange(4.0), {"u": np.zeros(4), "theta": np.zeros(4)})
    assert not rec.has("torque") and "torque" not in rec.channels
    with pytest.raises(KeyError, match="torque"):
        rec["torque"]
    assert rec.inputs() == {"u": rec["u"]}


def test_split_states_its_segments():
    rec = _record(n=1000)
    fit, held = rec.split(0.7)
    assert (fit.role, held.role) == ("fit", "held-out")
    assert len(fit) + len(held) == len(rec)
    assert fit.t[-1] < 0.7 * rec.t[-1] <= held.t[0]
    assert "held-out" in held.describe() and "70%" in held.describe()
    assert np.array_equal(np.concatenate([fit["theta"], held["theta"]]), rec["theta"])
    a, b = rec.split(at=0.5)
    assert a.t[-1] < 0.5 <= b.t[0]
    with pytest.raises(ValueError):
        rec.split(1.0)


def test_segment_window_and_overlapping_pieces(tmp_path):
    rec = _record(n=1000)
    w = rec.segment(0.5, 1.0)
    assert w.t[0] >= 0.5 and w.t[-1] < 1.0 and len(w) == 250
    p1 = write_csv(_record(n=300), tmp_path / "a.csv")
    p2 = write_csv(_record(n=200), tmp_path / "b.csv")
    both = load_record([p1, p2])
    assert [len(s) for s in both.segments] == [300, 200]
    assert both.sources == (str(p1), str(p2))
    with pytest.raises(ValueError, match="overlap"):
        both.segment(0.1, 0.2)
    assert len(both.segment(0.1, 0.2, piece=1)) == 50
    fit, held = both.split(0.5)
    assert len(fit.segments) == 2 and len(held.segments) == 2
    with pytest.raises(RecordError, match="pieces"):
        write_csv(both, tmp_path / "joined.csv")


def test_concat_refuses_different_channels():
    a = _record(n=10)
    b = Record(np.arange(5.0), {"u": np.zeros(5), "theta": np.zeros(5)})
    with pytest.raises(RecordError, match="channels"):
        concat([a, b])


def test_write_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "keep.csv"
    path.write_text("old content\n")
    rec = _record()

    class Boom(Exception):
        pass

    def fail(*a, **k):
        raise Boom()
    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(Boom):
        write_csv(rec, path)
    assert path.read_text() == "old content\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.csv"]


# --- property tests ----------------------------------------------------------

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False,
                   allow_subnormal=True)


@st.composite
def tables(draw):
    n = draw(st.integers(2, 40))
    t0 = draw(st.floats(-1e3, 1e3, allow_nan=False))
    dts = draw(st.lists(st.floats(1e-3, 3e-3), min_size=n - 1, max_size=n - 1))
    t = t0 + np.concatenate([[0.0], np.cumsum(dts)])
    assume(np.all(np.diff(t) > 0))
    optional = draw(st.sets(st.sampled_from(["i_a", "i_b", "torque", "T_a", "T_b"])))
    names = ["theta", "u", *sorted(optional)]
    channels = {c: np.array(draw(st.lists(finite, min_size=n, max_size=n))) for c in names}
    extra = {}
    if draw(st.booleans()):
        extra["aux"] = np.array(draw(st.lists(st.floats(allow_nan=True, allow_infinity=True),
                                              min_size=n, max_size=n)))
    return Record(t, channels, extra)


def _same(a, b):
    assert a.channel_names == b.channel_names
    assert np.array_equal(a.t, b.t)
    for c in a.channel_names:
        assert np.array_equal(a[c], b[c]), c
    for c in a.extra:
        assert np.array_equal(a[c], b[c], equal_nan=True), c


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rec=tables())
def test_property_valid_tables_round_trip(tmp_path, rec):
    path = write_csv(rec, tmp_path / "p.csv")
    _same(read_csv(path), rec)


JUNK = ["nan", "NaN", "inf", "-inf", "", "abc", "1.2.3", "1_0", "0x10", "1e", "--1", "1,0"]
CORRUPTIONS = ["cell", "drop_cell", "add_cell", "dup_row", "swap_rows", "truncate", "blank_line"]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rec=tables(), kind=st.sampled_from(CORRUPTIONS), seed=st.integers(0, 2**32 - 1))
def test_property_corruption_is_rejected_precisely_or_loaded_identically(tmp_path, rec, kind, seed):
    """Each corruption is either refused with its line (and column) or, when it
    left a valid file, loaded exactly as the uncorrupted rows were written."""
    rnd = random.Random(seed)
    path = write_csv(rec, tmp_path / "c.csv")
    lines = path.read_text().split("\n")[:-1]          # header + rows, no trailing ""
    header = lines[0].split(",")
    spec_cols = [j for j, h in enumerate(header) if h == "t" or h in CHANNELS]
    r = rnd.randrange(1, len(lines))                    # a data line (index = file line - 1)
    expect_line, expect_col = r + 1, None
    if kind == "cell":
        j = rnd.choice(spec_cols)
        cells = lines[r].split(",")
        cells[j] = rnd.choice(JUNK)
        lines[r] = ",".join(cells)
        expect_col = header[j] if "," not in cells[j] else None
        text = "\n".join(lines) + "\n"
    elif kind == "drop_cell":
        cells = lines[r].split(",")
        del cells[rnd.randrange(len(cells))]
        lines[r] = ",".join(cells)
        text = "\n".join(lines) + "\n"
    elif kind == "add_cell":
        lines[r] += ",0.5"
        text = "\n".join(lines) + "\n"
    elif kind == "dup_row":
        lines.insert(r + 1, lines[r])
        expect_line = r + 2
        text = "\n".join(lines) + "\n"
    elif kind == "swap_rows":
        assume(len(lines) > 2)
        a, b = sorted(rnd.sample(range(1, len(lines)), 2))
        lines[a], lines[b] = lines[b], lines[a]
        expect_line = a + 2
        text = "\n".join(lines) + "\n"
    elif kind == "blank_line":
        assume(r < len(lines) - 1)
        lines.insert(r, "")
        text = "\n".join(lines) + "\n"
    else:
        full = "\n".join(lines) + "\n"
        text = full[:rnd.randrange(0, len(full))]
    path.write_text(text)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            back = read_csv(path)
        except RecordError as e:
            assert e.file == str(path)
            assert e.line is not None
            if kind != "truncate":
                assert e.line == expect_line, (kind, str(e))
                if expect_col is not None:
                    assert e.column == expect_col, (kind, str(e))
            return
    # Loaded: only a truncation may leave a valid file, and then the rows kept
    # are the original's, except a last line without line end (warned).
    assert kind == "truncate", f"{kind} corruption was loaded: {text!r}"
    n = len(back)
    warned = [w for w in caught if issubclass(w.category, RecordWarning)]
    exact = n if text.endswith("\n") else n - 1
    assert text.endswith("\n") or warned, "an unterminated last line must be warned about"
    assert np.array_equal(back.t[:exact], rec.t[:exact])
    for c in rec.channel_names:
        assert np.array_equal(back[c][:exact], rec[c][:exact]), c


# --- wire tests --------------------------------------------------------------

FLEXINOL_FILES = sorted(glob.glob(str(FLEXINOL / "*.txt")))
LEVELS = {"50MPa": 50, "100MPa": 100, "150MPa": 150, "172MPa": 172, "200MPa": 200}


def test_flexinol_files_load_as_they_are():
    assert len(FLEXINOL_FILES) == 5
    exp = read_wire_test(*FLEXINOL_FILES)
    assert isinstance(exp, WireExperiment) and len(exp) == 5
    for w in exp:
        with open(w.source, newline="") as f:
            raw_rows = [line.split() for line in f.read().splitlines()[1:] if line.strip()]
        assert len(w) == len(raw_rows) == 499
        assert np.array_equal(w.T, [float(r[0]) for r in raw_rows])
        assert np.array_equal(w.strain, [float(r[1]) for r in raw_rows])
        assert np.array_equal(w.stress, [float(r[2]) for r in raw_rows])
        level = LEVELS[re.search(r"_(\d+MPa)\.txt$", w.source).group(1)]
        assert w.nominal_stress == pytest.approx(level, rel=0.03)
        assert w.T.min() < 32 and w.T.max() > 139
        assert 0.0 <= w.strain.min() and w.strain.max() < 0.05
        assert w.kind == "isobaric"
    assert np.all(np.diff(np.sort(exp.stress_levels())) > 10)
    assert load_record(FLEXINOL_FILES).sources == exp.sources


def test_wire_test_comma_separated_and_lowercase(tmp_path):
    p = _write(tmp_path, "T,strain,stress,rig_id\n30,0.04,100,a\n60,0.03,101,a\n", "w.csv")
    w = read_wire_test(p)[0]
    assert np.array_equal(w.T, [30, 60]) and np.array_equal(w.stress, [100, 101])
    assert list(w.extra) == ["rig_id"]
    assert record_kind(p) == "wire"


@pytest.mark.parametrize("text,line,column", [
    ("Temperature Strain Stress\n30 0.04 100\n31 nan 100\n", 3, "Strain"),
    ("Temperature Strain Stress\n30 0.04 100\n31 0.04\n", 3, "Stress"),
    ("Temperature Strain\n30 0.04\n", 1, "Stress"),
    ("Temperature Strain Stress\n30 0.04 1OO\n", 2, "Stress"),
])
def test_bad_wire_test_is_located(tmp_path, text, line, column):
    p = _write(tmp_path, text, "w.txt")
    with pytest.raises(RecordError) as err:
        read_wire_test(p)
    assert (err.value.file, err.value.line, err.value.column) == (str(p), line, column)


def test_load_record_kinds(tmp_path):
    csv_path = write_csv(_record(), tmp_path / "r.csv")
    assert isinstance(load_record(csv_path), Record)
    with pytest.raises(RecordError, match="wire test"):
        load_record([csv_path, FLEXINOL_FILES[0]])
    odd = _write(tmp_path, "a,b\n1,2\n", "odd.csv")
    with pytest.raises(RecordError, match="neither") as err:
        load_record(odd)
    assert err.value.line == 1
    with pytest.raises(RecordError, match="not a rosbag2"):
        load_record(tmp_path)


# --- the module layout: no import circle ----------------------------------------------------

@pytest.mark.parametrize("first", ["sma_core.bag", "sma_core.record", "sma_core.records.loading",
                                   "sma_core.record_checks"])
def test_the_record_modules_import_in_any_order_without_a_circle(first):
    """bag.py uses the record type only (sma_core.records.types); the loader dispatch imports
    bag at module level. Each entry imported first in a fresh interpreter must work."""
    import subprocess
    import sys
    src = str(Path(__file__).resolve().parents[1])
    code = f"import {first}; import sma_core.record as r; assert r.load_record and r.Record"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": src}, timeout=120)
    assert out.returncode == 0, out.stderr


def test_no_function_level_import_between_record_and_bag():
    """The lazy import that hid the record <-> bag circle is gone: no import of the record
    modules or of bag inside a function of either."""
    import ast
    root = Path(__file__).resolve().parents[1] / "sma_core"
    files = [root / "bag.py", root / "record.py", *sorted((root / "records").glob("*.py"))]
    for f in files:
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for inner in ast.walk(node):
                    if isinstance(inner, ast.ImportFrom):
                        mod = "." * inner.level + (inner.module or "")
                        ours = mod.startswith(".") or mod.startswith("sma_core")
                        assert not (ours and any(k in mod for k in ("record", "bag", "rig"))), \
                            (f, node.name, mod)
