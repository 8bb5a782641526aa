"""Units and plausible values, judged per file: what a loader cannot see in the numbers.

A record can be well formed (numbers, finite, time increasing) and still be in
the wrong units, or carry one absurd reading, either of which makes a wrong fit
look right. Each check here runs on each **source** of a record (a CSV file, a
bag; the files of a joined record one by one) and on each file of a wire
experiment, and names that file, the column and the line (CSV, wire test) or the
sample (bag) of the first value that gives it away. The bounds come from the
rig's own physics where they can (:class:`sma_core.rig.Rig`; the documented
defaults when the user gave none, and the message then says so):

===========  ==========================================================================
column       refused when
===========  ==========================================================================
``T_a/T_b``  every value above 200 degC (kelvin: a bench at room temperature reads
             about 295 K); any value above :data:`T_ABSURD` (400 degC, no wire of this
             bench survives it; a broken thermocouple reads its range's end) or below
             :data:`T_LOWEST` (-50 degC)
``theta``    beyond +-2 pi rad (degrees, or absurd); a span wider than the geometry
             allows: the contracting wire cannot get shorter than its austenite
             length, so ``|theta - theta_0| <= eps0 l0 / r`` (eqs. 2-3), and the span
             ``<= 2 eps0 l0 / r`` (x :data:`GEOMETRY_MARGIN`); for a small motion, a
             span above :data:`COLD_MOTION` (0.1 rad) while neither wire can have
             started to transform (every temperature, recorded or the steady state
             of eq. 5 under the record's largest current, below :data:`A_S_LOWEST`):
             degrees
``i_a/i_b``  below -0.05 A (a unidirectional driver), above ``1.5 i_max + 0.05`` A
             where ``i_max = i_bias + i_gain u_max`` is the most the drive law
             delivers (mA)
``u``        ``|u| > u_max`` (the spec's command is clipped by the driver there;
             whether the record has currents or not)
``torque``   ``|torque|`` above what two wires at their breaking stress can apply,
             ``2 r sigma_break A_wire`` (N*mm)
``t``        median sample period above a quarter of the wire's thermal time constant
             ``tau = m_w c_p / (h A + C)`` (eq. 5; 0.83 s on the default rig): too slow
             to resolve the wire's response (ms); below ``tau * 1e-5``, or below
             ``tau * 1e-3`` in a file shorter than ``tau`` (the wire cannot have
             responded): ks
===========  ==========================================================================

Wire tests (:class:`sma_core.records.wire.WireTest`), per file: temperature in
kelvin or absurd as above (lowest :data:`WIRE_T_LOWEST`, -100 degC, for
thermal analysers that cool below the room); ``stress`` (MPa) whose median is
above :data:`STRESS_PA` (Pa or kPa), any value above :data:`STRESS_ABSURD`
(2000 MPa, past Nitinol's breaking stress) or below -50 MPa (a wire cannot be
compressed); ``strain`` (fraction) above :data:`STRAIN_ABSURD` (0.15: Nitinol
recovers at most about 8 %) anywhere, named ``%`` when the whole file is at a
percent scale, or below -0.02.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from ..rig import Rig
from .types import Record, RecordError
from .wire import WireExperiment, WireTest

#: A wire temperature above this, degC, is an absurd reading.
T_ABSURD = 400.0
#: A wire temperature below this, degC, is not one in degC (the bench is not cooled below it).
T_LOWEST = -50.0
#: A file whose every temperature is above this, degC, is in kelvin.
T_KELVIN = 200.0
#: Lowest temperature of a wire test, degC (thermal analysers cool below the room).
WIRE_T_LOWEST = -100.0
#: Below this temperature, degC, no wire of the suite's kind starts to transform: the
#: lowest Flexinol austenite start (the 70 degC wire's 68 degC, less its 15 degC lot
#: spread, less 13 degC more).
A_S_LOWEST = 40.0
#: Span of theta, rad, that wires which have not transformed cannot give (thermal
#: expansion over 20 degC moves the default shaft 0.007 rad; the baseline's sigmoid
#: phase law with gravity at 39 degC, 0.04 rad).
COLD_MOTION = 0.1
#: Tablet conduction per length, W/(m*degC), taken as the least cooling when the
#: steady-state temperature is estimated from the currents: half the paper's 0.2.
C_LEAST = 0.1
#: Tablet conduction per length, W/(m*degC), of the thermal time constant: the paper's.
C_NOMINAL = 0.2
#: Allowance over the geometric span of theta.
GEOMETRY_MARGIN = 1.5
#: Breaking stress of a Nitinol wire, Pa (ultimate tensile strength about 1.9 GPa).
SIGMA_BREAK = 1.9e9
#: A current below this, A, is negative (an offset or a sign error).
I_NEGATIVE = -0.05
#: Sample periods, in thermal time constants: above, too slow (ms?); below, too fast (ks?);
#: below PERIOD_FAST in a file shorter than one time constant: ks too.
PERIOD_SLOWEST = 0.25
PERIOD_FASTEST = 1e-5
PERIOD_FAST = 1e-3
#: Wire tests: stress (MPa) whose median is above this is in Pa or kPa.
STRESS_PA = 1e4
#: Wire tests: any stress above this, MPa, is past the breaking stress.
STRESS_ABSURD = 2000.0
#: Wire tests: a stress below this, MPa, would compress the wire.
STRESS_LOWEST = -50.0
#: Wire tests: any strain above this (fraction) is not a strain of Nitinol.
STRAIN_ABSURD = 0.15
#: Wire tests: a strain below this (fraction, 0 = austenite length).
STRAIN_LOWEST = -0.02


@dataclasses.dataclass(frozen=True)
class Implausible:
    """One value (or one file's scale) that cannot be in the spec's units.

    ``line`` is the file line (1-based, the header is line 1) for a CSV or a wire
    test; ``index`` the sample (0-based, within that source) for a bag."""

    source: str
    column: str
    reason: str
    line: int | None = None
    index: int | None = None

    def describe(self) -> str:
        """One sentence: where, then what is wrong."""
        where = [self.source]
        if self.line is not None:
            where.append(f"line {self.line}")
        if self.index is not None:
            where.append(f"sample {self.index}")
        where.append(f"column {self.column!r}")
        return f"{', '.join(where)}: {self.reason}"

    def error(self, others: Sequence[Implausible] = ()) -> RecordError:
        """A :class:`RecordError` at this place; ``others`` listed after it."""
        more = "".join(f"; also {o.describe()}" for o in others)
        return RecordError(self.reason + more, file=self.source, line=self.line,
                           column=self.column, index=self.index)


def raise_first(found: Sequence[Implausible]) -> None:
    """Raise the first finding as a :class:`RecordError` (the others named after it)."""
    if found:
        raise found[0].error(found[1:])


# --- the rig's own scales ---------------------------------------------------------------------

def thermal_time_constant(rig: Rig, C: float = C_NOMINAL) -> float:
    """tau = m_w c_p / (h A + C), s: eq. 5 linearised, per unit length."""
    return rig.wire_mass_per_length * rig.c_p / (rig.h * rig.wire_surface_per_length + C)


def steady_temperature(rig: Rig, i: float, C: float = C_LEAST) -> float:
    """Steady state of eq. 5 at current ``i`` (A), degC:
    T = (i^2 R + h A T_amb + C T_tablet) / (h A + C)."""
    hA = rig.h * rig.wire_surface_per_length
    return (i * i * rig.R + hA * rig.T_amb + C * rig.T_tablet) / (hA + C)


def geometric_angle(rig: Rig) -> float:
    """eps0 l0 / r, rad: the turn at which the contracting wire reaches its austenite
    length (eqs. 2-3), the most the wires can turn the shaft either way."""
    return rig.prestrain * rig.wire_length / rig.r


def max_current(rig: Rig) -> float:
    """i_bias + i_gain u_max, A: the largest current of the drive law."""
    return rig.i_bias + rig.i_gain * rig.u_max


def max_torque(rig: Rig) -> float:
    """2 r sigma_break A_wire, N*m: both wires pulling at their breaking stress."""
    return 2.0 * rig.r * SIGMA_BREAK * rig.wire_area


# --- per source ---------------------------------------------------------------------------------

class _Source:
    """The samples of one source of a record, and where each is in its file."""

    def __init__(self, record: Record, name: str):
        self.name = name
        self.segments = [s for s in record.segments if s.source == name]
        self.index = (np.concatenate([np.arange(s.start, s.stop) for s in self.segments])
                      if self.segments else np.empty(0, dtype=np.int64))
        self.record = record

    def values(self, column: str) -> np.ndarray:
        return np.asarray(self.record[column], dtype=float)[self.index]

    def where(self, k: int) -> dict:
        """line= (file line) or index= (sample of the source) of the source's k-th sample."""
        g = int(self.index[k])
        pos = 0
        for s in self.segments:
            if s.start <= g < s.stop:
                if s.first_line is not None:
                    return {"line": s.first_line + (g - s.start)}
                return {"index": pos + (g - s.start)}
            pos += len(s)
        return {"index": k}

    def finding(self, column: str, k: int, reason: str) -> Implausible:
        return Implausible(self.name, column, reason, **self.where(k))

    def period(self) -> float:
        steps = [np.diff(self.record.t[s.start:s.stop]) for s in self.segments]
        steps = np.concatenate(steps) if steps else np.empty(0)
        return float(np.median(steps)) if steps.size else math.nan

    def duration(self) -> float:
        return float(sum(s.duration for s in self.segments))


def _first(mask: np.ndarray) -> int | None:
    hit = np.flatnonzero(mask)
    return int(hit[0]) if hit.size else None


#: At most this many values out of bounds (and under 1 % of the file) are absurd values;
#: more are the column's unit.
ABSURD_FEW = 3


def _which(mask: np.ndarray, units: str) -> str:
    """``units`` (a question about the column's unit) when many values are out of bounds,
    else: one absurd value (or a few)."""
    n = int(np.count_nonzero(mask))
    if n > ABSURD_FEW or n >= 0.01 * mask.size:
        return units
    return (f"an absurd value ({n} of {mask.size} samples out of bounds)" if n > 1
            else "an absurd value (the only one out of bounds)")


def _rig_words(rig: Rig) -> str:
    return "the default rig's" if rig.source == "defaults" else f"the rig's ({rig.source})"


def _temperatures(src: _Source, name: str, out: list) -> None:
    T = src.values(name)
    if T.size and float(np.min(T)) > T_KELVIN:
        k = int(np.argmin(T))
        out.append(src.finding(name, k, f"above {T_KELVIN:g} degC everywhere (lowest "
                               f"{float(T[k]):.6g}, here): is it in kelvin? (the spec's unit "
                               "is degC)"))
        return
    k = _first(T > T_ABSURD)
    if k is not None:
        out.append(src.finding(name, k, f"{float(T[k]):.6g} degC is above {T_ABSURD:g} degC, "
                               "where no wire of this bench survives: "
                               + _which(T > T_ABSURD, "is it in another unit? (the spec's unit "
                                        "is degC)")
                               + " (a broken thermocouple reads the end of its range)"))
    k = _first(T < T_LOWEST)
    if k is not None:
        out.append(src.finding(name, k, f"{float(T[k]):.6g} degC is below {T_LOWEST:g} degC, "
                               "not a wire temperature in degC: "
                               + _which(T < T_LOWEST, "is it in another unit?")))


def _hottest(src: _Source, rig: Rig) -> tuple[float, str]:
    """The hottest either wire can have been, degC, and how it was found."""
    if src.record.has("T_a") and src.record.has("T_b"):
        return max(float(np.max(src.values("T_a"))), float(np.max(src.values("T_b")))), \
            "recorded"
    if src.record.has("i_a") and src.record.has("i_b"):
        i = max(float(np.max(np.abs(src.values("i_a")))), float(np.max(np.abs(src.values("i_b")))))
        how = f"the steady state of eq. 5 at the largest recorded current, {i:.4g} A"
    else:
        u = float(np.max(np.abs(src.values("u"))))
        i = rig.i_bias + rig.i_gain * min(u, rig.u_max)
        how = f"the steady state of eq. 5 at the drive law's current for |u| = {u:.4g}, {i:.4g} A"
    return steady_temperature(rig, i), how


def _theta(src: _Source, rig: Rig, out: list) -> None:
    th = src.values("theta")
    beyond = np.abs(th) > 2 * math.pi
    k = _first(beyond)
    if k is not None:
        out.append(src.finding("theta", k, f"{float(th[k]):.6g} is beyond +-2 pi rad: "
                               + _which(beyond, "is it in degrees? (the spec's unit is rad)")))
        return
    lo, hi = int(np.argmin(th)), int(np.argmax(th))
    span = float(th[hi] - th[lo])
    geo = geometric_angle(rig)
    if span > GEOMETRY_MARGIN * 2 * geo:
        out.append(src.finding("theta", hi, (
            f"spans {span:.4g} rad (from {float(th[lo]):.4g} to {float(th[hi]):.4g}, here), but "
            f"{_rig_words(rig)} wires (prestrain {rig.prestrain:g} of {rig.wire_length:g} m on a "
            f"shaft of r = {rig.r:g} m) can turn it at most {geo:.4g} rad either way "
            "(eps0 l0 / r, eqs. 2-3): is it in degrees? (the spec's unit is rad; or give the "
            "bench's rig)")))
        return
    if span > COLD_MOTION:
        hottest, how = _hottest(src, rig)
        if hottest < A_S_LOWEST:
            out.append(src.finding("theta", hi, (
                f"spans {span:.4g} rad (here its highest), but neither wire can have started to "
                f"transform: the hottest is {hottest:.4g} degC ({how}), below {A_S_LOWEST:g} "
                "degC where no Flexinol wire starts; without a transformation the wires turn "
                f"the shaft less than {COLD_MOTION:g} rad: is theta in degrees? (the spec's "
                "unit is rad)")))


def _currents(src: _Source, name: str, rig: Rig, out: list) -> None:
    i = src.values(name)
    k = _first(i < I_NEGATIVE)
    if k is not None:
        out.append(src.finding(name, k, f"{float(i[k]):.6g} A: the wire current of a "
                               "unidirectional driver cannot be negative (wrong sign or "
                               "offset?)"))
    top = 1.5 * max_current(rig) + 0.05
    k = _first(i > top)
    if k is not None:
        out.append(src.finding(name, k, (
            f"{float(i[k]):.6g} A is above {top:.4g} A, 1.5 times the most {_rig_words(rig)} "
            f"drive law delivers (i_bias + i_gain u_max = {max_current(rig):.4g} A): "
            + _which(i > top, "is it in mA? (the spec's unit is A; or give the bench's "
                     "rig)"))))


def _drive(src: _Source, rig: Rig, out: list) -> None:
    u = src.values("u")
    over = np.abs(u) > rig.u_max * (1 + 1e-9)
    k = _first(over)
    if k is None:
        return
    if np.count_nonzero(over) <= 1 and abs(float(u[k])) > 1e3 * rig.u_max:
        out.append(src.finding("u", k, f"{float(u[k]):.6g}, {_rig_words(rig)} u_max is "
                               f"{rig.u_max:g}: " + _which(over, "")))
        return
    has_i = src.record.has("i_a") and src.record.has("i_b")
    then = ("the currents are the model's input, so the bench drove another law than this rig's "
            "or u is not the applied command" if has_i else
            "the model would clip the drive the bench applied")
    out.append(src.finding("u", k, (
        f"{float(u[k]):.6g} but {_rig_words(rig)} u_max is {rig.u_max:g}: {then}; give the "
        "bench's rig (u_max, i_bias, i_gain)" + ("" if has_i else " or record the currents "
                                                 "i_a, i_b"))))


def _torque(src: _Source, rig: Rig, out: list) -> None:
    tq = src.values("torque")
    top = max_torque(rig)
    k = _first(np.abs(tq) > top)
    if k is not None:
        out.append(src.finding("torque", k, (
            f"{float(tq[k]):.6g} N*m is more than {_rig_words(rig)} two wires at their breaking "
            f"stress can apply ({top:.3g} N*m = 2 r sigma_break A_wire): "
            + _which(np.abs(tq) > top, "is it in N*mm? (the spec's unit is N*m)"))))


def _time(src: _Source, rig: Rig, out: list) -> None:
    if len(src.index) < 2:
        return
    tau = thermal_time_constant(rig)
    period = src.period()
    words = (f"{_rig_words(rig)} wire's thermal time constant tau = m_w c_p / (h A + C) = "
             f"{tau:.3g} s (eq. 5, C = {C_NOMINAL:g} W/(m*degC))")
    if period > PERIOD_SLOWEST * tau:                  # named at the first step
        out.append(src.finding("t", 1, (
            f"median sample period {period:.6g} s: slower than a quarter of {words}, too slow "
            "to show the wire's response: is t in ms? (the spec's unit is s)")))
    elif period < PERIOD_FASTEST * tau:
        out.append(src.finding("t", 1, (
            f"median sample period {period:.6g} s, below {PERIOD_FASTEST:g} of {words}: is "
            "t in ks? (the spec's unit is s)")))
    elif period < PERIOD_FAST * tau and src.duration() < tau:
        out.append(src.finding("t", len(src.index) - 1, (
            f"the file lasts {src.duration():.6g} s, less than {words}, sampled every "
            f"{period:.3g} s: is t in ks? (the spec's unit is s)")))


def find_implausible(record: Record, rig: Rig | None = None) -> list[Implausible]:
    """Every finding of the module docstring, source by source, in source order.

    ``rig`` defaults to the record's, else the documented defaults."""
    rig = rig if rig is not None else (record.rig if isinstance(record.rig, Rig) else Rig())
    out: list[Implausible] = []
    for name in record.sources:
        src = _Source(record, name)
        if not len(src.index):
            continue
        found: list[Implausible] = []
        _time(src, rig, found)
        for c in ("T_a", "T_b"):
            if record.has(c):
                _temperatures(src, c, found)
        for c in ("i_a", "i_b"):
            if record.has(c):
                _currents(src, c, rig, found)
        if record.has("u"):
            _drive(src, rig, found)
        if record.has("torque"):
            _torque(src, rig, found)
        if not any(f.column in ("T_a", "T_b", "i_a", "i_b") for f in found):
            _theta(src, rig, found)      # its cold-wire rule trusts the temperatures, currents
        out.extend(found)
    return out


# --- wire tests -----------------------------------------------------------------------------------

def _wire_column(test: WireTest, quantity: str) -> str:
    """The header name the file used for ``quantity`` (e.g. ``Temperature``)."""
    return test.columns.get(quantity, quantity)


def _wire_file(test: WireTest, out: list) -> None:
    def at(q, k, reason):
        out.append(Implausible(test.source, _wire_column(test, q), reason,
                               line=test.first_line + int(k)))

    T, s, e = np.asarray(test.T), np.asarray(test.stress), np.asarray(test.strain)
    if T.size and float(np.min(T)) > T_KELVIN:
        k = int(np.argmin(T))
        at("T", k, f"above {T_KELVIN:g} degC everywhere (lowest {float(T[k]):.6g}, here): is it "
                   "in kelvin? (the wire test's unit is degC)")
    else:
        k = _first(T > T_ABSURD)
        if k is not None:
            at("T", k, f"{float(T[k]):.6g} degC is above {T_ABSURD:g} degC: "
                       + _which(T > T_ABSURD, "is it in another unit? (the wire test's unit is "
                                "degC)"))
        k = _first(T < WIRE_T_LOWEST)
        if k is not None:
            at("T", k, f"{float(T[k]):.6g} degC is below {WIRE_T_LOWEST:g} degC, not a "
                       "temperature in degC: " + _which(T < WIRE_T_LOWEST, "another unit?"))
    if s.size and float(np.median(np.abs(s))) > STRESS_PA:
        k = int(np.argmax(np.abs(s)))
        at("stress", k, f"median {float(np.median(s)):.6g}: a wire stress in MPa is at most "
                        f"about 1000; is it in Pa (or kPa)? (the wire test's unit is MPa)")
    else:
        k = _first(s > STRESS_ABSURD)
        if k is not None:
            at("stress", k, f"{float(s[k]):.6g} MPa is above {STRESS_ABSURD:g} MPa, past the "
                            "breaking stress of Nitinol: " + _which(s > STRESS_ABSURD,
                                                                     "another unit?"))
        k = _first(s < STRESS_LOWEST)
        if k is not None:
            at("stress", k, f"{float(s[k]):.6g} MPa: a wire cannot be compressed; "
                            + _which(s < STRESS_LOWEST, "a sign error?"))
    k = _first(e > STRAIN_ABSURD)
    if k is not None:
        if float(np.max(e)) <= 100 * STRAIN_ABSURD and float(np.median(e)) > 0.1 * STRAIN_ABSURD:
            at("strain", k, f"{float(e[k]):.6g}, and the whole file at that scale (median "
                            f"{float(np.median(e)):.4g}): Nitinol recovers at most about 0.08; "
                            "is it in %? (the wire test's unit is a fraction)")
        else:
            at("strain", k, f"{float(e[k]):.6g} is above {STRAIN_ABSURD:g}, not a strain of "
                            "Nitinol: " + _which(e > STRAIN_ABSURD, "another unit?"))
    k = _first(e < STRAIN_LOWEST)
    if k is not None:
        at("strain", k, f"{float(e[k]):.6g}: shorter than the austenite length by more than "
                        f"{-STRAIN_LOWEST:g}: " + _which(e < STRAIN_LOWEST, "a sign error?"))


def find_implausible_wire(experiment: WireExperiment) -> list[Implausible]:
    """The wire-test findings of the module docstring, file by file."""
    out: list[Implausible] = []
    for test in experiment:
        _wire_file(test, out)
    return out


__all__ = ["A_S_LOWEST", "COLD_MOTION", "Implausible", "STRAIN_ABSURD", "STRESS_ABSURD",
           "STRESS_PA", "T_ABSURD", "T_KELVIN", "T_LOWEST", "find_implausible",
           "find_implausible_wire", "geometric_angle", "max_current", "max_torque",
           "raise_first", "steady_temperature", "thermal_time_constant"]
