"""``./sma bench``: the main job on the simulated bench, over ROS 2, on the user's path.

record -> compare -> where it fails -> verdict -> add -> error falls. It starts,
as processes talking over DDS, what a user starts: the recorder
(``sma_identification/recorder``, recording from the start), the simulated plant
(``sma_plant/plant``) with an effect switched on (``--effects``, default
``latent_heat``) that the fitter is not told, and the command source
(``sma_control/command_source``) playing the drive command: ``--profile
random-steps`` (default: the identification excitation, |u| <= ``--amplitude``),
``--profile sine`` (``u = offset + amplitude sin(2 pi frequency t)``) or a ``t,u``
CSV file (``--profile experiment.csv``, what the discovery writes). When the
profile is played it stops them and writes, in ``--out DIR``:

- ``bag/``: the recording, a rosbag2 bag (MCAP) as ``ros2 bag info`` reads it;
- ``record.csv``: the run, ``--duration`` s from the sample the command source
  started the profile at (the bag must hold it: faster than real time the plant
  waits for the recorder as well, ``lockstep_readers:=2``), in the format of
  ``shared/spec/data-format.md`` (t from 0);
- ``channels.png``: one subplot per channel, units on the axes;
- ``diagnosis/``: the diagnosis of the bag (``sma_core.identify.api.diagnose``,
  with the rig the plant announced and the bag recorded): report.json, report.html.

``--no-diagnosis`` stops after the record. ``--fast`` runs the plant faster than
real time (sim time, lockstep with the command source), so a 60 s experiment
takes seconds. This module starts processes but imports no ROS.

Exit status: 0 done; 1 the run failed (the message says where; logs are
printed); 2 bad arguments (nothing started, nothing written).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..bench import DEFAULT_RIG
from ..command_profile import ProfileError, load_profile
from ..processes import ExecutableNotFound, find_executable, stop
from ..rig import rig_path

#: The processes of the bench: name -> (package, executable, module for python -m).
PROCESSES = {"recorder": ("sma_identification", "recorder", "sma_identification.recorder_node"),
             "plant": ("sma_plant", "plant", "sma_plant.plant_node"),
             "command_source": ("sma_control", "command_source",
                                "sma_control.command_source_node")}

#: The plant's command watchdog during the bench, s (the driver's default is 0.1 s).
BENCH_COMMAND_TIMEOUT = 1.0

#: Channels plotted, in order, with their units.
PLOT_CHANNELS = (("u", "u (-)"), ("i_a", "i_a (A)"), ("i_b", "i_b (A)"), ("theta", "theta (rad)"),
                 ("torque", "torque (N*m)"), ("T_a", "T_a (degC)"), ("T_b", "T_b (degC)"))

#: What the recorder's and the command source's logs say (their own formats).
NEWEST = r"newest sample stamp (\d+)\.(\d{9})"
PLAYED = r"profile played: last sample stamp (\d+)\.(\d{9})"
STARTED = r"drive enabled at sequence (\d+)"


class BenchError(RuntimeError):
    """The run failed; the message says where."""


def executable(name: str) -> list[str]:
    """Command line of a bench process: ament index first (as ros2 run), else python -m."""
    package, exe, module = PROCESSES[name]
    try:
        return [str(find_executable(package, exe))]
    except ExecutableNotFound:
        if importlib.util.find_spec(package) is not None:
            return [sys.executable, "-m", module]
        raise BenchError(f"cannot find the executable {package}/{exe}: run through ./sma bench, "
                         f'or source the workspace (eval "$(./sma env)") after ./sma setup')


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="sma bench", description="Run the simulated plant, a command source and the "
        "recorder over ROS 2 with an effect hidden from the fitter; write DIR/bag, "
        "DIR/record.csv and DIR/channels.png, and diagnose the bag into DIR/diagnosis/.")
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--profile", default="random-steps", metavar="random-steps|sine|FILE.csv",
                   help="drive command: identification steps (default), a sine, or a t,u CSV "
                        "file (s, u in [-4, 4])")
    p.add_argument("--profile-seed", type=int, default=7,
                   help="seed of the random-steps command (default 7)")
    p.add_argument("--amplitude", type=float, default=4.0,
                   help="largest |u| of the steps, or the sine amplitude (default 4)")
    p.add_argument("--frequency", type=float, default=0.1, help="sine frequency, Hz (default 0.1)")
    p.add_argument("--offset", type=float, default=0.0, help="offset of u (default 0)")
    p.add_argument("--duration", type=float, default=None,
                   help="record length, s (default 90; a CSV profile: its length)")
    p.add_argument("--fast", action="store_true",
                   help="faster than real time (plant in sim time, lockstep with the command "
                        "source)")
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
                   help="wall-clock limit of the run, s (default: 60 + 1.5 duration, or 60 + "
                        "3 duration with --fast)")
    args = p.parse_args(argv)
    for name in ("amplitude", "frequency", "offset", "duration", "rate"):
        value = getattr(args, name)
        if value is not None and not math.isfinite(value):
            p.error(f"--{name} must be a finite number, got {value}")
    if args.duration is not None and args.duration <= 0:
        p.error(f"--duration must be > 0 s, got {args.duration}")
    if args.frequency < 0:
        p.error(f"--frequency must be >= 0 Hz, got {args.frequency}")
    if not 1.0 <= args.rate <= 5000.0:
        p.error(f"--rate must be in [1, 5000] Hz, got {args.rate}")
    if args.profile_seed < 0:
        p.error(f"--profile-seed must be >= 0, got {args.profile_seed}")
    if args.profile in ("random-steps", "sine"):
        args.profile = args.profile.replace("-", "_")
    else:
        args.profile = str(Path(args.profile).resolve())
    built_in = args.profile in ("random_steps", "sine")
    try:
        profile = load_profile(args.profile, args.duration or (90.0 if built_in else 0.0),
                               seed=args.profile_seed, amplitude=args.amplitude,
                               frequency=args.frequency, offset=args.offset)
    except ProfileError as error:
        p.error(f"--profile: {error}")
    args.duration, args.command = profile.duration, profile.source
    if not args.no_diagnosis and (args.out / "diagnosis").exists() and not (
            args.out / "diagnosis" / "report.json").exists():
        p.error(f"{args.out / 'diagnosis'} exists and holds no report.json: refusing to replace it")
    return args


def check_model(args) -> None:
    """Build the plant's model here first, so a bad rig/effect/parameter fails before any process."""
    from ..assignments import build_model
    build_model(args.rig, args.effects, args.parameters, names=("--rig", "--effects", "--set"))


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
        params.update(time_scale="0.0", lockstep="true", publish_mirrors="false",
                      lockstep_readers="2")    # the command source and the recorder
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


def _start(name: str, args: list[str], workdir: Path, env: dict) -> subprocess.Popen:
    with open(workdir / f"{name}.log", "wb") as log:
        return subprocess.Popen(executable(name) + args, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, env=env, start_new_session=True)


def _wait_for(workdir: Path, name: str, pattern: str, timeout: float, procs: dict) -> list:
    """Wait until a process's log matches ``pattern``; every match. BenchError on a timeout
    or when one of ``procs`` exits first."""
    regex, deadline = re.compile(pattern), time.monotonic() + timeout
    while True:
        found = regex.findall(_tail(workdir / f"{name}.log", 1_000_000))
        if found:
            return found
        for other, proc in procs.items():
            if proc.poll() is not None:
                raise BenchError(f"the {other} exited with status {proc.returncode}:\n"
                                 f"{_tail(workdir / f'{other}.log')}")
        if time.monotonic() > deadline:
            raise BenchError(f"the {name} did not log {pattern!r} within {timeout:g} s:\n"
                             f"{_tail(workdir / f'{name}.log')}")
        time.sleep(0.1)


def _stamp(found: list) -> int:
    sec, nsec = found[-1]
    return int(sec) * 1_000_000_000 + int(nsec)


def run_processes(args, workdir: Path, bag: Path) -> tuple[float, int]:
    """Recorder, plant and command source as processes, until the profile is played and the
    recorder holds all of it; then the bag finalised. Returns the wall time of the run, s, and
    the sequence number of the run's first sample (the command source's start)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # A guard against a hang, not a speed test: lockstep ran 1.2x real time on a quiet
    # machine and under 0.5x at load 13.
    timeout = args.timeout if args.timeout is not None else (
        60.0 + 3.0 * args.duration if args.fast else 60.0 + 1.5 * args.duration)
    source = ["--ros-args", "-p", f"profile:={args.profile}", "-p", f"duration:={args.duration!r}",
              "-p", f"profile_seed:={args.profile_seed}",
              "-p", f"amplitude:={float(args.amplitude)!r}",
              "-p", f"frequency:={float(args.frequency)!r}",
              "-p", f"offset:={float(args.offset)!r}", "-p", "exit_at_end:=false"]
    recorder = ["--ros-args", "-p", "autostart:=true", "-p", f"bag_path:={bag}",
                "-p", "stats_period:=0.5"]
    procs: dict[str, subprocess.Popen] = {}
    t0 = time.monotonic()
    try:
        procs["recorder"] = _start("recorder", recorder, workdir, env)
        _wait_for(workdir, "recorder", r"recording to", 120.0, procs)
        procs["plant"] = _start("plant", plant_arguments(args), workdir, env)
        procs["command_source"] = _start("command_source", source, workdir, env)
        played = _stamp(_wait_for(workdir, "command_source", PLAYED, timeout, procs))
        first = int(_wait_for(workdir, "command_source", STARTED, 1.0, procs)[0])
        wall = time.monotonic() - t0
        # The recorder holds every sample once its progress names one at least that new.
        deadline = time.monotonic() + 120.0
        while _stamp(_wait_for(workdir, "recorder", NEWEST, 120.0, procs)) < played:
            if time.monotonic() > deadline:
                raise BenchError("the recorder did not catch up with the plant within 120 s")
            time.sleep(0.2)
        for name in ("plant", "command_source", "recorder"):
            status = stop(procs.pop(name))
            if status != 0:
                raise BenchError(f"the {name} exited with status {status} when stopped:\n"
                                 f"{_tail(workdir / f'{name}.log')}")
        if not (bag / "metadata.yaml").is_file():
            raise BenchError(f"the recorder did not finalise {bag}:\n"
                             f"{_tail(workdir / 'recorder.log')}")
        return wall, first
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                stop(proc)


def bag_to_record(bag: Path, duration: float, first: int):
    """The run in the bag: ``duration`` s from the sample of sequence number ``first`` (where
    the command source started the profile; t from 0), with the bag's rig; and facts about
    the whole recording. BenchError if the bag lacks that sample or the drive was cut."""
    from ..bag import read_bag
    from ..record import Record
    whole = read_bag(bag, on_gap="split")
    start = np.flatnonzero(whole["sequence"] == first)
    if start.size != 1:
        held = whole["sequence"]
        raise BenchError(f"{bag} lacks the run's first sample (sequence {first}; it holds "
                         f"{int(held[0])} to {int(held[-1])}): the recorder missed the start")
    t0 = float(whole.t[start[0]])
    run = whole.segment(t0, t0 + duration - 0.5 * whole.sample_period)
    cut = int(np.count_nonzero(run["safety"] != 0))
    if cut:
        raise BenchError(f"the plant cut the drive in {cut} samples of the run (see its log)")
    columns = run.to_columns()
    columns["t"] = run.t - t0
    if "u_applied" in columns:    # cut at the start of the bag, enabled all through the run
        columns["u"] = columns.pop("u_applied")
    record = Record.from_columns(columns, rig=whole.rig, sources=(str(bag),))
    facts = {"samples": len(record), "lost": whole.meta.get("lost_samples", 0),
             "recorded": len(whole), "duration": float(record.t[-1] + whole.sample_period)}
    return record, facts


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
    args.out.mkdir(parents=True, exist_ok=True)
    bag = args.out / "bag"
    if bag.exists():
        shutil.rmtree(bag)
    workdir = Path(tempfile.mkdtemp(prefix=".bench-", dir=args.out))
    try:
        mode = "faster than real time" if args.fast else "real time"
        print(f"sma bench: plant at {args.rate:g} Hz, {mode}, effects {args.effects or 'none'} "
              f"(hidden from the fitter), {args.command} for {args.duration:g} s; recorder, "
              f"plant and command source as processes", file=sys.stderr)
        wall, first = run_processes(args, workdir, bag)
        record, facts = bag_to_record(bag, args.duration, first)
        csv_path = write_csv(record, args.out / "record.csv")
        title = f"simulated plant, {args.command}, effects {args.effects or 'none'}, {mode}"
        png_path = plot_channels(record, args.out / "channels.png", title)
    except BenchError as error:
        print(f"sma bench: error: {error}", file=sys.stderr)
        return 1
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    print(f"sma bench: {facts['recorded']} samples recorded in {bag} ({facts['lost']} lost), "
          f"the run {facts['samples']} of them ({facts['duration']:.3f} s) in {wall:.1f} s wall "
          f"({facts['duration'] / wall:.2f}x real time incl. start-up)", file=sys.stderr)
    print(bag)
    print(csv_path)
    print(png_path)
    if args.no_diagnosis:
        return 0
    return diagnose_record(bag, args)


def diagnose_record(bag: Path, args) -> int:
    """Diagnose the bag into DIR/diagnosis, as ``sma-identify diagnose DIR/bag`` does (the rig:
    the one the plant announced, recorded in the bag), and print the story in a few lines."""
    from ..identify.api import diagnose
    from ..identify.progress import Display
    out = args.out / "diagnosis"
    print(f"sma bench: diagnosing {bag} (the fitter is not told the plant's effects)",
          file=sys.stderr)
    display = Display(sys.stderr, prefix="sma bench: ")
    try:
        report = diagnose(bag, out, progress=display)
    finally:
        display.close()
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
