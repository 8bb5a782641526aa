"""Benchmark (not a test): does the designed experiment tell apart what a weak record did not,
on the independent bench?

For each seed: a first record of the independent bench (test/independent_bench: its own
plant, latent heat, integrator and instruments) with latent heat on, ``--first`` seconds at
``--scale`` of the drive range (the bench's holds and ramps, scaled), diagnosed with the two
candidates ``--between``; the profile designed between their two fitted models
(``sma_core.identify.design.design_between``, ``--duration`` s); that profile played on the
independent bench (a new record, the next seed's noise) and diagnosed again. Prints per seed
the two candidates' delta BIC on both records, the design's predicted separation, and
whether the second record names the true effect (latent heat) first by more than BIC_MARGIN;
then the count.

    ./sma shell python test/bench/bench_design.py [--seeds 5,6,7] [--first 5] [--scale 0.5]
        [--duration 16] [--between latent_heat,phase_dependent_resistance]
"""

import argparse
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from independent_bench import make_record  # noqa: E402  (the bench, from test/)
from independent_bench.drive import holds_and_ramps  # noqa: E402


def separation(br, names):
    from sma_core.identify.diagnose import diagnose
    from sma_core.identify.fit import fit
    from sma_core.identify.parallel import Pool
    from sma_core.identify.problem import Data
    from sma_core.model import Model
    from sma_core.record import load_record
    from sma_core.rig import load_rig
    rig = load_rig(br.rig)
    rec = load_record([str(br.csv)], rig=rig)
    data = Data(rec)
    with Pool(rec, workers=2) as pool:
        base = fit(data, Model(rig), pool=pool)
        dg = diagnose(data, base, candidates=list(names), pool=pool)
    return rec, data, dg, [dg.candidate(n) for n in names]


def one(seed, args, names):
    from sma_core.experiments.profile import Profile
    from sma_core.identify.compare import compare
    from sma_core.identify.design import design_between
    from sma_core.identify.diagnose import BIC_MARGIN
    from sma_core.identify.parallel import Pool
    out = Path(tempfile.mkdtemp(prefix='design-'))
    t0 = time.perf_counter()
    br = make_record(out, effects=['latent_heat'], seed=seed, duration=args.first,
                     command=lambda t: args.scale * holds_and_ramps(t, seed + 1))
    rec, data, dg, first = separation(br, names)
    best, other = sorted(first, key=lambda c: c.delta_bic)
    with Pool(rec, workers=2) as pool:
        d = design_between(data, best.model, other.model, [best.effect, other.effect],
                           compare(data, best.model), dg.scorer, duration=args.duration,
                           pool=pool)
    br2 = make_record(out / 'second', effects=['latent_heat'], seed=seed + 1,
                      duration=args.duration,
                      command=Profile(d.t, d.u).at)
    _, _, _, second = separation(br2, names)
    gap1 = abs(first[0].delta_bic - first[1].delta_bic)
    gap2 = abs(second[0].delta_bic - second[1].delta_bic)
    winner = min(second, key=lambda c: c.delta_bic).effect
    right = winner == 'latent_heat' and gap2 > BIC_MARGIN
    print(f'seed {seed}: first record ' + ', '.join(f'{c.effect} {c.delta_bic:+.1f}' for c in first)
          + f' (gap {gap1:.1f}, wires at most {max(np.max(rec["T_a"]), np.max(rec["T_b"])):.0f} degC);'
          f' design predicted {d.predicted:.0f} (first record {d.first_record:.1f}), peak'
          f' {d.peak_temperature:.0f} degC; second record '
          + ', '.join(f'{c.effect} {c.delta_bic:+.1f}' for c in second)
          + f' (gap {gap2:.1f}): {"separated, the true one first" if right else "NOT separated" if gap2 <= BIC_MARGIN else "separated, the WRONG one first"}'
          f' [{time.perf_counter() - t0:.0f} s]', flush=True)
    return gap1 < BIC_MARGIN, right


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--seeds', default='5,6,7')
    p.add_argument('--first', type=float, default=5.0, help='first record, s (default 5)')
    p.add_argument('--scale', type=float, default=0.5, help='its share of the drive range')
    p.add_argument('--duration', type=float, default=16.0, help='designed profile, s')
    p.add_argument('--between', default='latent_heat,phase_dependent_resistance')
    args = p.parse_args()
    names = tuple(args.between.split(','))
    rows = [one(int(s), args, names) for s in args.seeds.split(',')]
    weak = [r for w, r in rows if w]
    print(f'{len(rows)} seeds: the first record did not tell the two apart on {len(weak)}; of '
          f'those, the designed record named the true effect first beyond the margin on '
          f'{sum(weak)} (on {sum(r for _, r in rows)} of all {len(rows)})')


if __name__ == '__main__':
    main()
