"""sma-experiment: the controllers' experiments, each writing JSON figures and a PNG plot.

    sma-experiment bandwidth --law smc|fl --mode position|torque [--amplitude A] [--rig RIG.yaml] --out DIR
    sma-experiment step --law smc|fl --mode position|torque [--amplitude A] [--rig RIG.yaml] --out DIR
    sma-experiment robustness --mode position|torque [--laws fl,smc] [--fraction 0.2] --out DIR
    sma-experiment paper --out DIR                     (the paper's table: 4 cut-offs + SMC step)
    sma-experiment loop-timing --duration S --out DIR  (over ROS: plant + controller processes)
    sma-experiment profile --profile P.csv [--rig RIG.yaml] [--effects e ...] --out DIR
                                                      (play a t,u command profile open-loop)

Amplitudes are in degrees (position) or N*m (torque); the defaults are the
paper's 10 deg and 0.0035 N*m. Without ``--rig`` the position experiments use
the documented default rig and the torque ones the default rig with the
paper's elastic load ``k_load = 0.02 N*m/rad``. The in-process experiments
run on ``sma_core.bench`` (same tick, sensors and driver safety as the plant
node); figures, definitions and method are in docs/control.md.

Exit status: 0 done, 2 bad arguments (a message names what was wrong).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from ..control.gains import GAINS, SETTINGS, checked_gains, gain_names, paper_gains
from ..model import Model
from ..rig import Rig, RigError, load_rig

EXIT_USAGE = 2
TORQUE_LOAD = 0.02  # N*m/rad, the paper's elastic load


class UsageError(ValueError):
    """A bad argument; the message names it."""


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=True) + "\n")
    os.replace(tmp, path)


def _rig(args, mode: str) -> Rig:
    if args.rig:
        try:
            return load_rig(args.rig)
        except RigError as error:
            raise UsageError(f"--rig: {error}") from None
    if mode == "torque":
        return Rig(k_load=TORQUE_LOAD, source=f"defaults with k_load={TORQUE_LOAD} (paper's load)")
    return Rig()


def _amplitude(args, mode: str) -> float:
    if args.amplitude is None:
        return math.radians(10.0) if mode == "position" else 0.0035
    if not (math.isfinite(args.amplitude) and args.amplitude > 0):
        raise UsageError(f"--amplitude must be a positive number, got {args.amplitude}")
    return math.radians(args.amplitude) if mode == "position" else float(args.amplitude)


def _display(A: float, mode: str) -> str:
    return f"{math.degrees(A):g} deg" if mode == "position" else f"{A:g} N*m"


def _gains(args, mode: str, law: str) -> dict:
    values = {}
    if getattr(args, "paper_gains", False):
        values.update({n: paper_gains()[n] for n in gain_names(mode, law)})
    for entry in getattr(args, "gain", None) or []:
        name, sep, text = entry.partition("=")
        if not sep:
            raise UsageError(f"--gain {entry!r}: expected NAME=VALUE, e.g. position.smc.lambda=30")
        try:
            values[name.strip()] = float(text)
        except ValueError:
            raise UsageError(f"--gain {entry!r}: {text!r} is not a number") from None
    try:
        full = checked_gains(values)
    except ValueError as error:
        raise UsageError(f"--gain: {error}") from None
    return {n: full[n] for n in gain_names(mode, law)}


def _settings(args) -> dict:
    out = {}
    for entry in getattr(args, "setting", None) or []:
        name, sep, text = entry.partition("=")
        if not sep or name.strip() not in SETTINGS:
            raise UsageError(f"--setting {entry!r}: expected NAME=VALUE with NAME one of "
                             f"{', '.join(SETTINGS)}")
        try:
            out[name.strip()] = SETTINGS[name.strip()].check(float(text))
        except ValueError as error:
            raise UsageError(f"--setting {entry!r}: {error}") from None
    return out


def _frequencies(text: str | None):
    from ..experiments.frequency_response import DEFAULT_FREQUENCIES
    if text is None:
        return DEFAULT_FREQUENCIES
    try:
        values = sorted({float(v) for v in text.split(",") if v.strip()})
    except ValueError:
        raise UsageError(f"--frequencies {text!r}: expected numbers separated by commas") from None
    if not values or values[0] <= 0 or not all(math.isfinite(v) for v in values):
        raise UsageError(f"--frequencies {text!r}: need positive frequencies (Hz)")
    return tuple(values)


def _out(args) -> Path:
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise UsageError(f"--out {out}: cannot create the directory: {error.strerror}") from None
    return out


def _models(args, mode: str) -> tuple[Model, Model]:
    """(plant, controller's model): the plant may carry --effects; the controller's is the baseline."""
    rig = _rig(args, mode)
    try:
        plant = Model(rig, list(getattr(args, "effects", None) or []))
    except (KeyError, TypeError, ValueError) as error:
        raise UsageError(f"--effects: {error}") from None
    if mode == "torque" and not rig.k_load > 0:
        raise UsageError(f"torque mode needs an elastic load: the rig {rig.source} has k_load = "
                         f"{rig.k_load}; give a rig with k_load > 0 (e.g. --rig torque)")
    return plant, Model(rig)


def _common(args, mode, law):
    return dict(law=law, mode=mode, rig=_rig(args, mode).source,
                effects=list(getattr(args, "effects", None) or []),
                noise=not args.no_noise, seed=args.seed)


# ---------------------------------------------------------------------------
def bandwidth(args, law: str | None = None, mode: str | None = None, out: Path | None = None,
              quiet: bool = False) -> dict:
    from ..experiments.bang_bang import bang_bang_point
    from ..experiments.frequency_response import PAPER_CUTOFF_HZ, ControllerSpec, Window, controller_point, sweep
    from ..experiments.plots import plot_bandwidth
    law = law or args.law
    mode = mode or args.mode
    out = out or _out(args)
    plant, ctrl_model = _models(args, mode)
    A = _amplitude(args, mode)
    gains = _gains(args, mode, law)
    settings = _settings(args)
    spec = ControllerSpec(law, mode, gains, settings, model=ctrl_model)
    window = Window()
    noise, seed = not args.no_noise, args.seed
    freqs = _frequencies(args.frequencies)
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))

    def point(f):
        p = controller_point(plant, spec, A, f, window=window, noise=noise, seed=seed)
        say(f"  {law} {mode} {f:.3f} Hz: ratio {p.amplitude_ratio:.3f}, phase {p.phase_deg:.1f} deg")
        return p

    def bound(f):
        p = bang_bang_point(plant, mode, A, f, window=window, noise=noise, seed=seed)
        say(f"  bang-bang {f:.3f} Hz: ratio {p.amplitude_ratio:.3f}")
        return p

    points, fc = sweep(point, freqs, args.refine)
    bpoints, fb = sweep(bound, [p.frequency_hz for p in points], args.refine)
    bmap = {p.frequency_hz: p for p in bpoints}
    result = {
        "experiment": "bandwidth", **_common(args, mode, law),
        "amplitude": A, "amplitude_unit": "rad" if mode == "position" else "N*m",
        "amplitude_display": _display(A, mode),
        "cutoff_hz": fc, "bound_cutoff_hz": fb,
        "fraction_of_bound": (fc / fb) if fc and fb else None,
        "paper_cutoff_hz": PAPER_CUTOFF_HZ[(mode, law)],
        "definition": "cut-off: lowest frequency where the fundamental amplitude ratio falls "
                      "below 0.707 (log-linear interpolation); bound: u = +-u_max in phase with "
                      "the reference, same windows and fit",
        "points": [{**p.to_dict(), "bound_amplitude_ratio": bmap[p.frequency_hz].amplitude_ratio}
                   for p in points],
        "bound_points": [p.to_dict() for p in bpoints],
        "gains": gains, "settings": settings,
        "window": {"lead_in_s": window.lead_in, "settle_s": window.settle_s,
                   "settle_periods": window.settle_periods,
                   "measure_periods": window.measure_periods},
    }
    _write_json(out / "bandwidth.json", result)
    plot_bandwidth(result, out / "bandwidth.png")
    say(f"{law} {mode}: cut-off {fc} Hz, bound {fb} Hz -> {out / 'bandwidth.json'}")
    return result


def step(args, law: str | None = None, mode: str | None = None, out: Path | None = None,
         quiet: bool = False) -> dict:
    from ..experiments.frequency_response import ControllerSpec
    from ..experiments.plots import plot_step
    from ..experiments.step_response import PAPER_SETTLING_S, step_response
    law = law or args.law
    mode = mode or args.mode
    out = out or _out(args)
    plant, ctrl_model = _models(args, mode)
    A = _amplitude(args, mode)
    gains = _gains(args, mode, law)
    settings = _settings(args)
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration must be a positive number of seconds, got {args.duration}")
    if not 0 < args.band < 1:
        raise UsageError(f"--band must be in (0, 1), got {args.band}")
    spec = ControllerSpec(law, mode, gains, settings, model=ctrl_model)
    res = step_response(plant, spec, A, duration=args.duration, band=args.band,
                        noise=not args.no_noise, seed=args.seed)
    m = res.measures
    result = {
        "experiment": "step", **_common(args, mode, law),
        "amplitude": A, "amplitude_unit": "rad" if mode == "position" else "N*m",
        "amplitude_display": _display(A, mode),
        "settling_time_s": m.settling_time_s, "overshoot": m.overshoot_percent,
        "overshoot_unit": "percent of the step", "rise_time_s": m.rise_time_s,
        "final_error": m.final_error, "band": res.band, "lead_in_s": res.lead_in,
        "paper_settling_time_s": PAPER_SETTLING_S if (mode, law) == ("position", "smc") else None,
        "definition": f"settling: from the step on, the output stays within {res.band * 100:g} % "
                      "of the step around the target; overshoot: largest excursion beyond the "
                      "target in % of the step",
        "gains": gains, "settings": settings,
    }
    _write_json(out / "step.json", result)
    run = res.run
    plot_step(run.t, run.output(mode, true=False), run.signals["reference"], run.signals["u"],
              result, out / "step.png")
    if not quiet:
        settled = ("not settled" if m.settling_time_s is None
                   else f"{m.settling_time_s:.3f} s")
        print(f"{law} {mode} step: settling {settled}, overshoot "
              f"{m.overshoot_percent:.2f} % -> {out / 'step.json'}", file=sys.stderr)
    return result


def robustness(args) -> dict:
    from ..experiments.plots import plot_robustness
    from ..experiments.robustness import ROBUSTNESS_PARAMETERS, robustness_cases
    from ..experiments.robustness import robustness as run
    mode = args.mode
    out = _out(args)
    plant, _ = _models(args, mode)
    A = _amplitude(args, mode)
    laws = [v.strip() for v in args.laws.split(",") if v.strip()]
    for law in laws:
        if law not in ("fl", "smc"):
            raise UsageError(f"--laws: {law!r} is not fl or smc")
    names = ROBUSTNESS_PARAMETERS if args.parameters is None else tuple(
        v.strip() for v in args.parameters.split(",") if v.strip())
    if not 0 < args.fraction < 1:
        raise UsageError(f"--fraction must be in (0, 1), got {args.fraction}")
    try:
        cases = robustness_cases(Model(plant.rig), names, args.fraction, range(args.seeds))
    except (KeyError, ValueError) as error:
        raise UsageError(f"--parameters: {error}") from None
    gains = {}
    for law in laws:
        gains.update(_gains(args, mode, law))

    def progress(r):
        print(f"  {r.label:>16} {r.law}: cut-off {r.cutoff_hz} Hz, RMS {r.rms_error_ratio * 100:.2f} %",
              file=sys.stderr, flush=True)

    from ..experiments.robustness import ROBUSTNESS_FREQUENCIES
    freqs = ROBUSTNESS_FREQUENCIES if args.frequencies is None else _frequencies(args.frequencies)
    rows = [r.to_dict() for r in run(plant, mode, laws, cases=cases, amplitude=A, gains=gains,
                                     frequencies=freqs, refine=args.refine,
                                     track_hz=args.track_hz, noise=not args.no_noise,
                                     seed=args.seed, progress=progress)]
    summary = {}
    for law in laws:
        mine = [r for r in rows if r["law"] == law]
        fcs = [r["cutoff_hz"] for r in mine if r["cutoff_hz"] is not None]
        summary[law] = {
            "nominal_cutoff_hz": next(r["cutoff_hz"] for r in mine if r["label"] == "nominal"),
            "worst_cutoff_hz": min(fcs) if fcs else None,
            "nominal_rms_error_ratio": next(r["rms_error_ratio"] for r in mine
                                            if r["label"] == "nominal"),
            "worst_rms_error_ratio": max(r["rms_error_ratio"] for r in mine),
            "worst_case": max(mine, key=lambda r: r["rms_error_ratio"])["label"],
        }
    result = {"experiment": "robustness", "mode": mode, "laws": laws, "rig": plant.rig.source,
              "amplitude": A, "amplitude_display": _display(A, mode), "fraction": args.fraction,
              "parameters": list(names), "seeds": list(range(args.seeds)),
              "track_hz": args.track_hz, "noise": not args.no_noise, "seed": args.seed,
              "gains": gains, "summary": summary, "cases": rows}
    _write_json(out / "robustness.json", result)
    plot_robustness(rows, out / "robustness.png")
    print(f"robustness {mode} -> {out / 'robustness.json'}", file=sys.stderr)
    return result


def paper(args) -> dict:
    from ..experiments.step_response import PAPER_SETTLING_S
    out = _out(args)
    rows = []
    for mode in ("position", "torque"):
        for law in ("fl", "smc"):
            args.rig = args.position_rig if mode == "position" else args.torque_rig
            args.amplitude = None
            case_dir = out / f"bandwidth_{mode}_{law}"
            case_dir.mkdir(parents=True, exist_ok=True)
            r = bandwidth(args, law, mode, case_dir)
            rows.append({"case": f"{law.upper()} {mode}", "paper_cutoff_hz": r["paper_cutoff_hz"],
                         "cutoff_hz": r["cutoff_hz"], "bound_cutoff_hz": r["bound_cutoff_hz"],
                         "fraction_of_bound": r["fraction_of_bound"]})
    args.rig = args.position_rig
    (out / "step_position_smc").mkdir(parents=True, exist_ok=True)
    s = step(args, "smc", "position", out / "step_position_smc")
    table = {"experiment": "paper", "rows": rows,
             "step": {"case": "SMC position step", "paper_settling_time_s": PAPER_SETTLING_S,
                      "settling_time_s": s["settling_time_s"], "overshoot": s["overshoot"],
                      "band": s["band"]}}
    _write_json(out / "paper.json", table)
    lines = ["| case | paper cut-off (Hz) | ours (Hz) | bang-bang bound (Hz) | ours / bound |",
             "| --- | --- | --- | --- | --- |"]
    for r in rows:
        f = lambda v, d=2: "above grid" if v is None else f"{v:.{d}f}"  # noqa: E731
        lines.append(f"| {r['case']} | {r['paper_cutoff_hz']:.2f} | {f(r['cutoff_hz'])} | "
                     f"{f(r['bound_cutoff_hz'])} | {f(r['fraction_of_bound'], 3)} |")
    st = s["settling_time_s"]
    lines.append(f"| SMC position step, settling ({s['band'] * 100:g} %) | about "
                 f"{PAPER_SETTLING_S} s | {'not settled' if st is None else f'{st:.3f} s'} | | |")
    tmp = out / f".paper.md.{os.getpid()}.tmp"
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, out / "paper.md")
    print("\n".join(lines))
    return table


def loop_timing(args) -> dict:
    from ..experiments.loop_timing import meets_targets
    from ..experiments.ros_run import ExecutableNotFound, controller_loop_timing
    out = _out(args)
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration must be a positive number of seconds, got {args.duration}")
    executors = ["single", "events"] if args.executor == "both" else [args.executor]
    extra = ["-p", f"law:={args.law}", "-p", f"mode:={args.mode}", "-p", "reference.kind:=sine",
             "-p", f"reference.frequency:={args.frequency}"]
    if args.mode == "position":
        extra += ["-p", f"reference.amplitude:={math.radians(10.0)}"]
    else:
        extra += ["-p", "reference.amplitude:=0.0035"]
    plant = []
    for flag, assignments, into in (("--param", args.param, extra),
                                    ("--plant-param", args.plant_param, plant)):
        for assignment in assignments or []:
            if ":=" not in assignment or not assignment.split(":=", 1)[0]:
                raise UsageError(f"{flag} {assignment!r}: give NAME:=VALUE (a parameter of the "
                                 f"{'plant' if into is plant else 'controller'})")
            into += ["-p", assignment]
    runs = {}
    for ex in executors:
        print(f"loop timing: {ex} executor, {args.duration:g} s ...", file=sys.stderr, flush=True)
        try:
            runs[ex] = controller_loop_timing(args.duration, out, ex, controller_args=extra,
                                              plant_args=plant, with_plant=not args.no_plant)
        except ExecutableNotFound as error:
            raise UsageError(str(error)) from None
        runs[ex]["targets"] = meets_targets(runs[ex])
    best = min(runs, key=lambda k: (runs[k]["period_error_ms"]["p99"], runs[k]["missed_periods"]))
    result = {"experiment": "loop-timing", "duration_s": args.duration, "law": args.law,
              "mode": args.mode, "with_plant": not args.no_plant,
              "controller_parameters": list(args.param or []),
              "plant_parameters": list(args.plant_param or []),
              "load_average": list(os.getloadavg()), "cpu_count": os.cpu_count(),
              "runs": runs, "better": best, **runs[best],
              "targets_definition": (
                  "issue 15: quiet machine: rate within 0.1 %, p99 period error < 0.5 ms, no "
                  "missed period; under load: rate within 1 %, p99 < 2 ms; both: a new sample "
                  "in every period, no safe-state period, sample-to-command latency p99 < 1 ms "
                  "(at most 1 % of commands over 1 ms)")}
    _write_json(out / "loop_timing.json", result)
    import numpy as np

    from ..experiments.plots import plot_loop_timing
    periods = {}
    for ex in runs:
        with np.load(out / f"timing_{ex}.npz") as z:
            periods[ex] = np.diff(z["times_s"]) * 1e3
    plot_loop_timing(periods, 1e3 / runs[best]["nominal_rate_hz"], out / "loop_timing.png")
    for ex, r in runs.items():
        print(f"{ex}: rate {r['mean_rate_hz']:.2f} Hz ({r['rate_error_percent']:+.2f} %), period "
              f"error p50/p99/max {r['period_error_ms']['p50']:.3f}/{r['period_error_ms']['p99']:.3f}"
              f"/{r['period_error_ms']['max']:.2f} ms, missed {r['missed_periods']}, "
              f"CPU {r['cpu_share'] * 100:.1f} %")
        use = r["samples"]
        print(f"  samples: {use['periods']} periods, {use['repeated']} without a new sample, "
              f"{use['skipped']} samples skipped, {use['safe_periods']} in the safe state")
        lat = r.get("command_latency")
        if lat is not None:
            print(f"  sample-to-command latency: {lat['commands']} commands, p50 "
                  f"{lat['p50_ms']:.3f} ms, worst report's p99 {lat['p99_ms']:.3f} ms, max "
                  f"{lat['max_ms']:.3f} ms, {lat['over_limit']} over 1 ms")
        for machine, met in r["targets"].items():
            missed = [k for k, ok in met.items() if not ok]
            print(f"  targets ({machine} machine): "
                  + ("all met" if not missed else "not met: " + ", ".join(missed)))
    return result


# ---------------------------------------------------------------------------
def profile(args) -> dict:
    """Play a ``t,u`` command profile open-loop on the simulated bench; write record.csv."""
    from ..experiments.profile import ProfileError, load_profile, play_profile
    from ..record import write_csv
    rig = _rig(args, "position")
    try:
        plant = Model(rig, list(args.effects or []))
    except (KeyError, TypeError, ValueError) as error:
        raise UsageError(f"--effects: {error}") from None
    try:
        prof = load_profile(args.profile, u_max=rig.u_max)
    except ProfileError as error:
        raise UsageError(f"--profile: {error}") from None
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise UsageError(f"--rate must be a positive number of Hz, got {args.rate}")
    out = _out(args)
    rec = play_profile(plant, prof, args.rate, seed=args.seed, noise=not args.no_noise)
    write_csv(rec, out / "record.csv")
    summary = {"profile": str(args.profile), "duration": prof.duration, "rate_hz": args.rate,
               "samples": len(rec), "effects": list(plant.effect_names), "rig": rig.source,
               "record": "record.csv", "seed": args.seed, "noise": not args.no_noise}
    _write_json(out / "profile_run.json", summary)
    print(f"played {prof.duration:g} s of {args.profile}: {out / 'record.csv'}")
    return summary


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sma-experiment", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__.split("\n\n", 1)[1])
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp, law=True):
        if law:
            sp.add_argument("--law", choices=("fl", "smc"), default="smc",
                            help="control law: fl (feedback linearisation) or smc (sliding mode); default smc")
        sp.add_argument("--mode", choices=("position", "torque"), default="position",
                        help="controlled output: position (theta) or torque (T_l = k_load theta, needs a rig with k_load > 0, e.g. --rig torque); default position")
        sp.add_argument("--amplitude", type=float, default=None,
                        help="deg (position) or N*m (torque); default 10 deg / 0.0035 N*m")
        sp.add_argument("--rig", default=None,
                        help="a shipped rig by name (default, torque) or a rig YAML "
                             "(shared/spec/data-format.md); default: the documented defaults, "
                             "with the elastic load for torque mode")
        sp.add_argument("--effects", nargs="*", default=[],
                        help="effects of the simulated plant (the controller keeps the baseline)")
        sp.add_argument("--gain", action="append", metavar="NAME=VALUE",
                        help=f"a gain, e.g. position.smc.lambda=30 (names: {', '.join(GAINS)})")
        sp.add_argument("--paper-gains", action="store_true", help="the paper's printed gains")
        sp.add_argument("--setting", action="append", metavar="NAME=VALUE",
                        help=f"controller setting ({', '.join(SETTINGS)})")
        sp.add_argument("--no-noise", action="store_true", help="ideal sensors")
        sp.add_argument("--seed", type=int, default=0, help="sensor noise seed")
        sp.add_argument("--out", required=True, help="output directory")

    b = sub.add_parser("bandwidth", help="frequency response, cut-off and the bang-bang bound")
    common(b)
    b.add_argument("--frequencies", default=None, help="comma-separated grid, Hz")
    b.add_argument("--refine", type=int, default=2, help="bisections around the cut-off")
    s = sub.add_parser("step", help="step response: settling time and overshoot")
    common(s)
    s.add_argument("--duration", type=float, default=4.0,
                   help="how long the response is recorded after the step, s (default 4)")
    s.add_argument("--band", type=float, default=0.02,
                   help="settling band: the output stays within this fraction of the step size "
                        "around the final value (default 0.02: 2 %%)")
    r = sub.add_parser("robustness", help="controller model off by +-fraction against the true plant")
    common(r, law=False)
    r.add_argument("--laws", default="fl,smc")
    r.add_argument("--fraction", type=float, default=0.2)
    r.add_argument("--parameters", default=None, help="comma-separated model parameters")
    r.add_argument("--seeds", type=int, default=4, help="all-together cases (seeds 0..N-1)")
    r.add_argument("--track-hz", type=float, default=0.5, help="sine for the RMS error, Hz")
    r.add_argument("--frequencies", default=None, help="comma-separated grid for the cut-off, Hz")
    r.add_argument("--refine", type=int, default=2, help="bisections around the cut-off")
    pp = sub.add_parser("paper", help="the paper's table: FL/SMC x position/torque, SMC step")
    pp.add_argument("--position-rig", default=None)
    pp.add_argument("--torque-rig", default=None)
    pp.add_argument("--frequencies", default=None)
    pp.add_argument("--refine", type=int, default=2)
    pp.add_argument("--no-noise", action="store_true")
    pp.add_argument("--seed", type=int, default=0)
    pp.add_argument("--duration", type=float, default=4.0)
    pp.add_argument("--band", type=float, default=0.02)
    pp.add_argument("--out", required=True)
    t = sub.add_parser("loop-timing", help="the controller node's 500 Hz loop over ROS")
    t.add_argument("--duration", type=float, required=True, help="measured seconds")
    t.add_argument("--executor", choices=("single", "events", "both"), default="both")
    t.add_argument("--law", choices=("fl", "smc"), default="smc",
                   help="control law: fl (feedback linearisation) or smc (sliding mode); default smc")
    t.add_argument("--mode", choices=("position", "torque"), default="position",
                   help="controlled output: position (theta) or torque (T_l = k_load theta, needs a rig with k_load > 0, e.g. --rig torque); default position")
    t.add_argument("--frequency", type=float, default=0.5, help="reference sine, Hz")
    t.add_argument("--no-plant", action="store_true", help="controller alone (safe state)")
    t.add_argument("--param", action="append", metavar="NAME:=VALUE",
                   help="a controller parameter, e.g. fifo_priority:=50 or cpu_affinity:=[1] "
                        "(repeatable)")
    t.add_argument("--plant-param", action="append", metavar="NAME:=VALUE",
                   help="a parameter of the simulated plant, e.g. fifo_priority:=60 (repeatable)")
    t.add_argument("--out", required=True)
    pr = sub.add_parser("profile", help="play a t,u command profile open-loop on the simulated "
                                        "bench (as sma-identify design writes it); record.csv")
    pr.add_argument("--profile", required=True, metavar="P.csv",
                    help="CSV with columns t (s) and u (drive command), u held until the next t")
    pr.add_argument("--rig", default=None, help="rig YAML (shared/spec/data-format.md)")
    pr.add_argument("--effects", nargs="*", default=[], help="effects of the simulated plant")
    pr.add_argument("--rate", type=float, default=500.0, help="DAQ rate of the record, Hz")
    pr.add_argument("--no-noise", action="store_true", help="ideal sensors")
    pr.add_argument("--seed", type=int, default=0, help="sensor noise seed")
    pr.add_argument("--out", required=True, help="output directory (record.csv, profile_run.json)")
    return p


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    handlers = {"bandwidth": bandwidth, "step": step, "robustness": robustness, "paper": paper,
                "loop-timing": loop_timing, "profile": profile}
    try:
        handlers[args.command](args)
    except UsageError as error:
        print(f"sma-experiment {args.command}: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    return 0


if __name__ == "__main__":
    sys.exit(main())
