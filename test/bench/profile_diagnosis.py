"""Where the diagnosis's time goes: simulations and seconds by the part of the work that ran them.

Runs ``sma_core.identify.api.diagnose`` (fit, diagnosis, the ladder, the second diagnosis) of
a hidden-effect record in one process (``--workers 1``: every simulation is counted here) and
counts each call of the kernel by the innermost step of the method that made it (the stage of
a fit, the phase stage's multi-start, a candidate's screening or joint refit, a Jacobian
column or a residual, the scoring), with the CPU seconds spent in the kernel and around it.

    python test/bench/profile_diagnosis.py [--hidden latent_heat] [--duration 20] [--src DIR]
"""

import argparse
import collections
import os
from pathlib import Path
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[2]

#: (function name in the stack, label): the first found, innermost first, names what ran.
WHAT = (('jac', 'jacobian column'), ('fun', 'residual'), ('_costs', 'multi-start evaluation'),
        ('forcing_floor', 'link tests'), ('where_it_fails', 'link tests'),
        ('compare', 'comparison'), ('working_stress', 'working stress'))


def label(frame) -> str:
    names = []
    while frame is not None:
        names.append(frame.f_code.co_name)
        frame = frame.f_back
    what = next((lab for fn, lab in WHAT if fn in names), 'other')
    if '_multistart' in names:
        where = 'phase multi-start' + (' (candidate)' if 'run' in names else '')
    elif 'run' in names and 'diagnose' in names:
        where = 'candidate staged refit' if 'fit' in names else 'candidate screening/joint refit'
    elif 'diagnose' in names:
        where = 'diagnosis scoring'
    elif 'fit' in names:
        where = 'fit (baseline, ladder)'
    else:
        where = 'other'
    return f'{where}: {what}'


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--hidden', default='latent_heat')
    ap.add_argument('--duration', type=float, default=20.0)
    ap.add_argument('--max-steps', type=int, default=2)
    ap.add_argument('--src', default=None)
    args = ap.parse_args()
    sys.path.insert(0, str(Path(args.src).resolve()) if args.src else str(ROOT / 'src'))
    from sma_core import simulate as sim_module
    from sma_core.identify import api
    from sma_core.identify import problem
    from sma_core.identify.hidden import hidden_record
    counts = collections.Counter()
    seconds = collections.Counter()
    samples = collections.Counter()
    original = sim_module.simulate

    def counted(model, t, *a, **kw):
        c0 = time.process_time()
        out = original(model, t, *a, **kw)
        key = label(sys._getframe(1))
        counts[key] += 1
        seconds[key] += time.process_time() - c0
        samples[key] += len(t)
        return out

    problem.simulate = counted
    rec = hidden_record(args.hidden, args.duration)
    c0, w0 = time.process_time(), time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        rep = api.diagnose(rec, Path(tmp) / 'r', workers=1, max_steps=args.max_steps)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    total = sum(seconds.values())
    print(f"{args.hidden} {args.duration:g} s: wall {wall:.1f} s, cpu {cpu:.1f} s, of it in "
          f"simulations {total:.1f} s ({sum(counts.values())} runs); load "
          f"{os.getloadavg()[0]:.1f}; verdict {rep['verdict']['missing_effect']}")
    print(f"{'where: what':58s} {'runs':>6s} {'cpu s':>8s} {'share':>6s} {'ms/run':>7s}")
    for key, s in seconds.most_common():
        print(f'{key:58s} {counts[key]:6d} {s:8.1f} {s / total:6.1%} {1e3 * s / counts[key]:7.1f}')


if __name__ == '__main__':
    main()
