"""Real measurements: the five isobaric Flexinol cycles, fitted together.

The baseline phase law (one set of transformation temperatures for every
stress) cannot follow cycles whose band moves with stress; the diagnosis must
name stress_dependent_transformation, adding it must make the cross-validated
error fall, and the fitted Clausius-Clapeyron slope must be a NiTi one.
"""

import json
from pathlib import Path

import pytest

from sma_core.identify.wire_test import diagnose_wire, fit_wire
from sma_core.record import read_wire_test

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "test" / "data" / "flexinol-isobaric"
FILES = sorted(DATA.glob("filtered_data_*MPa.txt"))

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def experiment():
    assert len(FILES) == 5, f"expected the five Flexinol files in {DATA}"
    return read_wire_test(FILES)


@pytest.fixture(scope="module")
def report(experiment):
    rep = diagnose_wire(experiment, max_steps=1)
    rep.pop("_fits")
    return rep


def test_the_files_are_read_as_they_are(experiment):
    assert sorted(round(s) for s in experiment.stress_levels()) == [50, 100, 150, 172, 200]
    assert all(w.kind == "isobaric" for w in experiment)


def test_the_diagnosis_names_the_stress_dependence(report):
    assert report["verdict"]["missing_effect"] == "stress_dependent_transformation"
    assert report["candidates"][0]["delta_bic"] < -10
    assert "thermal_expansion" in [c["effect"] for c in report["candidates"]]
    assert "latent_heat" in report["candidates_not_applicable"]


def test_the_error_falls_when_it_is_added(report):
    before, after = (s["fit_percent"]["strain"] for s in report["ladder"][:2])
    assert report["ladder"][1]["added"] == "stress_dependent_transformation"
    assert after > before + 10.0
    assert report["ladder"][1]["bic"] < report["ladder"][0]["bic"]


def test_the_stress_rate_is_a_niti_one(report):
    rate = report["physical_values"]["stress_rate_MPa_per_degC"]["value"]
    # literature: 6.5-10 MPa/degC for NiTi
    assert 6.5 <= rate <= 10.0


def test_the_baseline_error_lives_in_the_band_and_at_the_extreme_stresses(report):
    rows = {r["region"]: r for r in report["where_it_fails"]}
    assert rows["inside_band"]["share_of_error"] > rows["inside_band"]["share_of_time"]
    low = min(report["segments"]["stress_levels_MPa"])
    extreme = rows[f"stress_{low:.0f}MPa"]
    assert extreme["share_of_error"] > extreme["share_of_time"]


def test_one_band_fitted_to_all_stresses_is_worse_than_each_alone(experiment):
    together = fit_wire(experiment, cross_validate=False)
    alone = fit_wire(read_wire_test(FILES[:1]), cross_validate=False)
    assert alone.fit_percent > together.fit_percent_per_test[0]


def test_the_cli_writes_the_wire_report(tmp_path):
    from sma_core.cli.identify import main
    out = tmp_path / "wire"
    assert main(["diagnose", *map(str, FILES), "--out", str(out), "--quiet"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["verdict"]["missing_effect"] == "stress_dependent_transformation"
    for key in ("record", "baseline", "where_it_fails", "candidates", "verdict"):
        assert key in rep
    assert (out / "wire_compare.png").stat().st_size > 10_000
    assert "stress_dependent_transformation" in (out / "report.html").read_text()


def test_the_cli_gives_a_wire_test_the_steps_and_candidates_it_is_asked_for(tmp_path):
    """--max-steps and --exclude reach the wire-test diagnosis as they reach a record's (they
    were dropped: two steps over the whole catalogue whatever was asked)."""
    from sma_core.cli.identify import main
    out = tmp_path / "wire"
    assert main(["diagnose", *map(str, FILES), "--out", str(out), "--quiet", "--max-steps", "0",
                 "--exclude", "thermal_expansion"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert len(rep["ladder"]) == 1, rep["ladder"]
    assert rep["verdict"]["missing_effect"] == "stress_dependent_transformation"
    offered = {c["effect"] for c in rep["candidates"]}
    assert offered == {"stress_dependent_transformation"}, offered  # thermal_expansion withheld
