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


@pytest.mark.parametrize("name, channel", [("adam6024", "theta"), ("bench_serial", "current_a"),
                                           ("bench_modbus", "temperature_a")])
def test_cli_keeps_the_users_comments_and_layout(tmp_path, capsys, name, channel):
    """Issue 12.10: sma-calibrate dropped the user's YAML comments. Only the channel's
    calibration changes; every other line of the file is kept as written."""
    src = tmp_path / "map.yaml"
    text = default_map_path(name).read_text() + "# a note of mine at the end\n"
    src.write_text(text)
    rc = main([str(src), channel, "--point", "0", "0.0", "--point", "30000", "0.4",
               "--point", "60000", "0.8"])
    assert rc == 0, capsys.readouterr().err
    new = src.read_text()
    old_lines, new_lines = text.splitlines(), new.splitlines()
    # every comment of the user's file is still there, in order
    comments = [ln[ln.index("#"):] for ln in old_lines if "#" in ln]
    kept = [ln[ln.index("#"):] for ln in new_lines if "#" in ln]
    assert kept == comments
    # the lines outside the channel's calibration are unchanged
    def outside(lines):
        out, skip = [], None
        for k, ln in enumerate(lines):
            indent = len(ln) - len(ln.lstrip())
            if skip is not None and (indent > skip or not ln.strip()):
                continue
            skip = None
            if ln.strip().startswith("calibration:") and _in_channel(lines, k, channel):
                skip = indent
                continue
            out.append(ln.split("#")[0].rstrip())
        return out
    assert outside(new_lines) == outside(old_lines)
    cmap, orig = load_channel_map(src), load_channel_map(default_map_path(name))
    fit = fit_linear([0, 30000, 60000], [0.0, 0.4, 0.8])
    section = "inputs" if channel in cmap.inputs else "outputs"
    cal = getattr(cmap, section)[channel].calibration
    assert (cal.gain, cal.offset) == (fit.gain, fit.offset)     # exactly, through the text
    others = {k: v for k, v in getattr(cmap, section).items() if k != channel}
    assert others == {k: v for k, v in getattr(orig, section).items() if k != channel}


def _in_channel(lines, k, channel):
    """True when line ``k`` (a calibration key) is under ``channel:``."""
    indent = len(lines[k]) - len(lines[k].lstrip())
    for prev in reversed(lines[:k]):
        p_indent = len(prev) - len(prev.lstrip())
        if prev.strip() and p_indent < indent:
            return prev.strip().startswith(f"{channel}:")
    return False


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_written_maps_and_csvs_honour_the_umask(tmp_path, capsys, umask):
    """Issue 12.10: CSVs and rewritten channel maps were created 0600 (mkstemp's mode)."""
    import os

    from sma_core.record import Record, write_csv
    old = os.umask(umask)
    try:
        src = tmp_path / "map.yaml"
        src.write_text(default_map_path("bench_modbus").read_text())
        os.chmod(src, 0o666 & ~umask)
        assert main([str(src), "theta", "--point", "1", "0", "--point", "2", "1",
                     "--output", str(tmp_path / "new.yaml")]) == 0
        assert main([str(src), "theta", "--point", "1", "0", "--point", "2", "1"]) == 0
        csv_path = write_csv(Record(np.arange(3.0), {"u": np.zeros(3), "theta": np.zeros(3)}),
                             tmp_path / "r.csv")
    finally:
        os.umask(old)
    for p in (tmp_path / "new.yaml", src, csv_path):
        assert os.stat(p).st_mode & 0o777 == 0o666 & ~umask, (p, oct(os.stat(p).st_mode))
