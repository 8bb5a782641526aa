"""sma-identify diagnose --exclude / design and sma-experiment profile, as a user types them.

Bad input is refused with exit status 2 and nothing written; one end-to-end
run on a record of the independent bench (latent heat on, the whole catalogue
withheld) writes report.json with the spec's ``discovery`` and ``experiment``
sections, the effect file it names loads as ``--effects file.py:Class``, the
profile it names is a ``t,u`` CSV that ``sma-experiment profile`` plays, and
the HTML page shows both sections. The discovery itself is held to what
test_identify_discovery holds its cases to (the heat link named, the term of latent
heat's form found, the held-out fit within FLOOR_MARGIN of the bench's noise floor on
T_a and T_b, delta BIC below -10): this run is that test's latent heat case, through
the command line (which is why that case is a study).
"""

import json

import pytest

from independent_bench import make_record
from sma_core.cli import experiment as experiment_cli
from sma_core.cli import identify as identify_cli
from sma_core.effects import EFFECTS, resolve_effect
from sma_core.experiments.profile import load_profile
from sma_core.record import load_record

#: Held-out fit within this many points of the noise floor (test_identify_discovery's bar).
FLOOR_MARGIN = 0.2


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    return make_record(tmp_path_factory.mktemp("cli"), effects=["latent_heat"], seed=6,
                       duration=24.0)


def test_an_unknown_excluded_effect_is_refused(bench, tmp_path, capsys):
    out = tmp_path / "rep"
    code = identify_cli.main(["diagnose", str(bench.csv), "--rig", str(bench.rig),
                              "--exclude", "latent_heat,latent_haet", "--out", str(out)])
    assert code == 2 and not out.exists()
    assert "latent_haet" in capsys.readouterr().err


def test_design_needs_two_different_candidates(bench, tmp_path, capsys):
    out = tmp_path / "d"
    code = identify_cli.main(["design", str(bench.csv), "--rig", str(bench.rig), "--between",
                              "latent_heat", "--duration", "10", "--out", str(out)])
    assert code == 2 and not out.exists()
    assert "two different effects" in capsys.readouterr().err


def test_a_bad_profile_is_refused_with_its_line(tmp_path, capsys):
    p = tmp_path / "p.csv"
    p.write_text("t,u\n0,1\n0.5,nan\n")
    code = experiment_cli.main(["profile", "--profile", str(p), "--out", str(tmp_path / "o")])
    assert code == 2
    assert "line 3, column 2" in capsys.readouterr().err


@pytest.mark.slow
def test_diagnose_writes_discovery_and_experiment_that_the_suite_can_use(bench, tmp_path):
    out = tmp_path / "rep"
    code = identify_cli.main(["diagnose", str(bench.csv), "--rig", str(bench.rig), "--exclude",
                              ",".join(EFFECTS), "--max-steps", "0", "--experiment-duration",
                              "10", "--out", str(out), "--quiet"])
    assert code == 0
    rep = json.loads((out / "report.json").read_text())
    v = rep["verdict"]
    assert v["missing_effect"] is None and v["not_in_catalogue"] is True and v["link"]
    assert "heat" in v["links"], v
    d = rep["discovery"]
    for key in ("link", "terms", "fit_percent", "delta_bic", "effect_file"):
        assert key in d
    assert d["survived"] and d["terms"][0]["unit"] and d["terms"][0]["coefficient"] is not None
    forms = " ".join(t["known_as"] or "" for t in d["terms"])
    assert "latent heat" in forms, (forms, [t["key"] for t in d["terms"]])
    for c in ("T_a", "T_b"):
        assert d["fit_percent"][c] >= bench.noise_floor[c] - FLOOR_MARGIN, (c, d["fit_percent"],
                                                                          bench.noise_floor)
    assert d["delta_bic"] < -10
    eff = resolve_effect(str(out / d["effect_spec"]))
    assert eff.name == d["effect_name"]
    x = rep["experiment"]
    for key in ("why", "profile_file", "predicted_separation"):
        assert key in x
    prof = load_profile(out / x["profile_file"], u_max=4.0)
    assert prof.duration == pytest.approx(10.0, abs=0.02)
    played = tmp_path / "played"
    assert experiment_cli.main(["profile", "--profile", str(out / x["profile_file"]),
                                "--out", str(played)]) == 0
    rec = load_record([str(played / "record.csv")])
    assert rec.t[-1] == pytest.approx(10.0, abs=0.01)
    page = (out / "report.html").read_text()
    assert "Beyond the catalogue" in page and "The next experiment" in page
