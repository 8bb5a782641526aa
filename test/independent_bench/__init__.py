"""An independent bench: a lab's own simulation of the SMA actuator, for testing the suite.

Written from ``shared/spec/model.md`` and the physics, sharing no code with
``sma_core`` (it imports nothing of it: ``grep -rn sma_core test/independent_bench``
finds only this sentence). Its own plant equations and effects
(:mod:`.plant`), its own integrator (scipy's adaptive ``solve_ivp`` per input
segment with the phase law's reversals located as events, :mod:`.integrate`),
its own instruments (:mod:`.instruments`), its own drive programs
(:mod:`.drive`). It writes what a lab brings to the suite, the spec's CSV
record and a rig YAML, and nothing else; the truth stays in Python for the
test to compare against.

The API::

    rec = make_record(out_dir, effects=["latent_heat"], size=1.0, rig_error=0.0, seed=3,
                      duration=60.0, closed_loop=False, currents="commanded")
    rec.csv, rec.rig            # the files the suite is given
    rec.noise_floor             # {"theta": 99.8, "T_a": ..., "T_b": ...}: held-out fit % of
                                # the TRUE model (its noiseless readings) against the record
    rec.truth                   # true constants, effect parameters, the rig file's values

``effects``: names of :data:`plant.EFFECTS` (each at ``size`` times its
realistic strength, :func:`plant.effect_parameters`) or a mapping name ->
parameters in the bench's own units. ``rig_error``: a float ``s`` draws the true
R, h, wire_length and prestrain off the rig file by ``s`` times a lab's
tolerances (:data:`RIG_TOLERANCES`: 3 %, 20 %, 1 %, 10 %), half to all of it
and of random sign; a mapping key -> relative error sets them. ``currents``:
``"commanded"`` (the nominal drive law, as many drivers log), ``"sensed"``
(the true currents through the current sense) or ``None`` (only ``u``).
``tolerances=True`` writes the rig file's optional ``tolerances:`` section
(the lab's tolerances of every constant it gives).

The held-out segment is the spec's: the last 30 % of the record's duration
(``fit_fraction = 0.7``), the noise floor is computed there with the
spec's ``fit% = 100 (1 - ||y - y_true|| / ||y - mean(y)||)``.
"""

from __future__ import annotations

from collections.abc import Callable
from collections.abc import Mapping
from collections.abc import Sequence
import dataclasses
import math
from pathlib import Path
import time

import numpy as np

from .drive import AngleLoop
from .drive import holds_and_ramps
from .drive import OpenLoop
from .instruments import commanded_currents
from .instruments import CONVERTERS
from .integrate import run
from .integrate import settle
from .integrate import Trajectory
from .plant import effect_parameters
from .plant import EFFECTS
from .plant import Plant

#: The rig file this lab writes: the spec's keys with the published values of model.md.
NOMINAL: dict[str, float] = {
    'r': 4.5e-3, 'beam_length': 0.045, 'mass': 0.045, 'g': 9.81, 'wire_length': 0.150,
    'wire_diameter': 2.0e-4, 'prestrain': 0.02, 'E_a': 75e9, 'rho': 6450.0, 'c_p': 837.0,
    'R': 30.0, 'h': 7.0, 'T_amb': 24.0, 'T_tablet': 15.0, 'i_bias': 0.4, 'i_gain': 0.1,
    'u_max': 4.0, 'k_load': 0.0,
}
#: The lab's tolerances on the constants it measured (relative), and how it knows them.
RIG_TOLERANCES: dict[str, float] = {
    'R': 0.03,            # ohmmeter on a 150 mm length; Flexinol 29-32 ohm/m
    'h': 0.20,            # natural convection, a correlation's spread
    'wire_length': 0.01,  # ruler on a crimped 150 mm wire: 1.5 mm
    'prestrain': 0.10,    # set by a turnbuckle: 2 % +- 0.2 %
}
#: Tolerances the lab writes into the rig file with ``tolerances=True`` (unit of the key).
WRITTEN_TOLERANCES: dict[str, float] = {
    'R': 0.9, 'h': 1.4, 'wire_length': 1.5e-3, 'prestrain': 2e-3,
    'r': 2e-5, 'beam_length': 5e-4, 'mass': 5e-4, 'wire_diameter': 5e-6, 'E_a': 10e9,
    'T_amb': 1.0, 'T_tablet': 1.0,
}
#: Spec's held-out segment: each record's last 30 % of duration.
FIT_FRACTION = 0.7
#: Seconds the bench sits at u = 0 before the record starts (the wires settle at the bias).
PRE_ROLL = 5.0


def material(seed: int) -> dict[str, float]:
    """The true transformation band (zero stress), tablet conduction and shaft of this bench:
    a wire lot and an assembly of its own, drawn from the seed."""
    rng = np.random.default_rng(10_000 + seed)
    A_s = rng.uniform(66.0, 74.0)
    M_f = rng.uniform(31.0, 39.0)
    return {'A_s': A_s, 'A_f': A_s + rng.uniform(52.0, 64.0), 'M_f': M_f,
            'M_s': M_f + rng.uniform(58.0, 68.0), 'C': rng.uniform(0.22, 0.28),
            'c': rng.uniform(0.012, 0.018), 'J': 1.49e-8 * rng.uniform(0.8, 1.2)}


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """The spec's fit %: 100 (1 - ||y - yhat|| / ||y - mean(y)||)."""
    y = np.asarray(y, dtype=float)
    den = float(np.linalg.norm(y - y.mean()))
    return 100.0 * (1.0 - float(np.linalg.norm(y - np.asarray(yhat))) / den) if den > 0 else math.nan


@dataclasses.dataclass
class BenchRecord:
    """What :func:`make_record` made: the two files and the truth behind them."""

    csv: Path
    rig: Path
    truth: dict
    noise_floor: dict[str, float]
    held_out_start: float
    channels: dict[str, np.ndarray]
    exact: dict[str, np.ndarray]
    trajectory: Trajectory
    seconds: float


def _effects(effects, size: float) -> dict[str, dict[str, float]]:
    if isinstance(effects, Mapping):
        return {n: effect_parameters(n, size, **dict(p or {})) for n, p in effects.items()}
    return {n: effect_parameters(n, size) for n in effects}


def _rig_truth(rig_error, seed: int) -> dict[str, float]:
    if isinstance(rig_error, Mapping):
        bad = set(rig_error) - set(NOMINAL)
        if bad:
            raise ValueError(f'rig_error names unknown constant(s) {sorted(bad)}')
        return {k: NOMINAL[k] * (1.0 + float(rig_error.get(k, 0.0))) for k in NOMINAL}
    s = float(rig_error or 0.0)
    rng = np.random.default_rng(20_000 + seed)
    out = dict(NOMINAL)
    for key, tol in RIG_TOLERANCES.items():
        out[key] = NOMINAL[key] * (1.0 + s * tol * rng.choice((-1.0, 1.0)) * rng.uniform(0.5, 1.0))
    return out


def write_rig(path: Path, tolerances: bool | Mapping[str, float] = False) -> None:
    """The rig YAML as the lab writes it (nominal values; optionally their tolerances)."""
    lines = ["# rig of the independent bench (a lab's own file; SI units, degC)"]
    lines += [f'{k}: {v!r}' for k, v in NOMINAL.items()]
    tol = WRITTEN_TOLERANCES if tolerances is True else (tolerances or {})
    if tol:
        lines.append('tolerances:')
        lines += [f'  {k}: {v!r}' for k, v in tol.items()]
    path.write_text('\n'.join(lines) + '\n')


def write_csv(path: Path, t: np.ndarray, channels: dict[str, np.ndarray]) -> None:
    """The spec's measurement CSV: one header line, comma separated, SI units."""
    names = list(channels)
    cols = np.column_stack([t] + [channels[n] for n in names])
    np.savetxt(path, cols, delimiter=',', header=','.join(['t'] + names), comments='', fmt='%.10g')


def make_record(out_dir, *, effects: Sequence[str] | Mapping[str, Mapping] = (), size: float = 1.0,
                rig_error=0.0, seed: int = 0, duration: float = 60.0, rate: float = 500.0,
                closed_loop: bool = False, currents: str | None = 'commanded',
                temperatures: bool = True, tolerances: bool | Mapping[str, float] = False,
                name: str | None = None,
                command: Callable[[np.ndarray], np.ndarray] | None = None) -> BenchRecord:
    """Run the independent bench and write ``<name>.csv`` and ``<name>.yaml`` in ``out_dir``.

    ``command``: the open-loop drive as a function of the sample times, ``u = command(t)``
    (t in s from 0; default the bench's own holds and ramps)."""
    t_wall = time.perf_counter()
    if currents not in ('commanded', 'sensed', None):
        raise ValueError(f"currents must be 'commanded', 'sensed' or None, got {currents!r}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    eff = _effects(effects, size)
    constants = dict(_rig_truth(rig_error, seed), **material(seed))
    plant = Plant(constants, eff)
    n = int(round(duration * rate)) + 1
    t = np.arange(n) / rate
    rng = np.random.default_rng(seed)
    noise = {c: rng.standard_normal(n) for c in ('theta', 'T_a', 'T_b', 'i_a', 'i_b', 'torque')}
    conv = CONVERTERS

    def read_theta(k, y):
        x = plant.theta_reading(y[0]) + conv['theta'].noise * noise['theta'][k]
        x = min(max(x, conv['theta'].lo), conv['theta'].hi)
        return conv['theta'].lo + conv['theta'].step * round((x - conv['theta'].lo) / conv['theta'].step)

    y0, branches = settle(plant, PRE_ROLL, constants['T_amb'])
    if closed_loop:
        ctl = AngleLoop(t, seed + 1, read_theta, u_max=NOMINAL['u_max'])
    else:
        ctl = OpenLoop(holds_and_ramps(t, seed + 1, NOMINAL['u_max']) if command is None
                       else np.clip(np.asarray(command(t), dtype=float), -NOMINAL['u_max'],
                                    NOMINAL['u_max']))
    traj = run(plant, t, ctl, y0, branches)
    u = traj.u

    exact = {'theta': np.array([plant.theta_reading(x) for x in traj.y[:, 0]])}
    if plant.k['k_load'] > 0:
        exact['torque'] = plant.k['k_load'] * traj.y[:, 0]
    if temperatures:
        exact['T_a'] = np.array([plant.wire_temperature_reading(y, 0) for y in traj.y])
        exact['T_b'] = np.array([plant.wire_temperature_reading(y, 1) for y in traj.y])

    def noisy(c, x):
        cv = conv[c]
        x = np.clip(x + cv.noise * noise[c], cv.lo, cv.hi)
        return cv.lo + cv.step * np.round((x - cv.lo) / cv.step)

    channels: dict[str, np.ndarray] = {'u': u}
    if currents == 'commanded':
        channels['i_a'], channels['i_b'] = commanded_currents(u, NOMINAL)
    elif currents == 'sensed':
        channels['i_a'] = noisy('i_a', traj.currents[:, 0])
        channels['i_b'] = noisy('i_b', traj.currents[:, 1])
    for c, x in exact.items():
        channels[c] = noisy(c, x)

    cut = int(np.searchsorted(t, t[0] + FIT_FRACTION * (t[-1] - t[0])))
    floor = {c: fit_percent(channels[c][cut:], exact[c][cut:]) for c in exact}

    stem = name or ('bench-' + ('+'.join(eff) or 'clean') + f'-seed{seed}')
    csv_path, rig_path = out_dir / f'{stem}.csv', out_dir / f'{stem}.yaml'
    write_csv(csv_path, t, channels)
    write_rig(rig_path, tolerances)
    truth = {'constants': constants, 'effects': eff, 'nominal': dict(NOMINAL),
             'rig_error': {k: constants[k] / NOMINAL[k] - 1.0 for k in RIG_TOLERANCES},
             'seed': seed, 'duration': duration, 'rate': rate, 'closed_loop': closed_loop,
             'currents': currents, 'reversals': traj.reversals}
    return BenchRecord(csv=csv_path, rig=rig_path, truth=truth, noise_floor=floor,
                       held_out_start=float(t[cut]), channels=channels, exact=exact,
                       trajectory=traj, seconds=time.perf_counter() - t_wall)


#: The cases the studies of the diagnosis run on this bench (test_identify_truth's study,
#: test/bench/bench_confusion.py): clean and each catalogue effect it hides. wire_slack is
#: left out: it acts only while a wire would push, and on the bench's drive programs the wire
#: tension stays above 0.0096 N (seeds 1-3, 40 s, rig off), so its records are clean ones.
CASES = ('clean', 'latent_heat', 'stress_dependent_transformation', 'martensite_stiffness',
         'phase_dependent_resistance', 'tablet_dynamics', 'convection_temperature_dependence',
         'coulomb_friction', 'temperature_sensor_lag', 'sensor_offset', 'thermal_expansion',
         'tension_saturation')


def case_seed(case: str, k: int) -> int:
    """The record seed of ``case``'s ``k``-th seed: 1000 x (its place in :data:`CASES` + 1) + k
    (50 000 + k for a case not there), so no two cases share a record."""
    return (1000 * (CASES.index(case) + 1) if case in CASES else 50_000) + k


__all__ = ['BenchRecord', 'CASES', 'EFFECTS', 'FIT_FRACTION', 'NOMINAL', 'RIG_TOLERANCES',
           'case_seed', 'fit_percent', 'make_record', 'material', 'write_csv', 'write_rig']
