"""The live twin's per-sample cost and the share of samples it predicts in time at 500 Hz.

    ./sma shell python test/bench/bench_twin.py [--seconds 60] [--rate 500] [--effects latent_heat ...]
                                                [--report out/bench/diagnosis/report.json]

One process, one run, three measurements on the same samples (a free run of the
model on a random staircase of commands, with sensor noise), so the numbers
compare on a shared, loaded machine:

1. the kernel's whole-record ``simulate`` (its cost per sample: the baseline);
2. the one-step API alone (``Stepper.advance`` + ``observe`` per sample);
3. ``Twin.step`` (the one-step API plus error and running fit %): median, p99
   and max per sample, and its ratio to 1 and 2;

then a real-time run: the samples are handed to the twin at their instants of
a ``--rate`` Hz clock (absolute deadlines on the monotonic clock, as a driver
publishes them); a sample is *predicted in time* when its prediction is done
before the next sample is due. Prints the share in time, the longest backlog
(samples waiting) and the machine's load average before and after.
"""

import argparse
import os
from pathlib import Path
import sys
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'src'))

from sma_core.model import Model  # noqa: E402
from sma_core.simulate import simulate  # noqa: E402
from sma_core.simulate import Stepper  # noqa: E402
from sma_core.twin import Twin  # noqa: E402


def stream(model, seconds, rate, seed=0):
    """t, currents and noisy measured outputs of a free run on a staircase of commands."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds * rate))
    t = np.arange(n) / rate
    steps = rng.uniform(-3.0, 3.0, size=int(seconds / 2.0) + 1)
    u = steps[(t // 2.0).astype(int)]
    tr = simulate(model, t, u)
    y = {c: tr[f'{c}_meas'] + s * rng.standard_normal(n)
         for c, s in (('theta', 2e-4), ('T_a', 0.1), ('T_b', 0.1))}
    y['torque'] = tr['torque_meas'] + 1e-4 * rng.standard_normal(n)
    return t, tr['i_a'].copy(), tr['i_b'].copy(), y


def per_sample(fn, n):
    """Wall time of each of n calls of fn(k), s."""
    out = np.empty(n)
    clock = time.perf_counter
    for k in range(n):
        a = clock()
        fn(k)
        out[k] = clock() - a
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--seconds', type=float, default=60.0)
    p.add_argument('--rate', type=float, default=500.0)
    p.add_argument('--effects', nargs='*', default=[])
    p.add_argument('--report', help='run the model of this report.json instead')
    p.add_argument('--window', type=int, default=5000)
    args = p.parse_args()
    load0 = os.getloadavg()
    if args.report:
        from sma_core.identify.report import load_model
        model = load_model(args.report)
    else:
        model = Model(effects=args.effects)
    t, ia, ib, y = stream(model, args.seconds, args.rate)
    n = t.size
    period = 1.0 / args.rate
    simulate(model, t[:10], currents=(ia[:10], ib[:10]))        # compile before timing
    print(f"model: effects {list(model.effect_names) or '(baseline)'}; {n} samples "
          f"({args.seconds:g} s at {args.rate:g} Hz); load average {load0[0]:.2f}")

    a = time.perf_counter()
    simulate(model, t, currents=(ia, ib), theta0=y['theta'][0], T0=(y['T_a'][0], y['T_b'][0]))
    whole = (time.perf_counter() - a) / n

    s = Stepper(model, theta0=y['theta'][0], T0=(y['T_a'][0], y['T_b'][0]))

    def one_step(k):
        s.advance(period, currents=(ia[k], ib[k]))
        s.observe()
    raw = per_sample(one_step, n)

    tw = Twin(model, window=args.window)
    th, tq, ta, tb = y['theta'], y['torque'], y['T_a'], y['T_b']

    def twin_step(k):
        tw.step(t[k], ia[k], ib[k], th[k], tq[k], ta[k], tb[k])
    cost = per_sample(twin_step, n)

    def us(x):
        return x * 1e6
    print(f'simulate (whole record):   {us(whole):8.2f} us/sample   (baseline)')
    print(f'Stepper advance + observe: {us(np.median(raw)):8.2f} us/sample median, '
          f'p99 {us(np.percentile(raw, 99)):.1f}, max {us(raw.max()):.0f}')
    print(f'Twin.step:                 {us(np.median(cost)):8.2f} us/sample median, '
          f'p99 {us(np.percentile(cost, 99)):.1f}, max {us(cost.max()):.0f}; '
          f'{np.median(cost) / whole:.1f}x simulate, {np.median(cost) / np.median(raw):.2f}x '
          f'Stepper; budget at {args.rate:g} Hz {us(period):.0f} us '
          f'({np.median(cost) / period:.1%} of a period)')

    # real time: sample k is due at start + k period; in time if done before k + 1 is due
    tw = Twin(model, window=args.window)
    start = time.monotonic() + 0.05
    in_time = 0
    backlog = 0
    done = np.empty(n)
    for k in range(n):
        due = start + k * period
        now = time.monotonic()
        if now < due:
            time.sleep(due - now)
        tw.step(t[k], ia[k], ib[k], th[k], tq[k], ta[k], tb[k])
        done[k] = time.monotonic()
        if done[k] < due + period:
            in_time += 1
        backlog = max(backlog, int((done[k] - due) / period))
    load1 = os.getloadavg()
    late = (done - (start + np.arange(n) * period)) * 1e3
    print(f'real time at {args.rate:g} Hz: {in_time} of {n} samples predicted in time '
          f'({in_time / n:.2%}); prediction after arrival p50 {np.median(late):.3f} ms, '
          f'p99 {np.percentile(late, 99):.3f} ms, max {late.max():.2f} ms; longest backlog '
          f'{backlog} sample(s); all {n} predicted, the last {late[-1]:.2f} ms after it came')
    print(f'load average before {load0[0]:.2f}, after {load1[0]:.2f} (1 min) on '
          f'{os.cpu_count()} cores')


if __name__ == '__main__':
    main()
