"""Least-squares gain/offset and the sma-calibrate CLI (sma_core.daq.calibrate)."""

import numpy as np
import pytest

from sma_core.daq.calibrate import CalibrationError, fit_linear, main, read_points
from sma_core.daq.channels import default_map_path, load_channel_map


def test_fit_recovers_gain_and_offset_with_noise_and_reports_residuals():
    rng = np.random.default_rng(3)
    raw = np.linspace(1000, 60000, 9)
    si = 9.6e-5 * raw - 3.1 + rng.normal(0, 1e-4, raw.size)
    fit = fit_linear(raw, si)
    assert fit.gain == pytest.approx(9.6e-5, rel=2e-3)
    assert fit.offset == pytest.approx(-3.1, abs=3e-4)
    assert np.allclose(fit.residuals, fit.gain * raw + fit.offset - si)
    assert 2e-5 < fit.rms < 3e-4  # the noise level, neither zero nor huge
    assert not fit.exact
    # Least squares: the residuals are orthogonal to the design matrix.
    assert abs(np.sum(fit.residuals)) < 1e-9 and abs(np.dot(fit.residuals, raw)) < 1e-4


def test_two_points_fit_exactly():
    fit = fit_linear([0, 4095], [0.0, 1.0])
    assert fit.exact and fit.max_abs < 1e-12
    assert fit.gain == pytest.approx(1 / 4095)


@pytest.mark.parametrize("raw, si, message", [
    ([1.0], [2.0], "at least two points"),
    ([5, 5, 5], [1, 2, 3], "same raw code"),
    ([1, 2], [1, float("nan")], "point 2: SI value nan is not finite"),
    ([1, 2, 3], [1, 1, 1], "gain 0"),
    ([1, 2, 3], [1, 2], "3 raw values but 2"),
])
def test_bad_points_are_refused(raw, si, message):
    with pytest.raises(CalibrationError, match=message):
        fit_linear(raw, si)


def test_read_points_csv(tmp_path):
    p = tmp_path / "pts.csv"
    p.write_text("raw,si\n0,0.0\n# comment\n\n4095,1.0\n")
    raw, si = read_points(p)
    assert raw.tolist() == [0, 4095] and si.tolist() == [0.0, 1.0]
    p.write_text("raw,si\n0,0.0\n4095,x\n")
    with pytest.raises(CalibrationError, match=r"pts.csv:3: .* is not two numbers"):
        read_points(p)
    p.write_text("0,0.0,1\n")
    with pytest.raises(CalibrationError, match=r"pts.csv:1: expected two columns"):
        read_points(p)


def test_cli_writes_a_loadable_map_with_the_fit(tmp_path, capsys):
    src = tmp_path / "map.yaml"
    src.write_text(default_map_path("bench_modbus").read_text())
    out = tmp_path / "new.yaml"
    rc = main([str(src), "theta", "--point", "10000", "-2.0", "--point", "32768", "0.1",
               "--point", "55000", "2.0", "--output", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "residual" in text and "rms" in text
    cmap = load_channel_map(out)
    cal = cmap.inputs["theta"].calibration
    fit = fit_linear([10000, 32768, 55000], [-2.0, 0.1, 2.0])
    assert cal.gain == pytest.approx(fit.gain) and cal.offset == pytest.approx(fit.offset)
    assert cal.fit["points"] == [[10000, -2.0], [32768, 0.1], [55000, 2.0]]
    assert cal.fit["rms_residual"] == pytest.approx(fit.rms)
    # Everything else is unchanged.
    orig = load_channel_map(src)
    assert cmap.inputs["torque"] == orig.inputs["torque"] and cmap.device == orig.device


def test_cli_errors_leave_the_map_alone(tmp_path, capsys):
    src = tmp_path / "map.yaml"
    text = default_map_path("bench_serial").read_text()
    src.write_text(text)
    assert main([str(src), "theta", "--point", "1", "1"]) == 2
    assert "at least two points" in capsys.readouterr().err
    assert main([str(src), "nope", "--point", "1", "1", "--point", "2", "2"]) == 2
    assert "no channel 'nope'" in capsys.readouterr().err
    assert main([str(src), "current_a", "--live", "--at", "0", "--at", "1"]) == 2
    assert "--live reads inputs" in capsys.readouterr().err
    assert src.read_text() == text
