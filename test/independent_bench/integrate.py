"""Integration of the lab's plant: scipy's adaptive solve_ivp, one input segment at a time.

The drive is held between command changes (a DAQ's analog output), so the
right-hand side is smooth inside each *input segment* and solve_ivp (LSODA,
which switches between Adams and BDF as the bearings' friction makes the
mechanics stiff) integrates it at a tight tolerance without stepping over a
discontinuity.

The phase law has memory (eq. 4): which branch a wire is on changes only
when dT/dt changes sign. Inside a segment the integrator locates that
instant as an *event* (the wire's net heat, which has the sign of dT/dt,
crossing zero in the direction that ends the current branch), stops there,
sets the new branch constants at the reversal point so that xi is
continuous, and restarts. At the start of a segment the new current may turn
a wire round at once: the sign of its net heat is checked there too. No
step ever straddles a reversal, so the memory is exact to the event
tolerance; nothing depends on the integrator's step or on the sample grid.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.integrate import solve_ivp

from .plant import Branch
from .plant import Plant

#: Relative tolerance of solve_ivp, and absolute tolerances per state kind.
RTOL = 1e-8
ATOL = {'theta': 1e-9, 'omega': 1e-8, 'T': 1e-7}
#: |net heat| (W/m) below which a wire is at rest: no reversal at a segment start, and a
#: reversal inside one only once the net heat has passed this far through 0.
HEAT_EPS = 1e-9


@dataclasses.dataclass
class Trajectory:
    """True state at the sample times (arrays of length n)."""

    t: np.ndarray
    y: np.ndarray            # (n, n_state)
    xi: np.ndarray           # (n, 2)
    force: np.ndarray        # (n, 2), N
    u: np.ndarray            # command in force over [t_k, t_k+1)
    currents: np.ndarray     # (n, 2) true wire currents, A
    reversals: int
    y_end: np.ndarray        # state at t[-1]
    branches_end: list       # branch memory at t[-1]


def driver_currents(plant: Plant, u: float) -> tuple[float, float]:
    """The current driver: i = i_bias +- i_gain u, u clipped to +-u_max, no current below 0 (A)."""
    k = plant.k
    uc = min(max(u, -k['u_max']), k['u_max'])
    return max(k['i_bias'] + k['i_gain'] * uc, 0.0), max(k['i_bias'] - k['i_gain'] * uc, 0.0)


class _Segment:
    """Right-hand side and reversal events for one input segment (memoised per state)."""

    def __init__(self, plant: Plant, i_a: float, i_b: float, branches: list[Branch]):
        self.plant, self.i_a, self.i_b, self.branches = plant, i_a, i_b, branches
        self._key = None
        self._val = None
        self.events = [self._event(0), self._event(1)]

    def _eval(self, y):
        key = y.tobytes()
        if key != self._key:
            self._val = self.plant.derivatives(y, self.i_a, self.i_b, self.branches)
            self._key = key
        return self._val

    def fun(self, t, y):
        return self._eval(y)[0]

    def _event(self, w):
        # A heating wire ends its branch when its net heat falls through -HEAT_EPS, a cooling
        # one when it rises through +HEAT_EPS: a wire settling at its heat balance (net heat
        # -> 0) would otherwise cross 0 back and forth on round-off (1e-16 W/m), a reversal
        # each time at the same instant, and the integration would never end.
        eps = HEAT_EPS if self.branches[w].heating else -HEAT_EPS

        def ev(t, y):
            return self._eval(y)[1][w].heat + eps
        ev.terminal = True
        ev.direction = -1.0 if self.branches[w].heating else 1.0
        return ev


def run(plant: Plant, t: np.ndarray, controller, y0, branches: list[Branch], *,
        method: str = 'LSODA', rtol: float = RTOL) -> Trajectory:
    """Integrate from state ``y0`` at t[0] through the sample times ``t``.

    ``controller(k, y) -> (u, k_next)``: the command to hold from sample k (state
    y at t[k]) until sample ``k_next > k``.
    """
    t = np.asarray(t, dtype=float)
    n = t.size
    ns = plant.n_state
    atol = np.array([ATOL['theta'], ATOL['omega']] + [ATOL['T']] * (ns - 2))
    Y = np.empty((n, ns))
    XI = np.empty((n, 2))
    FO = np.empty((n, 2))
    U = np.empty(n)
    I = np.empty((n, 2))
    y = np.array(y0, dtype=float)
    branches = [dataclasses.replace(b) for b in branches]
    reversals = 0

    def store(idx, yy, seg):
        Y[idx] = yy
        for w in (0, 1):
            xi, _ = plant.fraction(w, yy[0], yy[2 + w], seg.branches[w])
            XI[idx, w] = xi
            FO[idx, w] = plant.force(w, yy[0], yy[2 + w], xi)

    k = 0
    while k < n - 1:
        u, k_next = controller(k, y)
        k_next = int(min(max(k_next, k + 1), n - 1))
        i_a, i_b = driver_currents(plant, u)
        U[k:k_next] = u
        I[k:k_next] = (i_a, i_b)
        # a new current may turn a wire round at once
        _, wires = plant.derivatives(y, i_a, i_b, branches)
        for w in (0, 1):
            q = wires[w].heat
            if (branches[w].heating and q < -HEAT_EPS) or (not branches[w].heating and q > HEAT_EPS):
                branches[w] = plant.reverse(y, w, branches[w])
                reversals += 1
        t_cur = t[k]
        todo = list(range(k, k_next))
        t_end = t[k_next]
        while True:
            seg = _Segment(plant, i_a, i_b, branches)
            t_eval = np.append(t[todo], t_end) if todo else np.array([t_end])
            t_eval = t_eval[t_eval >= t_cur]
            sol = solve_ivp(seg.fun, (t_cur, t_end), y, method=method, t_eval=t_eval,
                            events=seg.events, rtol=rtol, atol=atol)
            if sol.status < 0:
                raise RuntimeError(f'independent bench: solve_ivp failed at t = {t_cur:.6g} s: '
                                   f'{sol.message}')
            done = 0
            for j, tj in enumerate(sol.t):
                if done < len(todo) and tj == t[todo[done]]:
                    store(todo[done], sol.y[:, j], seg)
                    done += 1
            todo = todo[done:]
            if sol.status == 1:
                hits = [(float(sol.t_events[w][0]), w) for w in (0, 1) if sol.t_events[w].size]
                t_e, w = min(hits)
                y = np.array(sol.y_events[w][0], dtype=float)
                if todo and t[todo[0]] == t_e:
                    store(todo[0], y, seg)
                    todo = todo[1:]
                branches[w] = plant.reverse(y, w, branches[w])
                reversals += 1
                t_cur = t_e
                continue
            y = np.array(sol.y[:, -1], dtype=float)
            break
        k = k_next
    seg = _Segment(plant, *I[n - 2] if n > 1 else (0.0, 0.0), branches)
    store(n - 1, y, seg)
    U[n - 1] = U[n - 2] if n > 1 else 0.0
    I[n - 1] = I[n - 2] if n > 1 else (0.0, 0.0)
    return Trajectory(t=t, y=Y, xi=XI, force=FO, u=U, currents=I, reversals=reversals,
                      y_end=y.copy(), branches_end=[dataclasses.replace(b) for b in branches])


def settle(plant: Plant, duration: float, T0: float, u: float = 0.0) -> tuple[np.ndarray, list[Branch]]:
    """State and branch memory after ``duration`` s at command u, from rest at T0 with fully
    martensitic wires (a bench that cooled overnight)."""
    traj = run(plant, np.array([0.0, duration]), lambda k, y: (u, 1), plant.initial_state(T0),
               [Branch(True, 1.0, 0.0), Branch(True, 1.0, 0.0)])
    return traj.y_end, traj.branches_end


__all__ = ['Trajectory', 'driver_currents', 'run', 'settle']
