"""Write src/test/data/kernel_reference.npz: the kernel's output before it was made faster.

The cases of ``src/test/test_simulate.py::test_kernel_matches_the_reference``:
the baseline and the model with every effect of ``sma_core.effects.EFFECTS``,
free-run at the default internal step (1 ms) and at the fit's 2 ms, and the
baseline driven by given temperatures; 20 s at 500 Hz of the
identification excitation, every 10th sample of every channel kept.

    python test/bench/make_kernel_reference.py [--src DIR] [--out src/test/data/kernel_reference.npz]

Run once with ``--src`` pointing at the source tree whose output is the
reference (it was main at 7371a82); the file records which.
"""

import argparse
import os
from pathlib import Path
import sys

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
DURATION, RATE, KEEP = 20.0, 500.0, 10


def cases():
    from sma_core.effects import EFFECTS
    from sma_core.identify.excitation import random_steps
    from sma_core.model import Model
    from sma_core.simulate import simulate
    from sma_core.simulate import uniform_time
    t = uniform_time(DURATION, RATE)
    u = random_steps(t, seed=5)
    base = Model()
    # the phase law's stress shift at 0: its reference stress was E_a eps0 at 7371a82, 0 since
    full = Model(effects=list(EFFECTS)).with_parameters(
        {'stress_dependent_transformation.shift': 0.0})
    if 'coulomb_friction.stiction' in full.names:
        # the reference's Coulomb law (7371a82) is the Stribeck law of today without stiction
        full = full.with_parameters({'coulomb_friction.stiction': 0.0})
    if 'convection_temperature_dependence.exponent' in full.names:
        # 7371a82's law, h + b |T - T_amb|^(1/4) at b = 10, in today's form (the rise at 50 degC)
        full = full.with_parameters({'convection_temperature_dependence.coefficient':
                                     10.0 * 50.0 ** 0.25})
    # the wires start at the cold plate: there the tablet's steady start (since 2026-12-25) is
    # 7371a82's start at the cold plate
    cold = (full['T_tablet'], full['T_tablet'])
    free = simulate(base, t, u)
    T_drive = (free['T_a'] + 0.3 * np.sin(t), free['T_b'] - 0.2 * np.sin(1.3 * t))
    return t, u, {
        'baseline': simulate(base, t, u).data,
        'baseline_2ms': simulate(base, t, u, dt_max=2e-3).data,
        'all_effects': simulate(full, t, u, T0=cold).data,
        'all_effects_2ms': simulate(full, t, u, T0=cold, dt_max=2e-3).data,
        'baseline_forced': simulate(base, t, u, temperatures=T_drive).data,
        'baseline_xi0': simulate(base, t, u, theta0=0.1, T0=(80.0, 40.0), xi0=(0.3, 0.8)).data,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--src', default=str(ROOT / 'src'))
    ap.add_argument('--label', default='', help='what the reference is (e.g. main at 7371a82)')
    ap.add_argument('--out', default=str(ROOT / 'src' / 'test' / 'data' / 'kernel_reference.npz'))
    args = ap.parse_args()
    sys.path.insert(0, str(Path(args.src).resolve()))
    t, u, out = cases()
    arrays = {k: v[::KEEP] for k, v in out.items()}
    np.savez_compressed(args.out, t=t[::KEEP], source=np.array(args.label or str(args.src)),
                        keep=np.array(KEEP), **arrays)
    print(f"wrote {args.out}: {', '.join(arrays)} ({os.path.getsize(args.out) / 1e3:.0f} kB)")


if __name__ == '__main__':
    main()
