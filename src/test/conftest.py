"""Fixtures of the core tests (no ROS)."""

import textwrap

import pytest

SHAFT_SPRING = textwrap.dedent("""
    from sma_core.effects.base import Effect, Parameter, Signature

    class ShaftSpring(Effect):
        name = "shaft_spring"
        story = "a return spring on the shaft"
        parameters = (Parameter("k", 0.05, 0.0, 1.0, "N*m/rad", "spring rate", null=0.0),)
        signature = Signature("mechanics", ("theta",), ("large_angle",), "angle pulled to 0")

        @staticmethod
        def shaft_torque(tau, theta, omega, p):
            return tau - p[0] * theta
""")


@pytest.fixture
def shaft_spring_spec(tmp_path):
    """``"<file>.py:ShaftSpring"``: a user effect written in its own file, as a user would."""
    path = tmp_path / "my_effects.py"
    path.write_text(SHAFT_SPRING)
    return f"{path}:ShaftSpring"
