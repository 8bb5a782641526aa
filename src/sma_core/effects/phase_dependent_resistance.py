"""phase_dependent_resistance: R depends on the phase, so Joule heat changes as the wire transforms."""

from .base import Effect, Parameter, Signature


class PhaseDependentResistance(Effect):
    name = "phase_dependent_resistance"
    story = ("martensite and austenite have different resistivity, so the Joule heat i^2 R "
             "changes as the wire transforms")
    parameters = (
        Parameter("martensite_change", -0.073, -0.5, 0.5, "-",
                  "R = R (1 + change xi), R of the rig taken as austenite's; Flexinol datasheet "
                  "76 vs 82 micro-ohm cm gives -0.073", null=0.0),
    )
    signature = Signature(
        link="heat", channels=("T_a", "T_b"), regimes=("heating", "low_temperature"),
        text="the temperature error follows the phase and grows with current: Joule heat of a "
             "martensitic wire differs from the model's")

    @staticmethod
    def resistance(R, xi, T, s, p):
        # R(xi) = R_A (1 + change * xi), ohm/m
        return R * (1.0 + p[0] * xi)
