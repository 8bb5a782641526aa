"""wire_slack: a wire cannot push, tension >= 0."""

from .base import Effect, Signature


class WireSlack(Effect):
    name = "wire_slack"
    story = "a wire can pull but not push: past its slack point its tension is zero, not negative"
    parameters = ()
    signature = Signature(
        link="tension", channels=("theta", "torque"), regimes=("large_angle",),
        text="at large angles the model's slack wire pushes back: the angle error appears only "
             "where r |theta| exceeds the pre-stretch")

    @staticmethod
    def tension(F, xi, area, s, p):
        return F if F > 0.0 else 0.0
