"""thermal_expansion: the wire lengthens with temperature."""

from .base import Effect, Parameter, Signature


class ThermalExpansion(Effect):
    name = "thermal_expansion"
    story = "the wire lengthens as it warms, which lowers its pre-stretch and so its tension"
    parameters = (
        Parameter("alpha_austenite", 11e-6, 0.0, 1e-4, "1/degC", "NiTi austenite, 11e-6/degC", null=0.0),
        Parameter("alpha_martensite", 6.6e-6, 0.0, 1e-4, "1/degC", "NiTi martensite, 6.6e-6/degC",
                  null=0.0),
    )
    signature = Signature(
        link="tension", channels=("theta", "torque"), regimes=("high_temperature",),
        text="hot wires pull a little less than the model: the angle error grows with the wire "
             "temperature")

    @staticmethod
    def elongation(e, T, xi, l0, T_ref, s, p):
        # e - alpha(xi) l0 (T - T_ref), alpha = alpha_A (1 - xi) + alpha_M xi
        return e - (p[0] * (1.0 - xi) + p[1] * xi) * l0 * (T - T_ref)
