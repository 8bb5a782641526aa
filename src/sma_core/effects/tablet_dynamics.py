"""tablet_dynamics: the Peltier tablet has its own temperature, which warms under load."""

from .base import Effect, Parameter, Signature


class TabletDynamics(Effect):
    name = "tablet_dynamics"
    story = ("the Peltier tablet is not an ideal sink: it warms as the wire heats it and "
             "cools back through its own conductance to the Peltier's cold plate")
    has_state = True
    parameters = (
        Parameter("capacity", 0.5, 1e-3, 20.0, "J/(m*degC)",
                  "tablet heat capacity per wire length (order of an aluminium-oxide tablet)"),
        Parameter("conductance", 2.0, 0.05, 200.0, "W/(m*degC)",
                  "tablet to cold plate conductance per wire length; large = ideal sink"),
    )
    signature = Signature(
        link="temperature", channels=("T_a", "T_b"), regimes=("high_temperature", "cooling"),
        text="cooling gets slower the longer a wire has run hot: a slow drift of the temperature "
             "error with the recent heat load")

    @staticmethod
    def state_rate(s, T, T_tablet, C, p):
        # C_tab dT_tab/dt = C (T - T_tab) - G (T_tab - T_tablet), W/m
        return (C * (T - s) - p[1] * (s - T_tablet)) / p[0]

    @staticmethod
    def state_initial(T, T_tablet, C, p):
        # a record starts at rest, the tablet in steady state: C (T - T_tab) = G (T_tab - T_tablet),
        # degC
        return (C * T + p[1] * T_tablet) / (C + p[1])

    @staticmethod
    def tablet_temperature(T_tab, s, p):
        return s
