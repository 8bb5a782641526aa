"""Benchmark: the whole diagnosis with the ladder of 150 s, 500 Hz records (issue 15.1: 2 minutes).

What a user waits for after a recording: ``sma_core.identify.api.diagnose`` of a
record (the baseline fit, every candidate refitted and scored, the verdict's
effect added and the model refitted, the second diagnosis, the report written),
on the hidden-effect benches of ``sma_core.identify.hidden`` at 150 s.

The records are written once to ``--records DIR`` (``<name>-<duration>s.npz``)
and read from there afterwards, so that two versions of the code (``--src``:
the ``src`` directory whose ``sma_core`` is imported, e.g. an export of main)
are measured on the same samples even when their kernels differ in the last
digits. Results (wall times by phase, load average, verdicts, held-out fit %,
each candidate's delta BIC) go to ``--json``; ``--compare A.json B.json``
prints the two side by side and the largest fit % difference.

    python test/bench/bench_ladder.py [--src DIR] [--hidden latent_heat,...] [--duration 150]
        [--workers 2] [--max-steps 2] [--records out/bench-records] [--json out/ladder.json]
    python test/bench/bench_ladder.py --compare before.json after.json

Not a test: timing depends on the machine and its load (printed beside it).
"""

import argparse
import json
import os
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def _import_path(src: str | None) -> str:
    path = str(Path(src).resolve()) if src else str(ROOT / 'src')
    sys.path.insert(0, path)
    os.environ['PYTHONPATH'] = path + os.pathsep + os.environ.get('PYTHONPATH', '')
    return path


def load_or_make(name: str, duration: float, directory: Path):
    """The hidden-effect record ``name`` of ``duration`` s, from ``directory`` when saved there."""
    from sma_core.identify.hidden import EXPERIMENTS
    from sma_core.identify.hidden import hidden_record
    from sma_core.record import Record
    from sma_core.rig import Rig
    path = directory / f'{name}-{duration:g}s.npz'
    if not path.exists():
        rec = hidden_record(name, duration)
        directory.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix('.tmp.npz')
        np.savez(tmp, t=rec.t, **{c: np.asarray(rec[c]) for c in rec.channel_names})
        os.replace(tmp, path)
    z = np.load(path)
    exp = EXPERIMENTS[name]
    rig = Rig().replace(**exp.rig) if exp.rig else Rig()
    return Record(z['t'], {c: z[c] for c in z.files if c != 't'}, sources=[path.name], rig=rig)


def run_one(name: str, args) -> dict:
    from sma_core.identify import api
    rec = load_or_make(name, args.duration, Path(args.records))
    lines: list[tuple[float, str]] = []
    t0 = time.perf_counter()

    def progress(msg: str) -> None:
        lines.append((time.perf_counter() - t0, msg))
        if not args.quiet:
            print(f'  {msg}', file=sys.stderr, flush=True)

    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        report = api.diagnose(rec, Path(tmp) / 'report', progress=progress,
                              max_steps=args.max_steps, workers=args.workers)
    wall = time.perf_counter() - t0
    ladder = [{'effects': s['effects'], 'added': s['added'],
               'fit_percent': {c: v for c, v in s['fit_percent'].items() if v is not None},
               'bic': s['bic'],
               'verdict': (s.get('verdict') or {}).get('missing_effect')} for s in report['ladder']]
    return {'record': name, 'duration': args.duration, 'wall_s': wall,
            'load_before': load0, 'load_after': os.getloadavg()[0],
            'baseline_fit_percent': {c: v for c, v in report['baseline']['fit_percent'].items()
                                     if v is not None},
            'verdict': report['verdict'].get('missing_effect'),
            'confidence': report['verdict'].get('confidence'),
            'candidates': {c['effect']: {'delta_bic': c['delta_bic'],
                                         'fit_percent': {k: v for k, v in c['fit_percent'].items()
                                                         if v is not None}}
                           for c in report['candidates']},
            'ladder': ladder, 'progress': lines}


def compare(a_path: str, b_path: str) -> None:
    a, b = (json.loads(Path(p).read_text()) for p in (a_path, b_path))
    print(f"A: {a_path} (src {a['src']}, load {a['load_start']:.1f})\n"
          f"B: {b_path} (src {b['src']}, load {b['load_start']:.1f})")
    rows_b = {r['record']: r for r in b['records']}
    for ra in a['records']:
        rb = rows_b.get(ra['record'])
        if rb is None:
            continue
        print(f"\n{ra['record']} ({ra['duration']:g} s): wall {ra['wall_s']:.1f} s -> "
              f"{rb['wall_s']:.1f} s (x{ra['wall_s'] / rb['wall_s']:.2f})")
        print(f"  verdict {ra['verdict']} ({ra['confidence']}) -> {rb['verdict']} ({rb['confidence']})")
        worst = 0.0
        for k, (sa, sb) in enumerate(zip(ra['ladder'], rb['ladder'])):
            fa, fb = sa['fit_percent'], sb['fit_percent']
            d = max(abs(fa[c] - fb[c]) for c in fa)
            worst = max(worst, d)
            print(f"  rung {k} {sa['added'] or 'baseline'} / {sb['added'] or 'baseline'}: "
                  + ', '.join(f'{c} {fa[c]:.3f}/{fb[c]:.3f}' for c in fa)
                  + f"; verdict {sa['verdict']} / {sb['verdict']}")
        if len(ra['ladder']) != len(rb['ladder']):
            print(f"  ladder length differs: {len(ra['ladder'])} / {len(rb['ladder'])}")
        for name, ca in sorted(ra['candidates'].items(), key=lambda kv: kv[1]['delta_bic']):
            cb = rb['candidates'].get(name)
            if cb is not None:
                print(f"    {name:36s} dBIC {ca['delta_bic']:9.1f} / {cb['delta_bic']:9.1f}")
        print(f'  largest held-out fit % difference on the ladder: {worst:.4f} points')


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--src', default=None, help='src directory whose sma_core is measured')
    ap.add_argument('--hidden', default='latent_heat')
    ap.add_argument('--duration', type=float, default=150.0)
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--max-steps', type=int, default=2)
    ap.add_argument('--records', default=str(ROOT / 'out' / 'bench-records'))
    ap.add_argument('--json', default=None)
    ap.add_argument('--quiet', action='store_true')
    ap.add_argument('--compare', nargs=2, metavar=('A.json', 'B.json'))
    args = ap.parse_args()
    if args.compare:
        compare(*args.compare)
        return
    src = _import_path(args.src)
    out = {'src': src, 'load_start': os.getloadavg()[0], 'cpus': os.cpu_count(),
           'started': time.strftime('%Y-%m-%d %H:%M:%S'), 'records': []}
    for name in args.hidden.split(','):
        r = run_one(name, args)
        out['records'].append(r)
        steps = ' -> '.join((s['added'] or 'baseline') + ' ' + '/'.join(
            f'{v:.2f}' for v in s['fit_percent'].values()) for s in r['ladder'])
        print(f"{name} {args.duration:g} s, {args.workers} workers: wall {r['wall_s']:.1f} s "
              f"(load {r['load_before']:.1f} -> {r['load_after']:.1f}); verdict {r['verdict']} "
              f"({r['confidence']}); ladder {steps}", flush=True)
        if args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == '__main__':
    main()
