"""The hidden-effect table: every bench of sma_core.identify.hidden, fitted and diagnosed.

For each experiment prints the baseline's held-out fit %, the faulty links, the
top three candidates (delta BIC, mean held-out fit gain, signature, fitted
effect parameters), the verdict and the wall time. This is the table of
docs/identification.md.

    python test/bench/bench_hidden_effects.py [--duration 40] [--only a,b] [--workers 2]
"""

import argparse
import os
import time

from sma_core.identify.diagnose import diagnose
from sma_core.identify.fit import fit
from sma_core.identify.hidden import EXPERIMENTS, hidden_record
from sma_core.identify.parallel import Pool
from sma_core.identify.problem import Data
from sma_core.model import Model


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--only", default="")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    names = args.only.split(",") if args.only else list(EXPERIMENTS)
    print(f"{args.duration:g} s records at 500 Hz, {args.workers} worker(s), load average "
          f"{os.getloadavg()[0]:.2f}")
    for name in names:
        exp = EXPERIMENTS[name]
        rec = hidden_record(name, duration=args.duration)
        data = Data(rec)
        t0 = time.perf_counter()
        with Pool(rec, workers=args.workers) as pool:
            res = fit(data, Model(rig=rec.rig), pool=pool)
            t_fit = time.perf_counter() - t0
            dg = diagnose(data, res, pool=pool)
        dt = time.perf_counter() - t0
        fits = ", ".join(f"{c} {v:.2f}" for c, v in dg.comparison.fit_percent.items())
        print(f"\n== {name} (hidden {exp.effects or 'nothing'}, seed {exp.seed}): baseline {fits}; "
              f"faulty links {dg.localisation.faulty or 'none'}; fit {t_fit:.0f} s, "
              f"total {dt:.0f} s")
        for c in dg.candidates[:3]:
            params = {n.split('.', 1)[1]: round(c.model[n], 6) for n in c.model.names
                      if n.startswith(c.effect + ".")}
            print(f"   {c.rank}. {c.effect:34s} dBIC {c.delta_bic:8.1f}  gain {c.mean_gain:+6.2f} %  "
                  f"signature {'yes' if c.signature['present'] else 'no '}  {params}")
        v = dg.verdict
        print(f"   verdict: {v['missing_effect']} ({v['confidence']})"
              + (f"; not told apart from {v['indistinguishable_from']}"
                 if v.get("indistinguishable_from") else ""), flush=True)


if __name__ == "__main__":
    main()
