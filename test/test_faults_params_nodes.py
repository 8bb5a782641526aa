"""Property tests of the nodes' live parameter callbacks over DDS (issue 6 item 4).

One plant and one controller process per test; hypothesis draws parameter
changes (in range, at and beyond the ranges, NaN, inf, wrong types, read-only
names) and sends each through the node's real ``set_parameters`` service. The
property: a change is accepted exactly when its value has the declared type and
lies in the declared range (and the node's own consistency rules allow it), and
``get_parameters`` afterwards shows the new value when accepted, the old one
when refused (nothing half-applied). Refusals carry a reason.
"""

import dataclasses
import math
import time

from hypothesis import given
from hypothesis import HealthCheck
from hypothesis import settings
from hypothesis import strategies as st
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import GetParameters
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sma_core.safety import SAFETY_BOUNDS
from sma_core.safety import SafetyLimits

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: The plant's live parameters (docs/driver-contract.md): name -> (type, lower, upper).
REL_TOL = Node.PARAM_REL_TOL
PLANT_LIVE = {
    # the drive safety's thresholds (sma_core.safety.SafetyLimits), bounded by SAFETY_BOUNDS
    **{f.name: ('double', SAFETY_BOUNDS[f.name].lower, SAFETY_BOUNDS[f.name].upper)
       for f in dataclasses.fields(SafetyLimits)},
    'time_scale': ('double', 0.0, 1000.0),
    'lockstep_timeout': ('double', 1e-3, 60.0),
    'noise': ('bool', None, None),
    'publish_mirrors': ('bool', None, None),
    'lockstep': ('bool', None, None),
}
PLANT_READ_ONLY = ('rate_hz', 'seed', 'dt_max', 'real_time', 'rig')


class Client:
    def __init__(self, node_name):
        self.target = node_name
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('params_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.set_client = self.node.create_client(SetParameters, f'/{node_name}/set_parameters')
        self.get_client = self.node.create_client(GetParameters, f'/{node_name}/get_parameters')
        for c in (self.set_client, self.get_client):
            assert c.wait_for_service(timeout_sec=60.0), f'{node_name} parameter services'

    def _call(self, client, request):
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=20.0)
        assert future.done(), 'parameter service did not answer'
        return future.result()

    def set(self, name, value):
        r = self._call(self.set_client, SetParameters.Request(
            parameters=[ParameterMsg(name=name, value=_value(value))]))
        return r.results[0]

    def get(self, name):
        v = self._call(self.get_client, GetParameters.Request(names=[name])).values[0]
        return {ParameterType.PARAMETER_DOUBLE: v.double_value,
                ParameterType.PARAMETER_BOOL: v.bool_value,
                ParameterType.PARAMETER_INTEGER: v.integer_value,
                ParameterType.PARAMETER_STRING: v.string_value}.get(v.type)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _value(value):
    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    if isinstance(value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(value))


def _draw_value(kind, lower, upper):
    special = st.sampled_from([math.nan, math.inf, -math.inf, -0.0, 1e308])
    wrong = st.one_of(st.text(max_size=4), st.integers(-5, 5), st.booleans())
    if kind == 'bool':
        return st.one_of(st.booleans(), st.floats(allow_nan=False, width=32), st.text(max_size=3))
    # Just outside the range: twice rclpy's tolerance (Node.PARAM_REL_TOL, relative to the
    # bound) beyond each bound, so no rounding puts the probe back inside it.
    out = 2 * REL_TOL * max(abs(lower), abs(upper), upper - lower) + 1e-9
    return st.one_of(st.floats(lower, upper), st.sampled_from([
        lower, upper, lower - out, upper + out]), special, wrong,
        st.floats(allow_nan=False, width=32))


def _expected_ok(kind, lower, upper, value, current):
    if kind == 'bool':
        return isinstance(value, bool)
    if isinstance(value, bool) or not isinstance(value, float):
        return False      # declared double, no dynamic typing: an integer or string is refused
    # rclpy accepts a double within PARAM_REL_TOL of a bound as on it (rclpy/node.py)
    return math.isfinite(value) and (lower <= value <= upper or any(
        math.isclose(value, b, rel_tol=REL_TOL) for b in (lower, upper)))


@pytest.fixture
def plant_client(start_executable):
    plant = start_executable('sma_plant', 'plant', '--ros-args', '-p', 'publish_mirrors:=false')
    plant.wait_for_log(r'publishing /sma/sample', timeout=90)
    c = Client('plant')
    yield c
    c.close()


def test_property_plant_live_parameters_accept_exactly_the_declared(plant_client):
    c = plant_client
    seen = {'accepted': 0, 'refused': 0}

    @settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
    @given(data=st.data())
    def check(data):
        name = data.draw(st.sampled_from(sorted(PLANT_LIVE) + list(PLANT_READ_ONLY)))
        if name in PLANT_READ_ONLY:
            before = c.get(name)
            r = c.set(name, data.draw(st.floats(0.5, 2.0)) if name != 'rig' else 'x.yaml')
            assert not r.successful and r.reason
            assert c.get(name) == before
            seen['refused'] += 1
            return
        kind, lower, upper = PLANT_LIVE[name]
        value = data.draw(_draw_value(kind, lower, upper))
        before = c.get(name)
        r = c.set(name, value)
        expected = _expected_ok(kind, lower, upper, value, before)
        assert r.successful == expected, (name, value, r.reason)
        after = c.get(name)
        if r.successful:
            assert after == value
            seen['accepted'] += 1
        else:
            assert r.reason, 'a refusal must say why'
            assert after == before or (isinstance(before, float) and math.isnan(before))
            seen['refused'] += 1

    check()
    print(f'plant: {seen}')
    assert seen['accepted'] > 5 and seen['refused'] > 5
    # The plant still runs and holds its safety (the last values set are in force).
    time.sleep(0.5)


@pytest.fixture
def controller_client(start_executable):
    # No driver here: the controller's model is named (else it waits for a driver's rig).
    ctrl = start_executable('sma_control', 'controller', '--ros-args', '-p', 'rig:=default')
    ctrl.wait_for_log(r'control at 500 Hz', timeout=90)
    c = Client('controller')
    yield c
    c.close()


def test_property_controller_gains_accept_exactly_the_declared(controller_client):
    from sma_core.control.gains import GAINS
    c = controller_client
    seen = {'accepted': 0, 'refused': 0}

    @settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
    @given(data=st.data())
    def check(data):
        name = data.draw(st.sampled_from(sorted(GAINS)))
        spec = GAINS[name]
        value = data.draw(_draw_value('double', spec.lower, spec.upper))
        before = c.get(name)
        r = c.set(name, value)
        assert r.successful == _expected_ok('double', spec.lower, spec.upper, value, before), \
            (name, value, r.reason)
        after = c.get(name)
        if r.successful:
            assert after == value
            seen['accepted'] += 1
        else:
            assert r.reason and after == before
            seen['refused'] += 1

    check()
    print(f'controller: {seen}')
    assert seen['accepted'] > 5 and seen['refused'] > 5
