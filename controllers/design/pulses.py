r"""Pulse mode: where to start the on-off NLP.

With fixed-magnitude pulses the final state is
``x_T = x_T^free + sum_{jk} sigma_jk M_j [S_j(t_on) - S_j(t_off)]``
(:func:`~spinaxis.controllers.design.predictors.pulse_predictor`), and ``S_j`` oscillates
with the spin and the nutation: the NLP in the switching times has a local
optimum (or an infeasible pocket) every fraction of a spin period, and
IPOPT started from an arbitrary guess wanders for hundreds of iterations.

So the start is found globally on a cheap surrogate first: ``S_j`` is
tabulated on a fine time grid by the *numpy* closed form, vectorised over
the switch-on times (one call per disturbance segment), and a seeded
multi-start of small SLSQP solves (``scipy.optimize``) on the interpolated
table picks the sign pattern and the switching times.  Among the starts are
the pulses that resemble the fuel-optimal piecewise-constant torques on a
fine grid (:func:`pulses_from_profile`), which is usually already close.
The exact closed-form NLP then only polishes.

The fuel-optimal piecewise-constant torques come from :func:`fuel_seed`: the
same problem in segments mode with the fuel cost, on a grid fine enough to
resolve the spin and nutation phases.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from spinaxis import analytic
from spinaxis.model import TIME_RTOL
from spinaxis.progress import Progress, report

from .decisions import segment_profile
from .diagnostics import check
from .predictors import downstream_maps
from .problem import DesignProblem
from .solvers import solve_transcription
from .transcription import transcribe

__all__ = ["step_response_table", "pulses_from_profile", "fuel_seed", "surrogate_starts"]

#: Grid points of the tabulated step responses.
TABLE_POINTS = 4001
#: Violation of ``|e|^2 <= 1`` below which a surrogate solution counts as feasible.
_LOOSE = 0.25
#: Random starts of the surrogate search (seeded).
STARTS = 16
#: Control segments per shortest spin or nutation period in the fuel solve
#: of :func:`fuel_seed`.
SEED_SEGMENTS_PER_PERIOD = 8
#: Most segments of that solve.
_SEED_SEGMENTS_MAX = 2000


def step_response_table(problem: DesignProblem, body5, index: int, times) -> np.ndarray:
    """Final-state response to a unit torque switched on at each time, numpy.

    Parameters
    ----------
    problem : DesignProblem
    body5 : sequence of 5 float
    index : int
        Kernel torque index (0: M1, 1: M2).
    times : array_like, shape (M,)
        Switch-on times, s.

    Returns
    -------
    ndarray, shape (M, 12)
        ``S(t)``: final state with the unit torque (1 N m) held from ``t``
        to the end, minus the final state without it.
    """
    times = np.asarray(times, dtype=float)
    body5 = tuple(float(v) for v in body5)
    r0, theta0 = problem.r0, problem.state0[5]
    out = np.zeros((times.shape[0], 12))
    psis = downstream_maps(body5, tuple(problem.state0), tuple(problem.disturbance))
    for (a, b, load), psi in zip(problem.disturbance, psis):
        tau = np.clip(times, a, b)
        zero = np.zeros_like(tau)
        state = (zero, zero, r0 + zero, zero, zero, theta0 + r0 * tau, zero, zero, zero, zero, zero, zero)
        on = list(load)
        on[index] += 1.0
        off = list(load)
        with_torque = np.column_stack(analytic.propagate(state, body5, tuple(on), b - tau))
        without = np.column_stack(analytic.propagate(state, body5, tuple(off), b - tau))
        out += (with_torque - without) @ psi.T
    return out


def pulses_from_profile(problem: DesignProblem, profile) -> tuple[list[list[float]], np.ndarray]:
    """Pulse signs and switching times that resemble a torque profile.

    The ``pulses`` largest runs of same-sign torque on each axis become
    pulses of magnitude ``max_torque`` with the same impulse, centred on
    the run's impulse centroid; missing pulses start with zero length at
    the end of the horizon.

    Parameters
    ----------
    problem : DesignProblem
    profile : array_like, shape (n, 4)
        Rows ``t_start, t_end, M1, M2``.

    Returns
    -------
    signs : list of list of float
    times : ndarray
        Switching times (s) in the layout of
        :func:`~spinaxis.controllers.design.predictors.pulse_predictor`.
    """
    profile = np.asarray(profile, dtype=float)
    T = problem.duration
    K = problem.pulses
    signs, times = [], []
    for j, index in enumerate(problem.axis_index):
        bound = problem.max_torque[j]
        runs, current = [], None
        for row in profile:
            m = row[2 + index]
            sgn = 0 if abs(m) <= 1e-3 * bound else (1 if m > 0 else -1)
            impulse = m * (row[1] - row[0])
            if sgn and current is not None and current[0] == sgn and abs(current[3] - row[0]) < TIME_RTOL * T:
                current[1] += impulse
                current[2] += impulse * 0.5 * (row[0] + row[1])
                current[3] = row[1]
            elif sgn:
                current = [sgn, impulse, impulse * 0.5 * (row[0] + row[1]), row[1]]
                runs.append(current)
            else:
                current = None
        runs = sorted(runs, key=lambda r: -abs(r[1]))[:K]
        runs = sorted(runs, key=lambda r: r[2] / r[1])
        row_signs, row_times, last = [], [], 0.0
        for sgn, impulse, moment, _ in runs:
            centre = moment / impulse
            width = min(abs(impulse) / bound, T)
            on = float(np.clip(centre - width / 2, last, T))
            off = float(np.clip(on + width, on, T))
            row_signs.append(float(sgn))
            row_times += [on, off]
            last = off
        while len(row_signs) < K:
            row_signs.append(1.0)
            row_times += [T, T]
        signs.append(row_signs)
        times += row_times
    return signs, np.array(times, dtype=float)


def _fine_segments(problem: DesignProblem) -> int:
    """Segments resolving the shortest spin or nutation period.

    The nutation frequency is ``|Omega| = |s1 s2|`` with ``s1 = sqrt(a1)``,
    ``s2 = sqrt(a2)`` (docs/theory/seed-model.md, eq. (eq-nutation-frequency)).
    """
    periods = [2.0 * math.pi / abs(problem.r0)] if problem.r0 != 0.0 else []
    for body in problem.bodies:
        omega = abs(
            complex(
                np.sqrt(complex(((body[2] - body[1]) * problem.r0 + body[3]) / body[0]))
                * np.sqrt(complex(((body[2] - body[0]) * problem.r0 + body[3]) / body[1]))
            )
        )
        if omega > 0.0:
            periods.append(2.0 * math.pi / omega)
    shortest = min(periods, default=problem.duration)
    wanted = int(math.ceil(SEED_SEGMENTS_PER_PERIOD * problem.duration / shortest))
    return int(min(max(problem.segments, wanted), _SEED_SEGMENTS_MAX))


def fuel_seed(problem: DesignProblem, ipopt_options: dict | None = None) -> tuple[list[list[float]], np.ndarray]:
    """Pulses resembling the fuel-optimal piecewise-constant torques.

    The L1 solution on a grid fine enough to resolve the spin and nutation
    phases fires at full torque in a few short runs, whose largest resemble
    the pulses (:func:`pulses_from_profile`).

    Parameters
    ----------
    problem : DesignProblem
        Pulse mode.
    ipopt_options : dict, optional
        Extra IPOPT options of the fuel solve.

    Returns
    -------
    signs : list of list of float
    times : ndarray
        Switching times, s.

    Raises
    ------
    OptimisationError
        The fuel solve fails (the message says so).
    """
    relaxed = dataclasses.replace(
        problem, mode="segments", cost="fuel", solver="ipopt", segments=_fine_segments(problem)
    )
    tr = transcribe(relaxed)
    out = solve_transcription(tr, "ipopt", options=ipopt_options)
    check(tr, out, "in the piecewise-constant fuel solve that seeds pulse mode")
    return pulses_from_profile(problem, segment_profile(relaxed, tr.physical(out["x"])))


class _Surrogate:
    """Interpolated step responses and the terminal residuals of every body."""

    def __init__(self, problem: DesignProblem):
        self.problem = problem
        T = problem.duration
        self.grid = np.linspace(0.0, T, TABLE_POINTS)
        self.tables = []
        self.slopes = []
        self.free = []
        for body in problem.bodies:
            tabs = [step_response_table(problem, body, index, self.grid) for index in problem.axis_index]
            self.tables.append(tabs)
            self.slopes.append([np.gradient(t, self.grid, axis=0) for t in tabs])
            self.free.append(
                np.array(analytic.final_state(problem.state0, body, list(problem.disturbance)), dtype=float)
            )
        self.tolerances = problem.design_tolerances
        self.K = problem.pulses
        self.na = len(problem.axes)

        # Residual pairs of every body and their Jacobians, as small CasADi functions.
        self.residuals = []
        for b in range(len(problem.cases)):
            xT = ca.SX.sym("xT", 12)
            pairs = problem.residuals([xT[i] for i in range(12)], b, self.tolerances)
            e = ca.vertcat(*[ca.vertcat(*p) for p in pairs.values()]) if pairs else ca.SX(0, 1)
            self.residuals.append(ca.Function("residual", [xT], [e, ca.jacobian(e, xT)]))

    def _interp(self, table, t):
        i = np.clip(np.searchsorted(self.grid, t) - 1, 0, self.grid.shape[0] - 2)
        a = ((t - self.grid[i]) / (self.grid[i + 1] - self.grid[i]))[:, None]
        return table[i] * (1.0 - a) + table[i + 1] * a

    def finals(self, times, signs):
        """Final state of every body and its Jacobian w.r.t. the switching times (s)."""
        K = self.K
        # +amplitude at an on time, -amplitude at an off time.
        amps = np.array(
            [
                (1.0 if i % 2 == 0 else -1.0) * signs[j][i // 2] * self.problem.max_torque[j]
                for j in range(self.na)
                for i in range(2 * K)
            ]
        )
        out = []
        for b in range(len(self.problem.bodies)):
            x = self.free[b].copy()
            jac = np.zeros((12, times.shape[0]))
            for j in range(self.na):
                sl = slice(j * 2 * K, (j + 1) * 2 * K)
                vals = self._interp(self.tables[b][j], times[sl])
                slopes = self._interp(self.slopes[b][j], times[sl])
                x += amps[sl] @ vals
                jac[:, sl] = (slopes * amps[sl][:, None]).T
            out.append((x, jac))
        return out

    def constraints(self, times, signs):
        """``1 - |e|^2`` per body and tolerance (>= 0 feasible) and its gradient."""
        values, grads = [], []
        for (x, jac), fun in zip(self.finals(times, signs), self.residuals):
            e, de = fun(x)
            e, de = np.array(e, dtype=float).ravel(), np.array(de, dtype=float)
            for i in range(e.shape[0] // 2):
                pair = e[2 * i : 2 * i + 2]
                values.append(1.0 - float(pair @ pair))
                grads.append(-2.0 * (pair @ de[2 * i : 2 * i + 2]) @ jac)
        return np.array(values), np.array(grads)


def _local(sur: _Surrogate, signs, times0, weights, budget):
    T = sur.problem.duration
    n = times0.shape[0]
    K, na = sur.K, sur.na

    def cost(w):
        t = w * T
        value = sum(
            weights[j * K + k] * (t[j * 2 * K + 2 * k + 1] - t[j * 2 * K + 2 * k]) for j in range(na) for k in range(K)
        )
        grad = np.zeros(n)
        for j in range(na):
            for k in range(K):
                grad[j * 2 * K + 2 * k + 1] += weights[j * K + k] * T
                grad[j * 2 * K + 2 * k] -= weights[j * K + k] * T
        return value, grad

    order = np.zeros((na * (2 * K - 1), n))
    r = 0
    for j in range(na):
        for i in range(2 * K - 1):
            order[r, j * 2 * K + i] = -1.0
            order[r, j * 2 * K + i + 1] = 1.0
            r += 1
    memo: dict = {}

    def terminal(w):
        key = w.tobytes()
        if key not in memo:
            memo.clear()
            memo[key] = sur.constraints(w * T, signs)
        return memo[key]

    cons = [{"type": "ineq", "fun": lambda w: terminal(w)[0], "jac": lambda w: terminal(w)[1] * T}]
    if order.shape[0]:
        cons.append({"type": "ineq", "fun": lambda w: order @ w, "jac": lambda w: order})
    if budget is not None:
        amps = np.repeat(sur.problem.max_torque, K)
        cons.append(
            {
                "type": "ineq",
                "fun": lambda w: np.array(
                    [1.0 - sum(amps[i] * T * (w[2 * i + 1] - w[2 * i]) for i in range(na * K)) / budget]
                ),
            }
        )
    res = minimize(
        lambda w: cost(w)[0],
        times0 / T,
        jac=lambda w: cost(w)[1],
        method="SLSQP",
        bounds=[(0.0, 1.0)] * n,
        constraints=cons,
        options={"maxiter": 300, "ftol": 1e-12},
    )
    w = np.clip(res.x, 0.0, 1.0)
    violation = float(max(0.0, -np.min(sur.constraints(w * T, signs)[0], initial=0.0)))
    return w * T, float(cost(w)[0]), violation


def surrogate_starts(
    problem: DesignProblem,
    seeds=(),
    *,
    starts: int = STARTS,
    keep: int = 3,
    rng_seed: int = 0,
    progress: Progress | None = None,
):
    """Candidate pulse schedules for the exact NLP, best first.

    Parameters
    ----------
    problem : DesignProblem
        Pulse mode.
    seeds : sequence of (signs, times)
        Starts to try first (e.g. :func:`pulses_from_profile` of the
        fuel-optimal piecewise-constant torques, or a warm start).
    starts : int, default :data:`STARTS`
        Further random starts (random signs, sorted random times, short
        pulses), from ``numpy.random.default_rng(rng_seed)``.
    keep : int, default 3
        Number of candidates returned.
    rng_seed : int, default 0
        Seed of the random starts.
    progress : callable, optional
        ``progress("starts", done, total)`` after each local solve.

    Returns
    -------
    list of (signs, times, cost, violation)
        Sorted by surrogate violation (0 when feasible on the surrogate),
        then cost; ``times`` in s.
    """
    sur = _Surrogate(problem)
    K, na, T = problem.pulses, len(problem.axes), problem.duration
    weights = np.repeat(
        np.square(problem.max_torque) if problem.cost == "effort" else np.asarray(problem.max_torque), K
    )
    weights = weights / float(np.max(weights))
    rng = np.random.default_rng(rng_seed)
    candidates = []
    trials = list(seeds)
    for _ in range(starts):
        signs = [[float(rng.choice([-1.0, 1.0])) for _ in range(K)] for _ in range(na)]
        times = []
        for _ in range(na):
            centres = np.sort(rng.uniform(0.0, T, K))
            width = 0.005 * T
            for c in centres:
                times += [max(0.0, c - width / 2), min(T, c + width / 2)]
        trials.append((signs, np.maximum.accumulate(np.array(times))))
    for signs, times in trials:
        t, cost, violation = _local(sur, signs, np.asarray(times, dtype=float), weights, problem.impulse_budget)
        for j in range(na):  # keep each axis ordered
            t[j * 2 * K : (j + 1) * 2 * K] = np.maximum.accumulate(t[j * 2 * K : (j + 1) * 2 * K])
        candidates.append((signs, t, cost, violation))
        report(progress, "starts", len(candidates), len(trials))
    # The surrogate interpolates, so "feasible" is judged loosely; the exact
    # NLP polishes.
    candidates.sort(key=lambda c: (c[3] > _LOOSE, c[3] if c[3] > _LOOSE else c[2]))
    return candidates[:keep]
