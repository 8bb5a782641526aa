"""tension_saturation: tension cannot grow linearly past the stress that induces martensite."""

import math

from .base import Effect, Parameter, Signature


class TensionSaturation(Effect):
    name = "tension_saturation"
    story = ("past the stress that induces (or detwins) martensite the wire yields along a "
             "plateau: its tension saturates instead of growing linearly with strain")
    parameters = (
        Parameter("plateau_stress", 400e6, 20e6, 20e9, "Pa",
                  "stress of the plateau; Flexinol's recommended working stress is about 170 MPa, "
                  "its plateau a few hundred MPa; the upper bound is effectively no saturation"),
    )
    signature = Signature(
        link="tension", channels=("theta", "torque"), regimes=("high_load",),
        text="the model over-predicts the response at high tension: the measured angle and "
             "torque flatten where the model keeps rising")

    @staticmethod
    def tension(F, xi, area, s, p):
        # F_sat tanh(F / F_sat), F_sat = plateau stress * area (N); no effect on F <= 0.
        # tanh(x) = (1 - e) / (1 + e), e = exp(-2x), x > 0: the same to 1e-16 absolute, and
        # exp is faster than libm's tanh
        F_sat = p[0] * area     # read before the branch (sma_core.effects.base: hooks)
        if F <= 0.0:
            return F
        e = math.exp(-2.0 * F / F_sat)
        return F_sat * (1.0 - e) / (1.0 + e)
