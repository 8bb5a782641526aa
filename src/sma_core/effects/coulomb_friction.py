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
        # tau - T_c tanh(omega / omega_s), N m
        return tau - p[0] * math.tanh(omega / OMEGA_S)
