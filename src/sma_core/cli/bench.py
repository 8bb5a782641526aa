"""``./sma bench``: the main job on the simulated bench, over ROS 2.

record -> compare -> where it fails -> verdict -> add -> error falls. The
plant runs with an effect switched on (``--effects``, default ``latent_heat``)
that the fitter is not told; the record is then diagnosed
(``sma_core.identify.api.diagnose``) into ``DIR/diagnosis/``. ``--no-diagnosis``
stops after the record.

Starts the plant node (``sma_plant/plant``) and the sine recorder
(``sma_plant/sine_recorder``) as real processes talking over DDS, drives
``u = offset + amplitude sin(2 pi frequency t)`` for ``duration`` seconds,
then writes, in ``--out DIR``:

- ``record.csv``: the record in the format of ``shared/spec/data-format.md``
  (columns t, u, i_a, i_b, theta, torque, T_a, T_b; t from 0 at the first
  drive-enabled sample), written with ``sma_core.record.write_csv``;
- ``channels.png``: one subplot per channel, units on the axes;
- ``diagnosis/``: report.json, report.html and the plots of the diagnosis.

The drive command is ``--profile random-steps`` (default: the identification
command of ``sma_core.identify.excitation``, |u| <= ``--amplitude``) or
``--profile sine`` (``u = offset + amplitude sin(2 pi frequency t)``).

``--fast`` runs the plant faster than real time (sim time, lockstep with the
recorder), so a 60 s experiment takes a few seconds; the record is the same
kind of record (stamps in sim time). This module starts processes but imports
no ROS: the nodes do the ROS side.

Exit status: 0 done; 1 the run failed (the message says where; logs are
printed); 2 bad arguments (nothing started, nothing written).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..bench import DEFAULT_RIG
from ..processes import ExecutableNotFound, find_executable, stop
from ..rig import rig_path

PACKAGE = "sma_plant"
#: Module of each executable, for a source tree that is not built (python -m fallback).
MODULES = {"plant": "sma_plant.plant_node", "sine_recorder": "sma_plant.sine_recorder_node"}

#: The plant's command watchdog during the bench, s (the driver's default is 0.1 s).
BENCH_COMMAND_TIMEOUT = 1.0

#: Channels plotted, in order, with their units.
PLOT_CHANNELS = (("u", "u (-)"), ("i_a", "i_a (A)"), ("i_b", "i_b (A)"), ("theta", "theta (rad)"),
                 ("torque", "torque (N*m)"), ("T_a", "T_a (degC)"), ("T_b", "T_b (degC)"))


class BenchError(RuntimeError):
    """The run failed; the message says where."""


def executable(name: str) -> list[str]:
    """Command line of a sma_plant executable: ament index first (as ros2 run), else python -m."""
    try:
        return [str(find_executable(PACKAGE, name))]
    except ExecutableNotFound:
        if importlib.util.find_spec(PACKAGE) is not None:
            return [sys.executable, "-m", MODULES[name]]
        raise BenchError(f"cannot find the executable {PACKAGE}/{name}: run through ./sma bench, "
                         f"or source the workspace (eval \"$(./sma env)\") after ./sma setup")


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="sma bench", description="Run the simulated plant over ROS 2 with an effect hidden "
        "from the fitter, write DIR/record.csv and DIR/channels.png, and diagnose the record "
        "into DIR/diagnosis/.")
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--profile", choices=("random-steps", "sine"), default="random-steps",
                   help="drive command: identification steps (default) or a sine")
    p.add_argument("--profile-seed", type=int, default=7,
                   help="seed of the random-steps command (default 7)")
    p.add_argument("--amplitude", type=float, default=4.0,
                   help="largest |u| of the steps, or the sine amplitude (default 4)")
    p.add_argument("--frequency", type=float, default=0.1, help="sine frequency, Hz (default 0.1)")
    p.add_argument("--offset", type=float, default=0.0, help="offset of u (default 0)")
    p.add_argument("--duration", type=float, default=90.0, help="record length, s (default 90)")
    p.add_argument("--fast", action="store_true",
                   help="faster than real time (plant in sim time, lockstep with the recorder)")
    p.add_argument("--rate", type=float, default=500.0, help="DAQ rate, Hz (default 500)")
    p.add_argument("--seed", type=int, default=0, help="sensor noise seed (default 0)")
    p.add_argument("--no-noise", action="store_true", help="ideal sensors (no noise, no ADC)")
    p.add_argument("--rig", default=DEFAULT_RIG,
                   help=f"the plant's rig: a shipped rig by name or a rig YAML file (default "
                        f"{DEFAULT_RIG}: the paper's bench with its elastic load)")
    p.add_argument("--effects", nargs="*", default=["latent_heat"], metavar="EFFECT",
                   help="effects switched on in the plant and hidden from the fitter (ids or "
                        "file.py:Class; default latent_heat; give --effects alone for a clean "
                        "plant)")
    p.add_argument("--no-diagnosis", action="store_true",
                   help="stop after the record and its plot")
    p.add_argument("--set", dest="parameters", action="append", default=[], metavar="NAME=VALUE",
                   help="a model parameter of the plant, e.g. latent_heat.delta_H=20000 "
                        "(repeatable)")
    p.add_argument("--timeout", type=float, default=None,
                   help="wall-clock limit of the run, s (default: duration + 60, or 60 + "
                        "duration / 2 with --fast)")
    args = p.parse_args(argv)
    for name in ("amplitude", "frequency", "offset", "duration", "rate"):
        value = getattr(args, name)
        if not math.isfinite(value):
            p.error(f"--{name} must be a finite number, got {value}")
    if args.duration <= 0:
        p.error(f"--duration must be > 0 s, got {args.duration}")
    if args.frequency < 0:
        p.error(f"--frequency must be >= 0 Hz, got {args.frequency}")
    if not 1.0 <= args.rate <= 5000.0:
        p.error(f"--rate must be in [1, 5000] Hz, got {args.rate}")
    if args.profile_seed < 0:
        p.error(f"--profile-seed must be >= 0, got {args.profile_seed}")
    if not args.no_diagnosis and (args.out / "diagnosis").exists() and not (
            args.out / "diagnosis" / "report.json").exists():
        p.error(f"{args.out / 'diagnosis'} exists and holds no report.json: refusing to replace it")
    return args


def check_model(args) -> None:
    """Build the plant's model here first, so a bad rig/effect/parameter fails before any process."""
    from ..model import Model
    from ..rig import load_rig
    values = {}
    for entry in args.parameters:
        name, sep, text = entry.partition("=")
        try:
            values[name.strip()] = float(text)
        except ValueError:
            raise ValueError(f"--set {entry!r}: expected NAME=VALUE with a number") from None
        if not sep:
            raise ValueError(f"--set {entry!r}: expected NAME=VALUE")
    Model(load_rig(args.rig), args.effects).with_parameters(values)


def _ros_list(items) -> str:
    return "[" + ", ".join(f"'{i}'" for i in items) + "]"


def plant_arguments(args) -> list[str]:
    params = {
        "rate_hz": repr(float(args.rate)), "seed": str(args.seed),
        "noise": "false" if args.no_noise else "true",
        "real_time": "false" if args.fast else "true",
        # The command source is a recorder, not a controller: a stall of the host (a busy core)
        # must not cut the run; the record holds the u the plant really applied.
        "command_timeout": repr(BENCH_COMMAND_TIMEOUT),
    }
    if args.fast:
        params.update(time_scale="0.0", lockstep="true", publish_mirrors="false")
    params["rig"] = str(rig_path(args.rig).resolve())
    if args.effects:
        params["effects"] = _ros_list(args.effects)
    if args.parameters:
        params["effect_parameters"] = _ros_list(args.parameters)
    out = ["--ros-args"]
    for k, v in params.items():
        out += ["-p", f"{k}:={v}"]
    return out


def _tail(path: Path, n: int = 3000) -> str:
    try:
        return path.read_text(errors="replace")[-n:]
    except OSError:
        return "(no log)"


def run_processes(args, workdir: Path) -> tuple[Path, float]:
    """Start plant and recorder, wait for the recorder, stop the plant. Returns (npz, wall s)."""
    samples = workdir / "samples.npz"
    logs = {name: workdir / f"{name}.log" for name in ("plant", "sine_recorder")}
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    timeout = args.timeout if args.timeout is not None else (
        60.0 + args.duration / 2 if args.fast else args.duration + 60.0)
    procs = {}
    t0 = time.monotonic()
    try:
        with open(logs["plant"], "wb") as log:
            procs["plant"] = subprocess.Popen(
                executable("plant") + plant_arguments(args), stdout=log, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, env=env, start_new_session=True)
        recorder_args = ["--ros-args", "-p", f"profile:={args.profile.replace('-', '_')}",
                         "-p", f"profile_seed:={args.profile_seed}",
                         "-p", f"amplitude:={float(args.amplitude)!r}",
                         "-p", f"frequency:={float(args.frequency)!r}",
                         "-p", f"offset:={float(args.offset)!r}",
                         "-p", f"duration:={float(args.duration)!r}", "-p", f"out:={samples}"]
        with open(logs["sine_recorder"], "wb") as log:
            procs["sine_recorder"] = subprocess.Popen(
                executable("sine_recorder") + recorder_args, stdout=log,
                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                start_new_session=True)
        recorder = procs["sine_recorder"]
        while recorder.poll() is None:
            if procs["plant"].poll() is not None:
                raise BenchError(f"the plant exited with status {procs['plant'].returncode} "
                                 f"during the run:\n{_tail(logs['plant'])}")
            if time.monotonic() - t0 > timeout:
                raise BenchError(f"the run took longer than {timeout:g} s (--timeout)")
            time.sleep(0.1)
        wall = time.monotonic() - t0
        if recorder.returncode != 0:
            raise BenchError(f"the sine recorder failed (status {recorder.returncode}):\n"
                             f"{_tail(logs['sine_recorder'])}\n--- plant log ---\n"
                             f"{_tail(logs['plant'])}")
        status = stop(procs["plant"])
        if status != 0:
            raise BenchError(f"the plant exited with status {status} when stopped:\n"
                             f"{_tail(logs['plant'])}")
        return samples, wall
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                stop(proc)


def samples_to_record(path: Path, rig=None):
    """The recorded Samples as a Record (t from the first sample), plus facts about them."""
    from ..record import Record
    d = np.load(path)
    seq = d["sequence"].astype(np.int64)
    stamp = d["stamp_ns"]
    if seq.size < 2:
        raise BenchError(f"only {seq.size} samples were recorded")
    gaps = np.diff(seq) - 1
    lost = int(gaps[gaps > 0].sum())
    if np.any(np.diff(stamp) <= 0):
        k = int(np.flatnonzero(np.diff(stamp) <= 0)[0]) + 1
        raise BenchError(f"sample stamps go backwards at sequence {seq[k]}")
    cut = np.flatnonzero(d["safety"] != 0)
    t = (stamp - stamp[0]) * 1e-9
    channels = {"i_a": d["current_a"], "i_b": d["current_b"], "theta": d["theta"],
                "T_a": d["temperature_a"], "T_b": d["temperature_b"]}
    if cut.size:
        # While the drive is cut u is NaN (driver contract): the measured currents are the
        # record's input then, as the data format allows (u or both currents).
        k = int(cut[0])
        print(f"sma bench: warning: the plant cut the drive for {cut.size} samples, first at "
              f"sequence {seq[k]} (safety bits {int(d['safety'][k])}); the record's input is the "
              f"measured currents, u is left out", file=sys.stderr)
    else:
        channels["u"] = d["u"]
    if np.all(np.isfinite(d["torque"])):
        channels["torque"] = d["torque"]
    facts = {"samples": int(seq.size), "lost": lost, "cut": int(cut.size),
             "first_sequence": int(seq[0]),
             "duration": float(t[-1] + np.median(np.diff(t)))}
    return Record(t, channels, rig=rig, sources=(str(path),)), facts


def plot_channels(record, path: Path, title: str = "") -> Path:
    """One subplot per channel of ``record`` against time, units on the axes (PNG, atomic)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = [(c, label) for c, label in PLOT_CHANNELS if record.has(c)]
    fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(10, 1.7 * len(names) + 0.8),
                             constrained_layout=True)
    axes = np.atleast_1d(axes)
    for ax, (c, label) in zip(axes, names):
        ax.plot(record.t, record[c], lw=0.8)
        ax.set_ylabel(label)
        ax.grid(True, lw=0.3)
    axes[-1].set_xlabel("t (s)")
    if title:
        axes[0].set_title(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    finally:
        plt.close(fig)
    return path


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        check_model(args)
    except (ValueError, KeyError, TypeError) as error:
        msg = error.args[0] if isinstance(error, KeyError) and error.args else error
        print(f"sma bench: error: {msg}", file=sys.stderr)
        return 2
    from ..record import write_csv
    from ..rig import load_rig
    args.out.mkdir(parents=True, exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix=".bench-", dir=args.out))
    try:
        mode = "faster than real time" if args.fast else "real time"
        command = _describe_command(args)
        print(f"sma bench: plant at {args.rate:g} Hz, {mode}, effects {args.effects or 'none'} "
              f"(hidden from the fitter), {command} for {args.duration:g} s", file=sys.stderr)
        samples, wall = run_processes(args, workdir)
        record, facts = samples_to_record(samples, rig=load_rig(args.rig))
        csv_path = write_csv(record, args.out / "record.csv")
        title = f"simulated plant, {command}, effects {args.effects or 'none'}, {mode}"
        png_path = plot_channels(record, args.out / "channels.png", title)
    except BenchError as error:
        print(f"sma bench: error: {error}", file=sys.stderr)
        return 1
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    print(f"sma bench: {facts['samples']} samples ({facts['duration']:.3f} s of record, "
          f"{facts['lost']} lost) in {wall:.1f} s wall ({facts['duration'] / wall:.2f}x real "
          f"time incl. start-up)", file=sys.stderr)
    print(csv_path)
    print(png_path)
    if args.no_diagnosis:
        return 0
    return diagnose_record(csv_path, args)


def _describe_command(args) -> str:
    if args.profile == "random-steps":
        return f"random steps (seed {args.profile_seed}, |u| <= {args.amplitude:g})"
    return f"u = {args.offset:g} + {args.amplitude:g} sin(2 pi {args.frequency:g} t)"


def diagnose_record(csv_path: Path, args) -> int:
    """Diagnose the record into DIR/diagnosis and print the story in a few lines."""
    from ..identify.api import diagnose
    out = args.out / "diagnosis"
    print(f"sma bench: diagnosing {csv_path.name} (the fitter is not told the plant's effects)",
          file=sys.stderr)
    report = diagnose(csv_path, out, rig=args.rig,
                      progress=lambda line: print(f"sma bench: {line}", file=sys.stderr))
    for step in report.get("ladder", []):
        fits = ", ".join(f"{c} {v:.1f} %" for c, v in (step.get("fit_percent") or {}).items()
                         if v is not None)
        print(f"sma bench: model {step['step']}: effects {step.get('effects') or 'none'}: "
              f"held-out fit {fits}", file=sys.stderr)
    verdict = report.get("verdict", {})
    print(f"sma bench: verdict on the baseline: missing effect "
          f"{verdict.get('missing_effect')} ({verdict.get('confidence')}); the plant had "
          f"{args.effects or 'none'}", file=sys.stderr)
    print(out / "report.html")
    return 0


if __name__ == "__main__":
    sys.exit(main())
