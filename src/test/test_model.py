"""Rig constants, the model's parameters and effects: bad input is refused with a clear error."""

import math
import textwrap

import pytest

from sma_core.effects import CANDIDATES, EFFECTS, UnknownEffectError, resolve_effect
from sma_core.model import PAPER_NAMES, Model
from sma_core.rig import RIG_KEYS, Rig, RigError, dump_rig, load_rig


def test_rig_defaults_are_the_papers_bench():
    rig = Rig()
    assert rig.r == 4.5e-3 and rig.wire_length == 0.15 and rig.prestrain == 0.02
    # K0 = E_a pi d^2 / 4 / l0 = 75e9 * 3.1416e-8 / 0.15 N/m
    assert math.isclose(rig.K0, 75e9 * math.pi * (0.2e-3) ** 2 / 4 / 0.15)
    assert math.isclose(rig.wire_mass_per_length, 6450 * math.pi * 1e-8, rel_tol=1e-12)
    assert rig.current(10.0) == pytest.approx((0.8, 0.0))


def test_rig_yaml_round_trip(tmp_path):
    rig = Rig().replace(R=31.5, k_load=0.02)
    dump_rig(rig, tmp_path / "rig.yaml")
    back = load_rig(tmp_path / "rig.yaml")
    assert back.to_mapping() == rig.to_mapping()


def test_rig_key_left_out_takes_default(tmp_path):
    (tmp_path / "rig.yaml").write_text("R: 31.0\n")
    rig = load_rig(tmp_path / "rig.yaml")
    assert rig.R == 31.0 and rig.h == Rig().h


def test_unknown_rig_key_is_named(tmp_path):
    path = tmp_path / "rig.yaml"
    path.write_text("R: 31.0\nwire_diamter: 2.0e-4\n")
    with pytest.raises(RigError, match=r"rig\.yaml.*'wire_diamter'"):
        load_rig(path)


@pytest.mark.parametrize("text, words", [
    ("R: thirty\n", "'R' must be a number"),
    ("R: -3\n", "'R' = -3.0 ohm/m is outside"),
    ("[1, 2]\n", "must be a mapping"),
    ("R: [\n", "not valid YAML"),
    ("R: .nan\n", "finite"),
])
def test_bad_rig_values(tmp_path, text, words):
    path = tmp_path / "rig.yaml"
    path.write_text(text)
    with pytest.raises(RigError, match=words.replace("(", r"\(").replace(".", r"\.")):
        load_rig(path)


def test_missing_rig_file():
    with pytest.raises(RigError, match="cannot read"):
        load_rig("/nonexistent/rig.yaml")


def test_model_parameter_vector_layout():
    m = Model(effects=["latent_heat", "coulomb_friction"])
    assert m.names[:7] == PAPER_NAMES
    assert m.names[7:7 + len(RIG_KEYS)] == RIG_KEYS
    assert m.names[-5:] == ("latent_heat.delta_H", "coulomb_friction.torque",
                            "coulomb_friction.stiction", "coulomb_friction.stribeck_velocity",
                            "coulomb_friction.creep_velocity")
    m2 = m.with_parameters({"A_s": 60.0, "latent_heat.delta_H": 20e3})
    assert m2["A_s"] == 60.0 and m2["latent_heat.delta_H"] == 20e3
    assert m["A_s"] == 62.23


def test_unknown_effect_lists_known_ones():
    with pytest.raises(UnknownEffectError, match="unknown effect 'latent_heet'.*latent_heat"):
        Model(effects=["latent_heet"])


def test_unknown_parameter_and_bounds():
    with pytest.raises(KeyError, match="unknown parameter 'A_start'"):
        Model().with_parameters(A_start=60.0)
    with pytest.raises(ValueError, match="outside"):
        Model().with_parameters(C=-1.0)
    with pytest.raises(ValueError, match="M_f < M_s"):
        Model().with_parameters(M_f=120.0)
    with pytest.raises(ValueError, match="finite"):
        Model().with_parameters(J=float("nan"))


def test_every_candidate_obeys_the_contract():
    assert len(CANDIDATES) == 12
    for cls in CANDIDATES:
        cls.validate_class()
        for p in cls.parameters:
            assert p.unit and p.doc
    assert set(EFFECTS) == {
        "latent_heat", "stress_dependent_transformation", "martensite_stiffness",
        "phase_dependent_resistance", "tablet_dynamics", "convection_temperature_dependence",
        "coulomb_friction", "temperature_sensor_lag", "wire_slack", "sensor_offset",
        "thermal_expansion", "tension_saturation"}


def test_user_effect_from_own_file(shaft_spring_spec):
    effect = resolve_effect(shaft_spring_spec)
    m = Model(effects=[effect])
    assert m.names[-1] == "shaft_spring.k"


def test_user_effect_with_wrong_hook_signature_is_refused(tmp_path):
    src = tmp_path / "bad_effect.py"
    src.write_text(textwrap.dedent("""
        from sma_core.effects.base import Effect, Signature

        class Bad(Effect):
            name = "bad"
            story = "wrong hook arguments"
            signature = Signature("mechanics", ("theta",), ("steady",), "nothing")

            @staticmethod
            def shaft_torque(tau, p):
                return tau
    """))
    with pytest.raises(TypeError, match=r"hook shaft_torque\('tau', 'p'\) must take"):
        resolve_effect(f"{src}:Bad")


def test_effect_parameter_out_of_bounds():
    with pytest.raises(ValueError, match="outside"):
        EFFECTS["latent_heat"](delta_H=-5.0)
    with pytest.raises(ValueError, match="has no parameter"):
        EFFECTS["latent_heat"](dH=1.0)


def test_rig_that_would_command_a_negative_current_is_refused(tmp_path):
    path = tmp_path / "rig.yaml"
    path.write_text("i_bias: 0.3\ni_gain: 0.1\n")
    with pytest.raises(RigError, match=r"i_gain \* u_max = 0.4 A exceeds i_bias = 0.3 A"):
        load_rig(path)
