"""The controller node's parameter tables against the core (no DDS: nothing is started)."""

import dataclasses

import pytest
from sma_control.parameters import REFERENCE as REFERENCE_PARAMETERS
from sma_core.assignments import AssignmentError
from sma_core.assignments import build_model
from sma_core.assignments import parse_assignments
from sma_core.control.references import Reference


def test_every_reference_field_is_a_parameter_with_its_default():
    fields = {f.name: f.default for f in dataclasses.fields(Reference) if f.name != 'kind'}
    assert set(REFERENCE_PARAMETERS) == set(fields)
    for name, (default, doc, (lower, upper)) in REFERENCE_PARAMETERS.items():
        assert doc and lower <= default <= upper, name
        assert default == fields[name], name


def test_model_parameter_assignments_are_parsed_or_refused_by_entry():
    assert parse_assignments(['R=31', ' A_s = 60 ']) == {'R': 31.0, 'A_s': 60.0}
    with pytest.raises(AssignmentError, match="'R31'"):
        parse_assignments(['R31'])
    with pytest.raises(AssignmentError, match='not a number'):
        parse_assignments(['R=fast'])
    with pytest.raises(AssignmentError, match='finite'):
        parse_assignments(['R=nan'])
    with pytest.raises(AssignmentError, match='twice'):
        parse_assignments(['R=31', 'R=32'])


def test_the_controller_names_its_own_parameter_in_a_refusal():
    names = ('rig', 'effects', 'model_parameters')
    assert build_model(None, (), ['R=31'], names=names)['R'] == 31.0
    with pytest.raises(ValueError, match="^model_parameters: .*'R31'"):
        build_model(None, (), ['R31'], names=names)
    with pytest.raises(ValueError, match='^model_parameters: '):
        build_model(None, (), ['no_such_parameter=1'], names=names)
