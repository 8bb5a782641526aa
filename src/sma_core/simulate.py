"""The simulation kernel: whole-record and one-step APIs on the same compiled code.

For each set of effects the kernel is generated as Python source (the baseline
equations with each effect's hooks chained in at their hook points, see
``sma_core.effects.base``), written to a cache directory and compiled by numba
with its on-disk cache, so a model is compiled once per machine, not per run.
Compiled with numpy's error model (a division by zero gives inf or nan, as in
numpy, which the fitter's residuals treat as a bad point, instead of raising),
and with the per-wire equations, the right-hand side and the effects' hooks
inlined (``inline="always"``) at one call site each: the RK4 stages loop over
one call of the right-hand side, so the inlined code is compiled once, not
four times. This made the kernel about 3x faster, with bitwise the same output
and the same compile time for the baseline and a single effect (all twelve
effects together compile in about twice the time); docs/speed.md.

Integration: classical RK4 with a fixed internal step of at most ``dt_max``
(default 1 ms, i.e. >= 1 kHz), inputs held constant over each record interval
(zero-order hold, as a DAQ's analog output does). The phase branch and the
stress seen by the phase law are updated at the start of every internal step
(eq. 4 is algebraic with memory, not an ODE) and held through the RK4 stages.

State vector ``x``: ``[theta (rad), omega (rad/s), T_a, T_b (degC), then for each
stateful effect its wire-a and wire-b state]``. Branch memory ``ph`` per wire:
``[direction, xi_M, xi_A, previous phase temperature, stress (Pa), previous wire
temperature]``: the band is read at the phase temperature, the branch turns with the
wire temperature's dT/dt (eq. 4).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import inspect
import math
import os
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np

from . import phase as _phase
from .drive import currents as drive_currents
from .effects.base import PHASE_REFERENCE_STRESS
from .model import Model

#: Output channels of a simulation, in column order.
CHANNELS: tuple[str, ...] = (
    "theta", "omega", "T_a", "T_b", "xi_a", "xi_b", "tension_a", "tension_b",
    "i_a", "i_b", "theta_meas", "torque_meas", "T_a_meas", "T_b_meas",
)
_COL = {c: i for i, c in enumerate(CHANNELS)}
PH_PER_WIRE = 6
DEFAULT_DT_MAX = 1e-3
_KERNEL_VERSION = "2"

#: The baseline parameters the kernel reads, by name; their indices in the parameter vector
#: come from the model's own names (``Model.index``), never from a fixed layout.
BASELINE_PARAMETERS: tuple[str, ...] = (
    "A_s", "A_f", "M_s", "M_f", "C", "J", "c", "r", "beam_length", "mass", "g", "wire_length",
    "wire_diameter", "prestrain", "E_a", "rho", "c_p", "R", "h", "T_amb", "T_tablet", "k_load")
#: Quantities derived from the parameters once per run (the kernel's ``constants``), by name.
DERIVED: tuple[str, ...] = (
    "area",        # wire cross-section pi d^2 / 4, m^2
    "m_w",         # wire mass per length rho area, kg/m
    "A_surf",      # wire surface per length pi d, m
    "K0",          # E_a area / l0, N/m (eqs. 2-3)
    "stress_0",    # E_a eps0, Pa: the stress of a pre-strained austenite wire (a first guess)
    "e_pre",       # eps0 l0, m: the pre-stretch
    "inertia",     # J + m l^2, kg m^2 (eq. 1)
    "mgl",         # m g l, N m (eq. 1)
    "k_A", "mid_A", "k_M", "mid_M",  # 6.2 / band width (1/degC) and band middle (degC), eq. 4
)
_Q = {name: i for i, name in enumerate(DERIVED)}


def _cache_dir() -> Path:
    base = os.environ.get("SMA_KERNEL_CACHE")
    if base:
        return Path(base)
    xdg = os.environ.get("XDG_CACHE_HOME", str(Path.home() / ".cache"))
    return Path(xdg) / "sma_core" / "kernels"


# ---------------------------------------------------------------------------
# Source generation

def _chain(hook: str, var: str, args: str, entries, state_expr) -> list[str]:
    """Lines applying every effect's ``hook`` to ``var`` in model order."""
    lines = []
    for j, (effect, off, n, si) in enumerate(entries):
        if hook not in type(effect).hooks():
            continue
        s = state_expr(si) if si is not None else "0.0"
        a = args.replace("{s}", s)
        lines.append(f"{var} = _h{j}_{hook}({var}, {a}p[{off}:{off + n}])")
    return lines


def _generate_source(model: Model) -> tuple[str, dict[str, object]]:
    """The kernel module's Python source for the model's effects, and the hooks it calls.

    Every parameter is read as ``p[i]`` with ``i = model.index(name)``, so the
    vector's layout is the model's and nothing else; the quantities that depend
    on parameters only are computed once per run into ``q`` (:data:`DERIVED`).
    Effect states of wire ``w`` (0: a, 1: b) sit at ``x[4 + 2 k + w]``.
    """
    P = {name: f"p[{model.index(name)}]" for name in BASELINE_PARAMETERS}
    Q = {name: f"q[{i}]" for name, i in _Q.items()}
    entries = []
    hooks: dict[str, object] = {}
    si = 0
    for j, effect in enumerate(model.effects):
        cls = type(effect)
        sl = model.effect_slice(effect.name)
        state_index = None
        if cls.has_state:
            state_index = si
            si += 1
        entries.append((effect, sl.start, sl.stop - sl.start, state_index))
        for hook, fn in cls.hooks().items():
            hooks[f"_h{j}_{hook}"] = fn
    n_state = si
    S = lambda i: f"x[s0 + {2 * i}]"  # noqa: E731
    phase_hooks = _chain("phase_temperature", "Tp", "stress, stress_ref, {s}, ", entries, S)

    wire = [
        f"stress_ref = {PHASE_REFERENCE_STRESS!r}",
        "Tp = T",
        *phase_hooks,
        f"xi, dxi = branch_fraction_k(Tp, direction, xi_M, xi_A, {Q['k_A']}, {Q['mid_A']}, "
        f"{Q['k_M']}, {Q['mid_M']})",
        f"Rw = {P['R']}",
        *_chain("resistance", "Rw", "xi, T, {s}, ", entries, S),
        f"hw = {P['h']}",
        *_chain("convection", "hw", f"T, {P['T_amb']}, {{s}}, ", entries, S),
        f"Tt = {P['T_tablet']}",
        *_chain("tablet_temperature", "Tt", "{s}, ", entries, S),
        f"m_w = {Q['m_w']}",
        f"mc = m_w * {P['c_p']}",
        *_chain("heat_capacity", "mc", "dxi, m_w, {s}, ", entries, S),
        "# eq. 5: m_w c_p dT/dt = i^2 R - h A (T - T_amb) - C (T - T_tablet), W/m",
        f"dT = (i * i * Rw - hw * {Q['A_surf']} * (T - {P['T_amb']}) - {P['C']} * (T - Tt)) / mc",
    ]
    for j, (effect, o, n, sidx) in enumerate(entries):
        if sidx is not None:
            wire.append(f"dx[s0 + {2 * sidx}] = _h{j}_state_rate(x[s0 + {2 * sidx}], T, "
                        f"{P['T_tablet']}, {P['C']}, p[{o}:{o + n}])")
    wire += [
        "e = e0",
        *_chain("elongation", "e", f"T, xi, {P['wire_length']}, {P['T_amb']}, {{s}}, ",
                entries, S),
        "# eqs. 2-3: T_w = K0 (1 - xi) e",
        f"K0 = {Q['K0']}",
        "K = K0 * (1.0 - xi)",
        *_chain("stiffness", "K", "xi, K0, {s}, ", entries, S),
        "F = K * e",
        *_chain("tension", "F", f"xi, {Q['area']}, {{s}}, ", entries, S),
        "return dT, F, xi, Tp",
    ]
    torque = _chain("shaft_torque", "tau", "theta, omega, ", entries, S)
    theta_r = _chain("theta_reading", "th", "", entries, S)
    torque_r = _chain("torque_reading", "tl", "", entries, S)
    ta_r = _chain("temperature_reading", "ta", "{s}, ", entries, lambda i: f"x[{4 + 2 * i}]")
    tb_r = _chain("temperature_reading", "tb", "{s}, ", entries, lambda i: f"x[{5 + 2 * i}]")
    init = []
    for j, (effect, o, n, sidx) in enumerate(entries):
        if sidx is not None:
            for w in (0, 1):
                init.append(f"x[{4 + 2 * sidx + w}] = _h{j}_state_initial(x[{2 + w}], "
                            f"{P['T_tablet']}, {P['C']}, p[{o}:{o + n}])")
    if phase_hooks:
        # the phase temperature depends on the stress: the band is read at it, the branch turns
        # with dT/dt (eq. 4), and the stress the next step's phase law sees is the tension
        # after the update
        prepare_wire = [
            f"stress_ref = {PHASE_REFERENCE_STRESS!r}",
            "Tp = T",
            *phase_hooks,
            f"direction, xi_M, xi_A = advance_branch(T - ph[b + 5], ph[b + 3], ph[b], ph[b + 1], "
            f"ph[b + 2], {P['A_s']}, {P['A_f']}, {P['M_s']}, {P['M_f']})",
            "ph[b] = direction",
            "ph[b + 1] = xi_M",
            "ph[b + 2] = xi_A",
            "ph[b + 3] = Tp",
            "ph[b + 5] = T",
            "_, F, _, _ = wire(T, 0.0, e0, direction, xi_M, xi_A, stress, x, scratch, s0, p, q)",
            f"ph[b + 4] = F / {Q['area']}",
        ]
    else:
        # no phase_temperature hook: the phase temperature is the wire's, and no stress is needed
        prepare_wire = [
            f"direction, xi_M, xi_A = advance_branch(T - ph[b + 5], ph[b + 3], ph[b], ph[b + 1], "
            f"ph[b + 2], {P['A_s']}, {P['A_f']}, {P['M_s']}, {P['M_f']})",
            "ph[b] = direction",
            "ph[b + 1] = xi_M",
            "ph[b + 2] = xi_A",
            "ph[b + 3] = T",
            "ph[b + 5] = T",
        ]

    def block(lines, indent=4):
        return textwrap.indent("\n".join(lines) if lines else "pass", " " * indent)

    hook_defs = "\n".join(f"{name} = numba.njit(**INLINE)(_HOOKS[{name!r}])"
                          for name in hooks)
    src = f'''\
# Generated by sma_core.simulate for effects {list(model.effect_names)}; do not edit.
# Parameter layout: {", ".join(f"{n}={model.index(n)}" for n in BASELINE_PARAMETERS)}
import math
import numba
import numpy as np
from sma_core.phase import branch_fraction_k, advance_branch, heating_curve, cooling_curve

N_STATE = {n_state}
NX = {4 + 2 * n_state}
NQ = {len(DERIVED)}
PI = math.pi
OPTIONS = dict(cache=True, error_model="numpy")
INLINE = dict(OPTIONS, inline="always")

{hook_defs}


@numba.njit(**OPTIONS)
def constants(p, q):
    """The parameter-only quantities of sma_core.simulate.DERIVED, once per run."""
    d = {P["wire_diameter"]}
    area = PI * d * d / 4.0
    {Q["area"]} = area
    {Q["m_w"]} = {P["rho"]} * area
    {Q["A_surf"]} = PI * d
    {Q["K0"]} = {P["E_a"]} * area / {P["wire_length"]}
    {Q["stress_0"]} = {P["E_a"]} * {P["prestrain"]}
    {Q["e_pre"]} = {P["prestrain"]} * {P["wire_length"]}
    {Q["inertia"]} = {P["J"]} + {P["mass"]} * {P["beam_length"]} * {P["beam_length"]}
    {Q["mgl"]} = {P["mass"]} * {P["g"]} * {P["beam_length"]}
    # eq. 4: sigma(k (T - mid)) with k = 6.2 / (upper - lower end), mid = the band's middle
    {Q["k_A"]} = 6.2 / ({P["A_f"]} - {P["A_s"]})
    {Q["mid_A"]} = 0.5 * ({P["A_s"]} + {P["A_f"]})
    {Q["k_M"]} = 6.2 / ({P["M_s"]} - {P["M_f"]})
    {Q["mid_M"]} = 0.5 * ({P["M_s"]} + {P["M_f"]})


def derived(p):
    """``q`` of a parameter vector (a new array)."""
    q = np.empty(NQ)
    constants(p, q)
    return q


@numba.njit(**INLINE)
def wire(T, i, e0, direction, xi_M, xi_A, stress, x, dx, s0, p, q):
    """One wire: dT/dt (degC/s, eq. 5), tension (N, eqs. 2-3), xi and the phase temperature.

    Its effect states are x[s0], x[s0 + 2], ...; their rates go to dx at the same places."""
{block(wire)}


@numba.njit(**INLINE)
def rhs_q(x, ph, i_a, i_b, p, q, forced, slope_a, slope_b, dx):
    """dx/dt of the whole state; ``forced`` replaces dT/dt by the given slopes."""
    theta = x[0]
    omega = x[1]
    r = {P["r"]}
    e_pre = {Q["e_pre"]}
    dTa, Fa, xa, ta = wire(x[2], i_a, e_pre - r * theta, ph[0], ph[1], ph[2], ph[4], x, dx, 4,
                           p, q)
    dTb, Fb, xb, tb = wire(x[3], i_b, e_pre + r * theta, ph[6], ph[7], ph[8], ph[10], x, dx, 5,
                           p, q)
    # eq. 1: (J + m l^2) theta'' = r (T_a - T_b) - c theta' - m g l sin(theta) - k_load theta
    tau = (r * (Fa - Fb) - {P["c"]} * omega - {Q["mgl"]} * math.sin(theta)
           - {P["k_load"]} * theta)
{block(torque)}
    dx[0] = omega
    dx[1] = tau / {Q["inertia"]}
    if forced:
        dx[2] = slope_a
        dx[3] = slope_b
    else:
        dx[2] = dTa
        dx[3] = dTb


@numba.njit(**OPTIONS)
def rhs(x, ph, i_a, i_b, p, forced, slope_a, slope_b, dx):
    """dx/dt of the whole state (the derived constants computed here)."""
    q = np.empty(NQ)
    constants(p, q)
    rhs_q(x, ph, i_a, i_b, p, q, forced, slope_a, slope_b, dx)


@numba.njit(**OPTIONS)
def prepare(x, ph, p, q, scratch):
    """Branch memory and the stress the phase law sees, at the start of an internal step (eq. 4)."""
    r = {P["r"]}
    for w in range(2):
        b = 6 * w
        s0 = 4 + w
        T = x[2 + w]
        e0 = {Q["e_pre"]} + (-1.0 if w == 0 else 1.0) * r * x[0]
        stress = ph[b + 4]
{block(prepare_wire, 8)}


@numba.njit(**OPTIONS)
def init_state(x, ph, p, xi0_a, xi0_b, scratch):
    """Effect states at their initial values; branch placed so that xi(T0) = xi0 (NaN: from cold)."""
    q = np.empty(NQ)
    constants(p, q)
{block(init)}
    r = {P["r"]}
    e_pre = {Q["e_pre"]}
    area = {Q["area"]}
    stress_0 = {Q["stress_0"]}
    for w in range(2):
        b = 6 * w
        s0 = 4 + w
        sign = -1.0 if w == 0 else 1.0
        xi0 = xi0_a if w == 0 else xi0_b
        ph[b + 4] = stress_0
        for _ in range(3):
            _, _, _, Tp = wire(x[2 + w], 0.0, e_pre + sign * r * x[0], 1.0, 1.0, 0.0,
                               ph[b + 4], x, scratch, s0, p, q)
            ph[b] = 1.0
            ph[b + 1] = 1.0
            ph[b + 2] = 0.0
            if not math.isnan(xi0):
                s_a = heating_curve(Tp, {P["A_s"]}, {P["A_f"]})
                if xi0 <= s_a:
                    ph[b + 1] = xi0 / s_a if s_a > 0.0 else 1.0
                else:
                    s_m = cooling_curve(Tp, {P["M_s"]}, {P["M_f"]})
                    ph[b] = -1.0
                    ph[b + 2] = (xi0 - s_m) / (1.0 - s_m) if s_m < 1.0 else 0.0
            ph[b + 3] = Tp
            ph[b + 5] = x[2 + w]
            _, F, _, _ = wire(x[2 + w], 0.0, e_pre + sign * r * x[0], ph[b], ph[b + 1],
                              ph[b + 2], ph[b + 4], x, scratch, s0, p, q)
            ph[b + 4] = F / area


@numba.njit(**OPTIONS)
def rk4(x, ph, i_a, i_b, p, q, dt, forced, slope_a, slope_b, work):
    """One classical Runge-Kutta step of length dt (s): the slopes k1..k4 at x, x + dt/2 k1,
    x + dt/2 k2 and x + dt k3 (one call site of rhs_q, so it is inlined once)."""
    xt = work[4]
    for j in range(NX):
        xt[j] = x[j]
    for s in range(4):
        k = work[s]
        rhs_q(xt, ph, i_a, i_b, p, q, forced, slope_a, slope_b, k)
        if s < 3:
            c = 0.5 if s < 2 else 1.0
            for j in range(NX):
                xt[j] = x[j] + c * dt * k[j]
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    for j in range(NX):
        x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


@numba.njit(**OPTIONS)
def observe_q(x, ph, p, q, i_a, i_b, out, scratch):
    """The output channels of sma_core.simulate.CHANNELS at the current state."""
    r = {P["r"]}
    e_pre = {Q["e_pre"]}
    _, Fa, xa, _ = wire(x[2], i_a, e_pre - r * x[0], ph[0], ph[1], ph[2], ph[4], x, scratch, 4,
                        p, q)
    _, Fb, xb, _ = wire(x[3], i_b, e_pre + r * x[0], ph[6], ph[7], ph[8], ph[10], x, scratch, 5,
                        p, q)
    th = x[0]
{block(theta_r)}
    tl = {P["k_load"]} * x[0]
{block(torque_r)}
    ta = x[2]
{block(ta_r)}
    tb = x[3]
{block(tb_r)}
    out[0] = x[0]
    out[1] = x[1]
    out[2] = x[2]
    out[3] = x[3]
    out[4] = xa
    out[5] = xb
    out[6] = Fa
    out[7] = Fb
    out[8] = i_a
    out[9] = i_b
    out[10] = th
    out[11] = tl
    out[12] = ta
    out[13] = tb


@numba.njit(**OPTIONS)
def observe(x, ph, p, q, i_a, i_b, out, scratch):
    """The output channels of sma_core.simulate.CHANNELS at the current state (one-step API)."""
    observe_q(x, ph, p, q, i_a, i_b, out, scratch)


@numba.njit(**OPTIONS)
def advance(x, ph, i_a, i_b, p, q, dt, n_sub, work, scratch):
    """n_sub internal steps of dt with constant currents (the one-step API), from a prepared
    state to a prepared state: one prepare per step boundary, as in ``run``."""
    for j in range(n_sub):
        if j > 0:
            prepare(x, ph, p, q, scratch)
        rk4(x, ph, i_a, i_b, p, q, dt, False, 0.0, 0.0, work)
    prepare(x, ph, p, q, scratch)


@numba.njit(**OPTIONS)
def run(t, i_a, i_b, x, ph, p, dt_max, forced, T_a, T_b, out, stride):
    """Whole record: outputs at every ``stride``-th t[k] (row k // stride); inputs held over
    [t[k], t[k+1])."""
    q = np.empty(NQ)
    constants(p, q)
    work = np.empty((5, NX))
    scratch = np.empty(NX)
    n = t.shape[0]
    for k in range(n):
        if forced:
            x[2] = T_a[k]
            x[3] = T_b[k]
        prepare(x, ph, p, q, scratch)
        if k % stride == 0:
            observe_q(x, ph, p, q, i_a[k], i_b[k], out[k // stride], scratch)
        if k == n - 1:
            break
        h = t[k + 1] - t[k]
        n_sub = int(math.ceil(h / dt_max - 1e-9))
        if n_sub < 1:
            n_sub = 1
        dt = h / n_sub
        sa = 0.0
        sb = 0.0
        if forced:
            sa = (T_a[k + 1] - T_a[k]) / h
            sb = (T_b[k + 1] - T_b[k]) / h
        for j in range(n_sub):
            if j > 0:
                prepare(x, ph, p, q, scratch)
            rk4(x, ph, i_a[k], i_b[k], p, q, dt, forced, sa, sb, work)
'''
    return src, hooks


_KERNELS: dict[str, object] = {}
_LOCK = threading.Lock()


def _hook_key(model: Model) -> str:
    parts = [_KERNEL_VERSION, inspect.getsource(_generate_source), inspect.getsource(_phase)]
    for e in model.effects:
        cls = type(e)
        parts.append(f"{cls.__module__}.{cls.__qualname__}")
        for hook, fn in cls.hooks().items():
            parts.append(hook + inspect.getsource(fn))
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]


def kernel(model: Model):
    """The compiled kernel module for the model's effect set (cached per process and on disk)."""
    layout = hashlib.sha256(",".join(model.names).encode()).hexdigest()[:8]
    key = "_".join([*model.effect_names, _hook_key(model), layout])
    with _LOCK:
        mod = _KERNELS.get(key)
        if mod is not None:
            return mod
        src, hooks = _generate_source(model)
        digest = hashlib.sha256(src.encode()).hexdigest()[:12]
        directory = _cache_dir()
        directory.mkdir(parents=True, exist_ok=True)
        path = directory / f"kernel_{_hook_key(model)}_{digest}.py"
        if not path.exists() or path.read_text() != src:
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(src)
            os.replace(tmp, path)
        name = f"_sma_kernel_{digest}_{_hook_key(model)}"
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        mod._HOOKS = hooks
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
        _KERNELS[key] = mod
        return mod


# ---------------------------------------------------------------------------
# Public API

@dataclasses.dataclass
class Trajectory:
    """A simulated record: one array per channel of :data:`CHANNELS`, at times ``t``.

    ``theta`` (rad), ``omega`` (rad/s), ``T_a``/``T_b`` (degC, true wire
    temperature), ``xi_a``/``xi_b`` (-), ``tension_a``/``tension_b`` (N),
    ``i_a``/``i_b`` (A), and the sensor readings ``theta_meas`` (rad),
    ``torque_meas`` (N m, load cell), ``T_a_meas``/``T_b_meas`` (degC).
    """

    t: np.ndarray
    data: np.ndarray
    u: np.ndarray | None = None

    def __getattr__(self, name: str) -> np.ndarray:
        if name in _COL:
            return self.data[:, _COL[name]]
        raise AttributeError(name)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, _COL[name]]

    def measured(self) -> dict[str, np.ndarray]:
        """The channels a bench measures, under the record's column names."""
        return {"theta": self["theta_meas"], "torque": self["torque_meas"],
                "T_a": self["T_a_meas"], "T_b": self["T_b_meas"],
                "i_a": self["i_a"], "i_b": self["i_b"]}


def steady_temperature(model: Model, current: float) -> float:
    """Baseline steady wire temperature for a constant current (degC), from eq. 5 with dT/dt = 0:

    T = (i^2 R + h A T_amb + C T_tablet) / (h A + C)
    """
    hA = model["h"] * np.pi * model["wire_diameter"]
    C = model["C"]
    return (current ** 2 * model["R"] + hA * model["T_amb"] + C * model["T_tablet"]) / (hA + C)


def initial_state(model: Model, theta0: float = 0.0, T0: tuple[float, float] | None = None,
                  i0: tuple[float, float] | None = None) -> np.ndarray:
    """A state vector at rest: given or steady-state temperatures (for currents ``i0``)."""
    if T0 is None:
        i0 = i0 if i0 is not None else (model["i_bias"], model["i_bias"])
        T0 = (steady_temperature(model, i0[0]), steady_temperature(model, i0[1]))
    n_state = sum(1 for e in model.effects if type(e).has_state)
    x = np.zeros(4 + 2 * n_state)
    x[0] = theta0
    x[2], x[3] = T0
    return x


def _check_series(name: str, a, n: int, finite: bool = True) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) like t, got {a.shape}")
    bad = ~np.isfinite(a)
    if finite and bad.any():
        raise ValueError(f"{name}[{int(np.flatnonzero(bad)[0])}] is not finite")
    return a


def simulate(model: Model, t, u=None, *, currents=None, temperatures=None,
             theta0: float = 0.0, T0: tuple[float, float] | None = None,
             xi0: tuple[float, float] | None = None, dt_max: float = DEFAULT_DT_MAX,
             every: int = 1) -> Trajectory:
    """Free-run simulation of a record.

    Parameters
    ----------
    model : Model
    t : array, s, strictly increasing (not necessarily uniform).
    u : array, optional
        Drive command per sample, clipped by the drive law; held over [t_k, t_k+1).
    currents : (i_a, i_b) arrays, optional
        Wire currents (A) instead of ``u``.
    temperatures : (T_a, T_b) arrays, optional
        Measured wire temperatures (degC) that replace the thermal model: the
        phase and mechanics are driven by them (linear between samples). Used to
        test the links after the heat balance.
    theta0, T0 : initial angle (rad) and wire temperatures (degC); default T0 is
        the steady state of the first input.
    xi0 : initial martensite fractions; default: both wires come from cold (xi_M = 1).
    dt_max : largest internal step, s (default 1 ms).
    every : keep every ``every``-th sample of the output (``t[::every]``); the integration is
        the same (the fitter's residuals use every 10th sample at 500 Hz).
    """
    t = np.ascontiguousarray(t, dtype=float)
    if t.ndim != 1 or t.size < 1:
        raise ValueError("t must be a non-empty 1-D array")
    if not np.all(np.isfinite(t)):
        raise ValueError("t contains NaN or inf")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise ValueError(f"t must be strictly increasing; t[{k}]={t[k]} <= t[{k - 1}]={t[k - 1]}")
    if not (dt_max > 0 and math.isfinite(dt_max)):
        raise ValueError(f"dt_max must be a positive number of seconds, got {dt_max}")
    if not (isinstance(every, (int, np.integer)) and every >= 1):
        raise ValueError(f"every must be a positive integer, got {every!r}")
    every = int(every)
    n = t.size
    if (u is None) == (currents is None):
        raise ValueError("give exactly one of u (drive command) or currents=(i_a, i_b)")
    if u is not None:
        u = _check_series("u", u, n, finite=False)
        i_a, i_b = drive_currents(u, model.rig_with_values())
    else:
        i_a = _check_series("i_a", currents[0], n)
        i_b = _check_series("i_b", currents[1], n)
    forced = temperatures is not None
    if forced:
        Ta = _check_series("T_a", temperatures[0], n)
        Tb = _check_series("T_b", temperatures[1], n)
        T0 = (float(Ta[0]), float(Tb[0]))
    else:
        Ta = Tb = np.zeros(1)
    x = initial_state(model, theta0, T0, (float(i_a[0]), float(i_b[0])))
    k = kernel(model)
    p = model.values
    ph = np.zeros(2 * PH_PER_WIRE)
    xa, xb = (np.nan, np.nan) if xi0 is None else xi0
    k.init_state(x, ph, p, float(xa), float(xb), np.empty(k.NX))
    out = np.empty(((n + every - 1) // every, len(CHANNELS)))
    k.run(t, np.ascontiguousarray(i_a), np.ascontiguousarray(i_b), x, ph, p, float(dt_max),
          forced, Ta, Tb, out, every)
    return Trajectory(t=t[::every], data=out, u=None if u is None else u[::every])


class Stepper:
    """The same kernel, one step at a time (for the real-time plant node).

    >>> s = Stepper(Model())
    >>> s.advance(u=1.0, duration=0.002)   # hold u for 2 ms, internal steps <= dt_max
    >>> s.observe()["theta"]
    """

    def __init__(self, model: Model, *, theta0: float = 0.0,
                 T0: tuple[float, float] | None = None, xi0: tuple[float, float] | None = None,
                 dt_max: float = DEFAULT_DT_MAX):
        if not (dt_max > 0 and math.isfinite(dt_max)):
            raise ValueError(f"dt_max must be a positive number of seconds, got {dt_max}")
        self.model = model
        self.rig = model.rig_with_values()
        self.dt_max = float(dt_max)
        self._k = kernel(model)
        self._p = model.values
        self._q = self._k.derived(self._p)
        self._work = np.empty((5, self._k.NX))
        self._scratch = np.empty(self._k.NX)
        self.x = initial_state(model, theta0, T0)
        self.ph = np.zeros(2 * PH_PER_WIRE)
        xa, xb = (np.nan, np.nan) if xi0 is None else xi0
        self._k.init_state(self.x, self.ph, self._p, float(xa), float(xb), self._scratch)
        self._k.advance(self.x, self.ph, 0.0, 0.0, self._p, self._q, 0.0, 0, self._work,
                        self._scratch)
        self.time = 0.0
        self.currents = (self.rig.i_bias, self.rig.i_bias)
        self._out = np.empty(len(CHANNELS))

    def advance(self, duration: float, *, u: float | None = None,
                currents: tuple[float, float] | None = None) -> None:
        """Integrate ``duration`` seconds holding a command ``u`` (clipped) or given currents."""
        if not (duration > 0 and math.isfinite(duration)):
            raise ValueError(f"duration must be a positive number of seconds, got {duration}")
        if (u is None) == (currents is None):
            raise ValueError("give exactly one of u or currents")
        if u is not None:
            i_a, i_b = (float(v[()]) for v in drive_currents(u, self.rig))
        else:
            i_a, i_b = (float(c) for c in currents)
            if not (math.isfinite(i_a) and math.isfinite(i_b)):
                raise ValueError(f"currents must be finite, got {currents}")
        self.currents = (i_a, i_b)
        n_sub = max(1, int(math.ceil(duration / self.dt_max - 1e-9)))
        self._k.advance(self.x, self.ph, i_a, i_b, self._p, self._q, duration / n_sub, n_sub,
                        self._work, self._scratch)
        self.time += duration

    def observe(self) -> dict[str, float]:
        """Every channel of :data:`CHANNELS` now."""
        self._k.observe(self.x, self.ph, self._p, self._q, self.currents[0], self.currents[1],
                        self._out, self._scratch)
        return dict(zip(CHANNELS, self._out.tolist()))


def uniform_time(duration: float, rate: float) -> np.ndarray:
    """Sample times 0, 1/rate, ... < duration (s)."""
    if not (duration > 0 and rate > 0):
        raise ValueError("duration and rate must be positive")
    return np.arange(int(round(duration * rate))) / rate


__all__ = ["CHANNELS", "Stepper", "Trajectory", "initial_state", "kernel", "simulate",
           "steady_temperature", "uniform_time"]
