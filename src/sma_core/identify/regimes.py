"""Operating regimes: which samples of a record are heating, inside the band, at high load, ...

Each regime of :data:`sma_core.effects.base.REGIMES` is a boolean mask per
output channel. A temperature channel takes the regime of its own wire; the
angle and torque, which both wires move, take a regime when either wire is in
it (heating, cooling, inside the band), or by the extreme wire (high
temperature: the hotter wire; low temperature: the colder wire; load: the
larger tension). Quantities come from the measurements where they are
recorded (low-passed temperatures, the angle's derivative) and from the
model's simulation where they are not (martensite branch, tension):

==================  ============================================================
heating / cooling   dT/dt above / below +-5 % of the record's 95th-percentile |dT/dt|
inside_band         T inside the band of the wire's branch: A_s < T < A_f heating,
                    M_f < T < M_s cooling (the branch last entered)
outside_band        not inside_band
high_temperature    T in the top third of the record's temperature range (1st-99th percentile)
low_temperature     T in the bottom third
fast_motion         |omega| above 30 % of its 95th percentile
slow_motion         |omega| below 10 % of its 95th percentile
reversal            within 0.2 s of a sign change of omega between motions above 5 %
high_load           tension in the top third of the record's tension range
low_load            tension in the bottom third
large_angle         |theta| above 2/3 of its 99th percentile
steady              slow motion and both |dT/dt| below their 5 % thresholds
==================  ============================================================
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from ..effects.base import REGIMES
from ..model import Model
from ..simulate import Trajectory
from .problem import Piece

#: Thresholds of the table above.
RATE_SHARE = 0.05
FAST_SHARE = 0.30
SLOW_SHARE = 0.10
REVERSAL_WINDOW = 0.2
REVERSAL_SHARE = 0.05


def _derivative(y: np.ndarray, rate: float, window_s: float = 0.1) -> np.ndarray:
    """Savitzky-Golay derivative (2nd order, ``window_s`` long), units of y per second."""
    n = max(5, int(round(window_s * rate)) | 1)
    if y.size <= n:
        return np.gradient(y) * rate
    return signal.savgol_filter(y, n, 2, deriv=1, delta=1.0 / rate)


def _terciles(x: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    span = hi - lo
    return x > lo + 2.0 * span / 3.0, x < lo + span / 3.0


def _band(T: np.ndarray, dT: np.ndarray, threshold: float, model: Model) -> np.ndarray:
    """Inside the band of the branch last entered (heating: A_s..A_f, cooling: M_f..M_s)."""
    direction = np.zeros(T.size)
    direction[dT > threshold] = 1.0
    direction[dT < -threshold] = -1.0
    # hold the last branch through pauses (zero entries take the previous non-zero one)
    idx = np.where(direction != 0, np.arange(T.size), 0)
    np.maximum.accumulate(idx, out=idx)
    held = direction[idx]
    held[held == 0] = 1.0
    heating = (T > model["A_s"]) & (T < model["A_f"])
    cooling = (T > model["M_f"]) & (T < model["M_s"])
    return np.where(held > 0, heating, cooling)


def regime_masks(piece: Piece, traj: Trajectory, model: Model,
                 ranges: dict | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Masks ``{regime: {channel: bool array over the piece}}`` (see the module table).

    ``ranges`` (from :func:`record_ranges`) fixes the temperature, tension and
    angle ranges over the whole record so that every piece uses the same ones.
    """
    rate = piece.rate
    if piece.T_smooth is not None:
        Ta, Tb = piece.T_smooth
    else:
        Ta, Tb = traj["T_a"], traj["T_b"]
    dTa, dTb = _derivative(Ta, rate), _derivative(Tb, rate)
    theta = piece.y["theta"]
    omega = _derivative(theta, rate)
    r = ranges or record_ranges([piece], [traj])
    thr = RATE_SHARE * r["dT95"]
    w95 = r["omega95"]
    Fa, Fb = traj["tension_a"], traj["tension_b"]

    heat_a, heat_b = dTa > thr, dTb > thr
    cool_a, cool_b = dTa < -thr, dTb < -thr
    band_a = _band(Ta, dTa, thr, model)
    band_b = _band(Tb, dTb, thr, model)
    hiT_a, loT_a = _terciles(Ta, r["T_min"], r["T_max"])
    hiT_b, loT_b = _terciles(Tb, r["T_min"], r["T_max"])
    hiT_any, _ = _terciles(np.maximum(Ta, Tb), r["T_min"], r["T_max"])
    _, loT_any = _terciles(np.minimum(Ta, Tb), r["T_min"], r["T_max"])
    hiF_a, loF_a = _terciles(Fa, r["F_min"], r["F_max"])
    hiF_b, loF_b = _terciles(Fb, r["F_min"], r["F_max"])
    hiF_any, loF_any = _terciles(np.maximum(Fa, Fb), r["F_min"], r["F_max"])
    speed = np.abs(omega)
    fast = speed > FAST_SHARE * w95
    slow = speed < SLOW_SHARE * w95
    moving = np.where(omega > REVERSAL_SHARE * w95, 1.0, np.where(omega < -REVERSAL_SHARE * w95, -1.0, 0.0))
    idx = np.where(moving != 0, np.arange(moving.size), 0)
    np.maximum.accumulate(idx, out=idx)
    held = moving[idx]
    flips = np.flatnonzero((held[1:] * held[:-1]) < 0) + 1
    reversal = np.zeros(theta.size, dtype=bool)
    half = int(round(REVERSAL_WINDOW * rate))
    for k in flips:
        reversal[max(0, k - half):k + half] = True
    large = np.abs(theta) > (2.0 / 3.0) * r["theta_max"]
    steady = slow & (np.abs(dTa) < thr) & (np.abs(dTb) < thr)

    def per(a_mask, b_mask, angle_mask):
        return {"theta": angle_mask, "torque": angle_mask, "T_a": a_mask, "T_b": b_mask}

    masks = {
        "heating": per(heat_a, heat_b, heat_a | heat_b),
        "cooling": per(cool_a, cool_b, cool_a | cool_b),
        "inside_band": per(band_a, band_b, band_a | band_b),
        "outside_band": per(~band_a, ~band_b, ~(band_a | band_b)),
        "high_temperature": per(hiT_a, hiT_b, hiT_any),
        "low_temperature": per(loT_a, loT_b, loT_any),
        "fast_motion": per(fast, fast, fast),
        "slow_motion": per(slow, slow, slow),
        "reversal": per(reversal, reversal, reversal),
        "high_load": per(hiF_a, hiF_b, hiF_any),
        "low_load": per(loF_a, loF_b, loF_any),
        "large_angle": per(large, large, large),
        "steady": per(steady, steady, steady),
    }
    assert tuple(masks) == REGIMES
    return {k: {c: m for c, m in v.items() if c in piece.y} for k, v in masks.items()}


def record_ranges(pieces, trajs) -> dict[str, float]:
    """Ranges over the whole record that fix the regime thresholds."""
    T = np.concatenate([np.concatenate(p.T_smooth) if p.T_smooth is not None
                        else np.concatenate([tr["T_a"], tr["T_b"]]) for p, tr in zip(pieces, trajs)])
    F = np.concatenate([np.concatenate([tr["tension_a"], tr["tension_b"]]) for tr in trajs])
    th = np.concatenate([p.y["theta"] for p in pieces])
    dT, om = [], []
    for p, tr in zip(pieces, trajs):
        Ts = p.T_smooth if p.T_smooth is not None else (tr["T_a"], tr["T_b"])
        dT += [np.abs(_derivative(x, p.rate)) for x in Ts]
        om.append(np.abs(_derivative(p.y["theta"], p.rate)))
    # robust ranges (1st-99th percentile): a start-up transient must not set the thirds
    T_lo, T_hi = np.percentile(T, [1.0, 99.0])
    F_lo, F_hi = np.percentile(F, [1.0, 99.0])
    return {"T_min": float(T_lo), "T_max": float(T_hi), "F_min": float(F_lo),
            "F_max": float(F_hi), "theta_max": float(np.percentile(np.abs(th), 99.0)),
            "dT95": float(np.percentile(np.concatenate(dT), 95)),
            "omega95": float(np.percentile(np.concatenate(om), 95))}


__all__ = ["record_ranges", "regime_masks"]
