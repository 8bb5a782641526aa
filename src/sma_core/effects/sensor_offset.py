"""sensor_offset: potentiometer and load-cell offset and gain error."""

from .base import Effect, Parameter, Signature


class SensorOffset(Effect):
    name = "sensor_offset"
    story = "the potentiometer and the load cell read with an offset and a gain error"
    parameters = (
        Parameter("theta_offset", 0.0, -0.2, 0.2, "rad", "potentiometer zero offset", null=0.0),
        Parameter("theta_gain", 0.0, -0.2, 0.2, "-", "potentiometer relative gain error", null=0.0),
        Parameter("torque_offset", 0.0, -0.01, 0.01, "N*m", "load-cell zero offset", null=0.0),
        Parameter("torque_gain", 0.0, -0.2, 0.2, "-", "load-cell relative gain error", null=0.0),
    )
    signature = Signature(
        link="sensor", channels=("theta", "torque"), regimes=("steady", "large_angle"),
        text="a constant or proportional angle error, present even at rest (the residual mean "
             "is not zero) and growing with the angle (a gain error)")

    @staticmethod
    def theta_reading(theta, p):
        return theta * (1.0 + p[1]) + p[0]

    @staticmethod
    def torque_reading(torque, p):
        return torque * (1.0 + p[3]) + p[2]
