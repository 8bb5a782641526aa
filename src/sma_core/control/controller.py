"""The controller: estimators, a law and the input solve, with its safe state.

One :class:`Controller` runs one law (``"fl"`` or ``"smc"``) in one mode
(``"position"`` or ``"torque"``) on the controller's internal model (a
:class:`~sma_core.model.Model`). Each period:

1. :meth:`Controller.observe` takes the newest measurement (theta, load-cell
   torque, T_a, T_b) and updates the estimators: xi_a, xi_b and dxi/dT from
   the temperatures through the phase law with branch memory
   (:class:`~sma_core.control.phase_estimate.PhaseEstimator`), theta' and
   theta'' from the low-pass differentiator.
2. :meth:`Controller.command` evaluates the reference, the output's
   ``f + g u + h u^2`` form (:class:`~sma_core.control.output_dynamics.OutputDynamics`),
   the law's virtual input U (:mod:`~sma_core.control.laws`) and the command u
   (:func:`~sma_core.control.input_solve.solve_input`), and returns every
   internal signal (:class:`ControlStep`).

Safe state. A measurement with a channel the law needs not finite (NaN, inf)
is *invalid*; no measurement for ``stale_periods`` periods is *stale*. Either
way the controller stops commanding: :meth:`command` returns ``u = NaN`` with
``safe_state = True`` and the reason, and the caller sends no command, so the
driver's command watchdog (which owns the hard cut-off) cuts the currents.
The controller does not send ``u = 0`` in its place: that would keep the
driver enabled and heating at bias current while blind. When a valid, fresh
measurement arrives again, the loop resumes bumplessly: the differentiator
restarts at rest at the measured angle and the last command is forgotten;
the phase estimator keeps its branch memory (the wires' history is physical),
and its deadband decides the branch from the temperature change across the gap.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

from ..model import Model
from . import laws
from .differentiator import LowPassDifferentiator
from .gains import GAINS, SETTINGS, check_mode_law, checked_gains, gain_names
from .input_solve import solve_input
from .output_dynamics import OutputDynamics
from .phase_estimate import PhaseEstimator
from .references import Reference, ReferenceLike


class Measurement(NamedTuple):
    """One sample as the controller sees it.

    ``time`` on the controller's clock (s); ``theta`` rad; ``torque`` N m (load
    cell, NaN when there is none); ``T_a``, ``T_b`` degC.
    """

    time: float
    theta: float
    torque: float
    T_a: float
    T_b: float


class ControlStep(NamedTuple):
    """Everything the controller computed in one period (the fields of sma_msgs/ControllerState)."""

    time: float
    reference: float          # theta_d (rad) or T_ld (N m)
    reference_rate: float     # its first derivative
    measured: float           # theta (rad) or T_l (N m)
    error: float              # measured - reference
    xi_a: float
    xi_b: float
    sliding_variable: float   # s (NaN for FL)
    virtual_input: float      # U, rad/s^3 or N m/s
    u: float                  # command, clipped to [-u_max, u_max]; NaN in the safe state
    saturated: bool           # u clipped or discriminant negative
    safe_state: bool
    reason: str


class Controller:
    """FL or SMC, position or torque, on a model (see the module docstring).

    Parameters
    ----------
    model : Model
        The controller's internal model.
    law : "fl" | "smc"
    mode : "position" | "torque"
    gains : mapping of ``<mode>.<law>.<gain>`` to values; missing ones take the
        defaults of :data:`sma_core.control.gains.GAINS`; each is range-checked.
    reference : callable ``t -> (r, r', r'', r''')`` (e.g. a :class:`Reference`); default 0.
    settings : mapping of :data:`sma_core.control.gains.SETTINGS` names
        (``rate_hz``, ``differentiator_hz``, ``deadband``, ``stale_periods``).
    """

    def __init__(self, model: Model, law: str = "smc", mode: str = "position",
                 gains: Mapping[str, float] | None = None, reference: ReferenceLike | None = None,
                 settings: Mapping[str, float] | None = None):
        check_mode_law(mode, law)
        self.model = model
        self.law = law
        self.mode = mode
        self.terms = OutputDynamics(model)
        if mode == "torque" and not self.terms.k_load > 0.0:
            raise ValueError("torque mode needs an elastic load: the model's k_load must be > 0 "
                             f"N*m/rad (got {self.terms.k_load}); use a rig with k_load set")
        self._gains = checked_gains(gains)
        self.settings = {n: s.default for n, s in SETTINGS.items()}
        for name, value in (settings or {}).items():
            if name not in SETTINGS:
                raise ValueError(f"unknown controller setting {name!r}; settings are {', '.join(SETTINGS)}")
            self.settings[name] = SETTINGS[name].check(value)
        self.period = 1.0 / self.settings["rate_hz"]
        self.reference: ReferenceLike = reference if reference is not None else Reference()
        self.phase = PhaseEstimator(model, self.settings["deadband"])
        self.diff = LowPassDifferentiator(self.settings["differentiator_hz"], self.settings["rate_hz"])
        self.u_max = self.terms.u_max
        self._last: Measurement | None = None
        self._invalid = ""
        self._estimate = (0.0, 0.0, 0.0, 0.0)  # xi_a, dxi_a, xi_b, dxi_b
        self._rates = (0.0, 0.0)                # theta', theta''
        self._u_last = 0.0
        self._resume = False
        self._needed = ("theta", "T_a", "T_b") + (("torque",) if mode == "torque" else ())
        self._load_gains()

    # -- gains --------------------------------------------------------------
    @property
    def gains(self) -> dict[str, float]:
        """The gains of this law and mode."""
        return {n: self._gains[n] for n in gain_names(self.mode, self.law)}

    def set_gains(self, values: Mapping[str, float]) -> None:
        """Change gains; all are checked first, and nothing changes if one is refused."""
        self._gains = checked_gains({**self._gains, **values})
        self._load_gains()

    def configure(self, law: str | None = None, mode: str | None = None) -> None:
        """Switch law and/or mode; refused (ValueError, nothing changes) if invalid.

        The estimators keep their memory; the loop restarts bumplessly at the
        next measurement (differentiator at rest, last command forgotten).
        """
        law = self.law if law is None else law
        mode = self.mode if mode is None else mode
        self._check_configuration(law, mode)
        self.law, self.mode = law, mode
        self._needed = ("theta", "T_a", "T_b") + (("torque",) if mode == "torque" else ())
        self._resume = True
        self._load_gains()

    def check_change(self, *, gains: Mapping[str, float] | None = None,
                     settings: Mapping[str, float] | None = None, law: str | None = None,
                     mode: str | None = None) -> None:
        """ValueError with the reason when :meth:`set_gains`, :meth:`set_settings` or
        :meth:`configure` would refuse these values; nothing changes (a node's live check)."""
        if gains:
            checked_gains({**self._gains, **gains})
        if settings:
            self._new_settings(settings)
        if law is not None or mode is not None:
            self._check_configuration(self.law if law is None else law,
                                      self.mode if mode is None else mode)

    def _check_configuration(self, law: str, mode: str) -> None:
        check_mode_law(mode, law)
        if mode == "torque" and not self.terms.k_load > 0.0:
            raise ValueError("torque mode needs an elastic load: the model's k_load must be > 0 "
                             f"N*m/rad (got {self.terms.k_load})")

    def _new_settings(self, values: Mapping[str, float]):
        """(settings, differentiator) after ``values``; ValueError if one is refused."""
        new = dict(self.settings)
        for name, value in values.items():
            if name not in SETTINGS:
                raise ValueError(f"unknown controller setting {name!r}; settings are {', '.join(SETTINGS)}")
            new[name] = SETTINGS[name].check(value)
        if new["rate_hz"] != self.settings["rate_hz"]:
            raise ValueError("rate_hz cannot change while the controller runs")
        diff = self.diff
        if new["differentiator_hz"] != self.settings["differentiator_hz"]:
            diff = LowPassDifferentiator(new["differentiator_hz"], new["rate_hz"])
        return new, diff

    def set_settings(self, values: Mapping[str, float]) -> None:
        """Change ``differentiator_hz``, ``deadband`` or ``stale_periods`` (``rate_hz`` is fixed);
        all are checked first, and nothing changes if one is refused."""
        new, diff = self._new_settings(values)
        if diff is not self.diff:
            self._resume = True
        self.settings = new
        self.diff = diff
        self.phase.set_deadband(new["deadband"])

    def _load_gains(self) -> None:
        g = self._gains
        if self.mode == "position" and self.law == "fl":
            self._k = (g["position.fl.K1"], g["position.fl.K2"], g["position.fl.K3"])
        elif self.mode == "position":
            self._k = (g["position.smc.lambda"], g["position.smc.k_sm"], g["position.smc.phi"])
        elif self.law == "fl":
            self._k = (g["torque.fl.K1"],)
        else:
            self._k = (g["torque.smc.k_sm"], g["torque.smc.phi"])

    # -- the loop -----------------------------------------------------------
    def warm_up(self) -> None:
        """Run every code path once on made-up data, then :meth:`reset`.

        The phase law's kernels are compiled by numba on first use (seconds,
        or a disk-cache load); a real-time loop calls this before its timer
        starts so that no period pays for it.
        """
        temps = (40.0, 80.0, 120.0, 90.0, 60.0, 100.0, 40.0)
        for k, T in enumerate(temps):
            self.observe(Measurement(k * self.period, 0.01 * k, 0.0, T, 160.0 - T))
            self.command(k * self.period)
        self.reset()

    def reset(self) -> None:
        """Forget every estimate (as at start)."""
        self._last = None
        self._invalid = ""
        self.phase.reset()
        self.diff.reset()
        self._u_last = 0.0
        self._resume = False

    def observe(self, m: Measurement) -> None:
        """Take one measurement; an invalid one (a needed channel not finite) is kept out of
        the estimators and puts the output in the safe state until a valid one arrives."""
        for name in self._needed:
            value = getattr(m, name)
            if not math.isfinite(value):
                self._invalid = f"invalid measurement: {name} = {value!r}"
                self._last = m
                self._resume = True
                return
        if not math.isfinite(m.time):
            raise ValueError(f"measurement time must be finite, got {m.time!r}")
        self._invalid = ""
        if self._resume:
            self.diff.reset(m.theta)
            self._u_last = 0.0
            self._resume = False
        self._last = m
        est = self.phase.update(m.T_a, m.T_b)
        self._estimate = est
        _, w, a = self.diff.update(m.theta)
        self._rates = (w, a)

    def _safe(self, now: float, reason: str, r: tuple) -> ControlStep:
        self._resume = True
        self._u_last = 0.0
        measured = math.nan
        if self._last is not None:
            measured = self._last.theta if self.mode == "position" else self._last.torque
        xa, _, xb, _ = self._estimate
        return ControlStep(now, r[0], r[1], measured, measured - r[0], xa, xb, math.nan, math.nan,
                           math.nan, False, True, reason)

    def command(self, now: float) -> ControlStep:
        """The command for time ``now`` (same clock as the measurements' ``time``)."""
        r = self.reference(now)
        m = self._last
        if m is None:
            return self._safe(now, "no measurement yet", r)
        if self._invalid:
            return self._safe(now, self._invalid, r)
        age = now - m.time
        limit = self.settings["stale_periods"] * self.period
        if age > limit:
            return self._safe(now, f"stale measurement: none for {age * 1e3:.1f} ms "
                                   f"(limit {self.settings['stale_periods']:g} periods = "
                                   f"{limit * 1e3:.1f} ms)", r)
        if self._resume:
            return self._safe(now, "waiting for a valid measurement", r)
        xa, da, xb, db = self._estimate
        w, a = self._rates
        s = math.nan
        if self.mode == "position":
            f, g, h = self.terms.position(m.theta, w, a, m.T_a, m.T_b, xa, xb, da, db)
            e, e1, e2 = m.theta - r[0], w - r[1], a - r[2]
            measured = m.theta
            if self.law == "fl":
                U = laws.fl_position(f, r[3], e, e1, e2, *self._k)
            else:
                U, s = laws.smc_position(f, r[3], e, e1, e2, *self._k)
        else:
            f, g, h = self.terms.torque(m.theta, m.T_a, m.T_b, xa, xb, da, db)
            e = m.torque - r[0]
            measured = m.torque
            if self.law == "fl":
                U = laws.fl_torque(f, r[1], e, *self._k)
            else:
                U, s = laws.smc_torque(f, r[1], e, *self._k)
        sol = solve_input(U, g, h, self._u_last, self.u_max)
        self._u_last = sol.u
        return ControlStep(now, r[0], r[1], measured, e, xa, xb, s, U, sol.u, sol.saturated,
                           False, "")


__all__ = ["ControlStep", "Controller", "Measurement", "GAINS", "SETTINGS"]
