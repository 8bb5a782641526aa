"""The controller node's parameter tables against the core (no DDS: nothing is started)."""

import dataclasses

import pytest
from sma_control.controller_node import ConfigurationError
from sma_control.controller_node import parse_assignments
from sma_control.controller_node import REFERENCE_PARAMETERS
from sma_core.control.references import Reference


def test_every_reference_field_is_a_parameter_with_its_default():
    fields = {f.name: f.default for f in dataclasses.fields(Reference) if f.name != 'kind'}
    assert set(REFERENCE_PARAMETERS) == set(fields)
    for name, (default, doc, (lower, upper)) in REFERENCE_PARAMETERS.items():
        assert doc and lower <= default <= upper, name
        assert default == fields[name], name


def test_model_parameter_assignments_are_parsed_or_refused_by_entry():
    assert parse_assignments(['R=31', ' A_s = 60 ']) == {'R': 31.0, 'A_s': 60.0}
    with pytest.raises(ConfigurationError, match="'R31'"):
        parse_assignments(['R31'])
    with pytest.raises(ConfigurationError, match='not a number'):
        parse_assignments(['R=fast'])
