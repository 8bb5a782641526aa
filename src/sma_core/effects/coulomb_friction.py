"""coulomb_friction: dry friction on the shaft's bearings, with its static peak (Stribeck).

The friction torque against the motion (Armstrong-Helouvry's Stribeck curve, smoothed):

    T_f(omega) = (T_c + T_s exp(-(omega / v_s)^2)) tanh(omega / v_c)        N m

``T_c`` the Coulomb (kinetic) torque, ``T_s`` the breakaway torque above it at rest,
``v_s`` the Stribeck velocity over which it falls to ``T_c``, ``v_c`` the creep
velocity of the smoothed sign: a shaft under a torque below the breakaway one creeps
at about ``v_c`` (T / (T_c + T_s)) instead of sticking. All four are fitted.
"""

import math

from .base import Effect, Parameter, Signature


class CoulombFriction(Effect):
    name = "coulomb_friction"
    story = ("the shaft's bearings add dry friction: a torque of fixed size against the motion, "
             "larger at breakaway than in sliding")
    parameters = (
        Parameter("torque", 2e-3, 0.0, 0.05, "N*m",
                  "Coulomb (sliding) friction torque T_c; a few mN m for small ball bearings",
                  null=0.0),
        Parameter("stiction", 1e-3, 0.0, 0.05, "N*m",
                  "breakaway torque above T_c at rest, T_s (Stribeck peak)", null=0.0),
        Parameter("stribeck_velocity", 0.1, 2e-3, 1.0, "rad/s",
                  "v_s, the speed over which the breakaway torque falls to T_c"),
        Parameter("creep_velocity", 0.02, 2e-3, 0.2, "rad/s",
                  "v_c, the smoothed sign's velocity scale tanh(omega / v_c): the creep of a "
                  "shaft held below breakaway"),
    )
    signature = Signature(
        link="mechanics", channels=("theta",), regimes=("slow_motion", "reversal"),
        text="the angle error gathers where the shaft moves slowly and at velocity reversals: "
             "the shaft sticks before it turns back")

    @staticmethod
    def shaft_torque(tau, theta, omega, p):
        # tau - (T_c + T_s exp(-(omega / v_s)^2)) tanh(omega / v_c), N m (module docstring);
        # tanh(x) = sign(x) (1 - e) / (1 + e), e = exp(-2 |x|): the same to 1e-16 absolute,
        # and exp is faster than libm's tanh
        T_c = p[0]
        T_s = p[1]
        x = omega / p[2]
        e = math.exp(-2.0 * abs(omega) / p[3])
        level = T_c + T_s * math.exp(-x * x)
        smooth_sign = (1.0 - e) / (1.0 + e)
        return tau - level * (smooth_sign if omega >= 0.0 else -smooth_sign)
