"""Hidden-effect experiments: the simulated bench with effects the fitter is not told about.

Each experiment is a bench (a :class:`sma_core.model.Model`: baseline
parameters moved away from the paper's, which is where the fitter starts, plus
hidden effects at magnitudes of their own, not their defaults) and a seed (the
excitation and the sensor noise). :func:`hidden_record` plays it and returns
only the record and the rig: what a user of a real bench has.

The magnitudes are physical and chosen so that the effect shows in a minute
of :func:`sma_core.identify.excitation.random_steps` excitation, with one
exception that is a finding: ``wire_slack`` never acts on this bench. In the
antagonistic pair with a shared pre-strain the static angle is
``theta = (eps0 l0 / r) (K_a - K_b) / (K_a + K_b)``, inside the slack point
``r |theta| = eps0 l0`` unless one wire has no stiffness at all, and the
overdamped shaft does not overshoot; its bench (1.2 % pre-strain, slack
past 0.4 rad) keeps both tensions positive throughout (the smallest is a few
mN). Its record is a clean record, and the suite must say so (verdict null).
``stress_dependent_transformation`` shifts the
transformation temperatures by ``shift stress`` from the unloaded wire's band
(the kernel's reference stress is 0), and its bench's nominal band is set
low, so that the band the wire sees at its working stress is the usual one. Its
shift is 0.01 degC/MPa, a
tenth of NiTi's (0.10-0.15 degC/MPa): the baseline's tension reaches about
1 GPa (the K0 of eq. 2 with 2 % pre-strain; shared/spec/model.md), so a
literature-size shift would move the band by more than 100 degC across the
record; at 0.01 it moves by about 10 degC.
"""

from __future__ import annotations

import dataclasses

from ..effects.base import PHASE_REFERENCE_STRESS
from ..model import Model
from ..record import Record
from ..rig import Rig
from .synthetic import simulated_record

#: Baseline of every hidden-effect bench: the paper's values moved (the fitter starts at the paper's).
BENCH_BASELINE = {"A_s": 70.0, "A_f": 130.0, "M_s": 100.0, "M_f": 35.0, "C": 0.25, "c": 0.015}


@dataclasses.dataclass(frozen=True)
class HiddenExperiment:
    """A bench with hidden effects; ``effects``: effect id -> its parameter values."""

    name: str
    effects: dict
    seed: int
    baseline: dict = dataclasses.field(default_factory=dict)
    rig: dict = dataclasses.field(default_factory=dict)

    def model(self) -> Model:
        rig = Rig().replace(**self.rig) if self.rig else Rig()
        values = dict(BENCH_BASELINE, **self.baseline)
        for eff, params in self.effects.items():
            values.update({f"{eff}.{k}": v for k, v in params.items()})
        return Model(rig, list(self.effects), values)


def _band_shifted(shift: float, working_stress: float = 300e6) -> dict:
    """Nominal band that puts the wire's band at BENCH_BASELINE at ``working_stress`` (Pa)."""
    offset = shift * (working_stress - PHASE_REFERENCE_STRESS) * 1e-6
    return {k: BENCH_BASELINE[k] - offset for k in ("A_s", "A_f", "M_s", "M_f")}


#: One experiment per candidate effect, plus a clean bench. Seeds differ.
EXPERIMENTS: dict[str, HiddenExperiment] = {e.name: e for e in (
    HiddenExperiment("clean", {}, seed=11),
    HiddenExperiment("latent_heat", {"latent_heat": {"delta_H": 20e3}}, seed=12),
    HiddenExperiment("stress_dependent_transformation",
                     {"stress_dependent_transformation": {"shift": 0.01}}, seed=13,
                     baseline=_band_shifted(0.01)),
    HiddenExperiment("martensite_stiffness", {"martensite_stiffness": {"modulus_ratio": 0.25}},
                     seed=14),
    HiddenExperiment("phase_dependent_resistance",
                     {"phase_dependent_resistance": {"martensite_change": -0.12}}, seed=15),
    HiddenExperiment("tablet_dynamics", {"tablet_dynamics": {"capacity": 1.0, "conductance": 1.0}},
                     seed=16),
    # b at n = 1/4 (W/(m^2 degC)): the 40 W/(m^2 degC^1.25) of the law before the exponent was
    # fitted, in its form b (|T - T_amb| / 50 degC)^n
    HiddenExperiment("convection_temperature_dependence",
                     {"convection_temperature_dependence": {"coefficient": 40.0 * 50.0 ** 0.25}},
                     seed=17),
    HiddenExperiment("coulomb_friction", {"coulomb_friction": {"torque": 3e-3}}, seed=18),
    HiddenExperiment("temperature_sensor_lag", {"temperature_sensor_lag": {"time_constant": 0.2}},
                     seed=19),
    HiddenExperiment("wire_slack", {"wire_slack": {}}, seed=20, rig={"prestrain": 0.012}),
    HiddenExperiment("sensor_offset", {"sensor_offset": {"theta_offset": 0.02, "theta_gain": 0.03}},
                     seed=21),
    HiddenExperiment("thermal_expansion",
                     {"thermal_expansion": {"alpha_austenite": 15e-6, "alpha_martensite": 8e-6}},
                     seed=22),
    HiddenExperiment("tension_saturation", {"tension_saturation": {"plateau_stress": 500e6}},
                     seed=23),
    HiddenExperiment("latent_heat+coulomb_friction",
                     {"latent_heat": {"delta_H": 22e3}, "coulomb_friction": {"torque": 3e-3}},
                     seed=24),
)}


def hidden_record(experiment: HiddenExperiment | str, duration: float = 60.0,
                  rate: float = 500.0) -> Record:
    """The record of a hidden-effect experiment (the bench's rig attached, its effects not)."""
    exp = EXPERIMENTS[experiment] if isinstance(experiment, str) else experiment
    model = exp.model()
    rec = simulated_record(model, duration=duration, rate=rate, seed=exp.seed,
                           source=f"bench-seed{exp.seed}")
    rec.meta.pop("effects", None)
    return rec


__all__ = ["BENCH_BASELINE", "EXPERIMENTS", "HiddenExperiment", "hidden_record"]
