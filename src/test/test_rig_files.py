"""Shipped rigs found by name from any directory, and rig files by path (issue 12 items 1, 3)."""

import pytest

from sma_core.bench import DEFAULT_RIG
from sma_core.model import Model
from sma_core.rig import FITTED_RIG, Rig, RigError, dump_rig, load_rig, rig_path, shipped_rigs


def test_shipped_rigs_load_by_name_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert {"default", "torque"} <= set(shipped_rigs())
    assert load_rig("default").to_mapping() == Rig().to_mapping()
    torque = load_rig("torque")
    assert torque.k_load == 0.02
    assert {k: v for k, v in torque.to_mapping().items() if k != "k_load"} == \
        {k: v for k, v in Rig().to_mapping().items() if k != "k_load"}


def test_the_simulated_bench_default_rig_has_the_papers_elastic_load():
    assert load_rig(DEFAULT_RIG).k_load == pytest.approx(0.02)


def test_a_path_is_a_path_and_an_existing_file_wins_over_a_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "torque").write_text("k_load: 0.5\n")      # a file named like a shipped rig
    assert load_rig("torque").k_load == 0.5
    (tmp_path / "mine.yaml").write_text("k_load: 0.1\n")
    assert load_rig("mine.yaml").k_load == 0.1
    assert rig_path("sub/rig.yaml").as_posix() == "sub/rig.yaml"


def test_an_unknown_name_lists_the_shipped_rigs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(RigError, match="no shipped rig of that name.*default.*torque"):
        load_rig("no_such_rig")
    with pytest.raises(RigError, match="cannot read"):
        load_rig("no_such_rig.yaml")


def test_a_rig_file_states_tolerances_and_the_documented_ones_fill_the_rest(tmp_path):
    path = tmp_path / "lab.yaml"
    path.write_text("R: 30.5\nh: 7.0\ntolerances:\n  R: 0.3\n  prestrain: 0\n")
    rig = load_rig(path)
    assert rig.R == 30.5 and rig.tolerance("R") == 0.3
    assert rig.tolerance("h") == 1.4 and rig.tolerance("prestrain") == 0.0
    assert rig.to_mapping() == Rig(R=30.5).to_mapping()       # the section is not a constant
    again = tmp_path / "again.yaml"
    dump_rig(rig, again)
    assert load_rig(again).tolerances == rig.tolerances
    assert rig.replace(R=31.0).tolerance("R") == 0.3


@pytest.mark.parametrize("text, place, words", [
    ("R: 30.5\ntolerances:\n  Q: 1\n", ":3:3:", "unknown rig key 'Q'"),
    ("R: 30.5\ntolerances:\n  h: -2\n", ":3:3:", "must be a number >= 0"),
    ("R: 30.5\ntolerances:\n  h: many\n", ":3:3:", "must be a number >= 0"),
    ("tolerances: 3\n", ":1:1:", "must be a mapping"),
    ("R: 30.5\nh: 7.0\nx: 1\n", ":3:1:", "unknown rig key(s) 'x'"),
    ("R: 30.5\nh: 7000\n", ":2:1:", "'h' = 7000.0"),
    ("R: [1,\n", ":2:1:", "not valid YAML"),
])
def test_a_bad_rig_file_is_refused_at_its_line_and_column(tmp_path, text, place, words):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(RigError) as err:
        load_rig(path)
    assert str(err.value).startswith(str(path) + place), str(err.value)
    assert words in str(err.value)


def test_the_default_free_set_holds_a_constant_the_rig_file_states_exact(tmp_path):
    path = tmp_path / "exact.yaml"
    path.write_text("tolerances:\n  prestrain: 0\n")
    assert set(FITTED_RIG) == {"R", "h", "wire_length", "prestrain"}
    assert set(FITTED_RIG) <= set(Model().default_free())
    assert "prestrain" not in Model(load_rig(path)).default_free()
