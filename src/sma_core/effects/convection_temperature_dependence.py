"""convection_temperature_dependence: h grows with T - T_amb (natural convection)."""

import math

from .base import Effect, Parameter, Signature

#: Temperature rise over ambient at which ``coefficient`` is the rise of h, degC.
RISE_REF = 50.0


class ConvectionTemperatureDependence(Effect):
    name = "convection_temperature_dependence"
    story = ("natural convection strengthens as the wire gets hotter than the air "
             "(free convection: h grows as (T - T_amb)^n, n 1/4 laminar to 1/3 turbulent)")
    parameters = (
        Parameter("coefficient", 25.0, 0.0, 600.0, "W/(m^2*degC)",
                  "b, the rise of h at 50 degC over ambient; a Churchill-Chu estimate for a "
                  "0.2 mm wire gives 80-95 W/(m^2 degC) at 70 degC over ambient", null=0.0),
        Parameter("exponent", 0.25, 0.1, 1.0, "-",
                  "n: 1/4 for laminar, 1/3 for turbulent free convection", null=0.25),
    )
    signature = Signature(
        link="temperature", channels=("T_a", "T_b"), regimes=("high_temperature",),
        text="the model over-predicts the hottest temperatures: the error grows with T - T_amb")

    @staticmethod
    def convection(h, T, T_amb, s, p):
        # h(T) = h + b (|T - T_amb| / 50 degC)^n, W/(m^2 degC)
        b = p[0]
        n = p[1]
        return h + b * math.pow(abs(T - T_amb) / RISE_REF, n)
