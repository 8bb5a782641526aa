"""The experiment design's pieces that need no fit: the first record's own input."""

import math

import numpy as np

from sma_core.identify.design import _first_record_score
from sma_core.identify.excitation import random_steps
from sma_core.identify.problem import Data
from sma_core.identify.synthetic import simulated_record
from sma_core.model import Model
from sma_core.records.types import Record


def test_a_record_of_currents_only_is_scored_on_the_command_its_currents_were_driven_by():
    """A bag of the driver's samples logs the currents, not u: the first record's score (the
    separation it predicts, printed beside the designed one) was NaN for it. The command is
    recovered from the currents by the drive law, u = (i_a - i_b) / (2 i_gain)."""
    model = Model()
    t = np.arange(10 * 500) / 500.0
    u = random_steps(t, seed=3, u_max=model["u_max"])
    rec = simulated_record(model, duration=10.0, u=u, seed=3)
    without_u = Record(rec.t, {c: rec[c] for c in rec.channel_names if c != "u"},
                       sources=["currents only"], rig=rec.rig)
    seen = {}

    def score(key):
        def f(tp, up):
            seen[key] = up
            return float(np.mean(np.abs(up)))
        return f

    with_cmd = _first_record_score(Data(rec), model, score("u"))
    from_currents = _first_record_score(Data(without_u), model, score("currents"))
    assert math.isfinite(from_currents)
    assert seen["u"].shape == seen["currents"].shape
    # the logged currents carry the current sense's noise and steps: the recovered command
    # follows the commanded one to a few hundredths of u_max
    assert np.median(np.abs(seen["u"] - seen["currents"])) < 0.05 * model["u_max"]
    assert abs(from_currents - with_cmd) < 0.05 * with_cmd
