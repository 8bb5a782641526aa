"""Property tests of parameter validation (issue 6 item 4): accept exactly the valid, name the bad.

For each validator, hypothesis draws values inside, at and beyond the bounds,
non-finite, of the wrong type, and unknown names. The property: either the
result holds exactly the values given, every one inside its stated bounds, or
the error names what was wrong; never a value outside its bounds accepted, never
an object half-changed.

* ``Model.with_parameters`` (every model parameter: the paper's, the rig's, effects');
* rig YAML loading (``load_rig``: every rig key, YAML's .nan/.inf, strings, booleans);
* the driver's safety thresholds (``SafetyLimits``, what the plant's and the DAQ
  driver's parameter callbacks apply);
* the controller's gains and settings (``checked_gains``, ``SETTINGS``).

The node parameter callbacks themselves, over DDS, are in test/test_faults_params_nodes.py.
"""

import math

import numpy as np
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from sma_core.control.gains import GAINS, SETTINGS, checked_gains
from sma_core.effects import CANDIDATES
from sma_core.model import Model
from sma_core.rig import RIG_CONSTANTS, RIG_KEYS, Rig, RigError, load_rig
from sma_core.safety import SAFETY_BOUNDS, SafetyLimits

MODEL = Model(effects=list(CANDIDATES)[:4])
SPEC = {n: MODEL.spec(n) for n in MODEL.names}
RIG_SPEC = {c.name: c for c in RIG_CONSTANTS}

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
special = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 5e-324])


def _around(lower, upper):
    """Values at, inside and just beyond [lower, upper]."""
    span = (upper - lower) if math.isfinite(upper - lower) else 1.0
    edge = st.sampled_from([float(x) for x in (
        lower, upper, np.nextafter(lower, -math.inf), np.nextafter(upper, math.inf),
        lower - 0.01 * span - 1e-9, upper + 0.01 * span + 1e-9)])
    inside = st.floats(min_value=lower, max_value=upper, allow_nan=False)
    return st.one_of(inside, edge, special, finite)


@st.composite
def model_changes(draw):
    names = draw(st.lists(st.one_of(st.sampled_from(MODEL.names),
                                    st.sampled_from(["A_z", "latent_heat.nope", "", "j"])),
                          min_size=1, max_size=4, unique=True))
    out = {}
    for n in names:
        spec = SPEC.get(n)
        out[n] = draw(_around(spec.lower, spec.upper) if spec else finite)
    return out


@settings(max_examples=300, deadline=None)
@given(changes=model_changes())
def test_property_model_with_parameters_takes_exactly_the_valid(changes):
    before = MODEL.values.copy()
    try:
        new = MODEL.with_parameters(changes)
    except (KeyError, ValueError) as exc:   # RigError is a ValueError
        msg = str(exc)
        bad = [n for n, v in changes.items() if n not in SPEC or not math.isfinite(v)
               or not SPEC[n].lower <= v <= SPEC[n].upper]
        if bad:
            assert any(repr(n) in msg or n in msg for n in bad), (changes, msg)
        else:   # every value in bounds: only the band ordering can be wrong
            merged = {n: changes.get(n, MODEL[n]) for n in ("A_s", "A_f", "M_s", "M_f")}
            assert not (merged["A_s"] < merged["A_f"] and merged["M_f"] < merged["M_s"]), msg
            assert "transformation temperatures" in msg
    else:
        for n, v in changes.items():
            assert new[n] == float(v)
            assert math.isfinite(new[n]) and SPEC[n].lower <= new[n] <= SPEC[n].upper
        assert new["A_s"] < new["A_f"] and new["M_f"] < new["M_s"]
        others = [n for n in MODEL.names if n not in changes]
        assert all(new[n] == MODEL[n] for n in others)
    np.testing.assert_array_equal(MODEL.values, before)   # the original never changes


yaml_value = st.one_of(finite, special, st.integers(-10 ** 6, 10 ** 6), st.booleans(),
                       st.text(max_size=5), st.none(), st.lists(finite, max_size=2))


@st.composite
def rig_files(draw):
    keys = draw(st.lists(st.one_of(st.sampled_from(RIG_KEYS),
                                   st.sampled_from(["wire_lenght", "R_ohm", "T_ambient"])),
                         max_size=5, unique=True))
    out = {}
    for k in keys:
        c = RIG_SPEC.get(k)
        out[k] = draw(st.one_of(_around(c.lower, c.upper), yaml_value) if c else yaml_value)
    return out


def _commands_negative_current(mapping):
    """The cross-key rule of a rig: i_gain u_max <= i_bias, else i = i_bias - i_gain u_max < 0."""
    merged = {**Rig().to_mapping(), **{k: float(v) for k, v in mapping.items()}}
    return merged["i_gain"] * merged["u_max"] > merged["i_bias"]


@settings(max_examples=300, deadline=None)
@given(mapping=rig_files())
def test_property_rig_loading_takes_exactly_the_valid(tmp_path_factory, mapping):
    path = tmp_path_factory.mktemp("rig") / "rig.yaml"
    path.write_text(yaml.safe_dump(mapping))
    try:
        rig = load_rig(path)
    except RigError as exc:
        msg = str(exc)
        assert str(path) in msg
        bad = [k for k, v in mapping.items() if k not in RIG_SPEC or isinstance(v, bool)
               or not isinstance(v, (int, float)) or not math.isfinite(v)
               or not RIG_SPEC[k].lower <= v <= RIG_SPEC[k].upper]
        if bad:
            assert any(repr(k) in msg for k in bad), (mapping, msg)
        else:
            assert _commands_negative_current(mapping), (mapping, msg)
            assert "i_gain * u_max" in msg, (mapping, msg)
    else:
        assert not _commands_negative_current(mapping), mapping
        for k in RIG_KEYS:
            v = getattr(rig, k)
            assert math.isfinite(v) and RIG_SPEC[k].lower <= v <= RIG_SPEC[k].upper
            assert v == float(mapping[k]) if k in mapping else v == getattr(Rig(), k)


@settings(max_examples=200, deadline=None)
@given(i_bias=st.floats(0.0, 5.0), i_gain=st.floats(0.0, 5.0), u_max=st.floats(0.0, 100.0))
def test_property_a_loadable_rig_never_commands_a_negative_current(i_bias, i_gain, u_max):
    try:
        rig = Rig(i_bias=i_bias, i_gain=i_gain, u_max=u_max)
    except RigError:
        return
    for u in (-u_max, 0.0, u_max):
        i_a, i_b = rig.current(u)
        assert i_a >= 0.0 and i_b >= 0.0, (rig.i_bias, rig.i_gain, rig.u_max, u, i_a, i_b)


def _in_bound(name, v):
    b = SAFETY_BOUNDS[name]
    return math.isfinite(v) and (v > b.lower if b.lower_open else v >= b.lower) and v <= b.upper


@settings(max_examples=300, deadline=None)
@given(timeout=st.one_of(_around(SAFETY_BOUNDS["command_timeout"].lower,
                                 SAFETY_BOUNDS["command_timeout"].upper), special),
       limit=st.one_of(_around(SAFETY_BOUNDS["temperature_limit"].lower,
                               SAFETY_BOUNDS["temperature_limit"].upper), special),
       hysteresis=st.one_of(_around(SAFETY_BOUNDS["temperature_hysteresis"].lower,
                                    SAFETY_BOUNDS["temperature_hysteresis"].upper), special))
def test_property_safety_limits_refuse_exactly_the_unsafe(timeout, limit, hysteresis):
    """Valid exactly when each threshold is in its physically meaningful range
    (sma_core.safety.SAFETY_BOUNDS: a 1e308 s watchdog or a 1e308 degC limit is refused)."""
    ok = {"command_timeout": _in_bound("command_timeout", timeout),
          "temperature_limit": _in_bound("temperature_limit", limit),
          "temperature_hysteresis": _in_bound("temperature_hysteresis", hysteresis)}
    valid = all(ok.values())
    try:
        lim = SafetyLimits(timeout, limit, hysteresis)
    except ValueError as exc:
        assert not valid
        first = next(name for name, good in ok.items() if not good)
        assert str(exc).startswith(first), exc
    else:
        assert valid and (lim.command_timeout, lim.temperature_limit,
                          lim.temperature_hysteresis) == (timeout, limit, hysteresis)


gain_value = st.one_of(finite, special, st.integers(-100, 100), st.booleans(), st.text(max_size=3))


@settings(max_examples=300, deadline=None)
@given(values=st.dictionaries(st.one_of(st.sampled_from(sorted(GAINS)), st.sampled_from(
    ["position.smc.nope", "K1"])), gain_value, max_size=4))
def test_property_controller_gains_take_exactly_the_valid(values):
    def ok(name, v):
        spec = GAINS.get(name)
        return (spec is not None and not isinstance(v, bool) and isinstance(v, (int, float))
                and math.isfinite(v) and spec.lower <= v <= spec.upper)
    try:
        out = checked_gains(values)
    except ValueError as exc:
        bad = [n for n, v in values.items() if not ok(n, v)]
        assert bad and any(n in str(exc) for n in bad), (values, str(exc))
    else:
        assert all(ok(n, v) for n, v in values.items())
        assert all(out[n] == float(v) for n, v in values.items())
        for n, spec in GAINS.items():
            assert spec.lower <= out[n] <= spec.upper


@settings(max_examples=200, deadline=None)
@given(name=st.sampled_from(sorted(SETTINGS)), value=gain_value)
def test_property_controller_settings_take_exactly_the_valid(name, value):
    spec = SETTINGS[name]
    valid = (not isinstance(value, bool) and isinstance(value, (int, float))
             and math.isfinite(value) and spec.lower <= value <= spec.upper)
    try:
        got = spec.check(value)
    except ValueError as exc:
        assert not valid and name in str(exc)
    else:
        assert valid and got == float(value)
