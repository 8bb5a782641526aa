"""Parameters declared from a table: descriptor, range, read-only, and a check that is the core's.

A node lists its parameters once as :class:`Param` rows; :func:`declare` declares
them (a bad start-up value is a :class:`ConfigurationError` naming it) and
:func:`on_change` refuses a live change with the reason, nothing changed, and
hands the accepted ones on. ROS checks types, ranges and read-only itself (from
the descriptor); ``choices`` and ``check`` add what a descriptor cannot say, and
``check`` is the core's own validation (``SafetyLimits``, ``GainSpec.check``,
``sma_core.assignments.parse_assignments``, ...), so a rule is written once.
"""

from __future__ import annotations

from collections.abc import Callable
import dataclasses
from typing import Any

from rcl_interfaces.msg import FloatingPointRange
from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterValueException
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter


class ConfigurationError(ValueError):
    """A start-up value the node cannot run with; the message names the parameter."""


#: ``Param.default`` of a string array whose default is empty (rclpy cannot type ``[]``).
STRING_ARRAY = Parameter.Type.STRING_ARRAY
#: ``Param.default`` of an integer array whose default is empty.
INTEGER_ARRAY = Parameter.Type.INTEGER_ARRAY
#: Each empty-array default and the Python type of its items.
_ARRAYS = {STRING_ARRAY: str, INTEGER_ARRAY: int}


@dataclasses.dataclass(frozen=True)
class Param:
    """One parameter: ``name``, ``default`` (its type is the parameter's), ``description``.

    ``range``: (lower, upper), a floating-point range for a float default, an
    integer range for an int; ``read_only``: fixed at start-up; ``choices``: the
    values a string may take; ``check(value)``: raises ValueError with the reason
    (for a start-up value and a live change alike); ``dynamic``: any type
    (``device:=5020`` arrives as an integer)."""

    name: str
    default: Any
    description: str
    range: tuple[float, float] | None = None
    read_only: bool = False
    choices: tuple[str, ...] | None = None
    check: Callable[[Any], None] | None = None
    dynamic: bool = False

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(description=self.description, read_only=self.read_only,
                                dynamic_typing=self.dynamic)
        if self.choices:
            d.additional_constraints = ' | '.join(self.choices)
        if self.range is not None:
            lo, hi = self.range
            if isinstance(self.default, int) and not isinstance(self.default, bool):
                d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
            else:
                d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                             to_value=float(hi), step=0.0)]
        return d

    def validate(self, value) -> None:
        """ValueError with the reason when ``value`` is refused (beyond what ROS checks)."""
        if self.choices is not None and value not in self.choices:
            raise ValueError(f'{self.name} must be one of {", ".join(self.choices)}, '
                             f'got {value!r}')
        if self.check is not None:
            self.check(value)


def declare(node, table) -> dict:
    """Declare every row of ``table``; their start-up values by name.

    ConfigurationError ``parameter <name>: <reason>`` for a value ROS or the row's
    check refuses."""
    values = {}
    for p in table:
        try:
            value = node.declare_parameter(p.name, p.default, p.descriptor()).value
        except InvalidParameterValueException as error:
            raise ConfigurationError(f'parameter {p.name}: {error}') from None
        except ParameterUninitializedException:
            value = None
        except TypeError as error:
            raise ConfigurationError(f'parameter {p.name}: wrong type: {error}') from None
        item = _ARRAYS.get(p.default) if isinstance(p.default, Parameter.Type) else None
        if item is not None:
            value = list(value or [])
            if not all(isinstance(v, item) and not isinstance(v, bool) for v in value):
                raise ConfigurationError(f'parameter {p.name}: must be a list of '
                                         f'{item.__name__}s, got {value!r}')
        try:
            p.validate(value)
        except ValueError as error:
            raise ConfigurationError(f'parameter {p.name}: {error}') from None
        values[p.name] = value
    return values


def on_change(node, table, *, check: Callable[[dict], None] | None = None,
              apply: Callable[[dict], None] | None = None) -> None:
    """Live changes: each row's own check, then ``check(changes)`` (ValueError: refused,
    with its reason, nothing changes), then ``apply(changes)`` once they are set.
    ``changes`` maps the names set to their new values."""
    rows = {p.name: p for p in table}

    def refuse_or_accept(parameters):
        changes = {q.name: q.value for q in parameters}
        try:
            for name, value in changes.items():
                if name in rows:
                    rows[name].validate(value)
            if check is not None:
                check(changes)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(refuse_or_accept)
    if apply is not None:
        node.add_post_set_parameters_callback(
            lambda parameters: apply({q.name: q.value for q in parameters}))


__all__ = ['ConfigurationError', 'INTEGER_ARRAY', 'Param', 'STRING_ARRAY', 'declare', 'defaults',
           'on_change', 'parameter_file']


def defaults(table) -> dict:
    """The start-up defaults of a table, as a ``ros__parameters`` file holds them (a string
    array whose default is empty is left out: a parameter file cannot type ``[]``)."""
    return {p.name: p.default for p in table if not isinstance(p.default, Parameter.Type)}


def parameter_file(table, node: str, package: str) -> str:
    """The text of the shipped parameter file of a node: every default, for any node name
    and namespace (``/**``)."""
    import yaml
    lines = [f'# Parameters of {package}/{node} and their defaults (their descriptions, ranges and',
             f'# checks: {package}/parameters.py). Any node name, any namespace:',
             f'#   ros2 run {package} {node} --ros-args --params-file '
             f'$(ros2 pkg prefix {package})/share/{package}/config/{node}.yaml',
             '/**:', '  ros__parameters:']
    body = yaml.safe_dump(defaults(table), default_flow_style=False, sort_keys=False, width=100)
    lines += ['    ' + line for line in body.splitlines()]
    return '\n'.join(lines) + '\n'
