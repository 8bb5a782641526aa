"""temperature_sensor_lag: the wire temperature reading lags the wire (first order)."""

from .base import Effect, Parameter, Signature


class TemperatureSensorLag(Effect):
    name = "temperature_sensor_lag"
    story = "a thermocouple glued to the wire has its own thermal mass: the reading lags the wire"
    has_state = True
    parameters = (
        Parameter("time_constant", 0.3, 2e-3, 5.0, "s",
                  "first-order lag of the temperature sensor; fine thermocouples 0.05-1 s"),
    )
    signature = Signature(
        link="sensor", channels=("T_a", "T_b"), regimes=("heating", "cooling"),
        text="the measured temperature lags the model by a fixed time: the residual is "
             "proportional to dT/dt")

    @staticmethod
    def state_rate(s, T, T_tablet, C, p):
        # tau dT_m/dt = T - T_m
        return (T - s) / p[0]

    @staticmethod
    def state_initial(T, T_tablet, C, p):
        return T

    @staticmethod
    def temperature_reading(T, s, p):
        return s
