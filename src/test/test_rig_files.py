"""Shipped rigs found by name from any directory, and rig files by path (issue 12 items 1, 3)."""

import pytest

from sma_core.bench import DEFAULT_RIG
from sma_core.rig import Rig, RigError, load_rig, rig_path, shipped_rigs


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
