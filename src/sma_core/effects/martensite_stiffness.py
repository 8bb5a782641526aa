"""martensite_stiffness: martensite carries load too, K0 ((1 - xi) + xi E_m/E_a) in eqs. 2-3."""

from .base import Effect, Parameter, Signature


class MartensiteStiffness(Effect):
    name = "martensite_stiffness"
    story = "martensite is not limp: a cold wire still pulls with modulus E_m"
    parameters = (
        Parameter("modulus_ratio", 28.0 / 75.0, 0.0, 1.0, "-",
                  "E_m / E_a; 28 GPa / 75 GPa, datasheet-level values in the literature", null=0.0),
    )
    signature = Signature(
        link="tension", channels=("theta", "torque"), regimes=("low_temperature",),
        text="the model under-predicts the pull of a cold wire: angle error while one wire is "
             "below the transformation band")

    @staticmethod
    def stiffness(K, xi, K0, s, p):
        # K = K0 ((1 - xi) + xi E_m/E_a)
        return K + K0 * xi * p[0]
