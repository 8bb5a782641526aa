"""Simulation speed: a 150 s, 500 Hz record as a ratio to real time, and one Stepper step.

    ./sma shell python test/bench/bench_simulate.py [--repeat 5]

Prints, for the baseline and for the model with every candidate effect:
the whole-record simulation (``sma_core.simulate.simulate``) of 150 s at
500 Hz as seconds simulated per wall second (best of ``--repeat``), the time of
one 2 ms ``Stepper`` step (advance + observe) in microseconds, and the
in-process closed-loop bench (``sma_core.bench.run_open_loop``: sensors and
safety included) as a ratio to real time. Compilation is timed separately (the
first call per effect set; numba's disk cache makes later processes fast).
Asserts nothing; a loaded machine gives lower ratios.

``--save OUT.npz`` keeps the 150 s record of the baseline, of each effect alone and of all
of them; ``--diff A.npz B.npz`` prints the largest difference per model between two such
files (two versions of the kernel: run each version's copy of this script with ``--save``).
"""

import argparse
from pathlib import Path
import sys
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'src'))

from sma_core.bench import run_open_loop  # noqa: E402
from sma_core.bench import sine_command  # noqa: E402
from sma_core.effects import EFFECTS  # noqa: E402
from sma_core.model import Model  # noqa: E402
from sma_core.simulate import simulate  # noqa: E402
from sma_core.simulate import Stepper  # noqa: E402
from sma_core.simulate import uniform_time  # noqa: E402

DURATION = 150.0
RATE = 500.0


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def measure(model, repeat, steps=20000):
    t = uniform_time(DURATION, RATE)
    u = 3.0 * np.sin(2 * np.pi * 0.1 * t)
    t0 = time.perf_counter()
    simulate(model, t[:10], u[:10])
    Stepper(model).advance(0.002, u=0.0)
    compile_s = time.perf_counter() - t0
    record_s = best(lambda: simulate(model, t, u), repeat)
    s = Stepper(model)
    for _ in range(100):
        s.advance(0.002, u=1.0)
        s.observe()
    t0 = time.perf_counter()
    for k in range(steps):
        s.advance(0.002, u=1.0)
        s.observe()
    step_us = (time.perf_counter() - t0) / steps * 1e6
    loop_s = best(lambda: run_open_loop(model, sine_command(3.0, 0.1), 60.0, RATE, seed=0), 1)
    return {'compile_s': compile_s, 'record_ratio': DURATION / record_s, 'record_s': record_s,
            'step_us': step_us, 'bench_ratio': 60.0 / loop_s}


def save(path):
    t = uniform_time(DURATION, RATE)
    u = 3.0 * np.sin(2 * np.pi * 0.1 * t)
    sets = {'baseline': [], **{e: [e] for e in EFFECTS}, 'all': list(EFFECTS)}
    np.savez(path, **{name: simulate(Model(effects=eff), t, u).data for name, eff in sets.items()})


def diff(a, b):
    za, zb = np.load(a), np.load(b)
    for name in za.files:
        d = np.abs(za[name] - zb[name])
        print(f'{name:<36} largest difference {np.max(d):.3g}'
              + ('  (bitwise the same)' if np.array_equal(za[name], zb[name]) else ''))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--repeat', type=int, default=5)
    p.add_argument('--save', type=Path, help='also keep the simulated records in this .npz')
    p.add_argument('--diff', nargs=2, type=Path, metavar=('A.npz', 'B.npz'),
                   help='compare two --save files and exit')
    args = p.parse_args()
    if args.diff:
        diff(*args.diff)
        return
    if args.save:
        save(args.save)
    rows = {'baseline': measure(Model(), args.repeat),
            f'all {len(EFFECTS)} effects': measure(Model(effects=list(EFFECTS)), args.repeat)}
    print(f"{'model':<16} {'compile s':>9} {'150 s record':>13} {'x real time':>12} "
          f"{'step us':>8} {'bench x real time':>18}")
    for name, r in rows.items():
        print(f"{name:<16} {r['compile_s']:9.2f} {r['record_s']:12.3f}s {r['record_ratio']:12.0f} "
              f"{r['step_us']:8.1f} {r['bench_ratio']:18.1f}")
    base, full = rows.values()
    print(f"all effects / baseline: record time x{full['record_s'] / base['record_s']:.2f}, "
          f"step time x{full['step_us'] / base['step_us']:.2f}")


if __name__ == '__main__':
    main()
