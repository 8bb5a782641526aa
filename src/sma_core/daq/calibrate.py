"""Calibration of a channel: gain and offset from known points, and the ``sma-calibrate`` CLI.

The channel maps raw codes to SI by ``SI = gain * raw + offset``. Given n >= 2
points (raw_k, SI_k) the least-squares fit minimises

    sum_k (gain * raw_k + offset - SI_k)^2                                  (C1)

(``numpy.linalg.lstsq`` on the design matrix [raw, 1]). Its residuals
``r_k = gain * raw_k + offset - SI_k`` (SI units) show a non-linear sensor or a
misread point; with exactly two points the fit is exact and says nothing about
either, so use three or more.

Inputs are calibrated against a reference (set the shaft to known angles with a
protractor or indexing plate, hang known masses on the load-cell arm, put the
thermocouple in a bath of known temperature). Outputs the other way round:
write known codes and measure what comes out (the current with an ammeter),
then the points are (code, measured SI) all the same.

CLI::

    sma-calibrate MAP.yaml theta --point 12000 -1.0 --point 32768 0.0 --point 53500 1.0
    sma-calibrate MAP.yaml current_a --points measured.csv --output new_map.yaml
    sma-calibrate MAP.yaml theta --live --at -1.0 --at 0 --at 1.0   # reads the device

``--points`` reads a CSV of two columns ``raw,si`` (header optional). ``--live``
opens the device of the map (outputs held safe throughout), and for each
``--at`` value asks you to set that SI value and averages ``--samples`` raw
readings. The map is written atomically (in place unless ``--output``), with
the points, residuals and date under the channel's ``calibration.fit``; the
rest of the file stays as the user wrote it, comments included
(:func:`write_calibration`).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime
import io
import math
import sys
from pathlib import Path

import numpy as np
from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap, CommentedSeq

from ..files import atomic_file
from .channels import UNITS, ChannelMapError, Linear, load_channel_map, parse_channel_map


class CalibrationError(ValueError):
    """Points that cannot give a calibration; the message says why."""


@dataclasses.dataclass(frozen=True)
class LinearFit:
    """Result of eq. C1: gain, offset and the residual of each point (SI units)."""

    gain: float
    offset: float
    raw: np.ndarray
    si: np.ndarray
    residuals: np.ndarray

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.residuals ** 2)))

    @property
    def max_abs(self) -> float:
        return float(np.max(np.abs(self.residuals)))

    @property
    def exact(self) -> bool:
        """Two points: the line passes through both, residuals carry no information."""
        return self.raw.size == 2

    def calibration(self) -> Linear:
        fit = {"method": "least squares, sma-calibrate", "points": [[_num(r), _num(s)] for r, s in
                                                                     zip(self.raw, self.si)],
               "rms_residual": self.rms, "max_abs_residual": self.max_abs,
               "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds")}
        return Linear(self.gain, self.offset, fit)


def _num(x):
    x = float(x)
    return int(x) if x.is_integer() else x


def fit_linear(raw, si) -> LinearFit:
    """Gain and offset of SI = gain * raw + offset by least squares (eq. C1)."""
    raw = np.asarray(raw, dtype=float).ravel()
    si = np.asarray(si, dtype=float).ravel()
    if raw.size != si.size:
        raise CalibrationError(f"{raw.size} raw values but {si.size} SI values")
    if raw.size < 2:
        raise CalibrationError(f"a gain and an offset need at least two points, got {raw.size}")
    for name, a in (("raw", raw), ("SI", si)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise CalibrationError(f"point {bad[0] + 1}: {name} value {float(a[bad[0]])!r} "
                                   "is not finite")
    if np.ptp(raw) == 0:
        raise CalibrationError(f"every point has the same raw code {raw[0]:g}: the gain is "
                               "undetermined; take points across the range")
    if np.ptp(si) == 0:
        raise CalibrationError(f"every point has the same SI value {si[0]:g}: the SI values do "
                               "not change with the raw codes (gain 0)")
    A = np.column_stack([raw, np.ones_like(raw)])
    (gain, offset), *_ = np.linalg.lstsq(A, si, rcond=None)
    if gain == 0 or not math.isfinite(gain):
        raise CalibrationError("the SI values do not change with the raw codes: gain 0")
    return LinearFit(float(gain), float(offset), raw, si, gain * raw + offset - si)


def read_points(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """A CSV of ``raw,si`` rows (a header line is allowed); errors name the line."""
    raw, si = [], []
    with open(path, newline="") as f:
        for lineno, row in enumerate(csv.reader(f), start=1):
            if not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#"):
                continue
            if len(row) != 2:
                raise CalibrationError(f"{path}:{lineno}: expected two columns raw,si, "
                                       f"got {len(row)}")
            try:
                r, s = float(row[0]), float(row[1])
            except ValueError:
                if lineno == 1:
                    continue  # header
                raise CalibrationError(f"{path}:{lineno}: {row!r} is not two numbers") from None
            raw.append(r)
            si.append(s)
    return np.array(raw), np.array(si)


def live_points(cmap, channel: str, at: list[float], samples: int, ask=input, out=None):
    """Average ``samples`` raw readings of ``channel`` at each reference value (outputs safe)."""
    from .backend import DeviceError
    from .device import make_backend
    out = out or sys.stdout
    backend = make_backend(cmap)
    try:
        backend.open(50.0 if cmap.backend == "modbus" else 100.0)
    except DeviceError as exc:
        raise CalibrationError(f"cannot open the device: {exc}") from exc
    raw = []
    try:
        for value in at:
            ask(f"set {channel} to {value:g} {UNITS[channel]} and press Enter ")
            codes = []
            while len(codes) < samples:
                try:
                    s = backend.read()
                    backend.write({**{n: ch.safe_code() for n, ch in cmap.outputs.items()},
                                   **({"enable": cmap.enable.code(False)} if cmap.enable else {})})
                except DeviceError as exc:
                    raise CalibrationError(f"device error while reading: {exc}") from exc
                codes.append(s.values[channel])
            mean = float(np.mean(codes))
            print(f"  {channel} at {value:g}: raw {mean:.2f} (std {np.std(codes):.2f} over "
                  f"{samples} samples)", file=out)
            raw.append(mean)
    finally:
        try:
            backend.safe()
        except DeviceError:
            pass
        backend.close()
    return np.array(raw), np.array(at, dtype=float)


def _yaml_node(value):
    """Plain data as round-trip nodes: a point [raw, SI] in flow style, one per line."""
    if isinstance(value, dict):
        return CommentedMap((k, _yaml_node(v)) for k, v in value.items())
    if isinstance(value, (list, tuple)):
        seq = CommentedSeq(_yaml_node(v) for v in value)
        if all(not isinstance(v, (list, tuple, dict)) for v in value):
            seq.fa.set_flow_style()
        return seq
    return value


def write_calibration(map_path: str | Path, channel: str, calibration: Linear,
                      out_path: str | Path | None = None) -> Path:
    """Write the channel map with ``channel``'s calibration replaced, keeping the rest of
    the user's file as it is: comments, key order, layout (a ruamel.yaml round trip).

    Only the channel's ``calibration`` mapping changes (its ``gain``, ``offset`` and
    ``fit``; a ``table`` it replaces goes); a comment on its line stays. The text is
    checked by loading it back before anything is written (the same channel-map rules
    as :func:`load_channel_map`), then written atomically (``out_path``, default in
    place) with the mode any new file gets."""
    map_path = Path(map_path)
    out = Path(out_path) if out_path is not None else map_path
    try:
        text = map_path.read_text()
    except OSError as exc:
        raise ChannelMapError(f"{map_path}: cannot read channel map: {exc.strerror}") from exc
    rt = YAML()
    rt.preserve_quotes = True
    rt.width = 100
    data = rt.load(text)
    section = "inputs" if channel in (data.get("inputs") or {}) else "outputs"
    node = data[section][channel]
    new = calibration.to_yaml()
    cal = node.get("calibration")
    if isinstance(cal, CommentedMap):
        for key in [k for k in cal if k not in new]:
            del cal[key]
        for key, value in new.items():
            cal[key] = _yaml_node(value)
        if cal.fa.flow_style() and "fit" in new:
            cal.fa.set_block_style()          # a nested fit does not fit on one line
            comment = node.ca.items.get("calibration", [None] * 4)[2]
            if comment is not None:           # its line comment, moved beside the key
                node.ca.items["calibration"][2] = None
                node.yaml_add_eol_comment(comment.value.strip(), "calibration")
    else:
        node["calibration"] = _yaml_node(new)
    buf = io.StringIO()
    rt.dump(data, buf)
    body = buf.getvalue()
    check = parse_channel_map(body, out)
    got = (check.inputs if section == "inputs" else check.outputs)[channel].calibration
    if (got.gain, got.offset) != (calibration.gain, calibration.offset):
        raise ChannelMapError(f"{out}: the written calibration reads back as gain {got.gain!r}, "
                              f"offset {got.offset!r}, not {calibration.gain!r}, "
                              f"{calibration.offset!r}")
    with atomic_file(out) as f:
        f.write(body)
    return out


def report(fit: LinearFit, channel: str, out=None) -> None:
    out = out or sys.stdout
    unit = UNITS[channel]
    print(f"{channel}: SI = gain * raw + offset, gain = {fit.gain:.10g} {unit}/code, "
          f"offset = {fit.offset:.10g} {unit}", file=out)
    print(f"  {'raw':>14} {'SI given':>14} {'SI fitted':>14} {'residual':>12}", file=out)
    for r, s, e in zip(fit.raw, fit.si, fit.residuals):
        print(f"  {r:14.6g} {s:14.6g} {s + e:14.6g} {e:12.3e}", file=out)
    if fit.exact:
        print("  2 points: the fit passes through both exactly; take 3 or more to see how "
              "linear the channel is", file=out)
    else:
        span = float(np.ptp(fit.si)) or 1.0
        print(f"  residuals: rms {fit.rms:.3e} {unit}, max |r| {fit.max_abs:.3e} {unit} "
              f"({100 * fit.max_abs / span:.3g} % of the calibrated span)", file=out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="sma-calibrate",
        description="Fit a channel's gain and offset (SI = gain * raw + offset) from two or "
                    "more known points by least squares, report the residuals and write the "
                    "channel map.")
    ap.add_argument("channel_map", help="channel-map YAML to update")
    ap.add_argument("channel", help="input or output signal, e.g. theta, torque, current_a")
    ap.add_argument("--point", nargs=2, action="append", type=float, metavar=("RAW", "SI"),
                    default=[], help="a known point: raw code and its SI value (repeat)")
    ap.add_argument("--points", metavar="CSV", help="CSV file of raw,si points")
    ap.add_argument("--live", action="store_true",
                    help="read the raw codes from the device at each --at value (inputs only)")
    ap.add_argument("--at", type=float, action="append", default=[], metavar="SI",
                    help="with --live: a reference value you will set (repeat)")
    ap.add_argument("--samples", type=int, default=100, help="with --live: readings averaged")
    ap.add_argument("--output", "-o", help="write here instead of updating CHANNEL_MAP in place")
    ap.add_argument("--dry-run", action="store_true", help="fit and report, write nothing")
    args = ap.parse_args(argv)
    try:
        cmap = load_channel_map(args.channel_map)
        if args.channel not in cmap.inputs and args.channel not in cmap.outputs:
            raise CalibrationError(f"{args.channel_map} has no channel {args.channel!r}; it has "
                                   f"{', '.join([*cmap.inputs, *cmap.outputs])}")
        raw = [p[0] for p in args.point]
        si = [p[1] for p in args.point]
        if args.points:
            r, s = read_points(args.points)
            raw += r.tolist()
            si += s.tolist()
        if args.live:
            if args.channel not in cmap.inputs:
                raise CalibrationError("--live reads inputs; calibrate an output with --point "
                                       "CODE MEASURED (write the code, measure the current)")
            if len(args.at) < 2:
                raise CalibrationError("--live needs two or more --at reference values")
            r, s = live_points(cmap, args.channel, args.at, args.samples)
            raw += r.tolist()
            si += s.tolist()
        fit = fit_linear(raw, si)
        report(fit, args.channel)
        if args.dry_run:
            return 0
        path = write_calibration(args.channel_map, args.channel, fit.calibration(), args.output)
        print(f"wrote {path}")
        return 0
    except (CalibrationError, ChannelMapError, OSError) as exc:
        print(f"sma-calibrate: error: {exc}", file=sys.stderr)
        return 2


__all__ = ["CalibrationError", "LinearFit", "fit_linear", "live_points", "main", "read_points",
           "write_calibration"]

if __name__ == "__main__":
    sys.exit(main())
