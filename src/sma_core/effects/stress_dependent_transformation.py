"""stress_dependent_transformation: Clausius-Clapeyron shift of A_s, A_f, M_s, M_f with stress."""

from .base import Effect, Parameter, Signature


class StressDependentTransformation(Effect):
    name = "stress_dependent_transformation"
    story = ("tension raises every transformation temperature (Clausius-Clapeyron), so a loaded "
             "wire transforms later on heating and earlier on cooling")
    parameters = (
        Parameter("shift", 0.125, 0.0, 0.5, "degC/MPa",
                  "transformation temperature shift per stress; the literature's 6.5-10 MPa/degC "
                  "is 0.10-0.15 degC/MPa", null=0.0),
    )
    # a fitted band without the shift sits at the record's usual tension, so the error gathers
    # at both ends of the tension range, not only at high load
    signature = Signature(
        link="phase", channels=("theta", "torque"),
        regimes=("high_load", "low_load", "inside_band"),
        text="the phase error follows the wire tension: away from its usual load (high or low) "
             "the wire transforms at another temperature than the model says")

    @staticmethod
    def phase_temperature(T, stress, stress_ref, s, p):
        # Clausius-Clapeyron: A_x(stress) = A_x + shift (stress - stress_ref), A_x the band at
        # stress_ref (0 Pa: the unloaded wire's band); the law sees T - shift (stress - stress_ref)
        return T - p[0] * (stress - stress_ref) * 1e-6
