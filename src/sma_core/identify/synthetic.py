"""Records of the simulated bench, with sensor noise: the hidden-effect experiments.

``simulated_record(Model(effects=[...]), ...)`` plays the bench: the model's
free-run response to an excitation, read by noisy sensors, as a
:class:`sma_core.record.Record` in the spec's channels. The fitter is given
the record only, never the model that made it.
"""

from __future__ import annotations

import numpy as np

from ..model import Model
from ..record import Record
from ..simulate import simulate, uniform_time
from .excitation import random_steps

#: Sensor noise standard deviations: potentiometer (rad), load cell (N m), thermocouples (degC).
NOISE = {"theta": 1e-3, "torque": 2e-5, "T_a": 0.3, "T_b": 0.3}


def simulated_record(model: Model, *, duration: float = 60.0, rate: float = 500.0, seed: int = 0,
                     u: np.ndarray | None = None, noise: dict | None = None,
                     temperatures: bool = True, source: str | None = None) -> Record:
    """A record of the simulated bench: t, u, i_a, i_b, theta, T_a, T_b (and torque with a load).

    ``u`` defaults to :func:`sma_core.identify.excitation.random_steps` with
    ``seed``; noise (Gaussian, standard deviations per channel, default
    :data:`NOISE`) is drawn from a generator seeded with ``seed + 1``.
    ``temperatures=False`` leaves the wire temperatures out (a bench without
    thermocouples).
    """
    t = uniform_time(duration, rate)
    if u is None:
        u = random_steps(t, seed=seed, u_max=model["u_max"])
    tr = simulate(model, t, u)
    sd = dict(NOISE, **(noise or {}))
    rng = np.random.default_rng(seed + 1)
    meas = tr.measured()
    ch = {"u": np.asarray(u, dtype=float), "i_a": meas["i_a"], "i_b": meas["i_b"]}
    outs = ["theta"] + (["T_a", "T_b"] if temperatures else [])
    if model["k_load"] > 0:
        outs.append("torque")
    for c in outs:
        ch[c] = meas[c] + sd[c] * rng.standard_normal(t.size)
    name = source or f"simulated(effects={list(model.effect_names)}, seed={seed})"
    return Record(t, ch, sources=[name], rig=model.rig_with_values(),
                  meta={"format": "simulated", "effects": list(model.effect_names), "seed": seed})


__all__ = ["NOISE", "simulated_record"]
