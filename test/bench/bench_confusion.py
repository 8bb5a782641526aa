"""Benchmark (not a test): the diagnosis's confusion matrix on records of the independent bench.

Cases x seeds: each record from test/independent_bench (its own plant, effects,
integrator and instruments; a nominal rig file whose truth is off by a lab's
tolerances, ``--rig-error``), one catalogue effect on or none, diagnosed with
the whole catalogue as ``sma-identify diagnose`` does (the fit and one
diagnosis: ``climb(max_steps=0)``). Prints:

* the confusion matrix, true effect x verdict;
* the false-effect rate on clean records (a verdict naming any effect);
* per confidence level, how many verdicts it was given to and the share of them
  that were right (the confidence a user reads, as a measured frequency);
* the share of named verdicts whose effect's link failed and whose signature was
  present, and how often the signature is present among each record's three best
  candidates for the record's true effect and for any other (each candidate's signature
  checks are stored, so another rule can be recounted from the file);
* the rig constants called off and at the edge by the model the verdict leads to,
  for truths within their tolerance (``--rig-error`` 1 or under: every one) and
  outside it, and the mean seconds per diagnosis.

Each record's result is one JSON line appended to ``--out`` as soon as it is
done, so a run cut off goes on where it stopped; ``--report`` prints the tables
of a results file without running anything.

    ./sma shell python test/bench/bench_confusion.py [--cases clean,latent_heat,...]
        [--seeds 1,2,3] [--duration 40] [--rig-error 1.0] [--workers 2]
        [--out out/confusion.jsonl] [--report]
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path
import sys
import tempfile
import time

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from independent_bench import case_seed  # noqa: E402  (the bench, from test/)
from independent_bench import CASES  # noqa: E402  (the bench, from test/)


def run_one(case: str, seed: int, duration: float, rig_error: float, workers: int) -> dict:
    from independent_bench import make_record
    from sma_core.effects import EFFECTS
    from sma_core.identify.ladder import climb
    from sma_core.identify.parallel import Pool
    from sma_core.identify.problem import Data
    from sma_core.model import Model
    from sma_core.record import load_record
    from sma_core.rig import load_rig

    effects = [] if case == 'clean' else [case]
    s = case_seed(case, seed)
    br = make_record(tempfile.mkdtemp(prefix='confusion-'), effects=effects, seed=s,
                     duration=duration, rig_error=rig_error)
    rig = load_rig(br.rig)
    rec = load_record([str(br.csv)], rig=rig)
    t0 = time.perf_counter()
    data = Data(rec)
    with Pool(rec, workers=workers) as pool:
        ladder = climb(data, Model(rig), max_steps=0, pool=pool)
        seconds = time.perf_counter() - t0
        dg = ladder.rungs[-1].diagnosis
        said = dg.rig_findings(data, pool)
    v = dg.verdict
    named = v.get('missing_effect')
    out = {'case': case, 'seed': s, 'duration': duration, 'rig_error': rig_error,
           'verdict': named, 'confidence': v.get('confidence'), 'reason': v.get('reason'),
           'faulty': list(dg.localisation.faulty), 'noise_floor': br.noise_floor,
           'baseline_fit': dict(dg.comparison.fit_percent), 'seconds': seconds,
           'top': [{'effect': c.effect, 'delta_bic': c.delta_bic, 'mean_gain': c.mean_gain,
                    'top_gain': c.top_gain,
                    'signature': bool(c.signature['present']),
                    'checks': {k: c.signature[k] for k in (
                        'link_fails', 'channels_match', 'regimes_tested', 'error_concentration',
                        'gain_concentration', 'excess_explained', 'shape')}}
                   for c in dg.candidates[:3]],
           # the rig constants as the verdict's model fits them, in tolerances from the file
           'rig': {f['name']: {'deviation': f['deviation_in_tolerances'],
                               'truth': (br.truth['constants'][f['name']] - f['rig_file'])
                               / f['tolerance'], 'std': f['std'] / f['tolerance'],
                               'off': f['off'], 'edge': f['edge']} for f in said}}
    if named:
        cand = dg.candidate(named)
        link = EFFECTS[named].signature.link
        out.update(named_fit=dict(cand.fit_percent), signature=bool(cand.signature['present']),
                   link=link, link_fails=(link in dg.localisation.faulty) if link != 'sensor'
                   else None)
    return out


def report(rows: list[dict]) -> str:
    lines = []
    cases = [c for c in CASES if any(r['case'] == c for r in rows)]
    cases += sorted({r['case'] for r in rows} - set(cases))
    verdicts = sorted({r['verdict'] or 'none' for r in rows}, key=lambda v: (v != 'none', v))
    count = collections.Counter((r['case'], r['verdict'] or 'none') for r in rows)
    short = {v: v[:6] for v in verdicts}
    lines.append(f'{len(rows)} records, durations {sorted({r["duration"] for r in rows})} s, '
                 f'rig error {sorted({r["rig_error"] for r in rows})}')
    lines.append('')
    lines.append('true \\ verdict'.ljust(36) + ''.join(short[v].rjust(8) for v in verdicts))
    for c in cases:
        lines.append(c.ljust(36) + ''.join(str(count[(c, v)] or '.').rjust(8) for v in verdicts))
    lines.append('(columns: ' + ', '.join(f'{short[v]} = {v}' for v in verdicts) + ')')
    right = [(r['verdict'] or 'clean') == r['case'] for r in rows]
    clean = [r for r in rows if r['case'] == 'clean']
    if clean:
        false = sum(r['verdict'] is not None for r in clean)
        lines.append(f'false effects on clean records: {false} of {len(clean)} '
                     f'({100.0 * false / len(clean):.1f} %)')
    for level in ('high', 'medium', 'low'):
        for kind, pick in (('named', lambda r: r['verdict'] is not None),
                           ('null', lambda r: r['verdict'] is None)):
            got = [ok for ok, r in zip(right, rows) if r['confidence'] == level and pick(r)]
            if got:
                lines.append(f'{kind} verdicts at "{level}": {len(got)}, right '
                             f'{sum(got)} ({100.0 * sum(got) / len(got):.1f} %)')
    named = [r for r in rows if r['verdict'] is not None]
    if named:
        links = [r['link_fails'] for r in named if r.get('link_fails') is not None]
        lines.append(f'named verdicts with their link failing: {sum(links)} of {len(links)}; '
                     f'with the signature present: {sum(r["signature"] for r in named)} of '
                     f'{len(named)}')
    # the signature of the record's own effect and of the others, among the three best
    mine = [c['signature'] for r in rows for c in r['top'] if c['effect'] == r['case']]
    other = [c['signature'] for r in rows for c in r['top'] if c['effect'] != r['case']]
    lines.append(f'signature present among the three best candidates: the true effect {sum(mine)} '
                 f'of {len(mine)}, any other {sum(other)} of {len(other)}')
    rig = [(r, n, f) for r in rows for n, f in r.get('rig', {}).items()]
    for where, pick in (('within', lambda f: abs(f['truth']) <= 1.0),
                        ('outside', lambda f: abs(f['truth']) > 1.0)):
        got = [(r, n, f) for r, n, f in rig if pick(f)]
        if got:
            off = [f"{r['case']} {r['seed']} {n}" for r, n, f in got if f['off']]
            lines.append(f'rig constants whose truth is {where} its tolerance: {len(got)}; called '
                         f'off {len(off)}, at the edge {sum(f["edge"] for _, _, f in got)}'
                         + (f' (off: {", ".join(off)})' if off and where == 'within' else ''))
    secs = [r['seconds'] for r in rows]
    lines.append(f'diagnosis: {sum(secs) / len(secs):.0f} s per record on average, '
                 f'{sum(secs) / 60:.1f} min in all')
    return '\n'.join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--cases', default=','.join(CASES))
    ap.add_argument('--seeds', default='1,2,3')
    ap.add_argument('--duration', type=float, default=40.0)
    ap.add_argument('--rig-error', type=float, default=1.0)
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--out', default='out/confusion.jsonl')
    ap.add_argument('--report', action='store_true', help='print the tables of --out and stop')
    args = ap.parse_args()
    out = Path(args.out)
    rows = [json.loads(x) for x in out.read_text().splitlines() if x.strip()] if out.exists() else []
    if not args.report:
        out.parent.mkdir(parents=True, exist_ok=True)
        done = {(r['case'], r['seed'], r['duration'], r['rig_error']) for r in rows}
        for seed in [int(s) for s in args.seeds.split(',')]:
            for case in args.cases.split(','):
                s = case_seed(case, seed)
                if (case, s, args.duration, args.rig_error) in done:
                    continue
                row = run_one(case, seed, args.duration, args.rig_error, args.workers)
                rows.append(row)
                with out.open('a') as f:
                    f.write(json.dumps(row) + '\n')
                print(f"{case} seed {s}: verdict {row['verdict']} ({row['confidence']}), "
                      f"{row['seconds']:.0f} s", flush=True)
    if not rows:
        print(f'no results in {out}')
        return 1
    print(report(rows))
    return 0


if __name__ == '__main__':
    sys.exit(main())
