"""Bad data for the fitter (issue 6 item 4): each a precise error or a user-chosen repair.

What the loaders already refuse is tested beside them (src/test/test_record.py:
bad cells, NaN/inf, duplicated and backward time, gaps, truncation at any byte,
as hypothesis properties; src/test/test_bag.py: partial NaN channels, stamps
backwards, sequence gaps, killed writers, driver restarts). Here:

* the same faults end to end through ``sma-identify``: exit status 2, the
  message naming file, line and column, and no report directory;
* what a loader cannot see (``sma_core.record_checks``): stuck sensors, clock
  jumps shorter than a gap, values in the wrong units, a drive record that
  the rig would clip, a file too large to load; each refused with where it
  is, or repaired only when the caller asks (``on_stuck="split"``,
  ``on_jump="split"``), and no false alarm on live noisy channels;
* the memory a CSV and a bag take to load, against the guard's factors.
"""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sma_core.cli import identify as identify_cli
from sma_core.identify.problem import Data
from sma_core.identify.synthetic import simulated_record
from sma_core.model import Model
from sma_core.record import Record, RecordError, read_csv, write_csv
from sma_core.record_checks import (
    LOAD_MEMORY,
    check_for_fit,
    check_size,
    find_clock_jumps,
    find_implausible,
    find_stuck,
)
from sma_core.rig import Rig
from sma_core.sensors import Sensors

RATE = 500.0
SRC = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # src/: sma_core as tested


@pytest.fixture(scope="module")
def rec():
    """20 s of the simulated bench with the default sensors (noise and quantisation)."""
    return simulated_record(Model(), duration=20.0, seed=3)


def _csv(tmp_path, record, name="rec.csv"):
    return write_csv(record, tmp_path / name)


def _edit_rows(path, edit):
    """Apply ``edit(lines) -> lines`` to a CSV's text lines (header is lines[0])."""
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(edit(lines)))
    return path


def _set_cell(line, names, column, text):
    cells = line.rstrip("\r\n").split(",")
    cells[names.index(column)] = text
    return ",".join(cells) + "\n"


def _identify(args, capsys):
    code = identify_cli.main(args)
    return code, capsys.readouterr().err


# --- end to end: the loader's refusals reach the user through sma-identify -------------------

def _corrupt(kind):
    """(edit of the CSV lines, column named, 1-based line named) for each corruption."""
    def nan_burst(lines, names):
        for k in range(1000, 1020):
            lines[k] = _set_cell(lines[k], names, "T_a", "nan")
        return lines, "T_a", 1001

    def duplicate(lines, names):
        lines.insert(3001, lines[3000])
        return lines, "t", 3002

    def clock_back(lines, names):
        a, b = lines[2000], lines[2001]
        lines[2000], lines[2001] = b, a
        return lines, "t", 2002

    def dropout(lines, names):
        del lines[4000:4100]        # 100 samples = 0.2 s, a gap
        return lines, "t", 4001

    def truncated_row(lines, names):
        lines[5000] = lines[5000][:len(lines[5000]) // 2] + "\n"
        return lines, None, 5001

    def empty_cell(lines, names):
        lines[600] = _set_cell(lines[600], names, "theta", "")
        return lines, "theta", 601

    def stuck_sensor(lines, names):
        # samples 3000..4499 (3 s) of T_a frozen at a value no neighbour has: lines 3002-4501
        return _freeze(lines, names, "T_a", 3000, 4500), "T_a", 3002

    def clock_jump_forward(lines, names):
        # the driver's sequence column, and the clock set 6 ms forward at sample 5000: a
        # step of 4 periods, shorter than a gap, which only the sequence shows
        lines[0] = lines[0].rstrip("\n") + ",sequence\n"
        for k in range(1, len(lines)):
            cells = lines[k].rstrip("\n").split(",")
            if k - 1 >= 5000:
                cells[names.index("t")] = repr(float(cells[names.index("t")]) + 3 / RATE)
            lines[k] = ",".join(cells) + f",{k - 1}\n"
        return lines, "t", "sample 5000"

    return {"nan-burst": nan_burst, "duplicated-timestamp": duplicate, "clock-jump-back": clock_back,
            "dropout": dropout, "truncated-row": truncated_row, "empty-cell": empty_cell,
            "stuck-sensor": stuck_sensor, "clock-jump-forward": clock_jump_forward}[kind]


def _freeze(lines, names, column, k0, k1):
    """Samples ``k0:k1`` of ``column`` (CSV lines k0+2 ..) set to one value off the
    quantisation grid, so that the stuck run is exactly those samples."""
    value = repr(float(lines[k0 + 1].rstrip("\n").split(",")[names.index(column)]) + 1.234567e-7)
    for k in range(k0, k1):
        lines[k + 1] = _set_cell(lines[k + 1], names, column, value)
    return lines


@pytest.mark.parametrize("kind", ["nan-burst", "duplicated-timestamp", "clock-jump-back", "dropout",
                                  "truncated-row", "empty-cell", "stuck-sensor",
                                  "clock-jump-forward"])
def test_sma_identify_refuses_bad_records_naming_the_place_and_writes_nothing(
        tmp_path, rec, capsys, kind):
    path = _csv(tmp_path, rec)
    names = path.read_text().splitlines()[0].split(",")
    lines = path.read_text().splitlines(keepends=True)
    lines, column, line = _corrupt(kind)(lines, names)
    path.write_text("".join(lines))
    out = tmp_path / "report"
    code, err = _identify(["fit", str(path), "--out", str(out), "--quiet", "--workers", "1"],
                          capsys)
    assert code == 2, err
    place = f"line {line}" if isinstance(line, int) else line
    assert f"{path}" in err and place in err, err
    if column is not None:
        assert f"column {column!r}" in err, err
    what = {"stuck-sensor": ("stuck", "--on-stuck split"),
            "clock-jump-forward": ("clock jump", "--on-jump split")}.get(kind, ())
    for words in what:                      # found by sma_core.record_checks, not the loader
        assert words in err, err            # what is wrong, and the option that repairs it
    assert not out.exists(), "a refused record must leave no report behind"


@pytest.mark.parametrize("choice", ["split", "ignore"])
def test_sma_identify_on_stuck_split_or_ignore_goes_on(tmp_path, capsys, choice):
    """The user's choice of repair: the stuck stretch cut out (two segments) or kept."""
    short = simulated_record(Model(), duration=6.0, seed=5)
    path = _csv(tmp_path, short)
    names = path.read_text().splitlines()[0].split(",")
    _edit_rows(path, lambda ls: _freeze(ls, names, "T_b", 1500, 2250))
    out = tmp_path / "report"
    args = ["fit", str(path), "--out", str(out), "--workers", "1", "--no-diagnosis",
            "--free", "C"]
    code, err = _identify(args, capsys)
    assert code == 2 and "stuck" in err and not out.exists(), err
    code, err = _identify(args + ["--on-stuck", choice], capsys)
    assert code == 0, err
    assert ("stuck sensor, cut out" if choice == "split" else "stuck sensor, kept as it is") in err
    assert "'T_b' stuck at" in err and "lines 1502-2251" in err, err
    report = json.loads((out / "report.json").read_text())
    assert len(report["segments"]["pieces"]) == (2 if choice == "split" else 1)


def test_the_api_checks_only_when_asked(tmp_path):
    """sma_core.identify.api without on_stuck/on_jump fits the record as given; with either,
    the record checks run (the other one: refuse). sma-identify and the recorder node's
    ~/fit always ask (refuse by default)."""
    from sma_core.identify import api
    short = simulated_record(Model(), duration=6.0, seed=5)
    T = np.array(short["T_b"])
    T[1500:2250] = T[1500] + 1.234567e-7
    bad = Record(short.t, {**short.channels, "T_b": T}, sources=["frozen.csv"], rig=short.rig)
    with pytest.raises(RecordError, match="stuck"):
        api.fit(bad, tmp_path / "checked", free=["C"], diagnosis=False, on_jump="split")
    assert not (tmp_path / "checked").exists()
    report = api.fit(bad, tmp_path / "as_given", free=["C"], diagnosis=False, workers=1)
    assert len(report["segments"]["pieces"]) == 1


def test_a_gap_split_is_the_users_choice_and_each_piece_is_its_own_segment(tmp_path, rec):
    path = _edit_rows(_csv(tmp_path, rec), lambda ls: ls[:4000] + ls[4100:])
    with pytest.raises(RecordError, match="gap of"):
        read_csv(path)
    split = read_csv(path, on_gap="split")
    assert len(split.segments) == 2 and "after a gap of 0.202 s" in split.segments[1].note
    data = Data(split)
    assert len(data.pieces) == 2 and data.pieces[1].t[0] == pytest.approx(split.segments[1].t0)


def test_a_short_dropout_is_kept_visible_as_a_longer_step(tmp_path, rec):
    """Fewer than 10 missing periods is not a gap: the record keeps the real sample times,
    so the simulation holds the inputs over the hole for exactly as long as it lasted."""
    path = _edit_rows(_csv(tmp_path, rec), lambda ls: ls[:4000] + ls[4005:])
    r = read_csv(path)
    steps = np.diff(r.t)
    assert len(r.segments) == 1
    assert np.sum(steps > 1.5 / RATE) == 1
    assert steps.max() == pytest.approx(6 / RATE)


# --- stuck sensors ---------------------------------------------------------------------------

def test_a_stuck_thermocouple_is_found_with_its_lines_and_refused(tmp_path, rec):
    path = _csv(tmp_path, rec)
    names = path.read_text().splitlines()[0].split(",")
    k0, k1 = 3000, 4500                     # samples 3000..4499 (3 s) frozen at sample 3000
    value = None

    def freeze(lines):
        nonlocal value
        value = lines[k0 + 1].rstrip("\n").split(",")[names.index("T_a")]
        for k in range(k0, k1):
            lines[k + 1] = _set_cell(lines[k + 1], names, "T_a", value)
        return lines

    r = read_csv(_edit_rows(path, freeze))
    runs = find_stuck(r)
    assert len(runs) == 1
    run = runs[0]
    assert run.channel == "T_a" and run.value == float(value)
    # chance repeats of the neighbours may extend the run by a sample or two
    assert k0 - 3 <= run.start <= k0 and k1 <= run.stop <= k1 + 3
    assert run.first_line == run.start + 2
    with pytest.raises(RecordError) as err:
        check_for_fit(r)
    msg = str(err.value)
    assert "stuck" in msg and "'T_a'" in msg and f"lines {run.first_line}-" in msg
    assert err.value.line == run.first_line and err.value.column == "T_a"


def test_the_split_repair_cuts_the_stuck_stretch_out_and_says_so(rec):
    T = np.array(rec["T_b"])
    T[6000:7000] = T[6000]
    bad = Record(rec.t, {**rec.channels, "T_b": T}, sources=["frozen.csv"], rig=rec.rig)
    fixed = check_for_fit(bad, on_stuck="split")
    run = find_stuck(bad)[0]
    assert len(fixed) == len(bad) - (run.stop - run.start)
    assert len(fixed.segments) == 2
    assert "'T_b' stuck at" in fixed.segments[1].note
    assert fixed.segments[0].t1 < run.t0 and fixed.segments[1].t0 > run.t1
    assert any("cut out" in n for n in fixed.meta["notes"]) and fixed.meta["stuck"]
    assert not find_stuck(fixed)
    assert len(Data(fixed).pieces) == 2
    kept = check_for_fit(bad, on_stuck="ignore")
    assert kept is bad and kept.meta["stuck"]


def test_a_sensor_stuck_from_the_start_and_an_input_at_its_rail(rec):
    T = np.full(len(rec), 22.4)
    th = np.array(rec["theta"])
    th[2000:2600] = th.max() + 0.01          # pinned above everything else: the rail
    bad = Record(rec.t, {**rec.channels, "T_b": T, "theta": th}, sources=["r.csv"])
    runs = {r.channel: r for r in find_stuck(bad)}
    assert set(runs) == {"T_b", "theta"}
    assert runs["T_b"].start == 0 and runs["T_b"].stop == len(rec)
    assert runs["theta"].at_rail and "rail" in runs["theta"].describe()


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), hold=st.booleans())
def test_property_no_false_alarm_on_live_noisy_channels(seed, hold):
    """The default sensors (noise, quantisation) on random steps or on a drive held still."""
    u = np.full(int(10 * RATE), 1.5) if hold else None
    r = simulated_record(Model(), duration=10.0, seed=seed, u=u)
    assert find_stuck(r) == []
    assert find_implausible(r) == []
    assert check_for_fit(r) is r


def test_noise_free_records_hold_still_and_are_reported(rec):
    """Ideal sensors at a steady state repeat exactly: reported (documented), the user may ignore."""
    u = np.full(int(10 * RATE), 1.0)
    r = simulated_record(Model(), duration=10.0, seed=0, u=u,
                         sensors=Sensors(noise=False, quantise=False))
    assert find_stuck(r)
    assert check_for_fit(r, on_stuck="ignore") is r


# --- clock jumps, units, rig ------------------------------------------------------------------

def _with_sequence(record, seq, t=None):
    return Record(record.t if t is None else t, record.channels, {"sequence": seq},
                  sources=["bag"], rig=record.rig)


def test_a_clock_jump_shorter_than_a_gap_is_found_by_the_sequence(rec):
    seq = np.arange(len(rec))
    t = np.array(rec.t)
    t[5000:] += 3 / RATE                    # clock set 6 ms forward: not a gap (10 periods)
    jumped = _with_sequence(rec, seq, t)
    jumps = find_clock_jumps(jumped)
    assert [j.index for j in jumps] == [5000]
    assert jumps[0].step == pytest.approx(4 / RATE) and jumps[0].expected == pytest.approx(1 / RATE)
    with pytest.raises(RecordError, match="clock jump") as err:
        check_for_fit(jumped)
    assert err.value.index == 5000 and err.value.column == "t"
    split = check_for_fit(jumped, on_jump="split")
    assert [s.start for s in split.segments] == [0, 5000] and "clock jump" in split.segments[1].note
    # lost samples (a sequence gap with the time step to match) are not a jump
    lost = _with_sequence(rec, np.concatenate([seq[:5000], seq[5000:] + 3]), t)
    assert find_clock_jumps(lost) == []


@pytest.mark.parametrize("change, words", [
    (lambda c: {"theta": np.degrees(c["theta"]) + 90.0}, ["'theta'", "degrees"]),
    (lambda c: {"T_a": c["T_a"] + 273.15}, ["'T_a'", "kelvin"]),
    (lambda c: {"i_b": c["i_b"] * 1000}, ["'i_b'", "mA"]),
    (lambda c: {"i_a": c["i_a"] - 0.5}, ["'i_a'", "negative"]),
])
def test_values_in_the_wrong_units_are_refused(rec, change, words):
    bad = Record(rec.t, {**rec.channels, **change(rec.channels)}, sources=["r.csv"], rig=rec.rig)
    with pytest.raises(RecordError) as err:
        check_for_fit(bad)
    for w in words:
        assert w in str(err.value)


def test_a_drive_the_rig_would_clip_is_refused(rec):
    chans = {"u": np.array(rec["u"]) * 2.0, "theta": rec["theta"]}
    bad = Record(rec.t, chans, sources=["other_lab.csv"])
    with pytest.raises(RecordError, match="u_max is 4"):
        check_for_fit(bad, rig=Rig())
    assert check_for_fit(bad, rig=Rig(u_max=10.0, i_gain=0.04)) is bad


# --- huge files -------------------------------------------------------------------------------

def test_a_file_too_large_for_memory_is_refused_before_reading(tmp_path, rec):
    path = _csv(tmp_path, rec)
    size = path.stat().st_size
    need = check_size(path)
    assert need == int(LOAD_MEMORY["csv"][0] * size + LOAD_MEMORY["csv"][1])
    with pytest.raises(RecordError, match="GB of memory") as err:
        check_size(path, available=need - 1)
    assert err.value.file == str(path)
    huge = tmp_path / "huge.csv"
    with open(huge, "wb") as f:           # 64 GB, sparse: no disk is used
        f.write(path.read_bytes()[:4096])
        f.truncate(64 * 2 ** 30)
    with pytest.raises(RecordError, match=r"68\.72 GB on disk"):
        check_size(huge, available=16 * 2 ** 30)


MEMORY_SCRIPT = textwrap.dedent("""
    import sys
    from pathlib import Path
    from sma_core.record import read_csv
    from sma_core.bag import read_bag

    def peak():  # VmHWM: this process's peak resident size (ru_maxrss is inherited over fork)
        with open("/proc/self/status") as f:
            return next(int(l.split()[1]) * 1024 for l in f if l.startswith("VmHWM:"))

    kind, n, path = sys.argv[1], int(sys.argv[2]), Path(sys.argv[3])
    before = peak()
    r = (read_csv if kind == "csv" else read_bag)(path)
    after = peak()
    assert len(r) == n
    print(before, after)
""")


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["csv", "bag"])
def test_loading_memory_stays_within_the_guards_factor(tmp_path, kind):
    """Peak resident growth while loading 200 000 samples (400 s at 500 Hz), in a fresh
    process, against LOAD_MEMORY: the guard's estimate must not be an underestimate."""
    from sma_core.bag import write_bag
    n = 200_000
    rng = np.random.default_rng(0)
    chans = {c: rng.normal(size=n) + 40 for c in ("u", "i_a", "i_b", "theta", "T_a", "T_b")}
    path = tmp_path / f"big.{kind}"
    (write_csv if kind == "csv" else write_bag)(Record(np.arange(n) / RATE, chans), path)
    size = path.stat().st_size if path.is_file() else sum(f.stat().st_size for f in path.iterdir())
    out = subprocess.run([sys.executable, "-c", MEMORY_SCRIPT, kind, str(n), str(path)],
                         capture_output=True, text=True, timeout=600, env=dict(
                             os.environ, PYTHONPATH=os.pathsep.join(
                                 [SRC] + os.environ.get("PYTHONPATH", "").split(os.pathsep))))
    assert out.returncode == 0, out.stderr
    before, after = map(int, out.stdout.split())
    growth = max(after - before, 0)
    per_byte, fixed = LOAD_MEMORY[kind]
    print(f"{kind}: {size / 1e6:.1f} MB on disk, peak resident growth {growth / 1e6:.1f} MB; "
          f"guard {(per_byte * size + fixed) / 1e6:.1f} MB")
    assert growth <= per_byte * size + fixed


def _late_stamps(n, jitter, seed, step_at=0, step=0.0):
    """Host stamps of samples each late by up to ``jitter`` periods, a clock stepped by
    ``step`` periods from sample ``step_at``; stamped in the order received (a late sample
    delays the next ones), 1 us apart at least."""
    late = np.random.default_rng(seed).uniform(0.0, jitter, n)
    t = (np.arange(n) + late + np.where(np.arange(n) >= step_at, step, 0.0)) / RATE
    k = np.arange(n) * 1e-6
    return np.maximum.accumulate(t - k) + k


@settings(max_examples=30, deadline=None)
@given(jitter=st.floats(0.0, 5.0), seed=st.integers(0, 2**31 - 1))
def test_property_stamp_jitter_is_no_clock_jump(rec, jitter, seed):
    """Stamps of a host-stamped driver (a polled DAQ), each late by up to ``jitter`` periods
    and in the order received, carry no clock jump."""
    n = len(rec)
    t = _late_stamps(n, jitter, seed)
    assert find_clock_jumps(_with_sequence(rec, np.arange(n), t)) == []


@settings(max_examples=30, deadline=None)
@given(jitter=st.floats(0.0, 0.5), seed=st.integers(0, 2**31 - 1),
       jump=st.sampled_from([-0.8, 1.0, 3.0, 10.0]))
def test_property_a_lasting_clock_step_is_found_through_jitter(rec, jitter, seed, jump):
    """The same stamps with the clock stepped by ``jump`` periods at sample 6000: one jump,
    there."""
    n = len(rec)
    t = _late_stamps(n, jitter, seed, step_at=6000, step=jump)
    jumps = find_clock_jumps(_with_sequence(rec, np.arange(n), t))
    assert len(jumps) == 1 and abs(jumps[0].index - 6000) <= 2, jumps


# --- inputs are not sensors (issue 14.3) ------------------------------------------------------

def _held_command(seed, duration=8.0):
    """Holds of 1-1.5 s at random levels between sine pieces: commands that change every
    sample, then hold still, as a step test's do."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(duration * RATE)) / RATE
    u = 1.5 * np.sin(2 * np.pi * 0.7 * t)
    k = 0
    while k < t.size:
        k += int(rng.uniform(0.5, 1.0) * RATE)                 # a sine piece
        hold = int(rng.uniform(1.0, 1.5) * RATE)
        u[k:k + hold] = rng.uniform(-3.0, 3.0)
        k += hold
    return u


@pytest.fixture(scope="module")
def commanded():
    """A record whose currents are logged as commanded: exactly i_bias +- i_gain u, piecewise
    constant wherever the command holds (as many drivers log them)."""
    u = _held_command(11)
    r = simulated_record(Model(), duration=8.0, seed=11, u=u)
    i_a, i_b = Rig().i_bias + Rig().i_gain * u, Rig().i_bias - Rig().i_gain * u
    return Record(r.t, {**r.channels, "i_a": i_a, "i_b": i_b}, sources=["commanded.csv"],
                  rig=r.rig)


def test_currents_logged_as_commanded_are_no_stuck_sensor(commanded):
    assert find_stuck(commanded) == []
    assert check_for_fit(commanded) is commanded
    # the same holds, with the rig's drive law unknown (another bench's i_bias): still inputs,
    # since they change only when the command does
    other = Record(commanded.t, {**commanded.channels, "i_a": 0.3 + commanded["i_a"]},
                   sources=["other_bench.csv"])
    assert find_stuck(other) == []


def test_a_current_sensor_frozen_while_its_command_moves_is_still_stuck(commanded):
    u = np.array(commanded["u"])
    moving = np.flatnonzero(np.abs(np.diff(u)) > 0)
    k0 = int(moving[0])                     # the first sine piece: the command moves
    k1 = k0 + int(0.45 * RATE)
    assert np.all(np.diff(u[k0:k1]) != 0)
    i_a = np.array(commanded["i_a"])
    i_a[k0:k0 + 400] = i_a[k0]              # frozen for 0.8 s, into the hold that follows
    frozen = Record(commanded.t, {**commanded.channels, "i_a": i_a}, sources=["frozen_i.csv"])
    runs = find_stuck(frozen, min_seconds=0.3)
    assert [r.channel for r in runs] == ["i_a"] and runs[0].start == k0


def test_sma_identify_accepts_and_fits_a_record_with_commanded_currents(tmp_path, capsys,
                                                                      commanded):
    """By default (--on-stuck refuse): accepted, fitted, a report written."""
    path = write_csv(commanded, tmp_path / "commanded.csv")
    out = tmp_path / "report"
    code, err = _identify(["fit", str(path), "--out", str(out), "--workers", "1",
                           "--no-diagnosis", "--free", "C"], capsys)
    assert code == 0, err
    assert "stuck" not in err
    report = json.loads((out / "report.json").read_text())
    assert report["baseline"]["fit_percent"]["theta"] is not None
