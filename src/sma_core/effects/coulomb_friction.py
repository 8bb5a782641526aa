"""coulomb_friction: dry friction on the shaft, smoothed sign(omega)."""

import math

from .base import Effect, Parameter, Signature

#: velocity scale of the smoothed sign, rad/s (tanh(omega / OMEGA_S))
OMEGA_S = 0.02


class CoulombFriction(Effect):
    name = "coulomb_friction"
    story = "the shaft's bearings add dry friction: a torque of fixed size against the motion"
    parameters = (
        Parameter("torque", 2e-3, 0.0, 0.05, "N*m",
                  "Coulomb friction torque; a few mN m for small ball bearings", null=0.0),
    )
    signature = Signature(
        link="mechanics", channels=("theta",), regimes=("slow_motion", "reversal"),
        text="the angle error gathers where the shaft moves slowly and at velocity reversals: "
             "the shaft sticks before it turns back")

    @staticmethod
    def shaft_torque(tau, theta, omega, p):
        # tau - T_c tanh(omega / omega_s), N m; tanh(x) = sign(x) (1 - e) / (1 + e),
        # e = exp(-2 |x|): the same to 1e-16 absolute, and exp is faster than libm's tanh
        T_c = p[0]
        e = math.exp(-2.0 * abs(omega) / OMEGA_S)
        smooth_sign = (1.0 - e) / (1.0 + e)
        return tau - T_c * (smooth_sign if omega >= 0.0 else -smooth_sign)
