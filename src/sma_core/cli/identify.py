"""sma-identify: compare the model with a record, see where it fails, name the missing effect.

    sma-identify diagnose RECORD... [--rig RIG.yaml] --out DIR
    sma-identify diagnose RECORD... --batch [--scheduler tcp://HOST:8786] --out DIR
    sma-identify fit RECORD... [--rig RIG.yaml] --effects a,b --out DIR
    sma-identify design RECORD... --between A,B --duration S --out DIR
                                   (or --parameter J: the experiment for one parameter)

A RECORD is one CSV (shared/spec/data-format.md), a rosbag2 directory, or
several files that form one experiment (wire test files included). Writes
DIR/report.json, PNG plots and DIR/report.html; progress lines go to stderr.
With --batch each RECORD is an experiment of its own, diagnosed on a Dask cluster
(a local one of --workers processes, or the scheduler at --scheduler):
DIR/<record>/ for each and DIR/batch.json (sma_core.identify.batch).
Progress goes to stderr: in a terminal a progress bar per batch of
candidates (counts and time left), plain lines otherwise, each candidate's
result as soon as its refit is done.
Before the fit each record is checked for what a loader cannot see
(sma_core.record_checks): a file too large for the memory available, values in
the wrong units, a stuck sensor (--on-stuck refuse|split|ignore) and
a clock jump (--on-jump refuse|split, in a record with the driver's sequence
column, as the recorder's bags have); refused by default.
Exit status: 0 done, 2 bad input (the message names what is wrong, a --scheduler
that does not answer included; nothing is written), 1 another failure (with --batch:
a record whose diagnosis failed; the others are reported).
"""

from __future__ import annotations

import argparse
import sys

from ..effects import UnknownEffectError
from ..record import RecordError
from ..record_checks import ON_JUMP, ON_STUCK, name_repairs
from ..rig import RigError


def _effects(text: str | None) -> list[str]:
    return [e.strip() for e in text.split(",") if e.strip()] if text else []


def _temperature_limit(text: str) -> float:
    """A wire temperature limit inside :data:`sma_core.safety.SAFETY_BOUNDS` (argparse type)."""
    from ..safety import check_limit
    try:
        return check_limit("temperature_limit", float(text))
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sma-identify", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="See docs/identification.md for the method.")
    sub = p.add_subparsers(dest="command", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("records", nargs="+", metavar="RECORD",
                        help="CSV file, bag directory or wire test file(s) of one experiment")
    common.add_argument("--rig", metavar="RIG.yaml", help="the bench's rig file")
    common.add_argument("--out", required=True, metavar="DIR", help="report directory")
    common.add_argument("--effects", metavar="a,b", default="",
                        help="effects in the model to start from (ids or file.py:Class)")
    common.add_argument("--free", metavar="p,q", default="",
                        help="parameters to fit (default: A_s,A_f,M_s,M_f,C,J,c, the rig constants "
                             "R,h,wire_length,prestrain with their tolerances as priors, and every "
                             "effect parameter); other rig constants may be freed too")
    common.add_argument("--fraction", type=float, default=0.7,
                        help="share of each segment's duration fitted; the rest is held out "
                             "(default 0.7)")
    common.add_argument("--on-gap", choices=("refuse", "split"), default="refuse",
                        help="a gap longer than 10 sample periods: refuse the record (default) "
                             "or split it into segments")
    common.add_argument("--on-stuck", choices=ON_STUCK, default="refuse",
                        help="a sensor stuck at one value (a frozen converter, a loose "
                             "thermocouple, an input at its rail): refuse the record (default), "
                             "split it (cut the stuck stretches out; the pieces become segments) "
                             "or ignore it (fit it as it is)")
    common.add_argument("--on-jump", choices=ON_JUMP, default="refuse",
                        help="a clock jump (a time step that does not match the driver's "
                             "sequence column, as in the recorder's bags): refuse the record "
                             "(default) or split it into segments there")
    common.add_argument("--workers", type=int, default=None,
                        help="processes for the fit (default: every core)")
    common.add_argument("--quiet", action="store_true", help="no progress lines")
    d = sub.add_parser("diagnose", parents=[common], help="fit, where it fails, which effect is "
                       "missing, add it, diagnose again")
    d.add_argument("--candidates", metavar="x,y", default="",
                   help="more candidate effects to try (your own: path/file.py:Class)")
    d.add_argument("--max-steps", type=int, default=2,
                   help="effects added one after the other at most (default 2)")
    d.add_argument("--exclude", metavar="x,y", default="",
                   help="catalogue effects withheld from the candidates (ruled out already)")
    d.add_argument("--no-discovery", action="store_true",
                   help="no term discovery when nothing in the catalogue explains the error")
    d.add_argument("--no-experiment", action="store_true",
                   help="no experiment design after the diagnosis")
    d.add_argument("--experiment-duration", type=float, default=None, metavar="S",
                   help="length of a proposed experiment, s (default 30)")
    d.add_argument("--batch", action="store_true",
                   help="each RECORD is its own experiment: diagnose them all, DIR/<record>/ "
                        "each and DIR/batch.json")
    d.add_argument("--engine", choices=("dask", "processes"), default="dask",
                   help="with --batch: run every record's tasks on one Dask cluster (default) "
                        "or the records one after another on the local process pool")
    d.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="with --batch: a running Dask scheduler (tcp://host:8786) instead of a "
                        "local cluster of --workers processes")
    d.add_argument("--at-once", type=int, default=None, metavar="N",
                   help="with --batch: records in flight at once (default: one per worker)")
    g = sub.add_parser("design", parents=[common], help="the drive profile that tells two "
                       "candidates apart (or identifies one parameter)")
    which = g.add_mutually_exclusive_group(required=True)
    which.add_argument("--between", metavar="A,B", help="two candidate effects to separate")
    which.add_argument("--parameter", metavar="NAME", help="a parameter to identify (e.g. J)")
    g.add_argument("--duration", type=float, required=True, metavar="S",
                   help="length of the experiment, s")
    g.add_argument("--temperature-limit", type=_temperature_limit, default=None, metavar="DEGC",
                   help="wire temperature limit (default: the driver's, 130 degC)")
    f = sub.add_parser("fit", parents=[common], help="fit a chosen model and report on it")
    f.add_argument("--no-diagnosis", action="store_true",
                   help="only fit and compare (no candidates)")
    return p


def _print_design(report: dict, out: str) -> None:
    e = report["experiment"]
    if e["kind"] == "between":
        print(f"experiment separating {' and '.join(e['between'])}: predicted delta BIC "
              f"{e['predicted_separation']:.1f} (the record's own input: "
              f"{e['first_record_separation']:.1f}; threshold {e['threshold']:g})")
    else:
        print(f"experiment for {e['parameter']}: predicted relative std "
              f"{e['predicted_relative_std']:.3g} (the record's own input: "
              f"{e['first_record_relative_std']:.3g}); identifiable: {e['identifiable']}")
    print(f"profile: {out}/{e['profile_file']}")


def _batch(args, rig, progress, kw) -> int:
    """``diagnose --batch``: the records diagnosed one by one (sma_core.identify.batch); a table."""
    from ..identify.batch import diagnose_batch
    result = diagnose_batch(args.records, args.out, rig, progress, engine=args.engine,
                            scheduler=args.scheduler, at_once=args.at_once, on_gap=args.on_gap,
                            extra_candidates=_effects(args.candidates), max_steps=args.max_steps,
                            exclude=_effects(args.exclude), discovery=not args.no_discovery,
                            design=not args.no_experiment,
                            design_duration=args.experiment_duration, **kw)
    for row in result["records"]:
        if row["status"] != "ok":
            print(f"{row['record']}: failed: {row['error']}")
            continue
        fits = "/".join(f"{x:.2f}" for x in row["baseline_fit_percent"].values() if x is not None)
        last = "/".join(f"{x:.2f}" for x in (row["final_fit_percent"] or {}).values()
                        if x is not None)
        found = row["missing_effect"] or ("not in the catalogue" if row["not_in_catalogue"]
                                          else "none")
        print(f"{row['record']}: missing effect {found}"
              + (f" ({row['confidence']} confidence)" if row["missing_effect"] else "")
              + f"; held-out fit % {fits} -> {last}; {row['seconds']:.0f} s")
    print(f"{len(result['records'])} record(s) in {result['seconds']:.0f} s on {result['engine']}"
          f"; {result['failed']} failed; summary: {args.out}/batch.json")
    return 1 if result["failed"] else 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from ..identify import api
    from ..identify.parallel import Cancelled
    from ..identify.progress import Display
    from ..record import load_record
    from ..rig import load_rig
    display = Display(sys.stderr)

    def progress(msg: str) -> None:
        if not args.quiet:
            display(msg)

    try:
        rig = load_rig(args.rig) if args.rig else None
        if not getattr(args, "batch", False):
            if getattr(args, "scheduler", None) or getattr(args, "at_once", None):
                raise ValueError("--scheduler and --at-once need --batch")
            api.check_sizes(args.records)
            record = load_record(args.records, on_gap=args.on_gap, rig=rig)
        elif args.engine != "dask" and (args.scheduler or args.at_once):
            raise ValueError("--scheduler and --at-once need --engine dask")
        kw = dict(effects=_effects(args.effects), fraction=args.fraction, workers=args.workers,
                  free=_effects(args.free) or None, on_stuck=args.on_stuck,
                  on_jump=args.on_jump)
        if args.command == "diagnose" and args.batch:
            return _batch(args, rig, progress, kw)
        if args.command == "diagnose":
            report = api.diagnose(record, args.out, rig, progress,
                                  extra_candidates=_effects(args.candidates),
                                  max_steps=args.max_steps, exclude=_effects(args.exclude),
                                  discovery=not args.no_discovery,
                                  design=not args.no_experiment,
                                  design_duration=args.experiment_duration, **kw)
        elif args.command == "design":
            report = api.design(record, args.out, rig, progress,
                                between=_effects(args.between) if args.between else None,
                                parameter=args.parameter, duration=args.duration,
                                temperature_limit=args.temperature_limit, **kw)
            _print_design(report, args.out)
            return 0
        else:
            report = api.fit(record, args.out, rig, progress, diagnosis=not args.no_diagnosis, **kw)
    except (RecordError, RigError, UnknownEffectError, FileExistsError, KeyError, ValueError,
            TypeError, ConnectionError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        if isinstance(exc, RecordError):    # the record checks name their repairs as keywords
            msg = name_repairs(str(msg), lambda key, value: f"--{key.replace('_', '-')} {value}")
        print(f"sma-identify: error: {msg}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, Cancelled):
        display.close()
        print("sma-identify: interrupted; nothing written", file=sys.stderr)
        return 130
    finally:
        display.close()
    v = report.get("verdict", {})
    fits = report["baseline"]["fit_percent"]
    if v.get("not_in_catalogue"):
        where = v.get("where") or (f"{v['link']} link" if v.get("link") else "record")
        print(f"not in the catalogue: the error left in {where} is explained by no candidate")
    disc = report.get("discovery")
    if disc and disc.get("survived"):
        print("discovered: " + "; ".join(f"{t['term']} (a = {t['coefficient']:.4g} {t['unit']})"
                                         for t in disc["terms"])
              + f" -> {disc['effect_spec']} (in {args.out})")
    elif disc:
        print(f"discovery: {disc['reason']}")
    if report.get("experiment"):
        print(f"next experiment: {report['experiment']['why']}; profile "
              f"{args.out}/{report['experiment']['profile_file']}")
    print("held-out fit %: " + ", ".join(f"{c} {x:.2f}" for c, x in fits.items() if x is not None))
    if report["mode"] != "fit" or report.get("candidates"):
        print(f"missing effect: {v.get('missing_effect') or 'none'}"
              + (f" ({v.get('confidence')} confidence)" if v.get("missing_effect") else ""))
    for finding in report.get("rig_constants", []):
        if finding["off"] or finding.get("edge"):
            print("rig constant " + finding["text"])
    ladder = report.get("ladder", [])
    if len(ladder) > 1:
        print("ladder: " + " -> ".join(
            ("baseline" if not s["added"] else "+" + s["added"]) + " "
            + "/".join(f"{x:.2f}" for x in s["fit_percent"].values() if x is not None)
            for s in ladder))
    print(f"report: {args.out}/report.html")
    return 0


if __name__ == "__main__":
    sys.exit(main())
