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
from ..sensors import Sensors
from ..simulate import simulate, uniform_time
from .excitation import random_steps


def simulated_record(model: Model, *, duration: float = 60.0, rate: float = 500.0, seed: int = 0,
                     u: np.ndarray | None = None, sensors: Sensors | None = None,
                     temperatures: bool = True, source: str | None = None) -> Record:
    """A record of the simulated bench: t, u, i_a, i_b, theta, T_a, T_b (and torque with a load).

    ``u`` defaults to :func:`sma_core.identify.excitation.random_steps` with
    ``seed``; the readings are those of :class:`sma_core.sensors.Sensors`
    (noise and ADC quantisation of the default bench) seeded with ``seed + 1``.
    ``temperatures=False`` leaves the wire temperatures out (a bench without
    thermocouples). The load cell is there when the rig has a load (``k_load > 0``).
    """
    t = uniform_time(duration, rate)
    if u is None:
        u = random_steps(t, seed=seed, u_max=model["u_max"])
    tr = simulate(model, t, u)
    load_cell = model["k_load"] > 0
    sensors = sensors if sensors is not None else Sensors(seed=seed + 1, load_cell=load_cell)
    read = sensors.read_arrays(tr.measured())
    ch = {"u": np.asarray(u, dtype=float), "i_a": read["i_a"], "i_b": read["i_b"],
          "theta": read["theta"]}
    if temperatures:
        ch["T_a"], ch["T_b"] = read["T_a"], read["T_b"]
    if load_cell:
        ch["torque"] = read["torque"]
    name = source or f"simulated(effects={list(model.effect_names)}, seed={seed})"
    return Record(t, ch, sources=[name], rig=model.rig_with_values(),
                  meta={"format": "simulated", "effects": list(model.effect_names), "seed": seed})


__all__ = ["simulated_record"]
