"""convection_temperature_dependence: h grows with T - T_amb (laminar natural convection)."""

import math

from .base import Effect, Parameter, Signature


class ConvectionTemperatureDependence(Effect):
    name = "convection_temperature_dependence"
    story = ("natural convection strengthens as the wire gets hotter than the air "
             "(laminar free convection: h grows as (T - T_amb)^(1/4))")
    parameters = (
        Parameter("coefficient", 10.0, 0.0, 200.0, "W/(m^2*degC^1.25)",
                  "h = h + b |T - T_amb|^(1/4); a Churchill-Chu estimate for a 0.2 mm wire gives "
                  "80-95 W/(m^2 degC) at 70 degC over ambient", null=0.0),
    )
    signature = Signature(
        link="temperature", channels=("T_a", "T_b"), regimes=("high_temperature",),
        text="the model over-predicts the hottest temperatures: the error grows with T - T_amb")

    @staticmethod
    def convection(h, T, T_amb, s, p):
        # h(T) = h + b |T - T_amb|^(1/4), W/(m^2 degC)
        return h + p[0] * math.sqrt(math.sqrt(abs(T - T_amb)))
