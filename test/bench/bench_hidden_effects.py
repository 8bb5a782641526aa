"""The hidden-effect table: every bench of sma_core.identify.hidden, fitted and diagnosed.

For each experiment prints the baseline's held-out fit %, the faulty links, the
top three candidates (delta BIC, mean held-out fit gain, signature, fitted
effect parameters), the verdict and the wall time. This is the table of
docs/identification.md, and the same work as src/test/test_identify_hidden.py
(2 workers, 40 s records; an experiment with two hidden effects is climbed, as
its test does), so ``--json`` keeps what that test's verdicts and fit % were
for a later version to be compared with (``--compare A.json B.json``).
``--src DIR`` imports ``sma_core`` from another source tree (e.g. an export of main).

    python test/bench/bench_hidden_effects.py [--duration 40] [--only a,b] [--workers 2]
        [--src DIR] [--json out/hidden.json]
    python test/bench/bench_hidden_effects.py --compare before.json after.json
"""

import argparse
import json
import os
from pathlib import Path
import sys
import time

ROOT = Path(__file__).resolve().parents[2]


def run(name, args) -> dict:
    from sma_core.identify.diagnose import diagnose
    from sma_core.identify.fit import fit
    from sma_core.identify.hidden import EXPERIMENTS
    from sma_core.identify.hidden import hidden_record
    from sma_core.identify.ladder import climb
    from sma_core.identify.parallel import Pool
    from sma_core.identify.problem import Data
    from sma_core.model import Model
    exp = EXPERIMENTS[name]
    rec = hidden_record(name, duration=args.duration)
    data = Data(rec)
    t0 = time.perf_counter()
    row = {'name': name, 'load_before': os.getloadavg()[0]}
    with Pool(rec, workers=args.workers) as pool:
        if len(exp.effects) > 1:
            ladder = climb(data, Model(rig=rec.rig), max_steps=2, pool=pool)
            row['ladder'] = [{'added': r.added, 'fit_percent': r.fit_percent, 'bic': r.bic,
                              'verdict': r.diagnosis.verdict['missing_effect']
                              if r.diagnosis else None} for r in ladder.rungs]
            dg = ladder.rungs[0].diagnosis
            t_fit = ladder.rungs[0].fit.seconds
        else:
            res = fit(data, Model(rig=rec.rig), pool=pool)
            t_fit = time.perf_counter() - t0
            dg = diagnose(data, res, pool=pool)
    dt = time.perf_counter() - t0
    row.update({'seconds': dt, 'fit_seconds': t_fit, 'fit_percent': dg.comparison.fit_percent,
                'faulty': list(dg.localisation.faulty),
                'links': {lk['link']: lk['excess_error'] for lk in dg.localisation.links},
                'verdict': dg.verdict['missing_effect'], 'confidence': dg.verdict['confidence'],
                'candidates': {c.effect: {'rank': c.rank, 'delta_bic': c.delta_bic,
                                          'fit_percent': c.fit_percent,
                                          'mean_gain': c.mean_gain} for c in dg.candidates}})
    fits = ', '.join(f'{c} {v:.2f}' for c, v in dg.comparison.fit_percent.items())
    print(f"\n== {name} (hidden {exp.effects or 'nothing'}, seed {exp.seed}): baseline {fits}; "
          f"faulty links {dg.localisation.faulty or 'none'}; fit {t_fit:.0f} s, "
          f"total {dt:.0f} s")
    for c in dg.candidates[:3]:
        params = {n.split('.', 1)[1]: round(c.model[n], 6) for n in c.model.names
                  if n.startswith(c.effect + '.')}
        print(f"   {c.rank}. {c.effect:34s} dBIC {c.delta_bic:8.1f}  gain {c.mean_gain:+6.2f} %  "
              f"signature {'yes' if c.signature['present'] else 'no '}  {params}")
    v = dg.verdict
    print(f"   verdict: {v['missing_effect']} ({v['confidence']})"
          + (f"; not told apart from {v['indistinguishable_from']}"
             if v.get('indistinguishable_from') else ''), flush=True)
    if 'ladder' in row:
        print('   ladder: ' + ' -> '.join(f"{s['added'] or 'baseline'} (verdict {s['verdict']})"
                                           for s in row['ladder']))
    return row


def compare(a_path, b_path) -> None:
    a, b = (json.loads(Path(p).read_text()) for p in (a_path, b_path))
    rb = {r['name']: r for r in b['rows']}
    print(f"A: {a_path} ({a['src']}), B: {b_path} ({b['src']})")
    print(f"{'experiment':36s} {'verdict A / B':>50s} {'max |d fit %|':>13s} {'s A':>6s} {'s B':>6s}")
    ta = tb = 0.0
    for r in a['rows']:
        s = rb.get(r['name'])
        if s is None:
            continue
        d = max(abs(r['fit_percent'][c] - s['fit_percent'][c]) for c in r['fit_percent'])
        vc = r['candidates'].get(r['verdict'] or '', {}).get('fit_percent', {})
        wc = s['candidates'].get(s['verdict'] or '', {}).get('fit_percent', {})
        if vc and wc:
            d = max(d, max(abs(vc[c] - wc[c]) for c in vc))
        same = 'same' if r['verdict'] == s['verdict'] else 'DIFFERENT'
        print(f"{r['name']:36s} {str(r['verdict']) + ' / ' + str(s['verdict']) + ' ' + same:>50s} "
              f"{d:13.4f} {r['seconds']:6.0f} {s['seconds']:6.0f}")
        if 'ladder' in r and 'ladder' in s:
            print('   ladder A: ' + ' -> '.join(str(x['added']) for x in r['ladder'])
                  + '; B: ' + ' -> '.join(str(x['added']) for x in s['ladder']))
        ta += r['seconds']
        tb += s['seconds']
    print(f'total seconds A {ta:.0f}, B {tb:.0f} (x{ta / max(tb, 1e-9):.2f})')


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--duration', type=float, default=40.0)
    ap.add_argument('--only', default='')
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--src', default=None)
    ap.add_argument('--json', default=None)
    ap.add_argument('--compare', nargs=2)
    args = ap.parse_args()
    if args.compare:
        compare(*args.compare)
        return
    src = str(Path(args.src).resolve()) if args.src else str(ROOT / 'src')
    sys.path.insert(0, src)
    os.environ['PYTHONPATH'] = src + os.pathsep + os.environ.get('PYTHONPATH', '')
    from sma_core.identify.hidden import EXPERIMENTS
    names = args.only.split(',') if args.only else list(EXPERIMENTS)
    out = {'src': src, 'duration': args.duration, 'workers': args.workers,
           'load_start': os.getloadavg()[0], 'started': time.strftime('%Y-%m-%d %H:%M:%S'),
           'rows': []}
    print(f'{args.duration:g} s records at 500 Hz, {args.workers} worker(s), load average '
          f'{os.getloadavg()[0]:.2f}, sma_core from {src}')
    for name in names:
        out['rows'].append(run(name, args))
        if args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == '__main__':
    main()
