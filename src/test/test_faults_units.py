"""Records wrong in their numbers, not their form (issue 14): units and absurd values per file.

Each damaged record goes through ``sma-identify`` as a user's would: refused with
exit status 2, the damaged file named (not the first file of the experiment),
its line (CSV, wire test) or sample (bag) and its column, no traceback and no
report directory. Property tests (hypothesis): a unit error in any one of
several files is blamed on that file, and only on it.

Where the records come from:

* measurement CSVs and bags: :func:`independent_bench`, a plain numpy
  generator written here (explicit Euler of the heat balance, a static sigmoid
  phase law, a quasi-static shaft angle, white sensor noise), not the suite's
  kernel. The unit checks judge the form of the numbers (scales, bounds, the
  rig's geometry and thermal time constant), so a simple generator whose
  numbers are in the right ranges is enough; the CSVs are written with the
  standard ``csv`` module, not ``write_csv``;
* wire tests: the five real Flexinol files of ``shared/data/flexinol-isobaric``,
  copied and damaged one at a time.
"""

import csv
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sma_core.cli import identify as identify_cli
from sma_core.record import Record, RecordError, load_record, read_csv, read_wire_test
from sma_core.record_checks import check_for_fit, find_implausible, find_implausible_wire
from sma_core.records.plausibility import geometric_angle, max_current, max_torque, thermal_time_constant
from sma_core.rig import Rig

RATE = 500.0
FLEXINOL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "flexinol-isobaric"
if not FLEXINOL.is_dir():
    FLEXINOL = Path("/work/shared/data/flexinol-isobaric")
FLEXINOL_FILES = sorted(FLEXINOL.glob("*.txt"))


# --- an independent bench -------------------------------------------------------------------

def independent_bench(seed: int, duration: float = 10.0, *, cold: bool = False,
                      torque: bool = False) -> dict[str, np.ndarray]:
    """Columns of a plausible record of the default bench, from first principles.

    Drive: ramps between random targets in [-3, 3], currents by the drive law
    0.4 +- 0.1 u (``cold``: 0.25 +- 0.02 u with u in [-0.5, 0.5], wires that stay
    near the room). Heat balance per length (eq. 5 of the spec, explicit Euler):
    m c dT/dt = i^2 R - h A (T - 24) - C (T - 15). Phase: xi = 1 / (1 + exp((T - 55)/5)),
    no hysteresis. Angle: 0.6 (eps0 l0 / r) (xi_b - xi_a) (``cold``: a 0.004 rad
    thermal wobble). Noise: 1 mA, 0.1 degC, 2e-4 rad."""
    rng = np.random.default_rng(seed)
    n = int(duration * RATE)
    t = np.arange(n) / RATE
    knots = np.arange(0.0, duration + 2.0, rng.uniform(0.5, 1.5))
    amp = 0.5 if cold else 3.0
    u = np.interp(t, knots, rng.uniform(-amp, amp, knots.size))
    bias, gain = (0.25, 0.02) if cold else (0.4, 0.1)
    i_a, i_b = bias + gain * u, bias - gain * u
    m_c = 6450.0 * math.pi * 0.2e-3 ** 2 / 4 * 837.0          # J/(m*degC)
    hA, C, R = 7.0 * math.pi * 0.2e-3, 0.2, 30.0
    T = np.empty((n, 2))
    T[0] = [(i * i * R + hA * 24.0 + C * 15.0) / (hA + C) for i in (i_a[0], i_b[0])]
    dt = 1.0 / RATE
    for k in range(1, n):
        i = np.array([i_a[k - 1], i_b[k - 1]])
        T[k] = T[k - 1] + dt / m_c * (i * i * R - hA * (T[k - 1] - 24.0) - C * (T[k - 1] - 15.0))
    xi = 1.0 / (1.0 + np.exp((T - 55.0) / 5.0))
    theta_geo = 0.02 * 0.150 / 4.5e-3
    theta = (0.004 * np.sin(2 * np.pi * 0.3 * t) if cold
             else 0.6 * theta_geo * (xi[:, 1] - xi[:, 0]))
    cols = {"t": t, "u": u,
            "i_a": i_a + 1e-3 * rng.standard_normal(n), "i_b": i_b + 1e-3 * rng.standard_normal(n),
            "theta": theta + 2e-4 * rng.standard_normal(n),
            "T_a": T[:, 0] + 0.1 * rng.standard_normal(n),
            "T_b": T[:, 1] + 0.1 * rng.standard_normal(n)}
    if torque:
        cols["torque"] = 0.02 * theta + 1e-5 * rng.standard_normal(n)
    return cols


def write_plain_csv(path: Path, cols: dict[str, np.ndarray]) -> Path:
    """The columns as a CSV of the spec, written with the csv module (not the suite's writer)."""
    names = list(cols)
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(names)
        w.writerows(zip(*(map(repr, np.asarray(cols[c], dtype=float).tolist()) for c in names)))
    return path


# --- the damages ----------------------------------------------------------------------------

def _one_cell(column, value):
    def damage(cols, rng):
        k = int(rng.integers(100, cols["t"].size - 100))
        cols[column] = cols[column].copy()
        cols[column][k] = value
        return k
    return damage


def _scale(column, f, where):
    """Apply ``f`` to ``column``; the sample named is ``where(new column)``."""
    def damage(cols, rng):
        cols[column] = f(cols[column])
        return int(where(cols[column]))
    return damage


def _first_over(bound):
    return lambda a: np.flatnonzero(np.abs(a) > bound)[0]


I_TOP = 1.5 * max_current(Rig()) + 0.05        # A: the current bound of the default rig
#: kind -> (damage(cols, rng) -> sample named, column, words in the message, generator options)
DAMAGES = {
    "kelvin": (_scale("T_a", lambda a: a + 273.15, np.argmin), "T_a", ["kelvin"], {}),
    "degrees": (_scale("theta", np.degrees, _first_over(2 * math.pi)), "theta", ["degrees"], {}),
    "degrees-small-motion": (_scale("theta", np.degrees, np.argmax), "theta",
                             ["degrees", "transform"], {"cold": True}),
    "milliamperes": (_scale("i_b", lambda a: 1000 * a, _first_over(I_TOP)), "i_b", ["mA"], {}),
    "drive-beyond-u_max": (_scale("u", lambda a: 2.0 * a, _first_over(4.0)), "u", ["u_max"], {}),
    "torque-in-Nmm": (_scale("torque", lambda a: 1000 * a, _first_over(max_torque(Rig()))),
                      "torque", ["N*mm"], {"torque": True}),
    "time-in-ms": (_scale("t", lambda a: 1000 * a, lambda a: 1), "t", ["ms"], {}),
    "time-in-ks": (_scale("t", lambda a: a / 1000, lambda a: 1), "t", ["ks"], {}),
    "absurd-temperature": (_one_cell("T_b", 1e308), "T_b", ["absurd"], {}),
    "absurd-current": (_one_cell("i_a", 7.5), "i_a", ["absurd"], {}),
    "absurd-angle": (_one_cell("theta", -40.0), "theta", ["absurd"], {}),
}


def _identify(args, capsys):
    code = identify_cli.main(args)
    return code, capsys.readouterr().err


@pytest.mark.parametrize("kind", sorted(DAMAGES))
def test_a_unit_error_in_the_second_file_is_refused_naming_it(tmp_path, capsys, kind):
    damage, column, words, opts = DAMAGES[kind]
    good = write_plain_csv(tmp_path / "run1.csv", independent_bench(1, **opts))
    assert find_implausible(read_csv(good)) == []              # the clean file is plausible
    cols = independent_bench(2, **opts)
    k = damage(cols, np.random.default_rng(7))
    bad = write_plain_csv(tmp_path / "run2.csv", cols)
    out = tmp_path / "report"
    code, err = _identify(["fit", str(good), str(bad), "--out", str(out), "--quiet",
                           "--workers", "1"], capsys)
    assert code == 2, err
    assert f"{bad}, line {k + 2}, column {column!r}" in err, err
    assert f"{good}," not in err, err                       # the clean file is not blamed
    for w in words:
        assert w in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


@pytest.mark.parametrize("kind", ["kelvin", "absurd-temperature", "time-in-ms"])
def test_a_unit_error_in_a_bag_is_refused_naming_its_sample(tmp_path, capsys, kind):
    from sma_core.bag import write_bag
    damage, column, words, opts = DAMAGES[kind]
    cols = independent_bench(3, **opts)
    good = write_bag(Record.from_columns(cols), tmp_path / "good_bag")
    k = damage(cols, np.random.default_rng(8))
    bad = write_bag(Record.from_columns(cols), tmp_path / "bad_bag")
    out = tmp_path / "report"
    code, err = _identify(["fit", str(good), str(bad), "--out", str(out), "--quiet"], capsys)
    assert code == 2, err
    assert f"{bad}, sample {k}, column {column!r}" in err, err
    assert all(w in err for w in words) and "Traceback" not in err, err
    assert not out.exists()


def test_one_absurd_value_is_refused_not_absorbed_by_a_scale(tmp_path):
    """T_a = 1e308 once: refused at its line (before, the channel's scale became infinite and
    the thermal stage's cost 0)."""
    cols = independent_bench(4)
    cols["T_a"] = cols["T_a"].copy()
    cols["T_a"][1234] = 1e308
    rec = read_csv(write_plain_csv(tmp_path / "r.csv", cols))
    with pytest.raises(RecordError) as err:
        check_for_fit(rec)
    assert err.value.line == 1236 and err.value.column == "T_a"
    assert "absurd" in str(err.value)


# --- several files: the blame is on the damaged one -------------------------------------------

@pytest.fixture(scope="module")
def clean_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("clean")
    return [independent_bench(10 + j, duration=4.0) for j in range(4)], d


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 4), which=st.data(), kind=st.sampled_from(
    ["kelvin", "degrees", "milliamperes", "drive-beyond-u_max", "time-in-ms", "time-in-ks",
     "absurd-temperature", "absurd-current"]), seed=st.integers(0, 2**31 - 1))
def test_property_a_unit_error_in_any_one_file_is_blamed_on_that_file(clean_files, n, which,
                                                                       kind, seed):
    cols_list, d = clean_files
    bad_at = which.draw(st.integers(0, n - 1))
    damage, column, _, _ = DAMAGES[kind]
    paths = []
    for j in range(n):
        cols = {c: a.copy() for c, a in cols_list[j].items()}
        if j == bad_at:
            k = damage(cols, np.random.default_rng(seed))
        paths.append(write_plain_csv(d / f"p{seed}_{j}.csv", cols))
    found = find_implausible(load_record(paths))
    assert found, kind
    assert {f.source for f in found} == {str(paths[bad_at])}, [f.describe() for f in found]
    assert found[0].column == column and found[0].line == k + 2, found[0].describe()


# --- wire tests: the real Flexinol files ------------------------------------------------------

def _flexinol_copy(dest: Path) -> list[Path]:
    dest.mkdir(parents=True, exist_ok=True)
    return [Path(shutil.copy(f, dest / f.name)) for f in FLEXINOL_FILES]


def _edit_wire(path: Path, column: str, f, row: int | None = None) -> None:
    """Apply ``f`` to ``column`` (every row, or one data row) of a whitespace-separated wire
    test file, keeping its CRLF line ends."""
    lines = path.read_bytes().decode().split("\r\n")
    names = lines[0].split()
    j = names.index(column)
    for k in range(1, len(lines)):
        cells = lines[k].split()
        if cells and (row is None or k - 1 == row):
            cells[j] = repr(f(float(cells[j])))
            lines[k] = " ".join(cells)
    path.write_bytes("\r\n".join(lines).encode())


def test_the_real_flexinol_files_load_unchanged_and_are_plausible():
    exp = read_wire_test(*FLEXINOL_FILES)
    assert find_implausible_wire(exp) == []
    for test, f in zip(exp, FLEXINOL_FILES):
        table = np.loadtxt(f, skiprows=1)
        np.testing.assert_array_equal(test.T, table[:, 0])
        np.testing.assert_array_equal(test.strain, table[:, 1])
        np.testing.assert_array_equal(test.stress, table[:, 2])


WIRE_DAMAGES = {
    "kelvin": ("Temperature", lambda x: x + 273.15, None, ["kelvin"]),
    "stress-in-Pa": ("Stress", lambda x: x * 1e6, None, ["Pa"]),
    "strain-in-percent": ("Strain", lambda x: x * 100, None, ["%"]),
    "absurd-temperature": ("Temperature", lambda x: 1e308, 321, ["absurd"]),
    "absurd-stress": ("Stress", lambda x: 9.9e5, 17, ["absurd"]),
}


@pytest.mark.parametrize("kind", sorted(WIRE_DAMAGES))
def test_a_wire_test_in_the_wrong_units_is_refused_naming_the_file(tmp_path, capsys, kind):
    """Before: a wire test in kelvin got a confident wrong verdict; stress in Pa and strain
    in % were taken silently."""
    column, f, row, words = WIRE_DAMAGES[kind]
    files = _flexinol_copy(tmp_path / "wire")
    bad = files[3]
    _edit_wire(bad, column, f, row)
    exp = read_wire_test(*files)
    found = find_implausible_wire(exp)
    assert {x.source for x in found} == {str(bad)}
    out = tmp_path / "report"
    code, err = _identify(["diagnose", *map(str, files), "--out", str(out), "--quiet"], capsys)
    assert code == 2, err
    assert f"{bad}, line " in err and f"column {column!r}" in err, err
    if row is not None:
        assert f"{bad}, line {row + 2}, column {column!r}" in err, err
    assert all(w in err for w in words) and "Traceback" not in err, err
    assert not out.exists()


@settings(max_examples=20, deadline=None)
@given(which=st.integers(0, len(FLEXINOL_FILES) - 1), kind=st.sampled_from(sorted(WIRE_DAMAGES)))
def test_property_a_damaged_flexinol_file_is_blamed_on_that_file(tmp_path_factory, which, kind):
    column, f, row, _ = WIRE_DAMAGES[kind]
    files = _flexinol_copy(tmp_path_factory.mktemp("wire"))
    _edit_wire(files[which], column, f, row)
    found = find_implausible_wire(read_wire_test(*files))
    assert found and {x.source for x in found} == {str(files[which])}
    assert found[0].column == column


# --- the rig's own scales ----------------------------------------------------------------------

def test_the_scales_come_from_the_rig():
    rig = Rig()
    # tau = m_w c_p / (h A + C): 2.026e-4 kg/m * 837 / (7 * 6.283e-4 + 0.2) = 0.830 s
    assert thermal_time_constant(rig) == pytest.approx(0.8298, rel=1e-3)
    assert geometric_angle(rig) == pytest.approx(0.02 * 0.150 / 4.5e-3)
    # a bench with wires twice as long turns its shaft twice as far: a span the default
    # rig refuses is that bench's
    cols = independent_bench(5)
    cols["theta"] = 3.2 * cols["theta"]
    rec = Record.from_columns(cols, sources=["long_wires.csv"])
    assert [f.column for f in find_implausible(rec)] == ["theta"]
    assert find_implausible(rec, rig.replace(wire_length=0.3)) == []
